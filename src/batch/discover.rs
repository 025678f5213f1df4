//! From the command line's inputs to the batch's captures, each with a key and a log name.
//!
//! What is a capture: a file given by name, whatever its content (a damaged one is then
//! reported as failed, never dropped); inside a folder, a file named `*.bag`, `*.db3` or
//! `*.mcap` or whose content [`source::sniff`] recognises as a ROS1 bag or MCAP, except the
//! session logs `manipulens` writes (MCAP whose header names the `manipulens` library) and
//! hidden names (`.…`, e.g. unfinished logs); and a folder holding `calibration.toml` (an
//! image folder, [`source::image_folder`]), which is one capture and not looked into. Other
//! folders are looked into: their direct entries, or the whole tree with `recursive`. The
//! batch's output folder is never looked into.
//!
//! Keys: the batch root is the deepest folder that holds every input (a folder that is looked
//! into counts as itself, a capture as its parent); a capture's key is its path relative to
//! the root with `/` separators. Keys do not depend on the working directory or on how the
//! inputs were spelled, so every shard of a batch (on any machine with the same tree) lists
//! the same captures in the same order: sorted by key, byte-wise.
//!
//! Log names: the key without the file's extension, plus `.mcap` (`day1/take3.bag` →
//! `day1/take3.mcap`, folder `day1/still` → `day1/still.mcap`); where two captures would share
//! a log (`a.bag` and `a.db3`), each keeps its full key (`a.bag.mcap`, `a.db3.mcap`).

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::BatchError;
use crate::source::{self, CaptureFormat};

/// What kind of capture (for the index; `None` where the content is not recognised).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CaptureKind {
    /// ROS1 bag (RealSense SDK ≤ 2.57).
    Bag,
    /// SQLite (rosbag2 `.db3`).
    Sqlite,
    /// MCAP (rosbag2 with MCAP storage).
    Mcap,
    /// Image folder with `calibration.toml`.
    Folder,
}

impl CaptureKind {
    /// The kind of `path` by its content; `None` when not a known capture format.
    pub fn of(path: &Path) -> Option<CaptureKind> {
        match source::sniff(path).ok()? {
            CaptureFormat::RosBag1 => Some(CaptureKind::Bag),
            CaptureFormat::Sqlite => Some(CaptureKind::Sqlite),
            CaptureFormat::Mcap => Some(CaptureKind::Mcap),
            CaptureFormat::Directory => is_image_folder(path).then_some(CaptureKind::Folder),
        }
    }
}

/// One capture of a batch.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Capture {
    /// Path relative to the batch root, `/`-separated: the capture's name in the index.
    pub key: String,
    /// The capture, absolute (symbolic links resolved).
    pub path: PathBuf,
    /// Its log, relative to the output folder, `/`-separated.
    pub log: String,
}

/// Whether `dir` is an image-folder capture (holds `calibration.toml`).
pub fn is_image_folder(dir: &Path) -> bool {
    dir.is_dir() && dir.join(source::image_folder::CALIBRATION_FILE).is_file()
}

/// Whether `path` is a single capture (a file, or an image folder) rather than a folder of
/// captures.
pub fn is_single_capture(path: &Path) -> bool {
    !path.is_dir() || is_image_folder(path)
}

/// The batch's captures, sorted by key, and the batch root. `out_dir` (absolute) is skipped.
pub fn discover(
    inputs: &[PathBuf],
    recursive: bool,
    out_dir: &Path,
) -> Result<(PathBuf, Vec<Capture>), BatchError> {
    if inputs.is_empty() {
        return Err(BatchError::Usage("no capture given".into()));
    }
    let mut found: BTreeSet<PathBuf> = BTreeSet::new();
    let mut bases: Vec<PathBuf> = Vec::new();
    for input in inputs {
        let abs = std::fs::canonicalize(input).map_err(|source| BatchError::Input {
            path: input.clone(),
            source,
        })?;
        if is_single_capture(&abs) {
            bases.push(abs.parent().map(Path::to_path_buf).unwrap_or(abs.clone()));
            found.insert(abs);
        } else {
            bases.push(abs.clone());
            let mut seen = BTreeSet::new();
            scan(&abs, recursive, out_dir, &mut seen, &mut found)?;
        }
    }
    let root = common_ancestor(&bases);
    let mut keyed: Vec<(String, PathBuf)> =
        found.into_iter().map(|p| (key_of(&p, &root), p)).collect();
    keyed.sort();
    let logs = log_names(&keyed);
    Ok((
        root,
        keyed
            .into_iter()
            .zip(logs)
            .map(|((key, path), log)| Capture { key, path, log })
            .collect(),
    ))
}

