//! Progress bars with rate and ETA.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `total` environment steps, labelled `label`.
pub fn steps_bar(total: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} steps  {per_sec}  ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    bar
}
