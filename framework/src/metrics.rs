//! Training metrics: one [`StepRecord`] per environment step, one [`EpisodeRecord`] per
//! finished episode, and sinks that keep them (memory, CSV).

use crate::env::RewardSpec;
use crate::learner::UpdateStats;
use std::path::Path;

/// Errors of a metrics sink.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// CSV or I/O failure.
    #[error("metrics CSV error: {0}")]
    Csv(#[from] csv::Error),
    /// I/O failure.
    #[error("metrics I/O error: {0}")]
    Io(#[from] std::io::Error),
}

/// What one environment step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step index, from 1.
    pub step: u64,
    /// Episode index, from 0.
    pub episode: u64,
    /// Training reward components (stochastic action).
    pub train_reward: Vec<f64>,
    /// `Σ_k w_k r_k` of the training action.
    pub train_total: f64,
    /// Test reward components of the deterministic action on the same state, when tested.
    pub test_reward: Option<Vec<f64>>,
    /// `Σ_k w_k r_k` of the test action.
    pub test_total: Option<f64>,
    /// Mean of this step's update statistics (`None` before learning starts).
    pub update: Option<UpdateStats>,
    /// The episode this step ended, if it ended one.
    pub episode_end: Option<EpisodeRecord>,
}

/// A finished training episode: its undiscounted return `Σ_t r_{k,t}` per component and
/// weighted, and its length.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeRecord {
    /// Episode index, from 0.
    pub episode: u64,
    /// The step that ended it (from 1).
    pub end_step: u64,
    /// Steps in the episode.
    pub length: u64,
    /// `Σ_t r_{k,t}` per component, in the order of the reward spec.
    pub returns: Vec<f64>,
    /// `Σ_t Σ_k w_k r_{k,t}`.
    pub total: f64,
    /// Ended in a terminal state (`false`: truncated by a time limit).
    pub terminated: bool,
}

/// Receives one record per environment step.
pub trait MetricsSink {
    /// Records a step.
    fn record(&mut self, rec: &StepRecord) -> Result<(), MetricsError>;
    /// Records a finished episode (after the step that ended it). Default: ignored.
    fn record_episode(&mut self, ep: &EpisodeRecord) -> Result<(), MetricsError> {
        let _ = ep;
        Ok(())
    }
    /// Flushes buffered output (end of training).
    fn flush(&mut self) -> Result<(), MetricsError> {
        Ok(())
    }
}

/// Discards everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NullMetrics;

impl MetricsSink for NullMetrics {
    fn record(&mut self, _: &StepRecord) -> Result<(), MetricsError> {
        Ok(())
    }
}

/// Keeps every record in memory.
#[derive(Debug, Default, Clone)]
pub struct MemoryMetrics {
    /// Records in step order.
    pub records: Vec<StepRecord>,
    /// Finished episodes in order.
    pub episodes: Vec<EpisodeRecord>,
}

impl MemoryMetrics {
    /// Mean test total over records `from..to` that were tested.
    pub fn mean_test_total(&self, from: usize, to: usize) -> Option<f64> {
        let v: Vec<f64> = self.records[from.min(self.records.len())..to.min(self.records.len())]
            .iter()
            .filter_map(|r| r.test_total)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

impl MetricsSink for MemoryMetrics {
    fn record(&mut self, rec: &StepRecord) -> Result<(), MetricsError> {
        self.records.push(rec.clone());
        Ok(())
    }
    fn record_episode(&mut self, ep: &EpisodeRecord) -> Result<(), MetricsError> {
        self.episodes.push(ep.clone());
        Ok(())
    }
}

/// Writes one CSV row per step: `step, episode, train_<k>…, train_total, test_<k>…,
/// test_total, critic_loss_<k>…, actor_loss, alpha, entropy` (empty cells when absent).
pub struct CsvMetrics<W: std::io::Write> {
    w: csv::Writer<W>,
    k: usize,
}

impl CsvMetrics<std::fs::File> {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>, spec: &RewardSpec) -> Result<Self, MetricsError> {
        Self::from_writer(std::fs::File::create(path)?, spec)
    }
}

impl<W: std::io::Write> CsvMetrics<W> {
    /// Wraps a writer and writes the header.
    pub fn from_writer(w: W, spec: &RewardSpec) -> Result<Self, MetricsError> {
        let mut w = csv::Writer::from_writer(w);
        let names: Vec<&str> = spec.components().iter().map(|c| c.name.as_str()).collect();
        let mut header = vec!["step".to_string(), "episode".to_string()];
        header.extend(names.iter().map(|n| format!("train_{n}")));
        header.push("train_total".into());
        header.extend(names.iter().map(|n| format!("test_{n}")));
        header.push("test_total".into());
        header.extend(names.iter().map(|n| format!("critic_loss_{n}")));
        header.extend(["actor_loss", "alpha", "entropy"].map(String::from));
        w.write_record(&header)?;
        Ok(Self { w, k: names.len() })
    }

    /// The inner writer (flushes first).
    pub fn into_inner(self) -> Result<W, MetricsError> {
        self.w
            .into_inner()
            .map_err(|e| MetricsError::Io(e.into_error()))
    }
}

impl<W: std::io::Write> MetricsSink for CsvMetrics<W> {
    fn record(&mut self, r: &StepRecord) -> Result<(), MetricsError> {
        let mut row = vec![r.step.to_string(), r.episode.to_string()];
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        row.extend(r.train_reward.iter().map(f64::to_string));
        row.push(r.train_total.to_string());
        match &r.test_reward {
            Some(t) => row.extend(t.iter().map(f64::to_string)),
            None => row.extend(std::iter::repeat_n(String::new(), self.k)),
        }
        row.push(opt(r.test_total));
        match &r.update {
            Some(u) => {
                row.extend(u.critic_loss.iter().map(f64::to_string));
                row.push(u.actor_loss.to_string());
                row.extend([u.alpha, u.entropy].map(opt));
            }
            None => row.extend(std::iter::repeat_n(String::new(), self.k + 3)),
        }
        self.w.write_record(&row)?;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), MetricsError> {
        self.w.flush()?;
        Ok(())
    }
}
