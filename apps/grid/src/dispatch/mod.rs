//! Multi-period storage dispatch on a radial feeder: one convex program over a horizon of
//! `T` periods of `Δt` hours, batteries at given buses, energy coupling the periods.
//!
//! For each period `t` and site `c`: charging power `p_{c,t}` (MW, positive = charging,
//! `|p| ≤ p̄_c`), stored energy `e_{c,t} = e_{c,t−1} + Δt p_{c,t}` (MWh, lossless, in
//! `[e_c, ē_c]`), and at each watched bus `b` a band slack `s_{b,t} ≥ 0` with
//! `s ≥ v − |V_b|`, `s ≥ |V_b| − v̄` (p.u.). The objective, in the price's money unit:
//!
//! ```text
//! minimise  Σ_t ρ_t Δt P_sub,t  +  c_v Σ_t Σ_b s_{b,t}
//! ```
//!
//! with `P_sub,t` the substation import (MW) and `ρ_t` the price per MWh. Two network
//! models ([`FlowModel`]):
//!
//! * **LinDistFlow** (lossless, linear in `V`; Baran & Wu 1989): with `d_i` the net load
//!   and `R_ji = Σ r` over the branches shared by the paths from the substation to `j` and
//!   to `i` (likewise `X_ji`), `V_j = V_0 − Σ_i (R_ji P_i + X_ji Q_i) / V_0` and
//!   `P_sub = Σ_i P_i`, where `P_i = d_i + Σ_{c@i} p_c`. The network is eliminated: the
//!   program has only `p, e, s` and is a linear program.
//! * **Branch-flow SOCP** (DistFlow with losses; Farivar & Low 2013): per period the flows
//!   `P_j, Q_j` into each bus's parent branch, `w_j = V_j²` and `l_j = |I_j|²`,
//!
//!   ```text
//!   P_j − r l_j − Σ_{k∈C(j)} P_k − Σ_{c@j} p_c = d_j,    Q_j − x l_j − Σ_{k∈C(j)} Q_k = d^q_j,
//!   w_j = w_i − 2 (r P_j + x Q_j) + (r² + x²) l_j,       P_j² + Q_j² ≤ w_i l_j (relaxed from =),
//!   ```
//!
//!   the lower band exactly as `(v − s)² ≤ w` (a cone) and the upper band by the tangent
//!   `s ≥ (w − v̄²) / (2 v̄)`. The relaxation is exact when every cone is tight at the
//!   optimum; [`Plan::cone_gap_pu`] says how far it is from that.
//!
//! Powers are MW, energies MWh, voltages p.u.; buses are the network's dense indices.

mod program;

use crate::network::{BusKind, Network, RadialTree};
use program::{Program, Row};

/// A battery: where it is and its limits.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StorageSite {
    /// Dense bus index (not the slack).
    pub bus: usize,
    /// Lowest stored energy, MWh.
    pub energy_min_mwh: f64,
    /// Highest stored energy, MWh.
    pub energy_max_mwh: f64,
    /// Charge and discharge limit, MW.
    pub power_max_mw: f64,
}

/// The dispatch problem apart from a horizon's data.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DispatchSpec {
    /// The batteries.
    pub sites: Vec<StorageSite>,
    /// Period length, hours.
    pub dt_h: f64,
    /// Voltage band `[v, v̄]`, p.u.
    pub v_min_pu: f64,
    /// Upper end of the band, p.u.
    pub v_max_pu: f64,
    /// Buses whose band is penalised (dense indices).
    pub watched: Vec<usize>,
    /// `c_v`: cost per p.u. of band violation per watched bus per period.
    pub penalty_per_pu: f64,
}

/// The network model a plan is made on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FlowModel {
    /// Lossless linear DistFlow: a linear program.
    LinDistFlow,
    /// The branch-flow SOCP relaxation with losses.
    BranchFlowSocp,
}

