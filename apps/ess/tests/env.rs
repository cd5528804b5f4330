//! The environment against independent computations: state-of-charge limits, the reward
//! recomputed from the AC results, determinism and resume.

use std::sync::Arc;

use ess::data::{feeder, Series, DT_H, SLOTS};
use ess::env::{voltage_penalty, DayOrder, EssEnv};
use ess::fleet::Fleet;
use ess::policy::{Forecast, Mpc};
use ess::task::Task;
use grid::pf::{Injections, PfOptions, PowerFlow};
use rand::{Rng, SeedableRng};
use rdrl::{BaseInput, BasePolicy, Checkpoint, Environment, SeededRng};

fn setup() -> (grid::network::Network, Arc<Series>) {
    let net = feeder().unwrap();
    let series = Arc::new(Series::embedded(&net).unwrap());
    (net, series)
}

#[test]
fn the_state_of_charge_never_leaves_its_limits_whatever_the_action() {
    let (net, series) = setup();
    let pool = series.train.clone();
    let mut env = EssEnv::new(&net, series, Fleet::rl_adn(), pool, DayOrder::Random).unwrap();
    let e = env.step(&[0.0; 5]).unwrap_err();
    assert!(e.to_string().contains("reset first"), "{e}");
    let mut rng = SeededRng::seed_from_u64(7);
    env.reset(Some(3)).unwrap();
    for _ in 0..2 * SLOTS {
        // Anything, far outside the box included.
        let a: Vec<f32> = (0..5).map(|_| rng.gen_range(-2000.0f32..2000.0)).collect();
        let st = env.step(&a).unwrap();
        for (b, e) in env.fleet().batteries().iter().zip(&env.state().energy_kwh) {
            let soc = e / b.capacity_kwh;
            assert!((b.soc_min..=b.soc_max).contains(&soc), "soc {soc}");
        }
        if st.status.is_done() {
            env.reset(None).unwrap();
        }
    }
}

#[test]
fn the_reward_equals_a_recomputation_from_an_independent_power_flow() {
    let (net, series) = setup();
    let day = series.test[3];
    let mut env = EssEnv::new(
        &net,
        Arc::clone(&series),
        Fleet::rl_adn(),
        vec![day],
        DayOrder::InOrder,
    )
    .unwrap();
    env.reset(Some(0)).unwrap();
    let buses = env.battery_buses().to_vec();
    let mut pf = PowerFlow::new(&net).unwrap();
    let mut rng = SeededRng::seed_from_u64(1);
    let mut energy = Fleet::rl_adn().start_energy_kwh();
    for t in 0..SLOTS {
        let a: Vec<f32> = (0..5).map(|_| rng.gen_range(-300.0f32..300.0)).collect();
        let b = env.action_bounds().clone();
        let st = env.step(&a).unwrap();
        // Independently: clamp, two cold power flows (with and without), the formulas. The
        // environment warm-starts its Newton steps, so the two agree to its tolerance
        // (1e-8 p.u. of mismatch: about 1e-7 € at 50 €/MWh over 15 minutes).
        let p: Vec<f64> = (0..5)
            .map(|i| a[i].clamp(b.lo()[i], b.hi()[i]) as f64)
            .collect();
        let load0 = &series.days[day].net_load_mw[t];
        let mut load = load0.clone();
        for (k, &bus) in buses.iter().enumerate() {
            load[bus] += p[k] / 1000.0;
        }
        let flow = |pf: &mut PowerFlow, l: &[f64]| {
            let inj = Injections {
                p_pu: l.iter().map(|x| -x).collect(),
                q_pu: vec![0.0; l.len()],
            };
            pf.solve_cold(&inj, &PfOptions::default()).unwrap()
        };
        let with = flow(&mut pf, &load);
        let without = flow(&mut pf, load0);
        let saving = series.days[day].price[t] * DT_H * (without.p_inj_pu[0] - with.p_inj_pu[0]);
        let pen: f64 = buses
            .iter()
            .map(|&b| 100.0 * (0.05 - (1.0 - with.vm_pu[b]).abs()).min(0.0))
            .sum();
        assert!(
            (st.reward[0] - saving).abs() < 1e-6,
            "slot {t}: {} vs {saving}",
            st.reward[0]
        );
        assert!((st.reward[1] - pen).abs() < 1e-6, "slot {t}");
        assert!((voltage_penalty(buses.iter().map(|&b| with.vm_pu[b])) - pen).abs() < 1e-12);
        for k in 0..5 {
            energy[k] += p[k] * DT_H;
            assert!((env.state().energy_kwh[k] - energy[k]).abs() < 1e-9);
        }
        assert_eq!(st.status.is_done(), t == SLOTS - 1);
    }
}

