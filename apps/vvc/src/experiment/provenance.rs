//! Content hashes of everything that determines a result, so that a cache entry or a
//! finished run is reused exactly when its inputs are the same numbers, never because a
//! name or a path matches.
//!
//! Each hash is SHA-256 (hex) over a canonical byte form: the parsed network's numbers
//! (its serde form without the case name), the device set, the profile's `f64` values
//! (their bits), and the resolved settings a run reads (JSON, with the case and profile
//! *paths* replaced by those hashes; what each method's key holds is in
//! `experiment/run/key.rs`). [`FORMAT_VERSION`] enters every key, so a change of the
//! result format or of what a run computes invalidates old results.

use runs::CodeIdentity;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::device::Device;
use crate::network::Network;
use crate::profile::Profile;

/// Version of what a run computes and writes; bump it when results change meaning.
pub const FORMAT_VERSION: u32 = 2;

use runs::hash::hex;
pub use runs::hash::{hash_json, sha256_hex};

/// Hash of the profile's load and generation levels (exact bits).
pub fn hash_profile(profile: &Profile) -> String {
    let mut h = Sha256::new();
    for series in [&profile.load, &profile.gen] {
        h.update((series.len() as u64).to_le_bytes());
        for x in series.iter() {
            h.update(x.to_bits().to_le_bytes());
        }
    }
    hex(&h.finalize())
}

/// What produced a result: recorded in `config.toml` and `summary.json`. Fields a newer
/// version adds are ignored when read (its summaries are read, not refused); a newer
/// [`FORMAT_VERSION`] is a conflict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The `vvc` crate version that ran.
    pub vvc_version: String,
    /// [`FORMAT_VERSION`].
    pub format: u32,
    /// [`Network::content_hash`] of the accurate network.
    pub network: String,
    /// Hash of the device set.
    pub devices: String,
    /// [`hash_profile`].
    pub profile: String,
    /// Hash of the network's and the profile's hashes and of the resolved settings the
    /// run reads (devices among them, `p_max_mw` only for a run on the droop): the run's
    /// identity.
    pub run_key: String,
    /// The code that ran it (`None` in results of a vvc before code identities). Not part
    /// of the run key: a finished run is the same result whoever computed it, but a
    /// checkpoint is resumed only by the code that wrote it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<CodeIdentity>,
}

impl Provenance {
    /// The provenance of a resolved configuration (`config_json` without paths).
    pub fn new(net: &Network, devices: &[Device], profile: &Profile, config_json: &str) -> Self {
        let network = net.content_hash();
        let devices = hash_json(devices);
        let profile = hash_profile(profile);
        let run_key = hash_json(&(FORMAT_VERSION, &network, &devices, &profile, config_json));
        Provenance {
            vvc_version: env!("CARGO_PKG_VERSION").to_string(),
            format: FORMAT_VERSION,
            network,
            devices,
            profile,
            run_key,
            code: Some(super::run::code_identity()),
        }
    }

    /// The first 16 hex digits of the run key (for file names and messages); the whole
    /// key when a damaged one is shorter.
    pub fn short_key(&self) -> &str {
        runs::hash::short(&self.run_key, 16)
    }
}
