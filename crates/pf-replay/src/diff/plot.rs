//! `--plot`: one PNG with the trajectories over the reference's map (top) and the
//! translation and heading errors over time (below), drawn with `plotters` through
//! [`crate::render`]. Runs are drawn as compared, i.e. after `--align`.
//!
//! The error charts' y axis is robust: it runs from 0 to 1.25 times the 98th percentile
//! (numpy linear, over all runs) of the errors, so one convergence spike does not flatten
//! the steady error into a line at zero. Larger errors are drawn at the top edge and the
//! chart's caption says how many there are and how large the largest is. A line is broken
//! at a pause or a jump ([`crate::render::segments`]).

use std::path::{Path, PathBuf};

use anyhow::Context;
use pf_eval::ape::PoseError;
use pf_eval::stats::percentile_sorted;
use pf_eval::trajectory::secs_exact;
use pf_msgs::MapGrid;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::output::Output;
use crate::render::{self, FONT, GREEN, MapTrack, PALETTE, View};

/// The reference's colour; runs take [`RUN_COLOURS`] in turn.
pub const REF_COLOUR: RGBColor = GREEN;
/// The runs' colours, in order.
pub const RUN_COLOURS: [RGBColor; 4] = [PALETTE[0], PALETTE[1], PALETTE[2], PALETTE[3]];

/// Width of the picture, px.
pub const WIDTH_PX: u32 = 1000;
/// Height of one error chart, px.
pub const CHART_HEIGHT_PX: u32 = 320;
/// Most height the map panel takes, px.
const MAP_MAX_HEIGHT_PX: u32 = 900;
/// Percentile (numpy linear) of all errors that sets an error chart's y range, and the head
/// room above it.
const Y_PERCENTILE: f64 = 98.0;
const Y_HEADROOM: f64 = 1.25;

/// One run as the plot needs it.
#[derive(Debug)]
pub struct PlotRun<'a> {
    /// The legend's text.
    pub name: &'a str,
    /// The matched pairs' errors.
    pub errors: &'a [PoseError],
    /// The run's whole trajectory: `(time s, x m, y m)` in map coordinates (after alignment).
    pub path: Vec<(f64, f64, f64)>,
}

fn track(name: &str, colour: RGBColor, width_px: u32, path: &[(f64, f64, f64)]) -> MapTrack {
    MapTrack {
        name: name.to_owned(),
        colour,
        width_px,
        pieces: render::segments(path)
            .into_iter()
            .map(|r| path[r].iter().map(|&(_, x, y)| (x, y)).collect())
            .collect(),
        mark_end: false,
    }
}

/// The y range of an error chart: `[0, 1.25 * p98]` of all values (a unit range when there
/// are none or they are all zero), and how many values lie above it.
pub fn robust_range(values: &[f64]) -> (f64, usize) {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let top = Y_HEADROOM * percentile_sorted(&sorted, Y_PERCENTILE);
    let top = if top.is_finite() && top > 0.0 {
        top
    } else {
        1.0
    };
    (top, sorted.iter().filter(|&&v| v > top).count())
}

/// One error chart: `value` of every run's errors over time since `t0_s`.
fn error_chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    y_desc: &str,
    t0_s: f64,
    runs: &[PlotRun<'_>],
    value: fn(&PoseError) -> f64,
) -> anyhow::Result<()> {
    let all: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.errors.iter().map(value))
        .collect();
    let (top, above) = robust_range(&all);
    let t = |e: &PoseError| secs_exact(e.run_time_ns) - t0_s;
    let t_end = runs
        .iter()
        .filter_map(|r| r.errors.last().map(t))
        .fold(0.0, f64::max)
        .max(1e-3);
    let caption = if above > 0 {
        let max = all.iter().copied().fold(0.0, f64::max);
        format!(
            "{title}: y axis to 1.25 x p98; {above} of {} above it (max {max:.3})",
            all.len()
        )
    } else {
        title.to_owned()
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..top)
        .context("laying out an error chart")?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(240, 240, 240))
        .max_light_lines(4)
        .x_desc(format!(
            "time since the first matched pose (s; t0 = {t0_s:.3} s)"
        ))
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()
        .context("drawing an error chart's axes")?;
    for (i, run) in runs.iter().enumerate() {
        let colour = RUN_COLOURS[i % RUN_COLOURS.len()];
        let points: Vec<(f64, f64, f64)> = run
            .errors
            .iter()
            .map(|e| (t(e), value(e).min(top), 0.0))
            .collect();
        // Break only at pauses: an error may jump, the plot of it should show the jump.
        let times: Vec<(f64, f64, f64)> = points.iter().map(|p| (p.0, 0.0, 0.0)).collect();
        for (k, range) in render::segments(&times).into_iter().enumerate() {
            let series = chart
                .draw_series(LineSeries::new(
                    points[range].iter().map(|p| (p.0, p.1)),
                    colour.stroke_width(1),
                ))
                .context("drawing an error series")?;
            if k == 0 {
                series.label(run.name).legend(render::line_legend(colour));
            }
        }
    }
    if !runs.iter().all(|r| r.errors.is_empty()) {
        render::draw_legend(&mut chart).context("drawing an error chart's legend")?;
    }
    Ok(())
}

