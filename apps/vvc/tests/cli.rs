//! The bad-input corpus for the `vvc` binary itself: every refused input exits 1 (an
//! error) or 2 (a usage error), never 101 (a panic), and stderr names the file, line or
//! flag. (These tests live in the `vvc` package because only its own tests can reach the
//! built binary through `CARGO_BIN_EXE_vvc`.)

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

fn vvc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vvc"))
        .args(args)
        .output()
        .expect("the vvc binary runs")
}

/// Runs `vvc args`, asserts it is refused cleanly, and returns its stderr.
fn refused(args: &[&str]) -> String {
    let out = vvc(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let code = out.status.code();
    assert!(
        matches!(code, Some(1) | Some(2)),
        "{args:?}: exit {code:?}, stderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    assert!(!stderr.trim().is_empty(), "{args:?}: no message");
    stderr
}

/// Runs `vvc args`, asserts success, and returns its stdout.
fn accepted(args: &[&str]) -> String {
    let out = vvc(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Writes `text` to a uniquely named file under the temporary directory.
fn temp(name: &str, text: &str) -> String {
    static N: AtomicUsize = AtomicUsize::new(0);
    let path: PathBuf = std::env::temp_dir().join(format!(
        "vvc-cli-{}-{}-{name}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

const CASE33: &str = include_str!("../../grid/data/cases/case33bw.m");

/// case33bw with its 1-based line `n` replaced by `new`, written to a file.
fn case_with_line(n: usize, new: &str) -> String {
    let text: Vec<&str> = CASE33
        .lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == n { new } else { l })
        .collect();
    temp("case.m", &text.join("\n"))
}

const DEVICES_JSON: &str = r#"[
  {"kind": "IbEr", "bus_number": 18, "q_max_mvar": 2.0, "p_max_mw": 1.5},
  {"kind": "IbEr", "bus_number": 22, "q_max_mvar": 2.0, "p_max_mw": 1.5},
  {"kind": "IbEr", "bus_number": 25, "q_max_mvar": 2.0, "p_max_mw": 1.5},
  {"kind": "Svg", "bus_number": 33, "q_max_mvar": 2.0, "p_max_mw": 0.0}
]"#;

#[test]
fn power_flow_tolerance_and_iterations_out_of_range() {
    for tol in ["1e308", "0", "-1e-8", "NaN", "inf", "0.5"] {
        let e = refused(&["powerflow", "--tolerance", tol]);
        assert!(e.contains("tolerance"), "{tol}: {e}");
    }
    let e = refused(&["powerflow", "--tolerance", "abc"]);
    assert!(e.contains("--tolerance"), "{e}");
    for it in ["0", "1000000"] {
        let e = refused(&["powerflow", "--max-iterations", it]);
        assert!(e.contains("max_iterations"), "{it}: {e}");
    }
    refused(&["powerflow", "--max-iterations", "-1"]);
    refused(&["powerflow", "--no-such-flag"]);
}

#[test]
fn case_files_are_refused_naming_file_line_and_field() {
    let cases = [
        (17, "mpc.baseMVA = 0;", "baseMVA"),
        (17, "mpc.baseMVA = -5;", "baseMVA"),
        (22, "\t1\t3\t0\t0\t0\t0\t1\t1\t0\t0\t1\t1\t1;", "BASE_KV"),
        (
            66,
            "\t1\t2\t-0.0922\t0.0470\t0\t0\t0\t0\t0\t0\t1\t-360\t360;",
            "BR_R",
        ),
        (
            23,
            "\t2\t1\t1e308\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
            "out of range",
        ),
        (
            23,
            "\t2\t1\tNaN\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
            "NaN",
        ),
        (23, "\t2\t1\t100\t60;", "columns"),
        (
            23,
            "\t2\t2\t100\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9\t4;",
            "columns",
        ),
        (
            24,
            "\t2\t1\t90\t40\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
            "defined twice",
        ),
        (18, "mpc.bus(:, PD) = 2;", "mpc.bus"),
        (18, "system('rm -rf /');", "unrecognised"),
    ];
    for (line, text, needle) in cases {
        let path = case_with_line(line, text);
        for cmd in ["powerflow", "opf"] {
            let e = refused(&[cmd, "--case", &path]);
            assert!(e.contains(&format!("{path}:{line}:")), "{cmd} {text}: {e}");
            assert!(e.contains(needle), "{cmd} {text}: {e}");
        }
    }
    let e = refused(&["powerflow", "--case", "/no/such/case.m"]);
    assert!(e.contains("/no/such/case.m"), "{e}");
    // An empty branch table says so.
    let path = temp(
        "empty.m",
        &CASE33
            .lines()
            .take(64)
            .chain(["mpc.branch = [ ];"])
            .collect::<Vec<_>>()
            .join("\n"),
    );
    let e = refused(&["powerflow", "--case", &path]);
    assert!(
        e.contains(&format!("{path}:65:")) && e.contains("empty"),
        "{e}"
    );
    // An island: the branch 1-2 open.
    let path = case_with_line(
        66,
        "\t1\t2\t0.0922\t0.0470\t0\t0\t0\t0\t0\t0\t0\t-360\t360;",
    );
    let e = refused(&["powerflow", "--case", &path]);
    assert!(e.contains(&path) && e.contains("islands"), "{e}");
}

#[test]
fn scalar_statements_are_executed() {
    let text = format!(
        "{}\npf = 0.9;\nmpc.bus(:, QD) = mpc.bus(:, PD) * tan(acos(pf));\n",
        CASE33.trim_end()
    );
    let path = temp("pf.m", &text);
    let out = accepted(&["powerflow", "--case", &path, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["converged"].as_bool().unwrap());
    let plain = accepted(&["powerflow", "--json"]);
    let p: serde_json::Value = serde_json::from_str(&plain).unwrap();
    assert_ne!(v["q_loss_kvar"], p["q_loss_kvar"]);
}

#[test]
fn opf_flags_that_do_nothing_are_errors() {
    let e = refused(&["opf", "--model", "accurate", "--rx-scale", "3"]);
    assert!(e.contains("--rx-scale"), "{e}");
    for f in ["0", "-1", "NaN", "inf"] {
        let e = refused(&["opf", "--model", "approximate", "--rx-scale", f]);
        assert!(e.contains("rx_scale"), "{f}: {e}");
    }
    refused(&["opf", "--model", "exact"]);
}

#[test]
fn opf_needs_devices_for_a_case_file() {
    // A copy of an embedded feeder is that feeder (same numbers): the defaults apply.
    let copy = temp("copy.m", CASE33);
    let from_copy = accepted(&["opf", "--case", &copy, "--json"]);
    let from_name = accepted(&["opf", "--json"]);
    let (c, n): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&from_copy).unwrap(),
        serde_json::from_str(&from_name).unwrap(),
    );
    assert_eq!(c["q_mvar"], n["q_mvar"]);
    // One load 1 % higher: no longer an embedded feeder, so no default devices.
    let case = temp(
        "edited.m",
        &format!("{CASE33}\nmpc.bus(:, 3) = mpc.bus(:, 3) * 1.01;\n"),
    );
    let e = refused(&["opf", "--case", &case]);
    assert!(e.contains("--devices") && e.contains(&case), "{e}");
    let devices = temp("devices.json", DEVICES_JSON);
    let out = accepted(&["opf", "--case", &case, "--devices", &devices, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["device_buses"], serde_json::json!([18, 22, 25, 33]));
    // The same devices as TOML, on the embedded case, match the paper's default.
    let toml: String = serde_json::from_str::<Vec<serde_json::Value>>(DEVICES_JSON)
        .unwrap()
        .iter()
        .map(|d| {
            format!(
                "[[devices]]\nkind = {}\nbus_number = {}\nq_max_mvar = {}\np_max_mw = {}\n",
                d["kind"], d["bus_number"], d["q_max_mvar"], d["p_max_mw"]
            )
        })
        .collect();
    let toml = temp("devices.toml", &toml);
    let a = accepted(&["opf", "--devices", &toml, "--json"]);
    let b = accepted(&["opf", "--json"]);
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&a).unwrap(),
        serde_json::from_str(&b).unwrap(),
    );
    assert_eq!(a["q_mvar"], b["q_mvar"]);
    // Approximate model on a case without a paper rx_scale.
    let e = refused(&[
        "opf",
        "--case",
        &case,
        "--devices",
        &devices,
        "--model",
        "approximate",
    ]);
    assert!(e.contains("rx_scale"), "{e}");
}

#[test]
fn bad_devices_files_name_file_and_field() {
    let bad = [
        ("[]", "no device"),
        ("{\"devices\": 3}", "devices"),
        ("[{\"kind\": \"IbEr\", \"bus_number\": 18, \"q_max_mvar\": 2.0, \"p_max_mw\": 1.5, \"size\": 1}]", "size"),
        ("[{\"kind\": \"IbEr\", \"bus_number\": 99, \"q_max_mvar\": 2.0, \"p_max_mw\": 1.5}]", "99"),
        ("[{\"kind\": \"IbEr\", \"bus_number\": 1, \"q_max_mvar\": 2.0, \"p_max_mw\": 1.5}]", "PQ"),
        ("[{\"kind\": \"IbEr\", \"bus_number\": 18, \"q_max_mvar\": -2.0, \"p_max_mw\": 1.5}]", "q_max_mvar"),
        ("[{\"kind\": \"Svg\", \"bus_number\": 18, \"q_max_mvar\": 2.0}]", "p_max_mw"),
        ("[{\"kind\": \"Capacitor\", \"bus_number\": 18, \"q_max_mvar\": 2.0, \"p_max_mw\": 0}]", "Capacitor"),
        ("{", "JSON"),
    ];
    for (text, needle) in bad {
        let path = temp("devices.json", text);
        let e = refused(&["opf", "--devices", &path]);
        assert!(e.contains(&path), "{text}: {e}");
        assert!(e.contains(needle), "{text}: {e}");
    }
    let path = temp(
        "devices.toml",
        "[[devices]]\nkind = \"Svg\"\nbus_number = 5\n",
    );
    let e = refused(&["opf", "--devices", &path]);
    assert!(e.contains(&path) && e.contains("q_max_mvar"), "{e}");
    let e = refused(&["opf", "--devices", "/no/such/devices.json"]);
    assert!(e.contains("/no/such/devices.json"), "{e}");
}

fn scenario(load: &[f64], der: &[f64]) -> String {
    temp(
        "scenario.json",
        &serde_json::json!({"load_multiplier": load, "der_p_mw": der}).to_string(),
    )
}

#[test]
fn bad_scenarios_name_file_and_field() {
    let mut load = vec![1.0; 33];
    let der = [0.5, 0.5, 0.5];
    load[4] = -1.0;
    let e = refused(&["opf", "--scenario", &scenario(&load, &der)]);
    assert!(
        e.contains("load_multiplier[4]") && e.contains("negative"),
        "{e}"
    );
    load[4] = 1e308;
    let e = refused(&["opf", "--scenario", &scenario(&load, &der)]);
    assert!(
        e.contains("load_multiplier[4]") && e.contains("out of range"),
        "{e}"
    );
    let e = refused(&["opf", "--scenario", &scenario(&[1.0; 32], &der)]);
    assert!(e.contains("load_multiplier") && e.contains("32"), "{e}");
    let e = refused(&[
        "opf",
        "--scenario",
        &scenario(&[1.0; 33], &[0.5, -0.5, 0.5]),
    ]);
    assert!(e.contains("der_p_mw[1]"), "{e}");
    let e = refused(&["opf", "--scenario", &scenario(&[1.0; 33], &[0.5])]);
    assert!(e.contains("der_p_mw"), "{e}");
    for text in [
        "[1, 2]",
        "{\"load_multiplier\": [1.0]}",
        "nonsense",
        "{\"load_multiplier\": [], \"der_p_mw\": [], \"x\": 1}",
    ] {
        let path = temp("scenario.json", text);
        let e = refused(&["opf", "--scenario", &path]);
        assert!(e.contains(&path), "{text}: {e}");
    }
    let e = refused(&["opf", "--scenario", "/no/such/scenario.json"]);
    assert!(e.contains("/no/such/scenario.json"), "{e}");
    // A scenario whose loads no feeder carries: the failure names the scenario file.
    let heavy = scenario(&[60.0; 33], &der);
    let out = vvc(&["opf", "--scenario", &heavy]);
    if !out.status.success() {
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{e}");
        assert!(e.contains(&heavy), "{e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}

/// A power flow that fails says why, naming the flag, line or field at fault: the
/// iteration limit, an absurd impedance or an absurd slack set point, not "the loads may
/// be out of range" for everything.
#[test]
fn a_failed_power_flow_names_its_likely_cause() {
    let e = refused(&["powerflow", "--case", "case33bw", "--max-iterations", "1"]);
    assert!(e.contains("iteration limit (1 iterations"), "{e}");
    assert!(!e.contains("loads may be out of range"), "{e}");
    let huge_r = case_with_line(66, "\t1\t2\t1e308\t0.0470\t0\t0\t0\t0\t0\t0\t1\t-360\t360;");
    let e = refused(&["powerflow", "--case", &huge_r]);
    assert!(e.contains("line 66") && e.contains("r = "), "{e}");
    let vg = case_with_line(
        60,
        "\t1\t0\t0\t10\t-10\t2\t100\t1\t10\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0;",
    );
    let e = refused(&["powerflow", "--case", &vg]);
    assert!(e.contains("set point is 2 p.u."), "{e}");
}

/// `vvc opf --json | head -c 100`: a closed pipe ends the output quietly, no panic. The
/// reading end is closed before the command writes (it first solves the OPF).
#[test]
fn a_closed_pipe_ends_the_output_without_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_vvc"))
        .args(["opf", "--case", "case69", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}

/// The vague errors of the earlier corpus: each now names the flag or field and value.
#[test]
fn negative_numbers_empty_names_and_absurd_ratings_are_named() {
    let out = std::env::temp_dir().join(format!("vvc-cli-neg-{}", std::process::id()));
    let out = out.display().to_string();
    // A negative number reaches the flag's parser (not "unexpected argument '-1'").
    let e = refused(&["train", "--days", "-1", "--out", &out]);
    assert!(e.contains("--days") && e.contains("'-1'"), "{e}");
    assert!(!e.contains("unexpected argument"), "{e}");
    let e = refused(&["reproduce", "--seeds", "0,-2", "--plan", "--out", &out]);
    assert!(e.contains("--seeds") && e.contains("'-2'"), "{e}");
    let e = refused(&["train", "--lambda", "-0.5", "--days", "1", "--out", &out]);
    assert!(e.contains("-0.5") && e.contains("lambda"), "{e}");
    // An empty entry in --cases names the problem, not "cannot read case ``".
    let e = refused(&[
        "reproduce",
        "--cases",
        "case33bw,,case69",
        "--plan",
        "--out",
        &out,
    ]);
    assert!(
        e.contains("--cases") && e.contains("empty case name"),
        "{e}"
    );
    let e = refused(&["train", "--case", " ", "--out", &out]);
    assert!(e.contains("--case") && e.contains("empty case name"), "{e}");
    assert!(!std::path::Path::new(&out).exists(), "nothing ran");
    // Absurd ratings and factors name the field and value instead of a solver status.
    let huge = temp(
        "devices.toml",
        "[[devices]]\nkind = \"Svg\"\nbus_number = 33\nq_max_mvar = 1e300\np_max_mw = 0.0\n",
    );
    let e = refused(&["opf", "--devices", &huge]);
    assert!(e.contains("q_max_mvar") && e.contains("1e300"), "{e}");
    assert!(!e.contains("clarabel"), "{e}");
    let e = refused(&["opf", "--model", "approximate", "--rx-scale", "1e300"]);
    assert!(e.contains("rx_scale") && e.contains("1e300"), "{e}");
    let e = refused(&["opf", "--model", "approximate", "--rx-scale", "0"]);
    assert!(e.contains("rx_scale"), "{e}");
    // A device without reactive range names the device, not "index 0".
    let zero = temp(
        "devices.toml",
        "[[devices]]\nkind = \"Svg\"\nbus_number = 33\nq_max_mvar = 0\np_max_mw = 0.0\n\
         [[devices]]\nkind = \"Svg\"\nbus_number = 18\nq_max_mvar = 1\np_max_mw = 0.0\n",
    );
    let e = refused(&[
        "train",
        "--method",
        "drl",
        "--days",
        "1",
        "--preset",
        "quick",
        "--devices",
        &zero,
        "--out",
        &out,
    ]);
    assert!(
        e.contains("device 0 (Svg at bus 33) has q_max_mvar = 0"),
        "{e}"
    );
    assert!(!e.contains("index 0"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}

/// An endless input is cut off with an error, and a method flag the method does not read
/// is refused, as the configuration files refuse it.
#[test]
fn endless_inputs_and_unused_method_flags_are_refused() {
    if std::path::Path::new("/dev/zero").exists() {
        let e = refused(&["powerflow", "--case", "/dev/zero"]);
        assert!(
            e.contains("/dev/zero") && e.contains("more than 268435456 bytes"),
            "{e}"
        );
    }
    let out = std::env::temp_dir().join(format!("vvc-cli-unused-{}", std::process::id()));
    let out = out.display().to_string();
    for (args, flag) in [
        (&["--method", "mbo", "--lambda", "0.3"][..], "--lambda"),
        (&["--method", "rdrl", "--lambda2", "0.3"][..], "--lambda2"),
        (&["--method", "rdrl-e", "--lambda", "0.3"][..], "--lambda"),
        (&["--method", "drl", "--base", "droop"][..], "--base"),
    ] {
        let mut a = vec!["train", "--days", "1", "--out", &out];
        a.extend_from_slice(args);
        let e = refused(&a);
        assert!(
            e.contains(&format!("{flag} does not apply")),
            "{args:?}: {e}"
        );
    }
    for (args, want) in [
        (&["--threads", "3"][..], "--threads must be 1 or 2"),
        (&["--method", "mbo", "--threads", "2"][..], "learns nothing"),
        (
            &["--checkpoint-every", "1e308"][..],
            "--checkpoint-every must be",
        ),
    ] {
        let mut a = vec!["train", "--days", "1", "--out", &out];
        a.extend_from_slice(args);
        let e = refused(&a);
        assert!(e.contains(want), "{args:?}: {e}");
    }
    let e = refused(&["reproduce", "--seeds", "0,0", "--plan", "--out", &out]);
    assert!(e.contains("--seeds lists `0` twice"), "{e}");
    let e = refused(&[
        "reproduce",
        "--cases",
        "case33bw,case33bw",
        "--plan",
        "--out",
        &out,
    ]);
    assert!(e.contains("--cases lists `case33bw` twice"), "{e}");
    let e = refused(&["reproduce", "--jobs", "100000", "--plan", "--out", &out]);
    assert!(e.contains("--jobs") && e.contains("100000"), "{e}");
    assert!(!std::path::Path::new(&out).exists(), "nothing ran");
}
