//! Reading past damage: one flipped byte of a recording costs only the frames the damaged
//! chunk, page or record held, for every reader (SDK `.bag`, SDK `.db3`, realsense-ros MCAP).
//!
//! Where the expectations come from: the frames of the intact file, read by the same reader,
//! are the reference; a damaged copy must deliver each of them intact (pixels and frame
//! numbers) or lose it, never deliver a frame whose pixels are not one of them, and never
//! lose more frames than the file's own structure puts into one damaged part (the SDK's
//! chunking: one image per chunk at 640×480; one frame per MCAP chunk as written here; the
//! rows of one SQLite page). Positions and values of the flips are drawn from a fixed seed,
//! and every parse runs against a time limit, so a hang is a failure too. Set
//! `DAMAGE_FLIPS=n` for more flips and run with `--nocapture` for the distribution.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use manipulens::source::damage::DamagedRange;
use manipulens::source::{self, RgbdFrame};

use crate::common::XorShift;
use crate::source_ros2_driver as drv;

/// Flips per reader (at least the 1 000 the issue asks for).
fn flips() -> usize {
    std::env::var("DAMAGE_FLIPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// Longest one parse of a damaged copy may take (the intact ones take well under a second).
const PARSE_LIMIT: Duration = Duration::from_secs(60);

/// A frame as compared: its numbers, timestamps and pixels.
#[derive(Debug, Clone, PartialEq)]
struct Seen {
    numbers: (u64, u64),
    times: (f64, f64),
    color: Vec<u8>,
    depth: Vec<u16>,
}

impl Seen {
    fn of(f: &RgbdFrame) -> Self {
        Seen {
            numbers: (f.color_frame_number, f.depth_frame_number),
            times: (f.color_timestamp_ms, f.depth_timestamp_ms),
            color: f.color.data.clone(),
            depth: f.depth.data.clone(),
        }
    }
}

/// What a reader made of a file.
#[derive(Debug, Default)]
struct Read {
    frames: Vec<Seen>,
    /// Frames handed on as lost (their frame numbers).
    lost: Vec<(u64, u64)>,
    /// Output indices were 0, 1, 2 … without a gap.
    indices_in_order: bool,
    error: Option<String>,
    damage: Vec<DamagedRange>,
}

fn read(path: &Path) -> Read {
    let mut r = Read {
        indices_in_order: true,
        ..Read::default()
    };
    let mut s = match source::open(path) {
        Ok(s) => s,
        Err(e) => {
            r.error = Some(e.to_string());
            return r;
        }
    };
    let mut next = 0;
    loop {
        match s.next_frame() {
            Ok(Some(f)) => {
                r.indices_in_order &= f.index == next;
                next += 1;
                if f.lost.is_some() {
                    r.lost.push((f.color_frame_number, f.depth_frame_number));
                } else {
                    r.frames.push(Seen::of(&f));
                }
            }
            Ok(None) => break,
            Err(e) => {
                r.error = Some(e.to_string());
                break;
            }
        }
    }
    r.damage = s.damage();
    r
}

/// A damaged copy's frames against the intact file's.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct Outcome {
    /// Reference frames delivered with their pixels and numbers.
    intact: usize,
    /// Reference frames delivered with their pixels but other numbers or timestamps (a
    /// flipped digit of a frame number the container has no check for).
    renumbered: usize,
    /// Reference frames not delivered.
    lost: usize,
    /// Lost reference frames handed on as lost, with their frame numbers.
    reported: usize,
    /// Frames delivered whose pixels are no reference frame's.
    spurious: usize,
}

fn compare(reference: &[Seen], got: &Read) -> Outcome {
    let mut o = Outcome::default();
    let mut delivered = vec![false; reference.len()];
    for f in &got.frames {
        let same_pixels = |r: &Seen| r.color == f.color && r.depth == f.depth;
        if let Some(i) = reference
            .iter()
            .position(|r| r.numbers == f.numbers && r.times == f.times && same_pixels(r))
            .filter(|&i| !delivered[i])
        {
            delivered[i] = true;
            o.intact += 1;
        } else if let Some(i) = (0..reference.len()).find(|&i| !delivered[i] && same_pixels(&reference[i]))
        {
            delivered[i] = true;
            o.renumbered += 1;
        } else {
            o.spurious += 1;
        }
    }
    for (r, _) in reference.iter().zip(&delivered).filter(|(_, d)| !**d) {
        o.lost += 1;
        o.reported += usize::from(got.lost.contains(&r.numbers));
    }
    o
}

/// Parses `path` on a thread of its own, within [`PARSE_LIMIT`].
fn read_in_time(path: PathBuf, what: &str) -> Read {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(read(&path));
    });
    match rx.recv_timeout(PARSE_LIMIT) {
        Ok(r) => r,
        Err(_) => panic!("{what}: no result within {PARSE_LIMIT:?} (a hang?)"),
    }
}

