//! What the networks see of the base action, and the spanning residual map.
//!
//! A residual stage whose networks see the base action normalised to the action box
//! learns the same thing whatever the action's unit: the same task with actions in a unit
//! 1024 times smaller (kW instead of ~MW; a power of two, so that every scaled float is
//! exact) gives the same rewards, bit for bit, at every step, and a policy that is the
//! same up to the unit. Shown the raw base action, it does not.

use super::common::{short_train, small_sac};
use rand::{Rng, SeedableRng};
use rdrl::toy::QuadraticBandit;
use rdrl::{
    BaseView, BoundsFit, BoxSpace, ConstantBase, Environment, Learner, MemoryMetrics, ResidualMap,
    RewardSpec, Sac, Step,
};

/// The bandit with actions in a unit `1/c` of its own: `a = c · a_inner`.
struct InUnits {
    inner: QuadraticBandit,
    c: f32,
    space: BoxSpace,
}

impl InUnits {
    fn new(c: f32) -> InUnits {
        let inner = QuadraticBandit::standard();
        let s = inner.action_space();
        let scale = |v: &[f32]| v.iter().map(|x| x * c).collect::<Vec<_>>();
        let space = BoxSpace::new(scale(s.lo()), scale(s.hi())).unwrap();
        InUnits { inner, c, space }
    }
}

