//! Radial power flow by backward/forward sweep on the network's spanning tree.
//!
//! # Model
//!
//! Each in-service branch is MATPOWER's π model: an ideal transformer `t = τ·e^{jφ}` at
//! its from end, the series admittance `y_s = 1/(r + jx)` (`ybus::branch_series`)
//! and the charging `j b/2` at both ends. The charging is lumped into a shunt admittance
//! at each bus, exactly the diagonal of `Y` less the series parts:
//!
//! `y_i = G_s,i + j B_s,i + Σ_{from ends at i} (j b/2)/|t|² + Σ_{to ends at i} j b/2`.
//!
//! Let `p` be the parent of bus `j` in the tree rooted at the slack, `D_j` the current
//! that enters `j` from its parent branch (referred to `j`'s side of any transformer) and
//! `c_j = conj(S_j/V_j)` the current that the specified injection `S_j` (generation
//! minus load, p.u.) puts into the network. Kirchhoff's current law at `j` reads
//!
//! `D_j = y_j V_j − c_j + Σ_{children k of j} ρ_k D_k`,
//!
//! and the branch's voltage law `V_j = μ_j V_p − ζ_j D_j`, with per-branch constants
//!
//! * `j` at the branch's to end (the tap on the parent's side): `ρ = 1/t*`, `μ = 1/t`,
//!   `ζ = 1/y_s`;
//! * `j` at the branch's from end (the tap on `j`'s side): `ρ = t*`, `μ = t`,
//!   `ζ = |t|²/y_s`
//!
//! (`ρ_k D_k` is the current the child's branch draws at its parent's end; a line has
//! `ρ = μ = 1`, `ζ = r + jx`). These are the rows of `Y V = conj(S/V)` on a tree, no
//! approximation.
//!
//! # Method: backward/forward sweep
//!
//! One *sweep* evaluates the current law in reverse breadth-first order at the present
//! voltages (backward: currents, children before parents), then the voltage law in
//! breadth-first order from the slack voltage (forward: voltages, parents before
//! children). That is a fixed-point iteration `V ← F(V)`; for lines its iterates are
//! those of the path-matrix form `V ← V_0 − BCBV·BIBC·I(V)` (the bus-injection to
//! branch-current and branch-current to bus-voltage matrices of distribution load
//! flow). The sweep is used rather than the matrices because it computes the same
//! iterates in `O(n)` per iteration with nothing to store, where the path matrices
//! have one entry per bus and ancestor (`O(n·depth)` work, dense `n × n` for their
//! product), and because taps and charging fit it directly through `ρ, μ, ζ, y`.
//!
//! Buses are renumbered by breadth-first position (the slack at 0) and every per-bus
//! constant lives in one flat array in that order, so both passes walk memory
//! forwards or backwards; a bus's parent sits a few positions back, so the sweep's
//! chains of dependent updates through neighbouring laterals overlap in the pipeline.
//! On a feeder of lines only or without shunts the products by `ρ, μ` (1) or `y` (0)
//! are skipped. The loop allocates nothing.
//!
//! # Stopping rule
//!
//! The test is Newton's: `‖ΔP_pvpq, ΔQ_pq‖∞ < tolerance_pu` with
//! `ΔS_i = V_i conj((Y V)_i) − S_i` (every non-slack bus is PQ here). After a sweep it
//! is cheap: the new voltages `V'` satisfy the voltage law with the currents `D` of the
//! backward pass at the old voltages `V`, so `(Y V')_i = y_i (V'_i − V_i) + c_i` and,
//! with `ΔV = V' − V`,
//!
//! `ΔS_i(V') = V'_i conj(y_i ΔV_i) + conj(c_i) ΔV_i`
//!
//! exactly, up to rounding. The forward pass evaluates this screen. Once it is below the
//! tolerance the point is converted to the returned polar form `(vm, va) =
//! (|V|, arg V)`, rebuilt as `V̂ = vm·e^{j va}` (as Newton builds its point) and the
//! mismatch is computed as Newton computes it (`Y V̂` by the sparse `Y`): the solve stops
//! only if that value is below the tolerance, and reports it. So a returned solution
//! meets Newton's test at exactly the voltages it returns, whatever the screen said.
//! If it does not, sweeping goes on from `V̂`; after `MAX_REFUSED` = 3 refusals the
//! tolerance is below the rounding floor of `Y V̂` (about `ε·max|y_s|`: 2·10⁻¹² p.u. on
//! case69, for Newton too) and the solve ends as diverged with that mismatch.
//!
//! # Convergence and limits
//!
//! The sweep converges linearly, at a rate that grows with the loading (about
//! `|Z_path|·|S|/|V|²`; 0.1–0.3 per sweep on the embedded feeders at nominal load: 7–8
//! sweeps to the default 10⁻⁸ p.u. from the case's initial point, 5–7 from the last
//! solution after a ±3 % load step), slowly near the loadability limit (about 300 sweeps at 3.62× case33bw's load,
//! where Newton needs 9) and not at all beyond it. A solve is allowed
//! [`SWEEPS_PER_ITERATION`]` × max_iterations` sweeps (500 at the default 20 iterations)
//! and ends as diverged earlier if the screened mismatch exceeds 10⁶ p.u., or as
//! non-finite if a value is not finite.
//!
//! # Warm start
//!
//! A solve starts from the shared warm start `(vm, va)` of [`super::PowerFlow`] as
//! `V = vm·e^{j va}`. After a converged solve the workspace keeps `V̂`, which is that same
//! expression of the solution it returned, and starts the next solve from it: bit for
//! bit what restarting from the stored `(vm, va)` gives (what a checkpoint restores),
//! without the trigonometry.

