//! Learning tests on toy environments with known optima.

use super::common::{bandit_regret, short_train, small_sac};
use rdrl::toy::{BiasedOracle, PointMass, QuadraticBandit};
use rdrl::{
    evaluate_policy, train, ConstantBase, Environment, FnBase, Learner, MemoryMetrics, Residual,
    ResidualMap, Sac, SacConfig,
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
