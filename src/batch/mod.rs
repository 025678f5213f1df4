//! Many captures in one `assess`: a batch into an output folder, one log per capture, an
//! index of them all ([`index`]), captures side by side (`--jobs`), resumable, and shareable
//! over machines (`--shard K/N`, [`shard`]) with no coordinator.
//!
//! Why it is built this way:
//! * **No half log under a final name.** A capture's log is written to a hidden temporary
//!   name beside its final one (`.<name>.mcap.part`), synced and renamed when the run has
//!   finished, so a batch killed at any moment (SIGKILL, power loss after the sync) leaves
//!   every finished log intact and no unfinished one where a finished one belongs.
//! * **Resuming is re-checking, not trusting a journal.** A capture is skipped when its
//!   final log exists and is finished (MCAP footer, the `manipulens.end` record, not
//!   interrupted, every frame's status present), was written by this tool version with the
//!   same options (the `manipulens` metadata's `options` without `input`/`output`) and for
//!   an input with the same SHA-256 ([`crate::source::digest`]; the input is hashed only when
//!   such a log exists). `force` redoes it. Nothing else is remembered between runs: the
//!   index of a restarted batch is rebuilt from the logs, so a lost or stale index costs
//!   nothing.
//! * **One capture's failure is its own.** A capture that cannot be opened, fails in the
//!   pipeline or panics is recorded as failed with its error; the others go on. A damaged
//!   input still gives its log (every frame before the damage) and counts as failed
//!   (`input_error`).
//! * **Deterministic.** Captures are found and keyed by [`discover`] (sorted keys relative
//!   to the batch root), shares are taken from that order ([`shard`]), each capture's pose
//!   model state is reset before it runs, and the index's numbers are read back from the
//!   logs, so the index does not depend on `--jobs`, on interruptions or on sharding.
//! * **Cores.** `jobs` captures run side by side (at most one per core of `threads`), each in
//!   its own worker thread with its own pose model, on `threads / jobs` cores each; each
//!   capture's pipeline is the usual one ([`crate::pipeline`]).
//!
//! The library prints nothing: progress goes to the caller through [`BatchEvent`]s and to
//! `tracing`.

pub mod discover;
pub mod index;
pub mod shard;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use thiserror::Error;
use tracing::{info, warn};

use crate::pipeline::{self, AssessConfig, StopFlag};
use crate::pose::PoseModel;
use crate::report::SessionReport;
use crate::runtime::Threads;
use crate::sink::layout;

pub use discover::{Capture, CaptureKind};
pub use index::{Action, CaptureRun, Entry, Index, RunInfo, Status};
pub use shard::Shard;