use super::newton::Converged;
use super::ybus::{branch_series, Ybus, C64};
use super::PfError;
use crate::network::{BusKind, Network, RadialTree};

/// Sweeps allowed per unit of `PfOptions::max_iterations` (a sweep is far cheaper than
/// a Newton update but converges linearly).
pub const SWEEPS_PER_ITERATION: usize = 25;

/// A screened mismatch above this (p.u.) ends the solve as diverged.
const DIVERGED_PU: f64 = 1e6;

/// Confirmations refused (screen below the tolerance, Newton's mismatch not) before the
/// solve ends as diverged: the tolerance is below the rounding floor of `Y V`.
const MAX_REFUSED: usize = 3;

const ZERO: C64 = C64::new(0.0, 0.0);

/// The tree's constants at one breadth-first position (see the module documentation).
#[derive(Debug, Clone, Copy)]
struct Link {
    /// Breadth-first position of the parent (0 for the slack itself, unused).
    parent: usize,
    /// Current drawn at the parent's end per unit of `D`.
    rho: C64,
    /// Voltage ratio from the parent.
    mu: C64,
    /// Referred series impedance, p.u.
    zeta: C64,
    /// Shunt admittance at the bus (bus shunt and branch charging), p.u.
    y_sh: C64,
    /// `conj(S)` of the current solve's specified injection, p.u.
    s_conj: C64,
}

/// One in-service branch's admittances for its flows (MATPOWER's model, see
/// [`super::ybus`]): `I_f = a V_f − b V_t`, `I_t = e V_t − c V_f`.
#[derive(Debug, Clone, Copy)]
struct Flow {
    /// Index into `Network::branches`.
    k: usize,
    from: usize,
    to: usize,
    /// `(y_s + j b/2)/|t|²`.
    a: C64,
    /// `y_s/t*`.
    b: C64,
    /// `y_s/t`.
    c: C64,
    /// `y_s + j b/2`.
    e: C64,
    /// `1/t`.
    inv_t: C64,
    /// `conj(y_s)`: the series loss is `|V_f/t − V_t|² conj(y_s)`.
    ys_conj: C64,
}

/// Backward/forward sweep workspace for one radial network.
pub(crate) struct Radial {
    /// Dense bus index at each breadth-first position (`order[0]` is the slack).
    order: Vec<usize>,
    links: Vec<Link>,
    /// Whether every tree branch is a line (`ρ = μ = 1`): the sweep skips those products.
    lines_only: bool,
    /// Whether no bus has a shunt admittance (`y = 0`): the sweep skips those products.
    no_shunts: bool,
    flows: Vec<Flow>,
    /// Voltages by position, p.u.
    v: Vec<C64>,
    /// Branch currents `D` by position, p.u.
    d: Vec<C64>,
    /// Injection currents `c = conj(S/V)` by position, p.u.
    c: Vec<C64>,
    /// `V̂` in dense bus order (the converged point), p.u.
    v_dense: Vec<C64>,
    /// `Y V̂` in dense bus order, p.u.
    current: Vec<C64>,
    /// Whether `v` holds `vm·e^{j va}` of the shared warm start.
    warm_valid: bool,
}

