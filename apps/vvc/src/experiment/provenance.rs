//! Content hashes of everything that determines a result, so that a cache entry or a
//! finished run is reused exactly when its inputs are the same numbers, never because a
//! name or a path matches.
//!
//! Each hash is SHA-256 (hex) over a canonical byte form: the parsed network's numbers
//! (its serde form without the case name), the device set, the profile's `f64` values
//! (their bits), and the resolved run configuration (JSON, with the case and profile
//! *paths* replaced by those hashes). [`FORMAT_VERSION`] enters every key, so a change of
//! the result format or of what a run computes invalidates old results.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::device::Device;
use crate::network::Network;
use crate::profile::Profile;

/// Version of what a run computes and writes; bump it when results change meaning.
pub const FORMAT_VERSION: u32 = 2;

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex of a digest.
fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a value's JSON form (struct fields in declaration order; floats in their
/// shortest round-trip form, so equal numbers give equal text).
pub fn hash_json<T: Serialize + ?Sized>(value: &T) -> String {
    sha256_hex(&serde_json::to_vec(value).unwrap_or_default())
}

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

/// What produced a result: recorded in `config.toml` and `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// Hash of all of the above and the resolved configuration: the run's identity.
    pub run_key: String,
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
        }
    }

    /// The first 16 hex digits of the run key (for file names).
    pub fn short_key(&self) -> &str {
        &self.run_key[..16]
    }
}
