//! Load and generation profiles and the per-step scenarios drawn from them.
//!
//! A profile holds two normalised series (maximum 1.0) at 96 fifteen-minute steps a day.
//! The scenario of step `t` follows the authors' setup: every bus's load P and Q are the
//! nominal values times `load[t] · ξ_i`, and every IB-ER's active power is
//! `gen_scale · max(gen[t], 0) · ξ_j` MW, with every `ξ` drawn i.i.d. from
//! `U(1 − noise, 1 + noise)` (the paper's 20 % noise: `noise = 0.2`).
//!
//! The draws of step `t` come from a generator seeded by `(seed, t)` alone, so a scenario
//! is a pure function of the seed and the step: every method of an experiment sees the
//! same scenarios, and cached model-based actions stay valid. The generator is
//! [`ScenarioRng`], ChaCha12 by name (the algorithm `rdrl::SeededRng` uses too), not
//! `rand`'s `StdRng`, whose algorithm a `rand` release may change: the draws are the same
//! bits `StdRng` gave under `rand` 0.8 (tested), so no committed result moved.

use std::path::Path;

use rand::SeedableRng;
use rand_distr::{Distribution, Uniform};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::device::Scenario;

/// Steps per day (15-minute resolution).
pub const STEPS_PER_DAY: usize = 96;

/// The embedded 401-day profile (`apps/grid/data/profiles/load_gen_96.csv`).
const EMBEDDED_CSV: &str = include_str!("../data/profiles/load_gen_96.csv");

/// Lowest generation level accepted: readings in `[-GEN_NOISE_FLOOR, 0)` are sensor
/// noise around zero (the embedded profile has −0.0019 every night) and count as 0.
pub const GEN_NOISE_FLOOR: f64 = 0.01;

/// Largest load or generation level accepted (profiles are normalised to a maximum of 1).
pub const MAX_LEVEL: f64 = 100.0;

/// Most days a profile may hold (about 270 years; the embedded one has 401).
pub const MAX_DAYS: usize = 100_000;

/// A profile that could not be read.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("cannot read profile `{path}`: {reason}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error text.
        reason: String,
    },
    /// The header lacks a required column.
    #[error("{file}: header has no `{column}` column (need `load` and `gen`)")]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: &'static str,
    },
    /// A data row is malformed.
    #[error("{file}:{line}: {message}")]
    Row {
        /// The file.
        file: String,
        /// 1-based line in the file (the header is line 1).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The series is not a whole number of days.
    #[error("{file}: {rows} rows is not a whole number of {STEPS_PER_DAY}-step days")]
    PartialDay {
        /// The file.
        file: String,
        /// Data rows read.
        rows: usize,
    },
}

/// Normalised load and generation levels per 15-minute step.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Load level per step (max 1.0).
    pub load: Vec<f64>,
    /// Generation level per step (max 1.0; slightly negative values are clipped at use).
    pub gen: Vec<f64>,
}

impl Profile {
    /// The embedded profile of the authors (401 days).
    pub fn embedded() -> Result<Profile, ProfileError> {
        Profile::parse_csv(EMBEDDED_CSV, "<embedded>/load_gen_96.csv")
    }

