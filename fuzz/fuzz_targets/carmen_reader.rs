//! A whole CARMEN log, strict and lenient: never panics; times never decrease; the kept
//! lines rebuild the text when nothing was skipped.
//! `cargo +nightly fuzz run carmen_reader` (from `fuzz/`).
#![no_main]

use carmen::{LogReader, ReadOptions};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let lenient = ReadOptions { lenient: true, ..ReadOptions::default() };
    for options in [ReadOptions::default(), lenient] {
        let mut reader =
            LogReader::from_reader(Box::new(std::io::Cursor::new(data.to_vec())), Path::new("fuzz.log"), options);
        let mut out: Vec<u8> = Vec::new();
        let mut failed = false;
        let mut last_time = f64::NEG_INFINITY;
        loop {
            match reader.next_entry() {
                Ok(Some(entry)) => {
                    assert!(entry.time_secs >= last_time, "time went back");
                    last_time = entry.time_secs;
                    out.extend_from_slice(entry.text.as_bytes());
                    out.push(b'\n');
                }
                Ok(None) => break,
                Err(_) => {
                    failed = true;
                    break;
                }
            }
        }
        if !reader.file().ends_with_newline() {
            out.pop();
        }
        if !failed && reader.file().summary().skipped_lines == 0 {
            assert_eq!(out, data);
        }
    }
});
