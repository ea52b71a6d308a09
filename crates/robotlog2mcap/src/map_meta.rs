//! The map on its way into and out of MCAP: the values travel in the `/map` Grid, the text
//! layout (header lines, size line) in the `robotlog.map_header` metadata record, so
//! `--map-out` rebuilds the file byte for byte.

use crate::error::{Error, Result};
use crate::provenance::{FileDigest, hex};
use pf_msgs::MapGrid;
use robotlog::{MapFile, Source};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// Cell size assumed when the header does not state one (the Wean map's 10 cm).
pub const DEFAULT_RESOLUTION_CM: f64 = pf_maps::DEFAULT_RESOLUTION_CM;

const HEADER_LINES: &str = "header_lines";
const HEADER_LINE_COUNT: &str = "header_line_count";
const SIZE_LINE: &str = "size_line";
const WIDTH: &str = "width";
const HEIGHT: &str = "height";
const RESOLUTION_CM: &str = "resolution_cm";
const CANONICAL: &str = "canonical_text";
const TEXT_SHA256: &str = "text_sha256";

/// A map file read for conversion, with what is needed to prove it comes back unchanged.
#[derive(Clone, Debug)]
pub struct LoadedMap {
    pub map: MapFile,
    /// The file as on disk (compressed, for a `.gz`).
    pub digest: FileDigest,
    /// SHA-256 of the map text (after decompression).
    pub text_sha256: String,
    /// Whether [`MapFile::write_to`] reproduces the text exactly (never for a ROS map:
    /// `--map-out` writes its values in the `wean.dat` format).
    pub canonical: bool,
    /// Where the lower-left corner of cell (0, 0) is in the `map` frame, m ((0, 0) for a
    /// `wean.dat`-format map; a ROS map's `origin`).
    pub origin_m: (f64, f64),
    /// Read from a ROS map_server YAML (see [`LoadedMap::grid_message`]).
    pub ros: bool,
}

impl LoadedMap {
    /// Reads a `wean.dat`-format map or a ROS map_server YAML map (see [`pf_maps`]).
    pub fn read(path: &Path) -> Result<Self> {
        if pf_maps::is_ros_yaml(path) {
            let placed = pf_maps::load_placed(path)?;
            let digest = FileDigest::of_file(path)?;
            let g = placed.grid;
            return Ok(Self {
                map: MapFile::new(
                    g.width,
                    g.height,
                    g.resolution_m * 100.0,
                    g.free_probability,
                )?,
                text_sha256: digest.sha256.clone(),
                digest,
                canonical: false,
                origin_m: (placed.origin_x_m, placed.origin_y_m),
                ros: true,
            });
        }
        let digest = FileDigest::of_file(path)?;
        let mut source = Source::open(path)?;
        let mut text = Vec::with_capacity(source.file_bytes as usize);
        source
            .reader
            .read_to_end(&mut text)
            .map_err(|e| Error::io(path, e))?;
        let map = MapFile::from_reader(&text[..], path)?;
        let canonical = map.to_text() == text;
        // A plain file is its own text: no need to hash it twice.
        let text_sha256 = if source.gzip {
            hex(&Sha256::digest(&text))
        } else {
            digest.sha256.clone()
        };
        Ok(Self {
            map,
            digest,
            text_sha256,
            canonical,
            origin_m: (0.0, 0.0),
            ros: false,
        })
    }

    /// The `/map` message: the grid at its origin, frame `map`. A ROS map whose values are
    /// whole percents (a trinary map, a map from `pf-replay map build`) goes out with the
    /// int8 `occupancy` field only, as `pf-replay run` writes it: it reads back to the same
    /// grid at a fifth of the size, and mcap-check's reader overflows its stack on the ACES
    /// or CSAIL map with both fields (6.5 and 9.6 MB). Any other map keeps the float field.
    pub fn grid_message(&self, time_ns: u64) -> Result<pf_msgs::foxglove::Grid> {
        let placed = pf_maps::PlacedMap {
            grid: self.grid(),
            origin_x_m: self.origin_m.0,
            origin_y_m: self.origin_m.1,
        };
        if self.ros {
            let occupancy = placed.occupancy_grid_message(time_ns)?;
            let back = MapGrid::from_grid(&occupancy)?;
            if back.free_probability == placed.grid.free_probability {
                return Ok(occupancy);
            }
        }
        Ok(placed.grid_message(time_ns)?)
    }

