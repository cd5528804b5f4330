//! Runtime-shaped multilayer perceptrons: plain-data weights with a hand-written training
//! pass, and the same ensembles on dfdx 0.13's tape.
//!
//! [`MlpWeights`] holds an ensemble's parameters in one contiguous slab; its
//! [`MlpWeights::forward_traced`] / [`MlpWeights::backward_traced`] are the training pass
//! the SAC learner runs (faer matmuls on views of activations kept in a reused [`TrainWorkspace`],
//! bias and ReLU fused), and [`Adam`] steps a slab with the element formula of dfdx's Adam
//! kernel ([`dfdx::tensor_ops::AdamConfig::try_update`]).
//!
//! dfdx 0.13 fixes layer widths at compile time; [`TrainableMlp`] makes every parameter a
//! runtime-shaped dfdx tensor and a whole ensemble one custom dfdx tape operation. It is
//! the reference the hand-written pass is checked against (and is itself checked against
//! an f64 reference).
//!
//! An *ensemble* is `N` independent MLPs of the same shape evaluated on the same input,
//! `y = [f_1(x), …, f_N(x)]`, with `f_n(x) = W_{n,L} σ(… σ(W_{n,1} x + b_{n,1}) …) + b_{n,L}`
//! and `σ = ReLU`. The first layers of all nets share one matmul (this fuses twin and
//! multi-component critics).

mod adam;
mod kernels;
mod trainable;
mod weights;

pub use adam::Adam;
pub use trainable::{GradMode, TrainableMlp};
pub use weights::{MlpShape, MlpWeights, TrainWorkspace, Workspace};

/// The tensor type flowing through the networks: `(batch, features)`, `f32`, CPU.
pub type Mat<T = dfdx::tensor::NoneTape> =
    dfdx::tensor::Tensor<(usize, usize), f32, dfdx::tensor::Cpu, T>;

/// Errors of the neural-network layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NnError {
    /// An input does not have the expected length.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A shape is invalid (zero width, no nets, …).
    #[error("invalid network shape: {0}")]
    Shape(String),
    /// A NaN or infinity appeared.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// The dfdx backend failed (allocation).
    #[error("dfdx backend error: {0}")]
    Backend(String),
}

impl From<dfdx::tensor::CpuError> for NnError {
    fn from(e: dfdx::tensor::CpuError) -> Self {
        NnError::Backend(format!("{e:?}"))
    }
}

pub(crate) use kernels::{all_finite, Threads};
