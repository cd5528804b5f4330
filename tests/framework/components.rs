//! Component tests: clipping, buffer contents, save/load, determinism, non-finite input.

use super::common::{short_train, small_sac};
use rdrl::toy::QuadraticBandit;
use rdrl::{
    BasePolicy, BoundsFit, BoxSpace, ConstantBase, CriticSet, CsvMetrics, Environment, EpisodeStatus, Learner,
    MemoryMetrics, ReplayBuffer, Residual, ResidualActor, ResidualError, ResidualMap, RewardSpec,
    Sac, Step, TrainError, Transition,
};

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rdrl-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn residual_map_scales_and_clips() {
    let space = BoxSpace::new(vec![-1.0, 0.0], vec![1.0, 4.0]).unwrap();
    let map = ResidualMap::new(space.clone(), 0.5).unwrap();
    assert_eq!(map.delta(), &[0.5, 1.0]); // δ = λ (hi − lo) / 2
    let mut out = [0.0f32; 2];
    map.apply(&[0.2, 2.0], &[0.5, -1.0], &mut out).unwrap();
    assert_eq!(out, [0.45, 1.0]);
    map.apply(&[0.9, 3.5], &[1.0, 1.0], &mut out).unwrap();
    assert_eq!(out, [1.0, 4.0], "clipped to hi");
    map.apply(&[-0.9, 0.2], &[-1.0, -1.0], &mut out).unwrap();
    assert_eq!(out, [-1.0, 0.0], "clipped to lo");
    for bad in [0.0, -0.1, 1.01, f32::NAN] {
        assert!(matches!(
            ResidualMap::new(space.clone(), bad),
            Err(ResidualError::Lambda(_))
        ));
    }
    assert!(matches!(
        map.apply(&[0.0, 1.0], &[1.5, 0.0], &mut out),
        Err(ResidualError::ResidualOutOfRange { index: 0, .. })
    ));
    assert!(map.apply(&[f32::NAN, 1.0], &[0.0, 0.0], &mut out).is_err());
    assert!(map.apply(&[0.0], &[0.0, 0.0], &mut out).is_err());
    // Centre base with λ = 1 covers the whole box: plain DRL.
    let full = ResidualMap::new(space.clone(), 1.0).unwrap();
    full.apply(&space.center(), &[-1.0, 1.0], &mut out).unwrap();
    assert_eq!(out, [-1.0, 4.0]);
    assert!(BoxSpace::new(vec![1.0], vec![1.0]).is_err());
    assert!(RewardSpec::new([("a", 1.0), ("a", 2.0)]).is_err());
    assert!(RewardSpec::new([("a", -1.0)]).is_err());
}

#[test]
fn a_scaled_map_fits_each_side_of_the_base_into_narrow_bounds() {
    // Box [−300, 300], λ = 0.5 → δ = 150. A state of charge leaves [−100, 250].
    let space = BoxSpace::symmetric(1, 300.0).unwrap();
    let map = ResidualMap::new(space.clone(), 0.5)
        .unwrap()
        .with_fit(BoundsFit::Scale);
    let narrow = BoxSpace::new(vec![-100.0], vec![250.0]).unwrap();
    let mut a = [0.0f32];
    let mut at = |base: f32, u: f32| {
        map.apply_within(&narrow, &[base], &[u], &mut a).unwrap();
        a[0]
    };
    // Room below the base 0 is 100 < δ: u = −1 reaches the bound, u = −0.5 goes halfway.
    assert_eq!((at(0.0, -1.0), at(0.0, -0.5)), (-100.0, -50.0));
    // Room above is 250 > δ: the clipped map's own δ u.
    assert_eq!((at(0.0, 1.0), at(0.0, 0.4)), (150.0, 60.0));
    // A base outside the bounds is first brought inside: 280 → 250, then only down.
    assert_eq!((at(280.0, 1.0), at(280.0, -1.0)), (250.0, 100.0));
    // Strictly increasing in u where there is room, so no two u give one action.
    let xs: Vec<f32> = (-10..=10).map(|k| at(0.0, k as f32 / 10.0)).collect();
    assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
    // The clipped map loses the difference between u = −1 and u = −0.7 here.
    let clip = ResidualMap::new(space, 0.5).unwrap();
    let mut c = [[0.0f32]; 2];
    clip.apply_within(&narrow, &[0.0], &[-1.0], &mut c[0]).unwrap();
    clip.apply_within(&narrow, &[0.0], &[-0.7], &mut c[1]).unwrap();
    assert_eq!(c, [[-100.0], [-100.0]]);
    // The fit survives a serde round trip, and the default is not written.
    let json = serde_json::to_string(&map).unwrap();
    assert!(json.contains("scale"), "{json}");
    let back: ResidualMap = serde_json::from_str(&json).unwrap();
    assert_eq!(back.fit(), BoundsFit::Scale);
    let plain = serde_json::to_string(&ResidualMap::full(narrow)).unwrap();
    assert!(!plain.contains("fit"), "{plain}");
}

