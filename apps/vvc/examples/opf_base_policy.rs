//! MBO and AMBO on the 33-bus feeder at nominal loads with idle IB-ERs: the OPF's device
//! Q, its own loss estimate and the AC power flow of that Q on the accurate network.

use vvc::case::load_case;
use vvc::device::{DeviceSet, Scenario};
use vvc::network::Network;
use vvc::opf::{ModelBasedPolicy, OpfConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // ANCHOR: setup
    let net = Network::from_case(&load_case("case33bw")?)?;
    let devices = DeviceSet::paper_default(&net).expect("paper placement")?;
    // c_v = 50 MW per p.u. of violation, soft band 0.95-1.05 p.u.
    let config = OpfConfig::default();
    let mut mbo = ModelBasedPolicy::mbo(&net, &devices, &config)?;
    // AMBO optimises on the network with every branch's r and x × 1.5.
    let mut ambo = ModelBasedPolicy::ambo(&net, &devices, &config)?;
    // ANCHOR_END: setup

    // ANCHOR: step
    let scenario = Scenario::nominal(&net, &devices);
    for (name, policy) in [("MBO", &mut mbo), ("AMBO", &mut ambo)] {
        let out = policy.act_and_evaluate(&scenario)?;
        println!(
            "{name:4}: Q = {:?} MVAr, path {:?}, model loss {:.3} kW, fictitious {:.1e} kW",
            out.solution
                .q_mvar
                .iter()
                .map(|q| (q * 1e4).round() / 1e4)
                .collect::<Vec<_>>(),
            out.solution.path,
            out.solution.model_loss_kw,
            out.solution.fictitious_loss_kw,
        );
        println!(
            "      AC: loss {:.3} kW, Vmin {:.4} p.u., violation {:.2e} p.u., {:.2} ms",
            out.ac.loss_kw, out.ac.vmin_pu, out.ac.violation, out.solution.solve_ms
        );
    }
    // ANCHOR_END: step
    Ok(())
}
