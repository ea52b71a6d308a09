//! The occupancy map as a `foxglove.Grid` and back.

use crate::foxglove::{Grid, NumericType, PackedElementField, Pose, Timestamp, Vector2};
use crate::{Error, Result, frames};

/// Name of the int8 field a viewer colours: occupancy in percent, -1 unknown (as ROS does).
pub const OCCUPANCY_FIELD: &str = "occupancy";
/// Name of the float32 field holding the map file's own value (probability the cell is free,
/// negative for unknown), so the map converts back exactly.
pub const FREE_PROBABILITY_FIELD: &str = "free_probability";

const CELL_STRIDE: usize = 5;

/// An occupancy map in the robotlog convention: `free_probability[y * width + x]` is the
/// probability that the cell is free, negative for unknown; row 0 is y = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct MapGrid {
    /// Cells per row (x).
    pub width: usize,
    /// Rows (y); row 0 is the lowest y.
    pub height: usize,
    /// Side of a cell, m.
    pub resolution_m: f64,
    /// Probability that a cell is free, row-major; negative: unknown.
    pub free_probability: Vec<f32>,
}

impl MapGrid {
    /// The Grid message: frame `map`, origin at the map's lower-left corner.
    pub fn to_grid(&self, time_ns: u64) -> Result<Grid> {
        if self.free_probability.len() != self.width * self.height {
            return Err(Error::Invalid {
                what: format!(
                    "map has {} values for {} x {} cells",
                    self.free_probability.len(),
                    self.width,
                    self.height
                ),
            });
        }
        let mut data = Vec::with_capacity(self.free_probability.len() * CELL_STRIDE);
        for &free in &self.free_probability {
            data.push(occupancy_percent(free) as u8);
            data.extend_from_slice(&free.to_le_bytes());
        }
        Ok(Grid {
            timestamp: Timestamp::from_ns(time_ns),
            frame_id: frames::MAP.to_owned(),
            pose: Pose::default(),
            column_count: self.width as u32,
            cell_size: Vector2 {
                x: self.resolution_m,
                y: self.resolution_m,
            },
            row_stride: (self.width * CELL_STRIDE) as u32,
            cell_stride: CELL_STRIDE as u32,
            fields: vec![
                PackedElementField {
                    name: OCCUPANCY_FIELD.to_owned(),
                    offset: 0,
                    numeric_type: NumericType::Int8,
                },
                PackedElementField {
                    name: FREE_PROBABILITY_FIELD.to_owned(),
                    offset: 1,
                    numeric_type: NumericType::Float32,
                },
            ],
            data,
        })
    }

    /// Reads a Grid back. A grid written by another tool without our float field is read from
    /// its first int8/uint8 field as occupancy percent (values outside 0..=100 are unknown).
    pub fn from_grid(grid: &Grid) -> Result<Self> {
        let invalid = |what: String| Error::Invalid {
            what: format!("/map grid: {what}"),
        };
        let width = grid.column_count as usize;
        let (row_stride, cell_stride) = (grid.row_stride as usize, grid.cell_stride as usize);
        if width == 0 || row_stride == 0 || cell_stride == 0 {
            return Err(invalid("zero column count or stride".into()));
        }
        if (grid.cell_size.x - grid.cell_size.y).abs() > 1e-9 || grid.cell_size.x <= 0.0 {
            return Err(invalid(format!(
                "cells must be square, got {:?}",
                grid.cell_size
            )));
        }
        let height = grid.data.len() / row_stride;
        let field = |name: &str| grid.fields.iter().find(|f| f.name == name);
        let read = |offset: usize, t: NumericType| -> Option<f32> {
            let b = grid.data.get(offset..offset + t.size())?;
            Some(match t {
                NumericType::Float32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                NumericType::Int8 => free_from_percent(b[0] as i8 as f32),
                NumericType::Uint8 => free_from_percent(f32::from(b[0])),
                _ => return None,
            })
        };
        let chosen = field(FREE_PROBABILITY_FIELD)
            .filter(|f| f.numeric_type == NumericType::Float32)
            .or_else(|| {
                grid.fields
                    .iter()
                    .find(|f| matches!(f.numeric_type, NumericType::Int8 | NumericType::Uint8))
            })
            .ok_or_else(|| invalid("no float32 free_probability or int8/uint8 field".into()))?;
        let mut free_probability = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                let offset = y * row_stride + x * cell_stride + chosen.offset as usize;
                let v = read(offset, chosen.numeric_type)
                    .ok_or_else(|| invalid(format!("cell ({x}, {y}) lies outside the data")))?;
                free_probability.push(v);
            }
        }
        Ok(Self {
            width,
            height,
            resolution_m: grid.cell_size.x,
            free_probability,
        })
    }
}

/// Occupancy in percent for a free probability; -1 for unknown.
pub(crate) fn occupancy_percent(free: f32) -> i8 {
    if free < 0.0 || free.is_nan() {
        -1
    } else {
        ((1.0 - free.min(1.0)) * 100.0).round() as i8
    }
}

fn free_from_percent(percent: f32) -> f32 {
    if (0.0..=100.0).contains(&percent) {
        1.0 - percent / 100.0
    } else {
        -1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_values_round_trip_exactly() {
        let map = MapGrid {
            width: 3,
            height: 2,
            resolution_m: 0.1,
            free_probability: vec![-1.0, 0.0, 1.0, 0.789, 0.001, 0.5],
        };
        let grid = map.to_grid(5).unwrap();
        assert_eq!(grid.data[0] as i8, -1);
        assert_eq!(grid.data[5], 100);
        assert_eq!(grid.data[10], 0);
        let json = serde_json::to_string(&grid).unwrap();
        let back = MapGrid::from_grid(&serde_json::from_str(&json).unwrap()).unwrap();
        assert_eq!(back, map);
    }

    #[test]
    fn a_mismatched_size_is_an_error() {
        let map = MapGrid {
            width: 3,
            height: 2,
            resolution_m: 0.1,
            free_probability: vec![0.0],
        };
        assert!(map.to_grid(0).is_err());
    }
}