    /// Reads a profile CSV file; see [`Profile::parse_csv`] for the format.
    pub fn from_path(path: &Path) -> Result<Profile, ProfileError> {
        let text = crate::input::read_text(path).map_err(|e| ProfileError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Profile::parse_csv(&text, &path.display().to_string())
    }

    /// Parses a CSV with a header naming at least the columns `load` and `gen` (others,
    /// such as `step,day,slot`, are ignored); one row per 15-minute step, whole days only.
    /// Values must be finite and at most [`MAX_LEVEL`]; loads non-negative, generation
    /// at least `-GEN_NOISE_FLOOR` (the authors' data has readings of −0.0019 at night,
    /// which count as zero). At most [`MAX_DAYS`] days.
    pub fn parse_csv(text: &str, file: &str) -> Result<Profile, ProfileError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let row_err = |line: usize, message: String| ProfileError::Row {
            file: file.to_string(),
            line,
            message,
        };
        let headers = reader
            .headers()
            .map_err(|e| row_err(1, e.to_string()))?
            .clone();
        let column = |name: &'static str| {
            let mut at = headers.iter().enumerate().filter(|(_, h)| *h == name);
            let first = at.next().map(|(i, _)| i);
            if let Some((second, _)) = at.next() {
                return Err(row_err(
                    1,
                    format!(
                        "column `{name}` appears twice (columns {} and {}): which one is meant is not clear",
                        first.unwrap_or(0) + 1,
                        second + 1
                    ),
                ));
            }
            first.ok_or(ProfileError::MissingColumn {
                file: file.to_string(),
                column: name,
            })
        };
        let (load_col, gen_col) = (column("load")?, column("gen")?);
        let mut profile = Profile {
            load: Vec::new(),
            gen: Vec::new(),
        };
        for (k, record) in reader.records().enumerate() {
            let line = k + 2;
            if k >= MAX_DAYS * STEPS_PER_DAY {
                return Err(row_err(
                    line,
                    format!("more than {MAX_DAYS} days of {STEPS_PER_DAY} steps"),
                ));
            }
            let record = record.map_err(|e| row_err(line, e.to_string()))?;
            let field = |col: usize, name: &str| -> Result<f64, ProfileError> {
                let text = record.get(col).unwrap_or("");
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    _ => Err(row_err(
                        line,
                        format!("`{name}` value `{text}` is not a finite number"),
                    )),
                }
            };
            let load = field(load_col, "load")?;
            if load < 0.0 {
                return Err(row_err(line, format!("`load` value {load} is negative")));
            }
            let gen = field(gen_col, "gen")?;
            if gen < -GEN_NOISE_FLOOR {
                return Err(row_err(
                    line,
                    format!(
                        "`gen` value {gen:?} is negative (only readings down to -{GEN_NOISE_FLOOR}, \
                         sensor noise around zero, are accepted and then count as 0)"
                    ),
                ));
            }
            for (name, v) in [("load", load), ("gen", gen)] {
                if v > MAX_LEVEL {
                    return Err(row_err(
                        line,
                        format!(
                            "`{name}` value {v:?} is out of range: profile levels are normalised \
                             (maximum 1.0), at most {MAX_LEVEL} is accepted"
                        ),
                    ));
                }
            }
            profile.load.push(load);
            profile.gen.push(gen);
        }
        let rows = profile.load.len();
        if rows == 0 || !rows.is_multiple_of(STEPS_PER_DAY) {
            return Err(ProfileError::PartialDay {
                file: file.to_string(),
                rows,
            });
        }
        Ok(profile)
    }

    /// Number of whole days.
    pub fn n_days(&self) -> usize {
        self.load.len() / STEPS_PER_DAY
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.load.len()
    }
}

/// The generator of the scenario draws: ChaCha12, whose output `rand_chacha` keeps stable
/// across releases.
pub type ScenarioRng = rand_chacha::ChaCha12Rng;

/// How scenarios are drawn from a profile. Built only through [`ScenarioConfig::new`] (a
/// TOML or JSON table deserialises through it), so every value is in range and drawing
/// cannot fail.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawScenarioConfig")]
pub struct ScenarioConfig {
    /// Half-width of the multiplicative uniform noise: factors from `U(1 − noise, 1 + noise)`.
    noise: f64,
    /// IB-ER active power at generation level 1.0, MW (1.5 for 33/69-bus, 2 for 118-bus).
    gen_scale_mw: f64,
}

/// The serde form of a [`ScenarioConfig`], checked by `TryFrom`.
#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct RawScenarioConfig {
    noise: f64,
    gen_scale_mw: f64,
}

impl Default for RawScenarioConfig {
    fn default() -> Self {
        let d = ScenarioConfig::default();
        RawScenarioConfig {
            noise: d.noise,
            gen_scale_mw: d.gen_scale_mw,
        }
    }
}

impl TryFrom<RawScenarioConfig> for ScenarioConfig {
    type Error = String;

    fn try_from(raw: RawScenarioConfig) -> Result<Self, String> {
        ScenarioConfig::new(raw.noise, raw.gen_scale_mw)
    }
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        ScenarioConfig {
            noise: 0.2,
            gen_scale_mw: 1.5,
        }
    }
}

