//! The radial backward/forward sweep against Newton: agreement to 1e-9 p.u. on the
//! embedded feeders and on random radial feeders of up to 1,000 buses, the fallback to
//! Newton with its reason on networks the sweep cannot take, non-convergence as an
//! error, and the warm start.

use grid::case::{load_case, BranchRow, BusRow, BusType, Case, GenRow};
use grid::network::{BusKind, Network};
use grid::pf::{Injections, PfError, PfOptions, PfSolution, PfSolver, PowerFlow, Ybus, C64};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Both solvers at a mismatch far below the default, so their answers can be compared
/// to 1e-9 p.u. (1e-12 is below what rounding lets `Y V` reach on case69, whose shortest
/// branch has |y_s| ≈ 1.2e4 p.u.: Newton stops at 2.5e-12 there too.)
const TIGHT: PfOptions = PfOptions {
    tolerance_pu: 1e-11,
    max_iterations: 20,
};

const AGREE: f64 = 1e-9;

fn embedded(name: &str) -> Network {
    Network::from_case(&load_case(name).unwrap()).unwrap()
}

/// Largest difference of every vector and total of two solutions.
fn largest_difference(a: &PfSolution, b: &PfSolution) -> f64 {
    let pairs = [
        (&a.vm_pu, &b.vm_pu),
        (&a.va_rad, &b.va_rad),
        (&a.p_inj_pu, &b.p_inj_pu),
        (&a.q_inj_pu, &b.q_inj_pu),
        (&a.p_from_pu, &b.p_from_pu),
        (&a.q_from_pu, &b.q_from_pu),
        (&a.p_to_pu, &b.p_to_pu),
        (&a.q_to_pu, &b.q_to_pu),
        (&a.p_loss_branch_pu, &b.p_loss_branch_pu),
        (&a.q_loss_branch_pu, &b.q_loss_branch_pu),
    ];
    let mut worst = (a.p_loss_pu - b.p_loss_pu)
        .abs()
        .max((a.q_loss_pu - b.q_loss_pu).abs());
    for (x, y) in pairs {
        assert_eq!(x.len(), y.len());
        for (u, v) in x.iter().zip(y.iter()) {
            worst = worst.max((u - v).abs());
        }
    }
    worst
}

/// Newton's mismatch recomputed from the returned `(vm, va)` with a fresh `Y V`.
fn mismatch_at(net: &Network, sol: &PfSolution, inj: &Injections) -> f64 {
    let v: Vec<C64> = sol
        .vm_pu
        .iter()
        .zip(&sol.va_rad)
        .map(|(&m, &a)| C64::from_polar(m, a))
        .collect();
    let mut current = vec![C64::new(0.0, 0.0); v.len()];
    Ybus::build(net).mul(&v, &mut current);
    (0..v.len())
        .filter(|&i| i != net.slack)
        .map(|i| {
            let s = v[i] * current[i].conj();
            (s.re - inj.p_pu[i]).abs().max((s.im - inj.q_pu[i]).abs())
        })
        .fold(0.0, f64::max)
}

/// The random feeders' branches are long enough (|y_s| ≤ 320 p.u.) for 1e-12.
const TIGHTER: PfOptions = PfOptions {
    tolerance_pu: 1e-12,
    max_iterations: 20,
};

/// Solves `inj` by both solvers (warm) at `opts` and checks agreement and the stopping
/// rule.
fn check_agreement(
    what: &str,
    net: &Network,
    (radial, newton): (&mut PowerFlow, &mut PowerFlow),
    inj: &Injections,
    opts: &PfOptions,
) -> PfSolution {
    let a = radial
        .solve(inj, opts)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    let b = newton
        .solve(inj, opts)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(radial.last_solver(), Some(PfSolver::Radial), "{what}");
    let diff = largest_difference(&a, &b);
    assert!(diff < AGREE, "{what}: radial and Newton differ by {diff:e}");
    assert!(a.mismatch_pu < opts.tolerance_pu, "{what}");
    let recomputed = mismatch_at(net, &a, inj);
    assert!(
        recomputed < opts.tolerance_pu,
        "{what}: mismatch {recomputed:e} at the returned voltages"
    );
    a
}

