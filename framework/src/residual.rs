//! Residual actors, the residual map `a_e = clip(a_b + δ ⊙ u)` (or its scaled and
//! spanning forms, [`BoundsFit`]), what the networks see of the base action
//! ([`BaseView`]), and residual stages that compose into boosting stacks.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::nn::NnError;
use crate::policy::{BaseInput, BasePolicy};
use crate::rng::SeededRng;
use crate::space::{BoxSpace, SpaceError};
use rand::RngCore;
use rand::SeedableRng;
use std::path::Path;

/// A stochastic tanh-Gaussian policy over `u ∈ (−1, 1)^m` given the input `x = (s, v(a_b))`
/// (`v` the map's [`BaseView`] of the base action):
/// `u = tanh(μ(x) + σ(x) ⊙ ξ)`, `ξ ~ N(0, I)`, with deterministic mode `u = tanh(μ(x))`.
pub trait ResidualActor {
    /// Input length `n + m` (observation plus base action).
    fn input_dim(&self) -> usize;

    /// Residual dimension `m`.
    fn action_dim(&self) -> usize;

    /// Samples `u` into `u` and returns `log π(u | x)` (with the tanh correction).
    fn sample(&self, input: &[f32], rng: &mut dyn RngCore, u: &mut [f32]) -> Result<f32, NnError>;

    /// Writes the deterministic mode `tanh(μ(x))` into `u`.
    fn mode(&self, input: &[f32], u: &mut [f32]) -> Result<(), NnError>;
}

/// An actor that can be stored in and restored from a [`Checkpoint`].
pub trait PersistActor: ResidualActor + Sized {
    /// Writes the actor under `prefix`.
    fn save_into(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError>;
    /// Reads an actor written by [`Self::save_into`].
    fn load_from(prefix: &str, ckpt: &Checkpoint) -> Result<Self, CheckpointError>;
}

/// Errors of the residual map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResidualError {
    /// `λ ∉ (0, 1]`.
    #[error("residual scale lambda = {0} must lie in (0, 1]")]
    Lambda(f32),
    /// A vector has the wrong length.
    #[error(transparent)]
    Space(#[from] SpaceError),
    /// `u` is not finite or outside `[−1, 1]`.
    #[error("residual action u[{index}] = {value} is not in [-1, 1]")]
    ResidualOutOfRange {
        /// Coordinate.
        index: usize,
        /// Value.
        value: f32,
    },
    /// The base action is not finite.
    #[error("base action is not finite")]
    NonFiniteBase,
    /// The step's action bounds are not inside the map's action space.
    #[error("the step's action bounds are not inside the action space")]
    BoundsOutside,
}

/// The residual map of one stage: `a_e = clip(a_b + δ ⊙ u, lo_t, hi_t)`,
/// `δ = λ (hi − lo) / 2`, `λ ∈ (0, 1]`, with `[lo, hi]` the environment's action space and
/// `[lo_t, hi_t] ⊆ [lo, hi]` the bounds of the step (the whole space unless the
/// environment narrows them).
///
/// Serialised as `{space, lambda}`; deserialising validates like [`ResidualMap::new`].
///
/// ```
/// use rdrl::{BoxSpace, ResidualMap};
/// let map = ResidualMap::new(BoxSpace::symmetric(1, 2.0)?, 0.5)?;
/// let mut a = [0.0f32];
/// map.apply(&[1.5], &[1.0], &mut a)?; // 1.5 + 0.5 · 2 · 1 = 2.5, clipped to 2
/// assert_eq!(a, [2.0]);
/// let narrow = BoxSpace::new(vec![-1.0], vec![1.0])?; // e.g. a state-of-charge limit
/// map.apply_within(&narrow, &[0.5], &[1.0], &mut a)?;
/// assert_eq!(a, [1.0]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "RawMap", into = "RawMap")]
pub struct ResidualMap {
    space: BoxSpace,
    lambda: f32,
    delta: Vec<f32>,
    fit: BoundsFit,
    view: BaseView,
}

/// What the actor and the critics see of the base action `a_b` in their input
/// `x = (s, v(a_b))`.
///
/// * `Normalized` (the default of [`ResidualMap::new`] and [`ResidualMap::full`]):
///   `v(a_b) = (a_b − c) / h`, with `c = (lo + hi) / 2` and `h = (hi − lo) / 2` the action
///   box's centre and half-width, so the base action is in `[−1, 1]` on the box whatever
///   the action's unit (kW or MW give the same input), on the scale of a normalised
///   observation.
/// * `Raw`: `v(a_b) = a_b` in the environment's units. Stages stored before the view
///   existed read as `Raw` (their serialised form and checkpoints lack the field), so
///   they keep their meaning; with actions of order one (Mvar in Volt-Var control) the two
///   differ little, with actions in the hundreds (kW) the base action swamps every other
///   input of a freshly initialised network.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseView {
    /// The base action in the environment's units.
    Raw,
    /// The base action normalised to the action box.
    #[default]
    Normalized,
}

