//! The executor of the learning methods (DRL, RDRL, BRDRL): a residual stage trained
//! with a fresh two-critic SAC, checkpointed at day boundaries, resumed from a
//! checkpoint, within the machine's memory.

use super::*;
use rdrl::residual::BaseView;

/// The base a residual stage learns on: AMBO (the paper's) or the droop.
pub(super) enum LearningBase {
    Ambo(Box<ModelBase>),
    Droop(DroopBase),
}

/// The failure of a [`LearningBase`].
#[derive(Debug, thiserror::Error)]
pub(super) enum LearningBaseError {
    #[error(transparent)]
    Ambo(#[from] crate::environment::ModelBaseError),
    #[error(transparent)]
    Droop(#[from] rdrl::BaseDimError),
}

impl BasePolicy for LearningBase {
    type Error = LearningBaseError;

    fn action_dim(&self) -> usize {
        match self {
            LearningBase::Ambo(b) => b.action_dim(),
            LearningBase::Droop(b) => b.action_dim(),
        }
    }

    fn base_action(
        &mut self,
        input: &rdrl::BaseInput<'_>,
        out: &mut [f32],
    ) -> Result<(), Self::Error> {
        match self {
            LearningBase::Ambo(b) => Ok(b.base_action(input, out)?),
            LearningBase::Droop(b) => Ok(b.base_action(input, out)?),
        }
    }
}

/// Checkpoint metadata: wall seconds spent on the run up to the checkpoint, over every
/// process that ran it.
pub(super) const WALL_META: &str = "run.wall_s";

/// Collects the trainer's per-step records as [`StepRow`]s and times the steps before and
/// after learning starts.
pub(super) struct Recorder {
    rows: Vec<StepRow>,
    started: Instant,
    /// Rows already present when this process started (a resumed run).
    resumed_rows: usize,
    /// Wall seconds spent on the run before this process (see [`Rates`]).
    earlier_wall_s: Option<f64>,
    /// Time and row count when the first update was recorded by this process.
    learning_from: Option<(Instant, usize)>,
}

impl Recorder {
    /// `(steps/s before learning, steps/s while learning)` of this process's steps.
    fn rates(&self) -> (Option<f64>, Option<f64>) {
        let now = Instant::now();
        let rate = |n: usize, from: Instant, to: Instant| {
            let s = to.duration_since(from).as_secs_f64();
            (n > 0 && s > 0.0).then(|| n as f64 / s)
        };
        let done = self.rows.len();
        match self.learning_from {
            Some((t, k)) => (
                rate(k - self.resumed_rows, self.started, t),
                rate(done - k, t, now),
            ),
            None => (rate(done - self.resumed_rows, self.started, now), None),
        }
    }

    fn record(&mut self, rec: &StepRecord) {
        let test = rec.test_reward.as_deref().unwrap_or(&rec.train_reward);
        let (cl, stats) = match &rec.update {
            Some(u) => (u.critic_loss.as_slice(), Some(u)),
            None => (&[][..], None),
        };
        self.rows.push(StepRow {
            step: rec.step,
            day: (rec.step as usize - 1) / STEPS_PER_DAY,
            train_loss_kw: -rec.train_reward[0] * 1e3,
            train_violation: -rec.train_reward[1],
            train_reward: rec.train_total,
            test_loss_kw: -test[0] * 1e3,
            test_violation: -test[1],
            test_reward: rec.test_total.unwrap_or(rec.train_total),
            critic_loss_p: cl.first().copied(),
            critic_loss_v: cl.get(1).copied(),
            alpha: stats.and_then(|u| u.alpha),
            entropy: stats.and_then(|u| u.entropy),
            q_mean_p: stats.and_then(|u| u.q_mean.first().copied()),
            q_mean_v: stats.and_then(|u| u.q_mean.get(1).copied()),
            q_abs_max_p: stats.and_then(|u| u.q_abs_max.first().copied()),
            q_abs_max_v: stats.and_then(|u| u.q_abs_max.get(1).copied()),
            critic_grad_norm: stats.and_then(|u| u.critic_grad_norm),
            actor_grad_norm: stats.and_then(|u| u.actor_grad_norm),
        });
        if rec.update.is_some() && self.learning_from.is_none() {
            self.learning_from = Some((Instant::now(), self.rows.len() - 1));
        }
    }
}

pub(super) fn learning_rows(
    resolved: &ResolvedRun,
    ctx: &RunContext<'_>,
    dir: &Path,
    resume: Option<Resume>,
) -> Result<(Vec<StepRow>, Rates), RunError> {
    let cfg = &resolved.cfg;
    let name = resolved.name.clone();
    let setup_err = |message: String| RunError::Setup {
        run: name.clone(),
        message,
    };
    let mut env = new_env(resolved).map_err(setup_err)?;
    let space = env.action_space().clone();
    let mut recorder = Recorder {
        rows: Vec::with_capacity(cfg.train.total_steps as usize),
        started: Instant::now(),
        resumed_rows: 0,
        earlier_wall_s: Some(0.0),
        learning_from: None,
    };
    let residual_base = |kind: BaseKind| -> Result<LearningBase, RunError> {
        Ok(match kind {
            BaseKind::Ambo => {
                let table = action_table(resolved, ctx)?;
                let policy = ModelBasedPolicy::ambo(&resolved.net, &resolved.devices, &cfg.opf)
                    .map_err(|e| setup_err(e.to_string()))?;
                LearningBase::Ambo(Box::new(ModelBase::new(policy, Some(table))))
            }
            BaseKind::Droop => LearningBase::Droop(droop_base(resolved).map_err(setup_err)?),
        })
    };
    // The paper's runs show the networks the base action in Mvar (`BaseView::Raw`, the
    // view of every stage stored before the view existed): Volt-Var's actions are of order
    // one, and the committed results and run keys stay what they are.
    let lambda = |l: f64| {
        ResidualMap::new(space.clone(), l as f32)
            .map(|m| m.with_base_view(BaseView::Raw))
            .map_err(|e| setup_err(e.to_string()))
    };
    let stage = StageRun {
        resolved,
        ctx,
        dir,
        resume,
    };
    match cfg.method {
        Method::Drl => {
            let mut base = ConstantBase::center(&space);
            stage.train(&mut env, &mut base, lambda(1.0)?, &mut recorder)?;
        }
        Method::Rdrl { lambda: l, base } => {
            let mut base = residual_base(base)?;
            let map = lambda(l)?;
            let actor = stage.train(&mut env, &mut base, map.clone(), &mut recorder)?;
            let trained = Residual::new(base, actor, map).map_err(|e| setup_err(e.to_string()))?;
            trained
                .save(dir.join(STAGE_FILE))
                .map_err(|e| setup_err(e.to_string()))?;
        }
        Method::Brdrl { lambda2, base, .. } => {
            let first = resolved
                .first_stage
                .as_ref()
                .ok_or_else(|| setup_err("a boost without a first stage".into()))?;
            let path = ctx.out_dir.join(&first.name).join(STAGE_FILE);
            let mut base: Residual<LearningBase, GaussianActor> =
                Residual::load(residual_base(base)?, &path)
                    .map_err(|e| setup_err(format!("{}: {e}", path.display())))?;
            if base.map().space() != &space {
                return Err(setup_err(format!(
                    "{}: the stored stage's action box {:?}..{:?} is not this environment's {:?}..{:?}",
                    path.display(),
                    base.map().space().lo(),
                    base.map().space().hi(),
                    space.lo(),
                    space.hi()
                )));
            }
            stage.train(&mut env, &mut base, lambda(lambda2)?, &mut recorder)?;
        }
        Method::Mbo | Method::Ambo | Method::Droop => {
            return Err(setup_err(format!("{} does not learn", cfg.method)))
        }
    }
    let rates = Rates {
        per_phase: recorder.rates(),
        resumed_at: (recorder.resumed_rows > 0).then_some(recorder.resumed_rows as u64),
        earlier_wall_s: recorder.earlier_wall_s,
    };
    Ok((recorder.rows, rates))
}

/// One residual stage trained with a fresh two-critic SAC, checkpointed at day
/// boundaries and resumed from `resume`.
pub(super) struct StageRun<'a> {
    resolved: &'a ResolvedRun,
    ctx: &'a RunContext<'a>,
    dir: &'a Path,
    resume: Option<Resume>,
}

impl StageRun<'_> {
    /// Trains the stage and returns its actor.
    fn train<B: BasePolicy>(
        self,
        env: &mut VvcEnv,
        base: &mut B,
        map: ResidualMap,
        recorder: &mut Recorder,
    ) -> Result<GaussianActor, RunError> {
        let cfg = &self.resolved.cfg;
        let name = self.resolved.name.clone();
        let train_err = |source: TrainError| RunError::Train {
            run: name.clone(),
            source,
        };
        let ckpt_err = |e: rdrl::CheckpointError| RunError::Setup {
            run: name.clone(),
            message: format!("{}: {e}", self.dir.join(store::PARTIAL_FILE).display()),
        };
        let spec = env.reward_spec().clone();
        let mut learner = Sac::new(
            cfg.sac.clone(),
            env.observation_dim(),
            env.action_space().dim(),
            spec,
        )
        .map_err(|e| RunError::Setup {
            run: name.clone(),
            message: format!("cannot build the learner: {e}"),
        })?;
        check_buffer_fits(
            cfg.train.buffer_capacity,
            env.observation_dim(),
            env.action_space().dim(),
            env.reward_spec().len(),
            machine_memory_bytes(),
        )
        .map_err(|message| RunError::Config {
            run: name.clone(),
            message,
        })?;
        // γ = 0 on a 300-day episode is the paper's choice: an action does not change the
        // next scenario, so one-step critics are what the method asks for.
        let mut trainer = Trainer::new(env, base, &mut learner, &map, &cfg.train)
            .map_err(train_err)?
            .allow_myopic();
        if let Some(resume) = self.resume {
            trainer.load_state(&resume.ckpt).map_err(ckpt_err)?;
            recorder.rows = resume.rows;
            if recorder.rows.len() as u64 != trainer.steps_done() {
                return Err(ckpt_err(rdrl::CheckpointError::Invalid {
                    name: "run.rows".into(),
                    reason: format!(
                        "{} rows for step {}",
                        recorder.rows.len(),
                        trainer.steps_done()
                    ),
                }));
            }
            recorder.resumed_rows = recorder.rows.len();
            recorder.earlier_wall_s = resume.earlier_wall_s;
            (self.ctx.progress)(Steps::Earlier(StepCount::first(
                trainer.steps_done(),
                cfg.updates_after(),
            )));
        }
        let mut last_checkpoint = Instant::now();
        while !trainer.is_finished() {
            let step_started = Instant::now();
            let rec = trainer.step().map_err(train_err)?;
            let seconds = step_started.elapsed().as_secs_f64();
            recorder.record(&rec);
            (self.ctx.progress)(Steps::Done {
                kind: if rec.update.is_some() {
                    StepKind::Learning
                } else {
                    StepKind::Plain
                },
                n: 1,
                seconds,
            });
            let day_end = rec.step % STEPS_PER_DAY as u64 == 0;
            if day_end
                && !trainer.is_finished()
                && last_checkpoint.elapsed().as_secs_f64() >= self.ctx.checkpoint_every_s
            {
                let mut ckpt = Checkpoint::default();
                trainer.save_state(&mut ckpt).map_err(ckpt_err)?;
                ckpt.set_meta("run.key", &self.resolved.provenance.run_key)
                    .map_err(ckpt_err)?;
                if let Some(earlier) = recorder.earlier_wall_s {
                    let wall = earlier + recorder.started.elapsed().as_secs_f64();
                    ckpt.set_meta(WALL_META, &wall).map_err(ckpt_err)?;
                }
                // The rows go beside the checkpoint, not into its metadata (whose header
                // safetensors limits): both are hashed in the store's checkpoint record.
                let rows_path = self.dir.join("checkpoint.rows");
                let rows = csv_bytes(&rows_path, &recorder.rows)?;
                let state = ckpt.to_bytes().map_err(ckpt_err)?;
                store::write_partial(
                    self.dir,
                    self.resolved.key(),
                    &code_identity(),
                    trainer.steps_done(),
                    &state,
                    &rows,
                )?;
                last_checkpoint = Instant::now();
            }
        }
        drop(trainer);
        Ok(learner.actor().clone())
    }
}

