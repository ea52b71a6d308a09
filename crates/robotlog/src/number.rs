//! Fast parsing of the plain decimals robotlog files are made of (`-139.953995`, `66`).
//!
//! Clinger's fast path: a decimal with at most 15 significant digits is an integer below
//! 2^53 divided by a power of ten up to 10^22, both exact in `f64`, so one correctly
//! rounded division gives exactly what `str::parse` gives. Anything else (exponents, `+`,
//! `inf`, long mantissas) falls back to `str::parse`. With the single tokenising pass of
//! `parse_line` it took log parsing from about 270 to 385 MB/s (`cargo bench -p
//! robotlog2mcap`, "parse MB/s"); the proptests below check the two agree. `f32` (map values) gets the same treatment.

const POW10: [f64; 16] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
];

/// Parses `s` exactly as `s.parse::<f64>()` would, faster for plain decimals (shared by the
/// robotlog and CARMEN parsers).
pub fn parse_f64(s: &str) -> Option<f64> {
    match decimal(s.as_bytes(), 15) {
        Some((negative, mantissa, fraction_digits)) => {
            let value = mantissa as f64 / POW10[fraction_digits];
            Some(if negative { -value } else { value })
        }
        None => s.parse().ok(),
    }
}

/// Parses `s` exactly as `s.parse::<f32>()` would: the same fast path with at most 7
/// digits (mantissa below 2^24) and powers of ten up to 10^10, exact in `f32`.
pub(crate) fn parse_f32(s: &str) -> Option<f32> {
    match decimal(s.as_bytes(), 7) {
        Some((negative, mantissa, fraction_digits)) if fraction_digits <= 10 => {
            let value = mantissa as f32 / POW10[fraction_digits] as f32;
            Some(if negative { -value } else { value })
        }
        _ => s.parse().ok(),
    }
}

/// Appends the decimal digits of `n`: the integer printer of the map writer and of the
/// converter's JSON (ranges and map values are mostly below 10,000, which take a short path
/// without a memcpy call).
pub fn write_u64(mut n: u64, out: &mut Vec<u8>) {
    if n < 10_000 {
        let d = [
            (n / 1000) as u8,
            (n / 100 % 10) as u8,
            (n / 10 % 10) as u8,
            (n % 10) as u8,
        ];
        let skip = match n {
            0..10 => 3,
            10..100 => 2,
            100..1000 => 1,
            _ => 0,
        };
        for &digit in &d[skip..] {
            out.push(b'0' + digit);
        }
        return;
    }
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}

/// `[-]digits[.digits]` with at most `max_digits` digits: (negative, mantissa, digits after
/// the point).
fn decimal(b: &[u8], max_digits: usize) -> Option<(bool, u64, usize)> {
    let (negative, digits) = match b.first()? {
        b'-' => (true, &b[1..]),
        _ => (false, b),
    };
    let mut mantissa: u64 = 0;
    let mut count = 0usize;
    let mut fraction_digits = None;
    for (i, &c) in digits.iter().enumerate() {
        match c {
            b'0'..=b'9' => {
                mantissa = mantissa * 10 + u64::from(c - b'0');
                count += 1;
            }
            b'.' if fraction_digits.is_none() => fraction_digits = Some(digits.len() - i - 1),
            _ => return None,
        }
        if count > max_digits {
            return None;
        }
    }
    // At least one digit, and not a lone "." or "-".
    if count == 0 {
        return None;
    }
    Some((negative, mantissa, fraction_digits.unwrap_or(0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digits_are_the_decimal_integer() {
        let mut out = Vec::new();
        for n in (0..20_000).chain([99_999, 1 << 40, u64::MAX]) {
            out.clear();
            write_u64(n, &mut out);
            assert_eq!(out, n.to_string().as_bytes());
        }
    }
    use proptest::prelude::*;

    #[test]
    fn wean_style_numbers_parse() {
        assert_eq!(parse_f64("-139.953995"), Some(-139.953995));
        assert_eq!(parse_f64("66"), Some(66.0));
        assert_eq!(parse_f64("0.025466"), Some(0.025466));
        assert_eq!(parse_f64("-0").map(f64::is_sign_negative), Some(true));
        assert_eq!(parse_f64("5."), Some(5.0));
        assert_eq!(parse_f64(".5"), Some(0.5));
    }

    #[test]
    fn every_three_decimal_map_value_parses_as_std_does() {
        for k in -1000..=1000 {
            let s = format!("{:.3}", k as f64 / 1000.0);
            assert_eq!(
                parse_f32(&s).map(f32::to_bits),
                s.parse::<f32>().ok().map(f32::to_bits),
                "{s}"
            );
        }
    }

    #[test]
    fn other_spellings_fall_back_to_std() {
        assert_eq!(parse_f64("1e3"), Some(1000.0));
        assert_eq!(parse_f64("+2"), Some(2.0));
        assert!(parse_f64("inf").is_some_and(f64::is_infinite));
        assert_eq!(parse_f64("1234567890.1234567"), Some(1234567890.1234567));
        for bad in ["", "-", ".", "1.2.3", "--1", "1-", "abc", "0x10"] {
            assert_eq!(parse_f64(bad), None, "{bad:?}");
        }
    }

    proptest! {
        #[test]
        fn agrees_with_std_on_decimals(
            negative in any::<bool>(),
            int in "[0-9]{0,12}",
            frac in proptest::option::of("[0-9]{0,10}"),
        ) {
            let s = format!("{}{int}{}", if negative { "-" } else { "" },
                frac.map(|f| format!(".{f}")).unwrap_or_default());
            let want = s.parse::<f64>().ok();
            let got = parse_f64(&s);
            prop_assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{}", s);
        }

        #[test]
        fn f32_agrees_with_std_on_decimals(
            negative in any::<bool>(),
            int in "[0-9]{0,5}",
            frac in proptest::option::of("[0-9]{0,11}"),
        ) {
            let s = format!("{}{int}{}", if negative { "-" } else { "" },
                frac.map(|f| format!(".{f}")).unwrap_or_default());
            let want = s.parse::<f32>().ok();
            prop_assert_eq!(parse_f32(&s).map(f32::to_bits), want.map(f32::to_bits), "{}", s);
        }

        #[test]
        fn integers_print_as_std_does(n in any::<u64>()) {
            let mut out = Vec::new();
            write_u64(n, &mut out);
            prop_assert_eq!(String::from_utf8(out).unwrap(), n.to_string());
        }

        #[test]
        fn agrees_with_std_on_anything(s in "[-+.eE0-9a-z]{0,20}") {
            prop_assert_eq!(parse_f64(&s).map(f64::to_bits), s.parse::<f64>().ok().map(f64::to_bits));
        }
    }
}