impl BaseView {
    fn is_raw(&self) -> bool {
        *self == BaseView::Raw
    }

    fn raw() -> BaseView {
        BaseView::Raw
    }
}

/// How a residual action meets the step's bounds `[lo_t, hi_t]`.
///
/// With `b = clip(a_b, lo_t, hi_t)`:
///
/// * `Clip` (the default): `a_e = clip(a_b + δ u, lo_t, hi_t)`. Where the bounds are
///   narrower than `δ` around the base, a range of `u` maps to the same boundary action,
///   so the critic's gradient in `u` vanishes there.
/// * `Scale`: `a_e = b + u · min(δ, hi_t − b)` for `u ≥ 0` and `b + u · min(δ, b − lo_t)`
///   for `u < 0`: each side of the base is scaled into the bounds, so the map is
///   continuous, strictly increasing in `u` wherever the bounds leave room, never clips,
///   and equals `Clip` when the bounds are wider than `δ` on both sides. For
///   state-dependent bounds (a state of charge) this keeps the learning signal. Its reach
///   is at most `δ` either side: with `λ ≤ 1` it cannot turn a full-power base action
///   round (from `hi` it reaches the centre, never `lo`).
/// * `Span`: `a_e = b + λ u (hi_t − b)` for `u ≥ 0` and `b + λ u (b − lo_t)` for `u < 0`:
///   each side of the base is stretched onto `[b, hi_t]` and `[lo_t, b]`, so at `λ = 1`
///   the image is the whole feasible box from any base (`u = ±1` reach `hi_t` and `lo_t`)
///   and `λ` is the share of that reach. `u = 0` is the base. Use it where the base's
///   errors can be whole reversals (a battery charging in the hour it should discharge);
///   use `Clip` or `Scale` where a base is trusted to be near the optimum and the
///   residual should stay a local correction (Volt-Var's AMBO).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundsFit {
    /// Clip the residual action into the bounds.
    #[default]
    Clip,
    /// Scale each side of the base into the bounds, at most `δ` either side.
    Scale,
    /// Stretch each side of the base onto the bounds (the whole box at `λ = 1`).
    Span,
}

impl BoundsFit {
    fn is_clip(&self) -> bool {
        *self == BoundsFit::Clip
    }
}

/// The serialised form of a [`ResidualMap`] (`δ` follows from the other two; `fit` is
/// written only when it is not `Clip` and `base_view` only when it is not `Raw`, so maps
/// of earlier versions read as they were meant).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMap {
    space: BoxSpace,
    lambda: f32,
    #[serde(default, skip_serializing_if = "BoundsFit::is_clip")]
    fit: BoundsFit,
    #[serde(default = "BaseView::raw", skip_serializing_if = "BaseView::is_raw")]
    base_view: BaseView,
}

impl TryFrom<RawMap> for ResidualMap {
    type Error = ResidualError;
    fn try_from(raw: RawMap) -> Result<Self, ResidualError> {
        Ok(ResidualMap::new(raw.space, raw.lambda)?
            .with_fit(raw.fit)
            .with_base_view(raw.base_view))
    }
}

impl From<ResidualMap> for RawMap {
    fn from(m: ResidualMap) -> Self {
        RawMap {
            space: m.space,
            lambda: m.lambda,
            fit: m.fit,
            base_view: m.view,
        }
    }
}

impl ResidualMap {
    /// Builds the map, validating `0 < λ ≤ 1`: `Clip`, with the [`BaseView::Normalized`]
    /// view of the base action.
    pub fn new(space: BoxSpace, lambda: f32) -> Result<Self, ResidualError> {
        if !(lambda > 0.0 && lambda <= 1.0) {
            return Err(ResidualError::Lambda(lambda));
        }
        let delta = space.half_width().iter().map(|h| lambda * h).collect();
        Ok(Self {
            space,
            lambda,
            delta,
            fit: BoundsFit::Clip,
            view: BaseView::Normalized,
        })
    }