#[test]
fn replay_buffer_is_a_ring_of_residual_transitions() {
    let mut buf = ReplayBuffer::new(3, 2, 1, 2, true).unwrap();
    for i in 0..5 {
        let f = i as f32;
        buf.push(Transition {
            obs: &[f, f + 0.5],
            base: &[0.1 * f],
            u: &[-0.9],
            reward: &[-f, 2.0 * f],
            next_obs: &[f + 1.0, f + 1.5],
            next_base: &[0.1 * (f + 1.0)],
            terminated: i % 2 == 0,
        })
        .unwrap();
    }
    assert_eq!(buf.len(), 3);
    // Slots hold transitions 3, 4, 2 (the two oldest were overwritten).
    let firsts: Vec<f32> = (0..3).map(|i| buf.get(i).unwrap().obs[0]).collect();
    assert_eq!(firsts, vec![3.0, 4.0, 2.0]);
    let t = buf.get(1).unwrap();
    assert_eq!(
        (t.base, t.u, t.reward, t.next_obs, t.terminated),
        (
            &[0.4f32][..],
            &[-0.9f32][..],
            &[-4.0f32, 8.0][..],
            &[5.0f32, 5.5][..],
            true
        )
    );
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0);
    let mut batch = rdrl::Batch::default();
    buf.sample_into(8, &mut rng, &mut batch).unwrap();
    assert_eq!(
        (
            batch.input.len(),
            batch.u.len(),
            batch.reward.len(),
            batch.next_input.len()
        ),
        (24, 8, 16, 24)
    );
    for r in 0..8 {
        let (s0, ab) = (batch.input[3 * r], batch.input[3 * r + 2]);
        assert!((ab - 0.1 * s0).abs() < 1e-6, "row mixes transitions");
        assert_eq!(
            batch.not_done[r],
            if s0 as i32 % 2 == 0 { 0.0 } else { 1.0 }
        );
    }
    assert!(buf
        .push(Transition {
            obs: &[f32::NAN, 0.0],
            base: &[0.0],
            u: &[0.0],
            reward: &[0.0, 0.0],
            next_obs: &[0.0, 0.0],
            next_base: &[0.0],
            terminated: false
        })
        .is_err());
    assert!(ReplayBuffer::new(0, 1, 1, 1, false).is_err());
}

/// Wraps the bandit and records every executed action.
struct Recorder {
    inner: QuadraticBandit,
    actions: Vec<Vec<f32>>,
}

