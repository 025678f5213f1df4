//! Whole `assess` pipeline against the bare pose model on the same frames (issue
//! "throughput": whole run ≥ 80 % of the bare model's frames/s, ≤ 5 ms of non-model CPU per
//! frame, with JPEG colour and depth logged).
//!
//! `cargo bench --bench pipeline [-- capture.bag]` (default: the bundled sample;
//! `MANIPULENS_BENCH_ARM_FIT=rays` for the first arm estimator, `MANIPULENS_BENCH_THREADS=N`
//! for `assess --threads N`, `MANIPULENS_BENCH_ROUNDS`). Both runs use a fresh BlazePose
//! instance, so both pay the first-frame acquisition once.
//!
//! Per round it prints the bare model (frames/s, CPU per frame) and the whole run (frames/s,
//! CPU per frame), and two readings of the non-model CPU:
//! * `whole − bare`: the whole run's CPU per frame less the bare model's;
//! * `outside pose`: the whole run's CPU less the pose stage's: the CPU its calls took on their
//!   own thread (crop, inference, decoding) plus what ONNX Runtime's intra-op workers took
//!   meanwhile (every thread alive before and after the run but this one: the pipeline's own
//!   threads have ended by then).
//!
//! Peak memory of the command itself: `/usr/bin/time -v manipulens assess …` (this process also
//! holds the decoded frames of the bare run).
//!
//! `MANIPULENS_BENCH_ALLOCS=1` also counts the whole run's heap allocations (all, and those of
//! 64 KiB or more, with their bytes) per frame; counting costs a little CPU, so the timings of
//! such a run are not the ones to report.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::time::Instant;

use manipulens::assess::{AssessOptions, Direction};
use manipulens::pipeline::{self, AssessConfig, ImageLogging, StopFlag};
use manipulens::pose::{BlazePose, Person, PoseError, PoseModel, RgbImage};
use manipulens::source;

/// The system allocator, counting allocations while [`COUNTING`] is set.
struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
/// Allocations (and reallocations), all sizes.
static ALLOCS: AtomicU64 = AtomicU64::new(0);
/// Allocations of [`LARGE`] bytes or more, and their bytes.
static LARGE_ALLOCS: AtomicU64 = AtomicU64::new(0);
static LARGE_BYTES: AtomicU64 = AtomicU64::new(0);
const LARGE: usize = 64 << 10;

impl Counting {
    fn count(size: usize) {
        if COUNTING.load(Relaxed) {
            ALLOCS.fetch_add(1, Relaxed);
            if size >= LARGE {
                LARGE_ALLOCS.fetch_add(1, Relaxed);
                LARGE_BYTES.fetch_add(size as u64, Relaxed);
            }
        }
    }
}

// SAFETY: every call is passed to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        Counting::count(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        Counting::count(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        Counting::count(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Process CPU time (user + system, s) from `/proc/self/stat`, in clock ticks of 1/100 s (the
/// Linux `USER_HZ`); `None` off Linux.
fn cpu_seconds() -> Option<f64> {
    stat_cpu_seconds(&std::fs::read_to_string("/proc/self/stat").ok()?)
}

/// User + system time (s) of a `/proc/…/stat` line, in clock ticks of 1/100 s.
fn stat_cpu_seconds(stat: &str) -> Option<f64> {
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// CPU time of the calling thread (s).
fn thread_cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// CPU time (s) of every live thread of this process but the calling one, from
/// `/proc/self/task/*/stat`; 0 off Linux.
fn other_threads_cpu_seconds() -> f64 {
    // SAFETY: gettid takes no arguments.
    let me = unsafe { libc::syscall(libc::SYS_gettid) }.to_string();
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    tasks
        .flatten()
        .filter(|t| t.file_name().to_str() != Some(me.as_str()))
        .filter_map(|t| std::fs::read_to_string(t.path().join("stat")).ok())
        .filter_map(|stat| stat_cpu_seconds(&stat))
        .sum()
}

/// A pose model that adds up the CPU its calls take on the calling thread.
struct Timed<M> {
    model: M,
    cpu_s: f64,
}

impl<M: PoseModel> PoseModel for Timed<M> {
    fn name(&self) -> &str {
        self.model.name()
    }
    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        let t = thread_cpu_seconds();
        let r = self.model.estimate(frame);
        self.cpu_s += thread_cpu_seconds() - t;
        r
    }
    fn reset(&mut self) {
        self.model.reset()
    }
}

/// (busy, steal) jiffies of the whole machine from `/proc/stat`: a VM's host may take the
/// cores away ("steal"), which slows a benchmark without showing in its own CPU time.
fn machine_jiffies() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let v: Vec<u64> = stat
        .lines()
        .next()?
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let total: u64 = v.iter().take(8).sum();
    Some((total, *v.get(7)?))
}

