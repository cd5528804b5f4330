//! Structured mutation fuzzing of every reader of a user's file: the MATPOWER parser, the
//! node-table reader, the profile and battery-series readers, the devices files, the
//! scenario file and both applications' run configurations.
//!
//! Each target starts from its corpus (`tests/fuzz/corpus/<target>/`, valid inputs plus
//! every input that once failed), applies 1–4 seeded mutations per try (byte flips,
//! tokens a hostile user would type — `NaN`, `-1`, `1e400`, `]`, a NUL —, a number
//! replaced, a line dropped, doubled or swapped, a cut, a splice of two inputs) and feeds
//! the result to the reader and whatever the program does next with what it read
//! (network, power flow, device set, validation). A try passes when it returns, `Ok` or
//! `Err`; a panic fails the test and writes the input to
//! `target/fuzz-failures/<target>-<try>-<corpus file>` — copy it into the corpus as a
//! regression. A hang is not caught here: the test harness's (or CI's `timeout`) limit
//! ends it, and `FUZZ_ITERS`/`FUZZ_SEED` replay the draws up to it.
//!
//! The tries per target are `FUZZ_ITERS` (default 300, a few seconds in all; `.ci/run`
//! runs 3,000); every draw comes from `StdRng::seed_from_u64(FUZZ_SEED or 0)` and the
//! target's name, so a failure replays exactly.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod targets;

/// What a hostile user types into a number or a structure.
const TOKENS: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e308",
    "-1",
    "-0",
    "0",
    "1e-320",
    "18446744073709551616",
    "99999999999999999999",
    "4294967296",
    "0x10",
    "1_000",
    "",
    " ",
    "\t",
    "\n",
    "\r\n",
    ";",
    ",",
    "]",
    "[",
    "{",
    "}",
    "=",
    "\"",
    "'",
    "%",
    "#",
    ":",
    "...",
    "\0",
    "é",
    "\u{202e}",
    "true",
    "null",
    "[[devices]]",
    "mpc.bus",
    "(",
    ")",
];

/// One fuzz target: its corpus folder name and the reader it drives.
pub struct Target {
    /// Folder under `tests/fuzz/corpus/`.
    pub name: &'static str,
    /// Reads one input (file name, bytes); must return, whatever the bytes.
    pub run: fn(&str, &[u8]),
}

fn corpus_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz/corpus")
        .join(name)
}

/// The corpus of `name`, sorted by file name (so the draws do not depend on the
/// directory's order).
fn corpus(name: &str) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir(name))
        .unwrap_or_else(|e| panic!("corpus {name}: {e}"))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "corpus {name} is empty");
    files
        .into_iter()
        .map(|p| {
            let file = p.file_name().unwrap().to_string_lossy().into_owned();
            (file, std::fs::read(&p).unwrap())
        })
        .collect()
}

