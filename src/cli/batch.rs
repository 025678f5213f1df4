//! `assess` over many captures and `report --compare` of batch indexes: the arguments into
//! [`manipulens::batch`], and what is printed. Exit codes of a batch: 0 every capture ok, 3
//! some capture failed (the index says which; the others are done), 130 interrupted
//! (Ctrl-C; finished logs are kept and a rerun resumes), 1 any other error (no capture
//! found, unwritable output, …), 2 bad arguments.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use tracing::{info, warn};

use manipulens::batch::{self, index, Action, BatchEvent, BatchOptions, Index, Plan, Status};
use manipulens::pipeline::StopFlag;
use manipulens::runtime::Threads;

use super::AssessArgs;

/// An error that ends the process with a particular exit code (see the module docs).
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Exit {
    /// The process's exit code.
    pub code: u8,
    /// What is printed.
    pub message: String,
}

/// Exit code: some capture of the batch failed.
pub const EXIT_CAPTURE_FAILED: u8 = 3;
/// Exit code: the batch was interrupted.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Whether these `assess` arguments make a batch rather than a single run.
pub(super) fn is_batch(args: &AssessArgs) -> bool {
    if args.live.is_some() {
        return false;
    }
    args.captures.len() > 1
        || args.recursive
        || args.jobs.is_some()
        || args.shard.is_some()
        || args.force
        || !batch::discover::is_single_capture(&args.captures[0])
        || args.output.as_deref().is_some_and(Path::is_dir)
}

/// Whether a `report` input is a batch index rather than a session log.
pub(super) fn is_index_file(p: &&PathBuf) -> bool {
    p.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// `assess` as a batch.
pub(super) fn run(args: AssessArgs) -> Result<()> {
    let out = match &args.output {
        None => bail!("a batch writes one log per capture into a folder: give -o DIR"),
        Some(o)
            if o.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("mcap")) =>
        {
            bail!(
                "a batch writes one log per capture into a folder, and {} names a log: give -o DIR",
                o.display()
            )
        }
        Some(o) => o.clone(),
    };
    if args.keypoints_json.is_some() {
        bail!("--keypoints-json holds one capture's keypoints: it cannot go with a batch");
    }
    // Options first: a mistake in them is reported before anything is read or loaded.
    super::assess_config(&args, String::new())?;
    let cores = Threads::cores_or_all(args.threads.map(usize::from));
    let jobs = args.jobs.map_or(1, usize::from);
    let plan = Plan::new(&args.captures, args.recursive, &out, args.shard)?;
    info!(
        "{} capture(s){} under {}",
        plan.captures.len(),
        plan.shard
            .map(|s| format!(" (share {s} of {})", plan.total))
            .unwrap_or_default(),
        plan.root.display()
    );
    opencv::core::set_num_threads(1).context("cannot set OpenCV's threads")?;
    // The backend's name goes into every log's options: load it once to learn it (and to
    // fail here, not once per capture, when it cannot load).
    let (probe, backend_name) = args.backend.build(Threads::pipelined_on(1))?;
    drop(probe);
    let template = super::assess_config(&args, backend_name)?;
    let options = BatchOptions {
        out_dir: plan.out_dir.clone(),
        jobs,
        threads: cores,
        force: args.force,
        shard: plan.shard,
        layout: args.layout.then(|| {
            super::layout_options(
                template.arms.clone(),
                template.assess.directions.clone(),
                template.images,
                template.arm_fit,
                template.assess.mobility.is_some(),
            )
        }),
    };
    let stop = StopFlag::default();
    let handler_stop = stop.clone();
    ctrlc::set_handler(move || handler_stop.stop()).context("cannot install the Ctrl-C handler")?;
    let backend = &args.backend;
    let factory = move |threads: Threads| {
        backend
            .build(threads)
            .map(|(model, _)| model)
            .map_err(|e| format!("{e:#}"))
    };
    let outcome =
        batch::run_batch(
            &plan,
            &template,
            &options,
            &factory,
            &stop,
            &mut |event| match event {
                BatchEvent::Started { capture } => info!("{}: started", capture.key),
                BatchEvent::Finished {
                    entry,
                    run,
                    done,
                    of,
                } => {
                    let how = match run.action {
                        Action::Assessed => "assessed",
                        Action::Reused => "kept (log matches)",
                        Action::Failed => "failed",
                        Action::Pending => "interrupted",
                    };
                    let error = entry
                        .error
                        .as_deref()
                        .map(|e| format!(": {e}"))
                        .unwrap_or_default();
                    info!(
                        "[{done}/{of}] {}: {} ({how}, {:.1} s){error}",
                        entry.capture,
                        entry.status.name(),
                        run.seconds
                    );
                }
            },
        )?;
    let index = &outcome.index;
    if args.json {
        println!("{}", serde_json::to_string_pretty(index)?);
    } else {
        print_index(index);
        println!("index: {}", outcome.index_path.display());
        for p in &outcome.pages {
            println!("page: {}", p.display());
        }
    }
    let seconds = index.run.first().map_or(0.0, |r| r.seconds);
    let count = |a: Action| {
        index
            .run
            .iter()
            .flat_map(|r| &r.captures)
            .filter(|c| c.action == a)
            .count()
    };
    info!(
        "batch done in {seconds:.1} s: {} assessed, {} kept, {} failed, {} not finished",
        count(Action::Assessed),
        count(Action::Reused),
        count(Action::Failed),
        count(Action::Pending)
    );
    if outcome.interrupted {
        return Err(Exit {
            code: EXIT_INTERRUPTED,
            message: format!(
                "interrupted: {} of {} captures not finished (finished logs are kept; run the same command again to resume)",
                index.counts.get("pending").copied().unwrap_or(0),
                index.sessions.len()
            ),
        }
        .into());
    }
    failures_exit(index)
}