/// The distribution of frames lost over the flips.
#[derive(Debug, Default)]
struct Report {
    histogram: BTreeMap<usize, usize>,
    unreported: usize,
    renumbered: usize,
    errors: usize,
    /// Flips that left the recording without its description (and so unreadable).
    description_lost: usize,
    flips: usize,
    slowest: Duration,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let h: Vec<String> = self
            .histogram
            .iter()
            .map(|(lost, n)| format!("{lost} lost: {n}"))
            .collect();
        write!(
            f,
            "{} flips; frames lost per flip: {}; lost but not reported as lost: {}; \
             delivered renumbered: {}; ended in an error: {} (of which the description was \
             lost: {}); slowest parse {:.0} ms",
            self.flips,
            h.join(", "),
            self.unreported,
            self.renumbered,
            self.errors,
            self.description_lost,
            self.slowest.as_secs_f64() * 1000.0
        )
    }
}

/// What a flip at a byte may cost.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Bound {
    /// At most this many frames.
    Frames(usize),
    /// The byte holds part of the recording's description (calibration, streams), which
    /// exists once: at most this many frames, or, when the description did not survive, the
    /// whole capture with an error that says so.
    Description(usize),
}

/// Flips one byte at `flips` seeded positions of `original` (a file with extension `ext`)
/// and checks each copy against the intact frames: no spurious frame, and no more frames
/// lost than `bound(offset)` allows for a flip at `offset`.
fn flip_each(
    name: &str,
    original: &Path,
    ext: &str,
    seed: u64,
    bound: impl Fn(usize) -> Bound,
) -> Report {
    let bytes = std::fs::read(original).expect("fixture");
    let clean = read(original);
    assert!(
        clean.error.is_none() && clean.damage.is_empty() && clean.lost.is_empty(),
        "{name}: the intact file reads cleanly: {:?} {:?}",
        clean.error,
        clean.damage
    );
    let reference = clean.frames;
    let dir = tempfile::tempdir().expect("tempdir");
    let mut rng = XorShift(seed);
    let mut report = Report::default();
    for k in 0..flips() {
        let at = rng.below(bytes.len());
        let xor = 1 + rng.below(255) as u8;
        let mut b = bytes.clone();
        b[at] ^= xor;
        let p = dir.path().join(format!("flip{k}.{ext}"));
        std::fs::write(&p, &b).expect("write");
        let what = format!("{name}: flip {k} (byte {at} ^= {xor:#04x})");
        let t0 = Instant::now();
        let got = read_in_time(p.clone(), &what);
        report.slowest = report.slowest.max(t0.elapsed());
        let o = compare(&reference, &got);
        assert_eq!(o.spurious, 0, "{what}: frames that are not the recording's: {got:?}");
        assert!(got.indices_in_order, "{what}: frame indices out of order");
        let description_lost = got
            .error
            .as_deref()
            .is_some_and(|e| e.contains("description is damaged"));
        let allowed = match bound(at) {
            Bound::Frames(n) => o.lost <= n,
            Bound::Description(n) => o.lost <= n || (description_lost && o.intact == 0),
        };
        assert!(
            allowed,
            "{what}: {} frames lost ({:?} allowed): {o:?}; error {:?}; damage {:?}",
            o.lost,
            bound(at),
            got.error,
            got.damage
        );
        report.description_lost += usize::from(description_lost);
        *report.histogram.entry(o.lost).or_default() += 1;
        report.unreported += o.lost - o.reported;
        if o.lost > o.reported && std::env::var_os("DAMAGE_VERBOSE").is_some() {
            eprintln!("{what}: unreported {o:?} lost={:?} damage={:?}", got.lost, got.damage);
        }
        report.renumbered += o.renumbered;
        report.errors += usize::from(got.error.is_some());
        report.flips += 1;
        let _ = std::fs::remove_file(&p);
    }
    eprintln!("{name}: {report}");
    report
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense")
        .join(name)
}

/// The byte ranges of the chunks of an SDK bag that hold its description (every message
/// that is not a frame or a motion sample), from the intact file.
fn description_chunks(path: &Path) -> Vec<(u64, u64)> {
    let mut r = manipulens::source::rosbag1::BagReader::open(path).expect("opens");
    let mut out: Vec<(u64, u64)> = Vec::new();
    while let Some(m) = r.next_message().expect("intact") {
        let topic = m.connection.map(|c| c.topic.clone()).unwrap_or_default();
        let frame = topic.ends_with("/image/data")
            || topic.ends_with("/imu/data")
            || topic.ends_with("/metadata");
        let range = r.message_range();
        if !frame && !out.contains(&range) {
            out.push(range);
        }
    }
    out
}

/// The SDK's ROS1 bag at 640×480: each chunk holds about one colour or one depth image
/// (its 768 KiB threshold is below one 640×480 colour image), so a damaged chunk costs at
/// most the two frames whose images it held. The description (streams, calibration) is in
/// the first two chunks, once.
#[test]
fn one_flipped_byte_of_an_sdk_bag_costs_at_most_two_frames() {
    let path = fixture("d435_scene_640x480_30f_lz4.bag");
    let described = description_chunks(&path);
    assert!(!described.is_empty() && described.len() <= 3, "{described:?}");
    let r = flip_each("SDK bag 640x480", &path, "bag", 0x5eed_0001, |at| {
        let at = at as u64;
        if described.iter().any(|&(a, b)| a <= at && at < b) {
            Bound::Description(2)
        } else {
            Bound::Frames(2)
        }
    });
    assert!(r.histogram.get(&1).is_some(), "some flips must cost a frame: {r}");
    // The description is a few kilobytes of compressed data at the start.
    assert!(r.description_lost * 50 <= r.flips, "{r}");
}
