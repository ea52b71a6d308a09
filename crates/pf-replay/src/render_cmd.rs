//! `pf-replay render`: the filter as a movie. Each frame shows the map, the particle cloud
//! (`/pf/particles`), the scan (`/scan`) drawn from the estimate (`/pf/pose` composed with
//! the laser mount from `/tf` or `/tf_static`), the expected scan (`/pf/expected_scan`), the
//! path so far, the time and the filter's stats (`/pf/stats`).
//!
//! Frames are drawn with the map panel of [`crate::render`] (the one place the map is drawn)
//! into an RGB buffer, then encoded as GIF (the `gif` crate) and/or written as PNG files.
//! The recording is streamed twice: once for the path (poses only, to size the camera and
//! the time window), once for the frames, which keep only the latest message of each topic,
//! so memory does not grow with the recording.
//!
//! The camera by default fits the area the robot visits in the window (`--camera fit`): the
//! picture stays still, so motion on it is the robot's and the cloud's, and the whole path
//! stays in view. `--camera follow` centres each frame on the estimate with a fixed width.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use pf_msgs::custom::FilterStats;
use pf_msgs::foxglove::{FrameTransforms, LaserScan, PointCloud, Pose, PoseInFrame};
use pf_msgs::{MapGrid, MessageReader, RawMessage, frames, topics};
use plotters::prelude::*;

use crate::diff::output::Output;
use crate::render::{self, MapTrack, PALETTE, View};

/// How the camera moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Camera {
    /// One still view around the whole path of the window.
    Fit,
    /// Centred on the estimate, `--follow-width-m` wide.
    Follow,
}

/// Arguments of `pf-replay render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// A replay output (`pf-replay run ... -o RUN.pf.mcap`).
    #[arg(value_name = "RUN.pf.mcap")]
    pub input: PathBuf,
    /// The movie: a `.gif` file, or a directory (existing, or a name ending in `/`) for one PNG
    /// per frame.
    #[arg(short = 'o', long = "output", value_name = "OUT.gif|DIR/")]
    pub output: Option<PathBuf>,
    /// Also write every frame as PNG into this directory.
    #[arg(long, value_name = "DIR")]
    pub png_frames: Option<PathBuf>,
    /// Start of the window, s after the first estimate.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// End of the window, s after the first estimate (default: the last estimate).
    #[arg(long)]
    pub end: Option<f64>,
    /// Playback speed relative to real time (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Frames per second of the movie.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Frame width, px.
    #[arg(long, default_value_t = 800)]
    pub width: u32,
    /// Frame height, px.
    #[arg(long, default_value_t = 600)]
    pub height: u32,
    /// How the camera moves.
    #[arg(long, value_enum, default_value_t = Camera::Fit)]
    pub camera: Camera,
    /// Width of the followed view, m (with `--camera follow`).
    #[arg(long, default_value_t = 15.0)]
    pub follow_width_m: f64,
    /// No progress bar (it only shows on a terminal anyway).
    #[arg(short, long)]
    pub quiet: bool,
}

/// A planar pose in the map, m and rad.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct Planar {
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
}

impl Planar {
    fn of(pose: &Pose) -> Self {
        Self {
            x_m: pose.position.x,
            y_m: pose.position.y,
            yaw_rad: pose.orientation.yaw(),
        }
    }

    /// `self ⊕ local`: `local` (given in this pose's frame) in the outer frame.
    fn compose(&self, local: Planar) -> Self {
        let (s, c) = self.yaw_rad.sin_cos();
        Self {
            x_m: self.x_m + c * local.x_m - s * local.y_m,
            y_m: self.y_m + s * local.x_m + c * local.y_m,
            yaw_rad: self.yaw_rad + local.yaw_rad,
        }
    }
}

/// The map points a scan's beams end at, seen from `origin` (the laser in the map).
fn beam_ends(scan: &LaserScan, origin: Planar) -> Vec<(f64, f64)> {
    let origin = origin.compose(Planar::of(&scan.pose));
    let n = scan.ranges.len();
    let step = if n > 1 {
        (scan.end_angle - scan.start_angle) / (n - 1) as f64
    } else {
        0.0
    };
    scan.ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite() && **r > 0.0)
        .map(|(i, r)| {
            let a = origin.yaw_rad + scan.start_angle + step * i as f64;
            (origin.x_m + r * a.cos(), origin.y_m + r * a.sin())
        })
        .collect()
}

