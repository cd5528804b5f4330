//! The learner's persistence: its weights alone (`save`, `load_weights`) and its whole
//! training state for a checkpoint (weights, Adam moments, temperature, random stream,
//! normaliser statistics), read and checked completely before anything changes.

use super::*;

/// The learner's fixed sizes, stored beside its state so a mismatch is refused.
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct StateDims {
    obs_dim: usize,
    act_dim: usize,
    spec: RewardSpec,
}

impl Sac {
    /// Saves actor, critics, target critics and `log α` to one safetensors file
    /// (atomic). Optimiser moments are not saved (see [`Learner::save_state`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let mut ckpt = Checkpoint::default();
        self.actor.save_into("actor", &mut ckpt)?;
        self.critics.net.to_checkpoint("critic", &mut ckpt)?;
        if let Some(t) = &self.critics.target {
            t.to_checkpoint("critic_target", &mut ckpt)?;
        }
        ckpt.push("log_alpha", vec![1], vec![self.log_alpha]);
        ckpt.set_meta("sac.config", &self.cfg)?;
        ckpt.write(path)
    }

    /// Loads weights saved by [`Self::save`] into this learner (shapes must match).
    pub fn load_weights(&mut self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let ckpt = Checkpoint::read(path)?;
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
        if actor.weights().shape() != self.actor.net.shape() {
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
        self.actor.net = Arc::new(actor.weights().clone());
        self.actor.norm = actor.norm.clone();
        self.critics.net = critic;
        self.critics.target = target;
        self.log_alpha = la;
        self.alpha = la.exp();
        Ok(())
    }

    /// Optimiser state as checkpoint entries: moments laid out like `like`'s weights.
    fn adam_to_checkpoint(
        like: &MlpWeights,
        prefix: &str,
        opt: &Adam,
        ckpt: &mut Checkpoint,
    ) -> Result<(), CheckpointError> {
        let (m1, m2) = opt.moments();
        like.slab_to_checkpoint(prefix, ".adam_m1", m1, ckpt);
        like.slab_to_checkpoint(prefix, ".adam_m2", m2, ckpt);
        ckpt.set_meta(&format!("{prefix}.adam_steps"), &opt.steps())
    }

    fn adam_from_checkpoint(
        like: &MlpWeights,
        prefix: &str,
        lr: f64,
        ckpt: &Checkpoint,
    ) -> Result<Adam, CheckpointError> {
        let m1 = MlpWeights::slab_from_checkpoint(like.shape(), prefix, ".adam_m1", ckpt)?;
        let m2 = MlpWeights::slab_from_checkpoint(like.shape(), prefix, ".adam_m2", ckpt)?;
        let t: i32 = ckpt.meta(&format!("{prefix}.adam_steps"))?;
        let mut opt = Adam::new(lr, like.num_params());
        opt.set_state(t, m1, m2)
            .map_err(|e| CheckpointError::Invalid {
                name: format!("{prefix}.adam_steps"),
                reason: e.to_string(),
            })?;
        Ok(opt)
    }

    /// The whole training state under `prefix` ([`Learner::save_state`]).
    pub(super) fn write_state(
        &self,
        prefix: &str,
        ckpt: &mut Checkpoint,
    ) -> Result<(), CheckpointError> {
        let actor = &self.actor.net;
        let critic = &self.critics.net;
        actor.to_checkpoint(&format!("{prefix}.actor"), ckpt)?;
        critic.to_checkpoint(&format!("{prefix}.critic"), ckpt)?;
        if let Some(t) = &self.critics.target {
            t.to_checkpoint(&format!("{prefix}.critic_target"), ckpt)?;
        }
        Self::adam_to_checkpoint(actor, &format!("{prefix}.actor"), &self.actor_opt, ckpt)?;
        Self::adam_to_checkpoint(critic, &format!("{prefix}.critic"), &self.critic_opt, ckpt)?;
        let (m1, m2) = self.alpha_opt.moments();
        ckpt.push(
            format!("{prefix}.log_alpha"),
            vec![4],
            vec![self.log_alpha, self.alpha, m1[0], m2[0]],
        );
        ckpt.set_meta(
            &format!("{prefix}.log_alpha.adam_steps"),
            &self.alpha_opt.steps(),
        )?;
        ckpt.set_meta(&format!("{prefix}.rng"), &self.rng)?;
        if let Some(m) = &self.obs_moments {
            ckpt.set_meta(&format!("{prefix}.obs_moments"), m)?;
        }
        if let Some(r) = &self.return_scaler {
            ckpt.set_meta(&format!("{prefix}.return_scaler"), r)?;
        }
        ckpt.set_meta(&format!("{prefix}.config"), &self.cfg)?;
        ckpt.set_meta(
            &format!("{prefix}.dims"),
            &StateDims {
                obs_dim: self.obs_dim,
                act_dim: self.act_dim,
                spec: self.spec.clone(),
            },
        )
    }

    /// Reads and checks the state [`Self::write_state`] wrote, then restores it
    /// ([`Learner::load_state`]).
    pub(super) fn read_state(
        &mut self,
        prefix: &str,
        ckpt: &Checkpoint,
    ) -> Result<(), CheckpointError> {
        let invalid = |name: &str, reason: &str| CheckpointError::Invalid {
            name: format!("{prefix}.{name}"),
            reason: reason.into(),
        };
        let cfg: SacConfig = ckpt.meta(&format!("{prefix}.config"))?;
        // The thread count is a run-time setting, not part of the learner's state.
        let same = SacConfig {
            threads: self.cfg.threads,
            ..cfg
        } == self.cfg;
        if !same {
            return Err(invalid(
                "config",
                "differs from this learner's configuration",
            ));
        }
        let dims: StateDims = ckpt.meta(&format!("{prefix}.dims"))?;
        let mine = StateDims {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            spec: self.spec.clone(),
        };
        if dims != mine {
            return Err(invalid(
                "dims",
                "sizes or reward spec differ from this learner",
            ));
        }
        let actor = MlpWeights::from_checkpoint(&format!("{prefix}.actor"), ckpt)?;
        let critic = MlpWeights::from_checkpoint(&format!("{prefix}.critic"), ckpt)?;
        if actor.shape() != self.actor.net.shape() {
            return Err(invalid("actor", "shape differs from this learner"));
        }
        if critic.shape() != self.critics.net.shape() {
            return Err(invalid("critic", "shape differs from this learner"));
        }
        let target = match self.critics.target {
            Some(_) => {
                let t = MlpWeights::from_checkpoint(&format!("{prefix}.critic_target"), ckpt)?;
                if t.shape() != critic.shape() {
                    return Err(invalid("critic_target", "shape differs from the critic"));
                }
                Some(t)
            }
            None => None,
        };
        let actor_opt = Self::adam_from_checkpoint(
            &actor,
            &format!("{prefix}.actor"),
            self.cfg.lr_actor,
            ckpt,
        )?;
        let critic_opt = Self::adam_from_checkpoint(
            &critic,
            &format!("{prefix}.critic"),
            self.cfg.lr_critic,
            ckpt,
        )?;
        let la = &ckpt.tensor(&format!("{prefix}.log_alpha"), 4)?.data;
        if !all_finite(la) {
            return Err(invalid("log_alpha", "non-finite value"));
        }
        let t: i32 = ckpt.meta(&format!("{prefix}.log_alpha.adam_steps"))?;
        let mut alpha_opt = Adam::new(self.cfg.lr_alpha, 1);
        alpha_opt
            .set_state(t, vec![la[2]], vec![la[3]])
            .map_err(|e| invalid("log_alpha.adam_steps", &e.to_string()))?;
        let rng: SeededRng = ckpt.meta(&format!("{prefix}.rng"))?;
        let obs_moments = match &self.obs_moments {
            Some(_) => {
                let m: RunningMoments = ckpt.meta(&format!("{prefix}.obs_moments"))?;
                if m.dim() != self.obs_dim || !m.is_finite() {
                    return Err(invalid(
                        "obs_moments",
                        "wrong length or non-finite statistics",
                    ));
                }
                Some(m)
            }
            None => None,
        };
        let return_scaler = match &self.return_scaler {
            Some(_) => {
                let r: ReturnScaler = ckpt.meta(&format!("{prefix}.return_scaler"))?;
                if !r.is_finite() {
                    return Err(invalid("return_scaler", "non-finite statistics"));
                }
                Some(r)
            }
            None => None,
        };
        // Everything read and checked: now change the learner.
        self.obs_moments = obs_moments;
        self.sync_normalizer();
        self.return_scaler = return_scaler;
        self.actor.net = Arc::new(actor);
        self.critics.net = critic;
        self.critics.target = target;
        self.actor_opt = actor_opt;
        self.critic_opt = critic_opt;
        self.alpha_opt = alpha_opt;
        self.log_alpha = la[0];
        self.alpha = la[1];
        self.rng = rng;
        Ok(())
    }
}
