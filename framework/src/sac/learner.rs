//! The SAC update: critics, actor, temperature.
//!
//! One update is a hand-written forward and backward pass over reused workspaces (no
//! allocation once warm): every matmul runs on faer views of the stored activations,
//! bias and ReLU are one pass, the actor step differentiates the critics with respect to
//! `u` only (no critic weight gradients), and each network takes one Adam pass over its
//! contiguous parameter slab. The gradients are checked against dfdx's tape (which is
//! checked against an f64 reference) in this module's tests.
//!
//! The update is all-or-nothing: the critic gradients, the actor gradients (against the
//! critics as they were before this update) and the temperature gradient are computed
//! and checked finite first; only then are the optimiser steps and the Polyak update
//! applied. On error nothing changes, not even the learner's random stream. Because the
//! actor step reads only the weights as they were, it runs beside the critic step on two
//! threads (`SacConfig::threads = 2`), and so do the two optimiser steps.

use super::actor::squashed_log_prob;
use super::{ConfigError, CriticLoss, GaussianActor, SacConfig, SacCritics};
use crate::buffer::Batch;
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::env::{Environment, RewardSpec};
use crate::learner::{LearnError, Learner, Observed, UpdateStats};
use crate::nn::{all_finite, Adam, MlpShape, MlpWeights, Threads, TrainWorkspace, Workspace};
use crate::normalize::{clip_grad_norm, ObsNormalizer, ReturnScaler, RunningMoments};
use crate::residual::PersistActor;
use crate::rng::SeededRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use std::path::Path;
use std::sync::Arc;

mod persist;

/// Soft actor-critic over residual actions with `K` component critics (see [`super`]).
#[derive(Debug)]
pub struct Sac {
    cfg: SacConfig,
    spec: RewardSpec,
    obs_dim: usize,
    act_dim: usize,
    twins: usize,
    rng: SeededRng,
    actor: GaussianActor,
    actor_opt: Adam,
    critics: SacCritics,
    critic_opt: Adam,
    log_alpha: f32,
    alpha: f32,
    alpha_opt: Adam,
    target_entropy: f32,
    weights: Vec<f32>,
    weight_sum: f32,
    /// Running observation statistics (guard `normalize_observations`); the actor holds
    /// their latest snapshot.
    obs_moments: Option<RunningMoments>,
    /// Running return statistics (guard `scale_rewards`).
    return_scaler: Option<ReturnScaler>,
    s: Scratch,
}

/// Buffers of one update, reused from update to update.
#[derive(Debug, Default)]
struct Scratch {
    critic: CriticStep,
    actor: ActorStep,
    /// Bootstrapped targets (`γ > 0`).
    u_next: Vec<f32>,
    lp_next: Vec<f32>,
    ws: Workspace,
    /// The batch as the networks see it (observations normalised, rewards scaled), when
    /// a guard transforms batches.
    transformed: Batch,
    /// With two threads the critic step runs beside the actor step, and the critics'
    /// optimiser step beside the actor's (each matmul of a step on one thread); with one,
    /// one after the other. Both give the same bits.
    tasks: Threads,
}

/// Buffers of the critic step.
#[derive(Debug, Default)]
struct CriticStep {
    /// Critic input rows `(u, x)` of the batch (for `γ > 0` first those of the next
    /// states, for the targets).
    rows: Vec<f32>,
    /// Critic targets, `B × T·K`.
    y: Vec<f32>,
    /// `∂L/∂Q`, `B × T·K`.
    dq: Vec<f32>,
    tr: TrainWorkspace,
    grads: Vec<f32>,
}

/// Buffers of the actor step.
#[derive(Debug, Default)]
struct ActorStep {
    /// Critic input rows `(u, x)` with the actor's `u`.
    rows: Vec<f32>,
    /// `∂L/∂Q`, `B × T·K`.
    dq: Vec<f32>,
    /// The critics' trace of the actor step.
    critic_tr: TrainWorkspace,
    tr: TrainWorkspace,
    grads: Vec<f32>,
    /// Noise `ξ`, `tanh z`, `σ`, `u` of the actor step, `B × m` each.
    xi: Vec<f32>,
    th: Vec<f32>,
    sd: Vec<f32>,
    u: Vec<f32>,
    logp: Vec<f32>,
    /// `∂L/∂u`, `B × m`, and `∂L/∂(μ, z)`, `B × 2m`.
    du: Vec<f32>,
    dout: Vec<f32>,
}