/// Failures of the batch as a whole (a capture's failure is an index entry instead).
#[derive(Debug, Error)]
pub enum BatchError {
    /// An input or index could not be read.
    #[error("cannot read {path}")]
    Input {
        /// The path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The output folder, the index or a log could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Bad arguments.
    #[error("{0}")]
    Usage(String),
    /// A file is not a batch index.
    #[error("{path} is not a manipulens batch index: {message}")]
    BadIndex {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Indexes that do not merge.
    #[error("cannot merge the indexes: {0}")]
    Merge(String),
    /// The comparison page could not be made.
    #[error("cannot write the comparison page")]
    Report(#[source] crate::report::ReportError),
    /// The options could not be serialised.
    #[error("cannot serialise the options")]
    Options(#[source] serde_json::Error),
}

/// What the batch does besides assessing.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// The output folder (created).
    pub out_dir: PathBuf,
    /// Captures side by side (at least 1).
    pub jobs: usize,
    /// Cores for the whole batch (shared out between the jobs).
    pub threads: usize,
    /// Redo captures whose finished log matches.
    pub force: bool,
    /// Only this share of the captures.
    pub shard: Option<Shard>,
    /// Also write a Foxglove / Lichtblick layout beside each new log.
    pub layout: Option<layout::LayoutOptions>,
}

/// The captures of a batch, found and shared out.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The batch root (keys are relative to it).
    pub root: PathBuf,
    /// The output folder, absolute.
    pub out_dir: PathBuf,
    /// Captures in the whole batch (before sharding).
    pub total: usize,
    /// This run's captures, sorted by key.
    pub captures: Vec<Capture>,
    /// SHA-256 of the whole batch's keys (sorted, one per line): names the batch, so that
    /// shards of different batches are not merged.
    pub keys_sha256: String,
    /// The share.
    pub shard: Option<Shard>,
}

impl Plan {
    /// Finds the captures of `inputs` (creates `out_dir`) and takes `shard`'s share.
    pub fn new(
        inputs: &[PathBuf],
        recursive: bool,
        out_dir: &Path,
        shard: Option<Shard>,
    ) -> Result<Plan, BatchError> {
        std::fs::create_dir_all(out_dir).map_err(|source| BatchError::Write {
            path: out_dir.to_path_buf(),
            source,
        })?;
        let out_abs = std::fs::canonicalize(out_dir).map_err(|source| BatchError::Write {
            path: out_dir.to_path_buf(),
            source,
        })?;
        let (root, all) = discover::discover(inputs, recursive, &out_abs)?;
        if all.is_empty() {
            return Err(BatchError::Usage(format!(
                "no capture found in {} (a batch takes .bag, .db3 and .mcap files and image folders with calibration.toml{})",
                inputs
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                if recursive { "" } else { "; --recursive looks into subfolders" }
            )));
        }
        for c in &all {
            if out_abs.join(&c.log) == c.path {
                return Err(BatchError::Usage(format!(
                    "the log of {} would overwrite the capture itself: choose another -o",
                    c.key
                )));
            }
        }
        let total = all.len();
        let keys_sha256 = {
            use sha2::Digest;
            let mut h = sha2::Sha256::new();
            for c in &all {
                h.update(c.key.as_bytes());
                h.update(b"\n");
            }
            crate::source::rosbag1::sha256_hex(h)
        };
        let captures = match shard {
            Some(s) => s.select(&all),
            None => all,
        };
        Ok(Plan {
            root,
            out_dir: out_abs,
            total,
            captures,
            keys_sha256,
            shard,
        })
    }
}

/// Progress of a batch, on the caller's thread.
#[derive(Debug, Clone, Copy)]
pub enum BatchEvent<'a> {
    /// A capture is being checked or assessed.
    Started {
        /// It.
        capture: &'a Capture,
    },
    /// A capture is done.
    Finished {
        /// Its entry.
        entry: &'a Entry,
        /// What this run did.
        run: &'a CaptureRun,
        /// Captures done so far (this run).
        done: usize,
        /// Captures in this run.
        of: usize,
    },
}

/// What a batch left.
#[derive(Debug, Clone)]
pub struct BatchOutcome {
    /// The final index (also written).
    pub index: Index,
    /// Where.
    pub index_path: PathBuf,
    /// The comparison pages written (none for a shard).
    pub pages: Vec<PathBuf>,
    /// Stopped before every capture was done.
    pub interrupted: bool,
}

/// The log's options as compared between runs: `config` serialised without `input` and
/// `output`.
pub fn comparable_options(config: &AssessConfig) -> Result<serde_json::Value, BatchError> {
    let mut v = serde_json::to_value(config).map_err(BatchError::Options)?;
    if let Some(m) = v.as_object_mut() {
        m.remove("input");
        m.remove("output");
    }
    Ok(v)
}

/// The pose model of a worker, made on its thread with the cores it may use.
pub type PoseFactory<'a> = dyn Fn(Threads) -> Result<Box<dyn PoseModel>, String> + Sync + 'a;

enum Msg {
    Started(usize),
    Done(usize, Box<(Entry, CaptureRun)>),
}

/// Runs the batch: `template` gives every option but `input`/`output` (its `pose_backend`
/// must be the name of what `make_pose` builds); `stop` ends it early (running captures
/// finish their logs as interrupted and are not kept, no new one starts).
pub fn run_batch(
    plan: &Plan,
    template: &AssessConfig,
    options: &BatchOptions,
    make_pose: &PoseFactory<'_>,
    stop: &StopFlag,
    on_event: &mut dyn FnMut(BatchEvent<'_>),
) -> Result<BatchOutcome, BatchError> {
    let started = Instant::now();
    let started_unix_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let wanted = comparable_options(template)?;
    let n = plan.captures.len();
    // Side by side only as far as the cores go, and never more than there are captures.
    let jobs = options.jobs.min(options.threads).clamp(1, n.max(1));
    if jobs < options.jobs.min(n) {
        info!(
            "--jobs {} on {} cores: {jobs} captures side by side",
            options.jobs, options.threads
        );
    }
    let threads_per_job = (options.threads / jobs).max(1);
    let index_path = plan.out_dir.join(index::file_name(plan.shard));
    let mut entries: Vec<Entry> = plan
        .captures
        .iter()
        .map(|c| Entry::pending(&c.key, CaptureKind::of(&c.path)))
        .collect();
    let mut runs: Vec<CaptureRun> = plan
        .captures
        .iter()
        .map(|c| CaptureRun {
            capture: c.key.clone(),
            action: Action::Pending,
            seconds: 0.0,
        })
        .collect();
    let make_index = |entries: &[Entry], runs: &[CaptureRun]| {
        Index::new(
            wanted.clone(),
            plan.shard,
            plan.total,
            plan.keys_sha256.clone(),
            entries.to_vec(),
            vec![RunInfo {
                shard: plan.shard,
                root: plan.root.display().to_string(),
                output: plan.out_dir.display().to_string(),
                host: host_name(),
                jobs,
                threads_per_job,
                started_unix_s,
                seconds: started.elapsed().as_secs_f64(),
                captures: runs.to_vec(),
            }],
        )
    };
    info!(
        captures = n,
        of = plan.total,
        jobs,
        threads_per_job,
        out = %plan.out_dir.display(),
        "batch"
    );
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<Msg>();
    let mut write_error = None;
    std::thread::scope(|scope| {
        for w in 0..jobs {
            let tx = tx.clone();
            let next = &next;
            let wanted = &wanted;
            let spawned = std::thread::Builder::new()
                .name(format!("batch-{w}"))
                .spawn_scoped(scope, move || {
                    // Made here: a pose model need not be sendable between threads.
                    let worker = Worker {
                        plan,
                        template,
                        options,
                        wanted,
                        make_pose,
                        stop,
                        threads: threads_per_job,
                        pose: None,
                    };
                    worker.run(next, tx)
                });
            if let Err(e) = spawned {
                warn!("cannot start batch worker {w}: {e}");
            }
        }
        drop(tx);
        let mut done = 0;
        for msg in rx {
            match msg {
                Msg::Started(i) => on_event(BatchEvent::Started {
                    capture: &plan.captures[i],
                }),
                Msg::Done(i, done_one) => {
                    let (entry, run) = *done_one;
                    entries[i] = entry;
                    runs[i] = run;
                    done += 1;
                    if let Err(e) = make_index(&entries, &runs).write(&index_path) {
                        // Without an index the batch cannot be trusted: stop it.
                        stop.stop();
                        write_error.get_or_insert(e);
                    }
                    on_event(BatchEvent::Finished {
                        entry: &entries[i],
                        run: &runs[i],
                        done,
                        of: n,
                    });
                }
            }
        }
    });
    if let Some(e) = write_error {
        return Err(e);
    }
    let index = make_index(&entries, &runs);
    index.write(&index_path)?;
    let interrupted = entries.iter().any(|e| e.status == Status::Pending);
    let pages = if plan.shard.is_none() {
        index::write_pages(&index, &plan.out_dir)?
    } else {
        Vec::new()
    };
    Ok(BatchOutcome {
        index,
        index_path,
        pages,
        interrupted,
    })
}

struct Worker<'a> {
    plan: &'a Plan,
    template: &'a AssessConfig,
    options: &'a BatchOptions,
    wanted: &'a serde_json::Value,
    make_pose: &'a PoseFactory<'a>,
    stop: &'a StopFlag,
    threads: usize,
    pose: Option<Box<dyn PoseModel>>,
}

impl Worker<'_> {
    fn run(mut self, next: &AtomicUsize, tx: mpsc::Sender<Msg>) {
        loop {
            if self.stop.is_set() {
                return;
            }
            let i = next.fetch_add(1, Ordering::SeqCst);
            let Some(c) = self.plan.captures.get(i) else {
                return;
            };
            let _ = tx.send(Msg::Started(i));
            let t0 = Instant::now();
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.one(c)));
            let (entry, action) = outcome.unwrap_or_else(|_| {
                // The model may be left in any state: the next capture gets a new one.
                self.pose = None;
                let kind = CaptureKind::of(&c.path);
                (
                    Entry::failed(
                        &c.key,
                        kind,
                        "the assessment panicked (a bug: please report it)".into(),
                        None,
                    ),
                    Action::Failed,
                )
            });
            let run = CaptureRun {
                capture: c.key.clone(),
                action,
                seconds: t0.elapsed().as_secs_f64(),
            };
            if tx.send(Msg::Done(i, Box::new((entry, run)))).is_err() {
                return;
            }
        }
    }

    /// Checks, assesses and reads back one capture.
    fn one(&mut self, c: &Capture) -> (Entry, Action) {
        let kind = CaptureKind::of(&c.path);
        let final_log = self.plan.out_dir.join(&c.log);
        let relativize = |s: &str| relativize(s, c);
        if !self.options.force && final_log.exists() {
            match self.reusable(c, &final_log) {
                Ok(r) => {
                    info!(capture = c.key, "finished log matches: kept");
                    return (
                        Entry::from_log(&c.key, kind, &c.log, &r, &relativize),
                        Action::Reused,
                    );
                }
                Err(why) => info!(capture = c.key, "log redone: {why}"),
            }
        }
        let failed = |error: String| {
            let sha = crate::source::digest::input_sha256(&c.path).ok();
            (
                Entry::failed(&c.key, kind, relativize(&error), sha),
                Action::Failed,
            )
        };
        if let Some(parent) = final_log.parent() {
            if let Err(e) = std::fs::create_dir_all(parent) {
                return failed(format!("cannot create {}: {e}", parent.display()));
            }
        }
        let part = part_path(&final_log);
        let _ = std::fs::remove_file(&part);
        if self.pose.is_none() {
            match (self.make_pose)(Threads::pipelined_on(self.threads)) {
                Ok(p) => self.pose = Some(p),
                Err(e) => return failed(format!("cannot load the pose model: {e}")),
            }
        }
        let pose = self.pose.as_mut().expect("made above");
        pose.reset();
        let mut config = self.template.clone();
        config.input = c.path.clone();
        config.output = part.clone();
        let result = pipeline::run_assess(&config, pose.as_mut(), self.stop, &mut |_| {});
        match result {
            Err(e) => {
                let _ = std::fs::remove_file(&part);
                failed(crate::error_chain(&e))
            }
            Ok(summary) if summary.interrupted => {
                let _ = std::fs::remove_file(&part);
                (Entry::pending(&c.key, kind), Action::Pending)
            }
            Ok(_) => {
                if let Err(e) = publish(&part, &final_log) {
                    let _ = std::fs::remove_file(&part);
                    return failed(format!("cannot finish the log {}: {e}", c.log));
                }
                if let Some(opts) = &self.options.layout {
                    let path = layout::layout_path_for(&final_log);
                    if let Err(e) = layout::write_layout(&path, opts) {
                        warn!(capture = c.key, "cannot write the layout: {e}");
                    }
                }
                match SessionReport::read(&final_log) {
                    Ok(r) => (
                        Entry::from_log(&c.key, kind, &c.log, &r, &relativize),
                        Action::Assessed,
                    ),
                    Err(e) => failed(format!(
                        "cannot read the log back: {}",
                        crate::error_chain(&e)
                    )),
                }
            }
        }
    }

    /// The finished log of `c`, read, if it can be kept (module docs); else why not.
    fn reusable(&self, c: &Capture, log: &Path) -> Result<SessionReport, String> {
        if !has_footer(log) {
            return Err("the log has no MCAP footer".into());
        }
        let r = SessionReport::read(log).map_err(|e| crate::error_chain(&e))?;
        let s = &r.session;
        let end = s.end.as_ref().ok_or("the log has no end record")?;
        if end.get("interrupted").map(String::as_str) != Some("false") {
            return Err("the run was interrupted".into());
        }
        let frames_in: u64 = end
            .get("frames_in")
            .and_then(|v| v.parse().ok())
            .ok_or("the end record has no frame count")?;
        if (s.frames.len() as u64) != frames_in {
            return Err(format!(
                "{} of {frames_in} frame statuses in the log",
                s.frames.len()
            ));
        }
        if s.meta.get("tool_version").map(String::as_str) != Some(env!("CARGO_PKG_VERSION")) {
            return Err("written by another manipulens version".into());
        }
        let mut options = s.options().ok_or("the log has no options")?;
        if let Some(m) = options.as_object_mut() {
            m.remove("input");
            m.remove("output");
        }
        if &options != self.wanted {
            return Err("written with other options".into());
        }
        let sha = crate::source::digest::input_sha256(&c.path)
            .map_err(|e| format!("cannot hash the input: {e}"))?;
        if end.get("input_sha256") != Some(&sha) {
            return Err("the input changed (SHA-256)".into());
        }
        Ok(r)
    }
}

