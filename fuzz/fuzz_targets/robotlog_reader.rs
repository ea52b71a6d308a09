//! A whole log, strict and lenient: never panics; the kept lines rebuild the text when
//! nothing was skipped.
//! `cargo +nightly fuzz run robotlog_reader` (from `fuzz/`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use robotlog::{LogReader, LogWriter, ReadOptions};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    for options in [ReadOptions::default(), ReadOptions::lenient()] {
        let mut reader =
            LogReader::from_reader(Box::new(std::io::Cursor::new(data.to_vec())), Path::new("fuzz.log"), options);
        let mut writer = LogWriter::new(Vec::new(), Path::new("out.log"));
        let mut failed = false;
        loop {
            match reader.next_entry() {
                Ok(Some(entry)) => writer.write_line(&entry.text).expect("a line has no newline"),
                Ok(None) => break,
                Err(_) => {
                    failed = true;
                    break;
                }
            }
        }
        let out = writer.finish(reader.ends_with_newline()).expect("writing to memory");
        if !failed && reader.summary().skipped_lines == 0 {
            assert_eq!(out, data);
        }
    }
});
