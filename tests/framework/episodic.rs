//! rdrl for episodic tasks and outside users: the pendulum's dynamics, the γ = 0 guard,
//! callbacks, continued training, episode records, evaluation, policy handles, base
//! context and per-state bounds, validated deserialisation and typed errors.

use std::ops::ControlFlow;

use rdrl::toy::{Pendulum, QuadraticBandit, ToyError};
use rdrl::{
    evaluate_policy, BaseInput, BasePolicy, BoxSpace, ConfigError, ConstantBase, Environment,
    EpisodeStatus, EvalConfig, FnBase, LearnError, Learner, MemoryMetrics, NullMetrics,
    ResidualActor, ResidualMap, RewardSpec, Sac, SacConfig, Step, TrainConfig, TrainError, Trainer,
};

/// A small SAC with the standard (γ = 0.99) settings.
fn small(seed: u64) -> SacConfig {
    SacConfig {
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        seed,
        ..SacConfig::default()
    }
}

fn short(total_steps: u64) -> TrainConfig {
    TrainConfig {
        total_steps,
        learning_starts: 50,
        batch_size: 32,
        ..TrainConfig::default()
    }
}

#[test]
fn the_pendulum_follows_gymnasiums_documented_dynamics() {
    let mut env = Pendulum::new();
    env.reset(Some(1)).unwrap();
    let (th, thdot, u) = (1.0f64, 0.5f64, 1.5f32);
    env.set_state(th, thdot);
    let st = env.step(&[u]).unwrap();
    let u = f64::from(u);
    let thdot_new = thdot + (3.0 * 10.0 / 2.0 * th.sin() + 3.0 * u) * 0.05;
    let th_new = th + thdot_new * 0.05;
    let cost = th * th + 0.1 * thdot * thdot + 0.001 * u * u;
    assert!(
        (st.reward[0] + cost).abs() < 1e-12,
        "{} vs {}",
        st.reward[0],
        -cost
    );
    let (a, b) = env.state();
    assert!((a - th_new).abs() < 1e-12 && (b - thdot_new).abs() < 1e-12);
    let want = [th_new.cos(), th_new.sin(), thdot_new];
    for (o, w) in st.obs.iter().zip(want) {
        assert!((f64::from(*o) - w).abs() < 1e-6);
    }
    // Torque is clipped to ±2 before the cost; speed to ±8; angles wrap to [−π, π).
    env.set_state(2.0 + 2.0 * std::f64::consts::PI, 7.9);
    let clipped = env.step(&[5.0]).unwrap();
    assert!((clipped.reward[0] + (2.0 * 2.0 + 0.1 * 7.9 * 7.9 + 0.001 * 4.0)).abs() < 1e-9);
    assert_eq!(env.state().1, 8.0);
    assert!(
        (Pendulum::normalize_angle(1.5 * std::f64::consts::PI) + 0.5 * std::f64::consts::PI).abs()
            < 1e-12
    );
    // Never terminal; truncated at step 200.
    env.reset(None).unwrap();
    for t in 1..=200 {
        let s = env.step(&[0.0]).unwrap();
        let want = if t < 200 {
            EpisodeStatus::Running
        } else {
            EpisodeStatus::Truncated
        };
        assert_eq!(s.status, want, "step {t}");
    }
    assert!(matches!(
        env.step(&[0.0, 1.0]),
        Err(ToyError::Action {
            expected: 1,
            got: 2
        })
    ));
}

