//! The report's picture of one swept parameter: a chart per metric (those any group has), the
//! metric against the parameter's value, one line per input. Where other parameters are
//! swept too, a point is the mean over the groups with that value (the caption says so).
//! Numeric values are placed by value, others (presets) evenly in their sweep order.

use std::path::Path;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{Group, Metric, swept_keys, swept_value};
use crate::diff::output::Output;
use crate::render::{self, FONT, PALETTE};

/// Width of the picture, px.
pub const WIDTH_PX: u32 = 900;
/// Height of one metric's chart, px.
pub const CHART_HEIGHT_PX: u32 = 260;

/// The metrics drawn, in order (each only when some group has it).
const DRAWN: [Metric; 7] = [
    Metric::SeedAgreementM,
    Metric::ApeRmseM,
    Metric::RpeRmseM,
    Metric::BeamAgreement,
    Metric::MeanLogLikelihood,
    Metric::FreeShare,
    Metric::TimesRealTime,
];

/// One input's line: `(x, metric)` per value of the parameter.
type Line = (String, Vec<(f64, f64)>);

/// The x positions of `key`'s values (numbers where all are numbers, else sweep order) and
/// the tick labels.
fn positions(groups: &[Group], key: &str) -> Vec<(String, f64)> {
    let mut values: Vec<String> = Vec::new();
    for g in groups {
        if let Some(v) = swept_value(g, key) {
            if !values.contains(&v) {
                values.push(v);
            }
        }
    }
    let numbers: Option<Vec<f64>> = values.iter().map(|v| v.parse::<f64>().ok()).collect();
    match numbers {
        Some(n) => values.into_iter().zip(n).collect(),
        None => values
            .into_iter()
            .enumerate()
            .map(|(i, v)| (v, i as f64))
            .collect(),
    }
}

fn lines(groups: &[Group], key: &str, metric: Metric, at: &[(String, f64)]) -> Vec<Line> {
    let mut inputs: Vec<&str> = groups.iter().map(|g| g.id.input_name.as_str()).collect();
    inputs.dedup();
    inputs
        .into_iter()
        .map(|input| {
            let mut points: Vec<(f64, f64)> = at
                .iter()
                .filter_map(|(value, x)| {
                    let v: Vec<f64> = groups
                        .iter()
                        .filter(|g| {
                            g.id.input_name == input && swept_value(g, key).as_ref() == Some(value)
                        })
                        .filter_map(|g| metric.of(g))
                        .collect();
                    (!v.is_empty()).then(|| (*x, v.iter().sum::<f64>() / v.len() as f64))
                })
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            (input.to_owned(), points)
        })
        .filter(|(_, p)| !p.is_empty())
        .collect()
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.08 * (hi - lo)
    } else {
        0.5_f64.max(lo.abs() * 0.1)
    };
    (lo - pad, hi + pad)
}

fn chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    key: &str,
    metric: Metric,
    at: &[(String, f64)],
    lines: &[Line],
    caption: &str,
) -> anyhow::Result<()> {
    let (x0, x1) = range(at.iter().map(|a| a.1));
    // Room on the right for the legend, so it covers no point.
    let x1 = x1 + 0.3 * (x1 - x0);
    let (y0, y1) = range(lines.iter().flat_map(|l| l.1.iter().map(|p| p.1)));
    let better = if metric.higher_is_better() {
        "higher is better"
    } else {
        "lower is better"
    };
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{} ({better}){caption}", metric.name()), (FONT, 18))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .context("laying out a sweep chart")?;
    let numeric = at.iter().all(|(v, x)| v.parse::<f64>().ok() == Some(*x));
    let labels: Vec<(String, f64)> = at.to_vec();
    let label_of = move |x: &f64| {
        labels
            .iter()
            .find(|(_, p)| (p - x).abs() < 1e-9)
            .map_or_else(String::new, |(v, _)| v.clone())
    };
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(240, 240, 240))
        .x_desc(key)
        .y_desc(metric.name())
        .label_style((FONT, 14));
    if !numeric {
        mesh.x_labels(at.len().max(2) * 4)
            .x_label_formatter(&label_of);
    }
    mesh.draw().context("drawing a sweep chart's axes")?;
    for (i, (input, points)) in lines.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))
            .context("drawing a line")?
            .label(input.as_str())
            .legend(render::line_legend(colour));
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .context("drawing points")?;
    }
    render::draw_legend(&mut chart)
}

/// Draws `key`'s picture of `groups` to `path` (atomically).
pub fn write(path: &Path, groups: &[Group], key: &str) -> anyhow::Result<()> {
    render::check_png_name(path)?;
    render::register_font();
    let at = positions(groups, key);
    let others = swept_keys(groups).len() > 1;
    let caption = if others {
        "; mean over the other swept parameters"
    } else {
        ""
    };
    let charts: Vec<(Metric, Vec<Line>)> = DRAWN
        .iter()
        .map(|&m| (m, lines(groups, key, m, &at)))
        .filter(|(_, l)| !l.is_empty())
        .collect();
    let height_px = CHART_HEIGHT_PX * charts.len().max(1) as u32;
    let mut rgb = vec![255u8; WIDTH_PX as usize * height_px as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH_PX, height_px)).into_drawing_area();
        root.fill(&WHITE).context("clearing the picture")?;
        let areas = root.split_evenly((charts.len().max(1), 1));
        for ((metric, lines), area) in charts.iter().zip(&areas) {
            chart(area, key, *metric, &at, lines, caption)?;
        }
        root.present().context("finishing the picture")?;
    }
    let out = Output::new(path, &[])?;
    render::save_png(out.path(), WIDTH_PX, height_px, &rgb)?;
    out.commit()
}
