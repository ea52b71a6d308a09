//! Pictures for looking at runs without a viewer, drawn with `plotters` into an RGB buffer
//! and written as PNG: a map panel (the occupancy grid with trajectories over it, axes in
//! metres) and the plain PNG encoding. `diff --plot` and the replay
//! tests use them.
//!
//! Text uses DejaVu Sans, embedded in the binary (the `dejavu` crate), so no system font is
//! needed. A map cell's colour is its free probability as a grey level (free white, occupied
//! black); unknown cells and the space beyond the map are light blue-grey.

use std::ops::Range;
use std::path::Path;
use std::sync::Once;

use anyhow::{Context, bail};
use pf_msgs::MapGrid;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::{ReverseCoordTranslate, Shift};
use plotters::prelude::*;

/// Colour of the reference trajectory.
pub const GREEN: RGBColor = RGBColor(20, 160, 60);
/// Colours for runs, in order.
pub const PALETTE: [RGBColor; 5] = [
    RGBColor(220, 30, 30),
    RGBColor(30, 80, 220),
    RGBColor(240, 140, 0),
    RGBColor(140, 50, 180),
    RGBColor(0, 150, 160),
];
/// Unknown map cells and the space beyond the map.
pub const UNKNOWN: RGBColor = RGBColor(200, 205, 215);
/// The font family every text uses (registered by [`register_font`]).
pub const FONT: &str = "sans-serif";

/// Makes the embedded DejaVu Sans the [`FONT`] (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate; a failure here
        // would only mean text is missing from the pictures.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// A box of map coordinates, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Left edge, m.
    pub x0_m: f64,
    /// Right edge, m.
    pub x1_m: f64,
    /// Bottom edge, m.
    pub y0_m: f64,
    /// Top edge, m.
    pub y1_m: f64,
}

impl View {
    /// The smallest box around `points`, grown by 5 % of its larger side (at least 1 m) on
    /// every side; a unit box at the origin when there are no points.
    pub fn around(points: impl IntoIterator<Item = (f64, f64)>) -> Self {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (x, y) in points {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (0.0, 0.0, 1.0, 1.0);
        }
        let margin = (0.05 * (x1 - x0).max(y1 - y0)).max(1.0);
        Self {
            x0_m: x0 - margin,
            x1_m: x1 + margin,
            y0_m: y0 - margin,
            y1_m: y1 + margin,
        }
    }

    /// The smallest box holding `points` (no margin), if there are any.
    pub fn bounding(points: &[(f64, f64)]) -> Option<Self> {
        let (&(x, y), rest) = points.split_first()?;
        let start = Self {
            x0_m: x,
            x1_m: x,
            y0_m: y,
            y1_m: y,
        };
        Some(rest.iter().fold(start, |b, &(x, y)| Self {
            x0_m: b.x0_m.min(x),
            x1_m: b.x1_m.max(x),
            y0_m: b.y0_m.min(y),
            y1_m: b.y1_m.max(y),
        }))
    }

    /// Whether `(x, y)` lies in the box (edges included).
    pub fn contains(&self, (x_m, y_m): (f64, f64)) -> bool {
        (self.x0_m..=self.x1_m).contains(&x_m) && (self.y0_m..=self.y1_m).contains(&y_m)
    }

    /// Width, m.
    pub fn width_m(&self) -> f64 {
        self.x1_m - self.x0_m
    }

    /// Height, m.
    pub fn height_m(&self) -> f64 {
        self.y1_m - self.y0_m
    }

    /// The box widened (about its centre) to `width_m` x `height_m` where it is smaller.
    pub fn at_least(&self, width_m: f64, height_m: f64) -> Self {
        let grow = |lo: f64, hi: f64, want: f64| {
            let extra = (want - (hi - lo)).max(0.0) / 2.0;
            (lo - extra, hi + extra)
        };
        let (x0_m, x1_m) = grow(self.x0_m, self.x1_m, width_m);
        let (y0_m, y1_m) = grow(self.y0_m, self.y1_m, height_m);
        Self {
            x0_m,
            x1_m,
            y0_m,
            y1_m,
        }
    }
}

