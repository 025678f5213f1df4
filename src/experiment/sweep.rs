//! The whole experiment over several captures: the paper's comparison with the bundled model
//! and with the exact keypoints, and the noise sweep.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::kinematics::anthropometry::Subject;
use crate::kinematics::ArmModelKind;

use super::{run_capture, ExperimentError, KeypointChoice, KeypointNoise, RunResult, Truth};

/// What to run.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentPlan {
    /// Captures with their ground-truth files.
    pub captures: Vec<(PathBuf, PathBuf)>,
    /// Arm model.
    pub model: ArmModelKind,
    /// Also the mobility weighting, for this subject.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mobility: Option<Subject>,
    /// Also run the bundled pose model (slow: pose inference on every frame).
    pub bundled: bool,
    /// Pixel noise levels (px) of the sweep, with the exact keypoints (0 is always run).
    pub pixel_sigmas: Vec<f64>,
    /// Depth noise (m) added at every sweep level.
    pub depth_sigma_m: f64,
    /// Noise draws per level (different seeds), averaged.
    pub repeats: u32,
    /// Seed of the first draw.
    pub seed: u64,
    /// Where the session logs go.
    pub work_dir: PathBuf,
}

/// One point of the noise sweep for one capture.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    /// Pixel noise (px).
    pub pixel_sigma: f64,
    /// Depth noise (m).
    pub depth_sigma_m: f64,
    /// Mean |δr − ‖Δq‖| (deg) over strokes and draws.
    pub mae_r_deg: Option<f64>,
    /// Mean |δl − ‖Δq‖| (deg).
    pub mae_l_deg: Option<f64>,
    /// Mean |δr − δr(exact)| (deg): how far the noise moves δr itself.
    pub dev_r_deg: Option<f64>,
    /// Mean |δl − δl(exact)| (deg).
    pub dev_l_deg: Option<f64>,
}

/// Results for one capture.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureResult {
    /// The capture.
    pub capture: PathBuf,
    /// Start configurations present.
    pub configs: Vec<u8>,
    /// Exact ground-truth keypoints.
    pub exact: RunResult,
    /// Bundled pose model, when run.
    pub bundled: Option<RunResult>,
    /// The sweep, in the order of the plan's levels.
    pub sweep: Vec<SweepPoint>,
}

/// Everything the experiment found.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentResult {
    /// The plan.
    pub plan: ExperimentPlan,
    /// Per capture.
    pub captures: Vec<CaptureResult>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Runs the plan; `progress` hears a line per run.
