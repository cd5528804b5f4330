//! OPF benches, per embedded case: one warm OPF solve per step (the problem and its
//! clarabel solver kept, only `b` updated; two scenarios a step apart alternated), the
//! same solve with the problem rebuilt from scratch each time (what `update_b` saves),
//! one AMBO step with its AC evaluation on the accurate network, and (33-bus) one solve
//! of the overvoltage stress case that needs the repair.

use std::time::Duration;

use criterion::{criterion_group, BenchmarkId, Criterion};
use vvc::case::load_case;
use vvc::device::{DeviceSet, Scenario};
use vvc::network::Network;
use vvc::opf::{ModelBasedPolicy, Opf, OpfConfig};

const CASES: [&str; 3] = ["case33bw", "case69", "case118zh"];

fn bench_opf(c: &mut Criterion) {
    let config = OpfConfig::default();
    let mut group = c.benchmark_group("opf");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for name in CASES {
        let net = Network::from_case(&load_case(name).expect("embedded case")).expect("valid");
        let devices = DeviceSet::paper_default(&net)
            .expect("paper placement")
            .expect("valid devices");
        // Loads ±3 % around nominal, IB-ERs at 0.5 MW: ordinary operation (exact path).
        let steps = [
            Scenario::uniform(&net, &devices, 0.97, 0.5),
            Scenario::uniform(&net, &devices, 1.03, 0.5),
        ];
        let mut opf = Opf::new(&net, &devices, &config).expect("opf");
        let mut k = 0usize;
        group.bench_function(BenchmarkId::new("warm", name), |b| {
            b.iter(|| {
                k += 1;
                opf.solve(&steps[k % 2]).expect("solves")
            })
        });
        group.bench_function(BenchmarkId::new("rebuild", name), |b| {
            b.iter(|| {
                let mut opf = Opf::new(&net, &devices, &config).expect("opf");
                opf.solve(&steps[1]).expect("solves")
            })
        });
        if name == "case33bw" {
            // The overvoltage stress case: relaxed solve, inexact, sequential repair.
            let stress = Scenario::uniform(&net, &devices, 0.3, 4.5);
            group.bench_function(BenchmarkId::new("repair", name), |b| {
                b.iter(|| opf.solve(&stress).expect("solves"))
            });
        }
        let mut ambo = ModelBasedPolicy::ambo(&net, &devices, &config).expect("ambo");
        group.bench_function(BenchmarkId::new("ambo_step", name), |b| {
            b.iter(|| {
                k += 1;
                ambo.act_and_evaluate(&steps[k % 2]).expect("solves")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_opf);
