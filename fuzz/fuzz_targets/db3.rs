//! Fuzz target: arbitrary bytes as a rosbag2 `.db3` (SQLite), through the public reader API.
//!
//! The bytes go to a temporary file and are opened as `source::open` opens a file (by
//! content: the SDK reader or the realsense-ros one, by the topics), drained frame by frame
//! and summarised as `inspect` does. Seed it with small databases (fuzz/seeds/db3), which
//! libFuzzer then damages: most random bytes are not SQLite. Any panic, hang or unbounded
//! allocation is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use manipulens::source::fuzzing::parse_capture_bytes;

fuzz_target!(|data: &[u8]| {
    let _ = parse_capture_bytes(data, "db3");
});