/// One horizon's data: `T` periods.
#[derive(Debug, Clone, Copy)]
pub struct Horizon<'a> {
    /// Net active load (load − generation) per period and bus, MW.
    pub load_p_mw: &'a [Vec<f64>],
    /// Net reactive load per period and bus, Mvar.
    pub load_q_mvar: &'a [Vec<f64>],
    /// Price per MWh of import, per period.
    pub price_per_mwh: &'a [f64],
    /// Stored energy of each site before the first period, MWh.
    pub energy0_mwh: &'a [f64],
    /// Stored energy each site must end the horizon with, MWh (`None`: free). A target
    /// out of reach (farther from `energy0_mwh` than `T Δt p̄`, or outside the site's
    /// limits) is moved to the nearest reachable energy, so that a rounding error in the
    /// start energy never makes the program infeasible.
    pub energy_end_mwh: Option<&'a [f64]>,
}

/// An optimal plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Plan {
    /// Charging power per period and site, MW.
    pub power_mw: Vec<Vec<f64>>,
    /// Stored energy at the end of each period per site, MWh.
    pub energy_mwh: Vec<Vec<f64>>,
    /// The model's voltage magnitude per period at each watched bus, p.u.
    pub vm_pu: Vec<Vec<f64>>,
    /// The model's substation import per period, MW.
    pub import_mw: Vec<f64>,
    /// The objective: import cost plus band penalty.
    pub objective: f64,
    /// Largest `w_i l_j − P_j² − Q_j²` over branches and periods, p.u.² (0 for
    /// LinDistFlow): zero when the relaxation is exact.
    pub cone_gap_pu: f64,
}

/// Why no plan was made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DispatchError {
    /// The network, specification or horizon is not one this model handles.
    #[error("storage dispatch: {0}")]
    Input(String),
    /// The solver did not reach an optimum.
    #[error("storage dispatch ({what}): the solver stopped with {status}")]
    Solver {
        /// Which program.
        what: String,
        /// Its status.
        status: String,
    },
}

/// Per non-slack bus: its parent branch's data.
#[derive(Debug, Clone, Copy)]
struct TreeBranch {
    bus: usize,
    parent: usize,
    r: f64,
    x: f64,
}

/// A network and dispatch specification, checked and prepared once; [`Self::plan`] solves
/// a horizon.
#[derive(Debug, Clone)]
pub struct Dispatcher {
    spec: DispatchSpec,
    base_mva: f64,
    slack: usize,
    v0: f64,
    /// Non-slack buses in breadth-first order, each after its parent.
    branches: Vec<TreeBranch>,
    /// Position of each bus in `branches` (`None` for the slack).
    position: Vec<Option<usize>>,
    /// `R_ji`, `X_ji` for `j` in `watched`, every `i` (p.u.).
    r_watch: Vec<Vec<f64>>,
    x_watch: Vec<Vec<f64>>,
}

