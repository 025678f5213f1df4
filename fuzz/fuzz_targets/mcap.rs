//! Fuzz target: arbitrary bytes as an MCAP realsense-ros bag, through the public reader API.
//!
//! The bytes go to a temporary file, are opened as `source::open` opens a file, drained frame
//! by frame (the MCAP walker reads past damaged records and chunks) and summarised as
//! `inspect` does. Seed it with small bags (fuzz/seeds/mcap). Any panic, hang or unbounded
//! allocation is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use manipulens::source::fuzzing::parse_capture_bytes;

fuzz_target!(|data: &[u8]| {
    let _ = parse_capture_bytes(data, "mcap");
});
