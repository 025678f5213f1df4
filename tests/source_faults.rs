//! Damaged captures: truncations, flipped bytes, absurd size claims, missing streams and
//! unknown encodings must give one clear error naming the file — never a panic or a huge
//! allocation — and a truncated file still yields every frame before the damage.

use std::path::{Path, PathBuf};

use manipulens::source::{self, BagError, SourceError};
use sha2::{Digest, Sha256};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense")
        .join(name)
}

fn temp_copy(tag: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mlens-faults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(format!("{tag}.bag"));
    std::fs::write(&p, bytes).expect("write");
    p
}

/// Reads a capture to the end: frame hashes and the error that ended it, if any.
fn read(path: &Path) -> (Vec<String>, Option<SourceError>) {
    let mut s = match source::open(path) {
        Ok(s) => s,
        Err(e) => return (Vec::new(), Some(e)),
    };
    let mut hashes = Vec::new();
    loop {
        match s.next_frame() {
            Ok(Some(f)) => {
                let mut h = Sha256::new();
                h.update(&f.color.data);
                h.update(f.depth.to_le_bytes());
                hashes.push(format!("{:x}", h.finalize()));
            }
            Ok(None) => return (hashes, None),
            Err(e) => {
                // After an error that ends the file, the source is finished.
                assert!(matches!(
                    s.next_frame(),
                    Ok(None) | Err(SourceError::Message { .. })
                ));
                return (hashes, Some(e));
            }
        }
    }
}

#[test]
fn truncated_bag_yields_every_frame_before_the_damage() {
    let name = "d435_scene_640x480_30f_lz4.bag";
    let bytes = std::fs::read(fixture(name)).expect("fixture");
    let (full, err) = read(&fixture(name));
    assert!(err.is_none());
    assert_eq!(full.len(), 30);
    let mut last = 0;
    for frac in [0.02, 0.2, 0.45, 0.7, 0.9, 0.975, 0.999] {
        let cut = (bytes.len() as f64 * frac) as usize;
        let p = temp_copy(&format!("cut{cut}"), &bytes[..cut]);
        let (got, err) = read(&p);
        let err = err.unwrap_or_else(|| panic!("cut at {cut}: no error"));
        let msg = err.to_string();
        assert!(
            msg.contains(&p.display().to_string()),
            "error names the file: {msg}"
        );
        assert!(msg.contains("truncated"), "cut at {cut}: {msg}");
        assert!(got.len() >= last, "more file gives no fewer frames");
        assert_eq!(
            got[..],
            full[..got.len()],
            "frames before the damage are intact"
        );
        last = got.len();
        // Roughly every frame before the cut: at most one chunk (two frames) plus the pairing
        // look-ahead is lost.
        let expect = (30.0 * frac) as usize;
        assert!(
            got.len() + 4 >= expect,
            "cut at {frac}: {} frames",
            got.len()
        );
        let _ = std::fs::remove_file(p);
    }
    assert!(last >= 28);
}

#[test]
fn chunk_claiming_four_gigabytes_is_refused() {
    let bytes = std::fs::read(fixture("d435i_imu_424x240_5f_lz4.bag")).expect("fixture");
    // Uncompressed size claim of the first chunk: nothing is allocated for it, and the
    // chunk's LZ4 frame, which carries its own checksum, is read by itself.
    let mut b = bytes.clone();
    let at = b
        .windows(5)
        .position(|w| w == b"size=")
        .expect("chunk header")
        + 5;
    b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let p = temp_copy("size4g", &b);
    let (frames, err) = read(&p);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames, read(&fixture("d435i_imu_424x240_5f_lz4.bag")).0);
    let s = source::open(&p).expect("opens");
    let damage = drain_damage(s);
    assert!(
        damage.len() == 1 && damage[0].what.contains("4294967295"),
        "{damage:?}"
    );
    // Stored data length claim of the same chunk (the u32 after its header).
    let mut b = bytes.clone();
    let hstart = at - 5 - 4; // "size=" field's length prefix
    let op_chunk = b[..hstart]
        .windows(4)
        .rposition(|w| w == b"op=\x05")
        .expect("chunk op");
    // Walk back to the record start: header length precedes the first field.
    let rec = (0..op_chunk)
        .rev()
        .find(|&i| {
            let hl = u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
            i + 4 + hl > at && hl < 200
        })
        .expect("record start");
    let hl = u32::from_le_bytes([b[rec], b[rec + 1], b[rec + 2], b[rec + 3]]) as usize;
    let dl = rec + 4 + hl;
    b[dl..dl + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let p = temp_copy("data4g", &b);
    let (_, err) = read(&p);
    let msg = err.expect("error").to_string();
    assert!(msg.contains("4294967295"), "{msg}");
}