#[test]
fn gamma_zero_on_continuing_episodes_is_refused_unless_asked_for() {
    let myopic = SacConfig {
        gamma: 0.0,
        ..small(0)
    };
    let mut env = Pendulum::new();
    let space = env.action_space().clone();
    let map = ResidualMap::full(space.clone());
    let mut base = ConstantBase::center(&space);
    let mut sac = Sac::for_env(&env, myopic.clone()).unwrap();
    let mut t = Trainer::new(&mut env, &mut base, &mut sac, &map, &short(10)).unwrap();
    let err = t.step().unwrap_err();
    assert!(matches!(err, TrainError::Myopic { step: 1 }), "{err}");
    assert!(err.to_string().contains("allow_myopic"), "{err}");
    // Said explicitly: accepted.
    let mut sac = Sac::for_env(&env, myopic.clone()).unwrap();
    let mut t = Trainer::new(&mut env, &mut base, &mut sac, &map, &short(10))
        .unwrap()
        .allow_myopic();
    assert_eq!(t.run(&mut NullMetrics).unwrap().steps, 10);
    // A one-step task (every step Terminated) needs no permission.
    let mut bandit = QuadraticBandit::standard();
    let mut sac = Sac::for_env(&bandit, myopic).unwrap();
    let bspace = bandit.action_space().clone();
    let (bmap, mut bbase) = (
        ResidualMap::full(bspace.clone()),
        ConstantBase::center(&bspace),
    );
    let mut t = Trainer::new(&mut bandit, &mut bbase, &mut sac, &bmap, &short(10)).unwrap();
    assert_eq!(t.run(&mut NullMetrics).unwrap().steps, 10);
}

/// Records of a run, minus nothing: every step's rewards, update statistics and episode.
fn run_records(steps_first: u64, steps_total: u64) -> (MemoryMetrics, Vec<f32>) {
    let mut env = Pendulum::new();
    let space = env.action_space().clone();
    let map = ResidualMap::full(space.clone());
    let mut base = ConstantBase::center(&space);
    let mut sac = Sac::for_env(&env, small(3)).unwrap();
    let mut metrics = MemoryMetrics::default();
    {
        let mut t = Trainer::new(&mut env, &mut base, &mut sac, &map, &short(steps_first)).unwrap();
        t.run(&mut metrics).unwrap();
        t.set_total_steps(steps_total);
        t.run(&mut metrics).unwrap();
        assert_eq!(t.steps_done(), steps_total);
    }
    (metrics, sac.actor().weights().params().to_vec())
}

#[test]
fn continuing_training_is_one_long_run() {
    let (straight, w_straight) = run_records(260, 260);
    let (continued, w_continued) = run_records(120, 260);
    assert_eq!(straight.records, continued.records);
    assert_eq!(straight.episodes, continued.episodes);
    assert_eq!(w_straight, w_continued);
    assert!(straight.records.last().unwrap().update.is_some());
}

#[test]
fn callbacks_see_every_step_and_episode_and_stop_early() {
    let mut env = Pendulum::new();
    let space = env.action_space().clone();
    let map = ResidualMap::full(space.clone());
    let mut base = ConstantBase::center(&space);
    let mut sac = Sac::for_env(&env, small(1)).unwrap();
    let mut metrics = MemoryMetrics::default();
    let mut t = Trainer::new(&mut env, &mut base, &mut sac, &map, &short(1000)).unwrap();
    let (mut steps, mut ends) = (0u64, Vec::new());
    let summary = t
        .run_with(&mut metrics, |tr, rec| {
            steps += 1;
            assert_eq!(tr.steps_done(), rec.step);
            if let Some(ep) = &rec.episode_end {
                ends.push(ep.end_step);
            }
            Ok(if rec.step == 450 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            })
        })
        .unwrap();
    assert_eq!((steps, summary.steps, summary.episodes), (450, 450, 2));
    assert_eq!(ends, vec![200, 400]);
    // Each episode record is the sum of its steps' rewards.
    assert_eq!(metrics.episodes.len(), 2);
    for ep in &metrics.episodes {
        let steps: Vec<_> = metrics
            .records
            .iter()
            .filter(|r| r.episode == ep.episode)
            .collect();
        let total: f64 = steps.iter().map(|r| r.train_total).sum();
        assert_eq!((ep.length, ep.terminated), (200, false));
        assert_eq!(steps.len(), 200);
        assert!((ep.total - total).abs() < 1e-9 * total.abs().max(1.0));
        assert_eq!(ep.returns.len(), 1);
    }
    // A callback error ends the run with the step; the trainer can go on.
    let err = t
        .run_with(&mut NullMetrics, |_, rec| {
            if rec.step == 460 {
                Err("disk full".into())
            } else {
                Ok(ControlFlow::Continue(()))
            }
        })
        .unwrap_err();
    assert!(
        matches!(err, TrainError::Callback { step: 460, .. }),
        "{err}"
    );
    assert_eq!(t.steps_done(), 460);
}

