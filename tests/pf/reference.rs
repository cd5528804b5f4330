//! The power flow against the reference results of the three embedded feeders.
//!
//! Figures copied from `shared/cases/reference_powerflow.json` (pandapower 3.5.6 `runpp`,
//! flat start, tolerance 1e-8 p.u., cross-checked there by an independent MATPOWER-style
//! NR). The per-bus voltages are checked against an independent backward/forward sweep
//! written below, which shares no code with the Newton solver.

use nalgebra::Complex;
use vvc::case::load_case;
use vvc::network::Network;
use vvc::pf::{Injections, PfOptions, PfSolution, PowerFlow};

struct Reference {
    case: &'static str,
    n_bus: usize,
    n_branch: usize,
    n_in_service: usize,
    p_loss_kw: f64,
    q_loss_kvar: f64,
    vmin_pu: f64,
    vmin_bus: usize,
    slack_p_mw: f64,
    slack_q_mvar: f64,
    iterations: usize,
}

const REFERENCES: [Reference; 3] = [
    Reference {
        case: "case33bw",
        n_bus: 33,
        n_branch: 37,
        n_in_service: 32,
        p_loss_kw: 202.677117,
        q_loss_kvar: 135.140964,
        vmin_pu: 0.91309048,
        vmin_bus: 18,
        slack_p_mw: 3.917677069,
        slack_q_mvar: 2.435140928,
        iterations: 3,
    },
    Reference {
        case: "case69",
        n_bus: 69,
        n_branch: 68,
        n_in_service: 68,
        p_loss_kw: 224.991694,
        q_loss_kvar: 102.158050,
        vmin_pu: 0.90918771,
        vmin_bus: 65,
        slack_p_mw: 4.027091694,
        slack_q_mvar: 2.79685805,
        iterations: 4,
    },
    Reference {
        case: "case118zh",
        n_bus: 118,
        n_branch: 132,
        n_in_service: 117,
        p_loss_kw: 1298.091617,
        q_loss_kvar: 978.736147,
        vmin_pu: 0.86879654,
        vmin_bus: 77,
        slack_p_mw: 24.007811617,
        slack_q_mvar: 18.019804147,
        iterations: 4,
    },
];

fn solve(case: &str) -> (Network, PfSolution) {
    let net = Network::from_case(&load_case(case).unwrap()).unwrap();
    let sol = PowerFlow::new(&net)
        .unwrap()
        .solve_cold(&Injections::nominal(&net), &PfOptions::default())
        .unwrap();
    (net, sol)
}

#[test]
fn matches_reference_losses_voltages_and_iterations() {
    for r in &REFERENCES {
        let (net, sol) = solve(r.case);
        let kw = net.base_mva * 1e3;
        assert_eq!(net.n_bus(), r.n_bus, "{}", r.case);
        assert_eq!(net.branches.len(), r.n_branch, "{}", r.case);
        assert_eq!(
            net.branches.iter().filter(|b| b.in_service).count(),
            r.n_in_service
        );
        assert!(
            (sol.p_loss_pu * kw - r.p_loss_kw).abs() < 1e-3,
            "{} P loss {}",
            r.case,
            sol.p_loss_pu * kw
        );
        assert!(
            (sol.q_loss_pu * kw - r.q_loss_kvar).abs() < 1e-3,
            "{} Q loss",
            r.case
        );
        let (vmin, imin) = sol.vmin();
        assert!((vmin - r.vmin_pu).abs() < 1e-8, "{} vmin {vmin}", r.case);
        assert_eq!(net.bus_numbers[imin], r.vmin_bus, "{}", r.case);
        let (vmax, imax) = sol.vmax();
        assert_eq!((vmax, net.bus_numbers[imax]), (1.0, 1), "{}", r.case);
        let slack = net.slack;
        assert!(
            (sol.p_inj_pu[slack] * net.base_mva - r.slack_p_mw).abs() < 1e-6,
            "{} slack P",
            r.case
        );
        assert!(
            (sol.q_inj_pu[slack] * net.base_mva - r.slack_q_mvar).abs() < 1e-6,
            "{} slack Q",
            r.case
        );
        assert!(
            sol.iterations.abs_diff(r.iterations) <= 1,
            "{}: {} iterations",
            r.case,
            sol.iterations
        );
        assert!(sol.mismatch_pu < 1e-8);
    }
}

/// Backward/forward sweep on the radial tree: currents summed leaf-to-root, voltages
/// dropped root-to-leaf, iterated to 1e-13 p.u. An algorithm independent of Newton.
fn sweep(net: &Network) -> Vec<f64> {
    let tree = net.check_radial().unwrap();
    let n = net.n_bus();
    let mut v = vec![Complex::new(1.0, 0.0); n];
    for _ in 0..200 {
        let mut current: Vec<Complex<f64>> = (0..n)
            .map(|i| (Complex::new(net.load_p_pu[i], net.load_q_pu[i]) / v[i]).conj())
            .collect();
        for &i in tree.order.iter().rev() {
            if let Some(p) = tree.parent[i] {
                let c = current[i];
                current[p] += c;
            }
        }
        let mut change = 0.0f64;
        for &i in &tree.order[1..] {
            let br = &net.branches[tree.parent_branch[i].unwrap()];
            let new = v[tree.parent[i].unwrap()] - Complex::new(br.r_pu, br.x_pu) * current[i];
            change = change.max((new - v[i]).norm());
            v[i] = new;
        }
        if change < 1e-13 {
            break;
        }
    }
    v.iter().map(|x| x.norm()).collect()
}

#[test]
fn every_voltage_matches_an_independent_sweep() {
    for r in &REFERENCES {
        let (net, sol) = solve(r.case);
        let reference = sweep(&net);
        for (i, (a, b)) in sol.vm_pu.iter().zip(&reference).enumerate() {
            assert!(
                (a - b).abs() < 1e-8,
                "{} bus {}: {a} vs {b}",
                r.case,
                net.bus_numbers[i]
            );
        }
    }
}