impl Dispatcher {
    /// Checks that the network is a radial feeder of constant-power loads without shunts,
    /// line charging or transformers (which neither model has), and the specification.
    pub fn new(net: &Network, spec: DispatchSpec) -> Result<Dispatcher, DispatchError> {
        let bad = |m: String| Err(DispatchError::Input(m));
        let tree: RadialTree = net
            .check_radial()
            .map_err(|e| DispatchError::Input(e.to_string()))?;
        if net.kinds.contains(&BusKind::Pv) {
            return bad(format!(
                "{}: generator (PV) buses are not modelled",
                net.name
            ));
        }
        if net
            .shunt_g_pu
            .iter()
            .chain(&net.shunt_b_pu)
            .any(|&v| v != 0.0)
            || net
                .branches
                .iter()
                .any(|b| b.in_service && (b.b_pu != 0.0 || b.ratio != 1.0 || b.shift_rad != 0.0))
        {
            return bad(format!(
                "{}: shunts, line charging and transformers are not modelled",
                net.name
            ));
        }
        let n = net.n_bus();
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(spec.dt_h) || !positive(spec.penalty_per_pu) && spec.penalty_per_pu != 0.0 {
            return bad(format!(
                "dt_h = {} must be positive and penalty_per_pu = {} non-negative",
                spec.dt_h, spec.penalty_per_pu
            ));
        }
        if !(positive(spec.v_min_pu) && spec.v_min_pu < spec.v_max_pu && spec.v_max_pu.is_finite())
        {
            return bad(format!(
                "voltage band [{}, {}] is not an interval of positive numbers",
                spec.v_min_pu, spec.v_max_pu
            ));
        }
        for (i, s) in spec.sites.iter().enumerate() {
            if s.bus >= n || s.bus == net.slack {
                return bad(format!(
                    "site {i}: bus index {} is not a non-slack bus of {}",
                    s.bus, net.name
                ));
            }
            if !(s.energy_min_mwh.is_finite()
                && s.energy_min_mwh >= 0.0
                && s.energy_min_mwh <= s.energy_max_mwh
                && s.energy_max_mwh.is_finite()
                && positive(s.power_max_mw))
            {
                return bad(format!("site {i}: limits {s:?} are not valid"));
            }
        }
        if let Some(&b) = spec.watched.iter().find(|&&b| b >= n || b == net.slack) {
            return bad(format!("watched bus index {b} is not a non-slack bus"));
        }
        let mut branches = Vec::with_capacity(n - 1);
        let mut position = vec![None; n];
        for &bus in tree.order.iter().skip(1) {
            let (Some(parent), Some(k)) = (tree.parent[bus], tree.parent_branch[bus]) else {
                return bad(format!("bus index {bus} has no parent branch"));
            };
            position[bus] = Some(branches.len());
            let br = &net.branches[k];
            branches.push(TreeBranch {
                bus,
                parent,
                r: br.r_pu,
                x: br.x_pu,
            });
        }
        // Path from the substation to each bus, as a set of buses whose parent branch it uses.
        let mut on_path = vec![vec![false; n]; n];
        for b in &branches {
            let mut path = on_path[b.parent].clone();
            path[b.bus] = true;
            on_path[b.bus] = path;
        }
        let shared = |j: usize, i: usize, f: fn(&TreeBranch) -> f64| -> f64 {
            branches
                .iter()
                .filter(|b| on_path[j][b.bus] && on_path[i][b.bus])
                .map(f)
                .sum()
        };
        let r_watch = spec
            .watched
            .iter()
            .map(|&j| (0..n).map(|i| shared(j, i, |b| b.r)).collect())
            .collect();
        let x_watch = spec
            .watched
            .iter()
            .map(|&j| (0..n).map(|i| shared(j, i, |b| b.x)).collect())
            .collect();
        Ok(Dispatcher {
            spec,
            base_mva: net.base_mva,
            slack: net.slack,
            v0: net.vm_setpoint_pu[net.slack],
            branches,
            position,
            r_watch,
            x_watch,
        })
    }

    /// The specification.
    pub fn spec(&self) -> &DispatchSpec {
        &self.spec
    }

    /// LinDistFlow's voltage at each watched bus for net loads `p_mw`, `q_mvar` per bus
    /// (batteries included in them), p.u.
    pub fn linear_voltages(&self, p_mw: &[f64], q_mvar: &[f64]) -> Vec<f64> {
        let s = self.base_mva;
        (0..self.spec.watched.len())
            .map(|w| {
                let drop: f64 = (0..p_mw.len())
                    .map(|i| self.r_watch[w][i] * p_mw[i] / s + self.x_watch[w][i] * q_mvar[i] / s)
                    .sum();
                self.v0 - drop / self.v0
            })
            .collect()
    }

    fn check_horizon(&self, h: &Horizon<'_>) -> Result<usize, DispatchError> {
        let t = h.price_per_mwh.len();
        let n = self.position.len();
        let bad = |m: String| Err(DispatchError::Input(m));
        if t == 0 || h.load_p_mw.len() != t || h.load_q_mvar.len() != t {
            return bad(format!(
                "a horizon needs as many load rows as prices (> 0): {} P rows, {} Q rows, {t} prices",
                h.load_p_mw.len(),
                h.load_q_mvar.len()
            ));
        }
        if let Some((k, row)) = h
            .load_p_mw
            .iter()
            .chain(h.load_q_mvar)
            .enumerate()
            .find(|(_, r)| r.len() != n || r.iter().any(|v| !v.is_finite()))
        {
            return bad(format!(
                "load row {} has {} values or a non-finite one; the network has {n} buses",
                k % t,
                row.len()
            ));
        }
        if let Some(p) = h.price_per_mwh.iter().find(|p| !p.is_finite()) {
            return bad(format!("price {p} is not finite"));
        }
        if h.energy0_mwh.len() != self.spec.sites.len() {
            return bad(format!(
                "{} initial energies for {} sites",
                h.energy0_mwh.len(),
                self.spec.sites.len()
            ));
        }
        if let Some(end) = h.energy_end_mwh {
            if end.len() != self.spec.sites.len() || end.iter().any(|e| !e.is_finite()) {
                return bad(format!(
                    "{} end energies (finite) for {} sites: {end:?}",
                    end.len(),
                    self.spec.sites.len()
                ));
            }
        }
        for (c, (s, &e)) in self.spec.sites.iter().zip(h.energy0_mwh).enumerate() {
            let tol = 1e-9 * s.energy_max_mwh.max(1.0);
            if !(e >= s.energy_min_mwh - tol && e <= s.energy_max_mwh + tol) {
                return bad(format!(
                    "site {c}: initial energy {e} MWh is outside [{}, {}]",
                    s.energy_min_mwh, s.energy_max_mwh
                ));
            }
        }
        Ok(t)
    }

