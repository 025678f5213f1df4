//! The `manipulens` command line: arguments (clap), their validation into the library's
//! plain options, and everything printed. The work is done by the library, which prints
//! nothing.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use tracing::info;

use manipulens::arm::subject::{DEFAULT_FOREARM, DEFAULT_UPPER_ARM};
use manipulens::arm::{ArmFit, LengthSource, SubjectPriors};
use manipulens::assess::{AssessOptions, Direction};
use manipulens::kinematics::anthropometry::{Segment, Sex, Subject};
use manipulens::kinematics::chain::builtin as chains;
use manipulens::kinematics::{ArmModelKind, Side};
use manipulens::pipeline::{
    self, AssessConfig, DepthImage, ImageLogging, Lengths, RunProgress, StopFlag, WorldUp,
};
use manipulens::pose::{
    BlazePose, BlazePoseConfig, OneEuroParams, OpenPose, OpenPoseConfig, OpenPoseJsonSource,
    PoseModel,
};
use manipulens::progress::Progress;
use manipulens::runtime::Threads;
use manipulens::simulate::chain::{assess_chain, CoreWeighting};
use manipulens::simulate::{heatmap, planar};
use manipulens::sink::layout;
use manipulens::source;
use manipulens::source::librealsense::{self, LiveSpec};

mod batch;
mod synth;

use batch as cli_batch;
pub use batch::Exit;

use synth as cli_synth;

/// Robust manipulability assessment of human arms from RGB-D captures
/// (ellipsoid radius r vs pseudo-ellipsoid radius l, Shahriari et al., IROS 2024).
#[derive(Parser)]
/// The command line.
#[command(name = "manipulens", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Assess a recorded capture: pose → 3-D keypoints → joint angles → r, l, δr, δl per
    /// direction, logged to MCAP for Foxglove.
    Assess(Box<AssessArgs>),
    /// Show what a capture holds: format, device, streams, calibration, frame counts, drops.
    Inspect(InspectArgs),
    /// Run a pose backend on images (files or folders): OpenPose-format keypoint JSON and an
    /// overlay PNG per image.
    Pose(PoseArgs),
    /// Simulation studies of the paper.
    #[command(subcommand)]
    Simulate(Simulate),
    /// The paper's clock-face experiment on captures with ground truth: δr, δl against the
    /// true ‖Δq‖ with the bundled model and with exact keypoints, plus a noise sweep.
    Experiment(ExperimentArgs),
    /// Turn a session log (MCAP from `assess`) into a report: HTML page with figures, Markdown
    /// summary, summary.json, optional per-frame CSV; `--compare` for several sessions.
    Report(ReportArgs),
    /// Render a synthetic RealSense capture of a humanoid performing a protocol, with ground
    /// truth (`<output>.gt.json`).
    Synth(cli_synth::SynthArgs),
    /// Write a Foxglove / Lichtblick layout (JSON, "Import layout from file") for logs written
    /// by `assess` with the same --arm, --hours, --direction, --images and --arm-fit: colour
    /// image with keypoints, 3-D scene, plots of r and l per direction and of q1…q4, frame
    /// status.
    Layout(LayoutArgs),
    /// List the connected RealSense cameras (name, serial, firmware, USB type), through
    /// librealsense (see the README for installing it).
    Devices(DevicesArgs),
}

#[derive(Args)]
struct DevicesArgs {
    /// Print the list as JSON.
    #[arg(long)]
    json: bool,
}

