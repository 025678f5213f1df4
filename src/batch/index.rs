//! The batch index, `index.json`: every capture of the batch with its status and key
//! numbers, written beside the logs after each capture (atomically: a temporary file renamed
//! over the old one), and the comparison page (`compare.html`, `compare.md`) of its logs.
//!
//! Everything in an index except `run` is a pure function of the inputs, the options and the
//! tool version: the captures sorted by key, each entry's numbers read back from its log by
//! the `report` reader (never from the run's in-memory summary), so a capture assessed now and
//! one whose finished log was reused give the same entry, and error messages name captures by
//! key instead of by absolute path. So an interrupted and resumed batch, a `--jobs 4` and a
//! `--jobs 1` run, and the merge of `--shard K/N` indexes ([`merge`]) all give the same index
//! apart from `run` ([`Index::canonical`]). `run` holds what differs between runs: where,
//! when, how long each capture took and whether it was assessed or reused (one element per
//! run; a merged index has one per shard).
//!
//! A shard writes `index-K-of-N.json` (so that shards sharing an output folder do not
//! overwrite each other's index) and no page; `report --compare` of all N merges them into
//! `index.json` plus the page, and refuses an incomplete or inconsistent set.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::discover::CaptureKind;
use super::shard::Shard;
use super::BatchError;
use crate::report::{self, html, markdown, tables::Table, SessionReport};

/// `format` of an index file.
pub const FORMAT: &str = "manipulens-batch-index";
/// `version` of the index layout described here.
pub const VERSION: u32 = 1;

/// A capture's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Assessed; the log is complete.
    Ok,
    /// The input is damaged: every frame before the damage is in the (complete) log, and
    /// `error` says what is wrong. Counts as a failure.
    InputError,
    /// No log: the capture could not be assessed (`error` says why).
    Failed,
    /// Not finished yet (a batch in progress, interrupted, or killed).
    Pending,
}

impl Status {
    /// The name used in the index and on the terminal.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::InputError => "input_error",
            Status::Failed => "failed",
            Status::Pending => "pending",
        }
    }
}

/// Key numbers of one direction of one arm (medians over the assessed frames, as `report`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DirectionKey {
    /// `h3`, …, `v0`, ….
    pub label: String,
    /// Clock hour, for clock directions.
    pub hour: Option<f64>,
    /// Median r (m/rad).
    pub r_median: Option<f64>,
    /// Median l (m/rad).
    pub l_median: Option<f64>,
    /// Median δr (deg) over the frames where it is finite.
    pub delta_r_median_deg: Option<f64>,
    /// Median δl (deg).
    pub delta_l_median_deg: Option<f64>,
    /// Frames where r = 0 (δr infinite).
    pub delta_r_infinite: u64,
}

/// Key numbers of one arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmKey {
    /// `right` / `left`.
    pub side: String,
    /// Frames in which the arm was assessed.
    pub assessed: u64,
    /// The session's upper-arm length (m), from the log's end record.
    pub upper_arm_m: Option<f64>,
    /// The session's forearm length (m).
    pub forearm_m: Option<f64>,
    /// Per direction.
    pub directions: Vec<DirectionKey>,
}

/// One capture in the index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// The capture's key (path relative to the batch root, `/`-separated).
    pub capture: String,
    /// Its format, where recognised.
    pub kind: Option<CaptureKind>,
    /// The outcome.
    pub status: Status,
    /// Why it failed (paths relative to the batch root).
    pub error: Option<String>,
    /// The log, relative to the index's folder (`/`-separated); `None` without a log.
    pub log: Option<String>,
    /// The input's SHA-256 ([`crate::source::digest`]), where it could be read.
    pub input_sha256: Option<String>,
    /// Frames the capture yielded (the log's end record).
    pub frames_in: Option<u64>,
    /// Frames per status (`assessed`, `no_person`, …) in the log.
    pub frame_status: BTreeMap<String, u64>,
    /// From the first to the last frame (s).
    pub duration_s: Option<f64>,
    /// Where world up came from.
    pub world_up: Option<String>,
    /// Per arm.
    pub arms: Vec<ArmKey>,
}

