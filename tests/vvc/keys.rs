//! Defect 11 of issue 21: a run is keyed on what its numbers depend on, so a setting it
//! does not read recomputes nothing; a model-based table serves any run within its days;
//! and a finished run stored under the previous keying moves to today's key without a
//! number changing.

use std::path::{Path, PathBuf};

use vvc::device::paper_default_devices;
use vvc::experiment::{
    run, run_key, run_state, seal_finished, BaseKind, Method, RunConfig, RunContext, RunState,
    Sealed,
};

use super::runner::{out_dir, small, small_days};

fn key(cfg: &RunConfig) -> String {
    run_key(cfg).unwrap()
}

/// `cfg` with every device's `p_max_mw` scaled by `factor` (SVGs keep 0).
fn p_max_scaled(cfg: &RunConfig, factor: f64) -> RunConfig {
    let mut devices = paper_default_devices("case33bw").unwrap();
    for d in &mut devices {
        d.p_max_mw *= factor;
    }
    RunConfig {
        devices: Some(devices),
        ..cfg.clone()
    }
}

fn rx(cfg: &RunConfig, scale: f64) -> RunConfig {
    let mut c = cfg.clone();
    c.opf.rx_scale = Some(scale);
    c
}

fn bytes(out: &Path, cfg: &RunConfig, file: &str) -> Vec<u8> {
    std::fs::read(out.join(cfg.name()).join(file)).unwrap()
}

/// MBO reads neither `rx_scale` nor `p_max_mw`: a run differing only in them has the same
/// key and is found finished — and computed alone it gives the same bytes, so the key is
/// right to leave them out. AMBO (and a residual on it) reads `rx_scale`, the droop (and a
/// residual on it) `p_max_mw` (its rating): there they change the key. A learner's
/// `twin_critics` keys as the twins it gives: unset at `γ = 0` is one critic, as `false`.
#[test]
fn settings_a_run_does_not_read_leave_its_key() {
    let out = out_dir("keys-mbo");
    let mbo = small_days(Method::Mbo, 1);
    let other = rx(&p_max_scaled(&mbo, 0.5), 1.1);
    assert_eq!(key(&mbo), key(&other));
    run(&mbo, &RunContext::quiet(&out)).unwrap();
    assert!(matches!(
        run_state(&other, &out).unwrap(),
        RunState::Finished(_)
    ));
    let alone = out_dir("keys-mbo-alone");
    run(&other, &RunContext::quiet(&alone)).unwrap();
    for file in ["steps.csv", "days.csv"] {
        assert!(
            bytes(&out, &mbo, file) == bytes(&alone, &other, file),
            "{file}"
        );
    }
    std::fs::remove_dir_all(out).unwrap();
    std::fs::remove_dir_all(alone).unwrap();

    let on = |base| Method::Rdrl { lambda: 0.5, base };
    for (cfg, reads_rx, reads_p) in [
        (small_days(Method::Ambo, 1), true, false),
        (small_days(Method::Droop, 1), false, true),
        (small_days(Method::Drl, 1), false, false),
        (small_days(on(BaseKind::Ambo), 1), true, false),
        (small_days(on(BaseKind::Droop), 1), false, true),
    ] {
        let k = key(&cfg);
        assert_eq!(
            k != key(&rx(&cfg, 1.1)),
            reads_rx,
            "{}: rx_scale",
            cfg.method
        );
        assert_eq!(
            k != key(&p_max_scaled(&cfg, 0.5)),
            reads_p,
            "{}: p_max_mw",
            cfg.method
        );
    }

    let mut drl = small(Method::Drl);
    drl.sac.gamma = 0.0;
    let twins = |t: Option<bool>| {
        let mut c = drl.clone();
        c.sac.twin_critics = t;
        key(&c)
    };
    assert_eq!(twins(None), twins(Some(false)));
    assert_ne!(twins(None), twins(Some(true)));
    drl.sac.gamma = 0.5;
    let twins = |t: Option<bool>| {
        let mut c = drl.clone();
        c.sac.twin_critics = t;
        key(&c)
    };
    assert_eq!(twins(None), twins(Some(true)));
    assert_ne!(twins(None), twins(Some(false)));
}