    /// The same map meeting the step's bounds by `fit`.
    pub fn with_fit(mut self, fit: BoundsFit) -> Self {
        self.fit = fit;
        self
    }

    /// How the map meets the step's bounds.
    pub fn fit(&self) -> BoundsFit {
        self.fit
    }

    /// The same map showing the networks the base action as `view`.
    pub fn with_base_view(mut self, view: BaseView) -> Self {
        self.view = view;
        self
    }

    /// What the networks see of the base action.
    pub fn base_view(&self) -> BaseView {
        self.view
    }

    /// Appends the networks' view `v(a_b)` of the base action `base` to `out` (see
    /// [`BaseView`]); `base` has the box's dimension.
    pub fn view_base_into(&self, base: &[f32], out: &mut Vec<f32>) {
        match self.view {
            BaseView::Raw => out.extend_from_slice(base),
            BaseView::Normalized => {
                let (lo, hi) = (self.space.lo(), self.space.hi());
                out.extend(base.iter().enumerate().map(|(i, &b)| {
                    let h = (hi[i] - lo[i]) / 2.0;
                    if h > 0.0 {
                        (b - (lo[i] + hi[i]) / 2.0) / h
                    } else {
                        0.0
                    }
                }));
            }
        }
    }

    /// The map of plain DRL over the whole box (`λ = 1`), to use with
    /// [`ConstantBase::center`](crate::ConstantBase::center) (whose normalised view is 0).
    pub fn full(space: BoxSpace) -> Self {
        let delta = space.half_width();
        Self {
            space,
            lambda: 1.0,
            delta,
            fit: BoundsFit::Clip,
            view: BaseView::Normalized,
        }
    }

    /// The action box.
    pub fn space(&self) -> &BoxSpace {
        &self.space
    }

    /// `λ`.
    pub fn lambda(&self) -> f32 {
        self.lambda
    }

    /// `δ = λ (hi − lo) / 2`.
    pub fn delta(&self) -> &[f32] {
        &self.delta
    }

    /// `out = clip(base + δ ⊙ u, lo, hi)` on the whole box; `u` must be finite in `[−1, 1]`.
    pub fn apply(&self, base: &[f32], u: &[f32], out: &mut [f32]) -> Result<(), ResidualError> {
        self.apply_within(&self.space, base, u, out)
    }

    /// `out = clip(base + δ ⊙ u, lo_t, hi_t)` with the step's `bounds` (which must lie
    /// inside the map's box), or its scaled form (see [`BoundsFit`]); `u` must be finite
    /// in `[−1, 1]`.
    pub fn apply_within(
        &self,
        bounds: &BoxSpace,
        base: &[f32],
        u: &[f32],
        out: &mut [f32],
    ) -> Result<(), ResidualError> {
        if !bounds.is_within(&self.space) {
            return Err(ResidualError::BoundsOutside);
        }
        self.space.check_dim(base)?;
        self.space.check_dim(u)?;
        self.space.check_dim(out)?;
        if !base.iter().all(|x| x.is_finite()) {
            return Err(ResidualError::NonFiniteBase);
        }
        for (index, &value) in u.iter().enumerate() {
            if !(-1.0..=1.0).contains(&value) {
                return Err(ResidualError::ResidualOutOfRange { index, value });
            }
        }
        let (lo, hi) = (bounds.lo(), bounds.hi());
        match self.fit {
            BoundsFit::Clip => {
                for i in 0..out.len() {
                    out[i] = (base[i] + self.delta[i] * u[i]).clamp(lo[i], hi[i]);
                }
            }
            BoundsFit::Scale => {
                for i in 0..out.len() {
                    let b = base[i].clamp(lo[i], hi[i]);
                    let room = if u[i] >= 0.0 { hi[i] - b } else { b - lo[i] };
                    out[i] = (b + u[i] * self.delta[i].min(room)).clamp(lo[i], hi[i]);
                }
            }
            BoundsFit::Span => {
                // In f64, so that `u = ±1` at `λ = 1` lands on the bound itself and
                // `u = 0` on the base, both exactly.
                let lambda = f64::from(self.lambda);
                for i in 0..out.len() {
                    let b = f64::from(base[i].clamp(lo[i], hi[i]));
                    let ui = f64::from(u[i]);
                    let room = if ui >= 0.0 {
                        f64::from(hi[i]) - b
                    } else {
                        b - f64::from(lo[i])
                    };
                    out[i] = ((b + lambda * ui * room) as f32).clamp(lo[i], hi[i]);
                }
            }
        }
        Ok(())
    }