/// One trajectory drawn over the map.
#[derive(Clone, Debug)]
pub struct MapTrack {
    /// The legend's text.
    pub name: String,
    /// Line colour.
    pub colour: RGBColor,
    /// Line width, px.
    pub width_px: u32,
    /// The points, metres, in pieces: no line joins two pieces (see [`segments`]).
    pub pieces: Vec<Vec<(f64, f64)>>,
    /// Mark the last point with a dot.
    pub mark_end: bool,
}

/// Index ranges of a trajectory `(time s, x m, y m)` (ascending times) between breaks, so
/// that neither a pause nor a jump is drawn as a line. A break is a time step more than ten
/// times the median step (and over 0.5 s), or a step of more than 1 m at more than 5 m/s
/// (the robots here drive under 1 m/s; a kidnapped robot or a re-localising filter jumps).
pub fn segments(points: &[(f64, f64, f64)]) -> Vec<Range<usize>> {
    let mut steps: Vec<f64> = points.windows(2).map(|w| w[1].0 - w[0].0).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
    let gap_s = (10.0 * median).max(0.5);
    let breaks = |a: &(f64, f64, f64), b: &(f64, f64, f64)| {
        let dt_s = b.0 - a.0;
        let d_m = (b.1 - a.1).hypot(b.2 - a.2);
        dt_s > gap_s || (d_m > 1.0 && d_m > 5.0 * dt_s)
    };
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..points.len() {
        if breaks(&points[i - 1], &points[i]) {
            out.push(start..i);
            start = i;
        }
    }
    if start < points.len() {
        out.push(start..points.len());
    }
    out
}

/// The colour of map coordinates `(x_m, y_m)`: white without a map.
fn map_colour(map: Option<&MapGrid>, x_m: f64, y_m: f64) -> RGBColor {
    let Some(map) = map else {
        return WHITE;
    };
    let (ix, iy) = (x_m / map.resolution_m, y_m / map.resolution_m);
    if ix < 0.0 || iy < 0.0 || ix >= map.width as f64 || iy >= map.height as f64 {
        return UNKNOWN;
    }
    let free = map.free_probability[iy as usize * map.width + ix as usize];
    if free < 0.0 {
        UNKNOWN
    } else {
        let g = (free.clamp(0.0, 1.0) * 255.0) as u8;
        RGBColor(g, g, g)
    }
}

/// Left and bottom label areas of the map panel, and the space for its caption, px.
const MAP_LEFT_PX: u32 = 60;
const MAP_BOTTOM_PX: u32 = 45;
const MAP_CAPTION_PX: u32 = 40;
const MAP_RIGHT_PX: u32 = 20;

/// The panel height that shows `view` at `width_px` with equal scales on both axes, and the
/// view widened to fill the panel when the height is capped at `max_height_px`.
pub fn map_panel_size(view: View, width_px: u32, max_height_px: u32) -> (u32, View) {
    let plot_w = f64::from(width_px.saturating_sub(MAP_LEFT_PX + MAP_RIGHT_PX).max(1));
    let chrome = MAP_BOTTOM_PX + MAP_CAPTION_PX;
    let max_plot_h = f64::from(max_height_px.saturating_sub(chrome).max(1));
    let mut m_per_px = view.width_m() / plot_w;
    if view.height_m() / m_per_px > max_plot_h {
        m_per_px = view.height_m() / max_plot_h;
    }
    let view = view.at_least(plot_w * m_per_px, 0.0);
    let plot_h = (view.height_m() / m_per_px).round();
    let view = view.at_least(0.0, plot_h * m_per_px);
    (plot_h as u32 + chrome, view)
}

/// A chart of map coordinates (metres) on a bitmap.
pub type MapChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws `map` (or white) in `view` on `area`, the tracks over it, axes in metres and a
/// legend.
pub fn draw_map_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    map: Option<&MapGrid>,
    view: View,
    title: &str,
    tracks: &[MapTrack],
) -> anyhow::Result<()> {
    let mut chart = map_chart(area, map, view, title)?;
    draw_tracks(&mut chart, tracks)?;
    draw_legend(&mut chart).context("drawing the map legend")
}