fn scan(
    dir: &Path,
    recursive: bool,
    out_dir: &Path,
    seen: &mut BTreeSet<PathBuf>,
    found: &mut BTreeSet<PathBuf>,
) -> Result<(), BatchError> {
    // Symbolic links may loop: each real folder once.
    if !seen.insert(dir.to_path_buf()) || dir == out_dir {
        return Ok(());
    }
    let io = |source| BatchError::Input {
        path: dir.to_path_buf(),
        source,
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok())
        .filter(|e| !e.file_name().as_encoded_bytes().starts_with(b"."))
        .map(|e| e.path())
        .collect();
    entries.sort();
    for entry in entries {
        let Ok(real) = std::fs::canonicalize(&entry) else {
            continue; // a dangling link
        };
        if real.is_dir() {
            if real == out_dir {
                continue;
            }
            if is_image_folder(&real) {
                found.insert(real);
            } else if recursive {
                scan(&real, recursive, out_dir, seen, found)?;
            }
        } else if is_capture_file(&real) {
            found.insert(real);
        }
    }
    Ok(())
}

/// A file in a scanned folder that is a capture (module docs).
fn is_capture_file(path: &Path) -> bool {
    let by_name = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["bag", "db3", "mcap"].contains(&e.to_ascii_lowercase().as_str()));
    let kind = CaptureKind::of(path);
    if kind == Some(CaptureKind::Mcap) && is_manipulens_log(path) {
        return false;
    }
    by_name || matches!(kind, Some(CaptureKind::Bag | CaptureKind::Mcap))
}

/// Whether an MCAP file's header names the `manipulens` library (a session log, not a
/// capture).
pub fn is_manipulens_log(path: &Path) -> bool {
    // Magic (8), opcode 0x01, record length (u64), profile (u32 length + bytes), library.
    let mut head = vec![0u8; 512];
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut n = 0;
    while n < head.len() {
        match f.read(&mut head[n..]) {
            Ok(0) | Err(_) => break,
            Ok(k) => n += k,
        }
    }
    let head = &head[..n];
    if head.len() < 21 || &head[..8] != mcap::MAGIC || head[8] != 0x01 {
        return false;
    }
    let u32_at = |i: usize| -> Option<usize> {
        Some(u32::from_le_bytes(head.get(i..i + 4)?.try_into().ok()?) as usize)
    };
    let Some(profile_len) = u32_at(17) else {
        return false;
    };
    let lib_at = 21 + profile_len;
    let Some(lib_len) = u32_at(lib_at) else {
        return false;
    };
    head.get(lib_at + 4..lib_at + 4 + lib_len)
        .is_some_and(|lib| lib.starts_with(b"manipulens"))
}

/// The deepest folder holding all of `dirs` (all absolute).
fn common_ancestor(dirs: &[PathBuf]) -> PathBuf {
    let mut root: Vec<Component> = dirs[0].components().collect();
    for d in &dirs[1..] {
        let c: Vec<Component> = d.components().collect();
        let same = root.iter().zip(&c).take_while(|(a, b)| a == b).count();
        root.truncate(same);
    }
    root.iter().collect()
}

fn key_of(path: &Path, root: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.is_empty() {
        // The root itself is a capture (an image folder given alone is keyed by its name).
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "capture".into())
    } else {
        parts.join("/")
    }
}

/// Log names for the sorted `(key, path)` list (module docs).
fn log_names(keyed: &[(String, PathBuf)]) -> Vec<String> {
    let short: Vec<String> = keyed
        .iter()
        .map(|(key, path)| {
            let strip = !path.is_dir();
            match key.rsplit_once('/') {
                Some((dir, name)) => format!("{dir}/{}", stem(name, strip)),
                None => stem(key, strip),
            }
        })
        .collect();
    let mut uses: BTreeMap<&str, usize> = BTreeMap::new();
    for s in &short {
        *uses.entry(s.as_str()).or_default() += 1;
    }
    let mut taken: BTreeSet<String> = BTreeSet::new();
    keyed
        .iter()
        .zip(&short)
        .map(|((key, _), s)| {
            let base = if uses[s.as_str()] > 1 {
                key.clone()
            } else {
                s.clone()
            };
            let mut name = format!("{base}.mcap");
            let mut k = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}-{k}.mcap");
                k += 1;
            }
            name
        })
        .collect()
}

fn stem(name: &str, strip_extension: bool) -> String {
    match name.rsplit_once('.') {
        Some((s, _)) if strip_extension && !s.is_empty() => s.to_string(),
        _ => name.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_names_strip_the_extension_unless_two_would_share_a_log() {
        let d = std::env::temp_dir();
        let keyed: Vec<(String, PathBuf)> = ["a.bag", "a.db3", "day1/t.bag", "x.y.bag"]
            .iter()
            .map(|k| (k.to_string(), d.join("surely-not-a-dir").join(k)))
            .collect();
        assert_eq!(
            log_names(&keyed),
            vec!["a.bag.mcap", "a.db3.mcap", "day1/t.mcap", "x.y.mcap"]
        );
    }

    #[test]
    fn root_is_the_common_ancestor() {
        let r = common_ancestor(&[PathBuf::from("/d/a/b"), PathBuf::from("/d/a/c/e")]);
        assert_eq!(r, PathBuf::from("/d/a"));
        assert_eq!(key_of(Path::new("/d/a/c/e/x.bag"), &r), "c/e/x.bag");
    }
}