/// Bytes the replay buffer of `capacity` transitions takes at most: `f32` observations
/// and next observations, base actions, next base actions and stored actions, reward
/// components and a termination flag per transition.
pub fn buffer_bytes(capacity: usize, obs_dim: usize, act_dim: usize, rewards: usize) -> u128 {
    4 * capacity as u128 * (2 * obs_dim + 3 * act_dim + rewards + 1) as u128
}

/// This machine's physical memory (`MemTotal` of `/proc/meminfo`), bytes; `None` where
/// it cannot be read.
pub fn machine_memory_bytes() -> Option<u128> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses a replay buffer larger than the machine's memory (`rdrl` accepts up to 10⁸
/// transitions, which would abort on a failed allocation instead of an error).
pub fn check_buffer_fits(
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    rewards: usize,
    memory: Option<u128>,
) -> Result<(), String> {
    let need = buffer_bytes(capacity, obs_dim, act_dim, rewards);
    match memory {
        Some(have) if need > have => Err(format!(
            "train.buffer_capacity = {capacity} needs {:.1} GB for the replay buffer ({obs_dim} observations, {act_dim} actions a transition), more than this machine's {:.1} GB of memory",
            need as f64 / 1e9,
            have as f64 / 1e9
        )),
        _ => Ok(()),
    }
}