#[test]
fn every_embedded_feeder_agrees_with_newton_under_random_loads() {
    let mut rng = StdRng::seed_from_u64(3);
    for name in grid::case::embedded_case_names() {
        let net = embedded(name);
        assert!(net.check_radial().is_ok(), "{name} is a feeder");
        let mut radial = PowerFlow::with_solver(&net, PfSolver::Radial).unwrap();
        assert_eq!(radial.solver_used(), PfSolver::Radial, "{name}");
        assert_eq!(radial.fallback_reason(), None);
        let mut newton = PowerFlow::new(&net).unwrap();
        let nominal = Injections::nominal(&net);
        check_agreement(name, &net, (&mut radial, &mut newton), &nominal, &TIGHT);
        for k in 0..20 {
            let mult: Vec<f64> = (0..net.n_bus()).map(|_| rng.gen_range(0.2..1.5)).collect();
            let inj = Injections::scaled_loads(&net, &mult);
            let what = format!("{name} draw {k}");
            check_agreement(&what, &net, (&mut radial, &mut newton), &inj, &TIGHT);
        }
        // Cold starts agree too, and the default tolerance holds Newton's test.
        let a = radial.solve_cold(&nominal, &PfOptions::default()).unwrap();
        let b = newton.solve_cold(&nominal, &PfOptions::default()).unwrap();
        assert!(
            a.mismatch_pu < 1e-8 && largest_difference(&a, &b) < 1e-7,
            "{name}"
        );
    }
}

/// A random radial feeder of `n` buses on a 12.66 kV, 10 MVA base: a tree grown by
/// attaching each bus to a recent one (long laterals) or any earlier one, line
/// impedances of 0.05–0.5 Ω (r/x 0.5–2), a little line charging, branches written in
/// either direction, a tap-changing transformer with a phase shift, capacitor banks, a
/// PQ generator, open tie switches that would close loops, and sparse bus numbers.
fn random_feeder(n: usize, rng: &mut StdRng) -> Case {
    let z_base = 12.66f64.powi(2) / 10.0;
    let number = |i: usize| 10 * i + 7;
    let bus = (0..n)
        .map(|i| {
            let pd_mw = if i == 0 {
                0.0
            } else {
                rng.gen_range(0.01..0.2)
            };
            let pf: f64 = rng.gen_range(0.85..0.99);
            BusRow {
                number: number(i),
                kind: if i == 0 { BusType::Ref } else { BusType::Pq },
                pd_mw,
                qd_mvar: pd_mw * pf.acos().tan(),
                gs_mw: 0.0,
                bs_mvar: if i > 0 && rng.gen_bool(0.03) {
                    0.1
                } else {
                    0.0
                },
                vm_pu: 1.0,
                va_deg: 0.0,
                base_kv: 12.66,
                vmax_pu: 1.1,
                vmin_pu: 0.9,
                line: i + 1,
            }
        })
        .collect();
    let mut branch: Vec<BranchRow> = Vec::with_capacity(n + 4);
    for i in 1..n {
        let parent = if rng.gen_bool(0.6) {
            rng.gen_range(i.saturating_sub(3)..i)
        } else {
            rng.gen_range(0..i)
        };
        let r_ohm: f64 = rng.gen_range(0.05..0.5);
        let x_ohm = r_ohm / rng.gen_range(0.5..2.0);
        let transformer = i == n / 2;
        let (from, to) = if rng.gen_bool(0.3) && !transformer {
            (i, parent)
        } else {
            (parent, i)
        };
        branch.push(BranchRow {
            from: number(from),
            to: number(to),
            r_pu: r_ohm / z_base,
            x_pu: x_ohm / z_base,
            b_pu: rng.gen_range(0.0..2e-4),
            rate_a_mva: 0.0,
            ratio: if transformer { 0.975 } else { 1.0 },
            shift_deg: if transformer { 2.0 } else { 0.0 },
            in_service: true,
            line: n + i,
        });
    }
    for k in 0..3.min(n / 4) {
        let (a, b) = (rng.gen_range(1..n), rng.gen_range(1..n));
        if a != b {
            branch.push(BranchRow {
                from: number(a),
                to: number(b),
                r_pu: 0.01,
                x_pu: 0.01,
                b_pu: 0.0,
                rate_a_mva: 0.0,
                ratio: 1.0,
                shift_deg: 0.0,
                in_service: false,
                line: 2 * n + k,
            });
        }
    }
    let generator = |bus: usize, pg_mw: f64, vg_pu: f64| GenRow {
        bus,
        pg_mw,
        qg_mvar: 0.0,
        qmax_mvar: 10.0,
        qmin_mvar: -10.0,
        vg_pu,
        in_service: true,
        pmax_mw: 10.0,
        pmin_mw: 0.0,
        line: 0,
    };
    Case {
        name: format!("random{n}"),
        source: format!("<random feeder of {n} buses>"),
        base_mva: 10.0,
        bus,
        gen: vec![
            generator(number(0), 0.0, 1.02),
            generator(number(n - 1), 0.1, 1.0),
        ],
        branch,
        gencost: Vec::new(),
    }
}

