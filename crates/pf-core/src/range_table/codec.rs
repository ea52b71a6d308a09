//! Byte format of a serialised [`RangeTable`] (all integers little-endian).
//!
//! ```text
//! offset size  field
//!      0    8  magic  b"PFRTABLE"
//!      8    4  format version (u32) = 2
//!     12    4  reserved, 0
//!     16   32  cache key (RangeTable::cache_key of map + config)
//!     48    8  width (cells, u64)          56  8  height (u64)
//!     64    8  resolution_cm (f64 bits)    72  8  heading_bins (u64)
//!     80    8  max_range_cm (f64 bits)     88  8  rows (u64)
//!     96    8  payload length in bytes (u64)
//!    104   32  checksum of bytes [0, 104) followed by the payload (below)
//!    136    -  payload: cell_row as width*height u32, then rows*heading_bins u16
//! ```
//!
//! Decoding checks, in order: length, magic, version, key (stale), sizes
//! consistent with the payload length, checksum, every row index in range.
//!
//! **Checksum** (version 2): the file is local and written by this code, so
//! the checksum only has to catch damage (a flipped bit, a truncated or
//! padded file), not an adversary. Version 1 used SHA-256, which took 57 ms
//! of every run's 62 MB table load (7 % of a robotdata1 run at the default
//! parameters); this one is four lanes of `h = rotl(((h ^ w) * P), 31)` over
//! the 8-byte words (word `i` of the header, then of the payload, into lane
//! `i % 4`, a last short word zero-padded),
//! each step a bijection of `h`, so any change to one word changes its lane;
//! the byte length is folded in at the end. The cache key stays SHA-256.

use super::{NO_ROW, RangeTable, Ranges, TableBytes};
use crate::error::{Error, Result};

const MAGIC: &[u8; 8] = b"PFRTABLE";
/// Format version; also part of [`RangeTable::cache_key`].
pub(super) const VERSION: u32 = 2;
const HEADER_LEN: usize = 136;
const CHECKSUM_AT: usize = 104;

pub(super) fn encode(t: &RangeTable) -> Vec<u8> {
    let payload_len = t.cell_row.len() * 4 + t.ranges.as_slice().len() * 2;
    let mut out = Vec::with_capacity(HEADER_LEN + payload_len);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&t.key);
    for v in [
        t.width as u64,
        t.height as u64,
        t.resolution_cm.to_bits(),
        t.heading_bins as u64,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let rows = (t.ranges.as_slice().len() / t.heading_bins) as u64;
    for v in [t.max_range_cm.to_bits(), rows, payload_len as u64] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    debug_assert_eq!(out.len(), CHECKSUM_AT);
    out.extend_from_slice(&[0u8; 32]);
    for r in &t.cell_row {
        out.extend_from_slice(&r.to_le_bytes());
    }
    for r in t.ranges.as_slice() {
        out.extend_from_slice(&r.to_le_bytes());
    }
    let sum = checksum(&out[..CHECKSUM_AT], &out[HEADER_LEN..]);
    out[CHECKSUM_AT..HEADER_LEN].copy_from_slice(&sum);
    out
}