fn failures_exit(index: &Index) -> Result<()> {
    let failed: Vec<&str> = index.failures().map(|e| e.capture.as_str()).collect();
    if failed.is_empty() {
        return Ok(());
    }
    Err(Exit {
        code: EXIT_CAPTURE_FAILED,
        message: format!(
            "{} of {} captures failed: {}",
            failed.len(),
            index.sessions.len(),
            failed.join(", ")
        ),
    }
    .into())
}

fn print_index(index: &Index) {
    let width = index
        .sessions
        .iter()
        .map(|e| e.capture.chars().count())
        .max()
        .unwrap_or(7)
        .max(7);
    println!(
        "{:<width$}  {:<11}  {:>7}  {:>8}  log",
        "capture", "status", "frames", "assessed"
    );
    for e in &index.sessions {
        let assessed = e.arms.iter().map(|a| a.assessed).max();
        println!(
            "{:<width$}  {:<11}  {:>7}  {:>8}  {}{}",
            e.capture,
            e.status.name(),
            e.frames_in.map_or("–".into(), |n| n.to_string()),
            assessed.map_or("–".into(), |n| n.to_string()),
            e.log.as_deref().unwrap_or("–"),
            e.error
                .as_deref()
                .map(|x| format!("  ({x})"))
                .unwrap_or_default()
        );
    }
    let c: Vec<String> = index
        .counts
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!("{} captures: {}", index.sessions.len(), c.join(", "));
}

/// `report --compare` of batch indexes: merged into `index.json` and the page in `out`.
pub(super) fn report_indexes(inputs: &[&PathBuf], out: &Path) -> Result<()> {
    if !inputs.iter().all(is_index_file) {
        bail!("give either session logs (.mcap) or batch indexes (.json), not both");
    }
    let loaded = inputs
        .iter()
        .map(|p| Ok((Index::load(p)?, (*p).clone())))
        .collect::<Result<Vec<_>, batch::BatchError>>()?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let merged = index::merge(&loaded, out)?;
    let path = out.join(index::file_name(None));
    merged.write(&path)?;
    let pages = index::write_pages(&merged, out)?;
    print_index(&merged);
    let pending = merged
        .sessions
        .iter()
        .filter(|e| e.status == Status::Pending)
        .count();
    if pending > 0 {
        warn!("{pending} capture(s) not finished in their shard: run those shards again");
    }
    println!("wrote {}", path.display());
    for p in &pages {
        println!("wrote {}", p.display());
    }
    Ok(())
}
