//! The MATPOWER cases shipped inside the binary, so no external file is needed.
//!
//! The files are byte-for-byte copies of MATPOWER's `data/` directory (commit
//! `95d5a6fa`); `apps/grid/data/cases/README.md` gives their citations and licence.

use std::path::Path;

use super::{parse_matpower, Case};

/// An embedded case: its name, the publication it comes from, and its file text.
#[derive(Debug, Clone, Copy)]
pub struct EmbeddedCase {
    /// Name used on the command line (`case33bw`, `case69`, `case118zh`).
    pub name: &'static str,
    /// The original publication of the feeder data.
    pub citation: &'static str,
    /// The `.m` file text.
    pub text: &'static str,
}

const EMBEDDED: [EmbeddedCase; 3] = [
    EmbeddedCase {
        name: "case33bw",
        citation: "M. E. Baran, F. F. Wu, \"Network reconfiguration in distribution systems for loss reduction and load balancing\", IEEE Trans. Power Delivery 4(2):1401-1407, 1989, doi:10.1109/61.25627",
        text: include_str!("../../data/cases/case33bw.m"),
    },
    EmbeddedCase {
        name: "case69",
        citation: "M. E. Baran, F. F. Wu, \"Optimal capacitor placement on radial distribution systems\", IEEE Trans. Power Delivery 4(1):725-734, 1989, doi:10.1109/61.19265",
        text: include_str!("../../data/cases/case69.m"),
    },
    EmbeddedCase {
        name: "case118zh",
        citation: "D. Zhang, Z. Fu, L. Zhang, \"An improved TS algorithm for loss-minimum reconfiguration in large-scale distribution systems\", Electric Power Systems Research 77:685-694, 2007, doi:10.1016/j.epsr.2006.06.005",
        text: include_str!("../../data/cases/case118zh.m"),
    },
];

/// Names of the embedded cases.
pub fn embedded_case_names() -> impl Iterator<Item = &'static str> {
    EMBEDDED.iter().map(|c| c.name)
}

/// The embedded case called `name`, if there is one.
pub fn embedded_case_source(name: &str) -> Option<&'static EmbeddedCase> {
    EMBEDDED.iter().find(|c| c.name == name)
}

/// Error of [`load_case`]: the file could not be read, or its text could not be parsed.
#[derive(Debug, thiserror::Error)]
pub enum LoadCaseError {
    /// The name is neither an embedded case nor a readable file.
    #[error("cannot read case `{path}`: {reason} (embedded cases: case33bw, case69, case118zh)")]
    Io {
        /// The path tried.
        path: String,
        /// The I/O error.
        reason: std::io::Error,
    },
    /// The name is empty or only white space (e.g. `--cases case33bw,,case69`).
    #[error("empty case name `{0}`: give an embedded case (case33bw, case69, case118zh) or a MATPOWER .m file")]
    EmptyName(String),
    /// The text is not a valid MATPOWER case.
    #[error(transparent)]
    Parse(#[from] super::ParseError),
}

/// Loads an embedded case by name, or else parses the MATPOWER file at that path.
pub fn load_case(name_or_path: &str) -> Result<Case, LoadCaseError> {
    if let Some(c) = embedded_case_source(name_or_path) {
        return Ok(parse_matpower(c.text, &format!("<embedded>/{}.m", c.name))?);
    }
    if name_or_path.trim().is_empty() {
        return Err(LoadCaseError::EmptyName(name_or_path.to_string()));
    }
    let path = Path::new(name_or_path);
    let text = crate::input::read_bounded(path).map_err(|reason| LoadCaseError::Io {
        path: name_or_path.to_string(),
        reason,
    })?;
    Ok(parse_matpower(
        &String::from_utf8_lossy(&text),
        name_or_path,
    )?)
}