/// CLI mirrors of the library's option enums (the library does not depend on clap); each
/// variant's doc is its `--help` text.
macro_rules! cli_enum {
    ($(#[$m:meta])* $name:ident => $lib:path { $($(#[$vm:meta])* $v:ident),* $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
        pub enum $name { $($(#[$vm])* $v),* }
        impl From<$name> for $lib {
            fn from(v: $name) -> $lib {
                use $lib as L;
                match v { $($name::$v => L::$v),* }
            }
        }
    };
}

cli_enum! {
    /// `--model`.
    ModelArg => ArmModelKind {
        /// The paper's model: q1, q2, q4 with q3 held at 0 (3×3 Jacobian).
        Reduced,
        /// All four joints (3×4 Jacobian).
        Full,
    }
}

cli_enum! {
    /// `assess --model`.
    AssessModelArg => ArmModelKind {
        /// The paper's model: q1, q2, q4 with q3 held at 0 (3×3 Jacobian).
        Reduced,
        /// All four joints (3×4 Jacobian).
        Full,
        /// The 7-DoF arm: q1…q4, forearm rotation q5 and wrist q6, q7 from the hand landmarks
        /// (3×7 Jacobian of the hand centre).
        Arm7,
    }
}

cli_enum! {
    /// `--images`.
    ImagesArg => ImageLogging {
        /// Colour as JPEG, depth as 16UC1 mm.
        Jpeg,
        /// Colour as raw rgb8, depth as 16UC1 mm.
        Raw,
        /// No images.
        None,
    }
}

cli_enum! {
    /// `--depth-image`.
    DepthImageArg => DepthImage {
        /// As recorded, in the depth camera's own frame (`camera_depth`, with its calibration and
        /// transform). The lifting then aligns depth to colour only around the subject.
        Raw,
        /// Aligned to the colour camera like `rs2::align`, the whole frame every frame (slower).
        Aligned,
    }
}

cli_enum! {
    /// `--arm-fit`.
    ArmFitArg => ArmFit {
        /// The arm model fitted to the arm's own depth pixels (the default).
        Dense,
        /// Each joint on its 2-D keypoint's viewing ray, ranges from nine depth probes.
        Rays,
    }
}

cli_enum! {
    /// `--lengths`.
    LengthsArg => Lengths {
        /// This frame's measured |E − S| and |W − E|.
        Frame,
        /// The running per-session medians.
        Session,
    }
}

#[derive(Args)]
struct ExperimentArgs {
    /// Output folder (experiment.md, experiment.json, noise_sweep.svg, session logs under
    /// logs/, synthesised captures under captures/).
    #[arg(short, long, default_value = "out/experiment")]
    output: PathBuf,
    /// An existing capture with ground truth (repeatable) instead of synthesising: its ground
    /// truth is `<capture>.gt.json`, else the name with the extension replaced, unless `--gt`
    /// gives it (same order).
    #[arg(long = "capture")]
    captures: Vec<PathBuf>,
    /// Start configurations to synthesise (each its own capture), when no --capture is given.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    config: Vec<u8>,
    /// Inverse kinematics of the synthesised protocol.
    #[arg(long, value_enum, default_value_t = cli_synth::IkArg::Reduced)]
    ik: cli_synth::IkArg,
    /// Synthesised image size "WxH".
    #[arg(long, default_value = "640x480")]
    resolution: String,
    /// RealSense-like degradations of the synthesised images.
    #[arg(long, value_enum, default_value_t = cli_synth::NoiseArg::Realsense)]
    render_noise: cli_synth::NoiseArg,
    /// Ground-truth JSON of each `--capture`, in the same order.
    #[arg(long = "gt")]
    gts: Vec<PathBuf>,
    /// Arm model: `reduced` (q1, q2, q4; the paper) or `full`.
    #[arg(long, value_enum, default_value_t = ModelArg::Reduced)]
    model: ModelArg,
    #[command(flatten)]
    mobility: MobilityArgs,
    /// Pixel noise levels of the sweep (px, comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2,4")]
    noise_px: Vec<f64>,
    /// Depth noise added at every sweep level (mm).
    #[arg(long, default_value_t = 0.0)]
    noise_depth_mm: f64,
    /// Noise draws per level.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip the bundled pose model (the slow part).
    #[arg(long)]
    no_bundled: bool,
}

#[derive(Args)]
struct ReportArgs {
    /// The session log (MCAP written by `assess`); may be cut short by a crash.
    #[arg(required_unless_present = "compare")]
    session: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(short, long, default_value = "report")]
    output: PathBuf,
    /// Also write the per-frame CSV (one row per frame and arm) and its column documentation.
    #[arg(long)]
    csv: bool,
    /// Compare several session logs side by side (with SESSION, if given, as the first); or
    /// merge batch indexes (`index.json`, the shards' `index-K-of-N.json`) into `index.json`
    /// and `compare.html` in the output folder.
    #[arg(long, num_args = 1.., value_name = "MCAP|INDEX")]
    compare: Vec<PathBuf>,
}

#[derive(Args)]
struct InspectArgs {
    /// The capture (RealSense .bag, ...).
    capture: PathBuf,
    /// Machine-readable JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Pose backends.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    /// MediaPipe BlazePose GHUM full (bundled ONNX model), mapped to BODY-25.
    Blazepose,
    /// OpenPose BODY_25 as ONNX (user-supplied model, see models/README.md).
    Openpose,
}

#[derive(Args)]
struct PoseSelection {
    /// Pose backend.
    #[arg(long, value_enum, default_value_t = Backend::Blazepose)]
    pose: Backend,
    /// Model file (ONNX) of the backend; default: the bundled BlazePose model, or
    /// $MANIPULENS_OPENPOSE_MODEL for OpenPose.
    #[arg(long)]
    pose_model: Option<PathBuf>,
    /// OpenPose network input size, as OpenPose's --net_resolution.
    #[arg(long, default_value = "-1x368")]
    net_resolution: String,
}

impl PoseSelection {
    /// The backend, with `threads` for its inference session.
    fn build(&self, threads: manipulens::runtime::Threads) -> Result<(Box<dyn PoseModel>, String)> {
        Ok(match self.pose {
            Backend::Blazepose => {
                let model = BlazePose::new(BlazePoseConfig {
                    model_path: self.pose_model.clone(),
                    threads,
                    ..Default::default()
                })?;
                let name = model.name().to_string();
                (Box::new(model), name)
            }
            Backend::Openpose => (
                Box::new(OpenPose::new(OpenPoseConfig {
                    model_path: self.pose_model.clone(),
                    net_resolution: self
                        .net_resolution
                        .parse()
                        .map_err(|e| anyhow::anyhow!("--net-resolution: {e}"))?,
                    // The network takes seconds a frame on a CPU, far more than every other
                    // stage together: it gets every core even inside the pipeline.
                    threads: manipulens::runtime::Threads {
                        intra: manipulens::runtime::Threads::standalone().intra,
                        ..threads
                    },
                    ..Default::default()
                })?),
                format!("openpose-body25 {}", self.net_resolution),
            ),
        })
    }
}

#[derive(Args)]
struct PoseArgs {
    /// Images (PNG/JPEG), folders of them, or captures (RealSense .bag, .db3, .mcap, or an
    /// image folder with calibration.toml): every frame of a capture, or `--frames`.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output folder for `<name>_keypoints.json` and `<name>_pose.png` (images), and
    /// `<capture>_<frame:012>_keypoints.json` (captures).
    #[arg(short, long, default_value = "out/pose")]
    output: PathBuf,
    /// Frame range START:END of the captures (indices, END exclusive).
    #[arg(long, value_parser = parse_range)]
    frames: Option<(u64, u64)>,
    #[command(flatten)]
    backend: PoseSelection,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ArmChoice {
    Right,
    Left,
    Both,
}

/// The arms and directions of a session: they name the log's arm topics and per-direction
/// fields, so `assess` and `layout` take them alike.
#[derive(Args)]
struct ArmsAndDirections {
    /// Which arm (the paper assesses the right one).
    #[arg(long, value_enum, default_value_t = ArmChoice::Right)]
    arm: ArmChoice,
    /// Clock hours of the horizontal directions (comma-separated; 3 = the subject's right,
    /// 6 = towards the body, 9 = left, 12 = forward).
    #[arg(long, value_delimiter = ',', default_value = "3,4,5,6,7,8,9")]
    hours: Vec<f64>,
    /// Extra custom direction "x,y,z" in the assessment frame (repeatable).
    #[arg(long = "direction", value_name = "X,Y,Z", value_parser = parse_triple)]
    directions: Vec<[f64; 3]>,
}

impl ArmsAndDirections {
    /// The arms, in the order they are assessed.
    fn arms(&self) -> Vec<Side> {
        match self.arm {
            ArmChoice::Right => vec![Side::Right],
            ArmChoice::Left => vec![Side::Left],
            ArmChoice::Both => vec![Side::Right, Side::Left],
        }
    }

    /// The directions: the hours, then the custom vectors (labels `h<hour>`, `v<index>`).
    fn directions(&self) -> Result<Vec<Direction>> {
        let mut directions: Vec<Direction> =
            self.hours.iter().map(|&h| Direction::hour(h)).collect();
        for (i, v) in self.directions.iter().enumerate() {
            directions.push(Direction::vector(i, *v)?);
        }
        if directions.is_empty() {
            bail!("no direction to assess");
        }
        Ok(directions)
    }
}

#[derive(Args)]
struct LayoutArgs {
    /// Output layout file (JSON).
    #[arg(short, long, default_value = "layout.json")]
    output: PathBuf,
    #[command(flatten)]
    session: ArmsAndDirections,
    /// The session's image logging: `none` leaves out the image panel.
    #[arg(long, value_enum, default_value_t = ImagesArg::Jpeg)]
    images: ImagesArg,
    /// The session's arm fit: `rays` logs no arm point cloud, so the 3-D panel names none.
    #[arg(long, value_enum, default_value_t = ArmFitArg::Dense)]
    arm_fit: ArmFitArg,
    /// The session's weighting: `mobility` adds plots of the mobility ellipsoid's r and l.
    #[arg(long, value_enum, default_value_t = WeightingArg::Velocity)]
    weighting: WeightingArg,
}

#[derive(Args)]
struct AssessArgs {
    /// The capture(s): RealSense .bag / .db3, realsense-ros .db3 / .mcap, image folders, or
    /// folders of them. One capture file with `-o FILE.mcap` is a single run; several inputs,
    /// a folder of captures or any batch option make a batch into the folder `-o DIR` (one
    /// log per capture, `index.json`, `compare.html`).
    #[arg(required_unless_present = "live", value_name = "CAPTURE")]
    captures: Vec<PathBuf>,
    /// Assess a connected RealSense camera live, through librealsense: the first camera, or
    /// the one with this serial number (`manipulens devices` lists them). The run is causal;
    /// frames the pipeline cannot keep up with are dropped at the camera, counted and logged.
    /// For tests only, `software:CAPTURE` plays a recording into a librealsense software
    /// device standing in for a camera (at its recorded rate; in lock step with the pipeline
    /// when MANIPULENS_SOFTWARE_LOCKSTEP=1).
    #[arg(long, value_name = "SERIAL", num_args = 0..=1, default_missing_value = "",
        conflicts_with_all = ["captures", "via_sdk"])]
    live: Option<String>,
    /// Read the capture by librealsense's own playback instead of this crate's readers
    /// (not in real time: every frame; the run is causal).
    #[arg(long)]
    via_sdk: bool,
    /// `--live`: colour and depth width.
    #[arg(long, default_value_t = 640, requires = "live")]
    width: u32,
    /// `--live`: colour and depth height.
    #[arg(long, default_value_t = 480, requires = "live")]
    height: u32,
    /// `--live`: frames per second.
    #[arg(long, default_value_t = 30, requires = "live")]
    fps: u32,
    /// `--live`: also record the session with librealsense's own recorder (a `.bag` as the
    /// SDK writes it); Ctrl-C ends the recording and the log cleanly.
    #[arg(long, value_name = "FILE.bag", requires = "live")]
    record: Option<PathBuf>,
    /// Output MCAP file (default session.mcap); for a batch, the output folder.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Batch: also look into the subfolders of the folders given.
    #[arg(long)]
    recursive: bool,
    /// Batch: captures assessed side by side (at most one per core of --threads, whose cores
    /// are shared between them).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Batch: only the K-th of N deterministic shares of the captures (1 ≤ K ≤ N; capture i
    /// of the sorted list goes to share i mod N + 1), for job arrays over several machines;
    /// the index is then `index-K-of-N.json` (merge with `report --compare`).
    #[arg(long, value_name = "K/N")]
    shard: Option<manipulens::batch::Shard>,
    /// Batch: redo captures whose finished log matches the input and the options.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    session: ArmsAndDirections,
    /// Arm model: `reduced` = q1, q2, q4 with q3 held at 0 (the paper), `full` = q1..q4,
    /// `arm7` = q1..q7 (forearm and wrist from the hand landmarks, Jacobian of the hand centre).
    #[arg(long, value_enum, default_value_t = AssessModelArg::Reduced)]
    model: AssessModelArg,
    /// Also write a Foxglove / Lichtblick layout for the log beside it,
    /// `<log stem>.layout.json` (as `manipulens layout` with this run's options).
    #[arg(long)]
    layout: bool,
    /// Hand displacement d for δr = d/r and δl = d/l (m).
    #[arg(long, default_value_t = 0.1)]
    displacement: f64,
    /// Frame range START:END (indices, END exclusive); other frames are recorded as skipped.
    #[arg(long, value_parser = parse_range)]
    frames: Option<(u64, u64)>,
    /// World up: auto (accelerometer if recorded, else camera upright), accel, camera, or x,y,z
    /// in the colour camera frame.
    #[arg(long, default_value = "auto", value_parser = parse_world_up)]
    world_up: WorldUp,
    /// How colour/depth images are logged.
    #[arg(long, value_enum, default_value_t = ImagesArg::Jpeg)]
    images: ImagesArg,
    /// Depth image in the log: as recorded in the depth camera's frame (the lifting then
    /// aligns only around the subject), or aligned to colour for the whole frame (slower).
    #[arg(long, value_enum, default_value_t = DepthImageArg::Raw)]
    depth_image: DepthImageArg,
    /// Segment lengths in the Jacobian: per-session medians or this frame's measurement.
    #[arg(long, value_enum, default_value_t = LengthsArg::Session)]
    lengths: LengthsArg,
    #[command(flatten)]
    backend: PoseSelection,
    /// Take the 2-D keypoints from a folder of OpenPose `--write_json` files (one per frame, in
    /// frame order) instead of running a pose model.
    #[arg(long, conflicts_with = "pose")]
    keypoints_json: Option<PathBuf>,
    /// With `--keypoints-json`: use only the files' 2-D keypoints and lift them from the
    /// capture's depth, ignoring `pose_keypoints_3d` (replays what `--write-json` wrote).
    #[arg(long, requires = "keypoints_json")]
    ignore_3d: bool,
    /// Also write the subject's keypoints of every frame as OpenPose `--write_json` files,
    /// `<capture>_<frame:012>_keypoints.json` (2-D in pixels; `pose_keypoints_3d` in metres in
    /// the colour camera frame where the arm stage placed the joint), into this folder.
    #[arg(long, value_name = "DIR")]
    write_json: Option<PathBuf>,
    /// Write a faster, seekable log instead of the crash-safe one.
    #[arg(long)]
    no_crash_safe: bool,
    /// Smooth the subject's 2-D keypoints over time with a One Euro filter (off by default, as
    /// in the paper).
    #[arg(long)]
    smooth: bool,
    /// One Euro cutoff at rest (Hz); lower = smoother when still.
    #[arg(long, default_value_t = OneEuroParams::default().min_cutoff_hz, requires = "smooth")]
    smooth_min_cutoff: f64,
    /// One Euro speed coefficient (per px/s); higher = less lag when moving.
    #[arg(long, default_value_t = OneEuroParams::default().beta, requires = "smooth")]
    smooth_beta: f64,
    /// Cores the run may use (default: all). Inference gets N intra-op threads (at most 4)
    /// that sleep between parallel sections; the reader, arm and writer stages are one thread
    /// each, and OpenCV's own parallel loops are off (its images here are too small to gain
    /// from them).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// The subject's measured upper-arm length, shoulder to elbow joint centre (m): trusted
    /// over everything else.
    #[arg(long, value_name = "M")]
    upper_arm: Option<f64>,
    /// The subject's measured forearm length, elbow to wrist joint centre (m).
    #[arg(long, value_name = "M")]
    forearm: Option<f64>,
    /// The subject's height (m): segment lengths from published proportions (Winter) where
    /// not measured, instead of learning them from side-on views.
    #[arg(long, value_name = "M")]
    subject_height: Option<f64>,
    /// How the arm's joints are placed in 3-D: the arm model fitted to its depth pixels, or
    /// each joint kept on its keypoint's viewing ray (the first method, for comparison).
    #[arg(long, value_enum, default_value_t = ArmFitArg::Dense)]
    arm_fit: ArmFitArg,
    /// Frame-by-frame results: no smoothing of the joint angles over the recording (which
    /// uses the half second after each frame).
    #[arg(long)]
    causal: bool,
    #[command(flatten)]
    mobility: MobilityArgs,
}

/// `--weighting` and the subject its mobility tensor is scaled to (`assess`, `experiment`).
#[derive(Args)]
struct MobilityArgs {
    /// `mobility`: also the mobility ellipsoid `Λ = J M⁻¹(q) Jᵀ` from the subject's segment
    /// inertias (de Leva 1996): in `assess` logged as `r_mobility_<dir>`, `l_mobility_<dir>`,
    /// … beside the velocity ellipsoid's fields; in `experiment` its d/r and d/l compared with
    /// the true inertia-weighted joint motion ‖Δq‖_M = √(Δqᵀ M Δq).
    #[arg(long, value_enum, default_value_t = WeightingArg::Velocity)]
    weighting: WeightingArg,
    /// The subject's body mass (kg) for the mobility tensor (default: de Leva's mean subject,
    /// 73.0 kg male / 61.9 kg female).
    #[arg(long, value_name = "KG")]
    subject_mass: Option<f64>,
    /// Which of de Leva's segment tables the mobility tensor uses.
    #[arg(long, value_enum, default_value_t = SexArg::Male)]
    subject_sex: SexArg,
}

impl MobilityArgs {
    /// The subject of the mobility weighting, `None` for the velocity weighting.
    fn subject(&self, height_m: Option<f64>) -> Result<Option<Subject>> {
        match self.weighting {
            WeightingArg::Velocity => Ok(None),
            WeightingArg::Mobility => {
                Subject::new(self.subject_mass, height_m, self.subject_sex.into())
                    .map(Some)
                    .map_err(anyhow::Error::msg)
            }
        }
    }
}

fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
        _ => Err(format!(
            "expected three finite comma-separated numbers, got {s:?}"
        )),
    }
}

