//! `--plot`: one PNG with both trajectories over the reference's map (top) and the
//! translation and heading errors over time (below), drawn with [`crate::render::Canvas`].
//!
//! The Canvas draws in map coordinates, so the whole picture is one synthetic map: the
//! cells of the reference's `/map` around the trajectories (unknown where the crop leaves
//! the map; plain white when the file has no map) on top of white cells that hold the
//! charts. [`Board`] turns pixel coordinates into that map's metres, which is how the charts
//! (axes, ticks, labels in the built-in [`font`]) are drawn with the same primitives.
//! Runs are drawn as compared, i.e. after `--align`.

pub mod chart;
pub mod font;

use std::path::{Path, PathBuf};

use pf_msgs::MapGrid;

use super::output::Output;
use crate::render::{BLUE, Canvas, GREEN, ORANGE, PURPLE, RED, Rgb};
use pf_eval::ape::PoseError;

/// The reference's colour; runs take [`RUN_COLOURS`] in turn.
pub const REF_COLOUR: Rgb = GREEN;
pub const RUN_COLOURS: [Rgb; 4] = [RED, BLUE, ORANGE, PURPLE];
pub const BLACK: Rgb = [0, 0, 0];
pub const GREY: Rgb = [200, 200, 200];

const CHART_HEIGHT_PX: usize = 260;
const LEGEND_HEIGHT_PX: usize = 24;
const MIN_WIDTH_PX: usize = 760;
const MAP_TARGET_PX: f64 = 720.0;

/// A Canvas addressed in pixels (0, 0 = top left).
#[derive(Debug)]
pub struct Board {
    canvas: Canvas,
    height_px: usize,
    m_per_px: f64,
}

impl Board {
    /// The centre of pixel `(px, py)` in the canvas's map coordinates.
    fn world(&self, px: f64, py: f64) -> (f64, f64) {
        (
            (px + 0.5) * self.m_per_px,
            (self.height_px as f64 - py - 0.5) * self.m_per_px,
        )
    }

    pub fn pixel(&mut self, px: i64, py: i64, rgb: Rgb) {
        let (x, y) = self.world(px as f64, py as f64);
        self.canvas.dot(x, y, 0, rgb);
    }

    /// A polyline through pixel positions (fractions allowed).
    pub fn polyline(&mut self, points_px: &[(f64, f64)], width_px: i64, rgb: Rgb) {
        let world: Vec<_> = points_px.iter().map(|&(x, y)| self.world(x, y)).collect();
        self.canvas.polyline(&world, width_px, rgb);
    }

    pub fn text(&mut self, text: &str, x0: i64, y0: i64, size: i64, rgb: Rgb) {
        for (x, y) in font::pixels(text, x0, y0, size) {
            self.pixel(x, y, rgb);
        }
    }
}

/// One run as the plot needs it.
#[derive(Debug)]
pub struct PlotRun<'a> {
    pub name: &'a str,
    pub errors: &'a [PoseError],
    /// The run's whole trajectory: `(time s, x m, y m)` in map coordinates (after alignment).
    pub path: Vec<(f64, f64, f64)>,
}

/// Where the map crop sits in the picture.
struct Layout {
    resolution_m: f64,
    scale: usize,
    width_cells: usize,
    map_rows: usize,
    chart_rows: usize,
    /// Map cell index of the crop's first column and row.
    first_cell: (i64, i64),
    /// Columns of map shown left of the crop when the picture is wider than the crop.
    offset_cells: usize,
}

impl Layout {
    fn new(map: Option<&MapGrid>, points: &[(f64, f64)]) -> Self {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(x, y) in points {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (0.0, 0.0, 1.0, 1.0);
        }
        let span = (x1 - x0).max(y1 - y0).max(1e-3);
        let margin = (0.05 * span).max(1.0);
        let resolution_m = map.map_or(span / 600.0, |m| m.resolution_m);
        let cell = |v: f64| (v / resolution_m).floor() as i64;
        let first_cell = (cell(x0 - margin), cell(y0 - margin));
        let cols = (cell(x1 + margin) - first_cell.0 + 1).max(1) as usize;
        let map_rows = (cell(y1 + margin) - first_cell.1 + 1).max(1) as usize;
        let scale = (MAP_TARGET_PX / cols.max(map_rows) as f64)
            .round()
            .clamp(1.0, 8.0) as usize;
        let width_cells = cols.max(MIN_WIDTH_PX.div_ceil(scale));
        let chart_rows = (LEGEND_HEIGHT_PX + 2 * CHART_HEIGHT_PX).div_ceil(scale);
        Self {
            resolution_m,
            scale,
            width_cells,
            map_rows,
            chart_rows,
            first_cell,
            offset_cells: (width_cells - cols) / 2,
        }
    }

    /// The synthetic map: the crop on top, white below for the charts.
    fn grid(&self, map: Option<&MapGrid>) -> MapGrid {
        let height = self.map_rows + self.chart_rows;
        let mut free = vec![1.0f32; self.width_cells * height];
        if let Some(map) = map {
            for row in 0..self.map_rows {
                // The whole panel width shows the map, the crop centred in it.
                for col in 0..self.width_cells {
                    let ix = self.first_cell.0 + col as i64 - self.offset_cells as i64;
                    let iy = self.first_cell.1 + row as i64;
                    let inside = ix >= 0
                        && iy >= 0
                        && (ix as usize) < map.width
                        && (iy as usize) < map.height;
                    free[(self.chart_rows + row) * self.width_cells + col] = if inside {
                        map.free_probability[iy as usize * map.width + ix as usize]
                    } else {
                        -1.0
                    };
                }
            }
        }
        MapGrid {
            width: self.width_cells,
            height,
            resolution_m: self.resolution_m,
            free_probability: free,
        }
    }

