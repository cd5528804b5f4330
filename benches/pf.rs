//! Power-flow benches: one warm solve (same network and workspace, new loads, started from
//! the previous solution) and one cold solve (workspace built from scratch, symbolic
//! factorisation included, flat start) per embedded case; and the warm solve by the
//! radial backward/forward sweep beside Newton's on the same loads (`pf-solver/`).

use criterion::{criterion_group, BenchmarkId, Criterion};
use vvc::case::load_case;
use vvc::network::Network;
use vvc::pf::{Injections, PfOptions, PfSolver, PowerFlow};

const CASES: [&str; 3] = ["case33bw", "case69", "case118zh"];

fn bench_power_flow(c: &mut Criterion) {
    let opts = PfOptions::default();
    let mut group = c.benchmark_group("pf");
    for name in CASES {
        let net = Network::from_case(&load_case(name).expect("embedded case")).expect("valid");
        let n = net.n_bus();
        // Two load levels a 15-minute step apart in the profile (±3 %), alternated so every
        // warm solve sees new loads.
        let loads = [
            Injections::scaled_loads(&net, &vec![0.97; n]),
            Injections::scaled_loads(&net, &vec![1.03; n]),
        ];
        let mut pf = PowerFlow::new(&net).expect("workspace");
        pf.solve(&loads[0], &opts).expect("converges");
        let mut k = 0usize;
        group.bench_function(BenchmarkId::new("warm", name), |b| {
            b.iter(|| {
                k += 1;
                pf.solve(&loads[k % 2], &opts).expect("converges")
            })
        });
        group.bench_function(BenchmarkId::new("cold", name), |b| {
            b.iter(|| {
                let mut pf = PowerFlow::new(&net).expect("workspace");
                pf.solve(&loads[1], &opts).expect("converges")
            })
        });
    }
    group.finish();
}

/// Warm solves by each solver, alternating the same two load levels as `pf/warm`.
fn bench_solvers(c: &mut Criterion) {
    let opts = PfOptions::default();
    let mut group = c.benchmark_group("pf-solver");
    for name in ["case33bw", "case118zh"] {
        let net = Network::from_case(&load_case(name).expect("embedded case")).expect("valid");
        let n = net.n_bus();
        let loads = [
            Injections::scaled_loads(&net, &vec![0.97; n]),
            Injections::scaled_loads(&net, &vec![1.03; n]),
        ];
        for solver in [PfSolver::Radial, PfSolver::Newton] {
            let mut pf = PowerFlow::with_solver(&net, solver).expect("workspace");
            assert_eq!(pf.solver_used(), solver, "{name} is radial");
            pf.solve(&loads[0], &opts).expect("converges");
            let mut k = 0usize;
            group.bench_function(BenchmarkId::new(format!("{solver}-warm"), name), |b| {
                b.iter(|| {
                    k += 1;
                    pf.solve(&loads[k % 2], &opts).expect("converges")
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_power_flow, bench_solvers);
