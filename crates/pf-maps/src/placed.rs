//! Maps in and out in the formats people hold them in: the Wean `wean.dat` format and ROS
//! map_server YAML + PGM/PNG ([`crate::ros`] has the reading rules). One entry point for
//! every `--map`, [`load_placed`] (the grid and where its lower-left corner is); one writer,
//! [`write_ros_map`], whose files map_server and nav2 load.

use crate::error::{Error, Result};
use crate::image;
use crate::ros::{self, MapMode, RosMapYaml};
use pf_msgs::foxglove::Grid;
use pf_msgs::{MapGrid, Message, MessageReader, topics};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A grid and where it lies: the lower-left corner of cell (0, 0) in the `map` frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedMap {
    /// The cells.
    pub grid: MapGrid,
    /// `map` x of the grid's lower-left corner, m.
    pub origin_x_m: f64,
    /// `map` y of the grid's lower-left corner, m.
    pub origin_y_m: f64,
}

/// Whether `path` names a ROS map YAML file (`.yaml`, `.yml`).
pub fn is_ros_yaml(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"))
}

/// The map at `path` and where it lies (origin (0, 0) for a `wean.dat`-format file).
pub fn load_placed(path: &Path) -> Result<PlacedMap> {
    if !is_ros_yaml(path) {
        let file = robotlog::MapFile::open(path)?;
        let resolution_cm = file.resolution_cm().unwrap_or(crate::DEFAULT_RESOLUTION_CM);
        return Ok(PlacedMap {
            grid: MapGrid {
                width: file.width(),
                height: file.height(),
                resolution_m: resolution_cm / 100.0,
                free_probability: file.into_free_probability(),
            },
            origin_x_m: 0.0,
            origin_y_m: 0.0,
        });
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let yaml = RosMapYaml::parse(&text, path)?;
    let k = ros::quarter_turns(yaml.origin_yaw_rad, path)?;
    let image = image::Image::read(&yaml.image)?;
    let cells = yaml.occupancy(&image);
    let (cells, width, height, (x, y)) = ros::rotate(
        &cells,
        image.width,
        image.height,
        yaml.resolution_m,
        (yaml.origin_x_m, yaml.origin_y_m),
        k,
    );
    Ok(PlacedMap {
        grid: MapGrid {
            width,
            height,
            resolution_m: yaml.resolution_m,
            free_probability: cells.iter().map(|&p| free_from_percent(p)).collect(),
        },
        origin_x_m: x,
        origin_y_m: y,
    })
}

/// P(free) of an occupancy percent (-1 unknown), as `pf_msgs::MapGrid` stores it.
pub fn free_from_percent(percent: i8) -> f32 {
    if (0..=100).contains(&percent) {
        1.0 - f32::from(percent) / 100.0
    } else {
        -1.0
    }
}

/// Occupancy percent (-1 unknown) of a P(free), as `foxglove.Grid`'s int8 field has it.
pub fn percent_from_free(free: f32) -> i8 {
    if free < 0.0 || free.is_nan() {
        -1
    } else {
        ((1.0 - free.min(1.0)) * 100.0).round() as i8
    }
}

impl PlacedMap {
    /// The `/map` message: the grid at its origin, frame `map`.
    pub fn grid_message(&self, time_ns: u64) -> Result<Grid> {
        let mut grid = self.grid.to_grid(time_ns)?;
        grid.pose.position.x = self.origin_x_m;
        grid.pose.position.y = self.origin_y_m;
        Ok(grid)
    }

    /// The `/map` message with only the int8 `occupancy` field (percent, -1 unknown): a
    /// fifth of [`PlacedMap::grid_message`]'s size, for maps whose values are percents
    /// anyway (built maps, ROS maps). mcap-check's reader overflows its stack on a message
    /// of about 3.3 MB or more: a 1140 x 1139 grid with both fields is 6.5 MB.
    pub fn occupancy_grid_message(&self, time_ns: u64) -> Result<Grid> {
        let mut grid = self.grid_message(time_ns)?;
        grid.cell_stride = 1;
        grid.row_stride = self.grid.width as u32;
        grid.fields.truncate(1);
        grid.data = self
            .grid
            .free_probability
            .iter()
            .map(|&f| percent_from_free(f) as u8)
            .collect();
        Ok(grid)
    }

    /// The first `/map` grid of an MCAP file and its origin.
    pub fn from_mcap(path: &Path) -> Result<Self> {
        for message in MessageReader::open(path)? {
            let message = message?;
            if message.topic() == topics::MAP && message.schema_name() == Grid::SCHEMA_NAME {
                let grid: Grid = message.decode()?;
                let yaw = grid.pose.orientation.yaw();
                if yaw.abs() > 1e-9 {
                    return Err(Error::content(
                        path,
                        format!(
                            "the /map grid is rotated by {yaw} rad: expected an axis-aligned grid"
                        ),
                    ));
                }
                return Ok(Self {
                    origin_x_m: grid.pose.position.x,
                    origin_y_m: grid.pose.position.y,
                    grid: MapGrid::from_grid(&grid)?,
                });
            }
        }
        Err(Error::content(path, "no /map grid"))
    }

    /// Any map we hold: an MCAP's `/map`, a ROS YAML map or a `wean.dat`-format file.
    pub fn open(path: &Path) -> Result<Self> {
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
        {
            Self::from_mcap(path)
        } else {
            load_placed(path)
        }
    }
}

/// Writes `map` as a map_server map: `yaml_path` and a binary PGM beside it (same stem,
/// `.pgm`), each through a temporary file renamed when complete. `trinary` (what
/// `map_saver` writes: 254 free, 0 occupied, 205 unknown) is what AMCL expects; `raw` keeps
/// every occupancy percent, so the grid loads back cell for cell identical; `scale` keeps
/// grays between the thresholds. Returns the image's path.
pub fn write_ros_map(yaml_path: &Path, map: &PlacedMap, mode: MapMode) -> Result<PathBuf> {
    let image_path = yaml_path.with_extension("pgm");
    let image_name = file_name(&image_path);
    let g = &map.grid;
    if g.free_probability.len() != g.width * g.height || g.width == 0 {
        return Err(Error::content(
            yaml_path,
            "the map has no cells or a wrong cell count",
        ));
    }
    let mut pixels = Vec::with_capacity(g.width * g.height);
    // The image's top row is the map's highest y.
    for y in (0..g.height).rev() {
        let row = &g.free_probability[y * g.width..(y + 1) * g.width];
        pixels.extend(row.iter().map(|&f| ros::pixel(percent_from_free(f), mode)));
    }
    let image = temp_with(&image_path, &image::pgm_bytes(g.width, g.height, &pixels))?;
    let text = ros::yaml_text(
        &image_name,
        g.resolution_m,
        (map.origin_x_m, map.origin_y_m),
        mode,
    );
    let yaml = temp_with(yaml_path, text.as_bytes())?;
    // The image first: a YAML file never names an image that is not there yet.
    for (temp, path) in [(image, image_path.as_path()), (yaml, yaml_path)] {
        temp.persist(path).map_err(|e| Error::io(path, e.error))?;
    }
    Ok(image_path)
}

/// The last component of `path`, as the YAML names its image.
fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A temporary file beside `path` holding `bytes`, synced, with an ordinary file's mode,
/// to be renamed onto `path`.
fn temp_with(path: &Path, bytes: &[u8]) -> Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let io = |e| Error::io(path, e);
    let mut builder = tempfile::Builder::new();
    let prefix = format!(".{}.", file_name(path));
    builder.prefix(&prefix).suffix(".tmp");
    // A temporary file is private (0600); the output gets the usual mode (umask applies).
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut temp = builder.tempfile_in(dir).map_err(io)?;
    temp.write_all(bytes).map_err(io)?;
    temp.as_file().sync_all().map_err(io)?;
    Ok(temp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn percents(map: &MapGrid) -> Vec<i8> {
        map.free_probability
            .iter()
            .map(|&f| percent_from_free(f))
            .collect()
    }

    fn sample(width: usize, height: usize, percents: &[i8]) -> PlacedMap {
        PlacedMap {
            grid: MapGrid {
                width,
                height,
                resolution_m: 0.05,
                free_probability: percents.iter().map(|&p| free_from_percent(p)).collect(),
            },
            origin_x_m: -12.5,
            origin_y_m: 3.25,
        }
    }

    #[test]
    fn a_raw_map_we_write_loads_back_identical() {
        let dir = tempfile::tempdir().unwrap();
        let map = sample(3, 2, &[0, 37, 100, -1, 99, 1]);
        let yaml = dir.path().join("m.yaml");
        write_ros_map(&yaml, &map, MapMode::Raw).unwrap();
        assert_eq!(load_placed(&yaml).unwrap(), map);
    }

    #[test]
    fn a_trinary_map_we_write_loads_back_identical() {
        let dir = tempfile::tempdir().unwrap();
        let map = sample(4, 3, &[0, 100, -1, 0, 100, 100, 0, -1, -1, 0, 0, 100]);
        let yaml = dir.path().join("t.yaml");
        let image = write_ros_map(&yaml, &map, MapMode::Trinary).unwrap();
        assert_eq!(load_placed(&yaml).unwrap(), map);
        // map_saver's gray levels, top row first.
        let bytes = std::fs::read(image).unwrap();
        assert_eq!(
            bytes[bytes.len() - 12..],
            [205, 254, 254, 0, 0, 0, 254, 205, 254, 0, 205, 254]
        );
    }

    #[test]
    fn a_hand_written_negated_rotated_map_reads_as_map_server_would() {
        let dir = tempfile::tempdir().unwrap();
        // 3 x 2 pixels, top row first: with negate, white (255) is occupied, black free.
        write(
            dir.path(),
            "hand.pgm",
            b"P2\n3 2\n255\n255 0 128\n0 0 255\n",
        );
        let yaml = write(
            dir.path(),
            "hand.yaml",
            b"image: hand.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 1.5707963267948966]\n\
              negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\nextra_key: ignored\n",
        );
        let map = load_placed(&yaml).unwrap();
        // Unrotated, rows from y = 0: [0, 0, 100] then [100, 0, -1] (128 -> occ 0.498: unknown).
        // A quarter turn about (1, 2): the 3 x 2 grid becomes 2 x 3 with its corner at (0, 2).
        assert_eq!((map.grid.width, map.grid.height), (2, 3));
        assert_eq!((map.origin_x_m, map.origin_y_m), (0.0, 2.0));
        assert_eq!(percents(&map.grid), [100, 0, 0, 0, -1, 100]);
    }

    #[test]
    fn scale_mode_uses_alpha_and_the_thresholds() {
        let dir = tempfile::tempdir().unwrap();
        let mut png_bytes = Vec::new();
        {
            let mut e = png::Encoder::new(&mut png_bytes, 3, 1);
            e.set_color(png::ColorType::GrayscaleAlpha);
            e.set_depth(png::BitDepth::Eight);
            let mut w = e.write_header().unwrap();
            w.write_image_data(&[128, 255, 128, 0, 254, 255]).unwrap();
        }
        write(dir.path(), "s.png", &png_bytes);
        let yaml = write(
            dir.path(),
            "s.yaml",
            b"image: s.png\nmode: scale\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n\
              occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        );
        let map = load_placed(&yaml).unwrap().grid;
        // 128: occ 0.498, 1 + 98 * (0.498 - 0.196) / 0.454 = 66.2 -> 66; transparent: unknown.
        assert_eq!(percents(&map), [66, -1, 0]);
    }

    #[test]
    fn bad_yaml_names_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let cases: [(&[u8], &str); 4] = [
            (b"image: x.pgm\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "resolution"),
            (b"image: x.pgm\nresolution: 0.1\norigin: [0, 0, 0.3]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "`origin`: yaw 0.3"),
            (b"image: x.pgm\nresolution: 0.1\norigin: [0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "[x, y, yaw]"),
            (b"image: x.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 2\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "`negate`"),
        ];
        for (text, want) in cases {
            let yaml = write(dir.path(), "bad.yaml", text);
            let e = load_placed(&yaml).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("bad.yaml"), "{e}");
        }
    }
}
