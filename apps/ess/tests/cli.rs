//! The `ess` command as a hostile user meets it: a closed or full standard output, flags
//! a method would ignore, numbers out of range, and `--plan` on damaged and foreign
//! folders. Each gives the documented behaviour or an error naming the flag and value.

use std::io::Read as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn ess() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ess"))
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ess-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `args` and returns (success, stderr).
fn fails(args: &[&str]) -> (bool, String) {
    let out = ess().args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_stdout_is_an_error() {
    let out = temp("pipe");
    // `| head -n 0`: the reader closes its end before the command writes (the plan's
    // first line comes after the data are loaded), so every write meets a closed pipe.
    let mut child = ess()
        .args(["reproduce", "--preset", "full", "--plan", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    if std::path::Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = ess()
            .args(["reproduce", "--preset", "full", "--plan", "--out"])
            .arg(&out)
            .stdout(full)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains("cannot write to standard output"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn flags_a_method_would_ignore_and_numbers_out_of_range_are_refused_by_name() {
    for (args, want) in [
        (
            vec!["train", "--method", "mpc", "--days", "5"],
            "--days would be ignored",
        ),
        (
            vec![
                "train",
                "--method",
                "oracle",
                "--hidden",
                "8",
                "--eval-every-days",
                "2",
            ],
            "--hidden, --eval-every-days",
        ),
        (
            vec!["train", "--method", "drain", "--days", "0"],
            "--days would be ignored",
        ),
        (
            vec!["train", "--method", "sac", "--days", "0"],
            "learning.days = 0",
        ),
        (vec!["train", "--method", "sac", "--days", "-1"], "--days"),
        (
            vec!["train", "--method", "sac", "--reward-scale", "nan"],
            "learning.reward_scale = NaN",
        ),
        (
            vec!["train", "--method", "sac", "--updates-per-step", "0"],
            "updates_per_step = 0",
        ),
        (
            vec!["train", "--method", "mpc", "--checkpoint-every", "nan"],
            "--checkpoint-every",
        ),
        (
            vec!["train", "--method", "mpc", "--checkpoint-every", "-1"],
            "--checkpoint-every",
        ),
        (
            vec!["train", "--method", "mpc", "--checkpoint-every", "1e400"],
            "--checkpoint-every",
        ),
        (vec!["reproduce", "--jobs", "0", "--plan"], "--jobs"),
        (
            vec!["train", "--method", "rdrl", "--lambda", "-0.5"],
            "lambda = -0.5",
        ),
    ] {
        let (ok, err) = fails(&args);
        assert!(!ok, "{args:?} should fail");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn the_plan_says_what_the_store_would_do_with_each_folder() {
    let out = temp("plan");
    let run = |args: &[&str]| {
        let o = ess().args(args).arg("--out").arg(&out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    run(&["train", "--method", "mpc", "--eval-limit", "3"]);
    run(&["train", "--method", "drain", "--eval-limit", "3"]);
    run(&["train", "--method", "oracle", "--eval-limit", "3"]);
    // An edited run, one missing its days, and a folder no store wrote.
    let mpc = out.join("rl-adn-mpc-e3");
    let days = std::fs::read_to_string(mpc.join("days.csv")).unwrap();
    std::fs::write(mpc.join("days.csv"), days.replacen('1', "2", 1)).unwrap();
    std::fs::remove_file(out.join("rl-adn-drain-e3").join("days.csv")).unwrap();
    let foreign = out.join("rl-adn-oracle-band-e3");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("summary.json"), "{}").unwrap();
    let plan = run(&["reproduce", "--plan"]);
    let state = |name: &str| {
        plan.lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} not in\n{plan}"))
            .to_string()
    };
    assert!(state("rl-adn-oracle-e3").contains("finished"), "{plan}");
    assert!(state("rl-adn-mpc-e3").contains("damaged"), "{plan}");
    assert!(state("rl-adn-drain-e3").contains("damaged"), "{plan}");
    assert!(
        state("rl-adn-oracle-band-e3").contains("in conflict"),
        "{plan}"
    );
    assert!(state("day-ahead-mpc-e3").contains("to run"), "{plan}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_os_error_is_told_once_naming_the_path() {
    let (ok, err) = fails(&["report", "--out", "/no/such/results"]);
    assert!(!ok);
    assert!(err.contains("`/no/such/results`"), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

/// Settings that would be clamped or could never be satisfied are refused before any
/// folder is made: an evaluation limit beyond the set, a BRDRL run whose first stage is
/// not a valid RDRL run, and a first stage as long as the second named twice.
#[test]
fn clamped_or_unsatisfiable_settings_are_refused_before_anything_runs() {
    let out = temp("unsat");
    let o = out.to_str().unwrap();
    for (args, want) in [
        (
            vec!["train", "--method", "mpc", "--eval-limit", "1000", "--out", o],
            "eval_limit = 1000: the test set has 45 days",
        ),
        (
            vec!["reproduce", "--tasks", "rl-adn,rl-adn", "--plan", "--out", o],
            "--tasks lists `rl-adn` twice",
        ),
        (
            vec![
                "train", "--method", "brdrl", "--lambda", "0.1", "--first-lambda", "0.3",
                "--days", "100", "--first-days", "5", "--out", o,
            ],
            "its first stage (RDRL): learning.learning_starts_days = 10 must be below learning.days = 5",
        ),
        (
            vec![
                "train", "--method", "brdrl", "--lambda", "0.1", "--first-lambda", "0.3",
                "--days", "100", "--first-days", "100", "--out", o,
            ],
            "first_days = 100 is the second stage's own length",
        ),
    ] {
        let (ok, err) = fails(&args);
        assert!(!ok, "{args:?}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    assert!(!out.join("rl-adn-mpc-e1000").exists(), "no folder was made");
    let _ = std::fs::remove_dir_all(&out);
}