/// Decodes `bytes`; with `shared` (the owner of `bytes`) the ranges are
/// viewed in place where the CPU's byte order and their alignment allow.
pub(super) fn decode(
    bytes: &[u8],
    key: [u8; 32],
    shared: Option<&TableBytes>,
) -> Result<RangeTable> {
    if bytes.len() < HEADER_LEN {
        return Err(corrupt(format!(
            "{} bytes, shorter than the {HEADER_LEN}-byte header",
            bytes.len()
        )));
    }
    if &bytes[..8] != MAGIC {
        return Err(corrupt("bad magic: not a pf-core range table".into()));
    }
    let version = u32::from_le_bytes(take(bytes, 8));
    if version != VERSION {
        return Err(corrupt(format!(
            "format version {version}, this build reads version {VERSION}"
        )));
    }
    let found: [u8; 32] = take(bytes, 16);
    if found != key {
        return Err(Error::StaleRangeTable {
            expected: hex(&key),
            found: hex(&found),
        });
    }
    let u = |at: usize| u64::from_le_bytes(take(bytes, at));
    let (width, height, res, bins, max_range, rows, payload_len) = (
        u(48),
        u(56),
        f64::from_bits(u(64)),
        u(72),
        f64::from_bits(u(80)),
        u(88),
        u(96),
    );
    let expected_payload = width
        .checked_mul(height)
        .and_then(|c| c.checked_mul(4))
        .zip(rows.checked_mul(bins).and_then(|n| n.checked_mul(2)))
        .and_then(|(a, b)| a.checked_add(b));
    if bins == 0 || expected_payload != Some(payload_len) {
        return Err(corrupt(
            "header sizes do not match the payload length".into(),
        ));
    }
    if (bytes.len() - HEADER_LEN) as u64 != payload_len {
        return Err(corrupt(format!(
            "payload is {} bytes, header says {payload_len} (truncated or padded file)",
            bytes.len() - HEADER_LEN
        )));
    }
    let payload = &bytes[HEADER_LEN..];
    if checksum(&bytes[..CHECKSUM_AT], payload)[..] != bytes[CHECKSUM_AT..HEADER_LEN] {
        return Err(corrupt("checksum mismatch: the file is damaged".into()));
    }
    let cells = (width * height) as usize;
    let (rows_bytes, ranges_bytes) = payload.split_at(cells * 4);
    let cell_row: Vec<u32> = rows_bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if cell_row
        .iter()
        .any(|&r| r != NO_ROW && u64::from(r) >= rows)
    {
        return Err(corrupt("a cell refers to a row past the end".into()));
    }
    let in_place =
        cfg!(target_endian = "little") && bytemuck::try_cast_slice::<u8, u16>(ranges_bytes).is_ok();
    let ranges = match shared {
        Some(owner) if in_place => Ranges::Shared {
            bytes: owner.clone(),
            start: HEADER_LEN + cells * 4,
            len: ranges_bytes.len() / 2,
        },
        _ => Ranges::Owned(
            ranges_bytes
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ),
    };
    if !(res.is_finite() && res > 0.0 && max_range.is_finite()) {
        return Err(corrupt("bad resolution or max range in header".into()));
    }
    Ok(RangeTable {
        width: width as usize,
        height: height as usize,
        resolution_cm: res,
        heading_bins: bins as usize,
        max_range_cm: max_range,
        key,
        cell_row,
        ranges,
    })
}

fn checksum(header: &[u8], payload: &[u8]) -> [u8; 32] {
    const P: u64 = 0x9e37_79b9_7f4a_7c15;
    let step = |h: u64, w: &[u8]| {
        let mut word = [0u8; 8];
        word[..w.len()].copy_from_slice(w);
        ((h ^ u64::from_le_bytes(word)).wrapping_mul(P)).rotate_left(31)
    };
    let mut lanes = [
        0x243f_6a88_85a3_08d3u64,
        0x1319_8a2e_0370_7344,
        0xa409_3822_299f_31d0,
        0x082e_fa98_ec4e_6c89,
    ];
    for part in [header, payload] {
        // Four independent chains: 32 bytes per step.
        let blocks = part.chunks_exact(32);
        let tail = blocks.remainder();
        let [mut a, mut b, mut c, mut d] = lanes;
        for blk in blocks {
            a = step(a, &blk[..8]);
            b = step(b, &blk[8..16]);
            c = step(c, &blk[16..24]);
            d = step(d, &blk[24..]);
        }
        lanes = [a, b, c, d];
        for (lane, w) in lanes.iter_mut().zip(tail.chunks(8)) {
            *lane = step(*lane, w);
        }
    }
    let len = (header.len() + payload.len()) as u64;
    let mut out = [0u8; 32];
    for (o, h) in out.chunks_exact_mut(8).zip(lanes) {
        let mut z = h ^ len;
        z = (z ^ (z >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
        z ^= z >> 33;
        o.copy_from_slice(&z.to_le_bytes());
    }
    out
}

fn take<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&bytes[at..at + N]);
    a
}

