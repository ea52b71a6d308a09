//! ROS map_server maps: a YAML file naming an image, read the way map_server's
//! `image_loader` reads it, and written the way `map_saver` writes one.
//!
//! Reading (ROS 1 map_server; nav2's map_io agrees for gray images):
//! - `image` (relative to the YAML's folder), `resolution` (m per pixel), `origin`
//!   `[x, y, yaw]` (the pose of the lower-left pixel's corner), `negate` (0/1),
//!   `occupied_thresh`, `free_thresh` are required, `mode` (`trinary` default, `scale`,
//!   `raw`) is optional; other keys are ignored, as map_server ignores them.
//! - The image's top row is the map's highest y: image row `j` is map row `height - 1 - j`.
//! - A pixel's value is the mean of its colour channels (alpha too in `trinary` mode, as
//!   map_server does), inverted (`255 - v`) when `negate`. `raw`: that value is the
//!   occupancy in percent (above 100: unknown, as nav2 reads it). Otherwise
//!   `occ = (255 - v) / 255`: `occ > occupied_thresh` is occupied (100), `occ < free_thresh`
//!   free (0), else unknown (-1) in `trinary` mode, and in `scale` mode unknown only where
//!   the pixel is not opaque, else `1 + 98 * (occ - free) / (occupied - free)` (truncated).
//! - `origin` yaw: map_server only passes it on in the map's origin pose, and most of ROS
//!   (AMCL included) ignores it; the map is drawn rotated about the origin by RViz. Our
//!   grids are axis-aligned, so a yaw that is a multiple of 90 degrees (within 1e-6 rad) is
//!   applied exactly, by re-laying the cells (the map then covers what RViz shows); any
//!   other yaw is refused, naming the key, rather than silently ignored.
//!
//! nav2 differs for colour images (it takes luminance, not the channel mean) and in `raw`
//! mode with `negate` (nav2 does not invert); neither occurs in maps `map_saver` writes.

use crate::error::{Error, Result};
use crate::image::Image;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// How pixel values become occupancy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapMode {
    /// Free, occupied or unknown by the thresholds (map_server's default, what AMCL expects).
    Trinary,
    /// Grays between the thresholds keep a scaled occupancy.
    Scale,
    /// The value is the occupancy percent itself.
    Raw,
}

impl MapMode {
    /// The names the YAML's `mode` key (and the command line) use.
    pub const NAMES: [&'static str; 3] = ["trinary", "scale", "raw"];

    /// The name of this mode, as the YAML's `mode` key spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Trinary => "trinary",
            Self::Scale => "scale",
            Self::Raw => "raw",
        }
    }
}

impl std::str::FromStr for MapMode {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "trinary" => Ok(Self::Trinary),
            "scale" => Ok(Self::Scale),
            "raw" => Ok(Self::Raw),
            other => Err(format!("expected trinary, scale or raw, found {other:?}")),
        }
    }
}

/// The YAML file's content, as map_server reads it.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMapYaml {
    /// `image`, joined to the YAML file's folder.
    pub image: PathBuf,
    /// `resolution`, m per pixel.
    pub resolution_m: f64,
    /// `origin[0]`, m.
    pub origin_x_m: f64,
    /// `origin[1]`, m.
    pub origin_y_m: f64,
    /// `origin[2]`, rad.
    pub origin_yaw_rad: f64,
    /// `negate`.
    pub negate: bool,
    /// `occupied_thresh`.
    pub occupied_thresh: f64,
    /// `free_thresh`.
    pub free_thresh: f64,
    /// `mode` (default trinary).
    pub mode: MapMode,
}

