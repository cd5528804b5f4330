//! The one criterion bench binary of the workspace: a module per topic.

use criterion::criterion_main;

mod ess;
mod opf;
mod pf;
mod sac;

criterion_main!(pf::benches, opf::benches, sac::benches, ess::benches);