/// Lays out the map panel on `area` (caption, axes in metres) and fills its plot with `map`
/// (or white) in `view`: the one place the map is drawn. Series drawn on the returned chart
/// lie over the map.
pub fn map_chart<'a, 'b: 'a>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    map: Option<&MapGrid>,
    view: View,
    title: &str,
) -> anyhow::Result<MapChart<'a, 'b>> {
    register_font();
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin_right(MAP_RIGHT_PX)
        .x_label_area_size(MAP_BOTTOM_PX)
        .y_label_area_size(MAP_LEFT_PX)
        .build_cartesian_2d(view.x0_m..view.x1_m, view.y0_m..view.y1_m)
        .context("laying out the map panel")?;
    // At most 10 ticks (plotters' default), fewer on a small plot, so the labels never run
    // into each other.
    let (plot_w, plot_h) = chart.plotting_area().dim_in_pixel();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels((plot_w / 70).clamp(2, 10) as usize)
        .y_labels((plot_h / 30).clamp(2, 10) as usize)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 14))
        .draw()
        .context("drawing the map axes")?;
    let plot = chart.plotting_area();
    let (xs, ys) = plot.get_pixel_range();
    let base = area.get_base_pixel();
    for py in ys.clone() {
        for px in xs.clone() {
            if let Some((x_m, y_m)) = plot.as_coord_spec().reverse_translate((px, py)) {
                area.draw_pixel((px - base.0, py - base.1), &map_colour(map, x_m, y_m))
                    .context("drawing the map")?;
            }
        }
    }
    Ok(chart)
}

/// Draws `tracks` on a map chart, each labelled for the legend.
pub fn draw_tracks<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    tracks: &[MapTrack],
) -> anyhow::Result<()> {
    for track in tracks {
        let style = track.colour.stroke_width(track.width_px);
        for (k, piece) in track.pieces.iter().enumerate() {
            let series = chart
                .draw_series(LineSeries::new(piece.iter().copied(), style))
                .context("drawing a trajectory")?;
            if k == 0 {
                series
                    .label(track.name.as_str())
                    .legend(line_legend(track.colour));
            }
        }
        if let (true, Some(&end)) = (track.mark_end, track.pieces.last().and_then(|p| p.last())) {
            chart
                .draw_series(std::iter::once(Circle::new(end, 4, track.colour.filled())))
                .context("drawing a trajectory's end")?;
        }
    }
    Ok(())
}

/// The legend mark of a line series: a short thick line in `colour`.
pub fn line_legend(colour: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
}

/// Draws the labelled series' legend in the chart's upper right corner.
pub fn draw_legend<'a, 'b: 'a, CT>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
) -> anyhow::Result<()>
where
    CT: plotters::coord::CoordTranslate,
{
    styled_legend(chart, SeriesLabelPosition::UpperRight)
}

/// The legend's font size, px.
const LEGEND_FONT_PX: u32 = 14;
/// The space inside the legend's border around its rows, px (plotters' `margin`).
const LEGEND_MARGIN_PX: u32 = 10;
/// The width of a legend row's key (the dot or line before its label), px.
const LEGEND_KEY_PX: u32 = 30;

/// The size (width, height) in pixels of the legend [`draw_legend_at`] draws for `labels`,
/// measured the way plotters lays it out.
pub fn legend_size(labels: &[&str]) -> anyhow::Result<(i32, i32)> {
    register_font();
    let style: TextStyle = (FONT, LEGEND_FONT_PX).into_font().into();
    let mut text = plotters::element::MultiLineText::<(i32, i32), &str>::new((0, 0), &style);
    for label in labels {
        text.push_line(*label);
    }
    let (w, h) = text
        .estimate_dimension()
        .map_err(|e| anyhow::anyhow!("measuring the legend: {e:?}"))?;
    let margin = LEGEND_MARGIN_PX as i32;
    Ok((w + LEGEND_KEY_PX as i32 + 2 * margin, h + 2 * margin))
}

/// [`draw_legend`] with the legend's top-left corner at `at`, pixels from the plot's
/// top-left corner (placed by the caller, e.g. clear of other text).
pub fn draw_legend_at<'a, 'b: 'a, CT>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    at: (i32, i32),
) -> anyhow::Result<()>
where
    CT: plotters::coord::CoordTranslate,
{
    styled_legend(chart, SeriesLabelPosition::Coordinate(at.0, at.1))
}

fn styled_legend<'a, 'b: 'a, CT>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()>
where
    CT: plotters::coord::CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .margin(LEGEND_MARGIN_PX)
        .legend_area_size(LEGEND_KEY_PX)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, LEGEND_FONT_PX))
        .draw()?;
    Ok(())
}

