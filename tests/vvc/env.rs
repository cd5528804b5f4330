//! The environment contract: sizes, rewards equal to independent power flows, seeded
//! determinism, evaluation without advancing, typed errors.

use std::sync::Arc;

use rdrl::Environment;
use vvc::case::load_case;
use vvc::device::{injections, DeviceSet};
use vvc::environment::{EnvConfig, EnvError, VvcEnv};
use vvc::network::Network;
use vvc::opf::OpfConfig;
use vvc::pf::{PfOptions, PowerFlow};
use vvc::profile::{draw_scenario, Profile, ScenarioConfig};

fn setup(case: &str) -> (Network, DeviceSet) {
    let net = Network::from_case(&load_case(case).unwrap()).unwrap();
    let devices = DeviceSet::paper_default(&net).unwrap().unwrap();
    (net, devices)
}

fn env(case: &str, seed: u64) -> VvcEnv {
    let (net, devices) = setup(case);
    let cfg = EnvConfig {
        first_day: 0,
        days: 2,
        scenario: None,
    };
    VvcEnv::new(
        &net,
        &devices,
        &OpfConfig::default(),
        Arc::new(Profile::embedded().unwrap()),
        &cfg,
        seed,
    )
    .unwrap()
}

#[test]
fn sizes_bounds_and_reward_spec() {
    for (case, n, m) in [
        ("case33bw", 33, 4),
        ("case69", 69, 5),
        ("case118zh", 118, 10),
    ] {
        let e = env(case, 0);
        assert_eq!(
            e.observation_dim(),
            3 * n + m,
            "{case}: (P, Q, V) of every bus and Q of every device"
        );
        assert_eq!(e.action_space().dim(), m);
        assert!(e
            .action_space()
            .lo()
            .iter()
            .all(|&l| (l + 2.0).abs() < 1e-6));
        assert!(e
            .action_space()
            .hi()
            .iter()
            .all(|&h| (h - 2.0).abs() < 1e-6));
        let spec = e.reward_spec();
        let names: Vec<&str> = spec.components().iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["loss", "violation"]);
        assert_eq!(spec.weights(), vec![1.0, 50.0]);
        assert_eq!(e.episode_steps(), 192);
    }
}

#[test]
fn rewards_are_the_power_flow_of_the_executed_action() {
    let (net, devices) = setup("case33bw");
    let profile = Profile::embedded().unwrap();
    let mut e = env("case33bw", 5);
    let obs = e.reset(Some(5)).unwrap();
    let mut pf = PowerFlow::new(&net).unwrap();
    // The first state: scenario of step 0, devices at zero.
    let s0 = draw_scenario(&profile, &ScenarioConfig::paper("case33bw"), 5, 0, 33, 3);
    let sol0 = pf
        .solve(
            &injections(&net, &devices, &s0, &[0.0; 4]).unwrap(),
            &PfOptions::default(),
        )
        .unwrap();
    for i in 0..33 {
        assert!(
            (obs[2 * 33 + i] as f64 - sol0.vm_pu[i]).abs() < 1e-6,
            "V of bus {i}"
        );
        assert!(
            (obs[i] as f64 - sol0.p_inj_pu[i] * 10.0).abs() < 1e-5,
            "P of bus {i}"
        );
    }
    let q = [0.5f32, -0.3, 1.2, 2.7]; // the last is outside the box and is clipped to 2
    let step = e.step(&q).unwrap();
    let sol = pf
        .solve(
            &injections(
                &net,
                &devices,
                &s0,
                &[0.5, -0.3, 1.2, 2.0].map(|x: f32| x as f64),
            )
            .unwrap(),
            &PfOptions::default(),
        )
        .unwrap();
    assert!(
        (step.reward[0] + sol.p_loss_pu * 10.0).abs() < 1e-9,
        "r_p = -loss in MW"
    );
    assert!((step.reward[1] + sol.voltage_violation(0.95, 1.05)).abs() < 1e-9);
    assert_eq!(
        &step.obs[99..],
        &[0.5, -0.3, 1.2, 2.0],
        "the next state shows the executed Q"
    );
    assert!(step.obs.iter().all(|x| x.is_finite()));
}

#[test]
fn seeded_determinism_and_evaluation_does_not_advance() {
    let actions = [
        [0.1f32, 0.2, -0.4, 1.0],
        [1.5, -1.0, 0.0, 0.3],
        [0.0, 0.0, 0.7, -2.0],
    ];
    let play = |seed: u64, test: bool| {
        let mut e = env("case69", seed);
        let mut out = vec![e.reset(None).unwrap()];
        for a in actions {
            let a = [a[0], a[1], a[2], a[3], 0.5];
            if test {
                e.evaluate(&[2.0; 5]).unwrap();
            }
            let s = e.step(&a).unwrap();
            out.push(s.obs);
            out.push(s.reward.iter().map(|&r| r as f32).collect());
        }
        out
    };
    let a = play(1, false);
    assert_eq!(a, play(1, false), "same seed, same numbers");
    assert_ne!(a, play(2, false), "another seed draws other scenarios");
    let b = play(1, true);
    for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
        assert!(
            (x - y).abs() < 1e-6,
            "testing an action on the same state does not change the episode"
        );
    }
}