/// The constants of the actor's loss in one update.
struct ActorLoss<'a> {
    /// Action dimension `m`, reward components `K`, twins per component `T`.
    m: usize,
    k: usize,
    twins: usize,
    /// Bounds of `log σ`.
    log_std_min: f32,
    log_std_max: f32,
    /// Temperature `α`.
    alpha: f32,
    /// Component weights `w_k`.
    weights: &'a [f32],
}

impl CriticStep {
    /// Gradients of `L = (1/B) Σ ℓ(Q − y)` on the critics `net` (`K` components, `T`
    /// twins each; `ℓ(e) = e²`, or Huber with threshold `δ = huber`) into `self.grads`,
    /// for the targets already in `self.y`; returns the loss per component (mean over
    /// twins) and the critics' values on the batch.
    fn grads(
        &mut self,
        net: &MlpWeights,
        batch: &Batch,
        k: usize,
        t: usize,
        huber: Option<f32>,
    ) -> Result<CriticOut, LearnError> {
        let b = batch.len;
        let tk = t * k;
        Sac::critic_rows(&batch.u, &batch.input, b, &mut self.rows);
        let q = net.forward_traced(&self.rows, b, &mut self.tr)?;
        let mut closs = vec![0.0f64; k];
        let (mut q_mean, mut q_abs_max) = (vec![0.0f64; k], vec![0.0f64; k]);
        let scale = 2.0 / b as f32;
        self.dq.clear();
        for (j, (qq, yy)) in q.iter().zip(&self.y).enumerate() {
            let e = qq - yy;
            let c = j % tk % k;
            match huber {
                Some(d) if e.abs() > d => {
                    closs[c] += f64::from(2.0 * d * e.abs() - d * d);
                    self.dq.push(scale * d * e.signum());
                }
                _ => {
                    closs[c] += f64::from(e * e);
                    self.dq.push(scale * e);
                }
            }
            q_mean[c] += f64::from(*qq);
            q_abs_max[c] = q_abs_max[c].max(f64::from(qq.abs()));
        }
        for (c, qm) in closs.iter_mut().zip(&mut q_mean) {
            *c /= (b * t) as f64;
            *qm /= (b * t) as f64;
        }
        if !closs.iter().all(|c| c.is_finite()) || !all_finite(&self.dq) {
            return Err(LearnError::NonFinite("critic loss"));
        }
        net.backward_traced(
            &self.rows,
            &mut self.tr,
            &self.dq,
            Some(&mut self.grads),
            None,
        )?;
        if !all_finite(&self.grads) {
            return Err(LearnError::NonFinite("critic gradient"));
        }
        Ok(CriticOut {
            loss: closs,
            q_mean,
            q_abs_max,
        })
    }
}