impl Entry {
    /// A capture not finished yet.
    pub fn pending(capture: &str, kind: Option<CaptureKind>) -> Entry {
        Entry {
            capture: capture.to_string(),
            kind,
            status: Status::Pending,
            error: None,
            log: None,
            input_sha256: None,
            frames_in: None,
            frame_status: BTreeMap::new(),
            duration_s: None,
            world_up: None,
            arms: Vec::new(),
        }
    }

    /// A capture that could not be assessed.
    pub fn failed(
        capture: &str,
        kind: Option<CaptureKind>,
        error: String,
        input_sha256: Option<String>,
    ) -> Entry {
        Entry {
            status: Status::Failed,
            error: Some(error),
            input_sha256,
            ..Entry::pending(capture, kind)
        }
    }

    /// The entry of a finished log, from what the log holds. `relativize` turns the capture's
    /// path in messages into its key.
    pub fn from_log(
        capture: &str,
        kind: Option<CaptureKind>,
        log: &str,
        r: &SessionReport,
        relativize: &dyn Fn(&str) -> String,
    ) -> Entry {
        let end = r.session.end.as_ref();
        let end_str = |k: &str| end.and_then(|e| e.get(k)).cloned();
        let lengths: Vec<serde_json::Value> = end_str("arm_lengths")
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or_default();
        let length = |side: &str, key: &str| {
            lengths
                .iter()
                .find(|l| l["side"].as_str() == Some(side))
                .and_then(|l| l[key].as_f64())
        };
        let input_error = end_str("input_error").map(|e| relativize(&e));
        let complete = r.session.complete();
        let (status, error) = match input_error {
            Some(e) => (Status::InputError, Some(e)),
            None if complete => (Status::Ok, None),
            None => (
                Status::Failed,
                Some(format!(
                    "incomplete log: {}",
                    relativize(&r.session.problems.join("; "))
                )),
            ),
        };
        Entry {
            capture: capture.to_string(),
            kind,
            status,
            error,
            log: Some(log.to_string()),
            input_sha256: end_str("input_sha256"),
            frames_in: r.quality.frames_in,
            frame_status: r.quality.status_counts.clone(),
            duration_s: Some(r.quality.duration_s),
            world_up: end_str("world_up_source"),
            arms: r
                .arms
                .iter()
                .map(|a| ArmKey {
                    side: a.side.clone(),
                    assessed: a.assessed as u64,
                    upper_arm_m: length(&a.side, "upper_arm_m"),
                    forearm_m: length(&a.side, "forearm_m"),
                    directions: a
                        .directions
                        .iter()
                        .map(|d| DirectionKey {
                            label: d.label.clone(),
                            hour: d.hour,
                            r_median: d.r.map(|s| s.median),
                            l_median: d.l.map(|s| s.median),
                            delta_r_median_deg: d.delta_r_deg.map(|s| s.median),
                            delta_l_median_deg: d.delta_l_deg.map(|s| s.median),
                            delta_r_infinite: d.delta_r_infinite as u64,
                        })
                        .collect(),
                })
                .collect(),
        }
    }
}

/// What one run did with one capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Assessed in this run.
    Assessed,
    /// Its finished log matched the input and the options: kept.
    Reused,
    /// Could not be assessed.
    Failed,
    /// Interrupted or never started.
    Pending,
}

/// One capture's timing in one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureRun {
    /// The capture's key.
    pub capture: String,
    /// What the run did.
    pub action: Action,
    /// Wall-clock seconds it took (checking, assessing, reading back).
    pub seconds: f64,
}

