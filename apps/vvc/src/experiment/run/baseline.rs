//! The executors that do not learn: a model-based method's steps from its cached action
//! table, and the droop base played through the environment.

use super::*;

/// The steps of a model-based method, read from its action table, and the table's own
/// rate (OPF solve plus AC evaluation per step), which a cached table does not show in
/// the run's wall time.
pub(super) fn model_based_rows(
    resolved: &ResolvedRun,
    ctx: &RunContext<'_>,
) -> Result<(Vec<StepRow>, Rates), RunError> {
    let cfg = &resolved.cfg;
    let started = Instant::now();
    let table = action_table(resolved, ctx)?;
    (ctx.progress)(Steps::Done {
        kind: StepKind::Plain,
        n: table.rows.len() as u64,
        seconds: started.elapsed().as_secs_f64(),
    });
    let rate = (table.compute_s > 0.0).then(|| table.rows.len() as f64 / table.compute_s);
    let rows = table
        .rows
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let reward = reward_total(r.loss_kw, r.violation, cfg.opf.c_v);
            StepRow::deterministic(k, r.loss_kw, r.violation, reward)
        })
        .collect();
    Ok((
        rows,
        Rates {
            per_phase: (rate, None),
            resumed_at: None,
            earlier_wall_s: Some(0.0),
        },
    ))
}

/// The steps of the droop base alone: a closed loop (each step's action depends on the
/// voltages the previous one left), so it is played through the environment; the
/// deterministic action is both the training and the test action.
pub(super) fn droop_rows(
    resolved: &ResolvedRun,
    ctx: &RunContext<'_>,
) -> Result<(Vec<StepRow>, Rates), RunError> {
    let cfg = &resolved.cfg;
    let setup_err = |message: String| RunError::Setup {
        run: resolved.name.clone(),
        message,
    };
    let mut env = new_env(resolved).map_err(setup_err)?;
    let mut base = droop_base(resolved).map_err(setup_err)?;
    let started = Instant::now();
    let steps = cfg.train.total_steps as usize;
    let mut rows = Vec::with_capacity(steps);
    let mut obs = env
        .reset(Some(cfg.seed))
        .map_err(|e| setup_err(e.to_string()))?;
    let mut action = vec![0.0f32; env.action_space().dim()];
    let mut day_started = started;
    for k in 0..steps {
        base.base_action(&rdrl::BaseInput::from_env(&env, &obs), &mut action)
            .map_err(|e| setup_err(e.to_string()))?;
        env.action_bounds()
            .clip(&mut action)
            .map_err(|e| setup_err(e.to_string()))?;
        let st = env.step(&action).map_err(|e| setup_err(e.to_string()))?;
        // Every step of the environment evaluates its action; one that does not is a
        // broken environment, reported as the run's failure, not a panic.
        let ev = env.last_evaluation().ok_or_else(|| {
            setup_err(format!(
                "step {}: the environment stepped without an evaluation of its action",
                k + 1
            ))
        })?;
        let reward = reward_total(ev.loss_kw, ev.violation, cfg.opf.c_v);
        rows.push(StepRow::deterministic(k, ev.loss_kw, ev.violation, reward));
        obs = st.obs;
        if (k + 1) % STEPS_PER_DAY == 0 {
            let now = Instant::now();
            (ctx.progress)(Steps::Done {
                kind: StepKind::Plain,
                n: STEPS_PER_DAY as u64,
                seconds: (now - day_started).as_secs_f64(),
            });
            day_started = now;
        }
    }
    let rate = steps as f64 / started.elapsed().as_secs_f64().max(1e-9);
    Ok((
        rows,
        Rates {
            per_phase: (Some(rate), None),
            resumed_at: None,
            earlier_wall_s: Some(0.0),
        },
    ))
}

/// The environment of a run.
pub(super) fn new_env(resolved: &ResolvedRun) -> Result<VvcEnv, String> {
    let cfg = &resolved.cfg;
    VvcEnv::new(
        &resolved.net,
        &resolved.devices,
        &cfg.opf,
        Arc::clone(&resolved.profile),
        &cfg.env,
        cfg.seed,
    )
    .map_err(|e| e.to_string())
}

/// The droop base of a run (its resolved curve).
pub(super) fn droop_base(resolved: &ResolvedRun) -> Result<DroopBase, String> {
    let curve = resolved.cfg.droop.unwrap_or_default();
    DroopBase::new(curve, resolved.net.n_bus(), &resolved.devices)
}