#[test]
fn evaluation_reports_every_episode_on_its_own_environment() {
    let mut env = Pendulum::new();
    let pd =
        |s: &[f32], u: &mut [f32]| u[0] = (-10.0 * s[1].atan2(s[0]) - 2.0 * s[2]).clamp(-2.0, 2.0);
    let cfg = EvalConfig::new(6, 200, 9);
    let r = evaluate_policy(&mut env, &mut FnBase::new(1, pd), &cfg).unwrap();
    assert_eq!((r.episodes(), r.lengths.clone()), (6, vec![200; 6]));
    let mean = r.returns.iter().sum::<f64>() / 6.0;
    let var = r.returns.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 6.0;
    assert!((r.mean_total - mean).abs() < 1e-9 && (r.std_total - var.sqrt()).abs() < 1e-9);
    assert_eq!(
        r.component_returns.iter().map(|c| c[0]).collect::<Vec<_>>(),
        r.returns
    );
    assert!(r
        .returns
        .iter()
        .all(|&x| (-16.3 * 200.0..=0.0).contains(&x)));
    // Seeded: the same episodes again. Unseeded: the environment's own stream, which for
    // a fresh pendulum is seed 0's.
    assert_eq!(
        evaluate_policy(&mut env, &mut FnBase::new(1, pd), &cfg).unwrap(),
        r
    );
    let fresh = evaluate_policy(
        &mut Pendulum::new(),
        &mut FnBase::new(1, pd),
        &EvalConfig {
            seed: None,
            ..cfg.clone()
        },
    )
    .unwrap();
    let zero = evaluate_policy(
        &mut env,
        &mut FnBase::new(1, pd),
        &EvalConfig::new(6, 200, 0),
    )
    .unwrap();
    assert_eq!(fresh, zero);
    assert_ne!(fresh.returns, r.returns);
    assert!(matches!(
        evaluate_policy(&mut env, &mut ConstantBase::new(vec![0.0; 2]), &cfg),
        Err(rdrl::EvalError::Dimension {
            expected: 1,
            got: 2
        })
    ));
}

#[test]
fn policy_handles_from_a_learner() {
    let env = Pendulum::new();
    let space = env.action_space().clone();
    let sac = Sac::for_env(
        &env,
        SacConfig {
            actor_last_layer_init: 0.5,
            ..small(7)
        },
    )
    .unwrap();
    assert_eq!((sac.actor().input_dim(), sac.actor().action_dim()), (4, 1));
    let mut plain = sac.plain_policy(&space).unwrap();
    let obs = [0.6f32, 0.8, -0.3];
    let input = BaseInput::new(&obs, &space);
    let mut a = [0.0f32];
    plain.base_action(&input, &mut a).unwrap();
    // By hand: a = centre + half width · tanh(μ(s, centre)).
    let mut u = [0.0f32];
    sac.actor().mode(&[0.6, 0.8, -0.3, 0.0], &mut u).unwrap();
    assert!(
        (a[0] - 2.0 * u[0]).abs() < 1e-6,
        "{} vs {}",
        a[0],
        2.0 * u[0]
    );
    // Stochastic: reproducible per seed, different from the mode, inside the bounds.
    let draw = |seed| {
        let mut s = sac.plain_policy(&space).unwrap().into_stochastic(seed);
        (0..20)
            .map(|_| {
                let mut x = [0.0f32];
                s.base_action(&input, &mut x).unwrap();
                x[0]
            })
            .collect::<Vec<_>>()
    };
    let (d1, d2, d3) = (draw(1), draw(1), draw(2));
    assert_eq!(d1, d2);
    assert_ne!(d1, d3);
    assert!(d1
        .iter()
        .all(|x| (-2.0..=2.0).contains(x) && (x - a[0]).abs() > 0.0));
    // A residual stage on a controller.
    let map = ResidualMap::new(space.clone(), 0.25).unwrap();
    // The actor sees the base action 1.0 as its place in the box [−2, 2]: 0.5.
    let mut x = vec![0.6, 0.8, -0.3];
    map.view_base_into(&[1.0], &mut x);
    assert_eq!(x[3], 0.5);
    let mut stage = sac
        .policy(FnBase::new(1, |_: &[f32], u: &mut [f32]| u[0] = 1.0), map)
        .unwrap();
    stage.base_action(&input, &mut a).unwrap();
    let mut u = [0.0f32];
    sac.actor().mode(&x, &mut u).unwrap();
    assert!((a[0] - (1.0 + 0.5 * u[0])).abs() < 1e-6);
}

