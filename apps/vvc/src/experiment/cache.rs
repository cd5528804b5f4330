//! The shared cache of model-based action tables (`<out>/cache/`), keyed on content.
//!
//! A table's key is the SHA-256 of everything its rows depend on: the format version, the
//! network's numbers, the devices (kind, bus, `q_max_mvar`: the OPF reads no `p_max_mw`),
//! the profile's values, the scenario and OPF settings (`rx_scale` for AMBO only), the
//! model (MBO or AMBO) and the seed — not the number of steps: a table's rows are
//! computed in order from its first step (each step's power flow starts from the voltages
//! the step before left, so a row's last bits depend on the rows before it, back to the
//! first), and a table of 300 days serves, bit for bit, every run of the same first step
//! and fewer days. The file is `<model>-<key>-<first step>+<steps>.json`; the key is
//! stored inside it, and it
//! is sealed with the SHA-256 of its content ([`runs::hash::write_sealed`]); a table is
//! trusted only if its hash, the key, the step range, the row count and every row's shape
//! and values check out. A table that fails is
//! moved to `<out>/.quarantine/` with a message (never deleted) and recomputed. One
//! process computes a missing table under a file lock while the others wait and then read
//! it.

use std::path::{Path, PathBuf};

use serde::Serialize;

use runs::hash::{read_sealed, SealError};
use runs::{FileLock, IoError};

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
    /// First absolute step and number of steps wanted (not part of the key).
    pub steps: (usize, usize),
}

/// A device as a table's rows see it.
#[derive(Serialize)]
struct KeyDevice {
    kind: crate::device::DeviceKind,
    bus_number: usize,
    q_max_mvar: f64,
}

impl TableSpec<'_> {
    /// The content key (hex SHA-256).
    pub fn key(&self) -> String {
        #[derive(Serialize)]
        struct Key<'b> {
            format: u32,
            network: &'b str,
            devices: Vec<KeyDevice>,
            profile: &'b str,
            scenario: &'b ScenarioConfig,
            opf: OpfConfig,
            model: &'static str,
            seed: u64,
        }
        let mut opf = self.opf.clone();
        if self.model == PolicyModel::Accurate {
            opf.rx_scale = None; // the accurate network is not scaled
        }
        hash_json(&Key {
            format: FORMAT_VERSION,
            network: self.input_hashes.0,
            devices: self
                .devices
                .devices()
                .iter()
                .map(|d| KeyDevice {
                    kind: d.kind,
                    bus_number: d.bus_number,
                    q_max_mvar: d.q_max_mvar,
                })
                .collect(),
            profile: self.input_hashes.1,
            scenario: self.scenario,
            opf,
            model: self.model_label(),
            seed: self.seed,
        })
    }

    fn model_label(&self) -> &'static str {
        match self.model {
            PolicyModel::Accurate => "mbo",
            _ => "ambo",
        }
    }

    /// Whether `table` is a complete, well-formed table of this spec's key over the steps
    /// `range` (first, count).
    fn accepts(&self, table: &ActionTable, key: &str, range: (usize, usize)) -> bool {
        let (first, n) = range;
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

/// What reading a cached table found.
enum Cached {
    Good(ActionTable),
    Missing,
    /// Present but not trustworthy: why.
    Bad(String),
}

fn read_table(
    path: &Path,
    spec: &TableSpec<'_>,
    key: &str,
    range: (usize, usize),
) -> Result<Cached, IoError> {
    match read_sealed::<ActionTable>(path) {
        Ok(t) if spec.accepts(&t, key, range) => Ok(Cached::Good(t)),
        Ok(_) => Ok(Cached::Bad(format!(
            "`{}` is not a complete table of its key (rows, steps or values)",
            path.display()
        ))),
        Err(SealError::Io(e)) if e.is_not_found() => Ok(Cached::Missing),
        Err(SealError::Io(e)) => Err(e),
        Err(e) => Ok(Cached::Bad(e.to_string())),
    }
}

/// The cached table of `spec` in `dir` (`<out>/cache`): the steps it asks for, cut from
/// any stored table of its key that covers them, or else computed (once, by one process)
/// and stored; a table that does not check out is quarantined (told to `notice`) and
/// not used.
pub fn cached_table(
    dir: &Path,
    spec: &TableSpec<'_>,
    notice: &dyn Fn(&str),
) -> Result<ActionTable, CacheError> {
    let key = spec.key();
    let stem = format!("{}-{}-", spec.model_label(), &key[..24]);
    let (first, n) = spec.steps;
    // A stored table of the same first step and more steps serves this one: its first
    // `n` rows are the rows a table of `n` steps computes.
    for (path, range) in stored_ranges(dir, &stem)? {
        let covers = range.0 == first && n <= range.1;
        if !covers || range == spec.steps {
            continue;
        }
        if let Some(t) = checked_table(dir, &path, spec, &key, range, notice)? {
            return Ok(cut(t, spec.steps));
        }
    }
    let path = dir.join(format!("{stem}{first}+{n}.json"));
    if let Some(t) = checked_table(dir, &path, spec, &key, spec.steps, notice)? {
        return Ok(t);
    }
    let _lock = FileLock::acquire_telling(&path.with_extension("lock"), notice)?;
    // Another process may have computed it while this one waited.
    if let Some(t) = checked_table(dir, &path, spec, &key, spec.steps, notice)? {
        return Ok(t);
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
        first,
        n,
        |_| {},
    )?;
    table.key = key;
    runs::hash::write_sealed(&path, &table)?;
    Ok(table)
}

/// A stored table's file and the step range (first, count) its name gives.
type StoredRange = (PathBuf, (usize, usize));

/// The stored tables in `dir` whose names start with `stem`, widest first.
fn stored_ranges(dir: &Path, stem: &str) -> Result<Vec<StoredRange>, IoError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(runs::io::io_err("cannot list", dir)(e)),
    };
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(runs::io::io_err("cannot list", dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let range = name
            .strip_prefix(stem)
            .and_then(|r| r.strip_suffix(".json"))
            .and_then(|r| r.split_once('+'))
            .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)));
        if let Some(range) = range {
            found.push((entry.path(), range));
        }
    }
    found.sort_by_key(|(path, (_, n))| (std::cmp::Reverse(*n), path.clone()));
    Ok(found)
}

