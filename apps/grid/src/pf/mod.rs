//! AC power flow by Newton-Raphson (polar form) on a sparse Jacobian factorised with faer,
//! and by backward/forward sweep on radial feeders.
//!
//! [`PowerFlow::new`] builds the admittance matrix, the Jacobian pattern and its symbolic
//! LU once per network; [`PowerFlow::solve`] then warm-starts from the last converged
//! solution, and [`PowerFlow::solve_cold`] starts from the case's initial point. Every
//! quantity is per unit on the case base (`base_mva`); angles in radians.
//!
//! # Solver choice
//!
//! [`PowerFlow::new`] is Newton, always. [`PowerFlow::with_solver`] takes a
//! [`PfSolver`]: `Radial` and `Auto` use the sweep of [`radial`] when the network can take
//! it (one slack, no PV bus, a tree of the in-service branches) and Newton otherwise, with
//! the reason recorded in [`PowerFlow::solver_choice`]. Both stop on Newton's mismatch
//! test. If the sweep does not converge at a solve, `Radial` returns its error and `Auto`
//! solves that step by Newton from the same warm start (counted in
//! [`PowerFlow::sweep_fallbacks`]); a step neither solves is an error. Newton keeps its
//! workspace in every mode, so the fallback costs nothing to set up.

mod choice;
mod newton;
pub mod radial;
mod ybus;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::network::{BusKind, Network};
pub use choice::{PfSolver, SolverChoice};
pub use ybus::{Ybus, C64};

/// Newton-Raphson settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PfOptions {
    /// Convergence when `‖ΔP_pvpq, ΔQ_pq‖∞` falls below this, p.u. on `base_mva`.
    pub tolerance_pu: f64,
    /// Newton updates allowed before giving up.
    pub max_iterations: usize,
}

impl Default for PfOptions {
    fn default() -> Self {
        PfOptions {
            tolerance_pu: 1e-8,
            max_iterations: 20,
        }
    }
}

/// Largest accepted convergence tolerance, p.u.: above it the flat start already
/// "converges" (a feeder's initial mismatch is of this order) and the result means nothing.
pub const MAX_TOLERANCE_PU: f64 = 1e-3;

/// Largest accepted Newton iteration limit (a converging Newton needs fewer than 10).
pub const MAX_ITERATIONS: usize = 1000;

impl PfOptions {
    /// Checks the settings: `0 < tolerance_pu ≤ MAX_TOLERANCE_PU`,
    /// `1 ≤ max_iterations ≤ MAX_ITERATIONS`.
    pub fn validate(&self) -> Result<(), PfError> {
        if !(self.tolerance_pu > 0.0 && self.tolerance_pu <= MAX_TOLERANCE_PU) {
            return Err(PfError::Input(format!(
                "tolerance_pu must be in (0, {MAX_TOLERANCE_PU}] p.u., got {:?}",
                self.tolerance_pu
            )));
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return Err(PfError::Input(format!(
                "max_iterations must be in 1..={MAX_ITERATIONS}, got {}",
                self.max_iterations
            )));
        }
        Ok(())
    }
}

/// A power flow that did not produce a solution.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PfError {
    /// The mismatch did not fall below the tolerance.
    #[error("power flow did not converge: mismatch {mismatch_pu:.3e} p.u. after {iterations} iterations")]
    Diverged {
        /// Newton updates made.
        iterations: usize,
        /// `‖F‖∞` reached, p.u.
        mismatch_pu: f64,
    },
    /// The Jacobian could not be factorised (or its solve was not finite).
    #[error("singular Jacobian at iteration {iteration} (mismatch {mismatch_pu:.3e} p.u.)")]
    Singular {
        /// Iteration at which it happened.
        iteration: usize,
        /// `‖F‖∞` at that point, p.u.
        mismatch_pu: f64,
    },
    /// A voltage or mismatch became NaN or infinite.
    #[error("non-finite voltage or mismatch at iteration {iteration}")]
    NonFinite {
        /// Iteration at which it happened.
        iteration: usize,
    },
    /// Bad input: wrong lengths, non-finite injections, invalid options.
    #[error("invalid power-flow input: {0}")]
    Input(String),
    /// The workspace could not be built.
    #[error("power-flow setup failed: {0}")]
    Setup(String),
}