#[test]
fn typed_errors_and_validated_deserialisation() {
    let err = Sac::for_env(
        &Pendulum::new(),
        SacConfig {
            gamma: 1.0,
            ..small(0)
        },
    )
    .unwrap_err();
    assert!(
        matches!(&err, LearnError::Config(ConfigError { field: "gamma", .. })),
        "{err}"
    );
    assert!(serde_json::from_str::<BoxSpace>(r#"{"lo":[0.0],"hi":[0.0]}"#).is_err());
    assert!(serde_json::from_str::<BoxSpace>(r#"{"lo":[],"hi":[]}"#).is_err());
    let dup = r#"{"components":[{"name":"a","weight":1.0},{"name":"a","weight":2.0}]}"#;
    assert!(serde_json::from_str::<RewardSpec>(dup).is_err());
    let neg = r#"{"components":[{"name":"a","weight":-1.0}]}"#;
    assert!(serde_json::from_str::<RewardSpec>(neg).is_err());
    let map = ResidualMap::new(BoxSpace::symmetric(2, 3.0).unwrap(), 0.5).unwrap();
    let text = serde_json::to_string(&map).unwrap();
    assert_eq!(serde_json::from_str::<ResidualMap>(&text).unwrap(), map);
    let bad = text.replace("0.5", "2.0");
    let e = serde_json::from_str::<ResidualMap>(&bad).unwrap_err();
    assert!(e.to_string().contains("lambda"), "{e}");
}

/// A tank: level `x ∈ [0, 1]`, inflow `a ∈ [−1, 1]`, `x' = x + a/2`, reward `−(x' − g)²`
/// with the goal `g` a *forecast* published as context (not in the observation), and per
/// state bounds that keep `x'` inside `[0, 1]`. Steps outside the bounds are errors.
struct Tank {
    space: BoxSpace,
    bounds: BoxSpace,
    spec: RewardSpec,
    x: f32,
    goal: Forecast,
    t: usize,
    loose: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Forecast(f32);

#[derive(Debug, thiserror::Error)]
#[error("action {0} outside the step's bounds")]
struct Overflow(f32);

impl Tank {
    fn new(loose: bool) -> Self {
        let mut t = Self {
            space: BoxSpace::symmetric(1, 1.0).unwrap(),
            bounds: BoxSpace::symmetric(1, 1.0).unwrap(),
            spec: RewardSpec::single(),
            x: 0.5,
            goal: Forecast(0.5),
            t: 0,
            loose,
        };
        t.publish();
        t
    }
    fn publish(&mut self) {
        self.goal = Forecast(0.5 + 0.4 * (self.t as f32 * 0.3).sin());
        let (lo, hi) = ((-2.0 * self.x).max(-1.0), (2.0 * (1.0 - self.x)).min(1.0));
        let hi = if self.loose { 1.5 } else { hi };
        self.bounds = BoxSpace::new(vec![lo], vec![hi.max(lo + 1e-3)]).unwrap();
    }
}

impl Environment for Tank {
    type Error = Overflow;
    fn observation_dim(&self) -> usize {
        1
    }
    fn action_space(&self) -> &BoxSpace {
        &self.space
    }
    fn action_bounds(&self) -> &BoxSpace {
        &self.bounds
    }
    fn context(&self) -> &dyn std::any::Any {
        &self.goal
    }
    fn reward_spec(&self) -> &RewardSpec {
        &self.spec
    }
    fn reset(&mut self, _: Option<u64>) -> Result<Vec<f32>, Overflow> {
        (self.x, self.t) = (0.5, 0);
        self.publish();
        Ok(vec![self.x])
    }
    fn step(&mut self, a: &[f32]) -> Result<Step, Overflow> {
        if !self.bounds.contains(a) {
            return Err(Overflow(a[0]));
        }
        self.x = (self.x + 0.5 * a[0]).clamp(0.0, 1.0);
        let r = -(self.x - self.goal.0).powi(2);
        self.t += 1;
        self.publish();
        let status = if self.t == 50 {
            EpisodeStatus::Truncated
        } else {
            EpisodeStatus::Running
        };
        Ok(Step {
            obs: vec![self.x],
            reward: vec![f64::from(r)],
            status,
        })
    }
}

/// The base that heads for the forecast goal, which it reads from the context.
struct Planner;

impl BasePolicy for Planner {
    type Error = rdrl::ContextError;
    fn action_dim(&self) -> usize {
        1
    }
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
        let goal: &Forecast = input.context()?;
        out[0] = 2.0 * (goal.0 - input.obs[0]);
        Ok(())
    }
}

#[test]
fn bases_read_the_context_and_actions_respect_per_state_bounds() {
    let mut env = Tank::new(false);
    let space = env.action_space().clone();
    let map = ResidualMap::new(space.clone(), 1.0).unwrap();
    let mut sac = Sac::for_env(
        &env,
        SacConfig {
            actor_last_layer_init: 1.0,
            ..small(2)
        },
    )
    .unwrap();
    // An untrained, wide residual pushes far outside the bounds; every executed action
    // must be clipped to them (Tank refuses any other), for 300 steps of training.
    let mut base = Planner;
    let mut t = Trainer::new(&mut env, &mut base, &mut sac, &map, &short(300)).unwrap();
    assert_eq!(t.run(&mut NullMetrics).unwrap().steps, 300);
    // The planner alone, from its context, tracks the forecast better than doing nothing.
    let cfg = EvalConfig::new(2, 50, 0);
    let planned = evaluate_policy(&mut Tank::new(false), &mut Planner, &cfg).unwrap();
    let idle = evaluate_policy(
        &mut Tank::new(false),
        &mut ConstantBase::new(vec![0.0]),
        &cfg,
    )
    .unwrap();
    assert!(
        planned.mean_total > idle.mean_total,
        "{} vs {}",
        planned.mean_total,
        idle.mean_total
    );
    // Without the context the planner says which type it needed.
    let err = Planner
        .base_action(&BaseInput::new(&[0.5], &space), &mut [0.0])
        .unwrap_err();
    assert!(err.to_string().contains("Forecast"), "{err}");
    // A map on another box than the action space is refused before anything runs.
    let mut sac = Sac::for_env(&env, small(2)).unwrap();
    let narrow = ResidualMap::new(BoxSpace::symmetric(1, 0.5).unwrap(), 1.0).unwrap();
    let err = Trainer::new(&mut env, &mut Planner, &mut sac, &narrow, &short(5))
        .err()
        .unwrap();
    assert!(matches!(err, TrainError::MapSpace), "{err}");
    // Bounds that leave the action space are refused.
    let mut loose = Tank::new(true);
    let mut sac = Sac::for_env(&loose, small(2)).unwrap();
    let err = Trainer::new(&mut loose, &mut Planner, &mut sac, &map, &short(5))
        .err()
        .unwrap();
    assert!(matches!(err, TrainError::Bounds { step: 0 }), "{err}");
}
