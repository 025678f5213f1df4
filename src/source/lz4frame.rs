//! LZ4 *frame* decoding straight into a caller-owned buffer (ROS1 bag chunks).
//!
//! `lz4_flex::frame::FrameDecoder` is a `Read` adapter: it decodes each block into an internal
//! buffer (zeroed on every block) and then copies it out, and `read_to_end` zeroes the output's
//! spare capacity again on every call — together more than half of the reading time of a bag.
//! Here every block is decoded with the block API directly into its place in the output, which
//! is grown only when a chunk is larger than any before (the caller keeps it between chunks).
//! Independent blocks (what the SDK's roslz4 writes) go through liblz4's `LZ4_decompress_safe`
//! (the `lz4` crate, already built for `mcap`), which takes ~20% less CPU than lz4_flex here;
//! linked blocks use lz4_flex's dictionary API.
//! Checks are those of the frame format, as `FrameDecoder` does them: magic, header checksum,
//! block sizes against the declared maximum, block checksums and the content checksum when the
//! frame has them (xxHash32, [`xxh32`]), and the content size when declared. Linked blocks
//! (matches reaching into the previous block) are decoded with the previous 64 KiB as
//! dictionary. Skippable frames are skipped; several frames are concatenated.

/// LZ4 frame magic number.
const MAGIC: u32 = 0x184D_2204;
/// Largest back-reference of the block format.
const WINDOW: usize = 64 * 1024;

