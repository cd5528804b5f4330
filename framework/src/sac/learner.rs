//! The SAC update: critics, actor, temperature.

use super::{ConfigError, GaussianActor, SacConfig, SacCritics};
use crate::buffer::Batch;
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::env::RewardSpec;
use crate::learner::{LearnError, Learner, UpdateStats};
use crate::nn::{all_finite, Adam, GradMode, Mat, MlpShape, MlpWeights, TrainableMlp, Workspace};
use crate::residual::PersistActor;
use crate::SeededRng;
use dfdx::prelude::*;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use std::path::Path;
use std::sync::Arc;

type Ot = OwnedTape<f32, Cpu>;
const HALF_LN_2PI: f32 = 0.918_938_5;

/// Soft actor-critic over residual actions with `K` component critics (see [`super`]).
#[derive(Debug)]
pub struct Sac {
    cfg: SacConfig,
    spec: RewardSpec,
    obs_dim: usize,
    act_dim: usize,
    twins: usize,
    dev: Cpu,
    rng: SeededRng,
    actor_net: TrainableMlp,
    actor: GaussianActor,
    placeholder: Arc<MlpWeights>,
    actor_opt: Adam,
    critics: SacCritics,
    critic_opt: Adam,
    log_alpha: Tensor<(usize,), f32, Cpu>,
    alpha: f32,
    alpha_opt: Adam,
    target_entropy: f32,
    weights: Tensor<(usize,), f32, Cpu>,
    weight_sum: f32,
}

impl From<ConfigError> for LearnError {
    fn from(e: ConfigError) -> Self {
        LearnError::Batch(e.to_string())
    }
}