fn corrupt(reason: String) -> Error {
    Error::CorruptRangeTable { reason }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::range_table::RangeTableConfig;
    use crate::range_table::tests::room;

    fn table() -> RangeTable {
        RangeTable::build(&room(), &RangeTableConfig::from_params(&Params::default()))
    }

    #[test]
    fn roundtrip() {
        let t = table();
        let b = t.to_bytes();
        assert_eq!(
            b.len(),
            HEADER_LEN + 40 * 30 * 4 + t.covered_cells() * 360 * 2
        );
        assert_eq!(RangeTable::from_bytes(&b, t.key()).unwrap(), t);
    }

    /// Bytes in an 8-aligned buffer, as a memory-mapped file has them.
    struct Aligned(Vec<u64>, usize);

    impl AsRef<[u8]> for Aligned {
        fn as_ref(&self) -> &[u8] {
            &bytemuck::cast_slice(&self.0)[..self.1]
        }
    }

    fn shared(b: &[u8]) -> TableBytes {
        let mut words = vec![0u64; b.len().div_ceil(8)];
        bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..b.len()].copy_from_slice(b);
        std::sync::Arc::new(Aligned(words, b.len()))
    }

    #[test]
    fn shared_bytes_give_the_same_table_read_in_place() {
        let t = table();
        let b = t.to_bytes();
        let s = RangeTable::from_shared_bytes(shared(&b), t.key()).unwrap();
        assert_eq!(s.is_shared(), cfg!(target_endian = "little"));
        assert!(!t.is_shared());
        assert_eq!(s, t);
        assert_eq!(s.to_bytes(), b);
        assert_eq!(s.memory_bytes(), t.memory_bytes());
        // The same checks: a flipped bit anywhere, a cut file.
        for at in [9, 50, HEADER_LEN, b.len() - 1] {
            let mut c = b.clone();
            c[at] ^= 0x10;
            let e = RangeTable::from_shared_bytes(shared(&c), t.key()).unwrap_err();
            assert!(e.is_cache_rejection(), "offset {at}: {e}");
        }
        assert!(RangeTable::from_shared_bytes(shared(&b[..b.len() - 1]), t.key()).is_err());
    }

    #[test]
    fn stale_key_is_rejected() {
        let t = table();
        let mut other = t.key();
        other[0] ^= 1;
        let e = RangeTable::from_bytes(&t.to_bytes(), other).unwrap_err();
        assert!(matches!(e, Error::StaleRangeTable { .. }), "{e}");
        assert!(e.is_cache_rejection());
    }

    #[test]
    fn corruption_is_detected_anywhere() {
        let t = table();
        let b = t.to_bytes();
        // Flip one bit at a spread of offsets (header fields, row map, ranges).
        for at in [
            0,
            9,
            50,
            70,
            90,
            100,
            110,
            HEADER_LEN,
            HEADER_LEN + 1000,
            b.len() - 1,
        ] {
            let mut c = b.clone();
            c[at] ^= 0x10;
            let e = RangeTable::from_bytes(&c, t.key()).unwrap_err();
            assert!(e.is_cache_rejection(), "offset {at}: {e}");
        }
        for len in [0, 7, HEADER_LEN - 1, HEADER_LEN, b.len() - 1] {
            assert!(
                RangeTable::from_bytes(&b[..len], t.key()).is_err(),
                "truncated to {len}"
            );
        }
        let mut padded = b.clone();
        padded.push(0);
        assert!(RangeTable::from_bytes(&padded, t.key()).is_err());
    }
}