/// The network's spanning tree if the sweep can solve it, else why not (in words):
/// exactly one slack and no PV bus, a tree reaching every bus, finite non-zero series
/// admittances and taps.
pub(crate) fn radial_tree_or_reason(net: &Network) -> Result<RadialTree, String> {
    let n = net.n_bus();
    let fields = [
        net.kinds.len(),
        net.vm_setpoint_pu.len(),
        net.shunt_g_pu.len(),
        net.shunt_b_pu.len(),
    ];
    if fields.iter().any(|&len| len != n) {
        return Err(format!("the bus tables have lengths {fields:?}, not {n}"));
    }
    let slacks: Vec<usize> = (0..n)
        .filter(|&i| net.kinds[i] == BusKind::Slack)
        .map(|i| net.bus_numbers[i])
        .collect();
    if slacks.len() != 1 || net.kinds.get(net.slack) != Some(&BusKind::Slack) {
        return Err(format!(
            "the sweep needs exactly one slack bus (the source), the network has {slacks:?}"
        ));
    }
    let pv: Vec<usize> = (0..n)
        .filter(|&i| net.kinds[i] == BusKind::Pv)
        .map(|i| net.bus_numbers[i])
        .collect();
    if !pv.is_empty() {
        return Err(format!(
            "PV buses {pv:?} hold their voltage magnitude, which the sweep cannot impose"
        ));
    }
    let tree = net.check_radial().map_err(|e| e.to_string())?;
    if tree.order.len() != n {
        return Err(format!(
            "the tree from the slack reaches {} of {n} buses",
            tree.order.len()
        ));
    }
    for br in net.branches.iter().filter(|b| b.in_service) {
        let (ys, t) = branch_series(br.r_pu, br.x_pu, br.ratio, br.shift_rad);
        let ok = |z: C64| z.re.is_finite() && z.im.is_finite() && z != ZERO;
        if !(ok(ys) && ok(t) && br.b_pu.is_finite()) {
            return Err(format!(
                "the branch at line {} has no finite series admittance and tap (r = {}, x = {}, ratio = {}, b = {})",
                br.line, br.r_pu, br.x_pu, br.ratio, br.b_pu
            ));
        }
    }
    Ok(tree)
}

impl Radial {
    /// Builds the flat breadth-first tables of `net` on `tree` (from
    /// [`radial_tree_or_reason`]).
    pub(crate) fn new(net: &Network, tree: &RadialTree) -> Radial {
        let n = net.n_bus();
        let mut position = vec![0usize; n];
        for (p, &i) in tree.order.iter().enumerate() {
            position[i] = p;
        }
        let mut y_sh: Vec<C64> = (0..n)
            .map(|i| C64::new(net.shunt_g_pu[i], net.shunt_b_pu[i]))
            .collect();
        for br in net.branches.iter().filter(|b| b.in_service) {
            let (_, t) = branch_series(br.r_pu, br.x_pu, br.ratio, br.shift_rad);
            let ych = C64::new(0.0, br.b_pu / 2.0);
            y_sh[br.from] += ych / t.norm_sqr();
            y_sh[br.to] += ych;
        }
        let one = C64::new(1.0, 0.0);
        let links: Vec<Link> = tree
            .order
            .iter()
            .map(|&i| {
                let mut link = Link {
                    parent: 0,
                    rho: one,
                    mu: one,
                    zeta: ZERO,
                    y_sh: y_sh[i],
                    s_conj: ZERO,
                };
                if let (Some(p), Some(k)) = (tree.parent[i], tree.parent_branch[i]) {
                    let br = &net.branches[k];
                    let (ys, t) = branch_series(br.r_pu, br.x_pu, br.ratio, br.shift_rad);
                    link.parent = position[p];
                    (link.rho, link.mu, link.zeta) = if br.to == i {
                        (one / t.conj(), one / t, one / ys)
                    } else {
                        (t.conj(), t, t.norm_sqr() / ys)
                    };
                }
                link
            })
            .collect();
        Radial {
            order: tree.order.clone(),
            lines_only: links.iter().all(|l| l.rho == one && l.mu == one),
            no_shunts: links.iter().all(|l| l.y_sh == ZERO),
            flows: flows(net),
            links,
            v: vec![ZERO; n],
            d: vec![ZERO; n],
            c: vec![ZERO; n],
            v_dense: vec![ZERO; n],
            current: vec![ZERO; n],
            warm_valid: false,
        }
    }

