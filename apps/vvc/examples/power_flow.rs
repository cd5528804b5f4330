//! Load a MATPOWER case, validate it, and run warm-started AC power flows.
//!
//! Run with `cargo run --release -p vvc --example power_flow [CASE_OR_FILE]`.

// ANCHOR: example
use vvc::case::load_case;
use vvc::network::Network;
use vvc::pf::{Injections, PfOptions, PowerFlow};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "case33bw".into());
    // Parse the .m text (an embedded case name or a path) and build the per-unit model.
    let case = load_case(&name)?;
    let net = Network::from_case(&case)?;
    let tree = net.check_radial()?; // the in-service branches form a spanning tree
    println!(
        "{}: {} buses, tree depth order starts {:?}",
        net.name,
        net.n_bus(),
        &tree.order[..4]
    );

    // The workspace keeps Y, the Jacobian pattern and its symbolic LU for this network.
    let mut pf = PowerFlow::new(&net)?;
    let opts = PfOptions::default(); // 1e-8 p.u. mismatch, 20 iterations
    for level in [0.6, 0.8, 1.0, 1.2] {
        // Every bus's P and Q load times `level`; each solve warm-starts from the last.
        let inj = Injections::scaled_loads(&net, &vec![level; net.n_bus()]);
        let sol = pf.solve(&inj, &opts)?;
        let (vmin, bus) = sol.vmin();
        println!(
            "load x{level:.1}: loss {:8.3} kW, Vmin {vmin:.4} p.u. at bus {}, {} iterations",
            sol.p_loss_pu * net.base_mva * 1e3,
            net.bus_numbers[bus],
            sol.iterations
        );
    }
    Ok(())
}
// ANCHOR_END: example