    fn save_into(&self, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        if !self.fit.is_clip() {
            ckpt.set_meta("stage.fit", &self.fit)?;
        }
        if !self.view.is_raw() {
            ckpt.set_meta("stage.base_view", &self.view)?;
        }
        ckpt.set_meta("stage.lambda", &self.lambda)?;
        ckpt.set_meta("stage.lo", &self.space.lo())?;
        ckpt.set_meta("stage.hi", &self.space.hi())
    }

    pub(crate) fn load_from(ckpt: &Checkpoint) -> Result<Self, CheckpointError> {
        let lambda: f32 = ckpt.meta("stage.lambda")?;
        let lo: Vec<f32> = ckpt.meta("stage.lo")?;
        let hi: Vec<f32> = ckpt.meta("stage.hi")?;
        let bad = |e: String| CheckpointError::Invalid {
            name: "stage".into(),
            reason: e,
        };
        let fit = match ckpt.meta::<BoundsFit>("stage.fit") {
            Err(CheckpointError::Missing(_)) => BoundsFit::Clip,
            other => other?,
        };
        let view = match ckpt.meta::<BaseView>("stage.base_view") {
            Err(CheckpointError::Missing(_)) => BaseView::Raw,
            other => other?,
        };
        let space = BoxSpace::new(lo, hi).map_err(|e| bad(e.to_string()))?;
        Ok(Self::new(space, lambda)
            .map_err(|e| bad(e.to_string()))?
            .with_fit(fit)
            .with_base_view(view))
    }
}

/// Errors of a residual stage acting as a policy.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The base policy failed.
    #[error("base policy: {0}")]
    Base(Box<dyn std::error::Error + Send + Sync>),
    /// The actor failed.
    #[error("residual actor: {0}")]
    Actor(#[from] NnError),
    /// The residual map rejected its inputs.
    #[error(transparent)]
    Residual(#[from] ResidualError),
    /// The observation does not fit the actor's input.
    #[error(
        "observation length {got} plus action dimension does not match actor input {expected}"
    )]
    Dimension {
        /// Actor input length.
        expected: usize,
        /// Observation length.
        got: usize,
    },
}

/// A residual stage: base policy `B`, actor `A`, map `a_e = clip(a_b + δ ⊙ u)`.
///
/// In deterministic mode (`u = tanh(μ)`) it is a [`BasePolicy`], so stages nest:
/// `Residual<Residual<B, A1>, A2>` is boosting with two learned stages.
#[derive(Debug, Clone)]
pub struct Residual<B, A> {
    base: B,
    actor: A,
    map: ResidualMap,
    input: Vec<f32>,
    a_base: Vec<f32>,
    u: Vec<f32>,
}

impl<B: BasePolicy, A: ResidualActor> Residual<B, A> {
    /// Composes a stage, checking that base, actor and map agree on `m`.
    pub fn new(base: B, actor: A, map: ResidualMap) -> Result<Self, ResidualError> {
        let m = map.space().dim();
        for got in [base.action_dim(), actor.action_dim()] {
            if got != m {
                return Err(SpaceError::Dimension { expected: m, got }.into());
            }
        }
        Ok(Self {
            base,
            actor,
            map,
            input: Vec::new(),
            a_base: vec![0.0; m],
            u: vec![0.0; m],
        })
    }

    /// The base policy.
    pub fn base(&self) -> &B {
        &self.base
    }

    /// The base policy, mutably.
    pub fn base_mut(&mut self) -> &mut B {
        &mut self.base
    }

    /// The actor.
    pub fn actor(&self) -> &A {
        &self.actor
    }

    /// The residual map.
    pub fn map(&self) -> &ResidualMap {
        &self.map
    }

    /// Splits the stage into its parts.
    pub fn into_parts(self) -> (B, A, ResidualMap) {
        (self.base, self.actor, self.map)
    }