fn parse_range(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s.split_once(':').ok_or("expected START:END")?;
    let a: u64 = if a.is_empty() {
        0
    } else {
        a.parse().map_err(|e| format!("{a:?}: {e}"))?
    };
    let b: u64 = if b.is_empty() {
        u64::MAX
    } else {
        b.parse().map_err(|e| format!("{b:?}: {e}"))?
    };
    if a >= b {
        return Err("START must be below END".into());
    }
    Ok((a, b))
}

fn parse_world_up(s: &str) -> Result<WorldUp, String> {
    match s {
        "auto" => Ok(WorldUp::Auto),
        "accel" | "accelerometer" => Ok(WorldUp::Accelerometer),
        "camera" => Ok(WorldUp::CameraUpright),
        v => {
            let t = parse_triple(v)?;
            if t.iter().map(|x| x * x).sum::<f64>() == 0.0 {
                return Err("world up must not be zero".into());
            }
            Ok(WorldUp::Vector(t))
        }
    }
}

#[derive(Subcommand)]
enum Simulate {
    /// The planar 2-DoF arm study: max |Δr| and |Δl| for configuration estimates off by a few
    /// degrees (paper Fig. "maxDeviation").
    Planar(PlanarArgs),
    /// Radii, r, l, δr, δl of any kinematic chain at given configurations: a built-in
    /// (arm4-right, arm4-left, arm7-right, arm7-left, panda), a TOML joint list or DH table, or a
    /// URDF.
    Chain(ChainArgs),
}

