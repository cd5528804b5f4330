//! OPF tests: the 33-bus reference optimum, exactness of the relaxation in ordinary
//! operation, detection and repair of inexactness under DER overvoltage, optimality
//! against a local AC search, AMBO vs MBO, device bounds, soft vs hard band, and the
//! typed errors.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use vvc::case::load_case;
use vvc::device::{
    injections, paper_default_devices, Device, DeviceError, DeviceKind, DeviceSet, Scenario,
};
use vvc::network::{Network, NetworkError};
use vvc::opf::{
    local_ac_search, AcEvaluator, BandMode, ModelBasedPolicy, Opf, OpfConfig, OpfError,
    SearchOptions, SolutionPath,
};

const CASES: [&str; 3] = ["case33bw", "case69", "case118zh"];

fn setup(name: &str) -> (Network, DeviceSet) {
    let net = Network::from_case(&load_case(name).expect("embedded case")).expect("valid");
    let devices = DeviceSet::paper_default(&net)
        .expect("paper placement")
        .expect("valid devices");
    (net, devices)
}

/// Loads at `level` × U(0.9, 1.1) per bus and IB-ERs at `der` × U(0.9, 1.1) MW: the
/// paper's level-times-noise pattern, seeded.
fn noisy(net: &Network, devices: &DeviceSet, level: f64, der: f64, seed: u64) -> Scenario {
    let mut rng = StdRng::seed_from_u64(seed);
    Scenario {
        load_multiplier: (0..net.n_bus())
            .map(|_| level * rng.gen_range(0.9..1.1))
            .collect(),
        der_p_mw: (0..devices.n_ib_er())
            .map(|_| der * rng.gen_range(0.9..1.1))
            .collect(),
    }
}

/// Ordinary operation inside the paper's ranges: loads 0.8–1.2 × nominal, IB-ERs 0–1.5 MW.
fn ordinary_scenarios(net: &Network, devices: &DeviceSet) -> Vec<Scenario> {
    let mut v = vec![Scenario::nominal(net, devices)];
    for (k, (level, der)) in [(0.8, 1.4), (1.0, 0.7), (1.2, 0.0), (0.85, 1.2)]
        .into_iter()
        .enumerate()
    {
        v.push(noisy(net, devices, level, der, 17 + k as u64));
    }
    v
}

fn stress(net: &Network, devices: &DeviceSet) -> Scenario {
    Scenario::uniform(net, devices, 0.3, 4.5)
}

#[test]
fn mbo_reaches_the_33_bus_reference_optimum() {
    let (net, devices) = setup("case33bw");
    let mut mbo = ModelBasedPolicy::mbo(&net, &devices, &OpfConfig::default()).unwrap();
    let out = mbo
        .act_and_evaluate(&Scenario::nominal(&net, &devices))
        .unwrap();
    // pandapower's interior-point OPF (checked with SLSQP): 148.04 kW at Vmin = 0.95.
    assert!(out.ac.loss_kw <= 148.04 + 0.5, "loss {}", out.ac.loss_kw);
    assert!(out.ac.loss_kw >= 148.04 - 0.5, "loss {}", out.ac.loss_kw);
    assert!(out.ac.vmin_pu >= 0.95 - 1e-6, "vmin {}", out.ac.vmin_pu);
    assert!(out.ac.violation <= 1e-6);
    assert_eq!(out.solution.path, SolutionPath::Exact);
    assert!((out.ac.loss_kw - out.solution.model_loss_kw).abs() <= 1e-3);
}

#[test]
fn relaxation_is_exact_in_ordinary_operation() {
    let config = OpfConfig::default();
    for name in CASES {
        let (net, devices) = setup(name);
        let mut opf = Opf::new(&net, &devices, &config).unwrap();
        let mut ac = AcEvaluator::new(&net, &devices, &config).unwrap();
        for sc in ordinary_scenarios(&net, &devices) {
            let sol = opf.solve(&sc).unwrap();
            assert_eq!(sol.path, SolutionPath::Exact, "{name}");
            assert!(
                sol.fictitious_loss_kw.abs() <= 1e-3,
                "{name}: fictitious loss {} kW",
                sol.fictitious_loss_kw
            );
            let e = ac.evaluate(&sc, &sol.q_mvar).unwrap();
            assert!(
                (e.loss_kw - sol.model_loss_kw).abs() <= 1e-3,
                "{name}: AC loss {} kW vs model {} kW",
                e.loss_kw,
                sol.model_loss_kw
            );
        }
    }
}