#[test]
fn bad_actions_are_typed_errors_with_the_step() {
    let mut e = env("case33bw", 0);
    e.reset(None).unwrap();
    e.step(&[0.0; 4]).unwrap();
    match e.step(&[0.0, f32::NAN, 0.0, 0.0]) {
        Err(EnvError::Action { step, message }) => {
            assert_eq!((step, message.contains("device 1")), (1, true))
        }
        other => panic!(
            "expected an action error, got {:?}",
            other.map(|s| s.reward)
        ),
    }
    assert!(matches!(
        e.step(&[0.0; 3]),
        Err(EnvError::Action { step: 1, .. })
    ));
    let (net, devices) = setup("case33bw");
    let cfg = EnvConfig {
        first_day: 400,
        days: 5,
        scenario: None,
    };
    let err = VvcEnv::new(
        &net,
        &devices,
        &OpfConfig::default(),
        Arc::new(Profile::embedded().unwrap()),
        &cfg,
        0,
    );
    assert!(matches!(err, Err(EnvError::Config(ref m)) if m.contains("401 days")));
}

/// `ModelBase` is a function of its input: it plans on the scenario the environment
/// publishes as its context, so the same input gives the same action offline, from a
/// copy of the context, as online; an input without that context is a typed error.
#[test]
fn the_model_base_reads_the_scenario_from_the_context() {
    use rdrl::{BaseInput, BasePolicy};
    use vvc::environment::{Current, ModelBase, ModelBaseError};
    use vvc::opf::ModelBasedPolicy;
    let (net, devices) = setup("case33bw");
    let mut e = env("case33bw", 4);
    let mut base = ModelBase::new(
        ModelBasedPolicy::mbo(&net, &devices, &OpfConfig::default()).unwrap(),
        None,
    );
    let mut obs = e.reset(Some(4)).unwrap();
    let m = e.action_space().dim();
    let mut recorded: Vec<(Current, Vec<f32>, Vec<f32>)> = Vec::new();
    for _ in 0..3 {
        let mut a = vec![0.0f32; m];
        base.base_action(&BaseInput::from_env(&e, &obs), &mut a)
            .unwrap();
        recorded.push((e.current().clone(), obs.clone(), a.clone()));
        obs = e.step(&a).unwrap().obs;
    }
    // Offline, in reverse order, from copies of the contexts: the same actions, bit for bit.
    let space = e.action_space().clone();
    for (current, obs, online) in recorded.iter().rev() {
        let mut a = vec![0.0f32; m];
        let input = BaseInput {
            obs,
            context: current,
            bounds: &space,
        };
        base.base_action(&input, &mut a).unwrap();
        assert_eq!(&a, online, "step {}", current.step);
    }
    // The scenarios differ step to step, and so do the actions.
    assert_ne!(recorded[0].2, recorded[2].2);
    let err = base
        .base_action(&BaseInput::new(&recorded[0].1, &space), &mut vec![0.0; m])
        .unwrap_err();
    assert!(matches!(err, ModelBaseError::Context(_)), "{err}");
    assert!(err.to_string().contains("Current"), "{err}");
}

/// The IEEE 1547-2018 Category B curve at its corners and between them, and the droop
/// base reading each device's own bus voltage from the observation.
#[test]
fn the_droop_base_follows_the_ieee_1547_curve() {
    use rdrl::{BaseInput, BasePolicy};
    use vvc::environment::{DroopBase, VoltVarCurve};
    let c = VoltVarCurve::ieee1547_category_b();
    for (v, q) in [
        (0.85, 0.44),
        (0.92, 0.44),
        (0.95, 0.22),
        (0.98, 0.0),
        (1.0, 0.0),
        (1.02, 0.0),
        (1.05, -0.22),
        (1.08, -0.44),
        (1.2, -0.44),
    ] {
        assert!(
            (c.q_per_s(v) - q).abs() < 1e-12,
            "Q({v}) = {} not {q}",
            c.q_per_s(v)
        );
    }
    let mut bad = c;
    bad.v_pu = [0.98, 0.92, 1.02, 1.08];
    assert!(bad.validate().unwrap_err().contains("V1 < V2"));
    bad = c;
    bad.q_per_s[0] = 1.5;
    assert!(bad.validate().is_err());

    // case33bw: IB-ERs (S = 2.5 MVA, |Q| ≤ 2) and an SVG (S = |Q| ≤ 2 MVAr).
    let (net, devices) = setup("case33bw");
    let n = net.n_bus();
    let mut base = DroopBase::new(c, n, &devices).unwrap();
    let m = devices.len();
    let mut obs = vec![1.0f32; 3 * n + m];
    for (k, &i) in devices.bus_indices().iter().enumerate() {
        obs[2 * n + i] = [0.90, 0.95, 1.05, 1.10][k % 4];
    }
    let mut q = vec![0.0f32; m];
    let e = env("case33bw", 0);
    base.base_action(&BaseInput::new(&obs, e.action_space()), &mut q)
        .unwrap();
    for (k, d) in devices.devices().iter().enumerate() {
        let s = (d.q_max_mvar.powi(2) + d.p_max_mw.powi(2)).sqrt();
        let want = (s * [0.44, 0.22, -0.22, -0.44][k % 4]).clamp(-d.q_max_mvar, d.q_max_mvar);
        assert!(
            (f64::from(q[k]) - want).abs() < 1e-5,
            "device {k}: {} vs {want}",
            q[k]
        );
    }
    let ib_er = devices
        .devices()
        .iter()
        .position(|d| d.p_max_mw > 0.0)
        .unwrap();
    assert!((s_of(&devices, ib_er) - 2.5).abs() < 1e-12);
}

fn s_of(devices: &DeviceSet, k: usize) -> f64 {
    let d = devices.devices()[k];
    (d.q_max_mvar.powi(2) + d.p_max_mw.powi(2)).sqrt()
}
