//! The one place that makes progress bars: drawn on a terminal, hidden otherwise or when quiet.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar over `len` units (`unit` names them: "scans", "bytes"), hidden when stderr is not a
/// terminal or `quiet` is set.
pub fn bar(len: u64, unit: &str, quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
        return bar;
    }
    let template = if unit == "bytes" {
        "{spinner} [{elapsed_precise}] {wide_bar} {bytes}/{total_bytes} ({bytes_per_sec}, ETA {eta})"
            .to_owned()
    } else {
        format!(
            "{{spinner}} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {unit} ({{per_sec}}, ETA {{eta}})"
        )
    };
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

/// A multi-bar display (`sweep`), hidden when stderr is not a terminal or `quiet` is set;
/// bars added to it take its visibility.
pub fn multi(quiet: bool) -> indicatif::MultiProgress {
    if quiet || !std::io::stderr().is_terminal() {
        indicatif::MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
    } else {
        indicatif::MultiProgress::new()
    }
}

/// [`bar`] with `label` in front (one of several bars of a [`multi`] display).
pub fn labelled_bar(unit: &str, label: &str, quiet: bool) -> ProgressBar {
    let bar = bar(0, unit, quiet).with_prefix(label.to_owned());
    let template = format!("{{prefix:40!}} {{wide_bar}} {{pos}}/{{len}} {unit} (ETA {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}