/// `(x, y)` of every point of a cloud with float32 `x` and `y` fields.
fn cloud_points(cloud: &PointCloud) -> anyhow::Result<Vec<(f64, f64)>> {
    let offset = |name: &str| {
        cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.offset as usize)
            .with_context(|| format!("{}: the cloud has no {name} field", topics::PF_PARTICLES))
    };
    let (ox, oy) = (offset("x")?, offset("y")?);
    let stride = cloud.point_stride as usize;
    if stride == 0 || ox + 4 > stride || oy + 4 > stride {
        bail!(
            "{}: point stride {stride} is too small",
            topics::PF_PARTICLES
        );
    }
    let f32_at =
        |row: &[u8], o: usize| f32::from_le_bytes([row[o], row[o + 1], row[o + 2], row[o + 3]]);
    Ok(cloud
        .data
        .chunks_exact(stride)
        .map(|row| (f64::from(f32_at(row, ox)), f64::from(f32_at(row, oy))))
        .collect())
}

/// The first pass: the map, the estimate's path (log time ns, pose) and whether the file is
/// an MCAP replay output at all.
struct Survey {
    map: Option<MapGrid>,
    path: Vec<(u64, Planar)>,
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn survey(input: &Path) -> anyhow::Result<Survey> {
    let mut head = [0u8; 8];
    let n = std::fs::File::open(input)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .with_context(|| format!("reading {}", input.display()))?;
    if &head[..n] != MCAP_MAGIC {
        bail!(
            "{}: this is not an MCAP file; render reads the output of pf-replay run",
            input.display()
        );
    }
    let mut map = None;
    let mut path = Vec::new();
    for message in MessageReader::open(input)? {
        let message = message.with_context(|| format!("reading {}", input.display()))?;
        match message.topic() {
            topics::MAP if map.is_none() => {
                let grid = decode(&message, input)?;
                map = Some(MapGrid::from_grid(&grid).with_context(|| {
                    format!("{}: the {} message", input.display(), topics::MAP)
                })?);
            }
            topics::PF_POSE => {
                let pose: PoseInFrame = decode(&message, input)?;
                path.push((message.log_time_ns, Planar::of(&pose.pose)));
            }
            _ => {}
        }
    }
    if path.is_empty() {
        bail!(
            "{}: no {} messages: this is not a replay output; run pf-replay run first",
            input.display(),
            topics::PF_POSE
        );
    }
    Ok(Survey { map, path })
}

fn decode<M: pf_msgs::Message>(message: &RawMessage, input: &Path) -> anyhow::Result<M> {
    message
        .decode()
        .with_context(|| format!("{}: a {} message", input.display(), message.topic()))
}

/// What the frames show at one moment: the latest message of each topic.
#[derive(Default)]
struct Latest {
    pose: Option<Planar>,
    mount: Option<Planar>,
    scan: Option<LaserScan>,
    expected: Option<LaserScan>,
    particles: Vec<(f64, f64)>,
    stats: Option<FilterStats>,
    path: Vec<(f64, f64, f64)>,
}

impl Latest {
    fn take(&mut self, message: &RawMessage, input: &Path) -> anyhow::Result<()> {
        match message.topic() {
            topics::PF_POSE => {
                let p = Planar::of(&decode::<PoseInFrame>(message, input)?.pose);
                self.path
                    .push((pf_msgs::secs_from_ns(message.log_time_ns), p.x_m, p.y_m));
                self.pose = Some(p);
            }
            topics::PF_PARTICLES => {
                self.particles = cloud_points(&decode(message, input)?).with_context(|| {
                    format!("{}: at {} ns", input.display(), message.log_time_ns)
                })?;
            }
            topics::SCAN => self.scan = Some(decode(message, input)?),
            topics::PF_EXPECTED_SCAN => self.expected = Some(decode(message, input)?),
            topics::PF_STATS => self.stats = Some(decode(message, input)?),
            topics::TF | TF_STATIC => {
                let tfs: FrameTransforms = decode(message, input)?;
                for t in tfs.transforms.iter().filter(|t| {
                    t.parent_frame_id == frames::BASE_LINK && t.child_frame_id == frames::LASER
                }) {
                    self.mount = Some(Planar {
                        x_m: t.translation.x,
                        y_m: t.translation.y,
                        yaw_rad: t.rotation.yaw(),
                    });
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Static transforms (the laser mount, when a writer puts it there).
const TF_STATIC: &str = "/tf_static";

/// Colours of the movie's layers.
const PARTICLE: RGBColor = PALETTE[2];
const SCAN: RGBColor = PALETTE[0];
const EXPECTED: RGBColor = PALETTE[4];
const PATH: RGBColor = PALETTE[1];

/// A cloud that spans fewer pixels than this (either way) gets a ring around it: a converged
/// cloud is a few pixels wide and would vanish under the pose marker.
const RING_BELOW_PX: i32 = 16;
/// The ring's gap around the cloud, px.
const RING_GAP_PX: i32 = 6;

/// Draws the points of `points` inside `view` as dots of `radius_px` in `colour`, labelled
/// `name` in the legend. Points outside the view are left out: plotters would pile them up
/// on the frame's edge.
fn dots<'a, 'b: 'a>(
    chart: &mut render::MapChart<'a, 'b>,
    view: View,
    points: &[(f64, f64)],
    radius_px: i32,
    colour: RGBColor,
    name: &str,
) -> anyhow::Result<()> {
    chart
        .draw_series(
            points
                .iter()
                .filter(|&&p| view.contains(p))
                .map(|&p| Circle::new(p, radius_px, colour.filled())),
        )
        .with_context(|| format!("drawing the {name}"))?
        .label(name)
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
    Ok(())
}

/// Draws the particle cloud over everything else; a cloud smaller than [`RING_BELOW_PX`]
/// is drawn with larger dots and a ring around it, so a converged filter stays visible.
fn draw_particles<'a, 'b: 'a>(
    chart: &mut render::MapChart<'a, 'b>,
    view: View,
    particles: &[(f64, f64)],
) -> anyhow::Result<()> {
    let inside: Vec<(f64, f64)> = particles
        .iter()
        .copied()
        .filter(|&p| view.contains(p))
        .collect();
    let cloud = View::bounding(&inside);
    let small = cloud.map(|c| {
        let (left, top) = chart.backend_coord(&(c.x0_m, c.y1_m));
        let (right, bottom) = chart.backend_coord(&(c.x1_m, c.y0_m));
        (right - left).max(bottom - top)
    });
    let ring_px = small.filter(|&size_px| size_px < RING_BELOW_PX);
    dots(
        chart,
        view,
        &inside,
        if ring_px.is_some() { 2 } else { 1 },
        PARTICLE,
        "particles",
    )?;
    if let (Some(size_px), Some(c)) = (ring_px, cloud) {
        let centre = ((c.x0_m + c.x1_m) / 2.0, (c.y0_m + c.y1_m) / 2.0);
        let ring = Circle::new(centre, size_px / 2 + RING_GAP_PX, PARTICLE.stroke_width(2));
        chart
            .draw_series(std::iter::once(ring))
            .context("drawing the ring around the particles")?;
    }
    Ok(())
}

/// A box of frame pixels: left, top, right, bottom (right and bottom exclusive).
type PxBox = (i32, i32, i32, i32);

/// Space between the plot's edge, the stats box and the legend, px.
const CHROME_GAP_PX: i32 = 4;
/// Space between the stats text and its box, px.
const STATS_PAD_PX: i32 = 5;

/// Where a frame's stats line and legend go, each left out when it does not fit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Chrome {
    /// Which of the stats texts (longest first) and its box.
    stats: Option<(usize, PxBox)>,
    /// The legend's box.
    legend: Option<PxBox>,
}

fn overlaps(a: PxBox, b: PxBox) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Lays out the stats line and the legend inside `plot` so that neither overlaps the other or
/// leaves the plot: the stats box at the top left, in the longest of `stats_px` (text sizes)
/// that fits the plot's width; the legend (`legend_px`) at the top right, or under the stats
/// box when the two would meet. Each may take at most half the plot's height, so a small
/// frame keeps its map visible; what does not fit is left out.
fn layout_chrome(plot: PxBox, stats_px: &[(i32, i32)], legend_px: (i32, i32)) -> Chrome {
    let (left, top, right, bottom) = plot;
    let room_h = (bottom - top) / 2;
    let stats = stats_px.iter().enumerate().find_map(|(k, &(w, h))| {
        let b = (
            left + CHROME_GAP_PX,
            top + CHROME_GAP_PX,
            left + CHROME_GAP_PX + w + 2 * STATS_PAD_PX,
            top + CHROME_GAP_PX + h + 2 * STATS_PAD_PX,
        );
        (b.2 <= right - CHROME_GAP_PX && b.3 - top <= room_h).then_some((k, b))
    });
    let (w, h) = legend_px;
    let at = |y: i32| (right - CHROME_GAP_PX - w, y, right - CHROME_GAP_PX, y + h);
    let mut legend = at(top + CHROME_GAP_PX);
    if let Some((_, s)) = stats {
        if overlaps(legend, s) {
            legend = at(s.3 + CHROME_GAP_PX);
        }
    }
    let fits = legend.0 >= left + CHROME_GAP_PX && legend.3 - top <= room_h;
    Chrome {
        stats,
        legend: fits.then_some(legend),
    }
}

/// The stats line of a frame, longest first (the layout takes the first that fits).
fn stats_texts(stats: Option<&FilterStats>) -> Vec<String> {
    match stats {
        Some(s) => vec![
            format!(
                "ESS {:.0} of {} particles   beam agreement {:.2}",
                s.ess, s.particle_count, s.beam_agreement
            ),
            format!(
                "ESS {:.0}/{}  agree {:.2}",
                s.ess, s.particle_count, s.beam_agreement
            ),
        ],
        None => vec!["no stats yet".to_owned()],
    }
}

/// Draws one frame of `latest` at `t_s` (s after the first estimate) into `rgb`; returns
/// where the stats line and the legend went.
fn draw_frame(
    rgb: &mut [u8],
    (width_px, height_px): (u32, u32),
    map: Option<&MapGrid>,
    view: View,
    t_s: f64,
    latest: &Latest,
) -> anyhow::Result<Chrome> {
    let root = BitMapBackend::with_buffer(rgb, (width_px, height_px)).into_drawing_area();
    root.fill(&WHITE).context("clearing the frame")?;
    let title = format!("t = {t_s:.1} s");
    let mut chart = render::map_chart(&root, map, view, &title)?;
    // The legend's rows, as the series below label themselves.
    let mut labels = Vec::new();
    if let Some(expected) = &latest.expected {
        let ends = beam_ends(expected, Planar::default());
        dots(&mut chart, view, &ends, 2, EXPECTED, "expected scan")?;
        labels.push("expected scan");
    }
    if let (Some(scan), Some(pose)) = (&latest.scan, latest.pose) {
        let laser = pose.compose(latest.mount.unwrap_or_default());
        let ends = beam_ends(scan, laser);
        dots(&mut chart, view, &ends, 1, SCAN, "scan from the estimate")?;
        labels.push("scan from the estimate");
    }
    let pieces: Vec<Vec<(f64, f64)>> = render::segments(&latest.path)
        .into_iter()
        .map(|r| latest.path[r].iter().map(|&(_, x, y)| (x, y)).collect())
        .collect();
    if !pieces.is_empty() {
        labels.push("estimate");
    }
    let track = MapTrack {
        name: "estimate".into(),
        colour: PATH,
        width_px: 2,
        pieces,
        mark_end: true,
    };
    render::draw_tracks(&mut chart, std::slice::from_ref(&track))?;
    if let Some(p) = latest.pose {
        let len_m = 0.05 * view.width_m();
        let tip = (
            p.x_m + len_m * p.yaw_rad.cos(),
            p.y_m + len_m * p.yaw_rad.sin(),
        );
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(p.x_m, p.y_m), tip],
                PATH.stroke_width(3),
            )))
            .context("drawing the heading")?;
    }
    // Last, so the pose marker cannot hide a converged cloud.
    draw_particles(&mut chart, view, &latest.particles)?;
    labels.push("particles");

    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let plot = (xs.start, ys.start, xs.end, ys.end);
    let font = (render::FONT, 15).into_font().color(&BLACK);
    let texts = stats_texts(latest.stats.as_ref());
    let sizes = texts
        .iter()
        .map(|t| {
            let (w, h) = root
                .estimate_text_size(t, &font)
                .context("measuring the stats")?;
            Ok((w as i32, h as i32))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let chrome = layout_chrome(plot, &sizes, render::legend_size(&labels)?);
    if let Some(b) = chrome.legend {
        render::draw_legend_at(&mut chart, (b.0 - plot.0, b.1 - plot.1))?;
    }
    if let Some((k, b)) = chrome.stats {
        root.draw(&Rectangle::new(
            [(b.0, b.1), (b.2, b.3)],
            WHITE.mix(0.85).filled(),
        ))
        .context("drawing the stats")?;
        root.draw(&Text::new(
            texts[k].as_str(),
            (b.0 + STATS_PAD_PX, b.1 + STATS_PAD_PX),
            font.clone(),
        ))
        .context("drawing the stats")?;
    }
    root.present().context("finishing the frame")?;
    Ok(chrome)
}

/// Where frames go.
enum Sink {
    Gif {
        out: Output,
        encoder: gif::Encoder<std::io::BufWriter<std::fs::File>>,
    },
    None,
}

/// Whether `path` names a directory for PNG frames rather than a file.
fn is_dir_name(path: &Path) -> bool {
    path.is_dir() || path.as_os_str().to_string_lossy().ends_with('/')
}

/// Writes one PNG frame (temporary name, then renamed).
fn write_png_frame(dir: &Path, index: u64, size: (u32, u32), rgb: &[u8]) -> anyhow::Result<()> {
    let target = dir.join(format!("frame_{index:05}.png"));
    let out = Output::new(&target, &[])?;
    render::save_png(out.path(), size.0, size.1, rgb)?;
    out.commit()
}

/// Runs `pf-replay render`.
pub fn execute(args: RenderArgs) -> anyhow::Result<ExitCode> {
    let frames = render_movie(&args)?;
    if !args.quiet {
        for target in args.output.iter().chain(args.png_frames.iter()) {
            eprintln!("wrote {frames} frames to {}", target.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Renders the movie `args` ask for; returns the number of frames.
pub fn render_movie(args: &RenderArgs) -> anyhow::Result<u64> {
    let mut png_dirs: Vec<PathBuf> = args.png_frames.iter().cloned().collect();
    let mut gif_path = None;
    match &args.output {
        Some(o) if is_dir_name(o) => png_dirs.push(o.clone()),
        Some(o) if o.extension().is_some_and(|e| e.eq_ignore_ascii_case("gif")) => {
            gif_path = Some(o.clone())
        }
        Some(o) => bail!(
            "{}: the movie is written as GIF (a name ending in .gif) or as PNG frames (a directory, ending in /)",
            o.display()
        ),
        None if png_dirs.is_empty() => {
            bail!("nothing to write: give -o OUT.gif, -o DIR/ or --png-frames DIR")
        }
        None => {}
    }
    if !(args.fps > 0.0 && args.fps <= 100.0) {
        bail!(
            "--fps {}: give a rate above 0 and at most 100 frames per second",
            args.fps
        );
    }
    if !(args.speed > 0.0 && args.speed.is_finite()) {
        bail!("--speed {}: give a positive playback speed", args.speed);
    }
    if !(args.follow_width_m > 0.0 && args.follow_width_m.is_finite()) {
        // 0 drew an empty frame with one axis tick.
        bail!(
            "--follow-width-m {}: give a positive view width in metres",
            args.follow_width_m
        );
    }
    if args.width < 200 || args.height < 150 || args.width > 4000 || args.height > 4000 {
        bail!(
            "frame size {}x{}: give 200..4000 x 150..4000 px",
            args.width,
            args.height
        );
    }
    let input = &args.input;
    let survey = survey(input)?;
    let t0_ns = survey.path[0].0;
    let last_s = pf_msgs::secs_from_ns(survey.path[survey.path.len() - 1].0 - t0_ns);
    let (start_s, end_s) = (args.start.max(0.0), args.end.unwrap_or(last_s).min(last_s));
    if end_s <= start_s || end_s.is_nan() {
        bail!(
            "{}: the window {start_s} s to {end_s} s is empty; the estimates span 0 to {last_s:.1} s",
            input.display()
        );
    }
    let step_s = args.speed / args.fps;
    let frame_count = ((end_s - start_s) / step_s).floor() as u64 + 1;
    let in_window = survey.path.iter().filter(|(t, _)| {
        let s = pf_msgs::secs_from_ns(t - t0_ns);
        (start_s..=end_s).contains(&s)
    });
    let size = (args.width, args.height);
    // At least 10 m on a side, so a short window still shows the corridor around the robot.
    let fit = View::around(in_window.map(|(_, p)| (p.x_m, p.y_m))).at_least(10.0, 10.0);
    let camera = |pose: Option<Planar>| -> View {
        let wanted = match (args.camera, pose) {
            (Camera::Follow, Some(p)) => {
                let h = args.follow_width_m / 2.0;
                View {
                    x0_m: p.x_m - h,
                    x1_m: p.x_m + h,
                    y0_m: p.y_m - h,
                    y1_m: p.y_m + h,
                }
            }
            _ => fit,
        };
        render::map_panel_size(wanted, args.width, args.height).1
    };
    for dir in &png_dirs {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut sink = match &gif_path {
        Some(path) => {
            let out = Output::new(path, std::slice::from_ref(input))?;
            let file = std::fs::File::create(out.path())
                .with_context(|| format!("writing {}", path.display()))?;
            let mut encoder = gif::Encoder::new(
                std::io::BufWriter::new(file),
                args.width as u16,
                args.height as u16,
                &[],
            )
            .with_context(|| format!("writing {}", path.display()))?;
            encoder
                .set_repeat(gif::Repeat::Infinite)
                .with_context(|| format!("writing {}", path.display()))?;
            Sink::Gif { out, encoder }
        }
        None => Sink::None,
    };
    let delay_cs = (100.0 / args.fps).round().max(1.0) as u16;
    let bar = crate::progress::bar(frame_count, "frames", args.quiet);
    let mut rgb = vec![255u8; args.width as usize * args.height as usize * 3];
    let mut latest = Latest::default();
    let mut frame = 0u64;
    let frame_ns = |k: u64| t0_ns + pf_msgs::ns_from_secs(start_s + k as f64 * step_s);
    let emit =
        |latest: &Latest, k: u64, rgb: &mut Vec<u8>, sink: &mut Sink| -> anyhow::Result<()> {
            let t_s = start_s + k as f64 * step_s;
            draw_frame(
                rgb,
                size,
                survey.map.as_ref(),
                camera(latest.pose),
                t_s,
                latest,
            )?;
            if let Sink::Gif { encoder, .. } = sink {
                let mut f = gif::Frame::from_rgb_speed(size.0 as u16, size.1 as u16, rgb, 10);
                f.delay = delay_cs;
                encoder.write_frame(&f).context("encoding a GIF frame")?;
            }
            for dir in &png_dirs {
                write_png_frame(dir, k, size, rgb)?;
            }
            bar.inc(1);
            Ok(())
        };
    for message in MessageReader::open(input)? {
        let message = message.with_context(|| format!("reading {}", input.display()))?;
        while frame < frame_count && message.log_time_ns > frame_ns(frame) {
            emit(&latest, frame, &mut rgb, &mut sink)?;
            frame += 1;
        }
        if frame >= frame_count {
            break;
        }
        latest.take(&message, input)?;
    }
    while frame < frame_count {
        emit(&latest, frame, &mut rgb, &mut sink)?;
        frame += 1;
    }
    bar.finish_and_clear();
    if let Sink::Gif { out, encoder } = sink {
        let mut writer = encoder.into_inner().context("finishing the GIF")?;
        std::io::Write::flush(&mut writer).context("finishing the GIF")?;
        drop(writer);
        out.commit()?;
    }
    Ok(frame_count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_beam_ends_where_the_mounted_laser_points() {
        // Robot at (1, 2) facing +y, laser 0.5 m ahead of it: a 2 m beam straight ahead ends
        // at (1, 4.5); a beam at +90 degrees (to the robot's left, -x) ends at (-1, 2.5).
        let robot = Planar {
            x_m: 1.0,
            y_m: 2.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let laser = robot.compose(Planar {
            x_m: 0.5,
            y_m: 0.0,
            yaw_rad: 0.0,
        });
        let scan = LaserScan {
            timestamp: Default::default(),
            frame_id: frames::LASER.into(),
            pose: Pose::planar(0.0, 0.0, 0.0),
            start_angle: 0.0,
            end_angle: std::f64::consts::FRAC_PI_2,
            ranges: vec![2.0, 2.0],
            intensities: vec![],
        };
        let ends = beam_ends(&scan, laser);
        assert_eq!(ends.len(), 2);
        assert!(
            (ends[0].0 - 1.0).abs() < 1e-12 && (ends[0].1 - 4.5).abs() < 1e-12,
            "{ends:?}"
        );
        assert!(
            (ends[1].0 + 1.0).abs() < 1e-12 && (ends[1].1 - 2.5).abs() < 1e-12,
            "{ends:?}"
        );
    }

    /// A 10 m free map, five poses 0.5 s apart moving along y = 5 m, each with a converged
    /// cloud (2 cm) and a scan of one beam pointing 100 m behind the robot, far outside the
    /// view.
    fn tiny_run(path: &Path) -> (MapGrid, Vec<(f64, f64)>) {
        use pf_msgs::{McapWriter, WriterOptions};
        let map = MapGrid {
            width: 100,
            height: 100,
            resolution_m: 0.1,
            free_probability: vec![1.0; 100 * 100],
        };
        let mut out = McapWriter::create(path, &WriterOptions::default()).unwrap();
        out.write(topics::MAP, 0, &map.to_grid(0).unwrap()).unwrap();
        let mut poses = Vec::new();
        for k in 0..5u32 {
            let t_ns = u64::from(k) * 500_000_000;
            let (x_m, y_m) = (3.0 + 0.5 * f64::from(k), 5.0);
            poses.push((x_m, y_m));
            let pose = PoseInFrame::planar(t_ns, frames::MAP, x_m, y_m, 0.0);
            out.write(topics::PF_POSE, t_ns, &pose).unwrap();
            let xs: Vec<f64> = (0..50)
                .map(|i| 100.0 * x_m + f64::from(i % 5) * 0.5)
                .collect();
            let ys: Vec<f64> = (0..50)
                .map(|i| 100.0 * y_m + f64::from(i / 10) * 0.5)
                .collect();
            let particles = crate::run::snapshot::Particles {
                x_cm: &xs,
                y_cm: &ys,
                theta_rad: &[0.0; 50],
                weight: &[0.02; 50],
            };
            let cloud = crate::run::snapshot::cloud(t_ns, particles, 0).unwrap();
            out.write(topics::PF_PARTICLES, t_ns, &cloud).unwrap();
            let scan = LaserScan {
                timestamp: pf_msgs::foxglove::Timestamp::from_ns(t_ns),
                frame_id: frames::LASER.into(),
                pose: Pose::planar(0.0, 0.0, 0.0),
                start_angle: std::f64::consts::PI,
                end_angle: std::f64::consts::PI,
                ranges: vec![100.0],
                intensities: vec![],
            };
            out.write(topics::SCAN, t_ns, &scan).unwrap();
        }
        out.finish().unwrap();
        (map, poses)
    }

    /// The GIF's palette is quantised (NeuQuant), so colours come back close, not equal.
    fn near(pixel: &[u8], colour: RGBColor) -> bool {
        let d = |a: u8, b: u8| i32::from(a).abs_diff(i32::from(b));
        d(pixel[0], colour.0) + d(pixel[1], colour.1) + d(pixel[2], colour.2) < 60
    }

    /// The colours within `radius` of `at` in an RGBA frame.
    fn colours_near(rgba: &[u8], width: i32, at: (i32, i32), radius: i32) -> Vec<[u8; 3]> {
        let height = rgba.len() as i32 / 4 / width;
        let mut found: Vec<[u8; 3]> = (at.1 - radius..=at.1 + radius)
            .filter(|y| (0..height).contains(y))
            .flat_map(|y| (at.0 - radius..=at.0 + radius).map(move |x| (x, y)))
            .filter(|(x, _)| (0..width).contains(x))
            .map(|(x, y)| {
                let i = 4 * (y * width + x) as usize;
                [rgba[i], rgba[i + 1], rgba[i + 2]]
            })
            .collect();
        found.sort_unstable();
        found.dedup();
        found
    }

    fn colour_near(rgba: &[u8], width: i32, at: (i32, i32), radius: i32, colour: RGBColor) -> bool {
        colours_near(rgba, width, at, radius)
            .iter()
            .any(|p| near(p, colour))
    }

    #[test]
    fn a_small_gif_has_its_frames_shows_the_converged_cloud_and_no_beam_on_the_edge() {
        let dir = tempfile::tempdir().unwrap();
        let (run, gif_path) = (dir.path().join("run.pf.mcap"), dir.path().join("run.gif"));
        let (map, poses) = tiny_run(&run);
        let (width, height) = (480u32, 360u32);
        let args = RenderArgs {
            input: run,
            output: Some(gif_path.clone()),
            png_frames: std::env::var_os("PF_DEBUG_FRAMES").map(PathBuf::from),
            start: 0.0,
            end: None,
            speed: 1.0,
            fps: 2.0,
            width,
            height,
            camera: Camera::Fit,
            follow_width_m: 15.0,
            quiet: true,
        };
        assert_eq!(
            render_movie(&args).unwrap(),
            5,
            "2 s at 2 fps, both ends included"
        );

        // Where the last pose and the view's left edge land in a frame, by the same layout.
        let fit = View::around(poses.iter().copied()).at_least(10.0, 10.0);
        let view = render::map_panel_size(fit, width, height).1;
        let mut scratch = vec![0u8; (width * height * 3) as usize];
        let root = BitMapBackend::with_buffer(&mut scratch, (width, height)).into_drawing_area();
        let chart = render::map_chart(&root, Some(&map), view, "t").unwrap();
        let (x, y) = poses[4];
        let cloud_px = chart.backend_coord(&(x + 0.01, y + 0.01));
        let edge_px = chart.backend_coord(&(view.x0_m, y));
        drop(chart);
        drop(root);

        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options
            .read_info(std::fs::File::open(&gif_path).unwrap())
            .unwrap();
        assert_eq!(
            (decoder.width(), decoder.height()),
            (width as u16, height as u16)
        );
        let mut frames = 0;
        let mut last = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!((frame.width, frame.height), (width as u16, height as u16));
            last = frame.buffer.to_vec();
            frames += 1;
        }
        assert_eq!(frames, 5);
        assert!(
            colour_near(&last, width as i32, cloud_px, 3, PARTICLE),
            "no particle colour at the converged cloud ({cloud_px:?}): {:?}",
            colours_near(&last, width as i32, cloud_px, 3)
        );
        assert!(
            !colour_near(&last, width as i32, edge_px, 4, SCAN),
            "a beam outside the view is drawn on the frame's edge ({edge_px:?})"
        );
    }

    fn inside(b: PxBox, plot: PxBox) -> bool {
        b.0 >= plot.0 && b.1 >= plot.1 && b.2 <= plot.2 && b.3 <= plot.3
    }

    #[test]
    fn the_stats_and_the_legend_never_overlap_or_leave_the_plot() {
        let legend = (190, 100);
        let stats = [(380, 18), (180, 18)];
        for w in (40..=900).step_by(20) {
            for h in (30..=700).step_by(20) {
                let plot = (60, 30, 60 + w, 30 + h);
                let chrome = layout_chrome(plot, &stats, legend);
                let boxes: Vec<PxBox> = chrome
                    .stats
                    .map(|(_, b)| b)
                    .into_iter()
                    .chain(chrome.legend)
                    .collect();
                for &b in &boxes {
                    assert!(inside(b, plot), "{w}x{h}: {b:?} leaves the plot {plot:?}");
                    assert!(
                        b.3 - b.1 <= h / 2,
                        "{w}x{h}: {b:?} takes over half the plot"
                    );
                }
                if let [a, b] = boxes[..] {
                    assert!(!overlaps(a, b), "{w}x{h}: {a:?} overlaps {b:?}");
                }
            }
        }
        // The 800 x 600 default frame's plot: both, side by side in the top row.
        let chrome = layout_chrome((60, 30, 790, 555), &stats, legend);
        let (k, s) = chrome.stats.expect("stats");
        let l = chrome.legend.expect("legend");
        assert_eq!((k, s.1, l.1), (0, 34, 34));
        // Narrower: the short stats text, the legend under it.
        let chrome = layout_chrome((60, 30, 400, 330), &stats, legend);
        let ((k, s), l) = (chrome.stats.expect("stats"), chrome.legend.expect("legend"));
        assert_eq!((k, l.1), (1, s.3 + CHROME_GAP_PX));
        // Too small for a legend.
        assert_eq!(
            layout_chrome((60, 30, 200, 110), &stats, legend).legend,
            None
        );
    }

    /// Regression: at 200 x 150 and 320 x 240 the legend covered the stats line and ran out
    /// of the frame (the stats box had a fixed 400 px place).
    #[test]
    fn small_frames_keep_their_legend_and_stats_apart() {
        let stats: FilterStats = serde_json::from_value(serde_json::json!({
            "timestamp": {"sec": 30, "nsec": 0}, "update_index": 300, "particle_count": 2000,
            "ess": 155.0, "ess_fraction": 0.08, "max_weight": 0.01,
            "mean_log_likelihood": -150.0, "beam_agreement": 0.9, "resampled": true,
            "skipped": false, "hypotheses": 1, "sensor_model": "beam", "w_slow": 0.0,
            "w_fast": 0.0, "injected": 0, "position_std_m": 0.04, "heading_std_rad": 0.01
        }))
        .unwrap();
        let pose = Planar {
            x_m: 5.0,
            y_m: 5.0,
            yaw_rad: 0.0,
        };
        let latest = Latest {
            pose: Some(pose),
            particles: vec![(5.0, 5.0), (5.02, 5.01)],
            stats: Some(stats),
            path: vec![(0.0, 3.0, 5.0), (1.0, 5.0, 5.0)],
            ..Latest::default()
        };
        let view = View::around([(3.0, 5.0), (5.0, 5.0)]).at_least(10.0, 10.0);
        let mut legends = 0;
        for (w, h) in [(200u32, 150u32), (320, 240), (480, 360), (800, 600)] {
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            let view = render::map_panel_size(view, w, h).1;
            let chrome = draw_frame(&mut rgb, (w, h), None, view, 30.0, &latest).unwrap();
            let frame = (0, 0, w as i32, h as i32);
            if let Some((_, s)) = chrome.stats {
                assert!(inside(s, frame), "{w}x{h}: stats {s:?}");
            }
            if let Some(l) = chrome.legend {
                legends += 1;
                assert!(inside(l, frame), "{w}x{h}: legend {l:?}");
                if let Some((_, s)) = chrome.stats {
                    assert!(!overlaps(s, l), "{w}x{h}: stats {s:?} and legend {l:?}");
                }
            }
        }
        assert!(legends >= 2, "the larger frames have a legend");
    }

    #[test]
    fn a_text_file_is_not_an_mcap_file() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("robotdata1.log");
        std::fs::write(&log, "O 0 0 0 0\n").unwrap();
        let e = survey(&log).err().unwrap().to_string();
        assert!(
            e.contains("not an MCAP file") && e.contains("robotdata1.log"),
            "{e}"
        );
    }

    #[test]
    fn a_view_without_width_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run.pf.mcap");
        tiny_run(&run);
        let args = RenderArgs {
            input: run,
            output: Some(dir.path().join("run.gif")),
            png_frames: None,
            start: 0.0,
            end: None,
            speed: 1.0,
            fps: 2.0,
            width: 480,
            height: 360,
            camera: Camera::Follow,
            follow_width_m: 0.0,
            quiet: true,
        };
        let e = render_movie(&args).unwrap_err().to_string();
        assert!(e.contains("--follow-width-m 0"), "{e}");
        assert!(!dir.path().join("run.gif").exists());
    }
}
