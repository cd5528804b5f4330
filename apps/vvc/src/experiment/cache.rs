//! The shared cache of model-based action tables (`<out>/cache/`), keyed on content.
//!
//! A table's key is the SHA-256 of everything its rows depend on: the format version, the
//! network's numbers, the devices, the profile's values, the scenario and OPF settings,
//! the model (MBO or AMBO), the seed and the step range. The key is the file name and is
//! stored inside the file; a table is trusted only if the key, the step range, the row
//! count and every row's shape and values check out — otherwise it is recomputed. One
//! process computes a missing table under a file lock while the others wait and then read
//! it.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::io::{write_json, FileLock, IoError};
use super::provenance::{hash_json, FORMAT_VERSION};
use crate::device::DeviceSet;
use crate::environment::ActionTable;
use crate::network::Network;
use crate::opf::{ModelBasedPolicy, OpfConfig, OpfError, PolicyModel};
use crate::profile::{Profile, ScenarioConfig};

/// Which table: every input of its rows.
pub struct TableSpec<'a> {
    /// The accurate network (AMBO plans on its scaled copy).
    pub net: &'a Network,
    /// The devices.
    pub devices: &'a DeviceSet,
    /// The load/generation profile.
    pub profile: &'a Profile,
    /// [`Network::content_hash`] of `net` and [`hash_profile`](super::provenance::hash_profile)
    /// of `profile`, as the run's provenance already holds them.
    pub input_hashes: (&'a str, &'a str),
    /// Scenario noise and IB-ER scale.
    pub scenario: &'a ScenarioConfig,
    /// OPF settings.
    pub opf: &'a OpfConfig,
    /// Accurate (MBO) or approximate (AMBO).
    pub model: PolicyModel,
    /// Scenario seed.
    pub seed: u64,
    /// First absolute step and number of steps.
    pub steps: (usize, usize),
}

impl TableSpec<'_> {
    /// The content key (hex SHA-256).
    pub fn key(&self) -> String {
        #[derive(Serialize)]
        struct Key<'b> {
            format: u32,
            network: &'b str,
            devices: &'b DeviceSet,
            profile: &'b str,
            scenario: &'b ScenarioConfig,
            opf: &'b OpfConfig,
            model: &'static str,
            seed: u64,
            steps: (usize, usize),
        }
        hash_json(&Key {
            format: FORMAT_VERSION,
            network: self.input_hashes.0,
            devices: self.devices,
            profile: self.input_hashes.1,
            scenario: self.scenario,
            opf: self.opf,
            model: self.model_label(),
            seed: self.seed,
            steps: self.steps,
        })
    }

    fn model_label(&self) -> &'static str {
        match self.model {
            PolicyModel::Accurate => "mbo",
            _ => "ambo",
        }
    }

    /// Whether `table` is a complete, well-formed table of this spec.
    fn accepts(&self, table: &ActionTable, key: &str) -> bool {
        let (first, n) = self.steps;
        let m = self.devices.len();
        table.key == key
            && table.seed == self.seed
            && table.first_step == first
            && table.rows.len() == n
            && table.rows.iter().enumerate().all(|(i, r)| {
                r.step == first + i
                    && r.q_mvar.len() == m
                    && r.q_mvar.iter().all(|q| q.is_finite())
                    && r.loss_kw.is_finite()
                    && r.violation.is_finite()
            })
    }
}

/// A cache failure.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// Building or solving the model-based policy failed.
    #[error(transparent)]
    Opf(#[from] OpfError),
    /// Reading, writing or locking failed.
    #[error(transparent)]
    Io(#[from] IoError),
}

/// The cached table of `spec` in `dir`, computed (once, by one process) if missing or
/// not trustworthy.
pub fn cached_table(dir: &Path, spec: &TableSpec<'_>) -> Result<ActionTable, CacheError> {
    let key = spec.key();
    let path: PathBuf = dir.join(format!("{}-{}.json", spec.model_label(), &key[..24]));
    let read = |path: &Path| -> Option<ActionTable> {
        let text = std::fs::read_to_string(path).ok()?;
        serde_json::from_str(&text)
            .ok()
            .filter(|t| spec.accepts(t, &key))
    };
    if let Some(t) = read(&path) {
        return Ok(t);
    }
    let _lock = FileLock::acquire(&path.with_extension("lock"))?;
    if let Some(t) = read(&path) {
        return Ok(t); // another process computed it while this one waited
    }
    let mut policy = match spec.model {
        PolicyModel::Accurate => {
            ModelBasedPolicy::new(spec.net, spec.devices, PolicyModel::Accurate, spec.opf)
        }
        _ => ModelBasedPolicy::ambo(spec.net, spec.devices, spec.opf),
    }?;
    let mut table = ActionTable::compute(
        &mut policy,
        spec.profile,
        spec.scenario,
        spec.seed,
        spec.steps.0,
        spec.steps.1,
        |_| {},
    )?;
    table.key = key;
    write_json(&path, &table)?;
    Ok(table)
}