    /// A map-frame point in the synthetic map's frame.
    fn place(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let r = self.resolution_m;
        (
            x - (self.first_cell.0 - self.offset_cells as i64) as f64 * r,
            y - (self.first_cell.1 - self.chart_rows as i64) as f64 * r,
        )
    }
}

/// Draws the picture and writes it to `path` (atomically; never over an input).
pub fn write(
    path: &Path,
    inputs: &[PathBuf],
    map: Option<&MapGrid>,
    reference: &[(f64, f64, f64)],
    runs: &[PlotRun<'_>],
) -> anyhow::Result<()> {
    let all: Vec<(f64, f64)> = reference
        .iter()
        .chain(runs.iter().flat_map(|r| r.path.iter()))
        .map(|&(_, x, y)| (x, y))
        .collect();
    let layout = Layout::new(map, &all);
    let canvas = Canvas::from_map(&layout.grid(map), layout.scale);
    let height_px = (layout.map_rows + layout.chart_rows) * layout.scale;
    let mut board = Board {
        canvas,
        height_px,
        m_per_px: layout.resolution_m / layout.scale as f64,
    };
    let mut draw_path = |path: &[(f64, f64, f64)], width_px: i64, rgb: Rgb| {
        let times: Vec<f64> = path.iter().map(|p| p.0).collect();
        for range in chart::segments(&times) {
            let placed: Vec<_> = path[range]
                .iter()
                .map(|&(_, x, y)| layout.place((x, y)))
                .collect();
            board.canvas.polyline(&placed, width_px, rgb);
        }
    };
    draw_path(reference, 3, REF_COLOUR);
    for (i, run) in runs.iter().enumerate() {
        draw_path(&run.path, 1, RUN_COLOURS[i % RUN_COLOURS.len()]);
    }
    let width_px = (layout.width_cells * layout.scale) as i64;
    let top = (layout.map_rows * layout.scale) as i64;
    let mut legend: Vec<(String, Rgb)> = vec![("reference".into(), REF_COLOUR)];
    legend.extend(
        runs.iter()
            .enumerate()
            .map(|(i, r)| (r.name.to_owned(), RUN_COLOURS[i % RUN_COLOURS.len()])),
    );
    chart::legend(&mut board, 12, top + 8, &legend);
    let charts = [
        (
            "translation error m",
            (|e: &PoseError| e.translation_m) as fn(&PoseError) -> f64,
        ),
        ("heading error deg", |e: &PoseError| e.heading_deg),
    ];
    for (k, (title, value)) in charts.iter().enumerate() {
        let series: Vec<chart::Series> = runs
            .iter()
            .enumerate()
            .map(|(i, run)| chart::Series {
                rgb: RUN_COLOURS[i % RUN_COLOURS.len()],
                points: run
                    .errors
                    .iter()
                    .map(|e| (pf_eval::trajectory::secs_exact(e.run_time_ns), value(e)))
                    .collect(),
            })
            .collect();
        let rect = chart::Rect {
            x: 0,
            y: top + (LEGEND_HEIGHT_PX + k * CHART_HEIGHT_PX) as i64,
            width: width_px,
            height: CHART_HEIGHT_PX as i64,
        };
        chart::draw(&mut board, rect, title, "time s", &series);
    }
    let out = Output::new(path, inputs)?;
    board.canvas.save_png(out.path())?;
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
    fn board_pixels_land_where_addressed() {
        let map = MapGrid {
            width: 40,
            height: 30,
            resolution_m: 0.05,
            free_probability: vec![1.0; 1200],
        };
        let mut board = Board {
            canvas: Canvas::from_map(&map, 3),
            height_px: 90,
            m_per_px: 0.05 / 3.0,
        };
        for (x, y) in [(0, 0), (3, 5), (119, 89), (64, 17)] {
            board.pixel(x, y, RED);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.png");
        board.canvas.save_png(&path).unwrap();
        let (width, pixels) = decode(&path);
        let red: Vec<_> = (0..pixels.len() / 3)
            .filter(|i| pixels[i * 3..i * 3 + 3] == RED)
            .map(|i| (i % width, i / width))
            .collect();
        assert_eq!(red, [(0, 0), (3, 5), (64, 17), (119, 89)]);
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
            .map(|i| (f64::from(i), 5.0 + 0.2 * f64::from(i), 5.0, 0.0))
            .collect();
        let xy = |v: &[(f64, f64, f64, f64)]| v.iter().map(|p| (p.0, p.1, p.2)).collect::<Vec<_>>();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let run = PlotRun {
            name: "run",
            errors: &[],
            path: xy(&reference),
        };
        write(&path, &[], Some(&map), &xy(&reference), &[run]).unwrap();
        let (width, pixels) = decode(&path);
        let height = pixels.len() / 3 / width;
        assert!(width >= MIN_WIDTH_PX && height > 2 * CHART_HEIGHT_PX);
        // Top left is map (occupied: black), bottom right is chart background (white).
        assert_eq!(pixels[..3], [0, 0, 0]);
        assert_eq!(pixels[pixels.len() - 3..], [255, 255, 255]);
        // The run is drawn over the reference in its own colour somewhere in the map panel.
        let map_rows = height - (2 * CHART_HEIGHT_PX + LEGEND_HEIGHT_PX);
        assert!(
            pixels[..map_rows * width * 3]
                .chunks(3)
                .any(|p| p == RUN_COLOURS[0])
        );
    }
}