/// Reads a capture to the end and returns the damage its reader read past.
fn drain_damage(mut s: Box<dyn source::Source>) -> Vec<source::damage::DamagedRange> {
    while let Ok(Some(_)) = s.next_frame() {}
    s.damage()
}

#[test]
fn flipped_bytes_never_panic() {
    let bytes = std::fs::read(fixture("d435i_imu_424x240_5f_lz4.bag")).expect("fixture");
    let mut detected = 0;
    for k in 0..24 {
        let mut b = bytes.clone();
        // Spread over the file, including headers, chunk data and the index.
        let at = 13 + (k * 7919 * 31) % (b.len() - 13);
        b[at] ^= 0xff;
        b[(at + 1) % bytes.len()] ^= 0x5a;
        let p = temp_copy(&format!("flip{k}"), &b);
        let (_, err) = read(&p);
        if let Some(e) = &err {
            assert!(e.to_string().contains(&p.display().to_string()), "{e}");
        }
        // Damage is read past (and reported) or ends the capture with an error.
        let damage = source::open(&p).map(drain_damage).unwrap_or_default();
        if err.is_some() || !damage.is_empty() {
            detected += 1;
        }
        let _ = std::fs::remove_file(p);
    }
    assert!(detected > 0, "some flips must be detected");
}

fn replace_all(b: &mut [u8], from: &[u8], to: &[u8]) -> usize {
    assert_eq!(from.len(), to.len());
    let mut n = 0;
    let mut i = 0;
    while i + from.len() <= b.len() {
        if &b[i..i + from.len()] == from {
            b[i..i + from.len()].copy_from_slice(to);
            n += 1;
            i += from.len();
        } else {
            i += 1;
        }
    }
    n
}

#[test]
fn missing_colour_stream_and_unknown_encoding_are_named() {
    // The uncompressed fixture has its topic names in clear text.
    let bytes = std::fs::read(fixture("d435_rot_424x240_10f_nocomp.bag")).expect("fixture");
    let mut b = bytes.clone();
    assert!(replace_all(&mut b, b"Color_0", b"Colxr_0") > 0);
    let p = temp_copy("nocolor", &b);
    match source::open(&p) {
        Err(
            e @ SourceError::MissingStream {
                stream: "colour", ..
            },
        ) => {
            assert!(e.to_string().contains("nocolor.bag"), "{e}");
        }
        other => panic!("expected missing colour stream, got {other:?}"),
    }
    let mut b = bytes.clone();
    assert!(replace_all(&mut b, b"Depth_0", b"Dxpth_0") > 0);
    let p = temp_copy("nodepth", &b);
    assert!(matches!(
        source::open(&p),
        Err(SourceError::MissingStream {
            stream: "depth",
            ..
        })
    ));
    let mut b = bytes.clone();
    assert!(replace_all(&mut b, b"bgr8", b"xyz8") > 0);
    let p = temp_copy("badenc", &b);
    match source::open(&p) {
        Err(e @ SourceError::UnknownEncoding { .. }) => {
            let m = e.to_string();
            assert!(m.contains("xyz8") && m.contains("badenc.bag"), "{m}");
        }
        other => panic!("expected unknown encoding, got {other:?}"),
    }
}

#[test]
fn unknown_formats_are_refused_by_content() {
    let p = temp_copy("notabag", b"PK\x03\x04 this is a zip file, not a capture");
    let e = source::open(&p).expect_err("refused");
    assert!(matches!(e, SourceError::UnknownFormat { .. }), "{e}");
    assert!(e.to_string().contains("notabag.bag"));
    // An empty file says so, not "unrecognised leading bytes []".
    let p = temp_copy("empty", b"");
    let e = source::open(&p).expect_err("refused").to_string();
    assert!(e.contains("empty") && e.contains("empty.bag"), "{e}");
    let p = temp_copy("oldbag", b"#ROSBAG V1.2\n....");
    let e = source::open(&p).expect_err("refused");
    assert!(e.to_string().contains("1.2"), "{e}");
    // A real bag under a misleading name is still read.
    let bytes = std::fs::read(fixture("d435i_imu_424x240_5f_lz4.bag")).expect("fixture");
    let dir = std::env::temp_dir().join(format!("mlens-faults-{}", std::process::id()));
    let p = dir.join("capture.png");
    std::fs::write(&p, &bytes).expect("write");
    assert!(source::open(&p).is_ok());
    let e = source::open(&dir.join("does-not-exist.bag")).expect_err("missing");
    assert!(matches!(e, SourceError::Io { .. }));
    let _ = BagError::NotABag { path: p };
}