#[derive(Deserialize)]
struct Raw {
    image: String,
    resolution: f64,
    origin: Vec<f64>,
    negate: IntOrBool,
    occupied_thresh: f64,
    free_thresh: f64,
    #[serde(default)]
    mode: Option<String>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum IntOrBool {
    Int(i64),
    Bool(bool),
}

impl RosMapYaml {
    /// Parses the YAML text of the map file at `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let bad = |key: &'static str, what: String| Error::key(path, key, what);
        let raw: Raw = serde_norway::from_str(text).map_err(|e| Error::Yaml {
            path: path.to_owned(),
            what: e.to_string(),
        })?;
        if !(raw.resolution.is_finite() && raw.resolution > 0.0) {
            return Err(bad(
                "resolution",
                format!(
                    "expected a positive number of metres per pixel, found {}",
                    raw.resolution
                ),
            ));
        }
        let [x, y, yaw] = raw.origin[..] else {
            return Err(bad(
                "origin",
                format!("expected [x, y, yaw], found {} values", raw.origin.len()),
            ));
        };
        if ![x, y, yaw].iter().all(|v| v.is_finite()) {
            return Err(bad("origin", "expected finite numbers".into()));
        }
        let negate = match raw.negate {
            IntOrBool::Int(0) | IntOrBool::Bool(false) => false,
            IntOrBool::Int(1) | IntOrBool::Bool(true) => true,
            IntOrBool::Int(n) => return Err(bad("negate", format!("expected 0 or 1, found {n}"))),
        };
        for (key, v) in [
            ("occupied_thresh", raw.occupied_thresh),
            ("free_thresh", raw.free_thresh),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(key, format!("expected a value in [0, 1], found {v}")));
            }
        }
        if raw.free_thresh > raw.occupied_thresh {
            return Err(bad(
                "free_thresh",
                format!(
                    "{} is above `occupied_thresh` {}",
                    raw.free_thresh, raw.occupied_thresh
                ),
            ));
        }
        let mode = match &raw.mode {
            None => MapMode::Trinary,
            Some(m) => m.parse().map_err(|e| bad("mode", e))?,
        };
        let dir = path.parent().unwrap_or(Path::new(""));
        Ok(Self {
            image: dir.join(raw.image),
            resolution_m: raw.resolution,
            origin_x_m: x,
            origin_y_m: y,
            origin_yaw_rad: yaw,
            negate,
            occupied_thresh: raw.occupied_thresh,
            free_thresh: raw.free_thresh,
            mode,
        })
    }

    /// The occupancy (percent, -1 unknown) of every cell, row-major from the map's
    /// lowest row (y = 0), before any origin rotation.
    pub fn occupancy(&self, image: &Image) -> Vec<i8> {
        let (w, h, n) = (image.width, image.height, image.channels);
        let has_alpha = n == 2 || n == 4;
        let averaged = if self.mode == MapMode::Trinary || !has_alpha {
            n
        } else {
            n - 1
        };
        let mut cells = vec![-1i8; w * h];
        for j in 0..h {
            for i in 0..w {
                let p = &image.pixels[(j * w + i) * n..(j * w + i + 1) * n];
                let sum: u32 = p[..averaged].iter().map(|&v| u32::from(v)).sum();
                let mut color = f64::from(sum) / averaged as f64;
                if self.negate {
                    color = 255.0 - color;
                }
                let value = if self.mode == MapMode::Raw {
                    // map_server keeps the integer part of the mean.
                    let v = color as u32;
                    if v <= 100 { v as i8 } else { -1 }
                } else {
                    let occ = (255.0 - color) / 255.0;
                    let opaque = !has_alpha || p[n - 1] == 255;
                    if occ > self.occupied_thresh {
                        100
                    } else if occ < self.free_thresh {
                        0
                    } else if self.mode == MapMode::Trinary || !opaque {
                        -1
                    } else {
                        let ratio =
                            (occ - self.free_thresh) / (self.occupied_thresh - self.free_thresh);
                        (1.0 + 98.0 * ratio) as i8
                    }
                };
                cells[(h - 1 - j) * w + i] = value;
            }
        }
        cells
    }
}

/// Quarter turns of a yaw that is a multiple of 90 degrees.
pub fn quarter_turns(yaw_rad: f64, path: &Path) -> Result<usize> {
    let turns = yaw_rad / std::f64::consts::FRAC_PI_2;
    let k = turns.round();
    if (yaw_rad - k * std::f64::consts::FRAC_PI_2).abs() > 1e-6 {
        return Err(Error::key(
            path,
            "origin",
            format!(
                "yaw {yaw_rad} rad: only multiples of 90 degrees are supported (the \
                 toolkit's grids are axis-aligned and a rotated map would have to be resampled)"
            ),
        ));
    }
    Ok((k as i64).rem_euclid(4) as usize)
}

/// Rotates a `w` x `h` grid (row-major from y = 0) with its corner at `origin` by `k`
/// quarter turns about that corner: returns the cells, size and lower-left corner of the
/// axis-aligned grid covering the same ground.
pub fn rotate<T: Copy>(
    cells: &[T],
    w: usize,
    h: usize,
    cell_m: f64,
    origin: (f64, f64),
    k: usize,
) -> (Vec<T>, usize, usize, (f64, f64)) {
    let (ox, oy) = origin;
    let (wf, hf) = (w as f64 * cell_m, h as f64 * cell_m);
    let (nw, nh, corner) = match k {
        1 => (h, w, (ox - hf, oy)),
        2 => (w, h, (ox - wf, oy - hf)),
        3 => (h, w, (ox, oy - wf)),
        _ => return (cells.to_vec(), w, h, origin),
    };
    let mut out = vec![cells[0]; cells.len()];
    for j in 0..h {
        for i in 0..w {
            let (ni, nj) = match k {
                1 => (h - 1 - j, i),
                2 => (w - 1 - i, h - 1 - j),
                _ => (j, w - 1 - i),
            };
            out[nj * nw + ni] = cells[j * w + i];
        }
    }
    (out, nw, nh, corner)
}

/// The YAML text `map_saver` would write for `image_name`.
pub fn yaml_text(image_name: &str, resolution_m: f64, origin: (f64, f64), mode: MapMode) -> String {
    let mode = mode.name();
    format!(
        "image: {image_name}\nmode: {mode}\nresolution: {resolution_m}\norigin: [{}, {}, 0]\n\
         negate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n",
        origin.0, origin.1
    )
}

/// The `occupied_thresh` `map_saver` writes.
pub const OCCUPIED_THRESH: f64 = 0.65;
/// The `free_thresh` `map_saver` writes.
pub const FREE_THRESH: f64 = 0.196;

/// The gray level for a cell's occupancy percent (-1 unknown) in `mode`: `trinary` and
/// `scale` as `map_saver` writes them (254 free, 0 occupied, 205 unknown; `scale` keeps the
/// levels in between), `raw` the percent itself (255 unknown).
pub fn pixel(occupancy: i8, mode: MapMode) -> u8 {
    match mode {
        MapMode::Raw => {
            if occupancy < 0 {
                255
            } else {
                occupancy as u8
            }
        }
        MapMode::Trinary | MapMode::Scale => {
            let occ = f64::from(occupancy) / 100.0;
            if occupancy < 0 {
                205
            } else if occ > OCCUPIED_THRESH {
                0
            } else if occ < FREE_THRESH {
                254
            } else if mode == MapMode::Trinary {
                205
            } else {
                // The gray whose `occ` maps back to this percent: (255 - v) / 255 = occ.
                (255.0 - occ * 255.0).round() as u8
            }
        }
    }
}
