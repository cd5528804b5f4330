//! Box action spaces: `A = [lo, hi] ⊂ ℝ^m`.

use serde::{Deserialize, Serialize};

/// Errors building or using a [`BoxSpace`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    /// `lo` and `hi` have different lengths.
    #[error("bounds have different lengths: lo {lo}, hi {hi}")]
    LengthMismatch {
        /// Length of `lo`.
        lo: usize,
        /// Length of `hi`.
        hi: usize,
    },
    /// The space has no dimension.
    #[error("an action space needs at least one dimension")]
    Empty,
    /// A bound is not finite or `lo_i >= hi_i`.
    #[error("invalid bounds at index {index}: lo {lo}, hi {hi} (need finite lo < hi)")]
    InvalidBounds {
        /// Offending coordinate.
        index: usize,
        /// Its lower bound.
        lo: f32,
        /// Its upper bound.
        hi: f32,
    },
    /// A vector does not have the dimension of the space.
    #[error("dimension mismatch: expected {expected}, got {got}")]
    Dimension {
        /// The space's dimension.
        expected: usize,
        /// The vector's length.
        got: usize,
    },
}

/// A box `{a ∈ ℝ^m : lo ≤ a ≤ hi}` with finite bounds and `lo < hi` componentwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

impl BoxSpace {
    /// Builds a box, checking `lo.len() == hi.len() > 0`, finiteness and `lo_i < hi_i`.
    pub fn new(lo: Vec<f32>, hi: Vec<f32>) -> Result<Self, SpaceError> {
        if lo.len() != hi.len() {
            return Err(SpaceError::LengthMismatch {
                lo: lo.len(),
                hi: hi.len(),
            });
        }
        if lo.is_empty() {
            return Err(SpaceError::Empty);
        }
        for (index, (&l, &h)) in lo.iter().zip(&hi).enumerate() {
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(SpaceError::InvalidBounds {
                    index,
                    lo: l,
                    hi: h,
                });
            }
        }
        Ok(Self { lo, hi })
    }

    /// The symmetric box `[-r, r]^m`.
    pub fn symmetric(dim: usize, r: f32) -> Result<Self, SpaceError> {
        Self::new(vec![-r; dim], vec![r; dim])
    }

    /// The square `[-1, 1]^2` (infallible; used by the toy environments).
    pub(crate) fn unit_square() -> Self {
        Self {
            lo: vec![-1.0; 2],
            hi: vec![1.0; 2],
        }
    }

    /// Dimension `m`.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }

    /// Lower bounds `lo`.
    pub fn lo(&self) -> &[f32] {
        &self.lo
    }

    /// Upper bounds `hi`.
    pub fn hi(&self) -> &[f32] {
        &self.hi
    }

    /// Centre `(lo + hi) / 2`.
    pub fn center(&self) -> Vec<f32> {
        self.lo
            .iter()
            .zip(&self.hi)
            .map(|(l, h)| 0.5 * (l + h))
            .collect()
    }

    /// Half widths `(hi - lo) / 2`.
    pub fn half_width(&self) -> Vec<f32> {
        self.lo
            .iter()
            .zip(&self.hi)
            .map(|(l, h)| 0.5 * (h - l))
            .collect()
    }

    /// Checks that `v` has dimension `m`.
    pub fn check_dim(&self, v: &[f32]) -> Result<(), SpaceError> {
        if v.len() == self.dim() {
            Ok(())
        } else {
            Err(SpaceError::Dimension {
                expected: self.dim(),
                got: v.len(),
            })
        }
    }

    /// Clips in place: `a_i ← min(max(a_i, lo_i), hi_i)`.
    pub fn clip(&self, a: &mut [f32]) -> Result<(), SpaceError> {
        self.check_dim(a)?;
        for ((x, &l), &h) in a.iter_mut().zip(&self.lo).zip(&self.hi) {
            *x = x.clamp(l, h);
        }
        Ok(())
    }

    /// Whether `lo ≤ a ≤ hi` holds componentwise (false on dimension mismatch).
    pub fn contains(&self, a: &[f32]) -> bool {
        a.len() == self.dim()
            && a.iter()
                .zip(&self.lo)
                .zip(&self.hi)
                .all(|((x, l), h)| x >= l && x <= h)
    }
}