/// The temporary name of a log while it is written: hidden, beside the final one.
pub fn part_path(log: &Path) -> PathBuf {
    let name = log
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    log.with_file_name(format!(".{name}.part"))
}

/// Syncs the finished temporary log and renames it to its final name.
fn publish(part: &Path, log: &Path) -> std::io::Result<()> {
    std::fs::File::open(part)?.sync_all()?;
    std::fs::rename(part, log)?;
    index::sync_dir(log);
    Ok(())
}

/// Whether a file ends with an MCAP footer record and the closing magic.
fn has_footer(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    // Footer: opcode 0x02, length 20 (u64), summary start, summary offset start, CRC; magic.
    const TAIL: usize = 1 + 8 + 20 + 8;
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; TAIL];
    f.seek(SeekFrom::End(-(TAIL as i64))).is_ok()
        && f.read_exact(&mut tail).is_ok()
        && tail[0] == 0x02
        && tail[1..9] == 20u64.to_le_bytes()
        && &tail[29..] == mcap::MAGIC
}

/// A message with the capture's absolute path replaced by its key (the index stays the same
/// wherever the batch ran).
fn relativize(message: &str, c: &Capture) -> String {
    message.replace(&c.path.display().to_string(), &c.key)
}

/// The machine's name: `HOSTNAME`, else the kernel's (Linux), else none.
fn host_name() -> Option<String> {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/proc/sys/kernel/hostname").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
}