/// Specified net bus injections (generation minus load), p.u., one per bus.
#[derive(Debug, Clone, PartialEq)]
pub struct Injections {
    /// Net active injection per bus, p.u.
    pub p_pu: Vec<f64>,
    /// Net reactive injection per bus, p.u.
    pub q_pu: Vec<f64>,
}

impl Injections {
    /// The case's own injections: in-service generators minus nominal loads.
    pub fn nominal(net: &Network) -> Injections {
        Injections::scaled_loads(net, &vec![1.0; net.n_bus()])
    }

    /// Generators minus loads, each bus's P and Q load multiplied by `multiplier[i]`.
    pub fn scaled_loads(net: &Network, multiplier: &[f64]) -> Injections {
        let n = net.n_bus();
        let p = (0..n)
            .map(|i| net.gen_p_pu[i] - net.load_p_pu[i] * multiplier[i])
            .collect();
        let q = (0..n)
            .map(|i| net.gen_q_pu[i] - net.load_q_pu[i] * multiplier[i])
            .collect();
        Injections { p_pu: p, q_pu: q }
    }
}

/// A converged AC power flow. Branch vectors follow `Network::branches` (zero for open
/// branches).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PfSolution {
    /// Voltage magnitude per bus, p.u.
    pub vm_pu: Vec<f64>,
    /// Voltage angle per bus, radians.
    pub va_rad: Vec<f64>,
    /// Net active injection `Re(V conj(Y V))` per bus, p.u. (slack included).
    pub p_inj_pu: Vec<f64>,
    /// Net reactive injection per bus, p.u.
    pub q_inj_pu: Vec<f64>,
    /// Active power entering each branch at its from end, p.u.
    pub p_from_pu: Vec<f64>,
    /// Reactive power entering each branch at its from end, p.u.
    pub q_from_pu: Vec<f64>,
    /// Active power entering each branch at its to end, p.u.
    pub p_to_pu: Vec<f64>,
    /// Reactive power entering each branch at its to end, p.u.
    pub q_to_pu: Vec<f64>,
    /// Series active loss `|I_s|² r` of each branch, p.u.
    pub p_loss_branch_pu: Vec<f64>,
    /// Series reactive loss `|I_s|² x` of each branch, p.u.
    pub q_loss_branch_pu: Vec<f64>,
    /// Total series active loss, p.u.
    pub p_loss_pu: f64,
    /// Total series reactive loss, p.u.
    pub q_loss_pu: f64,
    /// Newton updates made, or sweeps made when the radial sweep solved it
    /// ([`PowerFlow::last_solver`]).
    pub iterations: usize,
    /// `‖F‖∞` at the solution, p.u.
    pub mismatch_pu: f64,
}

impl PfSolution {
    /// Lowest voltage and its dense bus index.
    pub fn vmin(&self) -> (f64, usize) {
        extreme(&self.vm_pu, |a, b| a < b)
    }

    /// Highest voltage and its dense bus index.
    pub fn vmax(&self) -> (f64, usize) {
        extreme(&self.vm_pu, |a, b| a > b)
    }

    /// Sum over buses of the band violation `max(V − hi, 0) + max(lo − V, 0)`, p.u.
    pub fn voltage_violation(&self, lo: f64, hi: f64) -> f64 {
        self.vm_pu
            .iter()
            .map(|&v| (v - hi).max(0.0) + (lo - v).max(0.0))
            .sum()
    }
}

fn extreme(v: &[f64], better: impl Fn(f64, f64) -> bool) -> (f64, usize) {
    let mut best = (v[0], 0);
    for (i, &x) in v.iter().enumerate().skip(1) {
        if better(x, best.0) {
            best = (x, i);
        }
    }
    best
}

/// A power flow bound to one network, keeping its workspaces (Newton's symbolic
/// factorisation, the sweep's tree) and its last solution (the warm start).
pub struct PowerFlow {
    newton: newton::Newton,
    radial: Option<radial::Radial>,
    choice: SolverChoice,
    last_solver: Option<PfSolver>,
    sweep_fallbacks: usize,
    net: Network,
    vm: Vec<f64>,
    va: Vec<f64>,
    s_spec: Vec<C64>,
}

