//! The run key: the hash of exactly what a run's numbers depend on, so that a run is
//! recomputed when one of them changes and never because of a setting it does not read.
//!
//! What each method reads, and so what its key holds (besides the format version, the
//! network's numbers and the profile's values):
//!
//! | method           | settings keyed                                                           |
//! |------------------|--------------------------------------------------------------------------|
//! | MBO              | method, seed, env, OPF without `rx_scale`, devices                        |
//! | AMBO             | method, seed, env, OPF, devices                                           |
//! | droop            | method, seed, env, OPF without `rx_scale`, devices with `p_max_mw`, curve |
//! | DRL, RDRL, BRDRL | the whole resolved configuration, as below                               |
//!
//! Devices enter by kind, bus and `q_max_mvar`; `p_max_mw` only for a run on the droop,
//! whose rating is `S = hypot(Q̄, P̄)` (no other method reads it). `rx_scale` enters only
//! for a run that plans on the approximate network (AMBO, a residual on AMBO). A learner's
//! `twin_critics` enters as the number of twins it gives (unset means `γ > 0`), and its
//! matmul thread count as 1 (it changes no bit, tested). The case and profile enter by
//! their contents' hashes, never by their paths.
//!
//! [`legacy_run_key`] is the key of the store before this scheme (every setting, `p_max_mw`
//! and `rx_scale` always, `twin_critics` as written), kept so that `vvc seal` can move a
//! finished run of that store to today's key without recomputing it.

use serde_json::{to_value, Map, Value};

use super::*;
use crate::device::Device;
use crate::experiment::provenance::{hash_json, hash_profile};

/// The keying scheme of [`run_key`] (2: each method keys only what it reads; 1 is
/// [`legacy_run_key`]'s).
const KEY_SCHEME: u32 = 2;

/// The result format of the store the legacy key belongs to.
const LEGACY_FORMAT: u32 = 2;

/// Whether `cfg` plans on the approximate network, so reads `opf.rx_scale`.
pub(super) fn reads_rx_scale(cfg: &RunConfig) -> bool {
    cfg.method == Method::Ambo || cfg.method.base() == Some(BaseKind::Ambo)
}

/// The devices as the run's numbers see them: `p_max_mw` only for a run on the droop.
fn keyed_devices(specs: &[Device], droop: bool) -> Result<Value, serde_json::Error> {
    specs
        .iter()
        .map(|d| {
            let mut v = Map::new();
            v.insert("kind".into(), to_value(d.kind)?);
            v.insert("bus_number".into(), to_value(d.bus_number)?);
            v.insert("q_max_mvar".into(), to_value(d.q_max_mvar)?);
            if droop {
                v.insert("p_max_mw".into(), to_value(d.p_max_mw)?);
            }
            Ok(Value::Object(v))
        })
        .collect::<Result<Vec<Value>, serde_json::Error>>()
        .map(Value::Array)
}

/// The OPF settings a run reads: `rx_scale` only when it plans on the approximate network.
pub(super) fn keyed_opf(cfg: &RunConfig) -> crate::opf::OpfConfig {
    let mut opf = cfg.opf.clone();
    if !reads_rx_scale(cfg) {
        opf.rx_scale = None;
    }
    opf
}

/// What enters the key of the resolved configuration `resolved` run on `specs`.
fn keyed_settings(resolved: &RunConfig, specs: &[Device]) -> Result<Value, serde_json::Error> {
    let devices = keyed_devices(specs, resolved.uses_droop())?;
    let opf = keyed_opf(resolved);
    Ok(if resolved.method.learns() {
        let mut sac = resolved.sac.clone();
        sac.threads = 1;
        sac.twin_critics = Some(resolved.sac.twins() == 2);
        let mut v = serde_json::to_value(RunConfig {
            case: String::new(),
            profile: None,
            provenance: None,
            devices: None,
            opf,
            sac,
            ..resolved.clone()
        })?;
        if let Value::Object(m) = &mut v {
            m.insert("devices".into(), devices);
        }
        v
    } else {
        let mut v = Map::new();
        v.insert("method".into(), to_value(resolved.method)?);
        v.insert("seed".into(), to_value(resolved.seed)?);
        v.insert("env".into(), to_value(&resolved.env)?);
        v.insert("opf".into(), to_value(&opf)?);
        v.insert("devices".into(), devices);
        v.insert("droop".into(), to_value(resolved.droop)?);
        Value::Object(v)
    })
}

/// The provenance of the resolved configuration `resolved` (devices `specs`, network
/// `net`, profile `profile`): the inputs' hashes and the run key.
pub(super) fn provenance(
    resolved: &RunConfig,
    net: &Network,
    specs: &[Device],
    profile: &Profile,
) -> Result<Provenance, String> {
    let network = net.content_hash();
    let profile = hash_profile(profile);
    let settings = keyed_settings(resolved, specs).map_err(|e| e.to_string())?;
    let run_key = hash_json(&(FORMAT_VERSION, KEY_SCHEME, &network, &profile, &settings));
    Ok(Provenance {
        vvc_version: env!("CARGO_PKG_VERSION").to_string(),
        format: FORMAT_VERSION,
        network,
        devices: hash_json(specs),
        profile,
        run_key,
        code: Some(code_identity()),
    })
}

/// The run key the store before [`KEY_SCHEME`] 2 gave the resolved configuration
/// `resolved` (with the inputs' hashes of `provenance`): every setting keyed, for a
/// learner the whole configuration with the thread count as 1.
pub(super) fn legacy_run_key(
    resolved: &RunConfig,
    provenance: &Provenance,
) -> Result<String, serde_json::Error> {
    let resolved = RunConfig {
        provenance: None,
        ..resolved.clone()
    };
    let key_json = if resolved.method.learns() {
        serde_json::to_string(&RunConfig {
            case: String::new(),
            profile: None,
            sac: rdrl::SacConfig {
                threads: 1,
                ..resolved.sac.clone()
            },
            ..resolved.clone()
        })
    } else if resolved.method == Method::Droop {
        serde_json::to_string(&(
            &resolved.method,
            resolved.seed,
            &resolved.env,
            &resolved.opf,
            &resolved.devices,
            &resolved.droop,
        ))
    } else {
        serde_json::to_string(&(
            &resolved.method,
            resolved.seed,
            &resolved.env,
            &resolved.opf,
            &resolved.devices,
        ))
    }?;
    Ok(hash_json(&(
        LEGACY_FORMAT,
        &provenance.network,
        &provenance.devices,
        &provenance.profile,
        key_json.as_str(),
    )))
}