/// Draws the picture and writes it to `path` (atomically; never over an input). The name
/// must end in `.png`.
pub fn write(
    path: &Path,
    inputs: &[PathBuf],
    map: Option<&MapGrid>,
    reference: &[(f64, f64, f64)],
    runs: &[PlotRun<'_>],
) -> anyhow::Result<()> {
    render::check_png_name(path)?;
    let view = View::around(
        reference
            .iter()
            .chain(runs.iter().flat_map(|r| r.path.iter()))
            .map(|&(_, x, y)| (x, y)),
    );
    let (map_height_px, view) = render::map_panel_size(view, WIDTH_PX, MAP_MAX_HEIGHT_PX);
    let height_px = map_height_px + 2 * CHART_HEIGHT_PX;
    let mut tracks = vec![track("reference", REF_COLOUR, 3, reference)];
    tracks.extend(
        runs.iter()
            .enumerate()
            .map(|(i, r)| track(r.name, RUN_COLOURS[i % RUN_COLOURS.len()], 1, &r.path)),
    );
    let t0_s = runs
        .iter()
        .filter_map(|r| r.errors.first().map(|e| secs_exact(e.run_time_ns)))
        .fold(f64::INFINITY, f64::min);
    let t0_s = if t0_s.is_finite() { t0_s } else { 0.0 };
    let mut rgb = vec![255u8; WIDTH_PX as usize * height_px as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH_PX, height_px)).into_drawing_area();
        root.fill(&WHITE).context("clearing the picture")?;
        let (top, charts) = root.split_vertically(map_height_px);
        let (translation, heading) = charts.split_vertically(CHART_HEIGHT_PX);
        let title = "trajectories (runs as compared, after --align if given)";
        render::draw_map_panel(&top, map, view, title, &tracks)?;
        error_chart(
            &translation,
            "APE translation error",
            "error (m)",
            t0_s,
            runs,
            |e| e.translation_m,
        )?;
        error_chart(
            &heading,
            "APE heading error",
            "error (deg)",
            t0_s,
            runs,
            |e| e.heading_deg,
        )?;
        root.present().context("finishing the picture")?;
    }
    let out = Output::new(path, inputs)?;
    render::save_png(out.path(), WIDTH_PX, height_px, &rgb)?;
    out.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(path: &Path) -> (usize, Vec<u8>) {
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        (info.width as usize, pixels)
    }

    #[test]
    fn a_spike_does_not_set_the_y_axis() {
        let mut v = vec![0.05; 500];
        v[3] = 6.0;
        let (top, above) = robust_range(&v);
        assert!((top - 0.0625).abs() < 1e-12, "{top}");
        assert_eq!(above, 1);
        assert_eq!(robust_range(&[]), (1.0, 0));
        assert_eq!(robust_range(&[0.0, 0.0]), (1.0, 0));
    }

    #[test]
    fn the_picture_has_the_map_above_the_charts() {
        let map = MapGrid {
            width: 200,
            height: 100,
            resolution_m: 0.1,
            free_probability: vec![0.0; 20_000],
        };
        let reference: Vec<_> = (0..50)
            .map(|i| (f64::from(i), 5.0 + 0.2 * f64::from(i), 5.0))
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let run = PlotRun {
            name: "run",
            errors: &[],
            path: reference.clone(),
        };
        write(&path, &[], Some(&map), &reference, &[run]).unwrap();
        let (width, pixels) = decode(&path);
        let height = pixels.len() / 3 / width;
        assert_eq!(width, WIDTH_PX as usize);
        assert!(height > 2 * CHART_HEIGHT_PX as usize);
        // The map panel holds the (occupied: black) map and the run in its colour.
        let map_rows = height - 2 * CHART_HEIGHT_PX as usize;
        let panel = &pixels[..map_rows * width * 3];
        let c = RUN_COLOURS[0];
        assert!(panel.chunks(3).any(|p| p == [c.0, c.1, c.2]));
        assert!(panel.chunks(3).filter(|p| *p == [0, 0, 0]).count() > 10_000);
        // The bottom right corner is chart background.
        assert_eq!(pixels[pixels.len() - 3..], [255, 255, 255]);
    }

    #[test]
    fn a_jpeg_name_is_refused_before_anything_is_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.jpg");
        let e = write(&path, &[], None, &[], &[]).unwrap_err();
        assert!(format!("{e:#}").contains("PNG only"), "{e:#}");
        assert!(!path.exists());
    }
}