pub fn run_experiment(
    plan: &ExperimentPlan,
    progress: &mut dyn FnMut(&str),
) -> Result<ExperimentResult, ExperimentError> {
    std::fs::create_dir_all(&plan.work_dir).map_err(|e| ExperimentError::Log {
        path: plan.work_dir.clone(),
        what: e.to_string(),
    })?;
    let mut captures = Vec::new();
    for (ci, (capture, gt)) in plan.captures.iter().enumerate() {
        let truth = Truth::read(gt)?;
        let log = |name: &str| plan.work_dir.join(format!("capture{ci}-{name}.mcap"));
        let exact_choice = KeypointChoice::Truth {
            noise: KeypointNoise::default(),
            seed: plan.seed,
            lift: false,
        };
        progress(&format!("{}: exact keypoints", capture.display()));
        let exact = run_capture(
            capture,
            &truth,
            exact_choice,
            plan.model,
            plan.mobility.as_ref(),
            &log("exact"),
        )?;
        let bundled = if plan.bundled {
            progress(&format!("{}: bundled pose model", capture.display()));
            Some(run_capture(
                capture,
                &truth,
                KeypointChoice::Bundled,
                plan.model,
                plan.mobility.as_ref(),
                &log("bundled"),
            )?)
        } else {
            None
        };
        let mut sweep = Vec::new();
        for &sigma in &plan.pixel_sigmas {
            let noise = KeypointNoise {
                pixel_sigma: sigma,
                depth_sigma_m: plan.depth_sigma_m,
            };
            let (mut er, mut el, mut dr, mut dl) = (vec![], vec![], vec![], vec![]);
            let draws = if noise.is_none() {
                1
            } else {
                plan.repeats.max(1)
            };
            for k in 0..draws {
                progress(&format!(
                    "{}: {sigma} px, {} mm noise, draw {}/{draws}",
                    capture.display(),
                    plan.depth_sigma_m * 1000.0,
                    k + 1
                ));
                let choice = KeypointChoice::Truth {
                    noise,
                    seed: plan.seed.wrapping_add(1 + k as u64),
                    lift: false,
                };
                let run = run_capture(capture, &truth, choice, plan.model, None, &log("noisy"))?;
                for (s, x) in run.segments.iter().zip(&exact.segments) {
                    if let (Some(r), Some(l), Some(xr), Some(xl)) =
                        (s.delta_r_deg, s.delta_l_deg, x.delta_r_deg, x.delta_l_deg)
                    {
                        er.push((r - s.dq_true_deg).abs());
                        el.push((l - s.dq_true_deg).abs());
                        dr.push((r - xr).abs());
                        dl.push((l - xl).abs());
                    }
                }
            }
            sweep.push(SweepPoint {
                pixel_sigma: sigma,
                depth_sigma_m: plan.depth_sigma_m,
                mae_r_deg: mean(&er),
                mae_l_deg: mean(&el),
                dev_r_deg: mean(&dr),
                dev_l_deg: mean(&dl),
            });
        }
        let mut configs: Vec<u8> = truth.segments.iter().filter_map(|s| s.config).collect();
        configs.sort_unstable();
        configs.dedup();
        captures.push(CaptureResult {
            capture: capture.clone(),
            configs,
            exact,
            bundled,
            sweep,
        });
    }
    Ok(ExperimentResult {
        plan: plan.clone(),
        captures,
    })
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.digits$}"))
}