/// One run of a batch (or of one shard): what is not part of the canonical index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The share, when sharded.
    pub shard: Option<Shard>,
    /// The batch root (absolute, on the machine that ran).
    pub root: String,
    /// The output folder (absolute).
    pub output: String,
    /// The machine's name, where known (`HOSTNAME`).
    pub host: Option<String>,
    /// Captures run side by side.
    pub jobs: usize,
    /// Cores each capture's pipeline was given.
    pub threads_per_job: usize,
    /// Start, seconds since the Unix epoch.
    pub started_unix_s: f64,
    /// Wall-clock seconds of the whole run so far.
    pub seconds: f64,
    /// Per capture of this run's share, in index order.
    pub captures: Vec<CaptureRun>,
}

/// The batch index (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Index {
    /// [`FORMAT`].
    pub format: String,
    /// [`VERSION`].
    pub version: u32,
    /// The `manipulens` version that wrote the logs.
    pub tool_version: String,
    /// The assess options of every capture (the logs' `options` without `input`/`output`).
    pub options: serde_json::Value,
    /// The share this index covers; `None` for a whole batch (also a merged one).
    pub shard: Option<Shard>,
    /// Captures in the whole batch (all shards).
    pub captures_total: usize,
    /// SHA-256 of the whole batch's capture keys, sorted, one per line (`key\n` each): the
    /// same in every shard of a batch.
    pub captures_sha256: String,
    /// Captures per status, over `sessions`.
    pub counts: BTreeMap<String, usize>,
    /// Every capture of this index, sorted by key.
    pub sessions: Vec<Entry>,
    /// The runs that produced it (not canonical).
    pub run: Vec<RunInfo>,
}

impl Index {
    /// An index over `sessions` (sorted here; counts computed).
    pub fn new(
        options: serde_json::Value,
        shard: Option<Shard>,
        captures_total: usize,
        captures_sha256: String,
        mut sessions: Vec<Entry>,
        run: Vec<RunInfo>,
    ) -> Index {
        sessions.sort_by(|a, b| a.capture.cmp(&b.capture));
        let mut counts = BTreeMap::new();
        for s in &sessions {
            *counts.entry(s.status.name().to_string()).or_insert(0) += 1;
        }
        Index {
            format: FORMAT.into(),
            version: VERSION,
            tool_version: env!("CARGO_PKG_VERSION").into(),
            options,
            shard,
            captures_total,
            captures_sha256,
            counts,
            sessions,
            run,
        }
    }

    /// The index without `run`: what equal inputs and options always give.
    pub fn canonical(&self) -> Index {
        Index {
            run: Vec::new(),
            ..self.clone()
        }
    }

    /// Captures that failed (`failed` or `input_error`).
    pub fn failures(&self) -> impl Iterator<Item = &Entry> {
        self.sessions
            .iter()
            .filter(|e| matches!(e.status, Status::Failed | Status::InputError))
    }

    /// Reads an index file.
    pub fn load(path: &Path) -> Result<Index, BatchError> {
        let text = std::fs::read_to_string(path).map_err(|source| BatchError::Input {
            path: path.to_path_buf(),
            source,
        })?;
        let index: Index = serde_json::from_str(&text).map_err(|e| BatchError::BadIndex {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if index.format != FORMAT || index.version != VERSION {
            return Err(BatchError::BadIndex {
                path: path.to_path_buf(),
                message: format!(
                    "format {:?} version {}, expected {FORMAT:?} version {VERSION}",
                    index.format, index.version
                ),
            });
        }
        Ok(index)
    }

    /// Writes the index to `path` atomically (temporary file, synced, renamed over `path`).
    pub fn write(&self, path: &Path) -> Result<(), BatchError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| BatchError::BadIndex {
            path: path.to_path_buf(),
            message: e.to_string(),
        })? + "\n";
        write_atomic(path, text.as_bytes())
    }
}

/// The index file of a run: `index.json`, or `index-K-of-N.json` for a shard.
pub fn file_name(shard: Option<Shard>) -> String {
    match shard {
        None => "index.json".into(),
        Some(s) => format!("index-{}-of-{}.json", s.k, s.n),
    }
}

