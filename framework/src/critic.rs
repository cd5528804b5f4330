//! Critic sets: one action-value per reward component, `Q_k(s, a_b, u) ≈ E[r_k + …]`,
//! optionally with twins `Q_{k,1}, Q_{k,2}` combined by the minimum (clipped double-Q).

use crate::env::RewardSpec;
use crate::nn::NnError;

/// `K` component critics with weights `w_k`; the scalar value is
/// `Q(s, a_b, u) = Σ_k w_k min_j Q_{k,j}(s, a_b, u)`.
pub trait CriticSet {
    /// Component names and weights.
    fn reward_spec(&self) -> &RewardSpec;

    /// Twins per component (1, or 2 for clipped double-Q).
    fn twins(&self) -> usize;

    /// Writes `min_j Q_{k,j}(x, u)` for every component `k` into `out` (length `K`);
    /// `input = (s, a_b)`.
    fn q_components(&self, input: &[f32], u: &[f32], out: &mut [f32]) -> Result<(), NnError>;

    /// `Σ_k w_k min_j Q_{k,j}(x, u)`.
    fn q_weighted(&self, input: &[f32], u: &[f32]) -> Result<f64, NnError> {
        let spec = self.reward_spec();
        let mut q = vec![0.0f32; spec.len()];
        self.q_components(input, u, &mut q)?;
        Ok(spec
            .components()
            .iter()
            .zip(&q)
            .map(|(c, &v)| c.weight * f64::from(v))
            .sum())
    }
}
