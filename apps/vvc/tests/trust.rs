//! Runs you can trust, tested on the `vvc` binary itself: content-keyed caches and runs
//! (an edited case or profile changes the result; a renamed file does not fool the
//! defaults), concurrent processes sharing one output folder, empty shards, and a
//! training run killed with SIGKILL that resumes from its checkpoint and ends
//! byte-identical to an uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const VVC: &str = env!("CARGO_BIN_EXE_vvc");

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vvc-trust-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn vvc(args: &[&str]) -> Output {
    Command::new(VVC)
        .args(args)
        .output()
        .expect("the vvc binary runs")
}

fn ok(args: &[&str]) -> Output {
    let out = vvc(args);
    assert!(
        out.status.success(),
        "vvc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn final_reward(out: &Output) -> f64 {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find(|l| l.contains("reward")).unwrap();
    let after = line.split("reward ").nth(1).unwrap();
    after.split('/').next().unwrap().parse().unwrap()
}

fn embedded_text(name: &str) -> String {
    vvc::case::embedded_case_source(name)
        .unwrap()
        .text
        .to_string()
}

/// The bus table's `Pd` and `Qd` columns (3 and 4) multiplied by `factor`.
fn scale_loads(text: &str, factor: f64) -> String {
    let mut in_bus = false;
    let mut out = String::new();
    for line in text.lines() {
        if line.contains("mpc.bus = [") {
            in_bus = true;
        } else if in_bus && line.contains("];") {
            in_bus = false;
        } else if in_bus {
            let body = line.trim().trim_end_matches(';');
            let mut cols: Vec<String> = body.split_whitespace().map(str::to_string).collect();
            if cols.len() >= 4 {
                for c in [2, 3] {
                    let v: f64 = cols[c].parse().unwrap();
                    cols[c] = format!("{}", v * factor);
                }
                out.push_str(&format!("\t{};\n", cols.join("\t")));
                continue;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

fn devices_toml(name: &str) -> String {
    let devices = vvc::device::paper_default_devices(name).unwrap();
    #[derive(serde::Serialize)]
    struct File {
        devices: Vec<vvc::device::Device>,
    }
    toml::to_string(&File { devices }).unwrap()
}

fn write(path: &Path, text: &str) -> String {
    std::fs::write(path, text).unwrap();
    path.display().to_string()
}

#[test]
fn an_edited_case_or_profile_changes_the_result_and_a_copy_does_not() {
    let dir = temp_dir("content");
    let out = dir.join("runs");
    let out = out.to_str().unwrap();
    let base = ok(&["train", "--method", "mbo", "--days", "1", "--out", out]);
    let reference = final_reward(&base);

    // The same numbers under another name: the embedded defaults apply, same result.
    let copy = write(&dir.join("mycase.m"), &embedded_text("case33bw"));
    let same = ok(&[
        "train", "--case", &copy, "--method", "mbo", "--days", "1", "--out", out,
    ]);
    assert_eq!(final_reward(&same), reference);

    // Edited in place (loads tripled), the run folder deleted: recomputed, not cached.
    write(
        &dir.join("mycase.m"),
        &scale_loads(&embedded_text("case33bw"), 3.0),
    );
    std::fs::remove_dir_all(dir.join("runs/mycase-mbo-s0-d1")).unwrap();
    let refused = vvc(&[
        "train", "--case", &copy, "--method", "mbo", "--days", "1", "--out", out,
    ]);
    assert!(
        !refused.status.success(),
        "an edited case is no longer the embedded feeder"
    );
    let msg = String::from_utf8_lossy(&refused.stderr);
    assert!(msg.contains("--devices"), "{msg}");
    let cfg = write(
        &dir.join("run.toml"),
        &format!(
            "case = {copy:?}\nseed = 0\nmethod = {{ kind = \"mbo\" }}\n[env]\ndays = 1\n{}",
            devices_toml("case33bw")
        ),
    );
    let tripled = ok(&["train", "--config", &cfg, "--out", out]);
    assert!(
        final_reward(&tripled) < 2.0 * reference,
        "tripled loads lose more: {} vs {reference}",
        final_reward(&tripled)
    );

    // A profile file: with the embedded numbers it is the embedded run. Edited in place
    // (generation halved), the run key changes with the profile's hash, so the finished
    // run of the old numbers is a conflict, not reused; with that folder moved away, the
    // run recomputes instead of reusing the old profile's cached action table (whose key
    // holds the profile's hash too). Either hash left out fails here.
    let profile = vvc::profile::Profile::embedded().unwrap();
    let csv_of = |gen_scale: f64| {
        let mut csv = String::from("load,gen\n");
        for (l, g) in profile.load.iter().zip(&profile.gen) {
            csv.push_str(&format!("{l},{}\n", g * gen_scale));
        }
        csv
    };
    let p = write(&dir.join("profile.csv"), &csv_of(1.0));
    let pout = format!("{out}-p");
    let args = [
        "train",
        "--method",
        "mbo",
        "--days",
        "1",
        "--profile",
        &p,
        "--out",
        &pout,
    ];
    assert_eq!(final_reward(&ok(&args)), reference);
    write(&dir.join("profile.csv"), &csv_of(0.5));
    let refused = vvc(&args);
    let msg = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && msg.contains("other inputs"),
        "{msg}"
    );
    std::fs::rename(
        Path::new(&pout).join("case33bw-mbo-s0-d1"),
        dir.join("moved-away"),
    )
    .unwrap();
    let edited = ok(&args);
    assert_ne!(final_reward(&edited), reference);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_renamed_feeder_gets_its_own_devices() {
    let dir = temp_dir("renamed");
    let text = embedded_text("case69").replace("function mpc = case69", "function mpc = case33bw");
    let path = write(&dir.join("case33bw.m"), &text);
    let out = dir.join("runs");
    ok(&[
        "train",
        "--case",
        &path,
        "--method",
        "mbo",
        "--days",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let cfg: vvc::experiment::RunConfig = toml::from_str(
        &std::fs::read_to_string(out.join("case33bw-mbo-s0-d1/config.toml")).unwrap(),
    )
    .unwrap();
    assert_eq!(cfg.devices, vvc::device::paper_default_devices("case69"));
    assert_eq!(cfg.opf.rx_scale, Some(1.5));
    assert_eq!(cfg.train.total_steps, 96, "config.toml records what ran");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn concurrent_processes_share_one_output_folder_and_empty_shards_succeed() {
    let dir = temp_dir("concurrent");
    let solo = dir.join("solo");
    let shared = dir.join("shared");
    let args = |out: &Path| -> Vec<String> {
        [
            "reproduce",
            "--cases",
            "case33bw",
            "--days",
            "2",
            "--jobs",
            "1",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
    };
    ok(&args(&solo).iter().map(String::as_str).collect::<Vec<_>>());
    let running: Vec<_> = (0..4)
        .map(|_| {
            Command::new(VVC)
                .args(args(&shared))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    // Each run is computed by exactly one of the four processes (each says which it
    // computed): without the per-run locks two would compute the same run side by side.
    let mut computed: Vec<String> = Vec::new();
    for child in running {
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{stderr}");
        computed.extend(stderr.lines().filter_map(|l| {
            let rest = l.strip_prefix("note: computed ")?;
            Some(rest.split(':').next()?.to_string())
        }));
    }
    computed.sort();
    let mut once = computed.clone();
    once.dedup();
    assert_eq!(computed, once, "a run computed twice");
    let runs: Vec<PathBuf> = std::fs::read_dir(&solo)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("summary.json").is_file())
        .collect();
    assert_eq!(runs.len(), 6, "MBO, AMBO, DRL, RDRL, RDRL-E, BRDRL");
    assert_eq!(computed.len(), 6, "{computed:?}");
    for run in runs {
        let name = run.file_name().unwrap();
        for file in ["days.csv", "steps.csv", "config.toml"] {
            assert_eq!(
                std::fs::read(run.join(file)).unwrap(),
                std::fs::read(shared.join(name).join(file)).unwrap(),
                "{name:?}/{file}"
            );
        }
    }

    // A shard beyond the grid has nothing to do and says so.
    let empty = ok(&[
        "reproduce",
        "--days",
        "1",
        "--shard",
        "99/99",
        "--out",
        shared.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&empty.stderr).contains("nothing to do"));
    std::fs::remove_dir_all(dir).unwrap();
}

/// End to end, at the paper's width (512 × 512 networks, batch 128): one and two matmul
/// threads give the same steps and the same run key.
#[test]
fn two_matmul_threads_give_the_same_run_and_key() {
    let dir = temp_dir("threads");
    let cfg = write(
        &dir.join("run.toml"),
        "case = \"case33bw\"\nseed = 4\nmethod = { kind = \"drl\" }\n\
         [env]\ndays = 3\n[sac]\nactor_hidden = [512, 512]\ncritic_hidden = [512, 512]\n\
         [train]\nlearning_starts = 96\nupdates_per_step = 1\nbatch_size = 128\n",
    );
    let out = |t: &str| dir.join(format!("t{t}"));
    for t in ["1", "2"] {
        ok(&[
            "train",
            "--config",
            &cfg,
            "--threads",
            t,
            "--out",
            out(t).to_str().unwrap(),
        ]);
    }
    let run = |t: &str, f: &str| std::fs::read(out(t).join("case33bw-drl-s4-d3").join(f)).unwrap();
    assert_eq!(run("1", "steps.csv"), run("2", "steps.csv"));
    let key = |t: &str| -> serde_json::Value {
        serde_json::from_slice::<serde_json::Value>(&run(t, "summary.json")).unwrap()["provenance"]
            ["run_key"]
            .clone()
    };
    assert_eq!(key("1"), key("2"));
    let config = String::from_utf8(run("2", "config.toml")).unwrap();
    assert!(config.contains("threads = 2"), "config.toml says what ran");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_run_killed_during_learning_resumes_byte_identical() {
    let dir = temp_dir("kill");
    let cfg = write(
        &dir.join("run.toml"),
        "case = \"case33bw\"\nseed = 3\nmethod = { kind = \"rdrl\", lambda = 0.5 }\n\
         [env]\ndays = 8\n[sac]\nactor_hidden = [128, 128]\ncritic_hidden = [128, 128]\n\
         [train]\nlearning_starts = 96\nupdates_per_step = 2\nbatch_size = 64\n",
    );
    let train = |out: &Path| -> Command {
        let mut c = Command::new(VVC);
        c.args([
            "train",
            "--config",
            &cfg,
            "--checkpoint-every",
            "0",
            "--out",
        ])
        .arg(out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
        c
    };
    let solo = dir.join("solo");
    assert!(train(&solo).status().unwrap().success());

    let killed = dir.join("killed");
    let run_dir = killed.join("case33bw-rdrl-l0.5-s3-d8");
    let mut child = train(&killed).spawn().unwrap();
    let started = Instant::now();
    // The store's record of the current checkpoint (sealed: read only when whole).
    let record = |dir: &Path| -> Option<runs::store::PartialRecord> {
        runs::hash::read_sealed(&dir.join(runs::store::PARTIAL_FILE)).ok()
    };
    loop {
        if record(&run_dir).is_some_and(|r| r.steps >= 2 * 96) {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        assert!(started.elapsed() < Duration::from_secs(300));
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!run_dir.join("summary.json").exists(), "killed mid-run");
    let state = record(&run_dir).unwrap().state.0;
    let earlier: f64 = rdrl::Checkpoint::read(run_dir.join(&state))
        .unwrap()
        .meta("run.wall_s")
        .unwrap();
    assert!(earlier > 0.0);

    assert!(
        train(&killed).status().unwrap().success(),
        "the rerun resumes"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    let resumed = summary["resumed_at_step"].as_u64().unwrap();
    assert!(resumed >= 192);
    // The rates cover the steps this process ran; the total time adds the killed
    // process's time up to its checkpoint.
    let f = |k: &str| summary[k].as_f64().unwrap();
    let own = (summary["steps"].as_u64().unwrap() - resumed) as f64;
    assert!(
        (f("steps_per_s") * f("wall_s") - own).abs() < 1e-6 * own,
        "{summary}"
    );
    assert!(
        f("total_wall_s") >= f("wall_s") + earlier - 1e-9,
        "{summary}"
    );
    let solo_summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(solo.join("case33bw-rdrl-l0.5-s3-d8/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(solo_summary["total_wall_s"], solo_summary["wall_s"]);
    for file in ["days.csv", "steps.csv"] {
        assert_eq!(
            std::fs::read(solo.join("case33bw-rdrl-l0.5-s3-d8").join(file)).unwrap(),
            std::fs::read(run_dir.join(file)).unwrap(),
            "{file} of the resumed run"
        );
    }
    assert!(
        !run_dir.join(&state).exists() && record(&run_dir).is_none(),
        "removed once finished"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn out_of_range_runs_are_refused_naming_the_field() {
    let dir = temp_dir("ranges");
    let out = dir.join("runs");
    let out = out.to_str().unwrap();
    let refused = |args: &[&str], needle: &str| {
        let o = vvc(args);
        let msg = String::from_utf8_lossy(&o.stderr);
        // 1: refused by a check; 2: refused by the flag's parser (a usage error).
        assert!(
            matches!(o.status.code(), Some(1) | Some(2)),
            "{args:?}: {msg}"
        );
        assert!(
            !msg.contains("panicked") && msg.contains(needle),
            "{args:?}: {msg}"
        );
    };
    refused(
        &["train", "--method", "mbo", "--days", "402", "--out", out],
        "outside the profile's 401 days",
    );
    refused(
        &[
            "train",
            "--method",
            "drl",
            "--days",
            "18446744073709551615",
            "--out",
            out,
        ],
        "env.days",
    );
    refused(
        &[
            "train",
            "--method",
            "mbo",
            "--days",
            "192153584101141163",
            "--out",
            out,
        ],
        "env.days",
    );
    refused(&["reproduce", "--jobs", "0", "--out", out], "--jobs");
    refused(&["reproduce", "--threads", "0", "--out", out], "--threads");
    refused(
        &["train", "--method", "drl", "--threads", "0", "--out", out],
        "threads",
    );
    refused(
        &[
            "train",
            "--method",
            "mbo",
            "--checkpoint-every",
            "-1",
            "--out",
            out,
        ],
        "--checkpoint-every",
    );
    let config = |name: &str, extra: &str| {
        write(
            &dir.join(name),
            &format!("case = \"case33bw\"\nseed = 0\nmethod = {{ kind = \"drl\" }}\n[env]\ndays = 2\n{extra}"),
        )
    };
    let c = config("test_every.toml", "[train]\ntest_every = 0\n");
    refused(&["train", "--config", &c, "--out", out], "test_every");
    let c = config("wide.toml", "[sac]\nactor_hidden = [4000000000000000000]\n");
    refused(&["train", "--config", &c, "--out", out], "actor_hidden");
    let c = config("first_day.toml", "first_day = 18446744073709551615\n");
    refused(&["train", "--config", &c, "--out", out], "first_day");
    let c = config("plain.toml", "");
    refused(
        &["train", "--config", &c, "--days", "3", "--out", out],
        "--days",
    );
    refused(
        &["train", "--config", &c, "--profile", "x.csv", "--out", out],
        "--profile",
    );
    assert!(!dir
        .join("runs")
        .join("case33bw-drl-s0-d2")
        .join("summary.json")
        .exists());
    std::fs::remove_dir_all(dir).unwrap();
}
