//! One robotlog line: never panics, whatever parses prints canonically to a line that
//! parses back to the same record, and a line the canonical test accepts is exactly the
//! canonical print (the converter leaves such lines out of its MCAP).
//! `cargo +nightly fuzz run robotlog_line` (from `fuzz/`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(line) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(record) = robotlog::parse_line(line) {
        let canonical = record.to_canonical();
        let back = robotlog::parse_line(&canonical).expect("canonical text parses");
        // Printing rounds to six decimals, so compare the canonical texts.
        assert_eq!(back.to_canonical(), canonical);
        if record.is_canonical_text(line) {
            assert_eq!(canonical, line, "judged canonical but prints differently");
        }
    }
});
