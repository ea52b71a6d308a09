//! Drawing maps and trajectories to PNG, for looking at runs without a viewer.
//!
//! One map cell is `scale` pixels; image row 0 is the top of the map (largest y), as a person
//! expects to see it.

use std::path::Path;

use anyhow::Context;
use pf_msgs::MapGrid;

/// An RGB colour.
pub type Rgb = [u8; 3];

pub const RED: Rgb = [220, 30, 30];
pub const BLUE: Rgb = [30, 80, 220];
pub const GREEN: Rgb = [20, 160, 60];
pub const ORANGE: Rgb = [240, 140, 0];
pub const PURPLE: Rgb = [140, 50, 180];
/// Colours for runs, in order.
pub const PALETTE: [Rgb; 5] = [RED, BLUE, GREEN, ORANGE, PURPLE];

/// An RGB image with a map's geometry.
#[derive(Debug, Clone)]
pub struct Canvas {
    width_px: usize,
    height_px: usize,
    resolution_m: f64,
    scale: usize,
    pixels: Vec<u8>,
}

impl Canvas {
    /// The map drawn in grey levels: free white, occupied black, unknown light blue-grey.
    pub fn from_map(map: &MapGrid, scale: usize) -> Self {
        let scale = scale.max(1);
        let (w, h) = (map.width * scale, map.height * scale);
        let mut pixels = vec![0u8; w * h * 3];
        for y in 0..map.height {
            for x in 0..map.width {
                let free = map.free_probability[y * map.width + x];
                let rgb = if free < 0.0 {
                    [200, 205, 215]
                } else {
                    let g = (free.clamp(0.0, 1.0) * 255.0) as u8;
                    [g, g, g]
                };
                for dy in 0..scale {
                    let row = (map.height - 1 - y) * scale + dy;
                    for dx in 0..scale {
                        let i = (row * w + x * scale + dx) * 3;
                        pixels[i..i + 3].copy_from_slice(&rgb);
                    }
                }
            }
        }
        Self {
            width_px: w,
            height_px: h,
            resolution_m: map.resolution_m,
            scale,
            pixels,
        }
    }

    fn to_px(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let k = self.scale as f64 / self.resolution_m;
        (x_m * k, self.height_px as f64 - y_m * k)
    }

    fn put(&mut self, px: i64, py: i64, rgb: Rgb) {
        if px >= 0 && py >= 0 && (px as usize) < self.width_px && (py as usize) < self.height_px {
            let i = (py as usize * self.width_px + px as usize) * 3;
            self.pixels[i..i + 3].copy_from_slice(&rgb);
        }
    }

    /// A filled square dot of `radius_px` at a world point.
    pub fn dot(&mut self, x_m: f64, y_m: f64, radius_px: i64, rgb: Rgb) {
        let (px, py) = self.to_px(x_m, y_m);
        for dy in -radius_px..=radius_px {
            for dx in -radius_px..=radius_px {
                self.put(px as i64 + dx, py as i64 + dy, rgb);
            }
        }
    }

    /// A polyline through world points (metres), `width_px` thick.
    pub fn polyline(&mut self, points_m: &[(f64, f64)], width_px: i64, rgb: Rgb) {
        for pair in points_m.windows(2) {
            let (a, b) = (
                self.to_px(pair[0].0, pair[0].1),
                self.to_px(pair[1].0, pair[1].1),
            );
            let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                let (px, py) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                for dy in -(width_px / 2)..=(width_px / 2) {
                    for dx in -(width_px / 2)..=(width_px / 2) {
                        self.put(px as i64 + dx, py as i64 + dy, rgb);
                    }
                }
            }
        }
    }

    /// Writes the image as PNG.
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut encoder = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width_px as u32,
            self.height_px as u32,
        );
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .with_context(|| format!("writing {}", path.display()))?;
        writer
            .write_image_data(&self.pixels)
            .with_context(|| format!("writing {}", path.display()))?;
        writer
            .finish()
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }

    /// Crops to the box of world coordinates `[x0, x1] x [y0, y1]` (metres), clamped to the image.
    pub fn crop_m(&self, x0_m: f64, y0_m: f64, x1_m: f64, y1_m: f64) -> Self {
        let (ax, ay) = self.to_px(x0_m.min(x1_m), y0_m.max(y1_m));
        let (bx, by) = self.to_px(x0_m.max(x1_m), y0_m.min(y1_m));
        let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi);
        let (ax, bx) = (clamp(ax, self.width_px), clamp(bx, self.width_px));
        let (ay, by) = (clamp(ay, self.height_px), clamp(by, self.height_px));
        let (w, h) = (bx.saturating_sub(ax).max(1), by.saturating_sub(ay).max(1));
        let mut pixels = vec![255u8; w * h * 3];
        for row in 0..h.min(self.height_px - ay) {
            let src = ((ay + row) * self.width_px + ax) * 3;
            let n = w.min(self.width_px - ax) * 3;
            pixels[row * w * 3..row * w * 3 + n].copy_from_slice(&self.pixels[src..src + n]);
        }
        // Keep world coordinates meaningful only for the full canvas: a crop is for saving.
        Self {
            width_px: w,
            height_px: h,
            resolution_m: self.resolution_m,
            scale: self.scale,
            pixels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trajectory_draws_over_the_map() {
        let map = MapGrid {
            width: 10,
            height: 5,
            resolution_m: 0.1,
            free_probability: vec![1.0; 50],
        };
        let mut canvas = Canvas::from_map(&map, 2);
        canvas.polyline(&[(0.05, 0.05), (0.95, 0.05)], 1, RED);
        // y = 0.05 m is the bottom cell row: image row 2 * (5 - 1) + 1 = 9 (just inside).
        let row = 9;
        let red = (0..20)
            .filter(|x| canvas.pixels[(row * 20 + x) * 3..][..3] == RED)
            .count();
        assert!(red >= 18, "{red} red pixels");
        let dir = tempfile::tempdir().unwrap();
        canvas.save_png(&dir.path().join("a.png")).unwrap();
    }
}