/// The feeder's loads scaled down by 0.8 until Newton's lowest voltage is at least
/// 0.9 p.u. (a heavily loaded feeder: 0.9–0.92 p.u. at its nominal load).
fn loadable(mut case: Case) -> Network {
    for _ in 0..60 {
        let net = Network::from_case(&case).unwrap();
        let mut pf = PowerFlow::new(&net).unwrap();
        if let Ok(sol) = pf.solve(&Injections::nominal(&net), &TIGHT) {
            if sol.vmin().0 >= 0.9 {
                return net;
            }
        }
        for b in &mut case.bus {
            b.pd_mw *= 0.8;
            b.qd_mvar *= 0.8;
        }
    }
    panic!("{}: no loadable level", case.name)
}

#[test]
fn random_radial_feeders_up_to_1000_buses_agree_with_newton() {
    let mut rng = StdRng::seed_from_u64(20);
    let mut sizes = vec![10, 1000];
    sizes.extend((0..10).map(|_| rng.gen_range(10..1000)));
    for n in sizes {
        let net = loadable(random_feeder(n, &mut rng));
        assert!(net.kinds.iter().all(|k| *k != BusKind::Pv));
        let mut radial = PowerFlow::with_solver(&net, PfSolver::Auto).unwrap();
        assert_eq!(radial.solver_used(), PfSolver::Radial, "{}", net.name);
        let mut newton = PowerFlow::new(&net).unwrap();
        for k in 0..3 {
            let mult: Vec<f64> = (0..n).map(|_| rng.gen_range(0.5..1.2)).collect();
            let inj = Injections::scaled_loads(&net, &mult);
            let what = format!("{} draw {k}", net.name);
            check_agreement(&what, &net, (&mut radial, &mut newton), &inj, &TIGHTER);
        }
        assert_eq!(radial.sweep_fallbacks(), 0, "{}", net.name);
    }
}

/// The solver requested, what was used and the recorded reason, for each request.
fn fallback(net: &Network, expect_in_reason: &str) {
    let inj = Injections::nominal(net);
    let mut newton = PowerFlow::new(net).unwrap();
    let reference = newton.solve(&inj, &PfOptions::default()).unwrap();
    for solver in [PfSolver::Radial, PfSolver::Auto] {
        let mut pf = PowerFlow::with_solver(net, solver).unwrap();
        let choice = pf.solver_choice().clone();
        assert_eq!(choice.requested, solver);
        assert_eq!(choice.used, PfSolver::Newton);
        let reason = pf.fallback_reason().unwrap().to_string();
        assert!(reason.contains(expect_in_reason), "{reason}");
        // The fallback is Newton itself: the same bits.
        let sol = pf.solve(&inj, &PfOptions::default()).unwrap();
        assert_eq!(sol, reference);
        assert_eq!(pf.last_solver(), Some(PfSolver::Newton));
    }
}