fn rd32(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Decodes the LZ4 frame(s) in `input` into `out[..]`, growing `out` when needed (never beyond
/// `limit` bytes); returns the decoded length. `out` beyond the returned length holds stale
/// bytes from earlier calls.
pub fn decode_into(input: &[u8], out: &mut Vec<u8>, limit: usize) -> Result<usize, String> {
    let mut done = 0;
    decode_tracked(input, out, limit, &mut done).map(|()| done)
}

/// Decodes as much of a damaged LZ4 frame as decodes, into `out[..n]` with `n` returned:
/// every block up to the one that fails, and of that one the bytes before its first
/// malformed sequence. Checksums are not checked. For salvage only: the bytes are not
/// vouched for (a damaged literal decodes as well as a whole one).
pub fn decode_partial(input: &[u8], out: &mut Vec<u8>, limit: usize) -> usize {
    out.clear();
    if rd32(input, 0) != Some(MAGIC) {
        return 0;
    }
    let (Some(&flg), Some(&bd)) = (input.get(4), input.get(5)) else {
        return 0;
    };
    let max_block = match (bd >> 4) & 0b111 {
        4 => 64 << 10,
        5 => 256 << 10,
        6 => 1 << 20,
        _ => 4 << 20,
    };
    let mut p = 6 + if flg & 0b1000 != 0 { 8 } else { 0 } + usize::from(flg & 1 != 0) * 4 + 1;
    let block_checksum = flg & 0b1_0000 != 0;
    while let Some(word) = rd32(input, p) {
        p += 4;
        let n = (word & 0x7FFF_FFFF) as usize;
        if word == 0 || n > max_block {
            break;
        }
        let Some(block) = input.get(p..p + n) else {
            break;
        };
        p += n + if block_checksum { 4 } else { 0 };
        let before = out.len();
        let complete = if word & 0x8000_0000 != 0 {
            out.extend_from_slice(block);
            true
        } else {
            decode_block_prefix(block, out, limit)
        };
        if !complete || out.len() > limit || out.len() - before > max_block {
            out.truncate(limit.min(out.len()));
            break;
        }
    }
    out.len()
}

/// Decodes an LZ4 block onto the end of `out` as far as it is well formed; whether all of it
/// was. Matches may reach back into earlier blocks (linked blocks).
fn decode_block_prefix(block: &[u8], out: &mut Vec<u8>, limit: usize) -> bool {
    let mut i = 0;
    let length = |i: &mut usize, mut n: usize| -> Option<usize> {
        if n == 15 {
            loop {
                let b = *block.get(*i)?;
                *i += 1;
                n = n.checked_add(usize::from(b))?;
                if b != 255 {
                    break;
                }
            }
        }
        Some(n)
    };
    while i < block.len() {
        let token = block[i];
        i += 1;
        let Some(lit) = length(&mut i, usize::from(token >> 4)) else {
            return false;
        };
        let Some(literals) = block.get(i..i.saturating_add(lit)) else {
            return false;
        };
        if out.len() + lit > limit {
            return false;
        }
        out.extend_from_slice(literals);
        i += lit;
        if i == block.len() {
            return true; // the last sequence has literals only
        }
        let Some(off) = block
            .get(i..i + 2)
            .map(|b| usize::from(u16::from_le_bytes([b[0], b[1]])))
        else {
            return false;
        };
        i += 2;
        let Some(m) = length(&mut i, usize::from(token & 15)).map(|m| m + 4) else {
            return false;
        };
        if off == 0 || off > out.len() || out.len() + m > limit {
            return false;
        }
        let from = out.len() - off;
        for k in 0..m {
            let b = out[from + k];
            out.push(b);
        }
    }
    true
}

/// Decodes into `out[*done..]`, keeping `*done` at the bytes decoded so far.
fn decode_tracked(
    input: &[u8],
    out: &mut Vec<u8>,
    limit: usize,
    done: &mut usize,
) -> Result<(), String> {
    let mut pos = 0usize;
    *done = 0;
    while pos < input.len() {
        let magic = rd32(input, pos).ok_or("frame magic cut short")?;
        if magic & 0xFFFF_FFF0 == 0x184D_2A50 {
            let n = rd32(input, pos + 4).ok_or("skippable frame size cut short")? as usize;
            pos = pos
                .checked_add(8 + n)
                .filter(|&p| p <= input.len())
                .ok_or("skippable frame runs past the end")?;
            continue;
        }
        if magic != MAGIC {
            return Err(format!("bad LZ4 frame magic {magic:#010x} at byte {pos}"));
        }
        let desc_start = pos + 4;
        let flg = *input.get(desc_start).ok_or("frame descriptor cut short")?;
        let bd = *input
            .get(desc_start + 1)
            .ok_or("frame descriptor cut short")?;
        if flg >> 6 != 1 {
            return Err(format!("unsupported LZ4 frame version {}", flg >> 6));
        }
        if flg & 0b10 != 0 || bd & 0b1000_1111 != 0 {
            return Err("reserved bits set in the LZ4 frame descriptor".into());
        }
        let linked = flg & 0b10_0000 == 0;
        let block_checksum = flg & 0b1_0000 != 0;
        let has_content_size = flg & 0b1000 != 0;
        let content_checksum = flg & 0b100 != 0;
        let has_dict_id = flg & 0b1 != 0;
        let max_block = match (bd >> 4) & 0b111 {
            4 => 64 << 10,
            5 => 256 << 10,
            6 => 1 << 20,
            7 => 4 << 20,
            other => return Err(format!("bad LZ4 block size id {other}")),
        };
        let mut p = desc_start + 2;
        let mut content_size = None;
        if has_content_size {
            let s = input.get(p..p + 8).ok_or("content size cut short")?;
            content_size = Some(u64::from_le_bytes(s.try_into().expect("8 bytes")));
            p += 8;
        }
        if has_dict_id {
            return Err("LZ4 frames with a dictionary id are not supported".into());
        }
        let hc = *input.get(p).ok_or("header checksum cut short")?;
        if (xxh32(&input[desc_start..p], 0) >> 8) as u8 != hc {
            return Err("LZ4 frame header checksum mismatch".into());
        }
        p += 1;
        let frame_start = *done;
        loop {
            let word = rd32(input, p).ok_or("block size cut short")?;
            p += 4;
            if word == 0 {
                break;
            }
            let stored = word & 0x8000_0000 != 0;
            let n = (word & 0x7FFF_FFFF) as usize;
            if n > max_block {
                return Err(format!(
                    "block of {n} bytes exceeds the maximum {max_block}"
                ));
            }
            let block = input.get(p..p + n).ok_or("block data cut short")?;
            p += n;
            if block_checksum {
                let want = rd32(input, p).ok_or("block checksum cut short")?;
                p += 4;
                if xxh32(block, 0) != want {
                    return Err("LZ4 block checksum mismatch".into());
                }
            }
            // Room for a whole block (the block API decodes into a slice), never past `limit`:
            // a block that would need more is reported by the block decoder.
            let room = (*done + max_block).min(limit).max(*done);
            if out.len() < room {
                out.resize(room, 0);
            }
            let written = if stored {
                if *done + n > limit {
                    return Err(format!("decoded data exceeds {limit} bytes"));
                }
                out[*done..*done + n].copy_from_slice(block);
                n
            } else {
                let (prev, rest) = out.split_at_mut(*done);
                let dict_from = if linked {
                    frame_start.max((*done).saturating_sub(WINDOW))
                } else {
                    *done
                };
                let dict = &prev[dict_from..];
                let dst = &mut rest[..room - *done];
                if dict.is_empty() {
                    let cap = i32::try_from(dst.len()).map_err(|_| "block room too large")?;
                    lz4::block::decompress_to_buffer(block, Some(cap), dst)
                        .map_err(|e| format!("LZ4 block does not decode: {e}"))?
                } else {
                    lz4_flex::block::decompress_into_with_dict(block, dst, dict)
                        .map_err(|e| format!("LZ4 block does not decode: {e}"))?
                }
            };
            *done += written;
        }
        if content_checksum {
            let want = rd32(input, p).ok_or("content checksum cut short")?;
            p += 4;
            if xxh32(&out[frame_start..*done], 0) != want {
                return Err("LZ4 content checksum mismatch".into());
            }
        }
        if let Some(cs) = content_size {
            if cs != (*done - frame_start) as u64 {
                return Err(format!(
                    "LZ4 frame declares {cs} bytes, decodes to {}",
                    *done - frame_start
                ));
            }
        }
        pos = p;
    }
    Ok(())
}

/// Whether `input` starts with an LZ4 frame that carries a checksum of its whole content
/// (so that a successful [`decode_into`] vouches for every byte).
pub fn has_content_checksum(input: &[u8]) -> bool {
    rd32(input, 0) == Some(MAGIC) && input.get(4).is_some_and(|flg| flg & 0b100 != 0)
}

const P1: u32 = 0x9E37_79B1;
const P2: u32 = 0x85EB_CA77;
const P3: u32 = 0xC2B2_AE3D;
const P4: u32 = 0x27D4_EB2F;
const P5: u32 = 0x1656_67B1;

fn round(acc: u32, lane: u32) -> u32 {
    acc.wrapping_add(lane.wrapping_mul(P2))
        .rotate_left(13)
        .wrapping_mul(P1)
}

/// xxHash32 of `data` with `seed` (the LZ4 frame checksums).
pub fn xxh32(data: &[u8], seed: u32) -> u32 {
    let mut h;
    let mut rest = data;
    if data.len() >= 16 {
        let mut v = [
            seed.wrapping_add(P1).wrapping_add(P2),
            seed.wrapping_add(P2),
            seed,
            seed.wrapping_sub(P1),
        ];
        let mut stripes = data.chunks_exact(16);
        for s in &mut stripes {
            for (i, acc) in v.iter_mut().enumerate() {
                let lane = u32::from_le_bytes([s[4 * i], s[4 * i + 1], s[4 * i + 2], s[4 * i + 3]]);
                *acc = round(*acc, lane);
            }
        }
        rest = stripes.remainder();
        h = v[0]
            .rotate_left(1)
            .wrapping_add(v[1].rotate_left(7))
            .wrapping_add(v[2].rotate_left(12))
            .wrapping_add(v[3].rotate_left(18));
    } else {
        h = seed.wrapping_add(P5);
    }
    h = h.wrapping_add(data.len() as u32);
    let mut words = rest.chunks_exact(4);
    for w in &mut words {
        let k = u32::from_le_bytes([w[0], w[1], w[2], w[3]]);
        h = h
            .wrapping_add(k.wrapping_mul(P3))
            .rotate_left(17)
            .wrapping_mul(P4);
    }
    for &b in words.remainder() {
        h = h
            .wrapping_add(u32::from(b).wrapping_mul(P5))
            .rotate_left(11)
            .wrapping_mul(P1);
    }
    h ^= h >> 15;
    h = h.wrapping_mul(P2);
    h ^= h >> 13;
    h = h.wrapping_mul(P3);
    h ^ (h >> 16)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn xxh32_reference_values() {
        // Published xxHash32 test vectors.
        assert_eq!(xxh32(b"", 0), 0x02CC_5D05);
        assert_eq!(xxh32(b"a", 0), 0x550D_7456);
        assert_eq!(xxh32(b"abc", 0), 0x32D1_53FF);
        assert_eq!(
            xxh32(b"Nobody inspects the spammish repetition", 0),
            0xE229_3B2F
        );
    }

    fn frame(data: &[u8], info: lz4_flex::frame::FrameInfo) -> Vec<u8> {
        let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
        enc.write_all(data).expect("encode");
        enc.finish().expect("finish")
    }

    #[test]
    fn matches_the_frame_decoder_for_every_frame_option() {
        use lz4_flex::frame::{BlockMode, BlockSize, FrameInfo};
        // Compressible but not trivial: repeats at several distances, across 64 KiB blocks.
        let data: Vec<u8> = (0..300_000u32)
            .map(|i| ((i / 7) ^ (i % 251) ^ (i >> 12)) as u8)
            .collect();
        for mode in [BlockMode::Independent, BlockMode::Linked] {
            for checksums in [false, true] {
                let info = FrameInfo::new()
                    .block_size(BlockSize::Max64KB)
                    .block_mode(mode)
                    .block_checksums(checksums)
                    .content_checksum(checksums)
                    .content_size(checksums.then_some(data.len() as u64));
                let f = frame(&data, info);
                let mut want = Vec::new();
                lz4_flex::frame::FrameDecoder::new(&f[..])
                    .read_to_end(&mut want)
                    .expect("reference decodes");
                let mut out = vec![0xAB; 7]; // stale bytes must not matter
                let n = decode_into(&f, &mut out, 1 << 20).expect("decodes");
                assert_eq!(&out[..n], &want[..], "{mode:?} checksums={checksums}");
                let mut bad = f.clone();
                let last = bad.len() - 1;
                bad[last] ^= 1; // content checksum, or the end of the last block
                assert!(decode_into(&bad, &mut out, 1 << 20).is_err());
                assert!(decode_into(&f[..f.len() - 3], &mut out, 1 << 20).is_err());
                assert!(decode_into(&f, &mut out, 1000).is_err(), "limit enforced");
            }
        }
    }
}
