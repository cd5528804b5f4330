//! The methods against each other and the run store: the oracle is never below the MPC on
//! the accurate (AC) model, and a learning run interrupted and resumed ends with the same
//! bytes as one that was not.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ess::env::{DayOrder, EssEnv};
use ess::evaluate::play_day;
use ess::experiment::{run, EvalSet, Learning, Method, RawRun, RunConfig, RunContext, World};
use ess::policy::{dispatcher, oracle_plan, Forecast, Mpc, PlanPolicy};
use ess::task::Task;

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ess-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_oracle_is_never_below_the_mpc_on_the_ac_model() {
    let world = World::embedded().unwrap();
    let days: Vec<usize> = world.series.test.iter().copied().step_by(9).collect();
    let disp = dispatcher(&world.net, &world.fleet).unwrap();
    for task in Task::ALL {
        let mut env = EssEnv::new(
            &world.net,
            Arc::clone(&world.series),
            world.fleet.clone(),
            days.clone(),
            DayOrder::InOrder,
        )
        .unwrap()
        .with_task(task);
        for &d in &days {
            let plan = oracle_plan(&disp, &world.series, &world.fleet, d, task).unwrap();
            assert!(
                plan.cone_gap_pu < 1e-5,
                "relaxation not tight: {}",
                plan.cone_gap_pu
            );
            let oracle = play_day(&mut env, &mut PlanPolicy::new(&plan), d).unwrap();
            for forecast in [
                Forecast::TrainingMean,
                Forecast::DayAheadPrice,
                Forecast::Perfect,
            ] {
                let mut mpc = Mpc::new(
                    &world.net,
                    &world.fleet,
                    Arc::clone(&world.series),
                    forecast,
                    task,
                )
                .unwrap();
                let m = play_day(&mut env, &mut mpc, d).unwrap();
                assert!(
                    oracle.day_return >= m.day_return - 1e-6,
                    "{task:?} {}: oracle {} < MPC ({forecast:?}) {}",
                    oracle.date,
                    oracle.day_return,
                    m.day_return
                );
            }
        }
    }
}

fn tiny(method: Method, lambda: Option<f32>) -> RunConfig {
    tiny_in(Task::RlAdn, method, lambda)
}

fn tiny_in(task: Task, method: Method, lambda: Option<f32>) -> RunConfig {
    RunConfig::new(RawRun {
        task,
        method,
        seed: if method.learns() { 1 } else { 0 },
        lambda,
        first_lambda: None,
        first_days: None,
        learning: method.learns().then_some(Learning {
            days: 4,
            hidden: 8,
            learning_starts_days: 1,
            eval_every_days: 2,
            updates_per_step: 2,
            reward_scale: 0.1,
            init_alpha: 0.1,
        }),
        eval: EvalSet::Test,
        eval_limit: Some(2),
    })
    .unwrap()
}

fn bytes(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", dir.display()))
}