#[test]
fn a_meshed_network_falls_back_to_newton_with_the_reason() {
    let mut case = load_case("case33bw").unwrap();
    for br in &mut case.branch {
        br.in_service = true;
    }
    let net = Network::from_case(&case).unwrap();
    fallback(&net, "not radial");
}

#[test]
fn a_pv_bus_falls_back_to_newton_with_the_reason() {
    let mut case = load_case("case69").unwrap();
    let mut gen = case.gen[0].clone();
    let bus = case.bus[40].number;
    (gen.bus, gen.pg_mw, gen.vg_pu) = (bus, 0.5, 0.98);
    case.gen.push(gen);
    case.bus[40].kind = BusType::Pv;
    let net = Network::from_case(&case).unwrap();
    assert_eq!(net.kinds[40], BusKind::Pv);
    fallback(&net, "PV buses [41]");
}

#[test]
fn a_second_slack_falls_back_to_newton_with_the_reason() {
    let mut net = embedded("case33bw");
    net.kinds[20] = BusKind::Slack;
    fallback(&net, "exactly one slack");
}

#[test]
fn the_default_is_newton_and_names_are_lowercase() {
    let net = embedded("case118zh");
    let inj = Injections::nominal(&net);
    let mut a = PowerFlow::new(&net).unwrap();
    let mut b = PowerFlow::with_solver(&net, PfSolver::Newton).unwrap();
    assert_eq!(a.solver_used(), PfSolver::Newton);
    assert_eq!(a.fallback_reason(), None);
    assert_eq!(a.solver_choice(), b.solver_choice());
    assert_eq!(
        a.solve(&inj, &TIGHT).unwrap(),
        b.solve(&inj, &TIGHT).unwrap()
    );
    assert_eq!(PfSolver::default(), PfSolver::Newton);
    for (solver, name) in [
        (PfSolver::Newton, "newton"),
        (PfSolver::Radial, "radial"),
        (PfSolver::Auto, "auto"),
    ] {
        assert_eq!(
            serde_json::to_string(&solver).unwrap(),
            format!("\"{name}\"")
        );
        assert_eq!(name.parse::<PfSolver>().unwrap(), solver);
        assert_eq!(solver.to_string(), name);
    }
    assert!("sweep".parse::<PfSolver>().is_err());
    let record = serde_json::to_string(a.solver_choice()).unwrap();
    assert_eq!(
        record,
        r#"{"requested":"newton","used":"newton","fallback_reason":null}"#
    );
}

#[test]
fn an_absurd_load_is_an_error_and_keeps_the_warm_start() {
    let net = embedded("case33bw");
    let nominal = Injections::nominal(&net);
    let absurd = Injections::scaled_loads(&net, &vec![50.0; net.n_bus()]);
    for solver in [PfSolver::Radial, PfSolver::Auto] {
        let mut pf = PowerFlow::with_solver(&net, solver).unwrap();
        let first = pf.solve(&nominal, &PfOptions::default()).unwrap();
        let before: (Vec<f64>, Vec<f64>) = {
            let (vm, va) = pf.warm_start();
            (vm.to_vec(), va.to_vec())
        };
        let err = pf.solve(&absurd, &PfOptions::default()).unwrap_err();
        assert!(
            matches!(
                err,
                PfError::Diverged { .. } | PfError::NonFinite { .. } | PfError::Singular { .. }
            ),
            "{solver}: {err}"
        );
        let (vm, va) = pf.warm_start();
        assert_eq!((vm, va), (before.0.as_slice(), before.1.as_slice()));
        // The next solve starts from the kept warm start and lands where the first did.
        let again = pf.solve(&nominal, &PfOptions::default()).unwrap();
        assert!(largest_difference(&first, &again) < 1e-8, "{solver}");
        assert_eq!(pf.last_solver(), Some(PfSolver::Radial));
    }
}

