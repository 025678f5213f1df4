//! Fuzz target: arbitrary bytes as a ROS1 bag, through the public reader API.
//!
//! The bytes are written to a per-process temporary file (the reader works on files, as it
//! streams), then opened with `source::open`-equivalent `RealSenseBag::open` and drained; the
//! container-level `BagReader` is drained as well, so damage the RealSense layer would reject
//! early still reaches the chunk/record parser. Any panic, overflow or unbounded allocation
//! is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use manipulens::source::fuzzing::parse_bag_bytes;

fuzz_target!(|data: &[u8]| {
    let _ = parse_bag_bytes(data);
});
