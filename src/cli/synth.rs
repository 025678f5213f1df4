//! `manipulens synth`: arguments and the call into [`manipulens::synth`].

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use tracing::info;

use manipulens::source::rosbag1_writer::Compression;
use manipulens::synth::{
    self, Degradations, GroundTruth, IkModel, Protocol, StartConfig, SynthOptions,
};

/// Starting configuration(s).
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ConfigArg {
    /// Configuration 1 (near the singularity, elbow almost straight).
    #[value(name = "1")]
    One,
    /// Configuration 2 (elbow about 90°).
    #[value(name = "2")]
    Two,
    /// Configuration 1, then 2.
    Both,
}

/// Sensor degradations.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum NoiseArg {
    /// A perfect sensor.
    None,
    /// D435-like depth noise, silhouette dropouts, holes, colour noise and blur.
    Realsense,
}

/// Output container.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// RealSense ROS1 bag (SDK ≤ 2.57 layout), plays in librealsense.
    Bag,
    /// Image folder (`<n>_color.png`, `<n>_depth.png`, `calibration.toml`).
    Folder,
}

/// IK model.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IkArg {
    /// q1, q2, q4 (q3 fixed).
    Reduced,
    /// q1..q4, minimum-norm.
    Full,
}

/// Arguments of `manipulens synth`.
#[derive(Args)]
pub struct SynthArgs {
    /// Output capture (.bag file, or a folder with --format folder); the ground truth goes to
    /// `<output>.gt.json`.
    #[arg(short, long)]
    output: PathBuf,
    /// `paper` (clock-face strokes) or `csv:PATH` (rows t_s,q1_deg,q2_deg,q3_deg,q4_deg).
    #[arg(long, default_value = "paper")]
    protocol: String,
    /// Starting configuration of the paper protocol.
    #[arg(long, value_enum, default_value = "both")]
    config: ConfigArg,
    /// Inverse kinematics model of the paper protocol.
    #[arg(long, value_enum, default_value = "reduced")]
    ik: IkArg,
    /// Clock hours of the paper protocol (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "3,4,5,6,7,8,9")]
    hours: Vec<f64>,
    /// Image width (colour and depth).
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Frame rate.
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// Accelerometer rate (Hz); 0 = none.
    #[arg(long, default_value_t = 100)]
    accel_fps: u32,
    /// Subject stature (m).
    #[arg(long, default_value_t = 1.75)]
    subject_height: f64,
    /// Camera–subject distance (m).
    #[arg(long, default_value_t = 2.0)]
    distance: f64,
    /// Camera height above the floor (m).
    #[arg(long, default_value_t = 1.25)]
    camera_height: f64,
    /// Camera pitch, down positive (degrees).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    tilt: f64,
    /// Camera yaw (degrees).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw: f64,
    /// Camera roll (degrees).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    roll: f64,
    /// Sensor degradations.
    #[arg(long, value_enum, default_value = "none")]
    noise: NoiseArg,
    /// Seed of all random draws (same seed, same options → identical output).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value = "bag")]
    format: FormatArg,
    /// Write the bag's chunks uncompressed instead of LZ4.
    #[arg(long)]
    no_compression: bool,
    /// Keep only the first N frames.
    #[arg(long)]
    frames: Option<usize>,
    /// Oriented hands (palm, fingers, thumb) and a smooth forearm/wrist motion (q5…q7) of the
    /// right arm, with their ground truth (for `assess --model arm7`).
    #[arg(long)]
    wrist: bool,
}

/// Runs `manipulens synth`.
pub fn run(a: SynthArgs) -> Result<()> {
    let protocol = if a.protocol == "paper" {
        let configs = match a.config {
            ConfigArg::One => vec![StartConfig::One],
            ConfigArg::Two => vec![StartConfig::Two],
            ConfigArg::Both => vec![StartConfig::One, StartConfig::Two],
        };
        let ik = match a.ik {
            IkArg::Reduced => IkModel::Reduced,
            IkArg::Full => IkModel::Full,
        };
        let mut p = Protocol::paper(configs, ik);
        if let Protocol::Paper { hours, .. } = &mut p {
            hours.clone_from(&a.hours);
        }
        p
    } else if let Some(p) = a.protocol.strip_prefix("csv:") {
        Protocol::from_csv(std::path::Path::new(p))?
    } else {
        bail!(
            "--protocol must be `paper` or `csv:PATH`, got {:?}",
            a.protocol
        );
    };
    let opts = SynthOptions {
        width: a.width,
        height: a.height,
        fps: a.fps,
        accel_fps: a.accel_fps,
        subject_height: a.subject_height,
        distance: a.distance,
        camera_height: a.camera_height,
        tilt_deg: a.tilt,
        yaw_deg: a.yaw,
        roll_deg: a.roll,
        degradations: match a.noise {
            NoiseArg::None => Degradations::none(),
            NoiseArg::Realsense => Degradations::realsense(),
        },
        seed: a.seed,
        max_frames: a.frames,
        wrist: a.wrist,
    };
    let gt = match a.format {
        FormatArg::Bag => synth::write_bag(
            &a.output,
            &protocol,
            &opts,
            a.no_compression.then_some(Compression::None),
        )?,
        FormatArg::Folder => synth::write_folder(&a.output, &protocol, &opts)?,
    };
    let gt_path = GroundTruth::path_for(&a.output);
    info!(
        frames = gt.n_frames,
        seconds = format!("{:.2}", gt.render_seconds),
        pairs_per_s = format!("{:.1}", gt.frame_pairs_per_second),
        "synth done"
    );
    println!(
        "{}: {} frame pairs ({}x{} @ {} fps), {:.1} pairs/s; ground truth {}",
        a.output.display(),
        gt.n_frames,
        opts.width,
        opts.height,
        opts.fps,
        gt.frame_pairs_per_second,
        gt_path.display()
    );
    Ok(())
}
