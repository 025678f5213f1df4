//! The `manipulens` command line: argument parsing and error reporting only; the work is done
//! by the library.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use tracing::info;

use manipulens::simulate::{heatmap, planar};

/// Robust manipulability assessment of human arms from RGB-D captures
/// (ellipsoid radius r vs pseudo-ellipsoid radius l, Shahriari et al., IROS 2024).
#[derive(Parser)]
#[command(name = "manipulens", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulation studies of the paper.
    #[command(subcommand)]
    Simulate(Simulate),
}

#[derive(Subcommand)]
enum Simulate {
    /// The planar 2-DoF arm study: max |Δr| and |Δl| for configuration estimates off by a few
    /// degrees (paper Fig. "maxDeviation").
    Planar(PlanarArgs),
}

#[derive(Args)]
struct PlanarArgs {
    /// True configuration "q1,q2" in degrees; repeat for several. Default: 45,5  45,30  45,90.
    #[arg(long = "config", value_name = "Q1,Q2", value_parser = parse_pair)]
    configs: Vec<(f64, f64)>,
    /// Grid half-width in degrees.
    #[arg(long, default_value_t = 5.0)]
    range: f64,
    /// Grid step in degrees.
    #[arg(long, default_value_t = 0.5)]
    step: f64,
    /// Number of directions θₖ = 2πk/N.
    #[arg(long, default_value_t = 360)]
    directions: usize,
    /// Link lengths "l1,l2" in metres.
    #[arg(long, value_name = "L1,L2", value_parser = parse_pair, default_value = "0.3,0.3")]
    links: (f64, f64),
    /// Directory for the CSV and PNG files (created if missing).
    #[arg(long, short = 'o', default_value = "out/planar")]
    out_dir: PathBuf,
    /// Print the summary as JSON on stdout instead of a table.
    #[arg(long)]
    json: bool,
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    match parts.as_slice() {
        [a, b] => {
            let a: f64 = a.parse().map_err(|e| format!("{a:?}: {e}"))?;
            let b: f64 = b.parse().map_err(|e| format!("{b:?}: {e}"))?;
            if a.is_finite() && b.is_finite() {
                Ok((a, b))
            } else {
                Err("values must be finite".into())
            }
        }
        _ => Err(format!("expected two comma-separated numbers, got {s:?}")),
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(Simulate::Planar(args)) => simulate_planar(args),
    }
}

fn simulate_planar(args: PlanarArgs) -> Result<()> {
    let study = planar::PlanarStudy {
        arm: planar::PlanarArm {
            l1: args.links.0,
            l2: args.links.1,
        },
        range_deg: args.range,
        step_deg: args.step,
        directions: args.directions,
    };
    let configs = if args.configs.is_empty() {
        planar::DEFAULT_CONFIGURATIONS_DEG.to_vec()
    } else {
        args.configs
    };
    study.offsets_deg()?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create {}", args.out_dir.display()))?;
    let mut summaries = Vec::new();
    for q in configs {
        let grid = study.run(q)?;
        let stem = grid.file_stem();
        let csv = args.out_dir.join(format!("{stem}.csv"));
        std::fs::write(&csv, grid.to_csv())
            .with_context(|| format!("cannot write {}", csv.display()))?;
        let png = args.out_dir.join(format!("{stem}.png"));
        heatmap::write_heatmap(&grid, study.directions, &png)
            .with_context(|| format!("cannot write {}", png.display()))?;
        info!(csv = %csv.display(), png = %png.display(), "configuration ({}, {}) deg done", q.0, q.1);
        summaries.push(grid.summary());
    }
    if summaries.is_empty() {
        bail!("no configuration to simulate");
    }
    if args.json {
        let doc = serde_json::json!({
            "study": study,
            "summary": summaries,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "planar 2-DoF arm, links {} m / {} m, offsets ±{}° step {}°, {} directions",
            study.arm.l1, study.arm.l2, study.range_deg, study.step_deg, study.directions
        );
        println!(
            "{:>9} {:>9} {:>15} {:>15} {:>11}",
            "q1 [deg]", "q2 [deg]", "max|Δr| [m]", "max|Δl| [m]", "Δr/Δl"
        );
        for s in &summaries {
            println!(
                "{:>9} {:>9} {:>15.9} {:>15.9} {:>11.3}",
                s.q1_deg, s.q2_deg, s.max_abs_dr, s.max_abs_dl, s.ratio
            );
        }
        println!("CSV and PNG heatmaps in {}", args.out_dir.display());
    }
    Ok(())
}
