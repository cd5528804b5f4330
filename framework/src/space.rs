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
///
/// Deserialising validates like [`BoxSpace::new`]: a file cannot smuggle in an empty or
/// inverted box.
///
/// ```
/// use rdrl::BoxSpace;
/// let b = BoxSpace::new(vec![-2.0, 0.0], vec![2.0, 1.0])?;
/// assert_eq!(b.center(), vec![0.0, 0.5]);
/// assert!(serde_json::from_str::<BoxSpace>(r#"{"lo":[1.0],"hi":[0.0]}"#).is_err());
/// # Ok::<(), rdrl::SpaceError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawBox")]
pub struct BoxSpace {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

/// The serialised form of a [`BoxSpace`], validated on the way in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

impl TryFrom<RawBox> for BoxSpace {
    type Error = SpaceError;
    fn try_from(raw: RawBox) -> Result<Self, SpaceError> {
        BoxSpace::new(raw.lo, raw.hi)
    }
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

    /// The interval `[lo, hi]` (`lo < hi` finite, guaranteed by the caller; used by the
    /// toy environments).
    pub(crate) fn interval(lo: f32, hi: f32) -> Self {
        Self {
            lo: vec![lo],
            hi: vec![hi],
        }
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

    /// Whether this box lies inside `outer` (same dimension, `outer.lo ≤ lo`, `hi ≤ outer.hi`).
    pub fn is_within(&self, outer: &BoxSpace) -> bool {
        self.dim() == outer.dim()
            && self.lo.iter().zip(&outer.lo).all(|(a, b)| a >= b)
            && self.hi.iter().zip(&outer.hi).all(|(a, b)| a <= b)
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
