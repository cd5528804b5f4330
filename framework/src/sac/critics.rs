//! The critic set of the SAC learner: `T·K` critics fused into one ensemble.

use crate::critic::CriticSet;
use crate::env::RewardSpec;
use crate::nn::{MlpWeights, NnError, Workspace};

/// `K` components × `T` twins, one fused ensemble whose net `j = t·K + k` is
/// `Q_{k,t}`; input rows are `(u, s, a_b)`. Targets `Q̄` exist when `γ > 0`.
#[derive(Debug, Clone)]
pub struct SacCritics {
    pub(crate) net: MlpWeights,
    pub(crate) target: Option<MlpWeights>,
    spec: RewardSpec,
    twins: usize,
    act_dim: usize,
}

impl SacCritics {
    pub(crate) fn new(
        net: MlpWeights,
        target: Option<MlpWeights>,
        spec: RewardSpec,
        twins: usize,
        act_dim: usize,
    ) -> Self {
        Self {
            net,
            target,
            spec,
            twins,
            act_dim,
        }
    }

    /// The online critic weights.
    pub fn weights(&self) -> &MlpWeights {
        &self.net
    }

    /// The target critic weights (`γ > 0` only).
    pub fn target_weights(&self) -> Option<&MlpWeights> {
        self.target.as_ref()
    }

    /// Reduces `T·K` outputs per row to `K` minima over twins.
    pub(crate) fn min_over_twins(&self, q: &[f32], out: &mut [f32]) {
        let k = self.spec.len();
        out.copy_from_slice(&q[..k]);
        for t in 1..self.twins {
            for (o, v) in out.iter_mut().zip(&q[t * k..(t + 1) * k]) {
                *o = o.min(*v);
            }
        }
    }
}

impl CriticSet for SacCritics {
    fn reward_spec(&self) -> &RewardSpec {
        &self.spec
    }

    fn twins(&self) -> usize {
        self.twins
    }

    fn q_components(&self, input: &[f32], u: &[f32], out: &mut [f32]) -> Result<(), NnError> {
        let k = self.spec.len();
        if u.len() != self.act_dim || out.len() != k {
            return Err(NnError::Dimension {
                what: "critic query",
                expected: self.act_dim,
                got: u.len(),
            });
        }
        let mut x = Vec::with_capacity(u.len() + input.len());
        x.extend_from_slice(u);
        x.extend_from_slice(input);
        let mut ws = Workspace::default();
        let q = self.net.forward(&x, 1, &mut ws)?;
        self.min_over_twins(q, out);
        Ok(())
    }
}