    /// The deterministic action and its parts: writes `a_e` into `out` and returns
    /// `(a_b, u)` with `u = tanh(μ(s, a_b))`.
    pub fn act_deterministic(
        &mut self,
        input: &BaseInput<'_>,
        out: &mut [f32],
    ) -> Result<(&[f32], &[f32]), StageError> {
        self.prepare(input)?;
        self.actor.mode(&self.input, &mut self.u)?;
        self.map
            .apply_within(input.bounds, &self.a_base, &self.u, out)?;
        Ok((&self.a_base, &self.u))
    }

    /// A stochastic action: `u ~ π_θ(·|s, a_b)` drawn with `rng`, `a_e` into `out`;
    /// returns `(a_b, u)`.
    pub fn act_stochastic(
        &mut self,
        input: &BaseInput<'_>,
        rng: &mut dyn RngCore,
        out: &mut [f32],
    ) -> Result<(&[f32], &[f32]), StageError> {
        self.prepare(input)?;
        self.actor.sample(&self.input, rng, &mut self.u)?;
        self.map
            .apply_within(input.bounds, &self.a_base, &self.u, out)?;
        Ok((&self.a_base, &self.u))
    }

    /// `a_b = π_b(input)` and the actor input `(s, v(a_b))`.
    fn prepare(&mut self, input: &BaseInput<'_>) -> Result<(), StageError> {
        let m = self.map.space().dim();
        if input.obs.len() + m != self.actor.input_dim() {
            return Err(StageError::Dimension {
                expected: self.actor.input_dim(),
                got: input.obs.len(),
            });
        }
        self.base
            .base_action(input, &mut self.a_base)
            .map_err(|e| StageError::Base(Box::new(e)))?;
        self.input.clear();
        self.input.extend_from_slice(input.obs);
        self.map.view_base_into(&self.a_base, &mut self.input);
        Ok(())
    }

    /// This stage acting stochastically with its own generator seeded by `seed` (for
    /// exploration-like rollouts; [`Residual`] itself is the deterministic policy).
    pub fn into_stochastic(self, seed: u64) -> Stochastic<B, A> {
        Stochastic {
            stage: self,
            rng: SeededRng::seed_from_u64(seed),
        }
    }
}

/// A residual stage as a stochastic policy: `a_e = clip(a_b + δ ⊙ u)`, `u ~ π_θ(·|s, a_b)`,
/// drawn from its own seeded generator (same seed, same actions).
#[derive(Debug, Clone)]
pub struct Stochastic<B, A> {
    stage: Residual<B, A>,
    rng: SeededRng,
}

impl<B, A> Stochastic<B, A> {
    /// The deterministic stage back.
    pub fn into_deterministic(self) -> Residual<B, A> {
        self.stage
    }
}

impl<B: BasePolicy, A: ResidualActor> BasePolicy for Stochastic<B, A> {
    type Error = StageError;

    fn action_dim(&self) -> usize {
        self.stage.map.space().dim()
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), StageError> {
        self.stage
            .act_stochastic(input, &mut self.rng, out)
            .map(|_| ())
    }
}

impl<B: BasePolicy, A: PersistActor> Residual<B, A> {
    /// Saves the actor weights, `λ` and the bounds to `path` (safetensors, atomic).
    /// The base is not saved: it is code (or its own stored stage).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        let mut ckpt = Checkpoint::default();
        self.actor.save_into("actor", &mut ckpt)?;
        self.map.save_into(&mut ckpt)?;
        ckpt.write(path)
    }

    /// Loads a stage saved by [`Self::save`] on top of `base`.
    pub fn load(base: B, path: impl AsRef<Path>) -> Result<Self, CheckpointError> {
        Self::from_checkpoint(base, &Checkpoint::read(path)?)
    }

    /// The stage stored in `ckpt` (as [`Self::save`] writes it) on top of `base`.
    pub(crate) fn from_checkpoint(base: B, ckpt: &Checkpoint) -> Result<Self, CheckpointError> {
        let actor = A::load_from("actor", ckpt)?;
        let map = ResidualMap::load_from(ckpt)?;
        Self::new(base, actor, map).map_err(|e| CheckpointError::Invalid {
            name: "stage".into(),
            reason: e.to_string(),
        })
    }
}

impl<B: BasePolicy, A: ResidualActor> BasePolicy for Residual<B, A> {
    type Error = StageError;

    fn action_dim(&self) -> usize {
        self.map.space().dim()
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), StageError> {
        self.act_deterministic(input, out).map(|_| ())
    }
}