impl ActorStep {
    /// Gradients of `L = (1/B) Σ [α log π(u|x) − Σ_k w_k min_j Q_{k,j}(x, u)]` on the
    /// actor `actor` into `self.grads`, `u = tanh(μ + σ ⊙ ξ)` with `ξ` drawn from `rng`,
    /// through the critics `critic` as they are (not yet updated); `log π` per row into
    /// `self.logp`. Returns the loss.
    fn grads(
        &mut self,
        actor: &MlpWeights,
        critic: &MlpWeights,
        rng: &mut SeededRng,
        batch: &Batch,
        c: &ActorLoss<'_>,
    ) -> Result<f64, LearnError> {
        let (b, m, k, t) = (batch.len, c.m, c.k, c.twins);
        let tk = t * k;
        if t > 2 {
            return Err(LearnError::Batch("at most two twins per component".into()));
        }
        let (lo, hi) = (c.log_std_min, c.log_std_max);
        let half = 0.5 * (hi - lo);
        let alpha = c.alpha;
        let out = actor.forward_traced(&batch.input, b, &mut self.tr)?;
        self.xi.clear();
        self.xi
            .extend((0..b * m).map(|_| -> f32 { rng.sample(StandardNormal) }));
        for v in [&mut self.th, &mut self.sd, &mut self.u] {
            v.resize(b * m, 0.0);
        }
        self.logp.clear();
        for (r, row) in out.chunks_exact(2 * m).enumerate() {
            let mut lp = 0.0f32;
            for i in 0..m {
                let j = r * m + i;
                let (mu, z, xi) = (row[i], row[m + i], self.xi[j]);
                let th = z.tanh();
                let ls = (th + 1.0) * half + lo;
                let sd = ls.exp();
                let p = mu + sd * xi;
                lp += squashed_log_prob(xi, ls, p);
                self.th[j] = th;
                self.sd[j] = sd;
                self.u[j] = p.tanh();
            }
            self.logp.push(lp);
        }
        if !all_finite(&self.logp) || !all_finite(&self.u) {
            return Err(LearnError::NonFinite("actor loss"));
        }
        // Q(x, u) on the critics as they are, and ∂L/∂Q through the minimum over twins
        // (ties split the gradient, as dfdx's `minimum`).
        Sac::critic_rows(&self.u, &batch.input, b, &mut self.rows);
        let q = critic.forward_traced(&self.rows, b, &mut self.critic_tr)?;
        let inv_b = 1.0 / b as f32;
        self.dq.clear();
        self.dq.resize(b * tk, 0.0);
        let mut loss = 0.0f64;
        for r in 0..b {
            let qr = &q[r * tk..(r + 1) * tk];
            let mut qw = 0.0f32;
            for kk in 0..k {
                let mut g = -c.weights[kk] * inv_b;
                let acc = if t == 2 {
                    let (x, y) = (qr[kk], qr[k + kk]);
                    let (dx, dy) = if x < y {
                        (1.0, 0.0)
                    } else if x > y {
                        (0.0, 1.0)
                    } else {
                        (0.5, 0.5)
                    };
                    self.dq[r * tk + k + kk] = g * dy;
                    g *= dx;
                    x.min(y)
                } else {
                    qr[kk]
                };
                self.dq[r * tk + kk] = g;
                qw += acc * c.weights[kk];
            }
            loss += f64::from(self.logp[r] * alpha - qw);
        }
        loss /= b as f64;
        if !loss.is_finite() {
            return Err(LearnError::NonFinite("actor loss"));
        }
        self.du.resize(b * m, 0.0);
        critic.backward_traced(
            &self.rows,
            &mut self.critic_tr,
            &self.dq,
            None,
            Some((0..m, &mut self.du)),
        )?;
        // back through u = tanh(p), p = μ + σ ξ, log σ = lo + (hi − lo)(tanh z + 1)/2 and
        // log π = Σ [c − log σ + 2p + 2 softplus(−2p)] (∂/∂p = 2 tanh p)
        let g_lp = alpha * inv_b;
        self.dout.resize(b * 2 * m, 0.0);
        for r in 0..b {
            for i in 0..m {
                let j = r * m + i;
                let u = self.u[j];
                let dp = self.du[j] * (1.0 - u * u) + g_lp * (2.0 * u);
                let dls = dp * self.xi[j] * self.sd[j] - g_lp;
                self.dout[r * 2 * m + i] = dp;
                self.dout[r * 2 * m + m + i] = dls * half * (1.0 - self.th[j] * self.th[j]);
            }
        }
        actor.backward_traced(
            &batch.input,
            &mut self.tr,
            &self.dout,
            Some(&mut self.grads),
            None,
        )?;
        if !all_finite(&self.grads) {
            return Err(LearnError::NonFinite("actor gradient"));
        }
        Ok(loss)
    }
}

/// The critic step's loss and the critics' values on the batch.
struct CriticOut {
    /// Loss per component (mean over twins).
    loss: Vec<f64>,
    /// Mean and largest `|Q|` per component over rows and twins (the critics' units).
    q_mean: Vec<f64>,
    q_abs_max: Vec<f64>,
}

/// What an update applies once everything is known to be finite.
struct Pending {
    critic: CriticOut,
    actor_loss: f64,
    entropy: f64,
    /// The temperature optimiser and `(log α, α)` after its step, when tuned.
    alpha: Option<(Adam, f32, f32)>,
}

