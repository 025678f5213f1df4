//! `manipulens report`: a session's MCAP log → what an ergonomist reads: a self-contained HTML
//! page (inline SVG figures), a Markdown summary, a machine-readable `summary.json` and, on
//! request, a per-frame CSV. `--compare` puts several sessions' tables side by side.
//!
//! Only the log is read (topics and JSON field names of [`crate::sink::topics`]), never the
//! pipeline's structures, so logs of older versions and custom directions keep working.

pub mod csv;
pub mod html;
pub mod markdown;
pub mod plots;
pub mod read;
pub mod stats;
pub mod tables;

use std::path::{Path, PathBuf};

use serde::Serialize;
use thiserror::Error;
use tracing::{info, warn};

use read::Session;
use stats::{ArmStats, Quality};

/// Failures of `report` (a damaged or truncated log is not one: it is reported as incomplete).
#[derive(Debug, Error)]
pub enum ReportError {
    /// The log could not be opened or read.
    #[error("cannot read {path}")]
    Open {
        /// The log.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The file is not an MCAP log.
    #[error("{path} is not an MCAP log: {message}")]
    NotALog {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An output file could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The output.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("cannot draw a figure: {0}")]
    Plot(String),
    /// Bad arguments.
    #[error("{0}")]
    Usage(String),
}

/// What to write besides the HTML, Markdown and JSON summary.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReportOptions {
    /// Also write the per-frame CSV and its column documentation.
    pub csv: bool,
}

/// One session, read and summarised.
#[derive(Debug, Clone)]
pub struct SessionReport {
    /// The log as read.
    pub session: Session,
    /// Frame-level data quality.
    pub quality: Quality,
    /// Per-arm statistics.
    pub arms: Vec<ArmStats>,
}

impl SessionReport {
    /// Reads and summarises a log.
    pub fn read(path: &Path) -> Result<SessionReport, ReportError> {
        let session = read::read_session(path)?;
        let quality = stats::quality(&session);
        let arms = session
            .arms
            .iter()
            .map(|a| stats::arm_stats(&session, a))
            .collect();
        Ok(SessionReport {
            session,
            quality,
            arms,
        })
    }

    /// Frames with at least one arm assessed.
    pub fn assessed(&self) -> u64 {
        self.arms
            .iter()
            .map(|a| a.assessed as u64)
            .max()
            .unwrap_or(0)
    }

    /// Machine-readable summary.
    pub fn summary(&self) -> SessionSummaryJson<'_> {
        SessionSummaryJson {
            input: self.session.path.display().to_string(),
            complete: self.session.complete(),
            problems: &self.session.problems,
            metadata: &self.session.meta,
            end: self.session.end.as_ref(),
            quality: &self.quality,
            arms: &self.arms,
        }
    }
}

/// `summary.json` content of one session.
#[derive(Debug, Serialize)]
pub struct SessionSummaryJson<'a> {
    /// The log file.
    pub input: String,
    /// False when the log was cut short or the run did not finish.
    pub complete: bool,
    /// Why it is incomplete.
    pub problems: &'a [String],
    /// The session's start metadata.
    pub metadata: &'a std::collections::BTreeMap<String, String>,
    /// The session's end metadata.
    pub end: Option<&'a std::collections::BTreeMap<String, String>>,
    /// Data quality.
    pub quality: &'a Quality,
    /// Per-arm statistics.
    pub arms: &'a [ArmStats],
}

/// What was written.
#[derive(Debug, Clone)]
pub struct ReportOutput {
    /// The files, HTML first.
    pub files: Vec<PathBuf>,
    /// Per session: (log, complete, frames assessed for some arm).
    pub sessions: Vec<(PathBuf, bool, u64)>,
}

fn write(path: PathBuf, data: &str, files: &mut Vec<PathBuf>) -> Result<(), ReportError> {
    std::fs::write(&path, data).map_err(|source| ReportError::Write {
        path: path.clone(),
        source,
    })?;
    files.push(path);
    Ok(())
}

