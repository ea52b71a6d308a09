//! The one place that makes progress bars: drawn on a terminal, hidden otherwise or when quiet.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

/// A bar over `total_bytes` of input, hidden unless `show` and stderr is a terminal.
pub fn bytes_bar(total_bytes: u64, show: bool) -> ProgressBar {
    if !show || !std::io::stderr().is_terminal() {
        return ProgressBar::with_draw_target(Some(total_bytes), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(total_bytes);
    let template = "{spinner} [{elapsed_precise}] {wide_bar} {bytes}/{total_bytes} \
                    ({bytes_per_sec}, ETA {eta})";
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}
