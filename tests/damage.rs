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

/// Flips per reader in the always-run tests; `DAMAGE_FLIPS=n` sets it (the `#[ignore]`d
/// `…_1000_flips` tests run the 1 000 the issue asks for).
fn flips() -> usize {
    std::env::var("DAMAGE_FLIPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150)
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
        } else if let Some(i) =
            (0..reference.len()).find(|&i| !delivered[i] && same_pixels(&reference[i]))
        {
            delivered[i] = true;
            o.renumbered += 1;
            if std::env::var_os("DAMAGE_VERBOSE").is_some() {
                eprintln!(
                    "renumbered: {:?} {:?} was {:?} {:?}",
                    f.numbers, f.times, reference[i].numbers, reference[i].times
                );
            }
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
    /// The byte holds what the whole capture is read through (a database's header and
    /// schema): at most this many frames, or none at all with an error.
    Whole(usize),
    /// The byte holds part of the recording's description (calibration, streams), which
    /// exists once: at most this many frames, or, when the description did not survive, the
    /// whole capture with an error that says so.
    Description(usize),
}

/// Flips one byte at `n` seeded positions of `original` (a file with extension `ext`)
/// and checks each copy against the intact frames: no spurious frame, and no more frames
/// lost than `bound(offset)` allows for a flip at `offset`.
fn flip_n(
    name: &str,
    original: &Path,
    ext: &str,
    seed: u64,
    n: usize,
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
    for k in 0..n {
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
        assert_eq!(
            o.spurious, 0,
            "{what}: frames that are not the recording's: {got:?}"
        );
        assert!(got.indices_in_order, "{what}: frame indices out of order");
        let description_lost = got
            .error
            .as_deref()
            .is_some_and(|e| e.contains("description is damaged"));
        let allowed = match bound(at) {
            Bound::Frames(n) => o.lost <= n,
            Bound::Description(n) => o.lost <= n || (description_lost && o.intact == 0),
            Bound::Whole(n) => o.lost <= n || (got.error.is_some() && o.intact == 0),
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
            eprintln!(
                "{what}: unreported {o:?} lost={:?} damage={:?}",
                got.lost, got.damage
            );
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
    sdk_bag_flips(flips());
}

/// [`one_flipped_byte_of_an_sdk_bag_costs_at_most_two_frames`] with the 1 000 flips.
#[test]
#[ignore = "long: 1 000 parses of a 30-frame 640x480 bag"]
fn sdk_bag_1000_flips() {
    sdk_bag_flips(1000);
}

fn sdk_bag_flips(n: usize) {
    let path = fixture("d435_scene_640x480_30f_lz4.bag");
    let described = description_chunks(&path);
    assert!(
        !described.is_empty() && described.len() <= 3,
        "{described:?}"
    );
    let r = flip_n("SDK bag 640x480", &path, "bag", 0x5eed_0001, n, |at| {
        let at = at as u64;
        if described.iter().any(|&(a, b)| a <= at && at < b) {
            Bound::Description(2)
        } else {
            Bound::Frames(2)
        }
    });
    assert!(
        n < 100 || r.histogram.contains_key(&1),
        "some flips must cost a frame: {r}"
    );
    // The description is a few kilobytes of compressed data at the start.
    assert!(r.description_lost * 50 <= r.flips, "{r}");
}

/// Which rows of a SQLite database's table have bytes on each page: the table's b-tree walked
/// from `root` (interior pages hold keys only; a leaf cell's row, and the overflow pages its
/// payload runs on to). Pages not listed hold no row of the table.
fn rows_by_page(db: &[u8], root: u32) -> BTreeMap<u32, Vec<i64>> {
    let page_size = match u16::from_be_bytes([db[16], db[17]]) {
        1 => 65536,
        n => usize::from(n),
    };
    let usable = page_size - usize::from(db[20]);
    let page = |n: u32| &db[(n as usize - 1) * page_size..n as usize * page_size];
    let be16 = |b: &[u8], at: usize| usize::from(u16::from_be_bytes([b[at], b[at + 1]]));
    let be32 = |b: &[u8], at: usize| u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
    let varint = |b: &[u8], at: &mut usize| {
        let mut v: u64 = 0;
        for i in 0..9 {
            let c = b[*at];
            *at += 1;
            if i == 8 {
                return (v << 8) | u64::from(c);
            }
            v = (v << 7) | u64::from(c & 0x7f);
            if c & 0x80 == 0 {
                break;
            }
        }
        v
    };
    let mut out: BTreeMap<u32, Vec<i64>> = BTreeMap::new();
    let mut todo = vec![root];
    while let Some(n) = todo.pop() {
        let p = page(n);
        let h = if n == 1 { 100 } else { 0 };
        let cells = be16(p, h + 3);
        match p[h] {
            0x05 => {
                todo.push(be32(p, h + 8));
                for c in 0..cells {
                    todo.push(be32(p, be16(p, h + 12 + 2 * c)));
                }
            }
            0x0d => {
                for c in 0..cells {
                    let mut at = be16(p, h + 8 + 2 * c);
                    let len = varint(p, &mut at) as usize;
                    let rowid = varint(p, &mut at) as i64;
                    out.entry(n).or_default().push(rowid);
                    // The local part of the payload (the file format's rule).
                    let x = usable - 35;
                    if len <= x {
                        continue;
                    }
                    let m = (usable - 12) * 32 / 255 - 23;
                    let k = m + (len - m) % (usable - 4);
                    let local = if k <= x { k } else { m };
                    let mut next = be32(p, at + local);
                    while next != 0 {
                        out.entry(next).or_default().push(rowid);
                        next = be32(page(next), 0);
                    }
                }
            }
            other => panic!("page {n}: not a table b-tree page ({other:#04x})"),
        }
    }
    out
}

/// The SDK's `.db3` (15 frames at 640×480, PNG images, 4 KiB pages; most images run over
/// several overflow pages): one flipped byte costs at most the frames whose image rows have
/// bytes on the damaged page; a page of the index, the table's interior page or a free page
/// costs none (SQLite's recovery rebuilds what they held). The database header and schema
/// (page 1) and the topics table are what the rest is read through: damage there may cost
/// the whole capture, with an error.
#[test]
fn one_flipped_byte_of_an_sdk_db3_costs_at_most_the_rows_of_its_page() {
    sdk_db3_flips(flips());
}

/// [`one_flipped_byte_of_an_sdk_db3_costs_at_most_the_rows_of_its_page`] with the issue's
/// 1 000 flips.
#[test]
#[ignore = "long: 1 000 parses and recoveries of a 15-frame 640x480 database"]
fn sdk_db3_1000_flips() {
    sdk_db3_flips(1000);
}

fn sdk_db3_flips(n: usize) {
    let path = fixture("dev_D1_c2_h369_first15.db3");
    let bytes = std::fs::read(&path).expect("fixture");
    let conn =
        rusqlite::Connection::open_with_flags(&path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .expect("opens");
    let root = |name: &str| -> u32 {
        conn.query_row(
            "SELECT rootpage FROM sqlite_master WHERE name = ?1",
            [name],
            |r| r.get(0),
        )
        .expect("root page")
    };
    let (messages, topics) = (root("messages"), root("topics"));
    // Row id → what its topic is to a frame.
    let mut kind: BTreeMap<i64, Row> = BTreeMap::new();
    let mut stmt = conn
        .prepare("SELECT m.id, t.name FROM messages m JOIN topics t ON t.id = m.topic_id")
        .expect("query");
    let rows = stmt
        .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))
        .expect("rows");
    for row in rows {
        let (id, topic) = row.expect("row");
        let k = if topic.contains("/image/data") || topic.ends_with("/image/metadata") {
            Row::Image
        } else if topic.contains("/imu/") || topic.ends_with("/image/camera_info") {
            Row::Other
        } else {
            Row::Description
        };
        kind.insert(id, k);
    }
    let by_page = rows_by_page(&bytes, messages);
    let topic_pages: Vec<u32> = rows_by_page(&bytes, topics).into_keys().collect();
    let page_size = 4096;
    let r = flip_n("SDK db3 640x480", &path, "db3", 0x5eed_0002, n, |at| {
        let page = (at / page_size) as u32 + 1;
        if page == 1 || topic_pages.contains(&page) {
            return Bound::Whole(0);
        }
        let rows = by_page.get(&page).map_or(&[][..], Vec::as_slice);
        let images = rows.iter().filter(|id| kind[id] == Row::Image).count();
        if rows.iter().any(|id| kind[id] == Row::Description) {
            Bound::Description(images)
        } else {
            Bound::Frames(images)
        }
    });
    assert!(r.flips == n, "{r}");
}

/// What a row of the SDK's `.db3` is to the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Row {
    /// An image or its metadata: losing it costs that frame.
    Image,
    /// The recording's description (streams, calibration), once.
    Description,
    /// Motion samples and per-frame camera info: no frame depends on them.
    Other,
}

/// A realsense-ros MCAP bag (30 frames of 64×48, rgb8 and aligned 16UC1, zstd chunks of
/// about one frame, as `mcap`'s writer makes them): one flipped byte costs at most the frames
/// whose images were in the damaged chunk; outside chunks (message indexes, the summary, the
/// footer) none.
#[test]
fn one_flipped_byte_of_a_driver_mcap_costs_at_most_its_chunks_frames() {
    driver_mcap_flips(flips());
}

/// [`one_flipped_byte_of_a_driver_mcap_costs_at_most_its_chunks_frames`] with the issue's
/// 1 000 flips.
#[test]
#[ignore = "long: 1 000 parses of a 30-frame bag"]
fn driver_mcap_1000_flips() {
    driver_mcap_flips(1000);
}

fn driver_mcap_flips(n: usize) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("driver.mcap");
    let msgs = drv::messages_sized(30, 64, 48);
    // About one frame's messages per chunk (its two images are 9 KiB and 6 KiB).
    drv::write_mcap(&path, &msgs, Some(16 << 10));
    let bytes = std::fs::read(&path).expect("written");
    // Message sequence (log time in ms) → the frame its image belongs to.
    let mut frame_of: Vec<Option<u32>> = Vec::new();
    let mut images: BTreeMap<&str, u32> = BTreeMap::new();
    for (topic, _, _) in &msgs {
        let image = topic.ends_with("/image_raw");
        frame_of.push(image.then(|| {
            let k = images.entry(topic).or_default();
            *k += 1;
            *k - 1
        }));
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("summary reads")
        .expect("summary");
    let chunks: Vec<(u64, u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let (a, b) = (
                c.message_start_time / 1_000_000,
                c.message_end_time / 1_000_000,
            );
            let frames: std::collections::BTreeSet<u32> = (a..=b)
                .filter_map(|seq| frame_of.get(seq as usize).copied().flatten())
                .collect();
            (
                c.chunk_start_offset,
                c.chunk_start_offset + c.chunk_length,
                frames.len(),
            )
        })
        .collect();
    assert!(chunks.len() >= 20, "{} chunks", chunks.len());
    let r = flip_n("driver MCAP 64x48", &path, "mcap", 0x5eed_0003, n, |at| {
        let at = at as u64;
        match chunks.iter().find(|&&(a, b, _)| a <= at && at < b) {
            // The first chunk also declares the channels and holds the calibration.
            Some(&(a, _, frames)) if a == chunks[0].0 => Bound::Description(frames),
            Some(&(_, _, frames)) => Bound::Frames(frames),
            None => Bound::Frames(0),
        }
    });
    assert!(r.flips == n, "{r}");
}

/// Writes the small realsense-ros bags the `db3` and `mcap` fuzz targets start from
/// (`fuzz/seeds/`); run it after changing the generator.
#[test]
#[ignore = "writes fuzz/seeds"]
fn write_fuzz_seeds() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    for d in ["db3", "mcap"] {
        std::fs::create_dir_all(root.join(d)).expect("seed folder");
    }
    let msgs = drv::messages_sized(3, 8, 6);
    drv::write_mcap(&root.join("mcap/driver_3f.mcap"), &msgs, Some(1 << 10));
    let db = root.join("db3/driver_3f.db3");
    let _ = std::fs::remove_file(&db);
    drv::write_db3(&db, &msgs);
}