impl PowerFlow {
    /// Builds the Newton workspace for `net`; the first solve starts from the case's
    /// initial point.
    pub fn new(net: &Network) -> Result<PowerFlow, PfError> {
        PowerFlow::with_solver(net, PfSolver::Newton)
    }

    /// Builds the workspace of `solver` for `net` (see the module documentation for the
    /// choice and its fallback); [`Self::solver_choice`] says what it got.
    pub fn with_solver(net: &Network, solver: PfSolver) -> Result<PowerFlow, PfError> {
        let newton = newton::Newton::new(net)?;
        let (radial, fallback_reason) = match solver {
            PfSolver::Newton => (None, None),
            PfSolver::Radial | PfSolver::Auto => match radial::radial_tree_or_reason(net) {
                Ok(tree) => (Some(radial::Radial::new(net, &tree)), None),
                Err(reason) => (None, Some(reason)),
            },
        };
        let used = if radial.is_some() {
            PfSolver::Radial
        } else {
            PfSolver::Newton
        };
        let n = net.n_bus();
        let mut pf = PowerFlow {
            newton,
            radial,
            choice: SolverChoice {
                requested: solver,
                used,
                fallback_reason,
            },
            last_solver: None,
            sweep_fallbacks: 0,
            net: net.clone(),
            vm: vec![1.0; n],
            va: vec![0.0; n],
            s_spec: vec![C64::new(0.0, 0.0); n],
        };
        pf.reset();
        Ok(pf)
    }

    /// The solver asked for, the one used and why they differ.
    pub fn solver_choice(&self) -> &SolverChoice {
        &self.choice
    }

    /// The solver this power flow uses: `Newton` or `Radial`.
    pub fn solver_used(&self) -> PfSolver {
        self.choice.used
    }

    /// Why a request for the sweep got Newton, if it did.
    pub fn fallback_reason(&self) -> Option<&str> {
        self.choice.fallback_reason.as_deref()
    }

    /// The solver that produced the last converged solution (`None` before the first).
    pub fn last_solver(&self) -> Option<PfSolver> {
        self.last_solver
    }

    /// Solves that `Auto` handed to Newton because the sweep did not converge.
    pub fn sweep_fallbacks(&self) -> usize {
        self.sweep_fallbacks
    }

    /// The network this power flow solves.
    pub fn network(&self) -> &Network {
        &self.net
    }

    /// Forgets the warm start: the next solve starts from the case's initial point
    /// (`Vm` of the bus table, `Vg` at generator buses, all angles at the slack angle).
    pub fn reset(&mut self) {
        self.vm.copy_from_slice(&self.net.vm_setpoint_pu);
        self.va.fill(self.net.slack_va_rad);
        if let Some(r) = self.radial.as_mut() {
            r.invalidate();
        }
    }

    /// The warm start of the next solve: `(vm, va)` of the last converged solution, p.u.
    /// and rad (what a checkpoint must keep for the next solve to be bit-identical).
    pub fn warm_start(&self) -> (&[f64], &[f64]) {
        (&self.vm, &self.va)
    }

    /// Sets the warm start (e.g. from a checkpoint); refuses a wrong length or a
    /// non-finite value and then changes nothing.
    pub fn set_warm_start(&mut self, vm: &[f64], va: &[f64]) -> Result<(), PfError> {
        let n = self.net.n_bus();
        if vm.len() != n || va.len() != n {
            return Err(PfError::Input(format!(
                "warm start has {} magnitudes and {} angles, the network has {n} buses",
                vm.len(),
                va.len()
            )));
        }
        if !vm.iter().chain(va).all(|x| x.is_finite()) {
            return Err(PfError::Input("non-finite warm start".into()));
        }
        self.vm.copy_from_slice(vm);
        self.va.copy_from_slice(va);
        if let Some(r) = self.radial.as_mut() {
            r.invalidate();
        }
        Ok(())
    }

    /// Solves from the case's initial point.
    pub fn solve_cold(
        &mut self,
        inj: &Injections,
        opts: &PfOptions,
    ) -> Result<PfSolution, PfError> {
        self.reset();
        self.solve(inj, opts)
    }

