//! Learning tests on toy environments with known optima.

use super::common::{bandit_regret, short_train, small_sac};
use rdrl::toy::{BiasedOracle, PointMass, QuadraticBandit};
use rdrl::{
    evaluate_policy, train, ConstantBase, Environment, EvalConfig, FnBase, Learner, MemoryMetrics,
    Residual, ResidualMap, Sac, SacConfig,
};

#[test]
fn sac_finds_weighted_optimum_of_two_quadratic_components() {
    let mut env = QuadraticBandit::standard();
    let space = env.action_space().clone();
    let mut base = ConstantBase::center(&space);
    let map = ResidualMap::new(space, 1.0).unwrap();
    let mut sac = Sac::new(small_sac(1), 2, 2, env.reward_spec().clone()).unwrap();
    let mut metrics = MemoryMetrics::default();
    train(
        &mut env,
        &mut base,
        &mut sac,
        &map,
        &short_train(3000, 1),
        &mut metrics,
    )
    .unwrap();
    let mut stage = Residual::new(base, sac.actor().clone(), map).unwrap();
    let (regret, maxdev) = bandit_regret(&mut stage, 300, 99);
    eprintln!("plain SAC: regret {regret:.5}, max deviation {maxdev:.4}");
    // Tolerance: every coordinate of the deterministic action within 0.05 of a*(s).
    assert!(maxdev < 0.05, "max |a - a*| = {maxdev}");
    assert!(regret < 2e-3, "regret {regret}");
}

#[test]
fn residual_stage_starts_at_a_biased_base_and_beats_it() {
    let mut env = QuadraticBandit::standard();
    let space = env.action_space().clone();
    let bias = vec![0.3, -0.25];
    let map = ResidualMap::new(space, 0.5).unwrap();
    let mut sac = Sac::new(small_sac(2), 2, 2, env.reward_spec().clone()).unwrap();

    // Before learning: the deterministic stage action is within 1e-2 of the base.
    let mut fresh = Residual::new(
        BiasedOracle::new(&env, bias.clone()),
        sac.actor().clone(),
        map.clone(),
    )
    .unwrap();
    let mut base_only = BiasedOracle::new(&env, bias.clone());
    let mut obs = env.reset(Some(5)).unwrap();
    let (mut a, mut ab) = (vec![0.0f32; 2], vec![0.0f32; 2]);
    for _ in 0..50 {
        let input = rdrl::BaseInput::from_env(&env, &obs);
        rdrl::BasePolicy::base_action(&mut fresh, &input, &mut a).unwrap();
        rdrl::BasePolicy::base_action(&mut base_only, &input, &mut ab).unwrap();
        for (x, y) in a.iter().zip(&ab) {
            assert!((x - y).abs() < 1e-2, "initial stage action {x} vs base {y}");
        }
        env.step(&a).unwrap();
        obs = env.reset(None).unwrap();
    }

    let mut base = BiasedOracle::new(&env, bias.clone());
    let mut metrics = MemoryMetrics::default();
    train(
        &mut env,
        &mut base,
        &mut sac,
        &map,
        &short_train(2500, 2),
        &mut metrics,
    )
    .unwrap();
    // The paper's test reward on the training state: early (pre-learning) tests equal the base.
    let early = metrics.mean_test_total(0, 200).unwrap();
    let late = metrics.mean_test_total(2300, 2500).unwrap();
    let mut stage = Residual::new(base, sac.actor().clone(), map).unwrap();
    let (r_stage, _) = bandit_regret(&mut stage, 300, 7);
    let (r_base, _) = bandit_regret(&mut BiasedOracle::new(&env, bias), 300, 7);
    eprintln!("biased base regret {r_base:.4}, residual stage {r_stage:.5}; test reward {early:.4} -> {late:.4}");
    assert!(
        (r_base - 4.0 * (0.09 + 0.0625)).abs() < 1e-3,
        "base regret {r_base}"
    );
    assert!(
        r_stage < 0.05 * r_base,
        "stage regret {r_stage} vs base {r_base}"
    );
    assert!(
        late > early + 0.5,
        "test reward did not improve: {early} -> {late}"
    );
}