/// Runs `f`, returning (wall s, process CPU s, share of the machine's time stolen by the host).
fn measure(f: impl FnOnce()) -> (f64, f64, f64) {
    let (c0, m0) = (cpu_seconds(), machine_jiffies());
    let t = Instant::now();
    f();
    let wall = t.elapsed().as_secs_f64();
    let cpu = match (c0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    let steal = match (m0, machine_jiffies()) {
        (Some((t0, s0)), Some((t1, s1))) if t1 > t0 => (s1 - s0) as f64 / (t1 - t0) as f64,
        _ => f64::NAN,
    };
    (wall, cpu, steal)
}

fn main() {
    let capture = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/dev_D1_c2_h369.bag")
        });
    // Bare model: colour frames decoded up front, only `estimate` timed.
    let mut src = source::open(&capture).expect("capture");
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame().expect("frame") {
        frames.push((f.color.width, f.color.height, f.color.data));
    }
    let (w, h) = (frames[0].0, frames[0].1);
    // The machine may be shared (a VM with stolen time): alternate the two measurements and
    // report every round and the best of each.
    let rounds: usize = std::env::var("MANIPULENS_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let (mut best_bare, mut best_whole) = (0.0f64, 0.0f64);
    let out = std::env::temp_dir().join("manipulens-bench-pipeline.mcap");
    let config = AssessConfig {
        assess: AssessOptions {
            directions: (3..=9).map(|h| Direction::hour(h as f64)).collect(),
            ..Default::default()
        },
        images: ImageLogging::Jpeg,
        crash_safe: true,
        // MANIPULENS_BENCH_ARM_FIT=rays: the first arm estimator, for comparison.
        arm_fit: match std::env::var("MANIPULENS_BENCH_ARM_FIT").as_deref() {
            Ok("rays") => manipulens::arm::ArmFit::Rays,
            _ => manipulens::arm::ArmFit::Dense,
        },
        ..AssessConfig::new(capture.clone(), out.clone(), "blazepose-full")
    };
    let n = frames.len() as f64;
    for round in 1..=rounds {
        // The bare model at its fastest: every core, spinning (`Threads::standalone`).
        let mut model = BlazePose::bundled().expect("bundled model");
        let (wall, cpu_bare, steal_bare) = measure(|| {
            for (w, h, rgb) in &frames {
                model.estimate(RgbImage::new(*w, *h, rgb).unwrap()).unwrap();
            }
        });
        let bare = n / wall;

        let threads = match std::env::var("MANIPULENS_BENCH_THREADS") {
            Ok(n) => manipulens::runtime::Threads::pipelined_on(n.parse().expect("threads")),
            Err(_) => manipulens::runtime::Threads::pipelined(),
        };
        opencv::core::set_num_threads(1).expect("OpenCV threads");
        let mut model = Timed {
            model: BlazePose::new(manipulens::pose::BlazePoseConfig {
                threads,
                ..Default::default()
            })
            .expect("bundled model"),
            cpu_s: 0.0,
        };
        let mut frames_in = 0;
        let workers_before = other_threads_cpu_seconds();
        let count_allocs = std::env::var("MANIPULENS_BENCH_ALLOCS").is_ok_and(|v| v == "1");
        for c in [&ALLOCS, &LARGE_ALLOCS, &LARGE_BYTES] {
            c.store(0, Relaxed);
        }
        COUNTING.store(count_allocs, Relaxed);
        let (wall, cpu_whole, steal_whole) = measure(|| {
            let summary =
                pipeline::run_assess(&config, &mut model, &StopFlag::default(), &mut |_| {})
                    .expect("assess");
            frames_in = summary.frames_in;
        });
        COUNTING.store(false, Relaxed);
        let whole = frames_in as f64 / wall;
        let pose_cpu = model.cpu_s + (other_threads_cpu_seconds() - workers_before);
        let log_mb = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
        let _ = std::fs::remove_file(&out);
        let per = |s: f64| 1e3 * s / frames_in as f64;
        println!(
            "round {round}: bare BlazePose {bare:.1} frames/s ({:.1} ms CPU/frame, host steal \
             {:.0} %); whole assess (jpeg images, {} inference threads) {whole:.1} frames/s \
             ({:.1} ms CPU/frame, steal {:.0} %) = {:.0} % of bare; non-model CPU/frame: \
             whole − bare {:.1} ms, outside pose {:.1} ms (pose stage {:.1} ms); log {log_mb:.1} MB",
            1e3 * cpu_bare / n,
            100.0 * steal_bare,
            threads.intra,
            per(cpu_whole),
            100.0 * steal_whole,
            100.0 * whole / bare,
            per(cpu_whole) - 1e3 * cpu_bare / n,
            per(cpu_whole - pose_cpu),
            per(pose_cpu),
        );
        if count_allocs {
            let per_frame = |c: &AtomicU64| c.load(Relaxed) as f64 / frames_in as f64;
            println!(
                "round {round}: heap allocations per frame: {:.0} in all, {:.1} of ≥ 64 KiB \
                 ({:.2} MB)",
                per_frame(&ALLOCS),
                per_frame(&LARGE_ALLOCS),
                per_frame(&LARGE_BYTES) / 1e6
            );
        }
        best_bare = best_bare.max(bare);
        best_whole = best_whole.max(whole);
    }
    println!(
        "{} ({w}×{h}, {} frames), best of {rounds}: bare BlazePose {best_bare:.1} frames/s, \
         whole assess (jpeg images) {best_whole:.1} frames/s = {:.0} % of bare",
        capture.display(),
        frames.len(),
        100.0 * best_whole / best_bare
    );
}
