//! Checks shared by the source tests.

use std::ops::Range;
use std::path::Path;

use manipulens::source::{self, RgbdFrame};

fn read_all(path: &Path, decode: Option<Range<u64>>) -> Vec<RgbdFrame> {
    let mut s = source::open(path).expect("opens");
    if let Some(r) = decode {
        s.decode_only(r);
    }
    let mut frames = Vec::new();
    while let Some(f) = s.next_frame().expect("reads") {
        frames.push(f);
    }
    frames
}

/// With `decode_only(range)` the source delivers the same frames as without — indices,
/// timestamps, frame numbers, motion samples, image sizes and depth scale — with the pixels of
/// every frame in `range` intact, and frames outside it without pixels (a few read before their
/// pairing was decided may keep theirs). Returns how many frames came without pixels.
pub fn assert_decoding_only_keeps_every_frame(path: &Path, range: Range<u64>) -> usize {
    let full = read_all(path, None);
    let skipping = read_all(path, Some(range.clone()));
    assert_eq!(full.len(), skipping.len(), "frame count");
    assert!(
        full.len() as u64 > range.end,
        "the capture must reach past {range:?}"
    );
    let mut without = 0;
    for (a, b) in full.iter().zip(&skipping) {
        let i = a.index;
        assert!(a.pixels, "frame {i}: a full read has pixels");
        assert_eq!(b.index, i);
        assert_eq!(a.color_timestamp_ms, b.color_timestamp_ms, "frame {i}");
        assert_eq!(a.depth_timestamp_ms, b.depth_timestamp_ms, "frame {i}");
        assert_eq!(a.color_frame_number, b.color_frame_number, "frame {i}");
        assert_eq!(a.depth_frame_number, b.depth_frame_number, "frame {i}");
        assert_eq!(a.accel, b.accel, "frame {i}");
        assert_eq!(a.gyro, b.gyro, "frame {i}");
        assert_eq!(
            (a.color.width, a.color.height, a.depth.width, a.depth.height),
            (b.color.width, b.color.height, b.depth.width, b.depth.height),
            "frame {i}"
        );
        assert_eq!(a.depth.scale, b.depth.scale, "frame {i}");
        if range.contains(&i) {
            assert!(b.pixels, "frame {i} is in {range:?}");
        }
        if b.pixels {
            assert!(a.color.data == b.color.data, "frame {i}: colour pixels");
            assert!(a.depth.data == b.depth.data, "frame {i}: depth pixels");
        } else {
            assert!(b.color.data.is_empty() || b.depth.data.is_empty());
            without += 1;
        }
    }
    without
}