#[test]
fn boosting_reaches_the_optimum_a_too_small_first_stage_cannot() {
    let mut env = QuadraticBandit::standard();
    let space = env.action_space().clone();
    let bias = vec![0.6, -0.5];
    // Stage 1: δ = 0.2 < bias, so the best it can do leaves a residual of (0.4, 0.3).
    let map1 = ResidualMap::new(space.clone(), 0.2).unwrap();
    let mut sac1 = Sac::new(small_sac(3), 2, 2, env.reward_spec().clone()).unwrap();
    let mut base = BiasedOracle::new(&env, bias.clone());
    train(
        &mut env,
        &mut base,
        &mut sac1,
        &map1,
        &short_train(1500, 3),
        &mut rdrl::NullMetrics,
    )
    .unwrap();
    let stage1 = Residual::new(base, sac1.actor().clone(), map1).unwrap();

    // Stored and reloaded, as boosting from a saved RDRL would.
    let dir = std::env::temp_dir().join(format!("rdrl-boost-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("stage1.safetensors");
    stage1.save(&path).unwrap();
    let mut stage1: Residual<BiasedOracle, rdrl::GaussianActor> =
        Residual::load(BiasedOracle::new(&env, bias.clone()), &path).unwrap();
    let (r1, _) = bandit_regret(&mut stage1, 300, 11);
    let (r0, _) = bandit_regret(&mut BiasedOracle::new(&env, bias), 300, 11);

    // Stage 2 learns on top of stage 1's executed action.
    let map2 = ResidualMap::new(space, 0.5).unwrap();
    let mut sac2 = Sac::new(small_sac(4), 2, 2, env.reward_spec().clone()).unwrap();
    train(
        &mut env,
        &mut stage1,
        &mut sac2,
        &map2,
        &short_train(2500, 4),
        &mut rdrl::NullMetrics,
    )
    .unwrap();
    let mut stage2 = Residual::new(stage1, sac2.actor().clone(), map2).unwrap();
    let (r2, _) = bandit_regret(&mut stage2, 300, 11);
    eprintln!("boosting regrets: base {r0:.4}, stage 1 {r1:.4}, stage 2 {r2:.5}");
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        r1 < 0.7 * r0,
        "stage 1 should improve on the base: {r1} vs {r0}"
    );
    assert!(
        r1 > 0.8,
        "stage 1 cannot reach the optimum with delta = 0.2: {r1}"
    );
    assert!(r2 < 0.05 * r1, "stage 2 regret {r2} vs stage 1 {r1}");
}

#[test]
fn bootstrapped_sac_learns_a_multi_step_point_mass() {
    let mut env = PointMass::standard();
    let space = env.action_space().clone();
    let (eta, horizon) = (env.eta(), env.horizon());
    let cfg = SacConfig {
        gamma: 0.9,
        ..small_sac(5)
    };
    let mut sac = Sac::new(cfg, 4, 2, env.reward_spec().clone()).unwrap();
    assert!(sac.bootstraps());
    assert_eq!(
        rdrl::CriticSet::twins(sac.critics()),
        2,
        "gamma > 0 uses twin critics by default"
    );
    let map = ResidualMap::new(space.clone(), 1.0).unwrap();
    let mut base = ConstantBase::center(&space);
    let tc = rdrl::TrainConfig {
        learning_starts: 500,
        ..short_train(6000, 5)
    };
    let summary = train(
        &mut env,
        &mut base,
        &mut sac,
        &map,
        &tc,
        &mut rdrl::NullMetrics,
    )
    .unwrap();
    assert_eq!(summary.episodes, 6000 / horizon as u64);
    let mut stage = Residual::new(base, sac.actor().clone(), map).unwrap();
    let learned = evaluate_policy(&mut env, &mut stage, &EvalConfig::new(20, horizon, 123))
        .unwrap()
        .mean_total;
    let idle = evaluate_policy(
        &mut env,
        &mut ConstantBase::center(&space),
        &EvalConfig::new(20, horizon, 123),
    )
    .unwrap()
    .mean_total;
    let mut oracle_policy = FnBase::new(2, |obs: &[f32], out: &mut [f32]| {
        out.copy_from_slice(&PointMass::oracle_action(obs, eta));
    });
    let oracle = evaluate_policy(
        &mut env,
        &mut oracle_policy,
        &EvalConfig::new(20, horizon, 123),
    )
    .unwrap()
    .mean_total;
    eprintln!("point mass returns: idle {idle:.3}, learned {learned:.3}, oracle {oracle:.3}");
    assert!(oracle > idle + 5.0, "oracle {oracle} idle {idle}");
    assert!(
        learned > oracle - 0.1 * (oracle - idle),
        "learned {learned}, oracle {oracle}, idle {idle}"
    );
}