cli_enum! {
    /// `--weighting`.
    WeightingArg => CoreWeighting {
        /// Υ = I: the velocity ellipsoid (r, l in m/rad; δ in rad).
        Velocity,
        /// Υ = M⁻¹(q): the mobility tensor from the chain's inertial data (r, l in m/s per N·s).
        Mobility,
    }
}

cli_enum! {
    /// `--subject-sex`.
    SexArg => Sex {
        /// De Leva's male table.
        Male,
        /// De Leva's female table.
        Female,
    }
}

#[derive(Args)]
struct ChainArgs {
    /// The chain: a built-in name, a `.toml` description or a `.urdf` file.
    chain: String,
    /// For a URDF: the end link (default: the one leaf link).
    #[arg(long, value_name = "LINK")]
    end: Option<String>,
    /// Set a description parameter, e.g. `--param forearm=0.27` (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    params: Vec<(String, f64)>,
    /// A configuration "q1,q2,…" in radians (repeatable).
    #[arg(long = "q", value_name = "Q1,Q2,…", value_parser = parse_list, allow_hyphen_values = true)]
    q: Vec<Vec<f64>>,
    /// Configurations from a JSON file: an array of arrays of radians.
    #[arg(long, value_name = "FILE")]
    q_file: Option<PathBuf>,
    /// This many configurations drawn uniformly within the joint limits (±π where a joint has
    /// none).
    #[arg(long, value_name = "N")]
    random: Option<usize>,
    /// Seed of `--random`.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Clock hours in the base frame's x–y plane (x = 12 o'clock, y = 9 o'clock).
    #[arg(long, value_delimiter = ',', default_value = "3,4,5,6,7,8,9")]
    hours: Vec<f64>,
    /// Extra direction "x,y,z" in the base frame (repeatable).
    #[arg(long = "direction", value_name = "X,Y,Z", value_parser = parse_triple)]
    directions: Vec<[f64; 3]>,
    /// End-point displacement d for δr = d/r and δl = d/l (m).
    #[arg(long, default_value_t = 0.1)]
    displacement: f64,
    /// The core matrix's weighting Υ.
    #[arg(long, value_enum, default_value_t = WeightingArg::Velocity)]
    weighting: WeightingArg,
    /// Body mass (kg) for anthropometric bodies (default: de Leva's mean subject).
    #[arg(long, value_name = "KG")]
    subject_mass: Option<f64>,
    /// Stature (m): scales the human arms' segment lengths not set with `--param`.
    #[arg(long, value_name = "M")]
    subject_height: Option<f64>,
    /// Which of de Leva's tables.
    #[arg(long, value_enum, default_value_t = SexArg::Male)]
    subject_sex: SexArg,
    /// Also print the full 6-row geometric Jacobian.
    #[arg(long)]
    twist: bool,
    /// Also the force ellipsoid, the dual of the chosen one (core `Λ⁻¹`).
    #[arg(long)]
    force: bool,
    /// Print JSON on stdout instead of a table.
    #[arg(long)]
    json: bool,
}