impl ScenarioConfig {
    /// Noise half-width `noise ∈ [0, 1)` and IB-ER scale `gen_scale_mw ≥ 0` (finite), MW.
    pub fn new(noise: f64, gen_scale_mw: f64) -> Result<ScenarioConfig, String> {
        let cfg = ScenarioConfig {
            noise,
            gen_scale_mw,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Half-width of the multiplicative uniform noise.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// IB-ER active power at generation level 1.0, MW.
    pub fn gen_scale_mw(&self) -> f64 {
        self.gen_scale_mw
    }

    /// The paper's setting for a case: `gen_scale` 2 MW for case118zh, 1.5 MW otherwise.
    pub fn paper(case_name: &str) -> ScenarioConfig {
        ScenarioConfig {
            gen_scale_mw: if case_name == "case118zh" { 2.0 } else { 1.5 },
            ..ScenarioConfig::default()
        }
    }

    /// Checks `0 ≤ noise < 1` and `0 ≤ gen_scale_mw ≤` [`crate::device::MAX_RATING`]
    /// (the IB-ERs' output is the profile's level times it; the same bound as a device's
    /// rating).
    fn validate(&self) -> Result<(), String> {
        if !(0.0..1.0).contains(&self.noise) {
            return Err(format!(
                "scenario noise must be in [0, 1), got {}",
                self.noise
            ));
        }
        let max = crate::device::MAX_RATING;
        if !(0.0..=max).contains(&self.gen_scale_mw) {
            return Err(format!(
                "gen_scale_mw must be in 0..={max:e} MW, got {:e}",
                self.gen_scale_mw
            ));
        }
        Ok(())
    }
}

/// Draws the scenario of step `t` (`t` wraps around the profile's length) for a network
/// of `n_bus` buses with `n_ib_er` IB-ERs.
pub fn draw_scenario(
    profile: &Profile,
    cfg: &ScenarioConfig,
    seed: u64,
    t: usize,
    n_bus: usize,
    n_ib_er: usize,
) -> Scenario {
    let k = t % profile.n_steps();
    let mut rng = ScenarioRng::seed_from_u64(step_seed(seed, t as u64));
    let noise = Uniform::new_inclusive(1.0 - cfg.noise, 1.0 + cfg.noise);
    let load = profile.load[k];
    let gen = profile.gen[k].max(0.0) * cfg.gen_scale_mw;
    Scenario {
        load_multiplier: (0..n_bus).map(|_| load * noise.sample(&mut rng)).collect(),
        der_p_mw: (0..n_ib_er).map(|_| gen * noise.sample(&mut rng)).collect(),
    }
}

/// SplitMix64 of `seed` and `t`: independent, reproducible generator seeds per step.
fn step_seed(seed: u64, t: u64) -> u64 {
    let mut z = seed ^ t.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scenario generator gives the bits `rand` 0.8's `StdRng` gave (the committed
    /// results were drawn with it), for the uniform draws `draw_scenario` makes.
    #[test]
    fn chacha12_draws_what_std_rng_drew() {
        let noise = Uniform::new_inclusive(0.8, 1.2);
        for seed in [0u64, 1, 2, 7, u64::MAX] {
            let mut a = ScenarioRng::seed_from_u64(step_seed(seed, 5));
            let mut b = rand::rngs::StdRng::seed_from_u64(step_seed(seed, 5));
            for _ in 0..200 {
                let (x, y): (f64, f64) = (noise.sample(&mut a), noise.sample(&mut b));
                assert_eq!(x.to_bits(), y.to_bits());
            }
        }
    }

    #[test]
    fn a_scenario_configuration_out_of_range_is_refused_when_read() {
        for bad in [
            "noise = -0.1",
            "noise = nan",
            "noise = 1.0",
            "gen_scale_mw = -1.0",
            "gen_scale_mw = inf",
        ] {
            let err = toml::from_str::<ScenarioConfig>(bad)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("noise") || err.contains("gen_scale_mw"),
                "{bad}: {err}"
            );
        }
        let ok: ScenarioConfig = toml::from_str("noise = 0.1").unwrap();
        assert_eq!((ok.noise(), ok.gen_scale_mw()), (0.1, 1.5));
        assert!(toml::from_str::<ScenarioConfig>("nois = 0.1").is_err());
    }
}
