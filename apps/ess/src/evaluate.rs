//! Playing a policy through whole days of the AC environment, and what each day gives.

use rdrl::{BaseInput, BasePolicy, Environment};
use serde::{Deserialize, Serialize};

use crate::data::{DT_H, SLOTS};
use crate::env::{AcStep, EssEnv, EssError, BAND, VIOLATION_TOL_PU};

/// One evaluated day.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DayResult {
    /// `YYYY-MM-DD`.
    pub date: String,
    /// Σ saving, € (the first reward component's day sum).
    pub saving_eur: f64,
    /// Σ voltage penalty (the second component's day sum, ≤ 0).
    pub voltage_penalty: f64,
    /// Steps with a battery bus outside `[0.95, 1.05]` p.u. after the action by more than
    /// [`VIOLATION_TOL_PU`].
    pub violation_steps: usize,
    /// Energy through the batteries, `Σ |p| Δt`, kWh.
    pub energy_moved_kwh: f64,
    /// Lowest battery-bus voltage of the day, p.u.
    pub v_min_pu: f64,
    /// `saving_eur + voltage_penalty`.
    pub day_return: f64,
}

/// A day that could not be played.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EssError),
    /// The policy failed.
    #[error("policy: {0}")]
    Policy(Box<dyn std::error::Error + Send + Sync>),
}

/// Plays `policy` through day `day` of `env` (actions clipped to the step's bounds, as
/// in training) and sums what it gives.
pub fn play_day<P: BasePolicy>(
    env: &mut EssEnv,
    policy: &mut P,
    day: usize,
) -> Result<DayResult, RolloutError> {
    play_day_observed(env, policy, day, |_, _| {})
}

/// [`play_day`], telling `on_step` the slot and the AC results of every step (for checks
/// against a plan, such as the oracle's exactness).
pub fn play_day_observed<P: BasePolicy>(
    env: &mut EssEnv,
    policy: &mut P,
    day: usize,
    mut on_step: impl FnMut(usize, &AcStep),
) -> Result<DayResult, RolloutError> {
    let mut obs = env.start_day(day)?;
    let date = env.series().days[day].date.clone();
    let m = env.action_space().dim();
    let mut action = vec![0.0f32; m];
    let mut r = DayResult {
        date,
        saving_eur: 0.0,
        voltage_penalty: 0.0,
        violation_steps: 0,
        energy_moved_kwh: 0.0,
        v_min_pu: f64::INFINITY,
        day_return: 0.0,
    };
    for _ in 0..SLOTS {
        policy
            .base_action(&BaseInput::from_env(&*env, &obs), &mut action)
            .map_err(|e| RolloutError::Policy(Box::new(e)))?;
        env.action_bounds()
            .clip(&mut action)
            .map_err(|e| RolloutError::Policy(Box::new(e)))?;
        let st = env.step(&action)?;
        r.saving_eur += st.reward[0];
        r.voltage_penalty += st.reward[1];
        if let Some(ac) = env.last_step() {
            on_step(ac.slot, ac);
            let vs: Vec<f64> = env.battery_buses().iter().map(|&b| ac.vm_pu[b]).collect();
            r.v_min_pu = vs.iter().copied().fold(r.v_min_pu, f64::min);
            if vs.iter().any(|v| (1.0 - v).abs() > BAND + VIOLATION_TOL_PU) {
                r.violation_steps += 1;
            }
            r.energy_moved_kwh += ac.power_kw.iter().map(|p| p.abs() * DT_H).sum::<f64>();
        }
        obs = st.obs;
        if st.status.is_done() {
            break;
        }
    }
    r.day_return = r.saving_eur + r.voltage_penalty;
    Ok(r)
}

/// [`play_day`] on each of `days`.
pub fn play_days<P: BasePolicy>(
    env: &mut EssEnv,
    policy: &mut P,
    days: &[usize],
) -> Result<Vec<DayResult>, RolloutError> {
    days.iter().map(|&d| play_day(env, policy, d)).collect()
}