#[test]
fn auto_hands_a_sweep_that_does_not_converge_to_newton() {
    // Just short of the loadability limit (3.63× the nominal load) the sweep's linear
    // rate needs about 300 sweeps, more than the 250 that 10 Newton iterations buy;
    // Newton's quadratic rate needs 9.
    let net = embedded("case33bw");
    let heavy = Injections::scaled_loads(&net, &vec![3.62; net.n_bus()]);
    let opts = PfOptions {
        tolerance_pu: 1e-10,
        max_iterations: 10,
    };
    let mut strict = PowerFlow::with_solver(&net, PfSolver::Radial).unwrap();
    let err = strict.solve_cold(&heavy, &opts).unwrap_err();
    assert!(
        matches!(
            err,
            PfError::Diverged {
                iterations: 250,
                ..
            }
        ),
        "{err}"
    );
    let mut auto = PowerFlow::with_solver(&net, PfSolver::Auto).unwrap();
    let mut newton = PowerFlow::new(&net).unwrap();
    let a = auto.solve_cold(&heavy, &opts).unwrap();
    let b = newton.solve_cold(&heavy, &opts).unwrap();
    assert_eq!(a, b);
    assert_eq!(auto.last_solver(), Some(PfSolver::Newton));
    assert_eq!(auto.sweep_fallbacks(), 1);
}

#[test]
fn a_warm_start_needs_fewer_sweeps_and_a_restored_one_is_bit_identical() {
    for name in grid::case::embedded_case_names() {
        let net = embedded(name);
        let n = net.n_bus();
        let loads = [
            Injections::scaled_loads(&net, &vec![0.97; n]),
            Injections::scaled_loads(&net, &vec![1.03; n]),
        ];
        let opts = PfOptions::default();
        let mut pf = PowerFlow::with_solver(&net, PfSolver::Radial).unwrap();
        let cold = pf.solve_cold(&loads[1], &opts).unwrap();
        pf.solve(&loads[0], &opts).unwrap();
        // A second power flow restored from the first one's warm start (a checkpoint).
        let mut restored = PowerFlow::with_solver(&net, PfSolver::Radial).unwrap();
        let (vm, va) = pf.warm_start();
        restored.set_warm_start(vm, va).unwrap();
        let warm = pf.solve(&loads[1], &opts).unwrap();
        assert!(
            warm.iterations < cold.iterations,
            "{name}: warm {} sweeps, cold {}",
            warm.iterations,
            cold.iterations
        );
        assert_eq!(restored.solve(&loads[1], &opts).unwrap(), warm, "{name}");
        // And it carries on bit-identically.
        assert_eq!(
            restored.solve(&loads[0], &opts).unwrap(),
            pf.solve(&loads[0], &opts).unwrap()
        );
    }
}

#[test]
fn a_tolerance_below_the_rounding_floor_is_refused_quickly() {
    // case69's shortest branch makes `Y V` carry ~1e-12 p.u. of rounding: the sweep
    // reaches its fixed point, Newton's test at the returned voltages cannot pass, and
    // the solve ends after a few refused confirmations instead of the sweep limit.
    let net = embedded("case69");
    let opts = PfOptions {
        tolerance_pu: 1e-13,
        max_iterations: 20,
    };
    let mut pf = PowerFlow::with_solver(&net, PfSolver::Radial).unwrap();
    match pf.solve(&Injections::nominal(&net), &opts) {
        Err(PfError::Diverged {
            iterations,
            mismatch_pu,
        }) => {
            assert!(iterations < 30, "{iterations} sweeps");
            assert!(
                mismatch_pu > 1e-13 && mismatch_pu < 1e-10,
                "{mismatch_pu:e}"
            );
        }
        other => panic!("{other:?}"),
    }
}
