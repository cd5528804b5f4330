//! Smoke runs of every method over a few days, RDRL starting at its base, determinism,
//! and resuming after an interruption.

use std::path::PathBuf;

use vvc::experiment::run::{DayRow, StepRow};
use vvc::experiment::{
    finished_in, plan, run, run_state, seconds_left, seconds_on_jobs, units, write_report,
    BaseKind, GridSpec, Method, Planned, Preset, RunConfig, RunContext, RunError, RunState,
    StepCount, Steps, Unit,
};

/// A small, fast configuration: 2 days, learning from step 96, small networks.
pub(super) fn small(method: Method) -> RunConfig {
    small_days(method, 2)
}

/// [`small`] for `days` days.
pub(super) fn small_days(method: Method, days: usize) -> RunConfig {
    let mut cfg = Preset::Quick.run_config("case33bw", method, 7, Some(days));
    cfg.sac.actor_hidden = vec![32, 32];
    cfg.sac.critic_hidden = vec![32, 32];
    cfg.train.learning_starts = 96;
    cfg.train.updates_per_step = 1;
    cfg.train.batch_size = 32;
    cfg
}

pub(super) fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vvc-runner-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn read<T: serde::de::DeserializeOwned>(path: PathBuf) -> Vec<T> {
    csv::Reader::from_path(&path)
        .unwrap()
        .deserialize()
        .collect::<Result<_, _>>()
        .unwrap()
}