impl From<ConfigError> for LearnError {
    fn from(e: ConfigError) -> Self {
        LearnError::Config(e)
    }
}

impl Sac {
    /// Builds networks sized for `env`: its observation length, action dimension and
    /// reward components (so they cannot disagree with it).
    pub fn for_env<E: Environment + ?Sized>(env: &E, cfg: SacConfig) -> Result<Self, LearnError> {
        Self::new(
            cfg,
            env.observation_dim(),
            env.action_space().dim(),
            env.reward_spec().clone(),
        )
    }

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
        let twins = cfg.twins();
        let k = spec.len();
        let actor_w = MlpWeights::init(
            MlpShape {
                input: obs_dim + act_dim,
                hidden: cfg.actor_hidden.clone(),
                output: 2 * act_dim,
                nets: 1,
                layer_norm: false,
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
                layer_norm: cfg.guards.critic_layer_norm,
            },
            None,
            &mut rng,
        )?;
        let target = (cfg.gamma > 0.0).then(|| critic_w.clone());
        let (na, nc) = (actor_w.num_params(), critic_w.num_params());
        let obs_moments = cfg
            .guards
            .normalize_observations
            .then(|| RunningMoments::new(obs_dim));
        let actor =
            GaussianActor::new(Arc::new(actor_w), act_dim, cfg.log_std_min, cfg.log_std_max)?;
        let return_scaler = cfg
            .guards
            .scale_rewards
            .then(|| ReturnScaler::new(cfg.gamma));
        let critics = SacCritics::new(critic_w, target, spec.clone(), twins, act_dim);
        let weights: Vec<f32> = spec.weights().iter().map(|&x| x as f32).collect();
        let weight_sum = weights.iter().sum();
        let target_entropy = cfg.target_entropy.unwrap_or(-(act_dim as f64)) as f32;
        let tasks = Threads::new(cfg.threads);
        let s = Scratch {
            critic: CriticStep {
                grads: vec![0.0; nc],
                ..Default::default()
            },
            actor: ActorStep {
                grads: vec![0.0; na],
                ..Default::default()
            },
            ws: Workspace::sharing(&tasks),
            tasks,
            ..Default::default()
        };
        let mut sac = Self {
            actor_opt: Adam::new(cfg.lr_actor, na),
            critic_opt: Adam::new(cfg.lr_critic, nc),
            alpha_opt: Adam::new(cfg.lr_alpha, 1),
            log_alpha: cfg.init_alpha.ln() as f32,
            alpha: cfg.init_alpha as f32,
            cfg,
            spec,
            obs_dim,
            act_dim,
            twins,
            rng,
            actor,
            critics,
            target_entropy,
            weights,
            weight_sum,
            obs_moments,
            return_scaler,
            s,
        };
        sac.sync_normalizer();
        Ok(sac)
    }

    /// Gives the actor the snapshot of the running observation statistics (or none).
    fn sync_normalizer(&mut self) {
        self.actor.norm = self
            .obs_moments
            .as_ref()
            .map(|m| Arc::new(ObsNormalizer::from_moments(m, self.cfg.guards.obs_clip)));
    }

    /// The running observation statistics (guard `normalize_observations`).
    pub fn observation_moments(&self) -> Option<&RunningMoments> {
        self.obs_moments.as_ref()
    }

    /// The factor the critics' rewards are multiplied by now: the fixed
    /// `guards.reward_scale` times the running scale of `guards.scale_rewards` (`1`
    /// without either).
    pub fn reward_scale(&self) -> f64 {
        self.cfg.guards.reward_scale * self.return_scaler.as_ref().map_or(1.0, ReturnScaler::scale)
    }

    /// Whether rewards are scaled at all.
    fn scales_rewards(&self) -> bool {
        self.return_scaler.is_some() || self.cfg.guards.reward_scale != 1.0
    }

    /// Whether a guard transforms batches before the networks see them.
    fn transforms_batches(&self) -> bool {
        self.actor.norm.is_some() || self.scales_rewards()
    }

    /// `batch` as the networks see it, into `out`: observations normalised with the
    /// actor's normaliser, rewards multiplied by the reward scale.
    fn transform_batch(&self, batch: &Batch, out: &mut Batch) {
        out.clone_from(batch);
        let row = self.obs_dim + self.act_dim;
        if let Some(n) = &self.actor.norm {
            n.apply_rows(&mut out.input, row);
            n.apply_rows(&mut out.next_input, row);
        }
        if self.scales_rewards() {
            let c = self.reward_scale() as f32;
            out.reward.iter_mut().for_each(|r| *r *= c);
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// Current temperature `α`.
    pub fn alpha(&self) -> f64 {
        f64::from(self.alpha)
    }

    /// Current `log α` (the parameter the temperature optimiser updates).
    pub fn log_alpha(&self) -> f32 {
        self.log_alpha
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
        if !all_finite(&b.input) || !all_finite(&b.u) || !all_finite(&b.reward) {
            return Err(LearnError::NonFinite("batch"));
        }
        if self.bootstraps() && !all_finite(&b.next_input) {
            return Err(LearnError::NonFinite("batch"));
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

    /// Critic regression targets `y` into the critic step's `y`, `B × T·K`, column `t·K + k`.
    fn targets(&mut self, batch: &Batch) -> Result<(), LearnError> {
        let (b, k, t) = (batch.len, self.spec.len(), self.twins);
        let tk = t * k;
        let s = &mut self.s;
        let y = &mut s.critic.y;
        y.clear();
        y.resize(b * tk, 0.0);
        let gamma = self.cfg.gamma as f32;
        let mut next_q: &[f32] = &[];
        if gamma > 0.0 {
            self.actor.sample_normalized(
                &batch.next_input,
                b,
                &mut self.rng,
                &mut s.ws,
                &mut s.u_next,
                &mut s.lp_next,
            )?;
            Self::critic_rows(&s.u_next, &batch.next_input, b, &mut s.critic.rows);
            let target = self
                .critics
                .target
                .as_ref()
                .ok_or(LearnError::Batch("no target critics".into()))?;
            next_q = target.forward(&s.critic.rows, b, &mut s.ws)?;
        }
        let mut qmin = vec![0.0f32; k];
        for r in 0..b {
            if gamma > 0.0 {
                self.critics
                    .min_over_twins(&next_q[r * tk..(r + 1) * tk], &mut qmin);
            }
            for (kk, &qk) in qmin.iter().enumerate() {
                let mut v = batch.reward[r * k + kk];
                if gamma > 0.0 {
                    v += gamma
                        * batch.not_done[r]
                        * (qk - self.alpha * s.lp_next[r] / self.weight_sum);
                }
                for tt in 0..t {
                    y[r * tk + tt * k + kk] = v;
                }
            }
        }
        if !all_finite(y) {
            return Err(LearnError::NonFinite("critic target"));
        }
        Ok(())
    }

    /// Everything of an update that changes no weights.
    fn compute(&mut self, batch: &Batch) -> Result<Pending, LearnError> {
        self.targets(batch)?;
        let (k, twins) = (self.spec.len(), self.twins);
        let loss = ActorLoss {
            m: self.act_dim,
            k,
            twins,
            log_std_min: self.cfg.log_std_min,
            log_std_max: self.cfg.log_std_max,
            alpha: self.alpha,
            weights: &self.weights,
        };
        let (critic, actor, s, rng) = (
            &self.critics.net,
            &self.actor.net,
            &mut self.s,
            &mut self.rng,
        );
        let huber = match self.cfg.guards.critic_loss {
            CriticLoss::Squared => None,
            CriticLoss::Huber { delta } => Some(delta as f32),
        };
        let (critic_out, actor_loss) = s.tasks.join(
            || s.critic.grads(critic, batch, k, twins, huber),
            || s.actor.grads(actor, critic, rng, batch, &loss),
        );
        let (critic, actor_loss) = (critic_out?, actor_loss?);
        let logp = &self.s.actor.logp;
        let sum = logp.iter().sum::<f32>();
        let entropy = -f64::from(sum) / logp.len() as f64;
        let alpha = if self.cfg.autotune_alpha {
            // L(log α) = log α · c, c = −(mean log π + H̄)
            let c = -(sum / logp.len() as f32 + self.target_entropy);
            if !c.is_finite() {
                return Err(LearnError::NonFinite("alpha gradient"));
            }
            let mut opt = self.alpha_opt.clone();
            let mut la = [self.log_alpha];
            opt.step(&mut la, &[c])?;
            let a = la[0].exp();
            if !la[0].is_finite() || !a.is_finite() {
                return Err(LearnError::NonFinite("alpha"));
            }
            Some((opt, la[0], a))
        } else {
            None
        };
        Ok(Pending {
            critic,
            actor_loss,
            entropy,
            alpha,
        })
    }
}

impl Sac {
    /// One update on `batch` as the networks see it (already checked and transformed).
    fn update_on(&mut self, batch: &Batch) -> Result<UpdateStats, LearnError> {
        let rng = self.rng.clone();
        let p = match self.compute(batch) {
            Ok(p) => p,
            Err(e) => {
                self.rng = rng;
                return Err(e);
            }
        };
        let g = &self.cfg.guards;
        let critic_grad_norm = clip_grad_norm(
            &mut self.s.critic.grads,
            g.critic_max_grad_norm.map(|x| x as f32),
        );
        let actor_grad_norm = clip_grad_norm(
            &mut self.s.actor.grads,
            g.actor_max_grad_norm.map(|x| x as f32),
        );
        // Everything is finite: apply every step (these cannot fail, sizes are fixed).
        let tau = self.cfg.tau as f32;
        let (critics, critic_opt, s) = (&mut self.critics, &mut self.critic_opt, &self.s);
        let (actor, actor_opt) = (&mut self.actor.net, &mut self.actor_opt);
        let (critic_step, actor_step) = s.tasks.join(
            || -> Result<(), LearnError> {
                critic_opt.step(&mut critics.net.data, &s.critic.grads)?;
                if let Some(target) = critics.target.as_mut() {
                    target.polyak_from(&critics.net, tau)?;
                }
                Ok(())
            },
            // In place when no one else holds the actor's weights (a copy otherwise).
            || actor_opt.step(&mut Arc::make_mut(actor).data, &s.actor.grads),
        );
        critic_step?;
        actor_step?;
        if let Some((opt, la, a)) = p.alpha {
            self.alpha_opt = opt;
            self.log_alpha = la;
            self.alpha = a;
        }
        let unscale = 1.0 / self.reward_scale();
        let in_reward_units = |v: Vec<f64>| v.into_iter().map(|q| q * unscale).collect();
        Ok(UpdateStats {
            critic_loss: p.critic.loss,
            actor_loss: p.actor_loss,
            alpha: Some(f64::from(self.alpha)),
            entropy: Some(p.entropy),
            q_mean: in_reward_units(p.critic.q_mean),
            q_abs_max: in_reward_units(p.critic.q_abs_max),
            critic_grad_norm: Some(critic_grad_norm),
            actor_grad_norm: Some(actor_grad_norm),
            reward_scale: self.scales_rewards().then(|| self.reward_scale()),
        })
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

    fn observe(&mut self, seen: Observed<'_>) {
        if let Some(m) = self.obs_moments.as_mut() {
            if seen.obs.len() == m.dim() {
                m.push(seen.obs.iter().map(|&x| f64::from(x)));
                self.sync_normalizer();
            }
        }
        if let (Some(sc), Some(r)) = (self.return_scaler.as_mut(), seen.reward) {
            if let Ok(w) = self.spec.weighted(r) {
                sc.push(w, seen.episode_done);
            }
        }
    }

    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnError> {
        self.check_batch(batch)?;
        if !self.transforms_batches() {
            return self.update_on(batch);
        }
        let mut seen = std::mem::take(&mut self.s.transformed);
        self.transform_batch(batch, &mut seen);
        let out = self.update_on(&seen);
        self.s.transformed = seen;
        out
    }

    fn save_state(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        self.write_state(prefix, ckpt)
    }

    fn load_state(&mut self, prefix: &str, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        self.read_state(prefix, ckpt)
    }
}

#[cfg(test)]
mod tests;