    /// Adds the storage rows of period `t` (`p`, `e` columns at `col_p`, `col_e`, the
    /// previous period's `e` at `prev_e`; `last` when it ends the horizon of `t_len`
    /// periods, where [`Horizon::energy_end_mwh`] fixes `e`).
    fn storage_rows(
        &self,
        prog: &mut Program,
        cols: [usize; 2],
        prev_e: Option<usize>,
        h: &Horizon<'_>,
        last: Option<usize>,
    ) {
        let s = self.base_mva;
        let [col_p, col_e] = cols;
        if let (Some(t_len), Some(end)) = (last, h.energy_end_mwh) {
            for (c, site) in self.spec.sites.iter().enumerate() {
                let e0 = h.energy0_mwh[c].clamp(site.energy_min_mwh, site.energy_max_mwh);
                let reach = t_len as f64 * self.spec.dt_h * site.power_max_mw;
                let target = end[c]
                    .clamp(e0 - reach, e0 + reach)
                    .clamp(site.energy_min_mwh, site.energy_max_mwh);
                prog.equal(Row::new(target / s).with(col_e + c, 1.0));
            }
        }
        for (c, site) in self.spec.sites.iter().enumerate() {
            let (p, e) = (col_p + c, col_e + c);
            // e_t − e_{t−1} − Δt p_t = 0 (per unit: MWh / base).
            let mut row = Row::new(if prev_e.is_none() {
                h.energy0_mwh[c].clamp(site.energy_min_mwh, site.energy_max_mwh) / s
            } else {
                0.0
            })
            .with(e, 1.0)
            .with(p, -self.spec.dt_h);
            if let Some(prev) = prev_e {
                row = row.with(prev + c, -1.0);
            }
            prog.equal(row);
            prog.bound(p, -site.power_max_mw / s, site.power_max_mw / s);
            prog.bound(e, site.energy_min_mwh / s, site.energy_max_mwh / s);
        }
    }

    /// The optimal plan of `horizon` on `model`.
    pub fn plan(&self, model: FlowModel, horizon: &Horizon<'_>) -> Result<Plan, DispatchError> {
        let t_len = self.check_horizon(horizon)?;
        match model {
            FlowModel::LinDistFlow => self.plan_linear(horizon, t_len),
            FlowModel::BranchFlowSocp => self.plan_socp(horizon, t_len),
        }
    }