#[test]
fn every_method_runs_and_rdrl_starts_at_its_base() {
    let dir = out_dir("smoke");
    let ctx = RunContext {
        out_dir: &dir,
        progress: &|_| {},
        checkpoint_every_s: 0.0,
        ..RunContext::quiet(&dir)
    };
    let methods = [
        Method::Mbo,
        Method::Ambo,
        Method::Drl,
        Method::Rdrl {
            lambda: 0.5,
            base: BaseKind::Ambo,
        },
        Method::Rdrl {
            lambda: 1.0,
            base: BaseKind::Ambo,
        },
        Method::Brdrl {
            lambda1: 0.5,
            lambda2: 0.2,
            base: BaseKind::Ambo,
        },
        Method::Droop,
        Method::Brdrl {
            lambda1: 0.5,
            lambda2: 0.2,
            base: BaseKind::Droop,
        },
    ];
    let mut days = Vec::new();
    for m in methods {
        let cfg = small(m);
        let s = run(&cfg, &ctx).unwrap();
        assert_eq!((s.steps, s.days), (192, 2), "{m}");
        let d = dir.join(cfg.name());
        for f in [
            "config.toml",
            "steps.csv",
            "days.csv",
            "summary.json",
            "reward.svg",
            "loss.svg",
            "violation.svg",
        ] {
            assert!(d.join(f).is_file(), "{m}: {f}");
        }
        let steps: Vec<StepRow> = read(d.join("steps.csv"));
        assert_eq!(steps.len(), 192);
        assert!(steps
            .iter()
            .all(|r| r.test_reward.is_finite() && r.test_loss_kw > 0.0));
        if m.learns() {
            assert!(
                steps[95].critic_loss_p.is_none() && steps[96].critic_loss_p.is_some(),
                "{m}: learning starts after step 96"
            );
        }
        days.push(read::<DayRow>(d.join("days.csv")));
    }
    // A finished boost run again: its steps and its first stage's are told as earlier
    // work (192 + 192 steps, learning after step 96 of each).
    let told = std::sync::Mutex::new(Vec::new());
    let boost = small(methods[5]);
    run(
        &boost,
        &RunContext {
            progress: &|s| told.lock().unwrap().push(s),
            ..ctx
        },
    )
    .unwrap();
    let both = StepCount {
        plain: 2 * 96,
        learning: 2 * 96,
    };
    assert_eq!(boost.steps(), both);
    assert_eq!(*told.lock().unwrap(), [Steps::Earlier(both)]);
    assert!(
        dir.join("case33bw-rdrl-l0.5-s7-d2/stage.safetensors")
            .is_file(),
        "RDRL stores its stage for boosting"
    );
    let (mbo, ambo, rdrl) = (&days[0], &days[1], &days[3]);
    // MBO plans on the true network: never worse than AMBO on it.
    for (a, b) in mbo.iter().zip(ambo) {
        assert!(a.test_reward >= b.test_reward - 1e-9);
    }
    // RDRL starts as its base: the actor's last layer is ~0, so day 0 is AMBO's within 1 %.
    let rel = (rdrl[0].test_reward - ambo[0].test_reward).abs() / ambo[0].test_reward.abs();
    assert!(
        rel < 0.01,
        "RDRL day 0 {} vs AMBO {} ({:.3} %)",
        rdrl[0].test_reward,
        ambo[0].test_reward,
        rel * 100.0
    );
    // So does BRDRL on its first stage (before its own learning starts).
    let files = write_report(&dir).unwrap();
    let md = std::fs::read_to_string(files.markdown).unwrap();
    for label in [
        "mbo",
        "ambo",
        "drl",
        "rdrl-l0.5",
        "rdrl-l1",
        "brdrl-l0.5-0.2",
        "droop",
        "rdrl-droop-l0.5",
        "brdrl-droop-l0.5-0.2",
    ] {
        assert!(md.contains(&format!("| {label} |")), "report lists {label}");
    }
    // Each run names the code that computed it: this build's identity.
    let mbo_run = "case33bw-mbo-s7-d2";
    let summary: vvc::experiment::RunSummary =
        serde_json::from_slice(&std::fs::read(dir.join(mbo_run).join("summary.json")).unwrap())
            .unwrap();
    let row = format!(
        "| {mbo_run} | {} | {} |",
        &summary.provenance.run_key[..16],
        vvc::experiment::code_identity().describe()
    );
    assert!(md.contains(&row), "{row} not in the report");
    // The droop's curve is part of its resolved configuration (IEEE 1547 Category B).
    let droop_cfg = std::fs::read_to_string(dir.join("case33bw-droop-s7-d2/config.toml")).unwrap();
    assert!(
        droop_cfg.contains("[droop]") && droop_cfg.contains("0.92"),
        "{droop_cfg}"
    );
    let ambo_cfg =
        std::fs::read_to_string(dir.join("case33bw-rdrl-l0.5-s7-d2/config.toml")).unwrap();
    assert!(!ambo_cfg.contains("droop"), "{ambo_cfg}");
    assert!(files.figures.len() >= 5);
    // 2-day runs are not the paper's 300: its reductions are not printed beside them.
    assert!(md.contains("not comparable"), "{md}");
    for label in ["rdrl-l0.5", "brdrl-l0.5-0.2"] {
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap();
        let paper_column = row.split('|').nth(8).unwrap().trim();
        assert_eq!(paper_column, "–", "{row}");
    }
    // A days.csv that lost its rows is an error naming the file, not NaN rows (in a run
    // without a manifest, as a store before manifests wrote it; with one, its hash fails
    // first: tests/vvc/report_input.rs).
    std::fs::remove_file(dir.join("case33bw-drl-s7-d2/manifest.json")).unwrap();
    let days_csv = dir.join("case33bw-drl-s7-d2/days.csv");
    let header = std::fs::read_to_string(&days_csv).unwrap();
    std::fs::write(&days_csv, header.lines().next().unwrap()).unwrap();
    let err = write_report(&dir).unwrap_err().to_string();
    assert!(
        err.contains("case33bw-drl-s7-d2/days.csv") && err.contains("0 day rows"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn same_seed_same_results_and_resume_after_interruption() {
    let dir = out_dir("resume");
    let told = std::sync::Mutex::new(Vec::new());
    let ctx = RunContext {
        out_dir: &dir,
        progress: &|s| told.lock().unwrap().push(s),
        checkpoint_every_s: 0.0,
        ..RunContext::quiet(&dir)
    };
    let cfg = small(Method::Rdrl {
        lambda: 0.5,
        base: BaseKind::Ambo,
    });
    let run_dir = dir.join(cfg.name());
    let first = run(&cfg, &ctx).unwrap();
    let steps = std::fs::read(run_dir.join("steps.csv")).unwrap();
    // Every step was done here, each told once, with its kind: learning after
    // `learning_starts`.
    let mut done = StepCount::default();
    for s in told.lock().unwrap().drain(..) {
        match s {
            Steps::Done { kind, n, seconds } => {
                assert!(seconds >= 0.0 && seconds.is_finite(), "{seconds}");
                done.add(kind, n);
            }
            Steps::Earlier(_) => panic!("a fresh run reported earlier steps"),
        }
    }
    assert_eq!(done, cfg.own_steps());
    assert_eq!(done.total(), first.steps);
    let starts = cfg.train.learning_starts;
    assert!(
        done.learning > 0 && done.learning == first.steps - starts,
        "{done:?}"
    );

    // A finished run is not redone: the same summary comes back, files untouched, and
    // the progress display hears of its steps as earlier work (not at this run's rate).
    let mtime = std::fs::metadata(run_dir.join("steps.csv"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(run(&cfg, &ctx).unwrap(), first);
    assert_eq!(*told.lock().unwrap(), [Steps::Earlier(cfg.own_steps())]);
    assert_eq!(
        std::fs::metadata(run_dir.join("steps.csv"))
            .unwrap()
            .modified()
            .unwrap(),
        mtime
    );

    // Damaged: no summary (which its manifest lists), a truncated CSV and a user's file.
    // The folder is corrupt: moved to quarantine whole (nothing deleted), then redone.
    std::fs::remove_file(run_dir.join("summary.json")).unwrap();
    std::fs::write(run_dir.join("steps.csv"), &steps[..steps.len() / 3]).unwrap();
    std::fs::write(run_dir.join("notes.txt"), b"mine").unwrap();
    let again = run(&cfg, &ctx).unwrap();
    assert_eq!(
        std::fs::read(run_dir.join("steps.csv")).unwrap(),
        steps,
        "a restarted run reproduces the same numbers"
    );
    assert_eq!(
        (again.final_test_reward, again.steps),
        (first.final_test_reward, first.steps)
    );
    let quarantined: Vec<_> = std::fs::read_dir(dir.join(".quarantine"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(quarantined.len(), 1, "{quarantined:?}");
    assert_eq!(
        std::fs::read(quarantined[0].join("notes.txt")).unwrap(),
        b"mine"
    );
    // The first file that fails its manifest's hash: the truncated steps.csv.
    let reason = std::fs::read_to_string(quarantined[0].join("REASON.txt")).unwrap();
    assert!(
        reason.contains("steps.csv") && reason.contains("SHA-256"),
        "{reason}"
    );
    // A stray temporary file of an interrupted write (the writer's own name) is removed
    // by the next lock holder; a user's file that only looks like one is left alone.
    let stray = ".steps.csv.tmp123-ThreadId(4)-1";
    std::fs::write(run_dir.join(stray), b"partial").unwrap();
    std::fs::write(run_dir.join(".steps.csv.tmp123-x-1"), b"mine").unwrap();
    assert_eq!(run(&cfg, &ctx).unwrap(), again);
    assert!(!run_dir.join(stray).exists());
    assert_eq!(
        std::fs::read(run_dir.join(".steps.csv.tmp123-x-1")).unwrap(),
        b"mine"
    );
    std::fs::remove_file(run_dir.join(".steps.csv.tmp123-x-1")).unwrap();

    // A different configuration under the same name is refused, not overwritten.
    let mut other = cfg.clone();
    other.sac.lr_actor = 1e-3;
    assert!(matches!(run(&other, &ctx), Err(RunError::Conflict { .. })));
    assert_eq!(std::fs::read(run_dir.join("steps.csv")).unwrap(), steps);

    // A stored stage whose action box was edited (and its manifest resealed over it, so
    // that the hash does not catch it) is refused by the boost that loads it.
    let stage = run_dir.join("stage.safetensors");
    let mut ckpt = rdrl::Checkpoint::read(&stage).unwrap();
    let hi: Vec<f32> = ckpt.meta("stage.hi").unwrap();
    ckpt.set_meta("stage.hi", &vec![20.0f32; hi.len()]).unwrap();
    ckpt.write(&stage).unwrap();
    let key = first.provenance.run_key.clone();
    let files = [
        "config.toml",
        "steps.csv",
        "days.csv",
        "summary.json",
        "stage.safetensors",
    ];
    runs::store::seal(&run_dir, &key, None, &files).unwrap();
    let boost = small(Method::Brdrl {
        lambda1: 0.5,
        lambda2: 0.2,
        base: BaseKind::Ambo,
    });
    let err = run(&boost, &ctx).unwrap_err().to_string();
    assert!(err.contains("action box"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn shards_partition_the_grid_and_model_based_units_come_first() {
    use vvc::experiment::{parse_shard, shard};
    let spec = GridSpec {
        cases: vec!["case33bw".into(), "case69".into()],
        seeds: vec![0, 1],
        preset: Preset::Paper,
        days: None,
        sweep: true,
        droop: false,
        profile: None,
        devices: None,
    };
    let all = units(&spec);
    // Per case and seed: MBO, AMBO, DRL and a BRDRL (with its RDRL) for each of ten λ.
    assert_eq!(all.len(), 2 * 2 * (3 + 10));
    let first_learning = all.iter().position(|u| u.runs[0].method.learns()).unwrap();
    assert_eq!(first_learning, 2 * 2 * 2);
    assert!(all[first_learning..]
        .iter()
        .all(|u| u.runs[0].method.learns()));
    assert_eq!(
        all.iter().map(|u| u.steps().total()).sum::<u64>(),
        4 * (2 + 1 + 10 * 2) * 28_800
    );
    // Of them the learning ones: after step 960 of each of the 1 + 10 · 2 learning runs.
    assert_eq!(
        all.iter().map(|u| u.steps().learning).sum::<u64>(),
        4 * (1 + 10 * 2) * (28_800 - 960)
    );
    let names = |units: &[vvc::experiment::Unit]| -> Vec<String> {
        units.iter().map(|u| u.runs[0].name()).collect()
    };
    let mut merged: Vec<String> = (1..=3)
        .flat_map(|k| names(&shard(all.clone(), k, 3)))
        .collect();
    merged.sort();
    let mut expected = names(&all);
    expected.sort();
    assert_eq!(
        merged, expected,
        "three shards cover every unit exactly once"
    );
    assert_eq!(parse_shard("2/5"), Ok((2, 5)));
    for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
        assert!(parse_shard(bad).is_err(), "{bad}");
    }
}

/// A hand-written run configuration means the paper's run: the `[sac]`/`[train]` settings
/// it leaves out are the paper's (not rdrl's generic SAC defaults), the ones it gives are
/// kept, and a bad value is an error naming its line.
#[test]
fn a_partial_run_configuration_takes_the_papers_settings() {
    let cfg = RunConfig::from_toml(
        "case = \"case33bw\"\nseed = 1\nmethod = { kind = \"drl\" }\n\
         [sac]\nactor_hidden = [64, 64]\n[train]\nbatch_size = 32\n",
    )
    .unwrap();
    let paper = rdrl::SacConfig::rdrl_paper();
    assert_eq!(cfg.sac.actor_hidden, vec![64, 64]);
    assert_eq!(
        (cfg.sac.gamma, cfg.sac.lr_actor, &cfg.sac.critic_hidden),
        (0.0, 1e-4, &paper.critic_hidden)
    );
    assert_eq!(
        (
            cfg.train.batch_size,
            cfg.train.updates_per_step,
            cfg.train.test_every
        ),
        (32, 4, 1)
    );
    // No tables at all: the paper's settings throughout.
    let bare = RunConfig::from_toml("case = \"case69\"\nseed = 0\nmethod = { kind = \"ambo\" }\n")
        .unwrap();
    assert_eq!(
        (bare.sac, bare.train),
        (paper, rdrl::TrainConfig::rdrl_paper())
    );
    let err = RunConfig::from_toml(
        "case = \"case33bw\"\nseed = 0\nmethod = { kind = \"drl\" }\n[sac]\ngamma = \"high\"\n",
    )
    .unwrap_err();
    assert!(err.contains("line 5") && err.contains("gamma"), "{err}");
}

/// The committed paper results regenerate the committed tables (which the book includes)
/// exactly: `vvc report` on a copy of `results/paper` writes the same `tables.md`.
#[test]
fn the_committed_results_regenerate_the_books_tables() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let results = root.join("results/paper");
    let copy = out_dir("paper-tables");
    let mut runs = 0;
    for entry in std::fs::read_dir(&results).unwrap() {
        let from = entry.unwrap().path();
        if !from.join("summary.json").is_file() {
            continue;
        }
        let to = copy.join(from.file_name().unwrap());
        std::fs::create_dir_all(&to).unwrap();
        for f in ["summary.json", "days.csv", "config.toml"] {
            std::fs::copy(from.join(f), to.join(f)).unwrap();
        }
        runs += 1;
    }
    assert!(runs >= 20, "results/paper holds {runs} finished runs");
    let files = write_report(&copy).unwrap();
    let regenerated = std::fs::read_to_string(&files.tables).unwrap();
    // The committed runs predate code identities, and the report says so for each.
    let md = std::fs::read_to_string(&files.markdown).unwrap();
    let before = md
        .lines()
        .filter(|l| l.ends_with("| before code identities (vvc 0.1.0) |"))
        .count();
    assert_eq!(
        before, runs,
        "every committed run is listed as before code identities"
    );
    let committed = std::fs::read_to_string(results.join("tables.md")).unwrap();
    assert_eq!(
        regenerated, committed,
        "results/paper/tables.md is stale: run `vvc report results/paper` and commit it"
    );
    // The headline table, and the README's copy of it.
    let headline = std::fs::read_to_string(&files.headline).unwrap();
    assert_eq!(
        headline,
        std::fs::read_to_string(results.join("headline.md")).unwrap(),
        "results/paper/headline.md is stale: run `vvc report results/paper` and commit it"
    );
    assert!(headline.lines().count() >= 2 + 3, "{headline}");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(
        readme.contains(&headline),
        "README.md's headline table differs from results/paper/headline.md: copy it over"
    );
    // So do the committed figures (the book shows them through `book/src/figures/grid`).
    let names = |dir: &std::path::Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let (fig_new, fig_old) = (copy.join("figures"), results.join("figures"));
    assert_eq!(
        names(&fig_new),
        names(&fig_old),
        "results/paper/figures is stale: run `vvc report results/paper` and commit it"
    );
    for f in names(&fig_new) {
        assert!(
            std::fs::read(fig_new.join(&f)).unwrap() == std::fs::read(fig_old.join(&f)).unwrap(),
            "results/paper/figures/{f} is stale: run `vvc report results/paper` and commit it"
        );
    }
    let book = std::fs::read_to_string(root.join("book/src/reproducing.md")).unwrap();
    assert!(book.contains("{{#include ../../results/paper/tables.md}}"));
    assert!(
        root.join("book/src/figures/grid/case33bw-d300-reward.svg")
            .is_file(),
        "the book's figures/grid links to results/paper/figures"
    );
    // The MBO daily loss beside the authors' code, per feeder.
    for (case, authors) in [
        ("case33bw", "4.199"),
        ("case69", "3.355"),
        ("case118zh", "14.702"),
    ] {
        let section = committed
            .split(&format!("## {case}, 300 days"))
            .nth(1)
            .unwrap();
        assert!(
            section.contains(&format!("the authors' published code: {authors} MW")),
            "{case}"
        );
    }
    std::fs::remove_dir_all(copy).unwrap();
}

/// `plan` says where each run of a grid stands — finished, resumable from its checkpoint
/// (after an interruption), to do — and prices what is left by the finished runs; a run
/// resumed from that checkpoint tells the progress display its earlier steps first.
#[test]
fn the_plan_says_what_is_left_and_a_resumed_run_counts_its_earlier_steps() {
    let dir = out_dir("plan");
    let quiet = RunContext {
        out_dir: &dir,
        progress: &|_| {},
        checkpoint_every_s: 0.0,
        ..RunContext::quiet(&dir)
    };
    let rdrl = |seed| RunConfig {
        seed,
        ..small(Method::Rdrl {
            lambda: 0.5,
            base: BaseKind::Ambo,
        })
    };
    let (done, cut) = (rdrl(7), rdrl(8));
    let finished = run(&done, &quiet).unwrap();
    // Interrupted in its second day: the checkpoint of day 1 (96 steps) stays.
    let told = std::sync::atomic::AtomicU64::new(0);
    let interrupting = RunContext {
        out_dir: &dir,
        progress: &|s| {
            if let Steps::Done { n, .. } = s {
                if told.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n > 150 {
                    panic!("interrupted");
                }
            }
        },
        checkpoint_every_s: 0.0,
        ..RunContext::quiet(&dir)
    };
    let crash = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(&cut, &interrupting)));
    assert!(crash.is_err(), "the run was interrupted");
    let boost = RunConfig {
        seed: 7,
        ..small(Method::Brdrl {
            lambda1: 0.5,
            lambda2: 0.2,
            base: BaseKind::Ambo,
        })
    };
    let units: Vec<Unit> = [&done, &cut, &boost]
        .map(|c| Unit {
            runs: vec![c.clone()],
        })
        .into();
    let planned = plan(&units, &dir).unwrap();
    // The boost's first stage is `done`, listed once.
    let names: Vec<String> = planned.iter().map(|p| p.cfg.name()).collect();
    assert_eq!(names, [done.name(), cut.name(), boost.name()]);
    assert_eq!(
        planned.iter().map(|p| p.unit).collect::<Vec<_>>(),
        [0, 1, 2]
    );
    assert!(matches!(planned[0].state, RunState::Finished(_)));
    assert!(
        matches!(planned[1].state, RunState::Resumable { steps: 96 }),
        "{:?}",
        planned[1].state
    );
    assert!(matches!(planned[2].state, RunState::ToDo));
    // Learning starts after step 96: all 96 learning steps of `cut` are left.
    assert_eq!(
        planned[1].steps_left(),
        StepCount {
            plain: 0,
            learning: 96
        }
    );
    // `cut` is priced by its finished sibling (same case and method), the boost (no
    // sibling) by the case's learning rate.
    let left = seconds_left(&planned, &finished_in(&dir));
    let rate = finished.steps_per_s_learning.unwrap();
    assert_eq!(left[0], Some(0.0));
    assert_eq!(left[1], Some(finished.wall().seconds));
    assert_eq!(left[2], Some(96.0 / rate));

    // Resumed: the display hears of the 96 earlier steps (as plain, before learning)
    // before any step done here.
    let heard = std::sync::Mutex::new(Vec::new());
    let recording = RunContext {
        out_dir: &dir,
        progress: &|s| heard.lock().unwrap().push(s),
        checkpoint_every_s: 0.0,
        ..RunContext::quiet(&dir)
    };
    let resumed = run(&cut, &recording).unwrap();
    assert_eq!(resumed.resumed_at_step, Some(96));
    assert_eq!(
        heard.lock().unwrap()[0],
        Steps::Earlier(StepCount {
            plain: 96,
            learning: 0
        })
    );
    assert!(matches!(
        plan(&units, &dir).unwrap()[1].state,
        RunState::Finished(_)
    ));
    // Other settings under a finished run's name: in conflict, as `run` would refuse it.
    let mut other = done.clone();
    other.sac.lr_actor = 1e-3;
    let conflict = plan(&[Unit { runs: vec![other] }], &dir).unwrap();
    assert!(
        matches!(
            &conflict[..],
            [Planned {
                state: RunState::Conflict { .. },
                ..
            }]
        ),
        "{conflict:?}"
    );
    // Only runs of the same case and length price a run: not a 3-day one by 2-day runs.
    let alike = |days| Unit {
        runs: vec![small_days(Method::Drl, days)],
    };
    let finished = finished_in(&dir);
    assert_eq!(finished.len(), 2);
    let priced = |days| seconds_left(&plan(&[alike(days)], &dir).unwrap(), &finished);
    assert_eq!(priced(3), [None]);
    assert!(
        matches!(priced(2)[..], [Some(s)] if s > 0.0),
        "{:?}",
        priced(2)
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// The plan's wall time on N jobs is the schedule `execute` runs: the model-based units
/// first, then each learning unit on the first worker free (costs worked out by hand).
#[test]
fn the_plan_schedules_the_units_as_the_workers_take_them() {
    let seeds = [1, 2, 3];
    let mut units = vec![Unit {
        runs: vec![small(Method::Mbo)],
    }];
    units.extend(seeds.map(|seed| Unit {
        runs: vec![RunConfig {
            seed,
            ..small(Method::Drl)
        }],
    }));
    let planned: Vec<Planned> = units
        .iter()
        .enumerate()
        .map(|(unit, u)| Planned {
            cfg: u.runs[0].clone(),
            state: RunState::ToDo,
            unit,
        })
        .collect();
    let seconds = [Some(10.0), Some(30.0), Some(20.0), Some(20.0)];
    // One job: everything in a row.
    assert_eq!(seconds_on_jobs(&units, &planned, &seconds, 1), 80.0);
    // Two: MBO (10), then 30 on one worker beside 20 + 20 on the other.
    assert_eq!(seconds_on_jobs(&units, &planned, &seconds, 2), 50.0);
    // Three: MBO, then the longest learning unit; more jobs than units change nothing.
    assert_eq!(seconds_on_jobs(&units, &planned, &seconds, 3), 40.0);
    assert_eq!(seconds_on_jobs(&units, &planned, &seconds, 8), 40.0);
    // An unpriced run counts nothing.
    let unpriced = [Some(10.0), None, Some(20.0), Some(20.0)];
    assert_eq!(seconds_on_jobs(&units, &planned, &unpriced, 2), 30.0);
}

/// The committed results are the runs today's code runs: every one of them is found
/// finished, under the same run key, by the plan of the paper grid (so `vvc reproduce
/// --preset paper --out results/paper --plan` lists exactly what is left).
#[test]
fn the_committed_results_are_the_runs_of_todays_grid() {
    let results = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results/paper");
    let spec = GridSpec {
        cases: ["case33bw", "case69", "case118zh"].map(String::from).into(),
        seeds: vec![0, 1, 2],
        preset: Preset::Paper,
        days: None,
        sweep: true,
        droop: true,
        profile: None,
        devices: None,
    };
    let mut configs: Vec<RunConfig> = units(&spec).into_iter().flat_map(|u| u.runs).collect();
    let stages: Vec<RunConfig> = configs.iter().filter_map(|c| c.first_stage()).collect();
    configs.extend(stages);
    let mut committed = 0;
    for entry in std::fs::read_dir(&results).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.join("summary.json").is_file() {
            continue;
        }
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        let cfg = configs
            .iter()
            .find(|c| c.name() == name)
            .unwrap_or_else(|| panic!("{name} is not a run of the paper grid"));
        let state = run_state(cfg, &results).unwrap();
        assert!(
            matches!(state, RunState::Finished(_)),
            "{name}: {state:?} (its run key is not today's)"
        );
        // Sealed: every committed file has its SHA-256 in the run's manifest, so an edit
        // of a committed number is found (`vvc seal results/paper` after landing).
        let required = ["config.toml", "summary.json", "days.csv"];
        let manifest = runs::store::check_finished(&dir, &required).unwrap();
        assert!(manifest.is_some(), "{name} has no manifest.json");
        committed += 1;
    }
    assert!(committed >= 20, "{committed}");
}