/// Rejects an output name that does not end in `.png` (any case): the pictures are PNG only.
pub fn check_png_name(path: &Path) -> anyhow::Result<()> {
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        bail!(
            "{}: pictures are written as PNG only; give a file name ending in .png",
            path.display()
        );
    }
    Ok(())
}

/// Writes an RGB buffer (`width_px * height_px * 3` bytes, rows top to bottom) as PNG.
pub fn save_png(path: &Path, width_px: u32, height_px: u32, rgb: &[u8]) -> anyhow::Result<()> {
    let context = || format!("writing {}", path.display());
    let file = std::fs::File::create(path).with_context(context)?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width_px, height_px);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().with_context(context)?;
    writer.write_image_data(rgb).with_context(context)?;
    writer.finish().with_context(context)?;
    Ok(())
}

/// Draws `map` in `view` (at most `width_px` wide, scales equal) with `tracks` over it and
/// writes the PNG to `path`.
pub fn map_png(
    path: &Path,
    map: &MapGrid,
    view: View,
    title: &str,
    tracks: &[MapTrack],
    width_px: u32,
) -> anyhow::Result<()> {
    check_png_name(path)?;
    let (height_px, view) = map_panel_size(view, width_px, 2 * width_px);
    let mut rgb = vec![255u8; width_px as usize * height_px as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width_px, height_px)).into_drawing_area();
        root.fill(&WHITE).context("clearing the picture")?;
        draw_map_panel(&root, Some(map), view, title, tracks)?;
        root.present().context("finishing the picture")?;
    }
    save_png(path, width_px, height_px, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jump_or_a_pause_breaks_the_line() {
        // 0.1 s steps along x at 0.5 m/s, a 10 m jump at i = 5, a 3 s pause at i = 8.
        let mut pts: Vec<(f64, f64, f64)> = (0..5)
            .map(|i| (0.1 * i as f64, 0.05 * i as f64, 0.0))
            .collect();
        pts.extend((5..8).map(|i| (0.1 * i as f64, 10.0 + 0.05 * i as f64, 0.0)));
        pts.extend((8..12).map(|i| (3.0 + 0.1 * i as f64, 10.0 + 0.05 * i as f64, 0.0)));
        assert_eq!(segments(&pts), [0..5, 5..8, 8..12]);
        assert_eq!(segments(&pts[..5]).len(), 1);
        assert!(segments(&[]).is_empty());
    }

    #[test]
    fn only_png_names_are_accepted() {
        assert!(check_png_name(Path::new("a/b.png")).is_ok());
        assert!(check_png_name(Path::new("B.PNG")).is_ok());
        let e = check_png_name(Path::new("x.jpg")).unwrap_err().to_string();
        assert!(e.contains("x.jpg") && e.contains(".png"), "{e}");
        assert!(check_png_name(Path::new("noext")).is_err());
    }

    #[test]
    fn a_map_picture_shows_the_map_and_the_track() {
        // 10 m x 5 m, free except an occupied column at x = 5 m.
        let (w, h) = (100, 50);
        let free = (0..w * h)
            .map(|i| if i % w == 50 { 0.0 } else { 1.0 })
            .collect();
        let map = MapGrid {
            width: w,
            height: h,
            resolution_m: 0.1,
            free_probability: free,
        };
        let track = MapTrack {
            name: "run".into(),
            colour: PALETTE[0],
            width_px: 2,
            pieces: vec![vec![(1.0, 2.5), (9.0, 2.5)]],
            mark_end: true,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.png");
        let view = View {
            x0_m: 0.0,
            x1_m: 10.0,
            y0_m: 0.0,
            y1_m: 5.0,
        };
        map_png(&path, &map, view, "test", &[track], 400).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!(info.width, 400);
        let count = |rgb: [u8; 3]| pixels.chunks(3).filter(|p| *p == rgb).count();
        let red = PALETTE[0];
        assert!(count([red.0, red.1, red.2]) > 300, "the track is drawn");
        assert!(count([0, 0, 0]) > 100, "the wall and the axes are drawn");
        assert!(count([255, 255, 255]) > 10_000, "free space is white");
    }
}