fn summary_json(reports: &[SessionReport]) -> String {
    let doc = serde_json::json!({
        "tool": "manipulens report",
        "tool_version": env!("CARGO_PKG_VERSION"),
        "sessions": reports.iter().map(|r| r.summary()).collect::<Vec<_>>(),
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default()
}

fn note(r: &SessionReport) {
    if !r.session.complete() {
        warn!(
            log = %r.session.path.display(),
            "incomplete log: {}",
            r.session.problems.join("; ")
        );
    }
    if r.assessed() == 0 {
        warn!(log = %r.session.path.display(), "no frame was assessed");
    }
}

/// Writes the report of one session into `out_dir` (created if missing): `report.html`,
/// `report.md`, `summary.json`, and with `csv` also `frames.csv` and `frames_columns.md`.
pub fn write_report(
    log: &Path,
    out_dir: &Path,
    options: ReportOptions,
) -> Result<ReportOutput, ReportError> {
    let t = std::time::Instant::now();
    let r = SessionReport::read(log)?;
    info!(
        frames = r.session.frames.len(),
        seconds = format!("{:.2}", t.elapsed().as_secs_f64()),
        "log read"
    );
    note(&r);
    create_dir(out_dir)?;
    let mut files = Vec::new();
    let figures = html::Figures::draw(&r)?;
    write(
        out_dir.join("report.html"),
        &html::session_page(&r, &figures),
        &mut files,
    )?;
    write(
        out_dir.join("report.md"),
        &markdown::session(&r),
        &mut files,
    )?;
    write(
        out_dir.join("summary.json"),
        &summary_json(std::slice::from_ref(&r)),
        &mut files,
    )?;
    if options.csv {
        write(
            out_dir.join("frames.csv"),
            &csv::to_csv(&r.session),
            &mut files,
        )?;
        write(
            out_dir.join("frames_columns.md"),
            &csv::columns_doc(&r.session),
            &mut files,
        )?;
    }
    Ok(ReportOutput {
        files,
        sessions: vec![(log.to_path_buf(), r.session.complete(), r.assessed())],
    })
}

fn create_dir(dir: &Path) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Write {
        path: dir.to_path_buf(),
        source,
    })
}

/// File stems for per-session outputs, made unique (`a`, `a-2`, …).
fn stems(logs: &[PathBuf]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for l in logs {
        let base = l
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| "session".into());
        let mut name = base.clone();
        let mut k = 2;
        while out.contains(&name) {
            name = format!("{base}-{k}");
            k += 1;
        }
        out.push(name);
    }
    out
}

/// Writes the side-by-side comparison of several sessions into `out_dir`: `compare.html`,
/// `compare.md`, `summary.json`, and with `csv` one `<log stem>.csv` per session.
pub fn write_comparison(
    logs: &[PathBuf],
    out_dir: &Path,
    options: ReportOptions,
) -> Result<ReportOutput, ReportError> {
    if logs.len() < 2 {
        return Err(ReportError::Usage(
            "--compare needs at least two session logs".into(),
        ));
    }
    let reports: Vec<SessionReport> = logs
        .iter()
        .map(|l| SessionReport::read(l))
        .collect::<Result<_, _>>()?;
    reports.iter().for_each(note);
    create_dir(out_dir)?;
    let names = stems(logs);
    let mut files = Vec::new();
    write(
        out_dir.join("compare.html"),
        &html::compare_page(&reports, &names)?,
        &mut files,
    )?;
    write(
        out_dir.join("compare.md"),
        &markdown::compare(&reports, &names),
        &mut files,
    )?;
    write(
        out_dir.join("summary.json"),
        &summary_json(&reports),
        &mut files,
    )?;
    if options.csv {
        for (r, n) in reports.iter().zip(&names) {
            write(
                out_dir.join(format!("{n}.csv")),
                &csv::to_csv(&r.session),
                &mut files,
            )?;
        }
        write(
            out_dir.join("frames_columns.md"),
            &csv::columns_doc(&reports[0].session),
            &mut files,
        )?;
    }
    Ok(ReportOutput {
        files,
        sessions: reports
            .iter()
            .map(|r| (r.session.path.clone(), r.session.complete(), r.assessed()))
            .collect(),
    })
}