    fn plan_linear(&self, h: &Horizon<'_>, t_len: usize) -> Result<Plan, DispatchError> {
        let (n_s, n_w, s) = (
            self.spec.sites.len(),
            self.spec.watched.len(),
            self.base_mva,
        );
        let per = 2 * n_s + n_w;
        let mut prog = Program::new(per * t_len);
        let (vmin, vmax) = (self.spec.v_min_pu, self.spec.v_max_pu);
        let mut v_base = Vec::with_capacity(t_len);
        for t in 0..t_len {
            let (col_p, col_e, col_s) = (t * per, t * per + n_s, t * per + 2 * n_s);
            self.storage_rows(
                &mut prog,
                [col_p, col_e],
                t.checked_sub(1).map(|p| p * per + n_s),
                h,
                (t + 1 == t_len).then_some(t_len),
            );
            let dt_cost = h.price_per_mwh[t] * self.spec.dt_h * s;
            for c in 0..n_s {
                prog.q[col_p + c] = dt_cost;
            }
            let vb = self.linear_voltages(&h.load_p_mw[t], &h.load_q_mvar[t]);
            for (w, &v) in vb.iter().enumerate() {
                let sw = col_s + w;
                prog.q[sw] = self.spec.penalty_per_pu;
                prog.at_most(Row::new(0.0).with(sw, -1.0));
                // V = v_b − Σ_c R_{w,c} p_c / V0. A band row that no feasible p can
                // violate is left out (exact; it makes the program about a third smaller).
                let mut upper = Row::new(vmax - v).with(sw, -1.0);
                let mut lower = Row::new(v - vmin).with(sw, -1.0);
                let mut reach = 0.0;
                for (c, site) in self.spec.sites.iter().enumerate() {
                    let k = self.r_watch[w][site.bus] / self.v0;
                    upper = upper.with(col_p + c, -k);
                    lower = lower.with(col_p + c, k);
                    reach += k.abs() * site.power_max_mw / s;
                }
                if v + reach > vmax {
                    prog.at_most(upper);
                }
                if v - reach < vmin {
                    prog.at_most(lower);
                }
            }
            v_base.push(vb);
        }
        let x = prog.solve("LinDistFlow")?;
        let mut plan = self.storage_plan(&x, t_len, per, 0, n_s);
        for (t, vb) in v_base.iter().enumerate() {
            let p = &plan.power_mw[t];
            let vm = (0..n_w)
                .map(|w| {
                    vb[w]
                        - self
                            .spec
                            .sites
                            .iter()
                            .zip(p)
                            .map(|(site, pc)| self.r_watch[w][site.bus] * pc / s)
                            .sum::<f64>()
                            / self.v0
                })
                .collect();
            plan.vm_pu.push(vm);
            plan.import_mw
                .push(h.load_p_mw[t].iter().sum::<f64>() + p.iter().sum::<f64>());
        }
        plan.objective = self.objective(&plan, h);
        Ok(plan)
    }