/// Byte ranges of the ASCII numbers (`-`, digits, `.`, `e`) in `s`.
fn numbers(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        if s[i].is_ascii_digit() {
            let start = if i > 0 && s[i - 1] == b'-' { i - 1 } else { i };
            while i < s.len() && (s[i].is_ascii_digit() || b".eE+-".contains(&s[i])) {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the lines of `s` (each with its `\n`).
fn lines(s: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in s.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < s.len() {
        out.push((start, s.len()));
    }
    out
}

/// One mutation of `s` (`other` is a second corpus input, for splices).
fn mutate_once(rng: &mut StdRng, s: &mut Vec<u8>, other: &[u8]) {
    let token = TOKENS[rng.gen_range(0..TOKENS.len())].as_bytes();
    match rng.gen_range(0..8) {
        0 if !s.is_empty() => {
            let i = rng.gen_range(0..s.len());
            s[i] = rng.gen();
        }
        1 => {
            let i = rng.gen_range(0..=s.len());
            s.splice(i..i, token.iter().copied());
        }
        2 | 3 => {
            let nums = numbers(s);
            if !nums.is_empty() {
                let (a, b) = nums[rng.gen_range(0..nums.len())];
                s.splice(a..b, token.iter().copied());
            }
        }
        4 => {
            let ls = lines(s);
            if !ls.is_empty() {
                let (a, b) = ls[rng.gen_range(0..ls.len())];
                if rng.gen_bool(0.5) {
                    s.drain(a..b);
                } else {
                    let line = s[a..b].to_vec();
                    s.splice(b..b, line);
                }
            }
        }
        5 => {
            let ls = lines(s);
            if ls.len() >= 2 {
                let i = rng.gen_range(0..ls.len() - 1);
                let j = rng.gen_range(i + 1..ls.len());
                let (x, y) = (ls[i], ls[j]);
                let mut out = s[..x.0].to_vec();
                out.extend_from_slice(&s[y.0..y.1]);
                out.extend_from_slice(&s[x.1..y.0]);
                out.extend_from_slice(&s[x.0..x.1]);
                out.extend_from_slice(&s[y.1..]);
                *s = out;
            }
        }
        6 => {
            let cut = rng.gen_range(0..=s.len());
            s.truncate(cut);
        }
        _ => {
            let (a, b) = (rng.gen_range(0..=s.len()), rng.gen_range(0..=other.len()));
            s.truncate(a);
            s.extend_from_slice(&other[b..]);
        }
    }
}

/// The seed of `target`'s draws: `FUZZ_SEED` (default 0) mixed with the target's name.
fn seed(target: &str) -> u64 {
    let base = env_number("FUZZ_SEED", 0);
    target.bytes().fold(base ^ 0x9e37_79b9_7f4a_7c15, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn iterations() -> usize {
    env_number("FUZZ_ITERS", 300) as usize
}

/// The number in environment variable `name`, `default` when it is unset; a value that
/// is not a number fails the test instead of silently fuzzing with the default.
fn env_number(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Err(_) => default,
        Ok(s) => s
            .parse()
            .unwrap_or_else(|_| panic!("{name} = `{s}` is not a non-negative integer")),
    }
}

/// Replays the corpus of `t` and then `FUZZ_ITERS` mutated inputs; panics (failing the
/// test) at the first input whose reader panicked, after saving that input.
fn fuzz(t: &Target) {
    let inputs = corpus(t.name);
    for (file, bytes) in &inputs {
        if catch_unwind(AssertUnwindSafe(|| (t.run)(file, bytes))).is_err() {
            panic!("{}: corpus input {file} panics", t.name);
        }
    }
    let mut rng = StdRng::seed_from_u64(seed(t.name));
    for k in 0..iterations() {
        let (file, base) = &inputs[rng.gen_range(0..inputs.len())];
        let (_, other) = &inputs[rng.gen_range(0..inputs.len())];
        let mut s = base.clone();
        for _ in 0..rng.gen_range(1..=4) {
            mutate_once(&mut rng, &mut s, other);
        }
        if catch_unwind(AssertUnwindSafe(|| (t.run)(file, &s))).is_err() {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join(format!("{}-{k}-{file}", t.name));
            std::fs::write(&path, &s).unwrap();
            panic!(
                "{}: try {k} (from {file}) panics; input saved to {}",
                t.name,
                path.display()
            );
        }
    }
}

#[test]
fn mutations_are_deterministic_and_change_the_input() {
    let base = b"mpc.bus = [\n1 3 0 0;\n2 1 100 60;\n];\n".to_vec();
    let run = |seed| {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..50)
            .map(|_| {
                let mut s = base.clone();
                mutate_once(&mut rng, &mut s, b"other\n");
                s
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    assert!(run(7).iter().filter(|s| **s != base).count() > 30);
    assert_eq!(numbers(b"a -1.5e3 b 7"), vec![(2, 8), (11, 12)]);
    assert_eq!(lines(b"a\nbc\nd"), vec![(0, 2), (2, 5), (5, 6)]);
}

macro_rules! fuzz_tests {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                fuzz(&targets::$name());
            }
        )*
    };
}

fuzz_tests!(
    matpower,
    node_tables,
    profile,
    ess_series,
    devices,
    scenario,
    vvc_config,
    ess_config
);