#[test]
fn overvoltage_stress_is_detected_and_repaired() {
    let config = OpfConfig::default();
    let (net, devices) = setup("case33bw");
    let sc = stress(&net, &devices);
    let mut opf = Opf::new(&net, &devices, &config).unwrap();
    let mut ac = AcEvaluator::new(&net, &devices, &config).unwrap();

    let relaxed = opf.solve_relaxed(&sc).unwrap();
    assert!(
        relaxed.fictitious_loss_kw > 10.0,
        "the plain relaxation should be inexact here: {} kW",
        relaxed.fictitious_loss_kw
    );
    let relaxed_ac = ac.evaluate(&sc, &relaxed.q_mvar).unwrap();

    let sol = opf.solve(&sc).unwrap();
    assert!(
        matches!(sol.path, SolutionPath::Repaired { .. }),
        "{:?}",
        sol.path
    );
    assert!(sol.relaxed_fictitious_loss_kw > 10.0);
    assert!(sol.fictitious_loss_kw.abs() <= 1e-3);
    let repaired_ac = ac.evaluate(&sc, &sol.q_mvar).unwrap();
    assert!(repaired_ac.objective_mw < 0.6 * relaxed_ac.objective_mw);

    let search = local_ac_search(&mut ac, &sc, &sol.q_mvar, &SearchOptions::default()).unwrap();
    assert!(
        repaired_ac.objective_mw <= 1.01 * search.evaluation.objective_mw,
        "repaired {} MW vs local search {} MW",
        repaired_ac.objective_mw,
        search.evaluation.objective_mw
    );
}

#[test]
fn mbo_is_not_beaten_by_a_local_ac_search() {
    let config = OpfConfig::default();
    let opts = SearchOptions {
        initial_step_mvar: 0.02,
        ..SearchOptions::default()
    };
    for name in CASES {
        let (net, devices) = setup(name);
        let mut mbo = ModelBasedPolicy::mbo(&net, &devices, &config).unwrap();
        let scenarios = ordinary_scenarios(&net, &devices);
        let picked: &[Scenario] = if name == "case118zh" {
            &scenarios[..2]
        } else {
            &scenarios[..]
        };
        for sc in picked {
            let out = mbo.act_and_evaluate(sc).unwrap();
            let s = local_ac_search(mbo.evaluator_mut(), sc, &out.solution.q_mvar, &opts).unwrap();
            assert!(
                s.evaluation.objective_mw >= out.ac.objective_mw - 1e-6,
                "{name}: local search {} MW beats MBO {} MW",
                s.evaluation.objective_mw,
                out.ac.objective_mw
            );
        }
    }
}

#[test]
fn ambo_is_never_better_than_mbo_on_the_true_network() {
    let config = OpfConfig::default();
    for name in CASES {
        let (net, devices) = setup(name);
        let mut mbo = ModelBasedPolicy::mbo(&net, &devices, &config).unwrap();
        let mut ambo = ModelBasedPolicy::ambo(&net, &devices, &config).unwrap();
        for sc in ordinary_scenarios(&net, &devices) {
            let m = mbo.act_and_evaluate(&sc).unwrap();
            let a = ambo.act_and_evaluate(&sc).unwrap();
            assert!(
                a.ac.objective_mw >= m.ac.objective_mw - 1e-7,
                "{name}: AMBO {} MW better than MBO {} MW",
                a.ac.objective_mw,
                m.ac.objective_mw
            );
        }
    }
}

#[test]
fn solutions_respect_device_bounds() {
    let config = OpfConfig::default();
    for name in CASES {
        let (net, devices) = setup(name);
        let bounds = devices.q_bounds_mvar();
        let mut mbo = ModelBasedPolicy::mbo(&net, &devices, &config).unwrap();
        let mut ambo = ModelBasedPolicy::ambo(&net, &devices, &config).unwrap();
        let mut scenarios = ordinary_scenarios(&net, &devices);
        scenarios.push(Scenario::uniform(&net, &devices, 0.3, 3.0));
        for sc in &scenarios {
            for q in [mbo.act(sc).unwrap().q_mvar, ambo.act(sc).unwrap().q_mvar] {
                for (v, (lo, hi)) in q.iter().zip(&bounds) {
                    assert!(*v >= lo - 1e-7 && *v <= hi + 1e-7, "{name}: {v} outside");
                }
            }
        }
    }
}

