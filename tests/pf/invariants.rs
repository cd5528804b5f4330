//! Physical and numerical invariants of the power flow on random load scalings.

use rand::{rngs::StdRng, Rng, SeedableRng};
use vvc::case::load_case;
use vvc::network::Network;
use vvc::pf::{Injections, PfOptions, PowerFlow, Ybus, C64};

fn random_scalings(net: &Network, rng: &mut StdRng) -> Injections {
    let mult: Vec<f64> = (0..net.n_bus()).map(|_| rng.gen_range(0.2..1.3)).collect();
    Injections::scaled_loads(net, &mult)
}

#[test]
fn injections_sum_to_losses_and_mismatch_is_below_tolerance() {
    let opts = PfOptions::default();
    let mut rng = StdRng::seed_from_u64(7);
    for case in ["case33bw", "case69", "case118zh"] {
        let net = Network::from_case(&load_case(case).unwrap()).unwrap();
        let ybus = Ybus::build(&net);
        let mut pf = PowerFlow::new(&net).unwrap();
        for _ in 0..20 {
            let inj = random_scalings(&net, &mut rng);
            let sol = pf.solve(&inj, &opts).unwrap();
            // No shunts or line charging: what the buses inject is what the branches lose.
            let p_sum: f64 = sol.p_inj_pu.iter().sum();
            let q_sum: f64 = sol.q_inj_pu.iter().sum();
            assert!(
                (p_sum - sol.p_loss_pu).abs() < 1e-10,
                "{case}: ΣP {p_sum} vs loss {}",
                sol.p_loss_pu
            );
            assert!(
                (q_sum - sol.q_loss_pu).abs() < 1e-10,
                "{case}: ΣQ {q_sum} vs loss {}",
                sol.q_loss_pu
            );
            // Recompute the mismatch from the returned voltages with a fresh Y V product.
            let v: Vec<C64> = sol
                .vm_pu
                .iter()
                .zip(&sol.va_rad)
                .map(|(&m, &a)| C64::from_polar(m, a))
                .collect();
            let mut current = vec![C64::new(0.0, 0.0); v.len()];
            ybus.mul(&v, &mut current);
            for i in (0..v.len()).filter(|&i| i != net.slack) {
                let s = v[i] * current[i].conj();
                assert!(
                    (s.re - inj.p_pu[i]).abs() < opts.tolerance_pu,
                    "{case} bus {i} P"
                );
                assert!(
                    (s.im - inj.q_pu[i]).abs() < opts.tolerance_pu,
                    "{case} bus {i} Q"
                );
            }
            // Branch flows balance: from + to = series loss (no charging).
            for k in 0..net.branches.len() {
                let p = sol.p_from_pu[k] + sol.p_to_pu[k];
                assert!((p - sol.p_loss_branch_pu[k]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn warm_and_cold_starts_agree() {
    let opts = PfOptions::default();
    let mut rng = StdRng::seed_from_u64(11);
    for case in ["case33bw", "case69", "case118zh"] {
        let net = Network::from_case(&load_case(case).unwrap()).unwrap();
        let mut warm = PowerFlow::new(&net).unwrap();
        let mut cold = PowerFlow::new(&net).unwrap();
        for _ in 0..10 {
            let inj = random_scalings(&net, &mut rng);
            let a = warm.solve(&inj, &opts).unwrap();
            let b = cold.solve_cold(&inj, &opts).unwrap();
            for (x, y) in a.vm_pu.iter().zip(&b.vm_pu) {
                assert!((x - y).abs() < 1e-8, "{case}: {x} vs {y}");
            }
            // Both stop below a 1e-8 p.u. mismatch, so their losses agree to that order.
            assert!((a.p_loss_pu - b.p_loss_pu).abs() < 1e-8);
            assert!(
                a.iterations <= b.iterations,
                "a warm start never needs more updates here"
            );
        }
    }
}

#[test]
fn impossible_load_is_a_typed_divergence_not_nan() {
    let net = Network::from_case(&load_case("case33bw").unwrap()).unwrap();
    let mut pf = PowerFlow::new(&net).unwrap();
    // Twenty times the nominal load has no power-flow solution on this feeder.
    let inj = Injections::scaled_loads(&net, &vec![20.0; net.n_bus()]);
    match pf.solve(&inj, &PfOptions::default()) {
        Err(vvc::pf::PfError::Diverged {
            iterations,
            mismatch_pu,
        }) => {
            assert!(iterations > 0 && mismatch_pu.is_finite() && mismatch_pu > 1e-8)
        }
        other => panic!("expected divergence, got {other:?}"),
    }
    // The failed solve left the warm start usable.
    let sol = pf
        .solve(&Injections::nominal(&net), &PfOptions::default())
        .unwrap();
    assert!((sol.p_loss_pu * 1e4 - 202.677117).abs() < 1e-3);
    // Non-finite input is refused before any iteration.
    let mut bad = Injections::nominal(&net);
    bad.p_pu[5] = f64::NAN;
    let err = pf.solve(&bad, &PfOptions::default()).unwrap_err();
    assert!(err.to_string().contains("bus 6"), "{err}");
}
