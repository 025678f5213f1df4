//! Deterministic random-mutation robustness check of the ROS1 bag reader (no libFuzzer needed):
//! the fixture bag is mutated (bit flips, byte overwrites with boundary values, 32-bit length
//! fields set to huge values, truncations, chunk splices) and fed to
//! `source::fuzzing::parse_bag_bytes`; any panic fails the test with the seed that caused it.
//!
//! The default run is short; `MUTATION_ITERS=100000 MUTATION_SECONDS=600 cargo test --release
//! --test source_mutation -- --ignored --nocapture` runs the long one (stops at either limit).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use manipulens::source::fuzzing::parse_bag_bytes;

use crate::common::XorShift;

fn mutate(base: &[u8], rng: &mut XorShift) -> Vec<u8> {
    let mut m = base.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(5) {
            0 => {
                let i = rng.below(m.len());
                m[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(m.len());
                m[i] = [0u8, 0xff, 0x7f, 0x80, 1][rng.below(5)];
            }
            2 if m.len() >= 4 => {
                // Length fields: bag records are `u32 header_len, header, u32 data_len, data`.
                let i = rng.below(m.len() - 3);
                let v: u32 = [u32::MAX, 0x7fff_ffff, 0, 1 << 30, rng.next() as u32][rng.below(5)];
                m[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            3 => {
                let n = rng.below(m.len());
                m.truncate(n);
                if m.is_empty() {
                    m.push(b'#');
                }
            }
            _ => {
                // Duplicate a slice elsewhere (confuses offsets and counts).
                let a = rng.below(m.len());
                let len = rng.below(4096).min(m.len() - a);
                let piece = m[a..a + len].to_vec();
                let at = rng.below(m.len());
                m.splice(at..at, piece);
            }
        }
    }
    m
}

fn run(iters: u64, max_seconds: Option<u64>) {
    let start = std::time::Instant::now();
    let base = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/realsense/d435i_imu_424x240_5f_lz4.bag"),
    )
    .expect("fixture");
    let (clean, err) = parse_bag_bytes(&base);
    assert!(err.is_none(), "the unmutated fixture parses: {err:?}");
    assert_eq!(clean.frames, 5);
    let mut errors = 0u64;
    let mut done = 0u64;
    for seed in 1..=iters {
        if max_seconds.is_some_and(|s| start.elapsed().as_secs() >= s) {
            break;
        }
        done += 1;
        let mut rng = XorShift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
        let input = mutate(&base, &mut rng);
        let r = catch_unwind(AssertUnwindSafe(|| parse_bag_bytes(&input)));
        match r {
            Ok((_, Some(e))) => {
                errors += 1;
                // Errors must name a file.
                assert!(
                    e.to_string().contains("manipulens-bytes-"),
                    "seed {seed}: {e}"
                );
            }
            Ok((_, None)) => {}
            Err(_) => panic!("seed {seed}: the reader panicked"),
        }
    }
    eprintln!(
        "{done} mutated inputs in {:.0} s, {errors} rejected with an error, no panic",
        start.elapsed().as_secs_f64()
    );
}

#[test]
fn mutated_bags_never_panic_short() {
    run(40, None);
}

#[test]
#[ignore = "long run; set MUTATION_ITERS"]
fn mutated_bags_never_panic_long() {
    let iters = std::env::var("MUTATION_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000);
    let secs = std::env::var("MUTATION_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok());
    run(iters, secs);
}
