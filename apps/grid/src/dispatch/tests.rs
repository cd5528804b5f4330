use super::*;
use crate::case::{parse_node_tables, NodeTableBases};
use crate::pf::{Injections, PfOptions, PowerFlow};

const BASES: NodeTableBases = NodeTableBases {
    s_base_kva: 1000.0,
    v_base_kv: 11.0,
    slack_vm_pu: 1.0,
};

/// A three-bus chain 1 – 2 – 3 with r = 0.01, x = 0.02 p.u. per branch.
fn chain() -> Network {
    let nodes = "NODES,Tb,PD,QD,Pct,Ict,Zct\n1,1,0,0,1,0,0\n2,0,0,0,1,0,0\n3,0,0,0,1,0,0\n";
    let lines = "FROM,TO,R,X,B,STATUS,TAP\n1,2,1.21,2.42,0,1,1\n2,3,1.21,2.42,0,1,1\n";
    let case = parse_node_tables("chain", ("n", nodes), ("l", lines), BASES).unwrap();
    Network::from_case(&case).unwrap()
}

fn spec(watched: Vec<usize>) -> DispatchSpec {
    DispatchSpec {
        sites: vec![StorageSite {
            bus: 2,
            energy_min_mwh: 0.0,
            energy_max_mwh: 1.0,
            power_max_mw: 1.0,
        }],
        dt_h: 1.0,
        v_min_pu: 0.95,
        v_max_pu: 1.05,
        watched,
        penalty_per_pu: 100.0,
    }
}

#[test]
fn the_linear_plan_of_a_hand_checked_case() {
    // Two periods, 1 MW load at bus 3, prices 10 and 50, e0 = 0.5 MWh in [0, 1], ±1 MW:
    // charge 0.5 MW at the low price (full), discharge 1 MW at the high one.
    // Cost = 10 · (1 + 0.5) + 50 · (1 − 1) = 15.
    let d = Dispatcher::new(&chain(), spec(vec![])).unwrap();
    let load = vec![vec![0.0, 0.0, 1.0]; 2];
    let q = vec![vec![0.0; 3]; 2];
    let h = Horizon {
        load_p_mw: &load,
        load_q_mvar: &q,
        price_per_mwh: &[10.0, 50.0],
        energy_end_mwh: None,
        energy0_mwh: &[0.5],
    };
    let plan = d.plan(FlowModel::LinDistFlow, &h).unwrap();
    assert!((plan.power_mw[0][0] - 0.5).abs() < 1e-6, "{plan:?}");
    assert!((plan.power_mw[1][0] + 1.0).abs() < 1e-6, "{plan:?}");
    assert!((plan.energy_mwh[1][0] - 0.0).abs() < 1e-6);
    assert!((plan.objective - 15.0).abs() < 1e-5, "{}", plan.objective);
}

#[test]
fn an_end_energy_makes_the_plan_return_and_an_unreachable_one_is_moved_within_reach() {
    // The hand-checked case above, but the battery must end at its start (0.5 MWh):
    // charge 0.5 MW at 10, discharge 0.5 MW at 50 (the only schedule returning to 0.5).
    // Cost = 10 · 1.5 + 50 · 0.5 = 40. With 1 MWh asked of two hours it ends at 1 (full).
    let d = Dispatcher::new(&chain(), spec(vec![])).unwrap();
    let load = vec![vec![0.0, 0.0, 1.0]; 2];
    let q = vec![vec![0.0; 3]; 2];
    for (socp, model) in [
        (false, FlowModel::LinDistFlow),
        (true, FlowModel::BranchFlowSocp),
    ] {
        let mut h = Horizon {
            load_p_mw: &load,
            load_q_mvar: &q,
            price_per_mwh: &[10.0, 50.0],
            energy_end_mwh: Some(&[0.5]),
            energy0_mwh: &[0.5],
        };
        let plan = d.plan(model, &h).unwrap();
        assert!(
            (plan.energy_mwh[1][0] - 0.5).abs() < 1e-6,
            "{socp} {plan:?}"
        );
        assert!((plan.power_mw[0][0] - 0.5).abs() < 1e-5, "{socp} {plan:?}");
        if !socp {
            assert!((plan.objective - 40.0).abs() < 1e-5, "{}", plan.objective);
        }
        h.energy_end_mwh = Some(&[7.0]);
        let plan = d.plan(model, &h).unwrap();
        assert!(
            (plan.energy_mwh[1][0] - 1.0).abs() < 1e-6,
            "{socp} {plan:?}"
        );
        h.energy_end_mwh = Some(&[0.5, 0.5]);
        assert!(d.plan(model, &h).is_err());
    }
}