impl Environment for Recorder {
    type Error = rdrl::toy::ToyError;
    fn observation_dim(&self) -> usize {
        2
    }
    fn action_space(&self) -> &BoxSpace {
        self.inner.action_space()
    }
    fn reward_spec(&self) -> &RewardSpec {
        self.inner.reward_spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error> {
        self.inner.reset(seed)
    }
    fn step(&mut self, a: &[f32]) -> Result<Step, Self::Error> {
        self.actions.push(a.to_vec());
        self.inner.step(a)
    }
}

#[test]
fn executed_actions_are_clipped_but_lie_within_delta_of_the_base() {
    // Base at the corner: half of every residual is clipped away.
    let mut env = Recorder {
        inner: QuadraticBandit::standard(),
        actions: vec![],
    };
    let space = env.action_space().clone();
    let map = ResidualMap::new(space.clone(), 0.3).unwrap();
    let mut base = ConstantBase::new(vec![1.0, -1.0]);
    let mut sac = Sac::new(small_sac(0), 2, 2, env.reward_spec().clone()).unwrap();
    let cfg = rdrl::TrainConfig {
        total_steps: 200,
        test_every: 0,
        ..short_train(200, 0)
    };
    train_ok(&mut env, &mut base, &mut sac, &map, &cfg);
    assert_eq!(env.actions.len(), 200);
    let mut clipped = 0;
    for a in &env.actions {
        assert!(space.contains(a));
        assert!(a[0] >= 1.0 - 0.3 - 1e-6 && a[1] <= -1.0 + 0.3 + 1e-6);
        clipped += usize::from(a[0] == 1.0) + usize::from(a[1] == -1.0);
    }
    assert!(
        clipped > 100,
        "expected many clipped coordinates, got {clipped}"
    );
}

fn train_ok<E: Environment, B: BasePolicy>(
    env: &mut E,
    base: &mut B,
    sac: &mut Sac,
    map: &ResidualMap,
    cfg: &rdrl::TrainConfig,
) -> MemoryMetrics {
    let mut m = MemoryMetrics::default();
    rdrl::train(env, base, sac, map, cfg, &mut m).unwrap();
    m
}

#[test]
fn same_seed_gives_identical_runs() {
    let run = |seed: u64| {
        let mut env = QuadraticBandit::standard();
        let mut base = ConstantBase::center(env.action_space());
        let map = ResidualMap::new(env.action_space().clone(), 1.0).unwrap();
        let mut sac = Sac::new(small_sac(seed), 2, 2, env.reward_spec().clone()).unwrap();
        let m = train_ok(&mut env, &mut base, &mut sac, &map, &short_train(400, seed));
        let mut u = [0.0f32; 2];
        sac.actor().mode(&[0.3, -0.2, 0.0, 0.0], &mut u).unwrap();
        (m.records, u)
    };
    let (a, ua) = run(7);
    let (b, ub) = run(7);
    assert_eq!(a, b, "metrics differ between identical runs");
    assert_eq!(ua, ub);
    assert!(a.last().unwrap().update.is_some());
    let (c, _) = run(8);
    assert_ne!(a, c, "a different seed should change the run");
}

#[test]
fn sac_weights_and_stages_round_trip_through_safetensors() {
    let dir = temp_dir("ckpt");
    let mut env = QuadraticBandit::standard();
    let mut base = ConstantBase::center(env.action_space());
    let map = ResidualMap::new(env.action_space().clone(), 0.7).unwrap();
    let cfg = rdrl::SacConfig {
        gamma: 0.5,
        ..small_sac(1)
    };
    let mut sac = Sac::new(cfg.clone(), 2, 2, env.reward_spec().clone()).unwrap();
    train_ok(&mut env, &mut base, &mut sac, &map, &short_train(300, 1));
    let path = dir.join("sac.safetensors");
    sac.save(&path).unwrap();
    let mut other = Sac::new(
        rdrl::SacConfig { seed: 99, ..cfg },
        2,
        2,
        env.reward_spec().clone(),
    )
    .unwrap();
    let x = [0.1f32, -0.4, 0.2, 0.3];
    let (mut u1, mut u2) = ([0.0f32; 2], [0.0f32; 2]);
    sac.actor().mode(&x, &mut u1).unwrap();
    other.actor().mode(&x, &mut u2).unwrap();
    assert_ne!(u1, u2);
    other.load_weights(&path).unwrap();
    other.actor().mode(&x, &mut u2).unwrap();
    assert_eq!(u1, u2);
    let q1 = sac.critics().q_weighted(&x, &u1).unwrap();
    let q2 = other.critics().q_weighted(&x, &u1).unwrap();
    assert_eq!(q1, q2);
    assert_eq!(sac.alpha(), other.alpha());
    assert_eq!(
        sac.critics().target_weights(),
        other.critics().target_weights()
    );

    // A stage: weights plus λ and bounds.
    let stage = Residual::new(
        ConstantBase::center(env.action_space()),
        sac.actor().clone(),
        map.clone(),
    )
    .unwrap();
    let spath = dir.join("stage.safetensors");
    stage.save(&spath).unwrap();
    let mut loaded: Residual<ConstantBase, rdrl::GaussianActor> =
        Residual::load(ConstantBase::center(env.action_space()), &spath).unwrap();
    assert_eq!(loaded.map(), &map);
    let mut stage = stage;
    let (mut a1, mut a2) = ([0.0f32; 2], [0.0f32; 2]);
    let input = rdrl::BaseInput::new(&[0.5, 0.5], env.action_space());
    stage.base_action(&input, &mut a1).unwrap();
    loaded.base_action(&input, &mut a2).unwrap();
    assert_eq!(a1, a2);
    // Written atomically: no temporary files remain; garbage is an error, not a panic.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    std::fs::write(dir.join("bad.safetensors"), b"not a checkpoint").unwrap();
    assert!(other.load_weights(dir.join("bad.safetensors")).is_err());
    assert!(other.load_weights(dir.join("missing.safetensors")).is_err());
    let small = Sac::new(
        rdrl::SacConfig {
            actor_hidden: vec![8],
            ..small_sac(1)
        },
        2,
        2,
        env.reward_spec().clone(),
    );
    assert!(
        small.unwrap().load_weights(&path).is_err(),
        "shape mismatch must be refused"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Emits a NaN reward (or observation) at a given step.
struct Faulty {
    inner: QuadraticBandit,
    t: u64,
    at: u64,
    in_obs: bool,
}

impl Environment for Faulty {
    type Error = rdrl::toy::ToyError;
    fn observation_dim(&self) -> usize {
        2
    }
    fn action_space(&self) -> &BoxSpace {
        self.inner.action_space()
    }
    fn reward_spec(&self) -> &RewardSpec {
        self.inner.reward_spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error> {
        self.inner.reset(seed)
    }
    fn step(&mut self, a: &[f32]) -> Result<Step, Self::Error> {
        self.t += 1;
        let mut s = self.inner.step(a)?;
        if self.t == self.at {
            if self.in_obs {
                s.obs[1] = f32::INFINITY;
            } else {
                s.reward[0] = f64::NAN;
            }
        }
        assert_eq!(s.status, EpisodeStatus::Terminated);
        Ok(s)
    }
}

#[test]
fn non_finite_values_are_errors_carrying_the_step() {
    for in_obs in [false, true] {
        let mut env = Faulty {
            inner: QuadraticBandit::standard(),
            t: 0,
            at: 300,
            in_obs,
        };
        let mut base = ConstantBase::center(env.action_space());
        let map = ResidualMap::new(env.action_space().clone(), 1.0).unwrap();
        let mut sac = Sac::new(small_sac(0), 2, 2, env.reward_spec().clone()).unwrap();
        let err = rdrl::train(
            &mut env,
            &mut base,
            &mut sac,
            &map,
            &short_train(400, 0),
            &mut rdrl::NullMetrics,
        )
        .unwrap_err();
        match err {
            TrainError::NonFinite { step, what } => {
                assert_eq!(step, 300);
                assert_eq!(what, if in_obs { "observation" } else { "reward" });
            }
            e => panic!("unexpected error {e}"),
        }
        // Nothing non-finite reached the weights.
        assert!(sac.actor().weights().is_finite() && sac.critics().weights().is_finite());
    }
    let mut sac = Sac::new(small_sac(0), 2, 2, RewardSpec::single()).unwrap();
    let bad = rdrl::Batch {
        len: 1,
        input: vec![f32::NAN; 4],
        u: vec![0.0; 2],
        reward: vec![0.0],
        next_input: vec![],
        not_done: vec![1.0],
    };
    assert!(sac.update(&bad).is_err());
    assert!(sac.actor().weights().is_finite());
}

#[test]
fn csv_metrics_have_one_row_per_step() {
    let mut env = QuadraticBandit::standard();
    let mut base = ConstantBase::center(env.action_space());
    let map = ResidualMap::new(env.action_space().clone(), 1.0).unwrap();
    let mut sac = Sac::new(small_sac(0), 2, 2, env.reward_spec().clone()).unwrap();
    let mut csv = CsvMetrics::from_writer(Vec::new(), env.reward_spec()).unwrap();
    rdrl::train(
        &mut env,
        &mut base,
        &mut sac,
        &map,
        &short_train(300, 0),
        &mut csv,
    )
    .unwrap();
    let text = String::from_utf8(csv.into_inner().unwrap()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 301);
    assert_eq!(lines[0], "step,episode,train_r_1,train_r_2,train_total,test_r_1,test_r_2,test_total,critic_loss_r_1,critic_loss_r_2,actor_loss,alpha,entropy,q_mean_r_1,q_mean_r_2,q_abs_max_r_1,q_abs_max_r_2,critic_grad_norm,actor_grad_norm");
    assert!(
        lines[300].split(',').all(|c| !c.is_empty()),
        "last row has update stats and a test reward"
    );
}
