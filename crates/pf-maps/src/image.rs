//! The map image: PGM (P2/P5) read and write, PNG read (through the `png` crate), as
//! 8-bit pixels with their channel count, row 0 at the top as in the file.

use crate::error::{Error, Result};
use std::path::Path;

/// Largest width or height accepted, checked before the pixels are allocated.
pub const MAX_IMAGE_SIDE: usize = 20_000;

/// An 8-bit image: `pixels[(row * width + column) * channels + channel]`, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// 1 gray, 2 gray + alpha, 3 RGB, 4 RGBA.
    pub channels: usize,
    /// The samples, row 0 (the top) first.
    pub pixels: Vec<u8>,
}

impl Image {
    /// Reads a PGM or PNG file, told apart by their magic bytes.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        if bytes.starts_with(b"\x89PNG") {
            read_png(&bytes, path)
        } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
            read_pgm(&bytes, path)
        } else {
            Err(Error::image(
                path,
                "expected a PGM (P2/P5) or PNG image: the file starts with neither",
            ))
        }
    }
}

fn check_size(width: usize, height: usize, path: &Path) -> Result<()> {
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(Error::image(
            path,
            format!("image size {width} x {height}: expected 1 to {MAX_IMAGE_SIDE} pixels a side"),
        ));
    }
    Ok(())
}

fn read_png(bytes: &[u8], path: &Path) -> Result<Image> {
    let bad = |e: png::DecodingError| Error::image(path, format!("PNG: {e}"));
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    // Palettes and low bit depths expand to 8 bits, 16-bit samples drop their low byte.
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(bad)?;
    let info = reader.info();
    check_size(info.width as usize, info.height as usize, path)?;
    let mut pixels = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let frame = reader.next_frame(&mut pixels).map_err(bad)?;
    pixels.truncate(frame.buffer_size());
    Ok(Image {
        width: frame.width as usize,
        height: frame.height as usize,
        channels: frame.color_type.samples(),
        pixels,
    })
}

/// P5 (binary) or P2 (text) PGM; a maxval above 255 is scaled to 8 bits.
fn read_pgm(bytes: &[u8], path: &Path) -> Result<Image> {
    let bad = |what: String| Error::image(path, format!("PGM: {what}"));
    let mut at = 2;
    let mut header = [0usize; 3];
    for (i, value) in header.iter_mut().enumerate() {
        // Whitespace and `#` comments separate the header fields.
        loop {
            match bytes.get(at) {
                Some(b) if b.is_ascii_whitespace() => at += 1,
                Some(b'#') => {
                    while bytes.get(at).is_some_and(|&b| b != b'\n') {
                        at += 1;
                    }
                }
                _ => break,
            }
        }
        let start = at;
        while bytes.get(at).is_some_and(u8::is_ascii_digit) {
            at += 1;
        }
        let name = ["width", "height", "maxval"][i];
        *value = std::str::from_utf8(&bytes[start..at])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad(format!("expected the {name} at byte {start}")))?;
    }
    let [width, height, maxval] = header;
    check_size(width, height, path)?;
    if !(1..=65535).contains(&maxval) {
        return Err(bad(format!("maxval {maxval}: expected 1 to 65535")));
    }
    let count = width * height;
    let scale = |v: usize| ((v * 255 + maxval / 2) / maxval).min(255) as u8;
    let pixels = if bytes[1] == b'5' {
        // Exactly one whitespace byte after maxval, then the samples.
        let data = &bytes[(at + 1).min(bytes.len())..];
        let wide = maxval > 255;
        let need = count * if wide { 2 } else { 1 };
        if data.len() < need {
            return Err(bad(format!(
                "{width} x {height} pixels need {need} bytes of data, the file has {}",
                data.len()
            )));
        }
        if wide {
            data[..need]
                .chunks(2)
                .map(|c| scale(usize::from(c[0]) << 8 | usize::from(c[1])))
                .collect()
        } else if maxval == 255 {
            data[..need].to_vec()
        } else {
            data[..need]
                .iter()
                .map(|&v| scale(usize::from(v)))
                .collect()
        }
    } else {
        let text =
            std::str::from_utf8(&bytes[at..]).map_err(|_| bad("P2 data is not text".into()))?;
        let values: Vec<u8> = text
            .split_ascii_whitespace()
            .take(count)
            .map(|t| t.parse::<usize>().ok().filter(|v| *v <= maxval).map(scale))
            .collect::<Option<_>>()
            .ok_or_else(|| bad(format!("expected {count} samples from 0 to {maxval}")))?;
        if values.len() < count {
            return Err(bad(format!(
                "expected {count} samples, found {}",
                values.len()
            )));
        }
        values
    };
    Ok(Image {
        width,
        height,
        channels: 1,
        pixels,
    })
}

/// A binary (P5) 8-bit PGM of gray `pixels`, row 0 at the top.
pub fn pgm_bytes(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    let mut out = format!(
        "P5\n# written by {}\n{width} {height}\n255\n",
        crate::tool()
    )
    .into_bytes();
    out.extend_from_slice(pixels);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_bytes(bytes: &[u8], name: &str) -> Result<Image> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        Image::read(&path)
    }

    #[test]
    fn binary_and_text_pgm_read_the_same() {
        let p5 = pgm_bytes(3, 2, &[0, 128, 255, 254, 205, 1]);
        let a = read_bytes(&p5, "a.pgm").unwrap();
        let b = read_bytes(b"P2\n# c\n3 2\n255\n0 128 255\n254 205 1\n", "b.pgm").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.pixels, [0, 128, 255, 254, 205, 1]);
        let c = read_bytes(b"P2 3 1 1 0 1 1", "c.pgm").unwrap();
        assert_eq!(c.pixels, [0, 255, 255]);
    }

    #[test]
    fn png_reads_gray_and_rgba() {
        let mut bytes = Vec::new();
        {
            let mut e = png::Encoder::new(&mut bytes, 2, 1);
            e.set_color(png::ColorType::Rgba);
            e.set_depth(png::BitDepth::Eight);
            let mut w = e.write_header().unwrap();
            w.write_image_data(&[1, 2, 3, 255, 9, 9, 9, 0]).unwrap();
        }
        let img = read_bytes(&bytes, "m.png").unwrap();
        assert_eq!((img.width, img.height, img.channels), (2, 1, 4));
        assert_eq!(img.pixels[4..], [9, 9, 9, 0]);
    }

    #[test]
    fn bad_images_are_refused_clearly() {
        let e = read_bytes(b"P5\n3 2\n255\n\x00", "short.pgm").unwrap_err();
        assert!(e.to_string().contains("need 6 bytes"), "{e}");
        let e = read_bytes(b"GIF89a", "x.gif").unwrap_err();
        assert!(e.to_string().contains("expected a PGM"), "{e}");
        let e = read_bytes(b"P5\n0 2\n255\n", "empty.pgm").unwrap_err();
        assert!(e.to_string().contains("image size 0 x 2"), "{e}");
    }
}