fn parse_param(s: &str) -> Result<(String, f64), String> {
    let (k, v) = s.split_once('=').ok_or("expected NAME=VALUE")?;
    let v: f64 = v.trim().parse().map_err(|e| format!("{v:?}: {e}"))?;
    if !v.is_finite() {
        return Err("the value must be finite".into());
    }
    Ok((k.trim().to_string(), v))
}

fn parse_list(s: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err("values must be finite".into())
    }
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

/// Runs one command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(Simulate::Planar(args)) => simulate_planar(args),
        Command::Simulate(Simulate::Chain(args)) => simulate_chain(args),
        Command::Inspect(args) => inspect(args),
        Command::Assess(args) => assess(*args),
        Command::Pose(args) => pose(args),
        Command::Experiment(args) => experiment(args),
        Command::Report(args) => report(args),
        Command::Synth(args) => cli_synth::run(args),
        Command::Layout(args) => layout(args),
        Command::Devices(args) => devices(args),
    }
}

/// The layout options of a session with these arms, directions, images and arm fit.
fn layout_options(
    arms: Vec<Side>,
    directions: Vec<Direction>,
    images: ImageLogging,
    arm_fit: ArmFit,
    mobility: bool,
) -> layout::LayoutOptions {
    layout::LayoutOptions {
        arms,
        directions,
        images: images != ImageLogging::None,
        arm_points: arm_fit == ArmFit::Dense,
        mobility,
    }
}

fn layout(args: LayoutArgs) -> Result<()> {
    let options = layout_options(
        args.session.arms(),
        args.session.directions()?,
        args.images.into(),
        args.arm_fit.into(),
        args.weighting == WeightingArg::Mobility,
    );
    layout::write_layout(&args.output, &options)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    println!("layout: {}", args.output.display());
    Ok(())
}

fn experiment(args: ExperimentArgs) -> Result<()> {
    use manipulens::experiment::{run_experiment, ExperimentPlan};
    if !args.gts.is_empty() && args.gts.len() != args.captures.len() {
        bail!(
            "{} --gt for {} --capture: give one per capture or none",
            args.gts.len(),
            args.captures.len()
        );
    }
    if args.noise_px.iter().any(|s| !(s.is_finite() && *s >= 0.0))
        || !(args.noise_depth_mm.is_finite() && args.noise_depth_mm >= 0.0)
    {
        bail!("noise levels must be finite and non-negative");
    }
    let captures = if args.captures.is_empty() {
        use manipulens::synth::{Degradations, IkModel, StartConfig, SynthOptions};
        let configs = args
            .config
            .iter()
            .map(|c| match c {
                1 => Ok(StartConfig::One),
                2 => Ok(StartConfig::Two),
                _ => Err(anyhow::anyhow!("--config takes 1 and/or 2, got {c}")),
            })
            .collect::<Result<Vec<_>>>()?;
        let (w, h) = args
            .resolution
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
            .ok_or_else(|| {
                anyhow::anyhow!("--resolution must be WxH, got {:?}", args.resolution)
            })?;
        let opts = SynthOptions {
            width: w,
            height: h,
            degradations: match args.render_noise {
                cli_synth::NoiseArg::None => Degradations::none(),
                cli_synth::NoiseArg::Realsense => Degradations::realsense(),
            },
            seed: args.seed,
            ..SynthOptions::default()
        };
        let ik = match args.ik {
            cli_synth::IkArg::Reduced => IkModel::Reduced,
            cli_synth::IkArg::Full => IkModel::Full,
        };
        info!("synthesising {} capture(s) at {w}x{h}", configs.len());
        manipulens::experiment::synthesize(&args.output.join("captures"), &configs, ik, &opts)?
    } else {
        args.captures
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let gt = args
                    .gts
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| manipulens::experiment::ground_truth_path(c));
                (c.clone(), gt)
            })
            .collect()
    };
    let mobility = args.mobility.subject(None)?;
    let plan = ExperimentPlan {
        captures,
        model: args.model.into(),
        mobility,
        bundled: !args.no_bundled,
        pixel_sigmas: args.noise_px.clone(),
        depth_sigma_m: args.noise_depth_mm / 1000.0,
        repeats: args.repeats,
        seed: args.seed,
        work_dir: args.output.join("logs"),
    };
    let result = run_experiment(&plan, &mut |line| info!("{line}"))?;
    result
        .write(&args.output)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    println!("{}", result.markdown());
    println!("written: {}", args.output.join("experiment.md").display());
    Ok(())
}