#[test]
fn soft_band_matches_hard_band_when_feasible() {
    let soft = OpfConfig::default();
    let hard = OpfConfig {
        band: BandMode::Hard,
        ..OpfConfig::default()
    };
    for name in ["case33bw", "case69"] {
        let (net, devices) = setup(name);
        let mut s_opf = Opf::new(&net, &devices, &soft).unwrap();
        let mut h_opf = Opf::new(&net, &devices, &hard).unwrap();
        let mut feasible = 0;
        for sc in ordinary_scenarios(&net, &devices) {
            let s = s_opf.solve(&sc).unwrap();
            match h_opf.solve(&sc) {
                Ok(h) => {
                    feasible += 1;
                    assert!(s.model_violation <= 1e-6, "{name}: {}", s.model_violation);
                    assert!(
                        (s.model_loss_kw - h.model_loss_kw).abs() <= 1e-3,
                        "{name}: soft {} kW vs hard {} kW",
                        s.model_loss_kw,
                        h.model_loss_kw
                    );
                    let dq = s
                        .q_mvar
                        .iter()
                        .zip(&h.q_mvar)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    assert!(dq <= 1e-3, "{name}: soft and hard Q differ by {dq} MVAr");
                }
                // Infeasible hard band: the soft band must then have some violation.
                Err(OpfError::Solver { status, .. }) if status == "PrimalInfeasible" => {
                    assert!(s.model_violation > 1e-6, "{name}: {}", s.model_violation)
                }
                Err(e) => panic!("{name}: {e}"),
            }
        }
        assert!(feasible >= 3, "{name}: only {feasible} feasible scenarios");
    }
    // The 118-bus feeder at nominal load cannot reach 0.95 p.u. with its devices: the
    // hard band fails with a typed error, the soft band gives the least violation.
    let (net, devices) = setup("case118zh");
    let sc = Scenario::nominal(&net, &devices);
    let err = Opf::new(&net, &devices, &hard)
        .unwrap()
        .solve(&sc)
        .unwrap_err();
    assert!(
        matches!(err, OpfError::Solver { ref status, .. } if status.contains("Infeasible")),
        "{err}"
    );
    let s = Opf::new(&net, &devices, &soft).unwrap().solve(&sc).unwrap();
    assert!(s.model_violation > 0.01);
}

#[test]
fn non_radial_network_is_refused_naming_the_loop() {
    let (mut net, devices) = setup("case33bw");
    let tie = net
        .branches
        .iter()
        .position(|b| !b.in_service)
        .expect("case33bw has tie switches");
    net.branches[tie].in_service = true;
    let err = Opf::new(&net, &devices, &OpfConfig::default())
        .err()
        .expect("must fail");
    match &err {
        OpfError::Network(NetworkError::Loop { loop_buses, .. }) => {
            assert!(loop_buses.len() >= 3)
        }
        other => panic!("wrong error {other}"),
    }
    assert!(err.to_string().contains("not radial"), "{err}");
}