    /// Forgets the kept `V̂`: the next solve rebuilds its start from `(vm, va)`. To be
    /// called whenever the shared warm start changes other than by a converged sweep.
    pub(crate) fn invalidate(&mut self) {
        self.warm_valid = false;
    }

    /// `V̂` and `Y V̂` (dense order) of the last converged solve, for the result.
    pub(crate) fn voltages_and_currents(&self) -> (&[C64], &[C64]) {
        (&self.v_dense, &self.current)
    }

    /// Sweeps from `(vm, va)` (dense order, the slack's entry already at its set point)
    /// until the confirmed mismatch is below `tolerance_pu`, writing the solution into
    /// `(vm, va)`; `iterations` counts sweeps. On error `(vm, va)` are unspecified.
    pub(crate) fn run(
        &mut self,
        ybus: &Ybus,
        vm: &mut [f64],
        va: &mut [f64],
        s_spec: &[C64],
        tolerance_pu: f64,
        max_sweeps: usize,
    ) -> Result<Converged, PfError> {
        self.start(vm, va, s_spec);
        let (mut sweeps, mut refused) = (0, 0);
        loop {
            let screen = self.sweep();
            sweeps += 1;
            if screen.is_nan() {
                return Err(PfError::NonFinite { iteration: sweeps });
            }
            if screen < tolerance_pu {
                let exact = self.confirm(ybus, vm, va, s_spec);
                if !exact.is_finite() {
                    return Err(PfError::NonFinite { iteration: sweeps });
                }
                if exact < tolerance_pu {
                    self.warm_valid = true;
                    return Ok(Converged {
                        iterations: sweeps,
                        mismatch_pu: exact,
                    });
                }
                refused += 1;
                if refused >= MAX_REFUSED {
                    return Err(PfError::Diverged {
                        iterations: sweeps,
                        mismatch_pu: exact,
                    });
                }
            }
            if sweeps >= max_sweeps || screen > DIVERGED_PU {
                return Err(PfError::Diverged {
                    iterations: sweeps,
                    mismatch_pu: screen,
                });
            }
        }
    }

    /// Loads the injections and, unless `v` already holds it, the start `vm·e^{j va}`.
    fn start(&mut self, vm: &[f64], va: &[f64], s_spec: &[C64]) {
        for (link, &i) in self.links.iter_mut().zip(&self.order) {
            link.s_conj = s_spec[i].conj();
        }
        if !self.warm_valid {
            for (v, &i) in self.v.iter_mut().zip(&self.order) {
                *v = C64::from_polar(vm[i], va[i]);
            }
        }
        self.warm_valid = false;
    }

    /// One backward and one forward sweep; returns the screened `‖ΔP, ΔQ‖∞` at the new
    /// voltages (NaN if any term is not finite).
    fn sweep(&mut self) -> f64 {
        match (self.lines_only, self.no_shunts) {
            (true, true) => self.sweep_with::<false, false>(),
            (true, false) => self.sweep_with::<false, true>(),
            (false, true) => self.sweep_with::<true, false>(),
            (false, false) => self.sweep_with::<true, true>(),
        }
    }