fn report(args: ReportArgs) -> Result<()> {
    use manipulens::report;
    let options = report::ReportOptions { csv: args.csv };
    let inputs: Vec<&PathBuf> = args.session.iter().chain(&args.compare).collect();
    if inputs.iter().any(cli_batch::is_index_file) {
        return cli_batch::report_indexes(&inputs, &args.output);
    }
    let out = if args.compare.is_empty() {
        let log = args.session.context("a session log is required")?;
        report::write_report(&log, &args.output, options)?
    } else {
        let logs: Vec<PathBuf> = args.session.into_iter().chain(args.compare).collect();
        report::write_comparison(&logs, &args.output, options)?
    };
    for (log, complete, assessed) in &out.sessions {
        println!(
            "{}: {} frames assessed{}",
            log.display(),
            assessed,
            if *complete { "" } else { "; INCOMPLETE log" }
        );
    }
    for f in &out.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn pose(args: PoseArgs) -> Result<()> {
    let (mut backend, name) = args
        .backend
        .build(manipulens::runtime::Threads::standalone())?;
    let (captures, images): (Vec<PathBuf>, Vec<PathBuf>) = args
        .inputs
        .iter()
        .cloned()
        .partition(|p| manipulens::pose::capture::is_capture(p));
    for capture in &captures {
        let r = manipulens::pose::capture::run_on_capture(
            capture,
            args.frames,
            backend.as_mut(),
            &args.output,
        )
        .with_context(|| format!("pose on {}", capture.display()))?;
        println!(
            "{}: {} frame(s), {} with people → {}",
            r.capture.display(),
            r.files,
            r.frames_with_people,
            args.output.display()
        );
    }
    if images.is_empty() {
        info!(backend = %name, captures = captures.len(), "pose done");
        return Ok(());
    }
    if args.frames.is_some() && captures.is_empty() {
        bail!("--frames is for captures; the inputs are images");
    }
    let results = manipulens::pose::run_on_images(&images, backend.as_mut(), &args.output)?;
    for r in &results {
        println!(
            "{}: {} person(s) → {}, {}",
            r.image.display(),
            r.persons.len(),
            r.json.display(),
            r.overlay.display()
        );
    }
    info!(backend = %name, images = results.len(), "pose done");
    Ok(())
}

fn inspect(args: InspectArgs) -> Result<()> {
    let info = source::inspect::inspect(&args.capture)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        println!("{info}");
    }
    Ok(())
}

/// The assess options, validated once, with the backend's name.
fn assess_config(args: &AssessArgs, pose_backend: String) -> Result<AssessConfig> {
    let directions = args.session.directions()?;
    if !(args.displacement.is_finite() && args.displacement > 0.0) {
        bail!("--displacement must be a positive number of metres");
    }
    let smoothing = args.smooth.then_some(OneEuroParams {
        min_cutoff_hz: args.smooth_min_cutoff,
        beta: args.smooth_beta,
        ..OneEuroParams::default()
    });
    if let Some(p) = &smoothing {
        if !(p.min_cutoff_hz > 0.0 && p.min_cutoff_hz.is_finite() && p.beta >= 0.0) {
            bail!("--smooth-min-cutoff must be positive and --smooth-beta non-negative");
        }
    }
    let subject = SubjectPriors {
        upper_arm_m: args.upper_arm,
        forearm_m: args.forearm,
        height_m: args.subject_height,
    };
    subject.validate()?;
    if args.mobility.weighting == WeightingArg::Velocity && args.mobility.subject_mass.is_some() {
        bail!("--subject-mass is for --weighting mobility");
    }
    let mobility = args.mobility.subject(args.subject_height)?;
    let live = live_spec(args)?;
    Ok(AssessConfig {
        subject,
        input: match &live {
            Some(spec) => spec.display_path(),
            None => args.captures[0].clone(),
        },
        output: args
            .output
            .clone()
            .unwrap_or_else(|| PathBuf::from("session.mcap")),
        arms: args.session.arms(),
        assess: AssessOptions {
            model: args.model.into(),
            directions,
            displacement: args.displacement,
            mobility,
        },
        frames: args.frames,
        world_up: args.world_up,
        images: args.images.into(),
        depth_image: args.depth_image.into(),
        lengths: args.lengths.into(),
        crash_safe: !args.no_crash_safe,
        pose_backend,
        smoothing,
        arm_fit: args.arm_fit.into(),
        // A live source has no future frames to smooth with.
        causal: args.causal || live.is_some(),
        write_json: args.write_json.clone(),
        live,
    })
}

/// What `--live` / `--via-sdk` ask for.
fn live_spec(args: &AssessArgs) -> Result<Option<LiveSpec>> {
    if args.via_sdk {
        return Ok(Some(LiveSpec::Playback(args.captures[0].clone())));
    }
    let Some(live) = &args.live else {
        return Ok(None);
    };
    if let Some(path) = live.strip_prefix(librealsense::SOFTWARE_PREFIX) {
        if args.record.is_some() {
            bail!("--record needs a camera (the SDK records a device, not the test device)");
        }
        return Ok(Some(LiveSpec::Software {
            path: PathBuf::from(path),
            lockstep: std::env::var(librealsense::LOCKSTEP_ENV).is_ok_and(|v| v == "1"),
        }));
    }
    if args.width == 0 || args.height == 0 || args.fps == 0 {
        bail!("--width, --height and --fps must be positive");
    }
    Ok(Some(LiveSpec::Device {
        serial: (!live.is_empty()).then(|| live.clone()),
        width: args.width,
        height: args.height,
        fps: args.fps,
        record: args.record.clone(),
    }))
}

