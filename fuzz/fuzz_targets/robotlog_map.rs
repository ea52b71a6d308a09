//! Map text: never panics or allocates beyond the size limit; a parsed map prints and
//! parses back to itself.
//! `cargo +nightly fuzz run robotlog_map` (from `fuzz/`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use robotlog::MapFile;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(map) = MapFile::from_reader(data, Path::new("fuzz.dat")) {
        let text = map.to_text();
        let back = MapFile::from_reader(&text[..], Path::new("again.dat")).expect("printed map parses");
        assert_eq!(back.to_text(), text);
    }
});
