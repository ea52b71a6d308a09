//! A 3x5 pixel font (digits, capitals, a little punctuation), so plots carry tick labels and
//! titles without system fonts or a font-rendering dependency. Lower case is drawn as upper
//! case; a character without a glyph is drawn as a hollow box.

/// Each glyph: five rows, top first; in each row bit 2 is the left pixel, bit 0 the right.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '_' => [0, 0, 0, 0, 7],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '=' => [0, 7, 0, 7, 0],
        '|' => [2, 2, 2, 2, 2],
        ' ' => [0; 5],
        _ => [7, 5, 5, 5, 7],
    }
}

/// Width in pixels of `text` drawn `size` pixels per font pixel (one column between glyphs).
pub fn text_width(text: &str, size: i64) -> i64 {
    let n = text.chars().count() as i64;
    if n == 0 { 0 } else { (4 * n - 1) * size }
}

/// Height in pixels of a line of text.
pub fn text_height(size: i64) -> i64 {
    5 * size
}

/// The pixels `(x, y)` to set for `text` with its top-left corner at `(x0, y0)`.
pub fn pixels(text: &str, x0: i64, y0: i64, size: i64) -> Vec<(i64, i64)> {
    let mut out = Vec::new();
    for (i, c) in text.chars().enumerate() {
        let gx = x0 + 4 * size * i as i64;
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..size {
                        for dx in 0..size {
                            out.push((gx + col * size + dx, y0 + row as i64 * size + dy));
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_is_drawn_where_expected() {
        let p = pixels("1", 10, 20, 1);
        // Column 1 of every row, plus (0,1) and the base (0,4), (2,4).
        for y in 0..5 {
            assert!(p.contains(&(11, 20 + y)));
        }
        assert!(p.contains(&(10, 21)) && p.contains(&(10, 24)) && p.contains(&(12, 24)));
        assert_eq!(p.len(), 8);
        assert_eq!(text_width("10", 2), 14);
        assert_eq!(pixels("a", 0, 0, 1), pixels("A", 0, 0, 1));
    }
}
