//! Adam on a contiguous parameter slab, with dfdx's Adam kernel's element formula.

use super::kernels::multiversion;
use super::NnError;

/// Adam (`β = (0.9, 0.999)`, `ε = 1e-8`, no weight decay) with learning rate `lr`:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr · m̂ / (√v̂ + ε)`.
///
/// The moments are two slabs laid out like the parameters, so one step is one pass over
/// parameters, gradients and moments. Every element is computed with exactly the
/// expression of dfdx 0.13's CPU kernel ([`dfdx::tensor_ops::AdamConfig::try_update`]), so
/// the results are bit-identical to it (checked in this module's tests), with one
/// difference that leaves the parameters unchanged: nothing subnormal is computed.
///
/// # Subnormal moments
///
/// A parameter whose gradient stays zero (a weight of an inactive ReLU unit: three
/// quarters of the critics' in a long run) has moments decaying by `β₁`, `β₂` per step
/// into the subnormal range below `f32::MIN_POSITIVE` ≈ 1.18e-38, where x86 arithmetic
/// runs 10–100× slower (it made Adam 62 % of a 300-day run's time). So moments are stored
/// as zero once below `MIN_POSITIVE`, `g²` is taken as zero for `|g| < 2⁻⁶³`, and a step
/// `lr · m̂ / (√v̂ + ε)` is zero when `|lr · m̂| < MIN_POSITIVE`, i.e. smaller than
/// `MIN_POSITIVE / ε` ≈ 1.2e-30 < 2⁻⁹⁹: under half an ulp of any `|θ| ≥ 2⁻⁷⁵` ≈ 2.6e-23, so the
/// parameter is the same bits as dfdx would make it (tested on a moment decaying to zero).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    lr: f64,
    t: i32,
    m1: Vec<f32>,
    m2: Vec<f32>,
}

/// `(β₁, β₂, ε)` as dfdx's `AdamConfig::default()`.
const BETAS: [f64; 2] = [0.9, 0.999];
const EPS: f64 = 1e-8;

impl Adam {
    /// A fresh optimiser with learning rate `lr` for `len` parameters.
    pub fn new(lr: f64, len: usize) -> Self {
        Self {
            lr,
            t: 0,
            m1: vec![0.0; len],
            m2: vec![0.0; len],
        }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.m1.len()
    }

    /// Whether it has no parameters.
    pub fn is_empty(&self) -> bool {
        self.m1.is_empty()
    }

    /// First and second moments.
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.m1, &self.m2)
    }

    /// Restores a state (step count and moments, each of [`Self::len`] values).
    pub fn set_state(&mut self, t: i32, m1: Vec<f32>, m2: Vec<f32>) -> Result<(), NnError> {
        if m1.len() != self.len() || m2.len() != self.len() || t < 0 {
            return Err(NnError::Shape("adam state does not match".into()));
        }
        self.t = t;
        self.m1 = m1;
        self.m2 = m2;
        Ok(())
    }

    /// One step `params ← params − lr · m̂ / (√v̂ + ε)`; the caller has checked that
    /// `grads` is finite.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NnError> {
        if params.len() != self.len() || grads.len() != self.len() {
            return Err(NnError::Dimension {
                what: "adam parameters",
                expected: self.len(),
                got: params.len().min(grads.len()),
            });
        }
        self.t += 1;
        let b1 = BETAS[0] as f32;
        let b2 = BETAS[1] as f32;
        let eps = EPS as f32;
        let lr = self.lr as f32;
        let c1 = (1.0 - b1.powi(self.t)).recip();
        let c2 = (1.0 - b2.powi(self.t)).recip();
        adam_kernel(
            params,
            grads,
            &mut self.m1,
            &mut self.m2,
            [b1, b2, c1, c2, lr, eps],
        );
        Ok(())
    }
}

/// `|g|` below which `g²` would be subnormal (`2⁻⁶³`: `g² < 2⁻¹²⁶ = f32::MIN_POSITIVE`).
const G_SQUARE_MIN: f32 = 1.0842022e-19;

