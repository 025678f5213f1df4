//! Reads every frame of a capture and prints pairs per second (wall clock), for comparing the
//! readers with `scripts/bench_pyrealsense2.py`. Usage: `source_throughput CAPTURE [repeats]`.

use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = std::path::PathBuf::from(
        args.next()
            .ok_or_else(|| anyhow::anyhow!("usage: source_throughput CAPTURE [repeats]"))?,
    );
    let repeats: usize = args.next().map_or(Ok(5), |s| s.parse())?;
    let mut best = f64::INFINITY;
    let mut pairs = 0u64;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let mut s = manipulens::source::open(&path)?;
        let mut n = 0u64;
        let mut touch = 0u64;
        while let Some(f) = s.next_frame()? {
            // Touch the pixels so nothing can be skipped.
            touch = touch.wrapping_add(u64::from(f.color.data[f.color.data.len() / 2]));
            touch = touch.wrapping_add(u64::from(f.depth.data[f.depth.data.len() / 2]));
            n += 1;
        }
        let dt = t0.elapsed().as_secs_f64();
        println!("{n} pairs in {dt:.3} s (checksum {touch})");
        best = best.min(dt);
        pairs = n;
    }
    println!("best: {:.1} pairs/s", pairs as f64 / best);
    Ok(())
}
