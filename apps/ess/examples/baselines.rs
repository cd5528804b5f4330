//! The MPC base and the perfect-foresight oracle on the first test days, with timings:
//! `cargo run --release -p ess --example baselines [DAYS]`.

use std::sync::Arc;
use std::time::Instant;

use ess::data::{feeder, Series};
use ess::env::{DayOrder, EssEnv};
use ess::evaluate::play_day;
use ess::fleet::Fleet;
use ess::policy::{dispatcher, oracle_plan, Forecast, Mpc, PlanPolicy};
use ess::task::Task;
use rdrl::ConstantBase;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args().nth(1).map_or(Ok(5), |a| a.parse())?;
    let net = feeder()?;
    let series = Arc::new(Series::embedded(&net)?);
    let fleet = Fleet::rl_adn();
    let days: Vec<usize> = series.test.iter().copied().take(n).collect();
    let mut env = EssEnv::new(
        &net,
        Arc::clone(&series),
        fleet.clone(),
        days.clone(),
        DayOrder::InOrder,
    )?;
    let mut idle = ConstantBase::new(vec![0.0; 5]);
    let mut mpc = Mpc::new(
        &net,
        &fleet,
        Arc::clone(&series),
        Forecast::TrainingMean,
        Task::RlAdn,
    )?;
    let mut perfect = Mpc::new(
        &net,
        &fleet,
        Arc::clone(&series),
        Forecast::Perfect,
        Task::RlAdn,
    )?;
    let disp = dispatcher(&net, &fleet)?;
    println!(
        "date        idle_viol  mpc_eur  mpc_pen  mpcP_eur  oracle_eur  oracle_pen  socp_obj  gap"
    );
    let (mut t_mpc, mut t_oracle) = (0.0, 0.0);
    for &d in &days {
        let i = play_day(&mut env, &mut idle, d)?;
        let t0 = Instant::now();
        let m = play_day(&mut env, &mut mpc, d)?;
        t_mpc += t0.elapsed().as_secs_f64();
        let p = play_day(&mut env, &mut perfect, d)?;
        let t0 = Instant::now();
        let plan = oracle_plan(&disp, &series, &fleet, d, Task::RlAdn)?;
        t_oracle += t0.elapsed().as_secs_f64();
        let o = play_day(&mut env, &mut PlanPolicy::new(&plan), d)?;
        println!(
            "{}  {:9}  {:7.2}  {:7.3}  {:8.2}  {:10.2}  {:10.3}  {:8.2}  {:.1e}",
            i.date,
            i.violation_steps,
            m.saving_eur,
            m.voltage_penalty,
            p.saving_eur,
            o.saving_eur,
            o.voltage_penalty,
            -plan.objective,
            plan.cone_gap_pu
        );
    }
    println!(
        "MPC {:.2} ms per step (96 LPs a day); oracle {:.0} ms per day",
        1e3 * t_mpc / (96.0 * days.len() as f64),
        1e3 * t_oracle / days.len() as f64
    );
    Ok(())
}