#[test]
fn linear_voltages_follow_the_shared_path_resistance() {
    // 1 MW at bus 3: V_2 = 1 − 0.01 · 1, V_3 = 1 − 0.02 · 1 (Q = 0).
    let d = Dispatcher::new(&chain(), spec(vec![1, 2])).unwrap();
    let v = d.linear_voltages(&[0.0, 0.0, 1.0], &[0.0; 3]);
    assert!(
        (v[0] - 0.99).abs() < 1e-12 && (v[1] - 0.98).abs() < 1e-12,
        "{v:?}"
    );
}

#[test]
fn the_band_penalty_moves_the_battery_and_the_socp_matches_ac_power_flow() {
    // 3 MW at bus 3 pulls V_3 to about 0.94; discharging lifts it into the band although
    // the price alone (flat) would not care when.
    let net = chain();
    let d = Dispatcher::new(&net, spec(vec![2])).unwrap();
    let load = vec![vec![0.0, 0.0, 3.0], vec![0.0, 0.0, 0.5]];
    let q = vec![vec![0.0; 3]; 2];
    let h = Horizon {
        load_p_mw: &load,
        load_q_mvar: &q,
        price_per_mwh: &[1.0, 1.0],
        energy_end_mwh: None,
        energy0_mwh: &[0.5],
    };
    let lin = d.plan(FlowModel::LinDistFlow, &h).unwrap();
    assert!(lin.power_mw[0][0] < -0.4, "{lin:?}");
    let socp = d.plan(FlowModel::BranchFlowSocp, &h).unwrap();
    assert!(
        socp.cone_gap_pu < 1e-6,
        "relaxation gap {}",
        socp.cone_gap_pu
    );
    // The SOCP's voltages and import equal an AC power flow of its own plan.
    let mut pf = PowerFlow::new(&net).unwrap();
    for (t, lt) in load.iter().enumerate() {
        let mut p = lt.clone();
        p[2] += socp.power_mw[t][0];
        let inj = Injections {
            p_pu: p.iter().map(|v| -v).collect(),
            q_pu: vec![0.0; 3],
        };
        let ac = pf.solve_cold(&inj, &PfOptions::default()).unwrap();
        assert!((ac.vm_pu[2] - socp.vm_pu[t][0]).abs() < 1e-6, "{t}");
        assert!((ac.p_inj_pu[0] - socp.import_mw[t]).abs() < 1e-6, "{t}");
    }
    // Losses make the accurate model cost more than the lossless one.
    assert!(socp.objective > lin.objective - 1e-9);
}

#[test]
fn bad_horizons_and_specs_are_refused_with_a_message() {
    let net = chain();
    let mut s = spec(vec![]);
    s.sites[0].bus = 0;
    let e = Dispatcher::new(&net, s).unwrap_err();
    assert!(e.to_string().contains("not a non-slack bus"), "{e}");
    let d = Dispatcher::new(&net, spec(vec![])).unwrap();
    let load = vec![vec![0.0; 3]];
    let q = vec![vec![0.0; 3]];
    let h = Horizon {
        load_p_mw: &load,
        load_q_mvar: &q,
        price_per_mwh: &[1.0],
        energy_end_mwh: None,
        energy0_mwh: &[2.0],
    };
    let e = d.plan(FlowModel::LinDistFlow, &h).unwrap_err();
    assert!(e.to_string().contains("initial energy 2"), "{e}");
}