/// `manipulens devices`.
fn devices(args: DevicesArgs) -> Result<()> {
    let list = librealsense::list_devices()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    if list.is_empty() {
        println!("no RealSense camera connected (librealsense found none)");
        return Ok(());
    }
    for d in &list {
        println!(
            "{}  serial {}  firmware {}  USB {}{}",
            d.name,
            d.serial,
            d.firmware,
            if d.usb_type.is_empty() {
                "?"
            } else {
                &d.usb_type
            },
            if d.imu { "  IMU" } else { "" }
        );
    }
    Ok(())
}

/// The progress line: redrawn on a terminal twice a second, else logged every 10 s.
fn progress_printer() -> impl FnMut(RunProgress) {
    let is_tty = std::io::stderr().is_terminal();
    let every_s = if is_tty { 0.5 } else { 10.0 };
    let mut last = Instant::now();
    let mut last_frames = 0;
    move |p: RunProgress| {
        let since = last.elapsed().as_secs_f64();
        if since <= every_s {
            return;
        }
        if let Some(latency) = p.latency_ms {
            // Live: the rate since the last line, and how far behind the camera the pose is.
            let fps = (p.frames - last_frames) as f64 / since;
            last_frames = p.frames;
            if is_tty {
                eprint!("\r{}", Progress::live_line(p.frames, fps, latency));
            } else {
                info!(
                    frames = p.frames,
                    fps = format!("{fps:.1}"),
                    latency_ms = format!("{latency:.0}"),
                    "live"
                );
            }
            last = Instant::now();
            return;
        }
        let fps = p.frames as f64 / p.elapsed_s;
        let progress = Progress::new(p.share, p.elapsed_s);
        if is_tty {
            eprint!("\r{}", progress.bar(p.frames, fps));
        } else {
            info!(
                frames = p.frames,
                fps = format!("{fps:.1}"),
                done = progress.percent(),
                eta = progress.eta(),
                "progress"
            );
        }
        last = Instant::now();
    }
}

fn assess(args: AssessArgs) -> Result<()> {
    if cli_batch::is_batch(&args) {
        if args.via_sdk {
            bail!("--via-sdk reads one capture file");
        }
        return cli_batch::run(args);
    }
    // Options first: a mistake in them is reported before a model is loaded.
    assess_config(&args, String::new())?;
    let (mut pose, backend_name): (Box<dyn PoseModel>, String) = match &args.keypoints_json {
        Some(dir) => (
            Box::new(OpenPoseJsonSource::open(dir)?.with_3d(!args.ignore_3d)),
            format!(
                "openpose-json {}{}",
                dir.display(),
                if args.ignore_3d { " (2-D only)" } else { "" }
            ),
        ),
        None => {
            let cores = Threads::cores_or_all(args.threads.map(usize::from));
            // Colour conversion and the 256 × 256 crop are too small to split: OpenCV's
            // worker threads only took cores from the stages.
            opencv::core::set_num_threads(1).context("cannot set OpenCV's threads")?;
            args.backend.build(Threads::pipelined_on(cores))?
        }
    };
    let config = assess_config(&args, backend_name)?;
    let stop = StopFlag::default();
    let handler_stop = stop.clone();
    ctrlc::set_handler(move || handler_stop.stop()).context("cannot install the Ctrl-C handler")?;
    info!(input = %config.input.display(), output = %config.output.display(), "assessing");
    let result = pipeline::run_assess(&config, pose.as_mut(), &stop, &mut progress_printer());
    if std::io::stderr().is_terminal() {
        eprintln!();
    }
    let summary = result?;
    // The layout once the log is finished (also when interrupted: the log holds every frame).
    let layout_file = if args.layout {
        let path = layout::layout_path_for(&config.output);
        let options = layout_options(
            config.arms.clone(),
            config.assess.directions.clone(),
            config.images,
            config.arm_fit,
            config.assess.mobility.is_some(),
        );
        layout::write_layout(&path, &options)
            .with_context(|| format!("cannot write the layout {}", path.display()))?;
        Some(path)
    } else {
        None
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary, &config);
    }
    if let Some(path) = &layout_file {
        // stdout stays pure JSON with --json.
        let line = format!(
            "layout: {} (Foxglove / Lichtblick: Import layout from file)",
            path.display()
        );
        if args.json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    }
    // A camera (or the software device standing in for one) runs until Ctrl-C.
    let camera = matches!(
        config.live,
        Some(LiveSpec::Device { .. } | LiveSpec::Software { .. })
    );
    if summary.interrupted && camera {
        // Ctrl-C is how a live session ends: the log (and any recording) is finished.
        eprintln!(
            "stopped after {} frames; the log {} is finished{}",
            summary.frames_in,
            config.output.display(),
            args.record
                .as_ref()
                .map(|r| format!(", and the recording {}", r.display()))
                .unwrap_or_default()
        );
    } else if summary.interrupted {
        bail!(
            "interrupted after {} frames; the log {} is finished and holds all of them",
            summary.frames_in,
            config.output.display()
        );
    }
    if let Some(e) = &summary.input_error {
        bail!(
            "the input ended with an error after {} frames (all of them are in {}): {e}",
            summary.frames_in,
            config.output.display()
        );
    }
    Ok(())
}

/// A session length for the summary table, with its source unless learned side-on (as the
/// table always showed those).
fn length_text(m: Option<f64>, source: LengthSource, default: f64) -> String {
    match (m, source) {
        (None, _) => format!("{default} (default: never seen side-on)"),
        (Some(v), LengthSource::Measured) => format!("{v:.3} (measured)"),
        (Some(v), LengthSource::Height) => format!("{v:.3} (from the height)"),
        (Some(v), LengthSource::OtherArm) => format!("{v:.3} (the other arm's)"),
        (Some(v), _) => format!("{v:.3}"),
    }
}

