//! OPF benches.
use criterion::{criterion_group, Criterion};

fn placeholder(_c: &mut Criterion) {}

criterion_group!(benches, placeholder);
