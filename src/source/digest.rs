//! The input's SHA-256, as the session log records it (`manipulens.end` → `input_sha256`) and
//! as a batch compares it to decide whether a finished log still belongs to its capture.
//!
//! A file's digest is the SHA-256 of its bytes (`sha256sum FILE`). An image folder has no
//! single byte stream, so its digest is the SHA-256 of its `sha256sum` manifest: one line
//! `<hex>  <name>\n` per regular file directly in the folder (names starting with `.` left
//! out, as the shell's `*` does), sorted by name byte-wise — the same as
//! `(cd FOLDER && LC_ALL=C sha256sum * | LC_ALL=C sort -k2) | sha256sum` for plain names. Any
//! change to a frame, the calibration or the set of files changes it.

use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

/// SHA-256 (hex) of a capture: of the file's bytes, or of a folder's manifest (module docs).
pub fn input_sha256(path: &Path) -> std::io::Result<String> {
    if path.is_dir() {
        folder_sha256(path)
    } else {
        file_sha256(path)
    }
}

/// SHA-256 (hex) of a file's bytes.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(super::rosbag1::sha256_hex(h))
}

fn folder_sha256(dir: &Path) -> std::io::Result<String> {
    let mut names: Vec<(Vec<u8>, std::path::PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let bytes = name.as_encoded_bytes().to_vec();
        if bytes.first() == Some(&b'.') {
            continue;
        }
        // Follows symbolic links, as sha256sum does.
        if std::fs::metadata(entry.path())?.is_file() {
            names.push((bytes, entry.path()));
        }
    }
    names.sort();
    let mut manifest = Sha256::new();
    for (name, path) in &names {
        manifest.update(file_sha256(path)?.as_bytes());
        manifest.update(b"  ");
        manifest.update(name);
        manifest.update(b"\n");
    }
    Ok(super::rosbag1::sha256_hex(manifest))
}
