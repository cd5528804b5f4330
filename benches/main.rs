//! The one criterion bench binary of the workspace: a module per topic.

use criterion::criterion_main;

mod sac;

criterion_main!(sac::benches);