    /// Solves warm-started from the last converged solution, by the solver in use (see
    /// the module documentation). On failure the previous solution stays the warm start.
    pub fn solve(&mut self, inj: &Injections, opts: &PfOptions) -> Result<PfSolution, PfError> {
        opts.validate()?;
        self.load_injections(inj)?;
        if self.radial.is_some() {
            match self.solve_radial(opts) {
                Ok(sol) => return Ok(sol),
                Err(e) if self.choice.requested != PfSolver::Auto => return Err(e),
                Err(_) => self.sweep_fallbacks += 1,
            }
        }
        self.solve_newton(opts)
    }

    /// Checks the injections' lengths and values and stores them as `S^spec`.
    fn load_injections(&mut self, inj: &Injections) -> Result<(), PfError> {
        let n = self.net.n_bus();
        if inj.p_pu.len() != n || inj.q_pu.len() != n {
            return Err(PfError::Input(format!(
                "injections have {} P and {} Q values, the network has {n} buses",
                inj.p_pu.len(),
                inj.q_pu.len()
            )));
        }
        if let Some(i) = (0..n).find(|&i| !(inj.p_pu[i].is_finite() && inj.q_pu[i].is_finite())) {
            return Err(PfError::Input(format!(
                "non-finite injection at bus {}: P = {}, Q = {}",
                self.net.bus_numbers[i], inj.p_pu[i], inj.q_pu[i]
            )));
        }
        for (s, (&p, &q)) in self.s_spec.iter_mut().zip(inj.p_pu.iter().zip(&inj.q_pu)) {
            *s = C64::new(p, q);
        }
        Ok(())
    }

    /// The warm start with the slack and PV magnitudes at their set points.
    fn start_point(&self) -> (Vec<f64>, Vec<f64>) {
        let (mut vm, va) = (self.vm.clone(), self.va.clone());
        for ((v, kind), set) in vm
            .iter_mut()
            .zip(&self.net.kinds)
            .zip(&self.net.vm_setpoint_pu)
        {
            if *kind != BusKind::Pq {
                *v = *set;
            }
        }
        (vm, va)
    }

    /// One Newton solve from the warm start.
    fn solve_newton(&mut self, opts: &PfOptions) -> Result<PfSolution, PfError> {
        let (mut vm, mut va) = self.start_point();
        let done = self.newton.run(
            &mut vm,
            &mut va,
            &self.s_spec,
            opts.tolerance_pu,
            opts.max_iterations,
        )?;
        self.vm.copy_from_slice(&vm);
        self.va.copy_from_slice(&va);
        if let Some(r) = self.radial.as_mut() {
            r.invalidate();
        }
        self.last_solver = Some(PfSolver::Newton);
        let (v, current) = self.newton.voltages_and_currents();
        Ok(self.solution(vm, va, v, current, done.iterations, done.mismatch_pu))
    }

    /// One sweep solve from the warm start (the workspace must exist).
    fn solve_radial(&mut self, opts: &PfOptions) -> Result<PfSolution, PfError> {
        let (mut vm, mut va) = self.start_point();
        let Some(radial) = self.radial.as_mut() else {
            return Err(PfError::Setup("no radial workspace".into()));
        };
        let done = radial.run(
            &self.newton.ybus,
            &mut vm,
            &mut va,
            &self.s_spec,
            opts.tolerance_pu,
            opts.max_iterations * radial::SWEEPS_PER_ITERATION,
        )?;
        self.vm.copy_from_slice(&vm);
        self.va.copy_from_slice(&va);
        self.last_solver = Some(PfSolver::Radial);
        let (v, current) = radial.voltages_and_currents();
        let mut sol = bus_solution(self.net.branches.len(), vm, va, v, current);
        (sol.iterations, sol.mismatch_pu) = (done.iterations, done.mismatch_pu);
        radial.branch_flows(&mut sol);
        Ok(sol)
    }