multiversion! {
    /// The element update, in the order of dfdx's kernel (see [`Adam`] on subnormals).
    fn adam_kernel(
        params: &mut [f32],
        grads: &[f32],
        m1: &mut [f32],
        m2: &mut [f32],
        k: [f32; 6],
    ) {
        let [b1, b2, c1, c2, lr, eps] = k;
        // Inputs are zeroed before an operation whose result would be subnormal (a select
        // after it would still pay for the subnormal arithmetic in every vector lane).
        let flush = |x: f32, below: f32| if x.abs() < below { 0.0 } else { x };
        let m_hat_min = f32::MIN_POSITIVE / lr;
        for ((p, g), (m, v)) in params
            .iter_mut()
            .zip(grads)
            .zip(m1.iter_mut().zip(m2.iter_mut()))
        {
            let g = *g;
            *m = flush(*m * b1 + g * (1.0 - b1), f32::MIN_POSITIVE);
            *v = flush(*v * b2 + flush(g, G_SQUARE_MIN).powi(2) * (1.0 - b2), f32::MIN_POSITIVE);
            let m_hat = flush(*m * c1, m_hat_min);
            let v_hat = *v * c2;
            *p -= lr * m_hat / (v_hat.sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dfdx::prelude::*;
    use dfdx::tensor_ops::AdamConfig;

    /// dfdx 0.13's Adam on one parameter tensor: the reference.
    struct DfdxAdam {
        cfg: AdamConfig,
        p: Tensor<(usize,), f32, Cpu>,
        m1: Gradients<f32, Cpu>,
        m2: Gradients<f32, Cpu>,
    }

    impl DfdxAdam {
        fn new(lr: f64, p: &[f32]) -> Self {
            Self {
                cfg: AdamConfig {
                    lr,
                    ..Default::default()
                },
                p: Cpu::default().tensor_from_vec(p.to_vec(), (p.len(),)),
                m1: Gradients::leaky(),
                m2: Gradients::leaky(),
            }
        }

        /// Step `t` (from 1) with gradient `g`; returns how many moments are subnormal.
        fn step(&mut self, t: usize, g: &[f32]) -> usize {
            let mut gg = Gradients::<f32, Cpu>::leaky();
            gg.get_or_alloc_mut(&self.p).unwrap().copy_from_slice(g);
            let gv = gg.get_or_alloc_mut(&self.p).unwrap();
            let a = self.m1.get_or_alloc_mut(&self.p).unwrap();
            let b = self.m2.get_or_alloc_mut(&self.p).unwrap();
            self.cfg
                .try_update(t as i32, &mut self.p, a, b, gv)
                .unwrap();
            a.iter()
                .chain(b.iter())
                .filter(|x| x.is_subnormal())
                .count()
        }
    }

    fn assert_same_bits(ours: &[f32], theirs: &[f32], what: &str) {
        assert_eq!(ours.len(), theirs.len());
        for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "{what}, parameter {i}");
        }
    }

    #[test]
    fn slab_adam_is_bit_identical_to_dfdx_kernel() {
        let n = 257;
        let mut p: Vec<f32> = (0..n)
            .map(|i| ((i * 37) % 101) as f32 * 0.01 - 0.5)
            .collect();
        let mut reference = DfdxAdam::new(3e-4, &p);
        let mut opt = Adam::new(3e-4, n);
        for t in 1..=5 {
            let g: Vec<f32> = (0..n)
                .map(|i| (((i * 13 + t * 7) % 29) as f32 - 14.0) * 1e-2)
                .collect();
            reference.step(t, &g);
            opt.step(&mut p, &g).unwrap();
        }
        assert_same_bits(&p, &reference.p.as_vec(), "after 5 steps");
    }

    /// Gradients that stop (an inactive unit), stay tiny or keep going: dfdx's kernel
    /// drives the stopped ones' moments through the subnormal range, ours stores zeros,
    /// and the parameters stay bit-identical at every step.
    #[test]
    fn moments_never_go_subnormal_and_parameters_match_dfdx_bit_for_bit() {
        let n = 64;
        let mut p: Vec<f32> = (0..n).map(|i| (i as f32 - 31.5) * 3e-3).collect();
        let mut reference = DfdxAdam::new(1e-4, &p);
        let mut opt = Adam::new(1e-4, n);
        let mut dfdx_subnormal = 0usize;
        for t in 1..=3000usize {
            let g: Vec<f32> = (0..n)
                .map(|i| match i % 4 {
                    // stops after 20 steps (large or small)
                    0 | 1 if t > 20 => 0.0,
                    0 => 0.5,
                    1 => 1e-6,
                    // tiny for ever (g² below the normal range)
                    2 => 3e-21 * (i as f32 + 1.0),
                    // alive, changing sign
                    _ => ((t * 7 + i) % 13) as f32 * 1e-3 - 6e-3,
                })
                .collect();
            dfdx_subnormal += reference.step(t, &g);
            opt.step(&mut p, &g).unwrap();
            let (o1, o2) = opt.moments();
            assert!(!o1.iter().chain(o2).any(|x| x.is_subnormal()), "step {t}");
            assert_same_bits(&p, &reference.p.as_vec(), &format!("step {t}"));
        }
        assert!(dfdx_subnormal > 1000, "the test reaches subnormal moments");
        let (o1, _) = opt.moments();
        assert!(
            o1.iter().step_by(4).all(|&m| m == 0.0),
            "stopped moments are zero"
        );
    }
}
