//! # runs — the experiment machinery applications share
//!
//! What any application that runs seeded experiments into an output folder needs, and
//! nothing of a particular application (it knows `rdrl` only for its atomic writer):
//!
//! * [`hash`] — SHA-256 content hashes and sealed JSON files (body plus its hash);
//! * [`identity`] — the code identity of a result (crate version, git commit, `Cargo.lock`
//!   hash, CPU features);
//! * [`store`] — the run store: a folder per run, finished / partial / foreign / corrupt,
//!   manifests, checkpoint records, quarantine;
//! * [`io`] — atomic files, CSV/JSON writers, file locks that say whom they wait for;
//! * [`progress`] — the steps a progress display is told of, by cost;
//! * [`plot`] — SVG line charts;
//! * [`args`] — checks of command-line lists.

pub mod args;
pub mod hash;
pub mod identity;
pub mod io;
pub mod plot;
pub mod progress;
pub mod store;

pub use identity::CodeIdentity;
pub use io::{FileLock, IoError};
