//! A conic program assembled row by row and solved by clarabel:
//!
//! ```text
//! minimise qᵀx   subject to   b − A x ∈ {0}ᵐ⁰ × ℝ₊ᵐ¹ × SOC(n₁) × … × SOC(n_k).
//! ```
//!
//! Rows are added by kind in any order; [`Program::solve`] stacks them in clarabel's cone
//! order (equalities, inequalities, then each cone block).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::DispatchError;

/// One row `b − a·x` (sparse `a`).
#[derive(Debug, Clone, Default)]
pub(super) struct Row {
    pub coefs: Vec<(usize, f64)>,
    pub b: f64,
}

impl Row {
    pub fn new(b: f64) -> Row {
        Row {
            coefs: Vec::new(),
            b,
        }
    }

    /// Adds `c · x_col` to `a·x`.
    pub fn with(mut self, col: usize, c: f64) -> Row {
        self.coefs.push((col, c));
        self
    }
}

/// The program being assembled.
#[derive(Debug, Clone, Default)]
pub(super) struct Program {
    pub q: Vec<f64>,
    eq: Vec<Row>,
    ineq: Vec<Row>,
    socs: Vec<Vec<Row>>,
}

impl Program {
    /// A program of `n_x` variables with zero cost.
    pub fn new(n_x: usize) -> Program {
        Program {
            q: vec![0.0; n_x],
            ..Program::default()
        }
    }

    /// `a·x = b`.
    pub fn equal(&mut self, row: Row) {
        self.eq.push(row);
    }

    /// `a·x ≤ b`.
    pub fn at_most(&mut self, row: Row) {
        self.ineq.push(row);
    }

    /// `lo ≤ x_col ≤ hi`.
    pub fn bound(&mut self, col: usize, lo: f64, hi: f64) {
        self.at_most(Row::new(hi).with(col, 1.0));
        self.at_most(Row::new(-lo).with(col, -1.0));
    }

    /// `(b − a·x)_0 ≥ ‖(b − a·x)_{1..}‖`.
    pub fn cone(&mut self, rows: Vec<Row>) {
        self.socs.push(rows);
    }

    /// Solves and returns `x`; anything but `Solved` (or `AlmostSolved`, accepted) is an
    /// error naming the status.
    pub fn solve(&self, what: &str) -> Result<Vec<f64>, DispatchError> {
        let n_x = self.q.len();
        let rows: Vec<&Row> = self
            .eq
            .iter()
            .chain(&self.ineq)
            .chain(self.socs.iter().flatten())
            .collect();
        let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
        for (i, row) in rows.iter().enumerate() {
            for &(j, v) in &row.coefs {
                ti.push(i);
                tj.push(j);
                tv.push(v);
            }
        }
        let b: Vec<f64> = rows.iter().map(|r| r.b).collect();
        let a = CscMatrix::new_from_triplets(rows.len(), n_x, ti, tj, tv);
        let p = CscMatrix::zeros((n_x, n_x));
        let mut cones = Vec::new();
        if !self.eq.is_empty() {
            cones.push(SupportedConeT::ZeroConeT(self.eq.len()));
        }
        if !self.ineq.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.ineq.len()));
        }
        cones.extend(
            self.socs
                .iter()
                .map(|c| SupportedConeT::SecondOrderConeT(c.len())),
        );
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-9)
            .tol_gap_rel(1e-9)
            .tol_feas(1e-9)
            .max_iter(200)
            .build()
            .map_err(|e| DispatchError::Solver {
                what: what.to_string(),
                status: e.to_string(),
            })?;
        let mut solver =
            DefaultSolver::new(&p, &self.q, &a, &b, &cones, settings).map_err(|e| {
                DispatchError::Solver {
                    what: what.to_string(),
                    status: e.to_string(),
                }
            })?;
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved
                if sol.x.iter().all(|v| v.is_finite()) =>
            {
                Ok(sol.x.clone())
            }
            status => Err(DispatchError::Solver {
                what: what.to_string(),
                status: format!("{status:?} after {} iterations", sol.iterations),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_lp_and_socp_reach_their_known_optima() {
        // min x + y  s.t. x + 2y ≥ 2, 0 ≤ x, y ≤ 3  →  (0, 1), cost 1.
        let mut lp = Program::new(2);
        lp.q = vec![1.0, 1.0];
        lp.at_most(Row::new(-2.0).with(0, -1.0).with(1, -2.0));
        lp.bound(0, 0.0, 3.0);
        lp.bound(1, 0.0, 3.0);
        let x = lp.solve("lp").unwrap();
        assert!(
            (x[0] - 0.0).abs() < 1e-7 && (x[1] - 1.0).abs() < 1e-7,
            "{x:?}"
        );
        // min t  s.t. ‖(x − 3, 4)‖ ≤ t, x = 0  →  t = 5.
        let mut soc = Program::new(2);
        soc.q = vec![0.0, 1.0];
        soc.equal(Row::new(0.0).with(0, 1.0));
        soc.cone(vec![
            Row::new(0.0).with(1, -1.0),
            Row::new(-3.0).with(0, -1.0),
            Row::new(4.0),
        ]);
        let x = soc.solve("soc").unwrap();
        assert!((x[1] - 5.0).abs() < 1e-7, "{x:?}");
    }
}