    fn plan_socp(&self, h: &Horizon<'_>, t_len: usize) -> Result<Plan, DispatchError> {
        let (n_s, n_w, s) = (
            self.spec.sites.len(),
            self.spec.watched.len(),
            self.base_mva,
        );
        let m = self.branches.len();
        // Per period: P, Q, w, l (m each), p, e (n_s each), s (n_w).
        let per = 4 * m + 2 * n_s + n_w;
        let mut prog = Program::new(per * t_len);
        let (vmin, vmax) = (self.spec.v_min_pu, self.spec.v_max_pu);
        let w0 = self.v0 * self.v0;
        for t in 0..t_len {
            let o = t * per;
            let (cp, cq, cw, cl) = (o, o + m, o + 2 * m, o + 3 * m);
            let (col_p, col_e, col_s) = (o + 4 * m, o + 4 * m + n_s, o + 4 * m + 2 * n_s);
            self.storage_rows(
                &mut prog,
                [col_p, col_e],
                t.checked_sub(1).map(|p| p * per + 4 * m + n_s),
                h,
                (t + 1 == t_len).then_some(t_len),
            );
            let dt_cost = h.price_per_mwh[t] * self.spec.dt_h * s;
            for (k, b) in self.branches.iter().enumerate() {
                let (dp, dq) = (h.load_p_mw[t][b.bus] / s, h.load_q_mvar[t][b.bus] / s);
                let mut active = Row::new(dp).with(cp + k, 1.0).with(cl + k, -b.r);
                let mut reactive = Row::new(dq).with(cq + k, 1.0).with(cl + k, -b.x);
                for (kc, c) in self.branches.iter().enumerate() {
                    if c.parent == b.bus {
                        active = active.with(cp + kc, -1.0);
                        reactive = reactive.with(cq + kc, -1.0);
                    }
                }
                for (c, site) in self.spec.sites.iter().enumerate() {
                    if site.bus == b.bus {
                        active = active.with(col_p + c, -1.0);
                    }
                }
                prog.equal(active);
                prog.equal(reactive);
                let z2 = b.r * b.r + b.x * b.x;
                let parent_w = self.position[b.parent].map(|kp| cw + kp);
                let mut drop = Row::new(if parent_w.is_none() { w0 } else { 0.0 })
                    .with(cw + k, 1.0)
                    .with(cp + k, 2.0 * b.r)
                    .with(cq + k, 2.0 * b.x)
                    .with(cl + k, -z2);
                // ‖(2P, 2Q, w_i − l)‖ ≤ w_i + l.
                let mut sum =
                    Row::new(if parent_w.is_none() { w0 } else { 0.0 }).with(cl + k, -1.0);
                let mut diff =
                    Row::new(if parent_w.is_none() { w0 } else { 0.0 }).with(cl + k, 1.0);
                if let Some(pw) = parent_w {
                    drop = drop.with(pw, -1.0);
                    sum = sum.with(pw, -1.0);
                    diff = diff.with(pw, -1.0);
                }
                prog.equal(drop);
                prog.cone(vec![
                    sum,
                    Row::new(0.0).with(cp + k, -2.0),
                    Row::new(0.0).with(cq + k, -2.0),
                    diff,
                ]);
                if b.parent == self.slack {
                    prog.q[cp + k] += dt_cost;
                }
            }
            for (w, &bus) in self.spec.watched.iter().enumerate() {
                let (sw, kw) = (col_s + w, cw + self.position[bus].unwrap_or(0));
                prog.q[sw] = self.spec.penalty_per_pu;
                prog.at_most(Row::new(0.0).with(sw, -1.0));
                // (v − s)² ≤ w  ⇔  ‖(2(v − s), w − 1)‖ ≤ w + 1.
                prog.cone(vec![
                    Row::new(1.0).with(kw, -1.0),
                    Row::new(2.0 * vmin).with(sw, 2.0),
                    Row::new(-1.0).with(kw, -1.0),
                ]);
                // s ≥ (w − v̄²) / (2 v̄).
                prog.at_most(
                    Row::new(vmax / 2.0)
                        .with(kw, 1.0 / (2.0 * vmax))
                        .with(sw, -1.0),
                );
            }
        }
        let x = prog.solve("branch-flow SOCP")?;
        let mut plan = self.storage_plan(&x, t_len, per, 4 * m, n_s);
        for t in 0..t_len {
            let o = t * per;
            let wv = |bus: usize| match self.position[bus] {
                Some(k) => x[o + 2 * m + k],
                None => w0,
            };
            plan.vm_pu.push(
                self.spec
                    .watched
                    .iter()
                    .map(|&b| wv(b).max(0.0).sqrt())
                    .collect(),
            );
            let mut import = h.load_p_mw[t][self.slack] / s;
            for (k, b) in self.branches.iter().enumerate() {
                let (p, q, l) = (x[o + k], x[o + m + k], x[o + 3 * m + k]);
                plan.cone_gap_pu = plan.cone_gap_pu.max(wv(b.parent) * l - p * p - q * q);
                if b.parent == self.slack {
                    import += p;
                }
            }
            plan.import_mw.push(import * s);
        }
        plan.objective = self.objective(&plan, h);
        Ok(plan)
    }

    /// The storage part of a solution `x` (per-period blocks of `per` columns, `p` at
    /// `offset`, `e` after it), in MW and MWh.
    fn storage_plan(&self, x: &[f64], t_len: usize, per: usize, offset: usize, n_s: usize) -> Plan {
        let s = self.base_mva;
        let block = |t: usize, at: usize| -> Vec<f64> {
            x[t * per + at..t * per + at + n_s]
                .iter()
                .map(|v| v * s)
                .collect()
        };
        Plan {
            power_mw: (0..t_len).map(|t| block(t, offset)).collect(),
            energy_mwh: (0..t_len).map(|t| block(t, offset + n_s)).collect(),
            vm_pu: Vec::with_capacity(t_len),
            import_mw: Vec::with_capacity(t_len),
            objective: 0.0,
            cone_gap_pu: 0.0,
        }
    }

    /// `Σ ρ Δt P_sub + c_v Σ band violation` of the plan's own model values.
    fn objective(&self, plan: &Plan, h: &Horizon<'_>) -> f64 {
        let (vmin, vmax) = (self.spec.v_min_pu, self.spec.v_max_pu);
        plan.import_mw
            .iter()
            .zip(h.price_per_mwh)
            .map(|(p, rho)| rho * self.spec.dt_h * p)
            .sum::<f64>()
            + self.spec.penalty_per_pu
                * plan
                    .vm_pu
                    .iter()
                    .flatten()
                    .map(|&v| (vmin - v).max(v - vmax).max(0.0))
                    .sum::<f64>()
    }
}

#[cfg(test)]
mod tests;