#[test]
fn same_seed_same_days_and_a_restored_state_continues_exactly() {
    let (net, series) = setup();
    let pool = series.train.clone();
    let run = |cut: Option<usize>| {
        let mut env = EssEnv::new(
            &net,
            Arc::clone(&series),
            Fleet::rl_adn(),
            pool.clone(),
            DayOrder::Random,
        )
        .unwrap();
        let mut obs = env.reset(Some(11)).unwrap();
        let mut out = Vec::new();
        for t in 0..250 {
            if Some(t) == cut {
                let mut ck = Checkpoint::default();
                env.save_state("env", &mut ck).unwrap();
                let bytes = ck.to_bytes().unwrap();
                env = EssEnv::new(
                    &net,
                    Arc::clone(&series),
                    Fleet::rl_adn(),
                    pool.clone(),
                    DayOrder::Random,
                )
                .unwrap();
                env.load_state("env", &Checkpoint::from_bytes(&bytes).unwrap())
                    .unwrap();
            }
            let a = [100.0 * (t as f32).sin(), -150.0, 50.0, 0.0, 300.0];
            let st = env.step(&a).unwrap();
            out.push((obs.clone(), st.reward.clone()));
            obs = if st.status.is_done() {
                env.reset(None).unwrap()
            } else {
                st.obs
            };
        }
        out
    };
    let whole = run(None);
    assert_eq!(whole, run(None));
    assert_eq!(whole, run(Some(130)), "resumed mid-day");
    assert_eq!(whole, run(Some(192)), "resumed at a day boundary");
}

#[test]
fn the_mpc_plan_is_feasible_on_its_own_model_and_its_first_action_within_bounds() {
    let (net, series) = setup();
    let fleet = Fleet::rl_adn();
    let mpc = Mpc::new(
        &net,
        &fleet,
        Arc::clone(&series),
        Forecast::TrainingMean,
        Task::RlAdn,
    )
    .unwrap();
    let day = series.test[0];
    let energy = vec![450.0, 200.0, 800.0, 600.0, 333.0];
    let plan = mpc.plan(day, 40, &energy).unwrap();
    assert_eq!(plan.power_mw.len(), SLOTS - 40);
    let mut e = energy.clone();
    for (t, p) in plan.power_mw.iter().enumerate() {
        for k in 0..5 {
            assert!(p[k].abs() <= 0.3 + 1e-7, "{p:?}");
            e[k] += p[k] * 1000.0 * DT_H;
            assert!(
                (200.0 - 1e-4..=800.0 + 1e-4).contains(&e[k]),
                "t {t}: {e:?}"
            );
            assert!((plan.energy_mwh[t][k] * 1000.0 - e[k]).abs() < 1e-5);
        }
    }
    let bounds = fleet.bounds(&energy);
    let mut base = mpc.clone();
    let mut env = EssEnv::new(
        &net,
        Arc::clone(&series),
        fleet,
        vec![day],
        DayOrder::InOrder,
    )
    .unwrap();
    let obs = env.reset(Some(0)).unwrap();
    let mut a = [0.0f32; 5];
    base.base_action(&BaseInput::from_env(&env, &obs), &mut a)
        .unwrap();
    let start = Fleet::rl_adn().bounds(&Fleet::rl_adn().start_energy_kwh());
    assert!(
        a.iter().zip(start.lo()).all(|(x, l)| *x >= l - 1e-3),
        "{a:?}"
    );
    assert!(
        a.iter().zip(start.hi()).all(|(x, h)| *x <= h + 1e-3),
        "{a:?}"
    );
    let _ = bounds;
}

#[test]
fn a_day_ahead_day_ends_at_its_start_energy_whatever_the_actions_and_sees_the_day_prices() {
    let (net, series) = setup();
    let pool = series.train.clone();
    let fleet = Fleet::rl_adn();
    let start = fleet.start_energy_kwh();
    let mut env = EssEnv::new(
        &net,
        Arc::clone(&series),
        fleet.clone(),
        pool,
        DayOrder::Random,
    )
    .unwrap()
    .with_task(Task::DayAhead);
    assert_eq!(env.observation_dim(), 45 + 24);
    let mut rng = SeededRng::seed_from_u64(5);
    for day in 0..3 {
        let mut obs = env.reset(Some(day)).unwrap();
        let d = &series.days[env.state().day];
        for t in 0..SLOTS {
            assert_eq!(obs.len(), 69);
            // The j-th look-ahead value is the price of slot t + 4 j (÷ 100), 0 past the day.
            for j in 1..=24 {
                let want = d.price.get(t + 4 * j).map_or(0.0, |p| (p / 100.0) as f32);
                assert_eq!(obs[44 + j], want, "slot {t}, hour {j}");
            }
            // Anything, far outside the box included: full power, either way, by day 0's
            // halves, random on the others.
            let a: Vec<f32> = (0..5)
                .map(|_| match day {
                    0 if t < 48 => 2000.0,
                    0 => -2000.0,
                    _ => rng.gen_range(-2000.0f32..2000.0),
                })
                .collect();
            let st = env.step(&a).unwrap();
            obs = st.obs;
        }
        for (e, s) in env.state().energy_kwh.iter().zip(&start) {
            // To 1 Wh: the last step's slack and the `f32` rounding of the actions.
            assert!(
                (e - s).abs() <= 1e-3,
                "day {day}: ended at {e} kWh, started {s}"
            );
        }
    }
    // The day-ahead MPC plans to end at the start energy from any state it can return from.
    let mpc = Mpc::new(
        &net,
        &fleet,
        Arc::clone(&series),
        Forecast::DayAheadPrice,
        Task::DayAhead,
    )
    .unwrap();
    let energy = vec![450.0, 200.0, 800.0, 600.0, 333.0];
    let plan = mpc.plan(series.test[0], 40, &energy).unwrap();
    for (k, s) in start.iter().enumerate() {
        let end = plan.energy_mwh.last().unwrap()[k] * 1000.0;
        assert!((end - s).abs() < 1e-4, "battery {k} ends at {end}");
    }
}
