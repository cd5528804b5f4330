//! Progress with rate and ETA: a bar on a terminal, a plain line every
//! [`LOG_EVERY`] on anything else (a `nohup` log, a Slurm output file).

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use vvc::experiment::Steps;

/// How often a non-terminal progress line is printed.
const LOG_EVERY: Duration = Duration::from_secs(30);

/// Progress over a known number of environment steps.
pub struct Progress {
    bar: ProgressBar,
    log: Option<Mutex<LogState>>,
}

struct LogState {
    label: String,
    total: u64,
    /// Steps done, by this process or earlier ones.
    done: u64,
    /// Steps done by this process (the rate's numerator).
    here: u64,
    started: Instant,
    last: Instant,
}

impl Progress {
    /// Progress over `total` steps, labelled `label`.
    pub fn new(total: u64, label: &str) -> Progress {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{msg} [{bar:40}] {pos}/{len} steps  {per_sec}  ETA {eta}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message(label.to_string());
            return Progress { bar, log: None };
        }
        let now = Instant::now();
        Progress {
            bar: ProgressBar::hidden(),
            log: Some(Mutex::new(LogState {
                label: label.to_string(),
                total,
                done: 0,
                here: 0,
                started: now,
                last: now,
            })),
        }
    }

    /// More steps done: the rate and ETA count only those done by this process (a resumed
    /// run's earlier steps are not done at the rate of this one).
    pub fn inc(&self, steps: Steps) {
        let (n, here) = match steps {
            Steps::Done(n) => (n, n),
            Steps::Earlier(n) => (n, 0),
        };
        self.bar.inc(n);
        if let Steps::Earlier(_) = steps {
            self.bar.reset_eta();
        }
        let Some(log) = &self.log else { return };
        let mut s = log.lock().unwrap_or_else(|e| e.into_inner());
        s.done += n;
        s.here += here;
        if s.last.elapsed() < LOG_EVERY {
            return;
        }
        s.last = Instant::now();
        let secs = s.started.elapsed().as_secs_f64();
        let rate = s.here as f64 / secs.max(1e-9);
        let eta = s.total.saturating_sub(s.done) as f64 / rate.max(1e-9);
        eprintln!(
            "{}: {}/{} steps ({:.1} %), {rate:.1} steps/s, elapsed {}, ETA {}",
            s.label,
            s.done,
            s.total,
            100.0 * s.done as f64 / s.total.max(1) as f64,
            hms(secs),
            hms(eta)
        );
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}