/// The action-table key holds no day count: a one-day run is cut from the two-day table
/// of its first day (no second table), and its steps are those of one day computed alone.
/// A run of the second day is not cut from it (a row's last bits depend on the power
/// flows before it, from the table's first step): it gets its own table.
#[test]
fn a_model_based_table_serves_the_shorter_runs_of_its_first_day() {
    let out = out_dir("table-range");
    let tables = |out: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(out.join("cache"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|p| p.ends_with(".json"))
            .collect();
        v.sort();
        v
    };
    let two = small_days(Method::Mbo, 2);
    run(&two, &RunContext::quiet(&out)).unwrap();
    let one = small_days(Method::Mbo, 1);
    run(&one, &RunContext::quiet(&out)).unwrap();
    assert_eq!(tables(&out).len(), 1, "{:?}", tables(&out));
    let alone = out_dir("table-range-alone");
    run(&one, &RunContext::quiet(&alone)).unwrap();
    for file in ["steps.csv", "days.csv"] {
        assert!(
            bytes(&out, &one, file) == bytes(&alone, &one, file),
            "{file}"
        );
    }
    // (A run's name does not hold its first day: the one-day run makes way.)
    std::fs::remove_dir_all(out.join(one.name())).unwrap();
    let mut second = one.clone();
    second.env.first_day += 1;
    run(&second, &RunContext::quiet(&out)).unwrap();
    assert_eq!(tables(&out).len(), 2, "{:?}", tables(&out));
    std::fs::remove_dir_all(out).unwrap();
    std::fs::remove_dir_all(alone).unwrap();
}

/// `vvc seal` moves a committed run stored under the previous keying to today's key:
/// the run keys below are the ones the previous code gave these committed runs (their
/// manifests before the migration), so the folder as it was is rebuilt from today's by
/// putting its old key back. Before, today's code sees another run's folder; after, the
/// run is finished and every file is the committed one's, byte for byte. A folder of
/// another key is not moved.
#[test]
fn a_run_under_the_previous_keying_moves_to_todays_key_without_recomputing() {
    let committed = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results/paper");
    let files = [
        "config.toml",
        "days.csv",
        "summary.json",
        "reward.svg",
        "loss.svg",
        "violation.svg",
    ];
    for (name, old_key) in [
        (
            "case33bw-mbo-s0-d300",
            "f729394e311dec90177aab41c20083d77080d2a7d70ac896276d09b40ad96df7",
        ),
        (
            "case33bw-droop-s0-d300",
            "247c0d4c2d0d0d15c5569c6e390d6d4a0389ed539a748b889aabaa7bd481cb93",
        ),
        (
            "case33bw-rdrl-l0.5-s0-d300",
            "a89274c3b9b764d31fff12f0b10670bae73124e44aff606eba471eca65624f77",
        ),
    ] {
        let out = out_dir(&format!("rekey-{name}"));
        let dir = out.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        let text = std::fs::read_to_string(committed.join(name).join("config.toml")).unwrap();
        let cfg = RunConfig::from_toml(&text).unwrap();
        let today = cfg.provenance.as_ref().unwrap().run_key.clone();
        assert_eq!(today, key(&cfg), "{name}: committed under today's key");
        assert_ne!(today, old_key);
        let with_key = |k: &str| {
            for f in files {
                let from = std::fs::read(committed.join(name).join(f)).unwrap();
                let from = String::from_utf8(from).unwrap().replace(&today, k);
                std::fs::write(dir.join(f), from).unwrap();
            }
            runs::store::seal(&dir, k, None, &files).unwrap();
        };
        // A key that is neither the previous nor today's: left alone.
        with_key(&"0".repeat(64));
        assert!(seal_finished(&cfg, &out).is_err(), "{name}");
        with_key(old_key);
        assert!(
            matches!(run_state(&cfg, &out).unwrap(), RunState::Conflict { .. }),
            "{name}"
        );
        assert_eq!(
            seal_finished(&cfg, &out).unwrap(),
            Sealed::Rekeyed,
            "{name}"
        );
        assert!(
            matches!(run_state(&cfg, &out).unwrap(), RunState::Finished(_)),
            "{name}"
        );
        for f in files.iter().chain(&["manifest.json"]) {
            assert!(
                std::fs::read(dir.join(f)).unwrap()
                    == std::fs::read(committed.join(name).join(f)).unwrap(),
                "{name}/{f}"
            );
        }
        assert_eq!(seal_finished(&cfg, &out).unwrap(), Sealed::Current);
        std::fs::remove_dir_all(out).unwrap();
    }
}