/// Writes `data` to `path` through a temporary file in the same folder, synced and renamed,
/// so that `path` holds either the old or the new content, whatever happens meanwhile.
pub fn write_atomic(path: &Path, data: &[u8]) -> Result<(), BatchError> {
    let err = |source| BatchError::Write {
        path: path.to_path_buf(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // A fixed name: a write cut short by a kill is overwritten (and so cleaned up) by the next.
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    {
        let mut f = std::fs::File::create(&tmp).map_err(err)?;
        f.write_all(data).map_err(err)?;
        f.sync_all().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(err)?;
    sync_dir(path);
    Ok(())
}

/// Makes a rename in `path`'s folder durable (best effort: not every platform allows it).
pub fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent() {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// Merges the indexes of the shards `1/N … N/N` of one batch into the index of the whole
/// batch, equal (apart from `run`) to the index of the batch run unsharded. One unsharded
/// index is returned as it is. Log paths are made relative to `out_dir` (each index's are
/// relative to its own folder, `index_dirs`).
pub fn merge(indexes: &[(Index, PathBuf)], out_dir: &Path) -> Result<Index, BatchError> {
    let bad = |m: String| BatchError::Merge(m);
    let (first, _) = indexes
        .first()
        .ok_or_else(|| bad("no index given".into()))?;
    let mut shards: BTreeMap<usize, usize> = BTreeMap::new();
    for (i, (ix, path)) in indexes.iter().enumerate() {
        let what = path.display();
        if ix.options != first.options || ix.tool_version != first.tool_version {
            return Err(bad(format!(
                "{what} was written with other options or another tool version than {}",
                indexes[0].1.display()
            )));
        }
        if ix.captures_total != first.captures_total || ix.captures_sha256 != first.captures_sha256
        {
            return Err(bad(format!(
                "{what} belongs to another batch (other captures) than {}",
                indexes[0].1.display()
            )));
        }
        match (ix.shard, first.shard) {
            (Some(s), Some(f)) if s.n == f.n => {
                if let Some(j) = shards.insert(s.k, i) {
                    return Err(bad(format!(
                        "shard {s} is given twice ({} and {what})",
                        indexes[j].1.display()
                    )));
                }
            }
            (None, None) if indexes.len() == 1 => {}
            _ => {
                return Err(bad(format!(
                    "{what}: the indexes are not the shards 1/N … N/N of one batch"
                )))
            }
        }
    }
    if let Some(f) = first.shard {
        let missing: Vec<String> = (1..=f.n)
            .filter(|k| !shards.contains_key(k))
            .map(|k| format!("{k}/{}", f.n))
            .collect();
        if !missing.is_empty() {
            return Err(bad(format!(
                "shard(s) {} missing: give the index of every shard",
                missing.join(", ")
            )));
        }
    }
    let mut sessions = Vec::new();
    let mut runs = Vec::new();
    for (ix, path) in indexes {
        let dir = path.parent().unwrap_or(Path::new("."));
        for e in &ix.sessions {
            let mut e = e.clone();
            e.log = e.log.map(|l| rebase(&dir.join(&l), out_dir).unwrap_or(l));
            sessions.push(e);
        }
        runs.extend(ix.run.iter().cloned());
    }
    sessions.sort_by(|a, b| a.capture.cmp(&b.capture));
    if let Some(w) = sessions.windows(2).find(|w| w[0].capture == w[1].capture) {
        return Err(bad(format!(
            "capture {} is in two indexes: were the shards run on different inputs?",
            w[0].capture
        )));
    }
    if sessions.len() != first.captures_total {
        return Err(bad(format!(
            "the indexes hold {} of the batch's {} captures",
            sessions.len(),
            first.captures_total
        )));
    }
    Ok(Index::new(
        first.options.clone(),
        None,
        first.captures_total,
        first.captures_sha256.clone(),
        sessions,
        runs,
    ))
}

/// `target` relative to the folder `base`, `/`-separated (both made absolute).
fn rebase(target: &Path, base: &Path) -> Option<String> {
    let abs = |p: &Path| -> Option<PathBuf> {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().ok()?.join(p)
        };
        // Lexical normalisation (the log may not exist any more).
        let mut out = PathBuf::new();
        for c in p.components() {
            match c {
                Component::ParentDir => {
                    out.pop();
                }
                Component::CurDir => {}
                c => out.push(c),
            }
        }
        Some(out)
    };
    let (t, b) = (abs(target)?, abs(&std::fs::canonicalize(base).ok()?)?);
    let t = std::fs::canonicalize(&t).unwrap_or(t);
    let tc: Vec<Component> = t.components().collect();
    let bc: Vec<Component> = b.components().collect();
    let same = tc.iter().zip(&bc).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_string(); bc.len() - same];
    parts.extend(
        tc[same..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    Some(parts.join("/"))
}

/// Reads a log for the page, keeping only the statistics (the per-frame rows are dropped, so
/// a batch of long sessions fits in memory).
pub fn read_slim(log: &Path) -> Result<SessionReport, report::ReportError> {
    let mut r = SessionReport::read(log)?;
    r.session.frames = Vec::new();
    for a in &mut r.session.arms {
        a.records = Vec::new();
    }
    Ok(r)
}

fn status_table(index: &Index) -> Table {
    let sides: Vec<String> = {
        let mut s: Vec<String> = Vec::new();
        for e in &index.sessions {
            for a in &e.arms {
                if !s.contains(&a.side) {
                    s.push(a.side.clone());
                }
            }
        }
        s
    };
    let mut header: Vec<String> = ["capture", "status", "frames"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(sides.iter().map(|s| format!("{s} arm assessed")));
    header.extend(["log".to_string(), "error".to_string()]);
    let rows = index
        .sessions
        .iter()
        .map(|e| {
            let mut row = vec![
                e.capture.clone(),
                e.status.name().to_string(),
                e.frames_in.map_or("–".into(), |n| n.to_string()),
            ];
            for s in &sides {
                row.push(
                    e.arms
                        .iter()
                        .find(|a| &a.side == s)
                        .map_or("–".into(), |a| a.assessed.to_string()),
                );
            }
            row.push(e.log.clone().unwrap_or_else(|| "–".into()));
            row.push(e.error.clone().unwrap_or_default());
            row
        })
        .collect();
    Table { header, rows }
}

fn counts_line(index: &Index) -> String {
    let c: Vec<String> = index
        .counts
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    format!(
        "{} captures: {}.",
        index.sessions.len(),
        if c.is_empty() {
            "none".to_string()
        } else {
            c.join(", ")
        }
    )
}

/// Writes `compare.html` and `compare.md` for `index` into `dir` (the folder its log paths are
/// relative to): the batch's status table, then the `report --compare` comparison of every
/// session that has a log. Returns the files written.
pub fn write_pages(index: &Index, dir: &Path) -> Result<Vec<PathBuf>, BatchError> {
    let mut reports = Vec::new();
    let mut names = Vec::new();
    for e in &index.sessions {
        if let Some(log) = &e.log {
            match read_slim(&dir.join(log)) {
                Ok(r) => {
                    reports.push(r);
                    names.push(e.capture.clone());
                }
                Err(err) => {
                    tracing::warn!(
                        log,
                        "cannot read the log for the page: {}",
                        crate::error_chain(&err)
                    )
                }
            }
        }
    }
    let table = status_table(index);
    let mut intro = String::new();
    let _ = write!(
        intro,
        "<h2>Batch</h2><p>{}</p>{}",
        html::esc(&counts_line(index)),
        html::table(&table, "q")
    );
    let page = html::compare_page_with(&reports, &names, &intro).map_err(BatchError::Report)?;
    let mut md = format!(
        "# Batch\n\n{}\n\n{}\n",
        counts_line(index),
        markdown::table(&table)
    );
    if !reports.is_empty() {
        md.push_str(&markdown::compare(&reports, &names));
    }
    let files = vec![dir.join("compare.html"), dir.join("compare.md")];
    write_atomic(&files[0], page.as_bytes())?;
    write_atomic(&files[1], md.as_bytes())?;
    Ok(files)
}