impl ExperimentResult {
    /// The paper's Fig. "viconRes" comparison and the sweep as Markdown.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let model = match self.plan.model {
            ArmModelKind::Reduced => "reduced (q1, q2, q4; ‖Δq‖ over q1, q2, q4)",
            ArmModelKind::Full => "full (q1…q4; ‖Δq‖ over all four)",
            ArmModelKind::Arm7 => "7-DoF (q1…q7)",
        };
        let _ = writeln!(s, "# manipulens experiment\n");
        let _ = writeln!(
            s,
            "Per stroke (hand 10 cm along a clock direction), δr = d/r and δl = d/l at the \
             stroke's start against the true joint motion ‖Δq‖. Model: {model}.\n"
        );
        for c in &self.captures {
            let _ = writeln!(s, "## {}\n", c.capture.display());
            let _ = write!(
                s,
                "| config | stroke | direction (hour) | true ‖Δq‖ [°] | δr exact kp [°] | δl exact kp [°] |"
            );
            if c.bundled.is_some() {
                let _ = write!(s, " δr bundled [°] | δl bundled [°] |");
            }
            let _ = writeln!(
                s,
                "\n|---|---|---|---|---|---|{}",
                if c.bundled.is_some() { "---|---|" } else { "" }
            );
            for (i, seg) in c.exact.segments.iter().enumerate() {
                let _ = write!(
                    s,
                    "| {} | {} {} | {} | {:.2} | {} | {} |",
                    seg.config.map_or("–".into(), |c| c.to_string()),
                    seg.stroke_hour,
                    seg.phase,
                    seg.hour,
                    seg.dq_true_deg,
                    opt(seg.delta_r_deg, 2),
                    opt(seg.delta_l_deg, 2)
                );
                if let Some(b) = &c.bundled {
                    let bs = &b.segments[i];
                    let _ = write!(
                        s,
                        " {} | {} |",
                        opt(bs.delta_r_deg, 2),
                        opt(bs.delta_l_deg, 2)
                    );
                }
                let _ = writeln!(s);
            }
            let _ = writeln!(
                s,
                "\nMean absolute error against ‖Δq‖ [°]:\n\n| config | keypoints | δr | δl | strokes |\n|---|---|---|---|---|"
            );
            for cfg in c.configs.iter().map(|c| Some(*c)).chain([None]) {
                let name = cfg.map_or("all".into(), |c| c.to_string());
                let runs = std::iter::once(("exact", &c.exact))
                    .chain(c.bundled.as_ref().map(|b| ("bundled model", b)));
                for (label, run) in runs {
                    let (r, l, n) = run.mean_abs_errors(cfg);
                    let _ = writeln!(
                        s,
                        "| {name} | {label} | {} | {} | {n} |",
                        opt(r, 2),
                        opt(l, 2)
                    );
                }
            }
            if self.plan.mobility.is_some() {
                let _ = writeln!(
                    s,
                    "\nMobility weighting (Υ = M⁻¹): d/r_M and d/l_M at the stroke's start against \
                     the true ‖Δq‖_M = √(Δqᵀ M(q_start) Δq) [√kg·m]:\n\n\
                     | config | stroke | direction (hour) | true ‖Δq‖_M | d/r_M exact kp | d/l_M exact kp |\n|---|---|---|---|---|---|"
                );
                for seg in &c.exact.segments {
                    let Some(m) = &seg.mobility else { continue };
                    let _ = writeln!(
                        s,
                        "| {} | {} {} | {} | {} | {} | {} |",
                        seg.config.map_or("–".into(), |c| c.to_string()),
                        seg.stroke_hour,
                        seg.phase,
                        seg.hour,
                        opt(m.dq_true, 4),
                        opt(m.delta_r, 4),
                        opt(m.delta_l, 4)
                    );
                }
                let _ = writeln!(
                    s,
                    "\nMean absolute error against ‖Δq‖_M [√kg·m]:\n\n| config | keypoints | d/r_M | d/l_M | strokes |\n|---|---|---|---|---|"
                );
                for cfg in c.configs.iter().map(|c| Some(*c)).chain([None]) {
                    let name = cfg.map_or("all".into(), |c| c.to_string());
                    let runs = std::iter::once(("exact", &c.exact))
                        .chain(c.bundled.as_ref().map(|b| ("bundled model", b)));
                    for (label, run) in runs {
                        let (r, l, n) = run.mean_abs_errors_mobility(cfg);
                        let _ = writeln!(
                            s,
                            "| {name} | {label} | {} | {} | {n} |",
                            opt(r, 4),
                            opt(l, 4)
                        );
                    }
                }
            }
            let _ = writeln!(
                s,
                "\nNoise sweep (exact keypoints + Gaussian pixel noise, depth noise {:.1} mm, {} draws):\n\n\
                 | σ [px] | mean \\|δr − ‖Δq‖\\| [°] | mean \\|δl − ‖Δq‖\\| [°] | mean \\|Δδr\\| [°] | mean \\|Δδl\\| [°] |\n|---|---|---|---|---|",
                self.plan.depth_sigma_m * 1000.0,
                self.plan.repeats
            );
            for p in &c.sweep {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} |",
                    p.pixel_sigma,
                    opt(p.mae_r_deg, 3),
                    opt(p.mae_l_deg, 3),
                    opt(p.dev_r_deg, 3),
                    opt(p.dev_l_deg, 3)
                );
            }
            let _ = writeln!(s);
        }
        s
    }

    /// Writes `experiment.md`, `experiment.json` and the sweep figure `noise_sweep.svg` into
    /// `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let titles: Vec<String> = self
            .captures
            .iter()
            .map(|c| {
                let name = c.capture.file_name().map_or_else(
                    || c.capture.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                );
                match c.configs.as_slice() {
                    [one] => format!("configuration {one} ({name})"),
                    _ => name,
                }
            })
            .collect();
        let svg = super::plot::sweep_svg(&self.captures, &titles).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("noise_sweep.svg"), svg)?;
        std::fs::write(dir.join("experiment.md"), self.markdown())?;
        let json = serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("experiment.json"), json)
    }
}