#[test]
fn scenarios_of_the_wrong_shape_are_errors() {
    let (net, devices) = setup("case33bw");
    let mut opf = Opf::new(&net, &devices, &OpfConfig::default()).unwrap();
    let mut sc = Scenario::nominal(&net, &devices);
    sc.load_multiplier.pop();
    assert_eq!(
        opf.solve(&sc).unwrap_err(),
        OpfError::Device(DeviceError::ScenarioLength {
            field: "load_multiplier",
            expected: 33,
            got: 32
        })
    );
    let mut sc = Scenario::nominal(&net, &devices);
    sc.der_p_mw[2] = f64::NAN;
    assert!(matches!(
        opf.solve(&sc).unwrap_err(),
        OpfError::Device(DeviceError::ScenarioNonFinite {
            field: "der_p_mw",
            index: 2,
            ..
        })
    ));
    let sc: Result<Scenario, _> =
        serde_json::from_str(r#"{"load_multiplier": [1.0], "der_p_mw": [], "extra": 1}"#);
    assert!(sc.is_err());
}

#[test]
fn solver_trouble_is_a_typed_error() {
    let (net, devices) = setup("case33bw");
    let mut config = OpfConfig::default();
    config.solver.max_iter = 2;
    let err = Opf::new(&net, &devices, &config)
        .unwrap()
        .solve(&Scenario::nominal(&net, &devices))
        .unwrap_err();
    assert!(
        matches!(err, OpfError::Solver { ref status, stage: "relaxed", .. } if status == "MaxIterations"),
        "{err}"
    );
    let bad = OpfConfig {
        v_min: 1.1,
        ..OpfConfig::default()
    };
    assert!(matches!(bad.validate(), Err(OpfError::Config(_))));
}

#[test]
fn paper_devices_and_injection_convention() {
    let d = paper_default_devices("case33bw").unwrap();
    let buses: Vec<usize> = d.iter().map(|d| d.bus_number).collect();
    assert_eq!(buses, [18, 22, 25, 33]);
    assert!(d.iter().all(|d| (d.q_max_mvar - 2.0).abs() < 1e-12));
    assert_eq!(paper_default_devices("case69").unwrap().len(), 5);
    let d118 = paper_default_devices("case118zh").unwrap();
    assert_eq!(d118.iter().filter(|d| d.kind == DeviceKind::Svg).count(), 2);
    assert_eq!(d118[0].bus_number, 34);

    let (net, devices) = setup("case33bw");
    let sc = Scenario {
        load_multiplier: vec![0.5; 33],
        der_p_mw: vec![1.0, 0.0, 0.0],
    };
    let inj = injections(&net, &devices, &sc, &[0.2, 0.0, 0.0, -0.3]).unwrap();
    let i18 = net.bus_index(18).unwrap();
    let i33 = net.bus_index(33).unwrap();
    let base = net.base_mva;
    assert!((inj.p_pu[i18] - (1.0 / base - 0.5 * net.load_p_pu[i18])).abs() < 1e-15);
    assert!((inj.q_pu[i18] - (0.2 / base - 0.5 * net.load_q_pu[i18])).abs() < 1e-15);
    assert!((inj.p_pu[i33] + 0.5 * net.load_p_pu[i33]).abs() < 1e-15);
    assert!((inj.q_pu[i33] - (-0.3 / base - 0.5 * net.load_q_pu[i33])).abs() < 1e-15);

    let err = DeviceSet::for_network(&net, &[Device::paper_svg(99)]).unwrap_err();
    assert!(matches!(
        err,
        DeviceError::UnknownBus { bus_number: 99, .. }
    ));
    let err = DeviceSet::for_network(&net, &[Device::paper_svg(1)]).unwrap_err();
    assert!(matches!(err, DeviceError::NotPqBus { bus_number: 1, .. }));
}

#[test]
fn failed_repair_falls_back_to_the_linear_upper_band() {
    let (net, devices) = setup("case33bw");
    // One Newton step cannot converge, so every repair power flow fails.
    let mut config = OpfConfig::default();
    config.pf.max_iterations = 1;
    let sc = stress(&net, &devices);
    let sol = Opf::new(&net, &devices, &config)
        .unwrap()
        .solve(&sc)
        .unwrap();
    assert_eq!(sol.path, SolutionPath::LinearFallback);
    assert!(sol.relaxed_fictitious_loss_kw > 10.0);
    assert!(sol.fictitious_loss_kw.abs() <= 1e-3);
    for (v, (lo, hi)) in sol.q_mvar.iter().zip(devices.q_bounds_mvar()) {
        assert!(*v >= lo - 1e-7 && *v <= hi + 1e-7);
    }
    // Conservative but sane: evaluated with a working power flow, it beats the relaxed Q.
    let mut ac = AcEvaluator::new(&net, &devices, &OpfConfig::default()).unwrap();
    let mut relaxed_opf = Opf::new(&net, &devices, &OpfConfig::default()).unwrap();
    let relaxed = relaxed_opf.solve_relaxed(&sc).unwrap();
    let fallback_obj = ac.evaluate(&sc, &sol.q_mvar).unwrap().objective_mw;
    let relaxed_obj = ac.evaluate(&sc, &relaxed.q_mvar).unwrap().objective_mw;
    assert!(
        fallback_obj < relaxed_obj,
        "{fallback_obj} vs {relaxed_obj}"
    );
}
