//! Settings of the OPF and its base policies, with the paper's defaults.

use crate::network::Network;
use serde::{Deserialize, Serialize};

use super::OpfError;
use crate::pf::PfOptions;

/// How the voltage band enters the OPF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum BandMode {
    /// Violations allowed at a price of `c_v` per p.u. (slack variables): every scenario
    /// gets the least-cost compromise.
    #[default]
    Soft,
    /// `v_min ≤ V ≤ v_max` as constraints; an infeasible band is a solver failure.
    Hard,
}

/// Interior-point settings passed to clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// Absolute duality-gap tolerance (objective in MW).
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Primal and dual feasibility tolerance.
    pub tol_feas: f64,
    /// Interior-point iterations allowed per solve.
    pub max_iter: u32,
    /// Wall-time limit per solve, seconds (`None`: no limit).
    pub time_limit_s: Option<f64>,
    /// clarabel's iterative refinement of each KKT solve. Off by default: on these
    /// well-scaled problems it changes neither the iteration count nor the optimum (to
    /// 1e-12 MW) and costs about 40 % of the solve time.
    pub iterative_refinement: bool,
    /// Accept clarabel's `AlmostSolved` (reduced accuracy) as a solution; its status is
    /// then recorded in [`super::OpfSolution::status`]. When false it is an error.
    pub accept_almost_solved: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            tol_gap_abs: 1e-9,
            tol_gap_rel: 1e-9,
            tol_feas: 1e-9,
            max_iter: 100,
            time_limit_s: None,
            iterative_refinement: false,
            accept_almost_solved: true,
        }
    }
}

/// Settings of the DistFlow SOCP OPF and the MBO/AMBO base policies.
///
/// Objective (MW): `loss_MW + c_v · Σ_i [max(V_i − v_max, 0) + max(v_min − V_i, 0)]`, the
/// negative of the RL reward.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpfConfig {
    /// Price of voltage violation, MW per p.u. of summed violation.
    pub c_v: f64,
    /// Lower edge of the voltage band, p.u.
    pub v_min: f64,
    /// Upper edge of the voltage band, p.u.
    pub v_max: f64,
    /// Soft (default) or hard voltage band.
    pub band: BandMode,
    /// AMBO's factor on branch r and x; `None` takes the paper's value for the case
    /// ([`paper_rx_scale`]); in [`MIN_RX_SCALE`]`..=`[`MAX_RX_SCALE`].
    pub rx_scale: Option<f64>,
    /// The relaxation counts as exact when its fictitious loss
    /// `Σ r (l − (P² + Q²)/w)` is at most this, kW; above it the solution is repaired.
    pub exactness_tol_kw: f64,
    /// Most SOCP solves of the sequential repair (the first, relaxed solve not counted).
    pub repair_max_solves: usize,
    /// The repair stops when no device Q moves more than this between solves, MVAr.
    pub repair_q_tol_mvar: f64,
    /// Interior-point settings.
    pub solver: SolverSettings,
    /// Newton-Raphson settings of every AC power flow (evaluation and repair).
    pub pf: PfOptions,
}

impl Default for OpfConfig {
    fn default() -> Self {
        OpfConfig {
            c_v: 50.0,
            v_min: 0.95,
            v_max: 1.05,
            band: BandMode::Soft,
            rx_scale: None,
            exactness_tol_kw: 1e-3,
            repair_max_solves: 30,
            repair_q_tol_mvar: 1e-4,
            solver: SolverSettings::default(),
            pf: PfOptions::default(),
        }
    }
}

/// Largest violation weight accepted, MW per p.u. (the paper's is 50; far beyond this the
/// SOCP's objective is all penalty and its scaling fails).
pub const MAX_C_V: f64 = 1e6;

/// Smallest AMBO impedance factor accepted (a model with 1 % of the feeder's impedance).
pub const MIN_RX_SCALE: f64 = 0.01;
/// Largest AMBO impedance factor accepted (100× the feeder's impedance; the paper's are
/// below 2, and far beyond this the SOCP's scaling fails with a solver status).
pub const MAX_RX_SCALE: f64 = 100.0;

/// The one check of an AMBO impedance factor (configuration or library caller):
/// [`MIN_RX_SCALE`]` ≤ f ≤ `[`MAX_RX_SCALE`].
pub fn check_rx_scale(f: f64) -> Result<(), String> {
    if (MIN_RX_SCALE..=MAX_RX_SCALE).contains(&f) {
        Ok(())
    } else {
        Err(format!(
            "rx_scale must be in {MIN_RX_SCALE}..={MAX_RX_SCALE} (the approximate model's r and x are the case's times it), got {f:e}"
        ))
    }
}

/// The paper's AMBO impedance factor: 1.5 for `case33bw` and `case69`, 1.3 for
/// `case118zh`; `None` for other cases.
pub fn paper_rx_scale(case_name: &str) -> Option<f64> {
    match case_name {
        "case33bw" | "case69" => Some(1.5),
        "case118zh" => Some(1.3),
        _ => None,
    }
}

impl OpfConfig {
    /// Checks every field once: finite positive prices and tolerances, `0 < v_min < v_max`.
    pub fn validate(&self) -> Result<(), OpfError> {
        let bad = |what: String| Err(OpfError::Config(what));
        let positive = [
            ("exactness_tol_kw", self.exactness_tol_kw),
            ("repair_q_tol_mvar", self.repair_q_tol_mvar),
            ("solver.tol_gap_abs", self.solver.tol_gap_abs),
            ("solver.tol_gap_rel", self.solver.tol_gap_rel),
            ("solver.tol_feas", self.solver.tol_feas),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be a positive number, got {v}"));
            }
        }
        if !(0.0..=MAX_C_V).contains(&self.c_v) {
            return bad(format!(
                "c_v must be in 0..={MAX_C_V:e} (MW per p.u. of violation), got {:e}",
                self.c_v
            ));
        }
        if !(self.v_min.is_finite() && self.v_max.is_finite() && 0.0 < self.v_min)
            || self.v_min >= self.v_max
        {
            return bad(format!(
                "need 0 < v_min < v_max, got v_min = {}, v_max = {}",
                self.v_min, self.v_max
            ));
        }
        if let Some(f) = self.rx_scale {
            check_rx_scale(f).map_err(OpfError::Config)?;
        }
        if let Some(t) = self.solver.time_limit_s {
            if t.is_nan() || t <= 0.0 {
                return bad(format!("solver.time_limit_s must be positive, got {t}"));
            }
        }
        if self.solver.max_iter == 0 {
            return bad("solver.max_iter must be at least 1".into());
        }
        self.pf
            .validate()
            .map_err(|e| OpfError::Config(format!("pf: {e}")))?;
        Ok(())
    }

    /// The AMBO impedance factor for `net`: `rx_scale` if set, else [`paper_rx_scale`] of
    /// the embedded feeder `net` is ([`Network::embedded_match`], by content).
    pub fn rx_scale_for(&self, net: &Network) -> Result<f64, OpfError> {
        self.rx_scale
            .or_else(|| net.embedded_match().and_then(paper_rx_scale))
            .ok_or_else(|| {
                OpfError::Config(format!(
                    "{}: no default rx_scale (the paper's 1.5 and 1.3 are for the embedded feeders); set rx_scale",
                    net.source
                ))
            })
    }
}
