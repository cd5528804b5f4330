//! Progress with rate and ETA: a bar on a terminal, a plain line every
//! [`LOG_EVERY`] on anything else (a `nohup` log, a Slurm output file).
//!
//! The ETA prices each kind of step (learning, plain) at its own measured cost: a
//! learning step costs about a hundred plain ones, so one rate for both would promise a
//! grid that has just finished its model-based runs in minutes instead of hours.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use vvc::experiment::{StepCount, StepKind, Steps};

/// How often a non-terminal progress line is printed.
const LOG_EVERY: Duration = Duration::from_secs(30);

/// How often the terminal bar's rate and ETA are redrawn.
const BAR_EVERY: Duration = Duration::from_millis(500);

/// Progress over a known number of environment steps.
pub struct Progress {
    bar: Option<ProgressBar>,
    state: Mutex<State>,
}

struct State {
    label: String,
    tally: Tally,
    started: Instant,
    last_shown: Instant,
}

/// What the rate and ETA are computed from.
#[derive(Debug, Clone, Default, PartialEq)]
struct Tally {
    total: StepCount,
    /// Steps done, by this process or earlier ones.
    done: StepCount,
    /// Steps done by this process.
    here: StepCount,
    /// Job-seconds this process spent on its plain and its learning steps.
    plain_s: f64,
    learning_s: f64,
}

impl Tally {
    fn add(&mut self, steps: Steps) {
        match steps {
            Steps::Done { kind, n, seconds } => {
                self.done.add(kind, n);
                self.here.add(kind, n);
                match kind {
                    StepKind::Plain => self.plain_s += seconds,
                    StepKind::Learning => self.learning_s += seconds,
                }
            }
            Steps::Earlier(c) => self.done = self.done + c,
        }
    }

    /// Job-seconds per step of `kind`, once this process has done one.
    fn cost(&self, kind: StepKind) -> Option<f64> {
        let n = self.here.of(kind);
        let s = match kind {
            StepKind::Plain => self.plain_s,
            StepKind::Learning => self.learning_s,
        };
        (n > 0).then(|| s / n as f64)
    }

    /// Wall seconds left after `wall` seconds: each kind's remaining steps at its cost
    /// per step, divided by the jobs seen working side by side (job-seconds per wall
    /// second). `None` while a kind with steps left has none measured yet.
    fn eta(&self, wall: f64) -> Option<f64> {
        let busy = self.plain_s + self.learning_s;
        if busy <= 0.0 || wall <= 0.0 {
            return None;
        }
        let mut job_s = 0.0;
        for kind in [StepKind::Plain, StepKind::Learning] {
            let left = self.total.of(kind).saturating_sub(self.done.of(kind));
            if left > 0 {
                job_s += left as f64 * self.cost(kind)?;
            }
        }
        Some(job_s / (busy / wall))
    }

    /// The rate of one job: of learning steps once there are some, else of plain ones.
    fn rate(&self) -> String {
        let per_s = |kind| self.cost(kind).map(|c| 1.0 / c.max(1e-12));
        match (per_s(StepKind::Learning), per_s(StepKind::Plain)) {
            (Some(r), _) => format!("{r:.1} learning steps/s per job"),
            (None, Some(r)) => format!("{r:.1} steps/s per job"),
            (None, None) => "no steps yet".to_string(),
        }
    }

    /// `rate, elapsed …, ETA …` after `wall` seconds.
    fn status(&self, wall: f64) -> String {
        let eta = match self.eta(wall) {
            Some(s) => hms(s),
            None if self.done.total() >= self.total.total() => hms(0.0),
            None => "? (no learning step measured yet)".to_string(),
        };
        format!("{}, elapsed {}, ETA {eta}", self.rate(), hms(wall))
    }
}

impl Progress {
    /// Progress over `total` steps, labelled `label`.
    pub fn new(total: StepCount, label: &str) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(total.total());
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} steps  {msg}")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            bar.set_prefix(label.to_string());
            bar
        });
        let now = Instant::now();
        Progress {
            bar,
            state: Mutex::new(State {
                label: label.to_string(),
                tally: Tally {
                    total,
                    ..Tally::default()
                },
                started: now,
                last_shown: now,
            }),
        }
    }

    /// More steps done.
    pub fn inc(&self, steps: Steps) {
        let n = match steps {
            Steps::Done { n, .. } => n,
            Steps::Earlier(c) => c.total(),
        };
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.tally.add(steps);
        let every = if self.bar.is_some() {
            BAR_EVERY
        } else {
            LOG_EVERY
        };
        if let Some(bar) = &self.bar {
            bar.inc(n);
        }
        if s.last_shown.elapsed() < every {
            return;
        }
        s.last_shown = Instant::now();
        let status = s.tally.status(s.started.elapsed().as_secs_f64());
        match &self.bar {
            Some(bar) => bar.set_message(status),
            None => {
                let (done, total) = (s.tally.done.total(), s.tally.total.total());
                eprintln!(
                    "{}: {done}/{total} steps ({:.1} %), {status}",
                    s.label,
                    100.0 * done as f64 / total.max(1) as f64,
                );
            }
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(kind: StepKind, n: u64, seconds: f64) -> Steps {
        Steps::Done { kind, n, seconds }
    }

    #[test]
    fn the_eta_prices_each_kind_at_its_own_cost_and_counts_the_jobs() {
        // A grid of 1,000 plain and 1,000 learning steps on two jobs.
        let mut t = Tally {
            total: StepCount {
                plain: 1_000,
                learning: 1_000,
            },
            ..Tally::default()
        };
        // 10 s of wall: two jobs did 800 plain steps at 25 ms each (20 job-seconds).
        t.add(done(StepKind::Plain, 800, 20.0));
        assert_eq!(t.eta(10.0), None, "no learning step measured: no ETA");
        assert!(t.status(10.0).contains("ETA ?"), "{}", t.status(10.0));
        // Then 20 learning steps at 2.5 s each (50 job-seconds), 35 s of wall in all.
        t.add(done(StepKind::Learning, 20, 50.0));
        // Left: 200 plain × 0.025 + 980 learning × 2.5 = 2455 job-seconds, on
        // 70 / 35 = 2 jobs: 1227.5 s. One rate for both kinds (820 steps in 35 s) would
        // have said 1180 × 35 / 820 ≈ 50 s.
        let eta = t.eta(35.0).unwrap();
        assert!((eta - 1227.5).abs() < 1e-9, "{eta}");
        assert!(
            t.rate().starts_with("0.4 learning steps/s per job"),
            "{}",
            t.rate()
        );
    }

    #[test]
    fn earlier_steps_move_the_position_not_the_rates() {
        let mut t = Tally {
            total: StepCount {
                plain: 100,
                learning: 900,
            },
            ..Tally::default()
        };
        // A resumed run: 100 plain and 400 learning steps done by an earlier process.
        t.add(Steps::Earlier(StepCount {
            plain: 100,
            learning: 400,
        }));
        assert_eq!(t.eta(5.0), None);
        t.add(done(StepKind::Learning, 10, 1.0));
        // 490 learning steps left at 0.1 s, one job busy 1 s of 2: 49 / 0.5 = 98 s.
        assert!((t.eta(2.0).unwrap() - 98.0).abs() < 1e-9);
        // All done: ETA zero even though no plain step was measured here.
        t.add(done(StepKind::Learning, 490, 49.0));
        assert!(
            t.status(60.0).ends_with("ETA 0:00:00"),
            "{}",
            t.status(60.0)
        );
    }
}