#[test]
fn an_interrupted_learning_run_resumes_to_the_same_bytes() {
    let world = World::embedded().unwrap();
    let cfg = tiny_in(Task::DayAhead, Method::Rdrl, Some(0.3));
    let whole = temp("whole");
    run(&cfg, &world, &RunContext::quiet(&whole)).unwrap();
    // Interrupt after day 3 (the progress callback is called before that day's checkpoint,
    // so the checkpoint of day 2 is the last one written).
    let cut = temp("cut");
    let stop = |_: &str, day: u64, _: u64, _: f64| assert!(day < 3, "interrupted");
    let mut ctx = RunContext::quiet(&cut);
    ctx.progress = &stop;
    let interrupted = catch_unwind(AssertUnwindSafe(|| run(&cfg, &world, &ctx)));
    assert!(interrupted.is_err());
    assert!(cut.join(cfg.name()).join("checkpoint.json").exists());
    let notes = std::sync::Mutex::new(Vec::new());
    let notice = |m: &str| notes.lock().unwrap().push(m.to_string());
    let mut ctx = RunContext::quiet(&cut);
    ctx.notice = &notice;
    run(&cfg, &world, &ctx).unwrap();
    assert!(
        notes
            .lock()
            .unwrap()
            .iter()
            .any(|m| m.contains("resumed after 2 training days")),
        "{notes:?}"
    );
    let (a, b) = (whole.join(cfg.name()), cut.join(cfg.name()));
    for f in ["days.csv", "train.csv", "curve.csv"] {
        assert_eq!(bytes(&a, f), bytes(&b, f), "{f}");
    }
    // The training rows carry the updates' diagnostics from the first day with updates,
    // and the curve has its validation point before the last one on the run's days.
    let train = String::from_utf8(bytes(&a, "train.csv")).unwrap();
    let header = train.lines().next().unwrap();
    for field in [
        "alpha",
        "entropy",
        "critic_loss_saving",
        "q_mean_voltage",
        "actor_grad_norm",
    ] {
        assert!(header.split(',').any(|h| h == field), "{header}");
    }
    let day2: Vec<&str> = train.lines().nth(2).unwrap().split(',').collect();
    assert_eq!(day2[3], "192", "96 steps × 2 updates on day 2: {day2:?}");
    assert!(
        day2.iter()
            .skip(4)
            .all(|v| v.parse::<f64>().is_ok_and(f64::is_finite)),
        "{day2:?}"
    );
    let curve = String::from_utf8(bytes(&a, "curve.csv")).unwrap();
    let sets: Vec<&str> = curve
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(sets, ["validation", "test"]);
    // The stage's bytes (its header is written in sorted order, so the same content is
    // the same file and a recomputed run matches its manifest).
    assert_eq!(
        bytes(&a, "stage.safetensors"),
        bytes(&b, "stage.safetensors")
    );
    assert!(
        !b.join("checkpoint.json").exists(),
        "the checkpoint is removed once finished"
    );
    // A finished run is reused, not recomputed; an edited one is quarantined and redone.
    let again = run(&cfg, &world, &RunContext::quiet(&whole)).unwrap();
    let first: ess::experiment::RunSummary =
        serde_json::from_slice(&bytes(&a, "summary.json")).unwrap();
    assert_eq!(again, first);
    let mut days = bytes(&a, "days.csv");
    let k = days.len() - 3;
    days[k] = if days[k] == b'1' { b'2' } else { b'1' };
    std::fs::write(a.join("days.csv"), &days).unwrap();
    let redone = run(&cfg, &world, &RunContext::quiet(&whole)).unwrap();
    assert_eq!(redone.saving_eur, first.saving_eur);
    assert!(whole.join(".quarantine").read_dir().unwrap().count() == 1);
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&cut);
}

#[test]
fn a_boosted_run_needs_its_first_stage_and_a_foreign_folder_is_left_alone() {
    let world = World::embedded().unwrap();
    let out = temp("boost");
    let mut raw = tiny(Method::Rdrl, Some(0.3)).raw().clone();
    raw.method = Method::Brdrl;
    raw.first_lambda = Some(0.3);
    raw.lambda = Some(0.1);
    let boost = RunConfig::new(raw).unwrap();
    let e = run(&boost, &world, &RunContext::quiet(&out)).unwrap_err();
    assert!(
        e.to_string()
            .contains("needs the finished run `rl-adn-rdrl-l0.3-d4-e2-s1`"),
        "{e}"
    );
    run(
        &boost.first_stage().unwrap(),
        &world,
        &RunContext::quiet(&out),
    )
    .unwrap();
    let s = run(&boost, &world, &RunContext::quiet(&out)).unwrap();
    assert_eq!(s.days, 2);
    // Another run's folder under this run's name: a conflict, nothing touched.
    let mpc = tiny(Method::Mpc, None);
    let dir = out.join(mpc.name());
    run(&mpc, &world, &RunContext::quiet(&out)).unwrap();
    runs::store::seal(
        &dir,
        &"0".repeat(64),
        None,
        &["config.json", "days.csv", "summary.json"],
    )
    .unwrap();
    let before: Vec<Vec<u8>> = ["manifest.json", "days.csv"]
        .iter()
        .map(|f| bytes(&dir, f))
        .collect();
    let e = run(&mpc, &world, &RunContext::quiet(&out)).unwrap_err();
    assert!(e.to_string().contains("left as it is"), "{e}");
    let after: Vec<Vec<u8>> = ["manifest.json", "days.csv"]
        .iter()
        .map(|f| bytes(&dir, f))
        .collect();
    assert_eq!(before, after);
    let _ = std::fs::remove_dir_all(&out);
}

