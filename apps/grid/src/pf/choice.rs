//! The solver choice of a [`super::PowerFlow`]: what was asked for, what the network
//! got, and why they differ.

use serde::{Deserialize, Serialize};

use super::PfError;

/// Which power-flow algorithm a [`super::PowerFlow`] uses (serde: `"newton"`, `"radial"`,
/// `"auto"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PfSolver {
    /// Newton-Raphson on the sparse Jacobian: any network (the default).
    #[default]
    Newton,
    /// The backward/forward sweep where the network is radial with one slack and no PV
    /// bus (else Newton, the reason recorded); a sweep that does not converge is an error.
    Radial,
    /// The sweep where the network can take it, else Newton (the reason recorded); a
    /// sweep that does not converge at a solve hands that solve to Newton.
    Auto,
}

impl PfSolver {
    /// The serde name: `newton`, `radial` or `auto`.
    pub fn name(self) -> &'static str {
        match self {
            PfSolver::Newton => "newton",
            PfSolver::Radial => "radial",
            PfSolver::Auto => "auto",
        }
    }
}

impl std::fmt::Display for PfSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PfSolver {
    type Err = PfError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [PfSolver::Newton, PfSolver::Radial, PfSolver::Auto]
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                PfError::Input(format!(
                    "unknown power-flow solver `{s}` (newton, radial, auto)"
                ))
            })
    }
}

/// The solver a [`super::PowerFlow`] was asked for and the one its network got: what a run
/// records in its resolved configuration.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverChoice {
    /// What the caller asked for.
    pub requested: PfSolver,
    /// What solves: `Newton` or `Radial`.
    pub used: PfSolver,
    /// Why a request for the sweep got Newton (`None` when it got what it asked for).
    pub fallback_reason: Option<String>,
}