impl Sac {
    /// Builds networks for observations of length `obs_dim`, actions of length `act_dim`
    /// and the reward components of `spec` (one critic, or twins, per component).
    pub fn new(
        cfg: SacConfig,
        obs_dim: usize,
        act_dim: usize,
        spec: RewardSpec,
    ) -> Result<Self, LearnError> {
        cfg.validate()?;
        if obs_dim == 0 || act_dim == 0 {
            return Err(LearnError::Batch(
                "observation and action dimensions must be positive".into(),
            ));
        }
        let mut rng = SeededRng::seed_from_u64(cfg.seed);
        let dev = Cpu::default();
        let twins = cfg.twins();
        let k = spec.len();
        let actor_w = MlpWeights::init(
            MlpShape {
                input: obs_dim + act_dim,
                hidden: cfg.actor_hidden.clone(),
                output: 2 * act_dim,
                nets: 1,
            },
            Some(cfg.actor_last_layer_init),
            &mut rng,
        )?;
        let critic_w = MlpWeights::init(
            MlpShape {
                input: 2 * act_dim + obs_dim,
                hidden: cfg.critic_hidden.clone(),
                output: 1,
                nets: twins * k,
            },
            None,
            &mut rng,
        )?;
        let target = (cfg.gamma > 0.0).then(|| critic_w.clone());
        let actor_net = TrainableMlp::new(actor_w, &dev)?;
        let actor = GaussianActor::new(
            actor_net.weights_arc(),
            act_dim,
            cfg.log_std_min,
            cfg.log_std_max,
        )?;
        let placeholder = Arc::new(MlpWeights::init(
            MlpShape {
                input: 1,
                hidden: vec![],
                output: 1,
                nets: 1,
            },
            None,
            &mut SeededRng::seed_from_u64(0),
        )?);
        let critics = SacCritics::new(
            TrainableMlp::new(critic_w, &dev)?,
            target,
            spec.clone(),
            twins,
            act_dim,
        );
        let w: Vec<f32> = spec.weights().iter().map(|&x| x as f32).collect();
        let weight_sum = w.iter().sum();
        let weights = dev
            .try_tensor_from_vec(w, (k,))
            .map_err(crate::nn::NnError::from)?;
        let log_alpha = dev
            .try_tensor_from_vec(vec![cfg.init_alpha.ln() as f32], (1,))
            .map_err(crate::nn::NnError::from)?;
        let target_entropy = cfg.target_entropy.unwrap_or(-(act_dim as f64)) as f32;
        Ok(Self {
            actor_opt: Adam::new(cfg.lr_actor),
            critic_opt: Adam::new(cfg.lr_critic),
            alpha_opt: Adam::new(cfg.lr_alpha),
            alpha: cfg.init_alpha as f32,
            cfg,
            spec,
            obs_dim,
            act_dim,
            twins,
            dev,
            rng,
            actor_net,
            actor,
            placeholder,
            critics,
            log_alpha,
            target_entropy,
            weights,
            weight_sum,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// Current temperature `α`.
    pub fn alpha(&self) -> f64 {
        f64::from(self.alpha)
    }

    /// Number of updates done.
    pub fn updates(&self) -> i32 {
        self.critic_opt.steps()
    }

    fn check_batch(&self, b: &Batch) -> Result<(), LearnError> {
        let (n, m, k) = (self.obs_dim + self.act_dim, self.act_dim, self.spec.len());
        let bad = |f: &str| {
            Err(LearnError::Batch(format!(
                "field `{f}` has the wrong length"
            )))
        };
        if b.len == 0 {
            return Err(LearnError::Batch("empty batch".into()));
        }
        if b.input.len() != b.len * n {
            return bad("input");
        }
        if b.u.len() != b.len * m {
            return bad("u");
        }
        if b.reward.len() != b.len * k {
            return bad("reward");
        }
        if b.not_done.len() != b.len {
            return bad("not_done");
        }
        if self.bootstraps() && b.next_input.len() != b.len * n {
            return bad("next_input");
        }
        Ok(())
    }

    /// Rows `(u, x)` for the critics.
    fn critic_rows(u: &[f32], x: &[f32], b: usize, out: &mut Vec<f32>) {
        let m = u.len() / b;
        let d = x.len() / b;
        out.clear();
        out.reserve(b * (m + d));
        for r in 0..b {
            out.extend_from_slice(&u[r * m..(r + 1) * m]);
            out.extend_from_slice(&x[r * d..(r + 1) * d]);
        }
    }

    /// Critic regression targets `y`, `B × T·K`, column `t·K + k`.
    fn targets(&mut self, batch: &Batch) -> Result<Vec<f32>, LearnError> {
        let (b, k, t) = (batch.len, self.spec.len(), self.twins);
        let tk = t * k;
        let mut y = vec![0.0f32; b * tk];
        let gamma = self.cfg.gamma as f32;
        let mut next_q = Vec::new();
        let mut lp_next = Vec::new();
        if gamma > 0.0 {
            let mut u_next = Vec::new();
            self.actor.sample_batch(
                &batch.next_input,
                b,
                &mut self.rng,
                &mut u_next,
                &mut lp_next,
            )?;
            let mut rows = Vec::new();
            Self::critic_rows(&u_next, &batch.next_input, b, &mut rows);
            let target = self
                .critics
                .target
                .as_ref()
                .ok_or(LearnError::Batch("no target critics".into()))?;
            let mut ws = Workspace::default();
            next_q = target.forward(&rows, b, &mut ws)?.to_vec();
        }
        let mut qmin = vec![0.0f32; k];
        for r in 0..b {
            if gamma > 0.0 {
                self.critics
                    .min_over_twins(&next_q[r * tk..(r + 1) * tk], &mut qmin);
            }
            for kk in 0..k {
                let mut v = batch.reward[r * k + kk];
                if gamma > 0.0 {
                    v += gamma
                        * batch.not_done[r]
                        * (qmin[kk] - self.alpha * lp_next[r] / self.weight_sum);
                }
                for tt in 0..t {
                    y[r * tk + tt * k + kk] = v;
                }
            }
        }
        if !all_finite(&y) {
            return Err(LearnError::NonFinite("critic target"));
        }
        Ok(y)
    }

    fn critic_step(&mut self, batch: &Batch, y: Vec<f32>) -> Result<Vec<f64>, LearnError> {
        let (b, k, t) = (batch.len, self.spec.len(), self.twins);
        let tk = t * k;
        let mut rows = Vec::new();
        Self::critic_rows(&batch.u, &batch.input, b, &mut rows);
        let width = rows.len() / b;
        let x: Mat = self
            .dev
            .try_tensor_from_vec(rows, (b, width))
            .map_err(crate::nn::NnError::from)?;
        let q = self
            .critics
            .net
            .forward(x.traced(Gradients::leaky()), GradMode::Params)?;
        let qv = q.as_vec();
        let mut closs = vec![0.0f64; k];
        for (j, (qq, yy)) in qv.iter().zip(&y).enumerate() {
            closs[j % tk % k] += f64::from((qq - yy) * (qq - yy));
        }
        for c in &mut closs {
            *c /= (b * t) as f64;
        }
        let yt: Mat = self
            .dev
            .try_tensor_from_vec(y, (b, tk))
            .map_err(crate::nn::NnError::from)?;
        let loss = (q - yt).square().mean() * (tk as f32);
        let lv: f32 = loss.array();
        if !lv.is_finite() {
            return Err(LearnError::NonFinite("critic loss"));
        }
        let mut grads = loss.backward();
        self.critic_opt.step(&mut self.critics.net, &mut grads)?;
        if let Some(target) = self.critics.target.as_mut() {
            target.polyak_from(self.critics.net.weights(), self.cfg.tau as f32)?;
        }
        Ok(closs)
    }

    /// Actor step; returns `(loss, log π per row)`.
    fn actor_step(&mut self, batch: &Batch) -> Result<(f64, Vec<f32>), LearnError> {
        let (b, m, k, t) = (batch.len, self.act_dim, self.spec.len(), self.twins);
        let d = self.obs_dim + m;
        let nn = |e: CpuError| LearnError::Nn(e.into());
        let x: Mat = self
            .dev
            .try_tensor_from_vec(batch.input.clone(), (b, d))
            .map_err(nn)?;
        let out = self
            .actor_net
            .forward(x.clone().traced(Gradients::leaky()), GradMode::Params)?;
        let (out, tape) = out.split_tape();
        let mean = out
            .clone()
            .put_tape(tape)
            .try_slice((.., 0..m))
            .map_err(nn)?;
        let z = out.retaped::<Ot>().try_slice((.., m..2 * m)).map_err(nn)?;
        let (lo, hi) = (self.cfg.log_std_min, self.cfg.log_std_max);
        let log_std = (z.tanh() + 1.0) * (0.5 * (hi - lo)) + lo;
        let (log_std, tape) = log_std.split_tape();
        let std = log_std.clone().put_tape(tape).exp();
        let log_std = log_std.retaped::<Ot>();
        let noise: Vec<f32> = (0..b * m)
            .map(|_| self.rng.sample(StandardNormal))
            .collect();
        let c0: Vec<f32> = noise
            .iter()
            .map(|xi| -0.5 * xi * xi - HALF_LN_2PI - 2.0 * std::f32::consts::LN_2)
            .collect();
        let xi: Mat = self.dev.try_tensor_from_vec(noise, (b, m)).map_err(nn)?;
        let c0: Mat = self.dev.try_tensor_from_vec(c0, (b, m)).map_err(nn)?;
        let pre = mean + std * xi;
        let (pre, tape) = pre.split_tape();
        let u = pre.clone().put_tape(tape).tanh();
        // z2 = −2p; ln(1 − tanh² p) = 2(ln 2 − p − softplus(−2p)) = 2 ln 2 + z2 − 2 softplus(z2).
        let z2 = pre.retaped::<Ot>() * (-2.0);
        let (z2, tape) = z2.split_tape();
        let z2_lin = z2.clone().put_tape(tape);
        let softplus =
            z2.retaped::<Ot>().relu() + (z2.retaped::<Ot>().abs().negate().exp() + 1.0).ln();
        // log π = Σ [−ξ²/2 − ln(2π)/2 − log σ − ln(1 − tanh² p)]
        let elem = softplus * 2.0 - log_std - z2_lin + c0;
        let logp = elem.sum::<(usize,), Axis<1>>();
        let logp_v = logp.as_vec();
        let xu = (u, x).try_concat_along(Axis::<1>).map_err(nn)?;
        let q = self.critics.net.forward(xu, GradMode::Input(0..m))?;
        let qmin = if t == 1 {
            q
        } else {
            let (q, tape) = q.split_tape();
            let mut acc = q.clone().put_tape(tape).try_slice((.., 0..k)).map_err(nn)?;
            for tt in 1..t {
                let next = q
                    .retaped::<Ot>()
                    .try_slice((.., tt * k..(tt + 1) * k))
                    .map_err(nn)?;
                acc = acc.minimum(next);
            }
            acc
        };
        let wb = self.weights.clone().broadcast_like::<_, Axis<0>>(&(b, k));
        let qw = (qmin * wb).sum::<(usize,), Axis<1>>();
        let loss = (logp * self.alpha - qw).mean();
        let lv: f32 = loss.array();
        if !lv.is_finite() || !all_finite(&logp_v) {
            return Err(LearnError::NonFinite("actor loss"));
        }
        let mut grads = loss.backward();
        // Drop the acting handle so the optimiser updates the weights in place.
        self.actor.net = Arc::clone(&self.placeholder);
        let res = self.actor_opt.step(&mut self.actor_net, &mut grads);
        self.actor.net = self.actor_net.weights_arc();
        res?;
        Ok((f64::from(lv), logp_v))
    }

    fn alpha_step(&mut self, logp: &[f32]) -> Result<(), LearnError> {
        if !self.cfg.autotune_alpha {
            return Ok(());
        }
        let mean = logp.iter().sum::<f32>() / logp.len() as f32;
        let c = -(mean + self.target_entropy);
        let loss = (self.log_alpha.clone().traced(Gradients::leaky()) * c).sum();
        let mut grads = loss.backward();
        self.alpha_opt
            .step_tensors(std::slice::from_mut(&mut self.log_alpha), &mut grads)?;
        let a = self.log_alpha.as_vec()[0].exp();
        if !a.is_finite() {
            return Err(LearnError::NonFinite("alpha"));
        }
        self.alpha = a;
        Ok(())
    }

    /// Saves actor, critics, target critics and `log α` to one safetensors file
    /// (atomic). Optimiser moments are not saved.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let mut ckpt = Checkpoint::default();
        self.actor.save_into("actor", &mut ckpt)?;
        self.critics
            .net
            .weights()
            .to_checkpoint("critic", &mut ckpt)?;
        if let Some(t) = &self.critics.target {
            t.to_checkpoint("critic_target", &mut ckpt)?;
        }
        ckpt.push("log_alpha", vec![1], self.log_alpha.as_vec());
        ckpt.set_meta("sac.config", &self.cfg)?;
        ckpt.write(path)
    }

    /// Loads weights saved by [`Self::save`] into this learner (shapes must match).
    pub fn load_weights(&mut self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let ckpt = Checkpoint::read(path)?;
        let inv = |name: &str, e: crate::nn::NnError| CheckpointError::Invalid {
            name: name.into(),
            reason: e.to_string(),
        };
        let actor = GaussianActor::load_from("actor", &ckpt)?;
        let critic = MlpWeights::from_checkpoint("critic", &ckpt)?;
        let target = match self.critics.target {
            Some(_) => Some(MlpWeights::from_checkpoint("critic_target", &ckpt)?),
            None => None,
        };
        if target.as_ref().is_some_and(|t| t.shape() != critic.shape()) {
            return Err(CheckpointError::Invalid {
                name: "critic_target".into(),
                reason: "shape differs from critic".into(),
            });
        }
        let la = ckpt.tensor("log_alpha", 1)?.data[0];
        if !la.is_finite() {
            return Err(CheckpointError::Invalid {
                name: "log_alpha".into(),
                reason: "not finite".into(),
            });
        }
        // Validate both shapes before changing anything.
        if actor.weights().shape() != self.actor_net.shape() {
            return Err(CheckpointError::Invalid {
                name: "actor".into(),
                reason: "shape differs from this learner".into(),
            });
        }
        if critic.shape() != self.critics.net.shape() {
            return Err(CheckpointError::Invalid {
                name: "critic".into(),
                reason: "shape differs from this learner".into(),
            });
        }
        self.actor.net = Arc::clone(&self.placeholder);
        self.actor_net
            .set_weights(actor.weights().clone())
            .map_err(|e| inv("actor", e))?;
        self.actor.net = self.actor_net.weights_arc();
        self.critics
            .net
            .set_weights(critic)
            .map_err(|e| inv("critic", e))?;
        self.critics.target = target;
        self.log_alpha.copy_from(&[la]);
        self.alpha = la.exp();
        Ok(())
    }
}

impl Learner for Sac {
    type Actor = GaussianActor;
    type Critics = SacCritics;

    fn actor(&self) -> &GaussianActor {
        &self.actor
    }

    fn critics(&self) -> &SacCritics {
        &self.critics
    }

    fn bootstraps(&self) -> bool {
        self.cfg.gamma > 0.0
    }

    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnError> {
        self.check_batch(batch)?;
        let y = self.targets(batch)?;
        let critic_loss = self.critic_step(batch, y)?;
        let (actor_loss, logp) = self.actor_step(batch)?;
        self.alpha_step(&logp)?;
        let entropy = -f64::from(logp.iter().sum::<f32>()) / logp.len() as f64;
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
            alpha: f64::from(self.alpha),
            entropy,
        })
    }
}
