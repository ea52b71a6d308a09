//! A line chart of values over time: axes, grid lines at "nice" ticks (1, 2, 5 x 10^k),
//! tick labels, a title, one polyline per series.

use super::{BLACK, Board, GREY, font};
use crate::render::Rgb;

const TEXT: i64 = 2;
const LEFT_PX: i64 = 64;
const RIGHT_PX: i64 = 20;
const TOP_PX: i64 = 22;
const BOTTOM_PX: i64 = 36;

/// A pixel rectangle of the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x: i64,
    pub y: i64,
    pub width: i64,
    pub height: i64,
}

/// One curve: `(time s, value)` points in time order.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub rgb: Rgb,
    pub points: Vec<(f64, f64)>,
}

/// Tick positions covering `[lo, hi]`: a step of 1, 2 or 5 x 10^k giving about `n` ticks.
/// Returns the step and the ticks from the first multiple of the step at or below `lo` to
/// the first at or above `hi`.
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> (f64, Vec<f64>) {
    let span = if hi > lo { hi - lo } else { 1.0 };
    let raw = span / n.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * magnitude);
    let first = (lo / step).floor() as i64;
    let last = ((if hi > lo { hi } else { lo + span }) / step).ceil() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    (step, ticks)
}

/// Index ranges of `times` (ascending) between gaps: a step more than ten times the median
/// step (and over 0.5 s) starts a new segment, so a pause in the data is not drawn as a line.
pub fn segments(times: &[f64]) -> Vec<std::ops::Range<usize>> {
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
    let gap = (10.0 * median).max(0.5);
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..times.len() {
        if times[i] - times[i - 1] > gap {
            out.push(start..i);
            start = i;
        }
    }
    if start < times.len() {
        out.push(start..times.len());
    }
    out
}

/// A tick label with as many decimals as the step needs.
pub fn label(value: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let text = format!("{value:.decimals$}");
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        format!("{:.decimals$}", 0.0)
    } else {
        text
    }
}

/// Draws the chart into `rect`.
pub fn draw(board: &mut Board, rect: Rect, title: &str, x_label: &str, series: &[Series]) {
    let plot = Rect {
        x: rect.x + LEFT_PX,
        y: rect.y + TOP_PX,
        width: (rect.width - LEFT_PX - RIGHT_PX).max(10),
        height: (rect.height - TOP_PX - BOTTOM_PX).max(10),
    };
    board.text(title, plot.x, rect.y + 6, TEXT, BLACK);
    let points = series.iter().flat_map(|s| s.points.iter());
    let (mut t0, mut t1, mut v1) = (f64::MAX, f64::MIN, 0.0f64);
    for &(t, v) in points {
        (t0, t1, v1) = (t0.min(t), t1.max(t), v1.max(v));
    }
    if t0 > t1 {
        (t0, t1) = (0.0, 1.0);
    }
    let (x_step, x_ticks) = nice_ticks(t0, t1, 8);
    let (y_step, y_ticks) = nice_ticks(0.0, if v1 > 0.0 { v1 } else { 1.0 }, 5);
    let (xa, xb) = (x_ticks[0], x_ticks[x_ticks.len() - 1]);
    let yb = y_ticks[y_ticks.len() - 1];
    let to_px = |t: f64, v: f64| {
        (
            plot.x as f64 + (t - xa) / (xb - xa) * plot.width as f64,
            (plot.y + plot.height) as f64 - v / yb * plot.height as f64,
        )
    };
    let bottom = (plot.y + plot.height) as f64;
    for &t in &x_ticks {
        let (x, _) = to_px(t, 0.0);
        board.polyline(&[(x, plot.y as f64), (x, bottom)], 1, GREY);
        board.polyline(&[(x, bottom), (x, bottom + 4.0)], 1, BLACK);
        let text = label(t, x_step);
        let w = font::text_width(&text, TEXT);
        board.text(
            &text,
            x as i64 - w / 2,
            plot.y + plot.height + 8,
            TEXT,
            BLACK,
        );
    }
    for &v in &y_ticks {
        let (_, y) = to_px(xa, v);
        let right = (plot.x + plot.width) as f64;
        board.polyline(&[(plot.x as f64, y), (right, y)], 1, GREY);
        board.polyline(&[(plot.x as f64 - 4.0, y), (plot.x as f64, y)], 1, BLACK);
        let text = label(v, y_step);
        let w = font::text_width(&text, TEXT);
        let h = font::text_height(TEXT);
        board.text(&text, plot.x - 8 - w, y as i64 - h / 2, TEXT, BLACK);
    }
    let w = font::text_width(x_label, TEXT);
    board.text(
        x_label,
        plot.x + plot.width - w,
        plot.y + plot.height + 8 + font::text_height(TEXT) + 4,
        TEXT,
        BLACK,
    );
    let (left, top) = (plot.x as f64, plot.y as f64);
    board.polyline(&[(left, top), (left, bottom)], 1, BLACK);
    board.polyline(
        &[(left, bottom), ((plot.x + plot.width) as f64, bottom)],
        1,
        BLACK,
    );
    for s in series {
        let times: Vec<f64> = s.points.iter().map(|p| p.0).collect();
        for range in segments(&times) {
            let line: Vec<_> = s.points[range].iter().map(|&(t, v)| to_px(t, v)).collect();
            if line.len() == 1 {
                board.polyline(&[line[0], line[0]], 3, s.rgb);
            } else {
                board.polyline(&line, 1, s.rgb);
            }
        }
    }
}

/// A row of coloured swatches with names, starting at `(x, y)`.
pub fn legend(board: &mut Board, x: i64, y: i64, entries: &[(String, Rgb)]) {
    let mut at = x;
    for (name, rgb) in entries {
        let mid = (y + font::text_height(TEXT) / 2) as f64;
        board.polyline(&[(at as f64, mid), (at as f64 + 18.0, mid)], 3, *rgb);
        board.text(name, at + 24, y, TEXT, BLACK);
        at += 24 + font::text_width(name, TEXT) + 20;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pauses_split_a_series() {
        let mut t: Vec<f64> = (0..10).map(|i| f64::from(i) * 0.1).collect();
        t.extend((0..5).map(|i| 5.0 + f64::from(i) * 0.1));
        assert_eq!(segments(&t), vec![0..10, 10..15]);
        assert_eq!(segments(&[1.0]), vec![0..1]);
        assert!(segments(&[]).is_empty());
    }

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        let (step, ticks) = nice_ticks(0.0, 0.87, 5);
        assert_eq!(step, 0.2);
        assert_eq!(ticks.len(), 6);
        assert!((ticks[5] - 1.0).abs() < 1e-12);
        let (step, ticks) = nice_ticks(12.3, 131.0, 8);
        assert_eq!(step, 20.0);
        assert_eq!((ticks[0], ticks[ticks.len() - 1]), (0.0, 140.0));
        assert_eq!(label(0.4000000001, 0.2), "0.4");
        assert_eq!(label(-0.0, 0.5), "0.0");
        assert_eq!(label(140.0, 20.0), "140");
    }
}