    /// Assembles the result at the converged point `v` (p.u., `vm·e^{j va}`) with bus
    /// currents `current = Y v`.
    fn solution(
        &self,
        vm: Vec<f64>,
        va: Vec<f64>,
        v: &[C64],
        current: &[C64],
        iterations: usize,
        mismatch_pu: f64,
    ) -> PfSolution {
        let mut sol = bus_solution(self.net.branches.len(), vm, va, v, current);
        (sol.iterations, sol.mismatch_pu) = (iterations, mismatch_pu);
        for (k, br) in self
            .net
            .branches
            .iter()
            .enumerate()
            .filter(|(_, b)| b.in_service)
        {
            let (ys, t) = ybus::branch_series(br.r_pu, br.x_pu, br.ratio, br.shift_rad);
            let ych = C64::new(0.0, br.b_pu / 2.0);
            let (vf, vt) = (v[br.from], v[br.to]);
            let i_f = (ys + ych) / t.norm_sqr() * vf - ys / t.conj() * vt;
            let i_t = -ys / t * vf + (ys + ych) * vt;
            let (sf, st) = (vf * i_f.conj(), vt * i_t.conj());
            let loss = (vf / t - vt).norm_sqr() * ys.conj();
            sol.p_from_pu[k] = sf.re;
            sol.q_from_pu[k] = sf.im;
            sol.p_to_pu[k] = st.re;
            sol.q_to_pu[k] = st.im;
            sol.p_loss_branch_pu[k] = loss.re;
            sol.q_loss_branch_pu[k] = loss.im;
            sol.p_loss_pu += loss.re;
            sol.q_loss_pu += loss.im;
        }
        sol
    }
}

/// A result with the bus part filled (`vm`, `va`, injections `V conj(I)` from the point
/// `v` and its currents `current = Y v`), `m` branches of zero flow, no iterations.
fn bus_solution(m: usize, vm: Vec<f64>, va: Vec<f64>, v: &[C64], current: &[C64]) -> PfSolution {
    let (p_inj_pu, q_inj_pu) = v
        .iter()
        .zip(current)
        .map(|(v, i)| {
            let s = v * i.conj();
            (s.re, s.im)
        })
        .unzip();
    PfSolution {
        vm_pu: vm,
        va_rad: va,
        p_inj_pu,
        q_inj_pu,
        p_from_pu: vec![0.0; m],
        q_from_pu: vec![0.0; m],
        p_to_pu: vec![0.0; m],
        q_to_pu: vec![0.0; m],
        p_loss_branch_pu: vec![0.0; m],
        q_loss_branch_pu: vec![0.0; m],
        p_loss_pu: 0.0,
        q_loss_pu: 0.0,
        iterations: 0,
        mismatch_pu: 0.0,
    }
}

/// Why a power flow of `net` at its nominal injections likely failed with `err` under
/// `opts`, in words for a user: the iteration limit when Newton was still converging, an
/// extreme impedance or slack set point when one is present, else the loads. The causes
/// are checked in that order (most specific first); the text names the field and value.
pub fn explain_failure(net: &Network, opts: &PfOptions, err: &PfError) -> String {
    let default = PfOptions::default();
    if let PfError::Diverged { iterations, .. } = err {
        if *iterations >= opts.max_iterations && opts.max_iterations < default.max_iterations {
            return format!(
                "Newton stopped at the iteration limit ({} iterations; the default is {}): allow more iterations",
                opts.max_iterations, default.max_iterations
            );
        }
    }
    if let Some(b) = net
        .branches
        .iter()
        .filter(|b| b.in_service)
        .max_by(|a, b| {
            a.r_pu
                .abs()
                .max(a.x_pu.abs())
                .total_cmp(&b.r_pu.abs().max(b.x_pu.abs()))
        })
        .filter(|b| b.r_pu.abs().max(b.x_pu.abs()) > 1e2)
    {
        return format!(
            "the branch at line {} has r = {:e}, x = {:e} p.u., far beyond a feeder's (below 1 p.u.): is the impedance in p.u.?",
            b.line, b.r_pu, b.x_pu
        );
    }
    let vg = net.vm_setpoint_pu[net.slack];
    if !(0.9..=1.1).contains(&vg) {
        return format!(
            "the slack bus {}'s voltage set point is {vg} p.u., outside 0.9..1.1 p.u.",
            net.bus_numbers[net.slack]
        );
    }
    let load_mw: f64 = net.load_p_pu.iter().sum::<f64>() * net.base_mva;
    format!(
        "{load_mw:.4} MW of load on a {} MVA base: the loads may be out of range for this network (are they in MW and the impedances in p.u.?)",
        net.base_mva
    )
}