fn print_summary(s: &pipeline::SessionSummary, config: &AssessConfig) {
    println!(
        "{} frames in {:.1} s ({:.1} frames/s); world up: {}{}",
        s.frames_in,
        s.seconds,
        s.fps,
        s.world_up_source.name(),
        if s.interrupted { "; INTERRUPTED" } else { "" }
    );
    let counts: Vec<String> = s
        .status_counts
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!("frame status: {}", counts.join(", "));
    for d in &s.damage {
        println!("damaged input, read past: {d}");
    }
    for arm in &s.arms {
        println!();
        println!(
            "{:?} arm ({:?} model): {} frames assessed, upper arm {} m, forearm {} m{}{}, elbow constrained in {} frames",
            arm.side,
            config.assess.model,
            arm.assessed,
            length_text(arm.upper_arm_m, arm.upper_arm_source, DEFAULT_UPPER_ARM),
            length_text(arm.forearm_m, arm.forearm_source, DEFAULT_FOREARM),
            arm.shoulder_breadth_m
                .map(|b| format!(", shoulders {b:.3} m apart"))
                .unwrap_or_default(),
            arm.hand_model
                .map(|h| format!(", {} hand", h.as_str()))
                .unwrap_or_default(),
            arm.elbow_constrained
        );
        println!(
            "{:>6} {:>12} {:>12} {:>12} {:>12} {:>8}",
            "dir", "median r", "median l", "median δr", "median δl", "r = 0"
        );
        println!(
            "{:>6} {:>12} {:>12} {:>12} {:>12} {:>8}",
            "", "[m/rad]", "[m/rad]", "[deg]", "[deg]", "[frames]"
        );
        for d in &arm.directions {
            let deg = |v: Option<f64>| v.map_or("∞".to_string(), |x| format!("{x:.1}"));
            println!(
                "{:>6} {:>12.4} {:>12.4} {:>12} {:>12} {:>8}",
                d.label,
                d.r_median,
                d.l_median,
                deg(d.delta_r_median_deg),
                deg(d.delta_l_median_deg),
                d.r_zero_frames
            );
        }
    }
    println!();
    println!("log: {}", config.output.display());
}

fn simulate_chain(args: ChainArgs) -> Result<()> {
    let subject = Subject::new(
        args.subject_mass,
        args.subject_height,
        args.subject_sex.into(),
    )
    .map_err(anyhow::Error::msg)?;
    let mut params: std::collections::BTreeMap<String, f64> = args.params.into_iter().collect();
    let desc_params = chains::builtin(&args.chain)
        .map(|d| d.parameters().clone())
        .unwrap_or_default();
    if args.subject_height.is_some() {
        // Human arms: lengths from the stature where not set by hand.
        for seg in [Segment::UpperArm, Segment::Forearm, Segment::Hand] {
            if desc_params.contains_key(seg.as_str()) {
                params
                    .entry(seg.as_str().to_string())
                    .or_insert_with(|| subject.segment_length(seg));
            }
        }
    }
    let chain = chains::load(&args.chain, args.end.as_deref(), &params, Some(subject))?;
    let mut configs = args.q;
    if let Some(path) = &args.q_file {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let more: Vec<Vec<f64>> = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: expected a JSON array of arrays of radians",
                path.display()
            )
        })?;
        configs.extend(more);
    }
    if let Some(n) = args.random {
        let mut state = args.seed.max(1);
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..n {
            configs.push(
                chain
                    .joints
                    .iter()
                    .map(|j| {
                        let (lo, hi) = j
                            .limits
                            .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
                        lo + (hi - lo) * uniform()
                    })
                    .collect(),
            );
        }
    }
    if configs.is_empty() {
        configs.push(vec![0.0; chain.dof()]);
    }
    let mut directions: Vec<Direction> = args.hours.iter().map(|&h| Direction::hour(h)).collect();
    for (i, v) in args.directions.iter().enumerate() {
        directions.push(Direction::vector(i, *v)?);
    }
    let weighting: CoreWeighting = args.weighting.into();
    let mut results = Vec::with_capacity(configs.len());
    for (k, q) in configs.iter().enumerate() {
        let a = assess_chain(
            &chain,
            q,
            &directions,
            weighting,
            args.displacement,
            args.twist,
            args.force,
        )
        .with_context(|| format!("configuration {k}"))?;
        results.push(a);
    }
    if args.json {
        let doc = serde_json::json!({
            "chain": {
                "name": chain.name,
                "dof": chain.dof(),
                "joints": chain.joint_names(),
                "end": chain.end_name,
            },
            "weighting": weighting,
            "displacement_m": args.displacement,
            "subject": (weighting == CoreWeighting::Mobility).then_some(subject),
            "configurations": results,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    let unit = match weighting {
        CoreWeighting::Velocity => "m/rad",
        CoreWeighting::Mobility => "m/s per N·s",
    };
    println!(
        "chain {} ({} joints: {}), end point {}, {:?} weighting",
        chain.name,
        chain.dof(),
        chain.joint_names().join(", "),
        chain.end_name,
        weighting
    );
    for a in &results {
        println!();
        let q: Vec<String> = a.q.iter().map(|v| format!("{:.4}", v)).collect();
        println!("q = [{}] rad", q.join(", "));
        if !a.outside_limits.is_empty() {
            println!("  outside limits: {}", a.outside_limits.join(", "));
        }
        println!(
            "  end point {:.4} {:.4} {:.4} m; radii {:.5} {:.5} {:.5} {unit}; sqrt(det Λ) {:.6}",
            a.position[0],
            a.position[1],
            a.position[2],
            a.radii[0],
            a.radii[1],
            a.radii[2],
            a.yoshikawa
        );
        println!(
            "  {:>6} {:>12} {:>12} {:>12} {:>12}",
            "dir", "r", "l", "δr", "δl"
        );
        let fmt = |d: Option<f64>| match (d, weighting) {
            (Some(v), CoreWeighting::Velocity) => format!("{:.2}°", v.to_degrees()),
            (Some(v), CoreWeighting::Mobility) => format!("{v:.4}"),
            (None, _) => "∞".to_string(),
        };
        for d in &a.directions {
            println!(
                "  {:>6} {:>12.5} {:>12.5} {:>12} {:>12}",
                d.label,
                d.r,
                d.l,
                fmt(d.delta_r),
                fmt(d.delta_l)
            );
        }
        if let Some(f) = &a.force {
            println!(
                "  force ellipsoid radii {:.5} {:.5} {:.5}",
                f.radii[0], f.radii[1], f.radii[2]
            );
            for d in &f.directions {
                println!("  {:>6} force r {:>10.5}  l {:>10.5}", d.label, d.r, d.l);
            }
        }
    }
    Ok(())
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
