//! Battery-dispatch benches on RL-ADN's 34-node feeder: one environment step (an AC
//! power flow with the batteries, warm-started from the slot's no-battery solution, the
//! reward and the state-of-charge update; a day's no-battery flows are amortised over its
//! 96 steps as they are in training), one MPC plan from the start of a day (a LinDistFlow
//! LP over 96 periods) and one oracle plan (the day's branch-flow SOCP).
//!
//! RL-ADN publishes no absolute figure for its Laurent power flow on this feeder, only
//! "over 10 times faster than" pandapower's Newton-Raphson (`apps/ess/data/TASK.md` §9).

use std::sync::Arc;

use criterion::{criterion_group, Criterion, Throughput};
use ess::data::{feeder, Series};
use ess::env::{DayOrder, EssEnv};
use ess::fleet::Fleet;
use ess::policy::{dispatcher, oracle_plan, Forecast, Mpc};
use ess::task::Task;
use rdrl::Environment;

fn bench_ess(c: &mut Criterion) {
    let net = feeder().expect("embedded feeder");
    let series = Arc::new(Series::embedded(&net).expect("embedded series"));
    let fleet = Fleet::rl_adn();
    let mut group = c.benchmark_group("ess");
    let mut env = EssEnv::new(
        &net,
        Arc::clone(&series),
        fleet.clone(),
        series.train.clone(),
        DayOrder::Random,
    )
    .expect("environment");
    env.reset(Some(0)).expect("reset");
    let mut k = 0u32;
    group.throughput(Throughput::Elements(1));
    group.bench_function("env_step", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let p = 250.0 * ((k as f32) * 0.37).sin();
            let st = env.step(&[p, -p, 0.5 * p, 100.0, -100.0]).expect("step");
            if st.status.is_done() {
                env.reset(None).expect("reset");
            }
            st
        })
    });
    let mpc = Mpc::new(
        &net,
        &fleet,
        Arc::clone(&series),
        Forecast::TrainingMean,
        Task::RlAdn,
    )
    .expect("mpc");
    let day = series.test[0];
    let start = fleet.start_energy_kwh();
    group.bench_function("mpc_plan_96", |b| {
        b.iter(|| mpc.plan(day, 0, &start).expect("plan"))
    });
    group.bench_function("mpc_plan_48", |b| {
        b.iter(|| mpc.plan(day, 48, &start).expect("plan"))
    });
    let disp = dispatcher(&net, &fleet).expect("dispatcher");
    group.sample_size(10);
    group.bench_function("oracle_day", |b| {
        b.iter(|| oracle_plan(&disp, &series, &fleet, day, Task::RlAdn).expect("plan"))
    });
    group.finish();
}

criterion_group!(benches, bench_ess);