/// The table at `path` if it is a good table of `key` over `range`; one present but bad
/// is moved to quarantine under its lock (told to `notice`) and `None` returned.
fn checked_table(
    dir: &Path,
    path: &Path,
    spec: &TableSpec<'_>,
    key: &str,
    range: (usize, usize),
    notice: &dyn Fn(&str),
) -> Result<Option<ActionTable>, IoError> {
    match read_table(path, spec, key, range)? {
        Cached::Good(t) => return Ok(Some(t)),
        Cached::Missing => return Ok(None),
        Cached::Bad(_) => {}
    }
    let _lock = FileLock::acquire_telling(&path.with_extension("lock"), notice)?;
    match read_table(path, spec, key, range)? {
        Cached::Good(t) => Ok(Some(t)), // rewritten while this one waited
        Cached::Missing => Ok(None),
        Cached::Bad(reason) => {
            let out = dir.parent().unwrap_or(dir);
            let to = quarantine_file(out, path)?;
            notice(&format!(
                "{reason}; moved it to `{}` and recomputing it",
                to.display()
            ));
            Ok(None)
        }
    }
}

/// The first `steps.1` rows of `table`, which starts at `steps.0` and has at least as
/// many; its compute time scaled to them.
fn cut(mut table: ActionTable, steps: (usize, usize)) -> ActionTable {
    let n = steps.1.min(table.rows.len());
    table.compute_s *= n as f64 / table.rows.len().max(1) as f64;
    table.rows.truncate(n);
    table
}

/// Moves a bad cache file into `<out>/.quarantine/cache/` (never deletes it).
fn quarantine_file(out: &Path, path: &Path) -> Result<PathBuf, IoError> {
    let quarantine = out.join(runs::store::QUARANTINE_DIR);
    let root = quarantine.join("cache");
    runs::io::refuse_symlink(&quarantine)?;
    runs::io::refuse_symlink(&root)?;
    std::fs::create_dir_all(&root).map_err(runs::io::io_err("cannot create directory", &root))?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let name = path
        .file_name()
        .map_or_else(|| "table".into(), |n| n.to_string_lossy().into_owned());
    let to = root.join(format!("{stamp}-{}-{name}", std::process::id()));
    std::fs::rename(path, &to).map_err(runs::io::io_err("cannot move aside", path))?;
    Ok(to)
}