impl Environment for InUnits {
    type Error = <QuadraticBandit as Environment>::Error;
    fn observation_dim(&self) -> usize {
        self.inner.observation_dim()
    }
    fn action_space(&self) -> &BoxSpace {
        &self.space
    }
    fn reward_spec(&self) -> &RewardSpec {
        self.inner.reward_spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step, Self::Error> {
        let a: Vec<f32> = action.iter().map(|x| x / self.c).collect();
        self.inner.step(&a)
    }
}

/// Trains a λ = 0.5 stage on a base off the optimum in unit `1/c`; returns every step's
/// training rewards and the trained deterministic action (in the bandit's own unit) on
/// a probe state.
fn train_in(c: f32, view: BaseView, fit: BoundsFit) -> (Vec<Vec<f64>>, Vec<f32>) {
    let mut env = InUnits::new(c);
    let space = env.action_space().clone();
    let map = ResidualMap::new(space, 0.5)
        .unwrap()
        .with_fit(fit)
        .with_base_view(view);
    let mut base = ConstantBase::new(vec![0.75 * c, 0.125 * c]);
    let mut sac = Sac::new(small_sac(3), 2, 2, env.reward_spec().clone()).unwrap();
    let mut m = MemoryMetrics::default();
    rdrl::train(
        &mut env,
        &mut base,
        &mut sac,
        &map,
        &short_train(500, 3),
        &mut m,
    )
    .unwrap();
    let rewards = m.records.iter().map(|r| r.train_reward.clone()).collect();
    let mut policy = sac.policy(base, map).unwrap();
    let mut a = vec![0.0f32; 2];
    let ctx = ();
    let bounds = env.action_space().clone();
    let input = rdrl::BaseInput {
        obs: &[0.3, -0.4],
        context: &ctx,
        bounds: &bounds,
    };
    rdrl::BasePolicy::base_action(&mut policy, &input, &mut a).unwrap();
    (rewards, a.iter().map(|x| x / c).collect())
}

#[test]
fn a_normalised_base_action_learns_the_same_bits_in_any_unit() {
    for fit in [BoundsFit::Clip, BoundsFit::Span] {
        let (r1, a1) = train_in(1.0, BaseView::Normalized, fit);
        let (r2, a2) = train_in(1024.0, BaseView::Normalized, fit);
        assert_eq!(r1.len(), 500);
        assert_eq!(r1, r2, "{fit:?}: rewards differ between units");
        assert_eq!(a1, a2, "{fit:?}: the trained policies differ");
    }
    // Raw, the base action is 1024 times larger in one run's inputs: another run.
    let (r1, _) = train_in(1.0, BaseView::Raw, BoundsFit::Clip);
    let (r2, _) = train_in(1024.0, BaseView::Raw, BoundsFit::Clip);
    assert_ne!(r1, r2, "the raw view should depend on the unit");
}

#[test]
fn the_normalised_view_is_the_position_in_the_box_and_the_raw_one_the_action() {
    let space = BoxSpace::new(vec![-300.0, 0.0], vec![300.0, 4.0]).unwrap();
    let map = ResidualMap::new(space.clone(), 0.5).unwrap();
    assert_eq!(map.base_view(), BaseView::Normalized);
    let mut v = vec![7.0];
    map.view_base_into(&[150.0, 0.0], &mut v);
    assert_eq!(v, [7.0, 0.5, -1.0], "appended, (a − centre) / half-width");
    let raw = map.clone().with_base_view(BaseView::Raw);
    let mut v = Vec::new();
    raw.view_base_into(&[150.0, 0.0], &mut v);
    assert_eq!(v, [150.0, 0.0]);
    // Serialised maps of earlier versions (no field) read raw; new ones keep their view.
    let old = r#"{"space":{"lo":[-1.0],"hi":[1.0]},"lambda":0.5}"#;
    let back: ResidualMap = serde_json::from_str(old).unwrap();
    assert_eq!(back.base_view(), BaseView::Raw);
    let json = serde_json::to_string(&map).unwrap();
    let again: ResidualMap = serde_json::from_str(&json).unwrap();
    assert_eq!(again, map);
    assert!(!serde_json::to_string(&raw).unwrap().contains("base_view"));
}

#[test]
fn the_spanning_map_reaches_both_ends_from_any_base_and_is_the_base_at_zero() {
    let mut rng = rdrl::SeededRng::seed_from_u64(11);
    let space = BoxSpace::symmetric(1, 300.0).unwrap();
    for _ in 0..20_000 {
        let lo: f32 = rng.gen_range(-300.0..0.0);
        let hi: f32 = rng.gen_range(0.0f32..300.0).max(lo + 1e-3);
        let bounds = BoxSpace::new(vec![lo], vec![hi]).unwrap();
        let b: f32 = rng.gen_range(lo..=hi);
        let full = ResidualMap::new(space.clone(), 1.0)
            .unwrap()
            .with_fit(BoundsFit::Span);
        let at = |map: &ResidualMap, u: f32| {
            let mut a = [0.0f32];
            map.apply_within(&bounds, &[b], &[u], &mut a).unwrap();
            a[0]
        };
        assert_eq!(at(&full, 1.0), hi, "from {b} in [{lo}, {hi}]");
        assert_eq!(at(&full, -1.0), lo, "from {b} in [{lo}, {hi}]");
        assert_eq!(at(&full, 0.0), b);
        // λ is the share of the reach; increasing in u.
        let lambda: f32 = rng.gen_range(0.01..=1.0);
        let part = ResidualMap::new(space.clone(), lambda)
            .unwrap()
            .with_fit(BoundsFit::Span);
        let up = at(&part, 1.0);
        let want = f64::from(b) + f64::from(lambda) * (f64::from(hi) - f64::from(b));
        assert!(
            (f64::from(up) - want).abs() <= 1e-4 * 300.0,
            "{up} vs {want}"
        );
        assert_eq!(at(&part, 0.0), b);
        let (u1, u2): (f32, f32) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let (u1, u2) = (u1.min(u2), u1.max(u2));
        assert!(at(&part, u1) <= at(&part, u2));
    }
    // Scale cannot turn a full-power base round; Span can.
    let bounds = space.clone();
    let mut a = [0.0f32];
    let scale = ResidualMap::new(space.clone(), 1.0)
        .unwrap()
        .with_fit(BoundsFit::Scale);
    scale
        .apply_within(&bounds, &[300.0], &[-1.0], &mut a)
        .unwrap();
    assert_eq!(a, [0.0]);
    let span = scale.with_fit(BoundsFit::Span);
    span.apply_within(&bounds, &[300.0], &[-1.0], &mut a)
        .unwrap();
    assert_eq!(a, [-300.0]);
}

#[test]
fn a_stored_stage_keeps_its_view_and_one_stored_before_it_reads_raw() {
    let space = BoxSpace::symmetric(2, 1.0).unwrap();
    let sac = Sac::new(small_sac(1), 2, 2, RewardSpec::single()).unwrap();
    let dir = std::env::temp_dir().join(format!("rdrl-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for view in [BaseView::Normalized, BaseView::Raw] {
        let map = ResidualMap::new(space.clone(), 0.5)
            .unwrap()
            .with_base_view(view);
        let stage = sac.policy(ConstantBase::center(&space), map).unwrap();
        let path = dir.join("stage.safetensors");
        stage.save(&path).unwrap();
        let back: rdrl::Residual<ConstantBase, rdrl::GaussianActor> =
            rdrl::Residual::load(ConstantBase::center(&space), &path).unwrap();
        assert_eq!(back.map().base_view(), view);
        let ckpt = rdrl::Checkpoint::read(&path).unwrap();
        // A raw stage is stored as stages were before the view existed.
        assert_eq!(
            ckpt.meta::<BaseView>("stage.base_view").is_ok(),
            view == BaseView::Normalized
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