    /// [`Self::sweep`], with the products by `ρ` and `μ` only if `TAPS` and those by the
    /// shunt admittance only if `SHUNTS` (else they are by 1 and by 0).
    fn sweep_with<const TAPS: bool, const SHUNTS: bool>(&mut self) -> f64 {
        // Slices of one length, so that only the parent's index is bounds-checked.
        let links = &self.links[..];
        let n = links.len();
        let (v, d, c) = (&mut self.v[..n], &mut self.d[..n], &mut self.c[..n]);
        d[0] = ZERO;
        for p in (1..n).rev() {
            let link = &links[p];
            let vp = v[p];
            let cp = link.s_conj * vp * (1.0 / vp.norm_sqr());
            c[p] = cp;
            let own = if SHUNTS { link.y_sh * vp - cp } else { -cp };
            let dp = d[p] + own;
            d[p] = dp;
            d[link.parent] += if TAPS { link.rho * dp } else { dp };
        }
        let (mut norm, mut total) = (0.0f64, 0.0f64);
        for p in 1..n {
            let link = &links[p];
            let up = if TAPS {
                link.mu * v[link.parent]
            } else {
                v[link.parent]
            };
            let new = up - link.zeta * d[p];
            // The children's sums start again at zero in the next backward sweep.
            d[p] = ZERO;
            let dv = new - v[p];
            let mut ds = c[p].conj() * dv;
            if SHUNTS {
                ds += new * (link.y_sh * dv).conj();
            }
            let (re, im) = (ds.re.abs(), ds.im.abs());
            // Plain comparisons (a NaN is caught by the sum, not by the maximum).
            let a = if re > im { re } else { im };
            norm = if a > norm { a } else { norm };
            total += re + im;
            v[p] = new;
        }
        if total.is_finite() {
            norm
        } else {
            f64::NAN
        }
    }

    /// Writes `(|V|, arg V)` of the non-slack buses into `(vm, va)`, sets `v` and
    /// `v_dense` to `V̂ = vm·e^{j va}`, `current` to `Y V̂`, and returns Newton's
    /// mismatch `‖ΔP, ΔQ‖∞` there (infinite if not finite).
    fn confirm(&mut self, ybus: &Ybus, vm: &mut [f64], va: &mut [f64], s_spec: &[C64]) -> f64 {
        let slack = self.order[0];
        self.v[0] = C64::from_polar(vm[slack], va[slack]);
        self.v_dense[slack] = self.v[0];
        for (v, &i) in self.v.iter_mut().zip(&self.order).skip(1) {
            vm[i] = v.norm_sqr().sqrt();
            va[i] = v.arg();
            *v = C64::from_polar(vm[i], va[i]);
            self.v_dense[i] = *v;
        }
        ybus.mul(&self.v_dense, &mut self.current);
        let (mut norm, mut total) = (0.0f64, 0.0f64);
        for (i, spec) in s_spec.iter().enumerate().filter(|&(i, _)| i != slack) {
            let ds = self.v_dense[i] * self.current[i].conj() - spec;
            let a = ds.re.abs().max(ds.im.abs());
            norm = norm.max(a);
            total += a;
        }
        if !total.is_finite() {
            f64::INFINITY
        } else {
            norm
        }
    }

    /// Fills the branch flows and losses of `sol` from `V̂` (dense order), the way
    /// Newton's result does, with the admittances computed once.
    pub(crate) fn branch_flows(&self, sol: &mut super::PfSolution) {
        let v = &self.v_dense;
        for f in &self.flows {
            let (vf, vt) = (v[f.from], v[f.to]);
            let i_f = f.a * vf - f.b * vt;
            let i_t = f.e * vt - f.c * vf;
            let (sf, st) = (vf * i_f.conj(), vt * i_t.conj());
            let loss = (vf * f.inv_t - vt).norm_sqr() * f.ys_conj;
            sol.p_from_pu[f.k] = sf.re;
            sol.q_from_pu[f.k] = sf.im;
            sol.p_to_pu[f.k] = st.re;
            sol.q_to_pu[f.k] = st.im;
            sol.p_loss_branch_pu[f.k] = loss.re;
            sol.q_loss_branch_pu[f.k] = loss.im;
            sol.p_loss_pu += loss.re;
            sol.q_loss_pu += loss.im;
        }
    }
}

/// The flow admittances of every in-service branch.
fn flows(net: &Network) -> Vec<Flow> {
    let one = C64::new(1.0, 0.0);
    net.branches
        .iter()
        .enumerate()
        .filter(|(_, b)| b.in_service)
        .map(|(k, br)| {
            let (ys, t) = branch_series(br.r_pu, br.x_pu, br.ratio, br.shift_rad);
            let ych = C64::new(0.0, br.b_pu / 2.0);
            Flow {
                k,
                from: br.from,
                to: br.to,
                a: (ys + ych) / t.norm_sqr(),
                b: ys / t.conj(),
                c: ys / t,
                e: ys + ych,
                inv_t: one / t,
                ys_conj: ys.conj(),
            }
        })
        .collect()
}