/// The first lines of a committed `days.csv` (header and `k` days).
fn committed_days(run: &str, k: usize) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../results/ess")
        .join(run)
        .join("days.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().take(k + 1).map(|l| format!("{l}\n")).collect()
}

#[test]
fn the_committed_mpc_and_oracle_days_are_recomputed_byte_for_byte() {
    let world = World::embedded().unwrap();
    let out = temp("golden");
    for (task, method, run_name) in [
        (Task::RlAdn, Method::Mpc, "rl-adn-mpc"),
        (Task::RlAdn, Method::Oracle, "rl-adn-oracle"),
        (Task::DayAhead, Method::Mpc, "day-ahead-mpc"),
        (Task::DayAhead, Method::Oracle, "day-ahead-oracle"),
    ] {
        let cfg = tiny_in(task, method, None);
        run(&cfg, &world, &RunContext::quiet(&out)).unwrap();
        let mine = std::fs::read_to_string(out.join(cfg.name()).join("days.csv")).unwrap();
        assert_eq!(mine, committed_days(run_name, 2), "{run_name}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The committed learning stages are what their manifests say, and what they do: each
/// `stage.safetensors` hashes to its manifest's entry, rewriting it through today's
/// checkpoint writer gives its bytes with the header in canonical (sorted) order (the
/// committed ones were written before the header was sorted), and the loaded stage
/// replays the first test days of the run's committed `days.csv` byte for byte.
#[test]
fn the_committed_learning_stages_match_their_manifests_and_replay_their_days() {
    use rdrl::residual::Residual;
    use rdrl::sac::GaussianActor;
    let world = World::embedded().unwrap();
    let out = temp("golden-stage");
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/ess");
    for (task, run_name) in [
        (Task::RlAdn, "rl-adn-rdrl-l0.5-d1000-s0"),
        (Task::DayAhead, "day-ahead-rdrl-l0.25-d1000-s0"),
    ] {
        let dir = results.join(run_name);
        let stage = std::fs::read(dir.join("stage.safetensors")).unwrap();
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(
            manifest["body"]["files"]["stage.safetensors"].as_str(),
            Some(runs::hash::sha256_hex(&stage).as_str()),
            "{run_name}"
        );
        let mpc = world.mpc(task).unwrap();
        let mut policy: Residual<Mpc, GaussianActor> =
            Residual::load(mpc, dir.join("stage.safetensors")).unwrap();
        let again = out.join(format!("{run_name}.safetensors"));
        policy.save(&again).unwrap();
        assert_eq!(
            std::fs::read(&again).unwrap(),
            rdrl::checkpoint::canonical_header(&stage).unwrap(),
            "{run_name}"
        );
        let days = world.series.test[..2].to_vec();
        let mut env = world.env(task, days.clone(), DayOrder::InOrder).unwrap();
        let rows = ess::evaluate::play_days(&mut env, &mut policy, &days).unwrap();
        let csv = runs::io::csv_bytes(Path::new("days.csv"), &rows).unwrap();
        assert_eq!(
            String::from_utf8(csv).unwrap(),
            committed_days(run_name, 2),
            "{run_name}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