    /// Cell size in cm: from the header, else [`DEFAULT_RESOLUTION_CM`].
    pub fn resolution_cm(&self) -> f64 {
        self.map.resolution_cm().unwrap_or(DEFAULT_RESOLUTION_CM)
    }

    /// The `robotlog.map_header` metadata record.
    pub fn header_metadata(&self) -> BTreeMap<String, String> {
        let m = &self.map;
        BTreeMap::from([
            (HEADER_LINES.into(), m.header_lines().join("\n")),
            (HEADER_LINE_COUNT.into(), m.header_lines().len().to_string()),
            (SIZE_LINE.into(), m.size_line().to_owned()),
            (WIDTH.into(), m.width().to_string()),
            (HEIGHT.into(), m.height().to_string()),
            (RESOLUTION_CM.into(), self.resolution_cm().to_string()),
            (CANONICAL.into(), self.canonical.to_string()),
            (TEXT_SHA256.into(), self.text_sha256.clone()),
        ])
    }

    /// The values for the `/map` Grid, row 0 = y 0.
    pub fn grid(&self) -> MapGrid {
        MapGrid {
            width: self.map.width(),
            height: self.map.height(),
            resolution_m: self.resolution_cm() / 100.0,
            free_probability: self.map.free_probability().to_vec(),
        }
    }
}

/// A rebuilt map and whether its text provably equals the original's.
#[derive(Clone, Debug)]
pub struct RebuiltMap {
    pub map: MapFile,
    pub text: Vec<u8>,
    /// `Some(true)` when the text hashes to the original's recorded SHA-256, `None` when the
    /// file does not record one.
    pub verified: Option<bool>,
}

/// Rebuilds the map file from the `/map` grid and, when present and consistent, the header
/// metadata; otherwise writes a Wean-style header for the grid's cell size.
pub fn rebuild(
    grid: MapGrid,
    header: Option<&BTreeMap<String, String>>,
    path: &Path,
) -> Result<RebuiltMap> {
    let (width, height) = (grid.width, grid.height);
    let header = header.filter(|h| {
        h.get(WIDTH) == Some(&width.to_string()) && h.get(HEIGHT) == Some(&height.to_string())
    });
    let map = match header {
        Some(h) => {
            let count: usize = h
                .get(HEADER_LINE_COUNT)
                .and_then(|c| c.parse().ok())
                .unwrap_or(0);
            let lines: Vec<String> = match h.get(HEADER_LINES) {
                Some(text) if count > 0 => text.split('\n').map(str::to_owned).collect(),
                _ => Vec::new(),
            };
            if lines.len() != count {
                return Err(Error::content(
                    path,
                    "robotlog.map_header: header_line_count disagrees with header_lines",
                ));
            }
            MapFile::with_header(
                width,
                height,
                lines,
                h.get(SIZE_LINE).cloned(),
                grid.free_probability,
            )?
        }
        None => MapFile::new(
            width,
            height,
            grid.resolution_m * 100.0,
            grid.free_probability,
        )?,
    };
    let text = map.to_text();
    let verified = header
        .and_then(|h| h.get(TEXT_SHA256))
        .map(|want| *want == hex(&Sha256::digest(&text)));
    Ok(RebuiltMap {
        map,
        text,
        verified,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_map_survives_grid_and_metadata_byte_for_byte() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.dat");
        let text = "odd header   line\n\nglobal_map[0]:  3 1\n-1.000 0.250 1.000 \n";
        std::fs::write(&path, text).unwrap();
        let loaded = LoadedMap::read(&path).unwrap();
        assert!(loaded.canonical);
        assert_eq!(loaded.resolution_cm(), DEFAULT_RESOLUTION_CM);
        let rebuilt = rebuild(loaded.grid(), Some(&loaded.header_metadata()), &path).unwrap();
        assert_eq!(rebuilt.text, text.as_bytes());
        assert_eq!(rebuilt.verified, Some(true));
    }

    #[test]
    fn without_metadata_the_values_still_come_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.dat");
        std::fs::write(&path, "global_map[0]: 2 1\n0.5 1\n").unwrap();
        let loaded = LoadedMap::read(&path).unwrap();
        assert!(!loaded.canonical);
        let rebuilt = rebuild(loaded.grid(), None, &path).unwrap();
        assert_eq!(rebuilt.map.free_probability(), [0.5, 1.0]);
        assert_eq!(rebuilt.verified, None);
    }
}
