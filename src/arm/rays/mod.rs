//! The "rays" estimator (`--arm-fit rays`): each arm joint stays on the viewing ray of its 2-D
//! keypoint, and only its range along that ray is estimated.
//!
//! Probes along the 2-D arm (shoulder → elbow → wrist) read the depth the camera saw; a
//! three-capsule arm model ([`fit`]) chooses the elbow and wrist ranges whose surface matches
//! those depths, with the subject's segment lengths and the previous frame as soft priors.
//! A fitted joint is *measured* when it sits within [`OCCLUSION_M`] of its own depth, else
//! *constrained* (hidden behind the hand, forearm or raised upper arm). When the fit has
//! nothing to work with, the elbow and then the wrist are placed on their rays at segment
//! length from their parent ([`resolve`]), the measured depths taken as lower bounds.

pub mod fit;
pub mod resolve;

use nalgebra::Vector3;

pub use fit::{fit_arm, ray_capsule, ArmFit, ArmObservation, ArmPriors, ArmShape, Probe};
pub use resolve::{ray_sphere, resolve_on_ray};

use super::depth::{depth_at, surface_offset_m};
use super::subject::LengthSource;
use super::{ArmEstimate, ArmEstimator, ArmFailure, ArmInput, DepthSource, Keypoint3d, Length};
use crate::record::Status;

/// A measured joint more than this (m) in front of its length-constrained placement is taken
/// to be occluded (the camera saw something in front of it).
pub const OCCLUSION_M: f64 = 0.04;
/// Depth probes per arm segment.
pub const PROBES_PER_SEGMENT: usize = 4;

/// The fit's noise model: how far each prior may be off (m, one standard deviation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaysPriors {
    /// A segment length the user measured or the session learned side-on.
    pub calibrated_length_sigma: f64,
    /// A segment length from the subject's height: people of one height differ by about 5 %
    /// per segment, and the published tables by 13 % for the upper arm (where they put the
    /// shoulder), so this is held nearly as loosely as the default.
    pub height_length_sigma: f64,
    /// A default segment length (not yet calibrated).
    pub default_length_sigma: f64,
    /// A joint range's change from the previous frame.
    pub previous_sigma: f64,
    /// Depth noise of a probe.
    pub depth_sigma: f64,
}

impl Default for RaysPriors {
    fn default() -> Self {
        RaysPriors {
            calibrated_length_sigma: 0.01,
            height_length_sigma: 0.025,
            default_length_sigma: 0.03,
            previous_sigma: 0.05,
            depth_sigma: 0.015,
        }
    }
}

/// The colour pixel of `joint`'s 2-D keypoint.
fn pixel(input: &ArmInput, joint: crate::pose::Joint) -> [f64; 2] {
    let k = &input.body[joint];
    [k.x as f64, k.y as f64]
}

/// Today's estimator, one per arm.
#[derive(Debug, Clone, Default)]
pub struct RaysEstimator {
    priors: RaysPriors,
    shape: ArmShape,
    /// Last frame's elbow distance from the camera (m), to choose between two placements.
    previous_elbow_range: Option<f64>,
    /// Last fitted elbow and wrist ranges (m), the fit's temporal prior.
    previous_ranges: Option<(f64, f64)>,
}

impl RaysEstimator {
    fn length_prior(&self, l: Length) -> (f64, f64) {
        let sigma = match l.source {
            LengthSource::Measured | LengthSource::SideOn => self.priors.calibrated_length_sigma,
            LengthSource::Height | LengthSource::OtherArm => self.priors.height_length_sigma,
            LengthSource::Default => self.priors.default_length_sigma,
        };
        (l.m, sigma)
    }

    /// The depth probes along the 2-D arm and the fit's view of this arm.
    fn observe(&self, input: &ArmInput, shoulder: Vector3<f64>) -> ArmObservation {
        let j = input.joints;
        let ray_of = |px: [f64; 2]| input.depth.ray(px);
        let (ps, pe, pw) = (
            pixel(input, j.shoulder),
            pixel(input, j.elbow),
            pixel(input, j.wrist),
        );
        let mut probes = Vec::with_capacity(2 * PROBES_PER_SEGMENT + 1);
        for (a, b, first) in [(ps, pe, 1), (pe, pw, 0)] {
            for k in first..=PROBES_PER_SEGMENT {
                let f = k as f64 / PROBES_PER_SEGMENT as f64;
                let px = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
                let ray = ray_of(px);
                let range = depth_at(&input.depth.aligned, px[0], px[1], &input.depth.window)
                    .map(|(z, _)| z / ray.z);
                probes.push(Probe { ray, range });
            }
        }
        // The last probe sits on the wrist's pixel.
        let wrist_surface = probes.last().and_then(|p| p.range);
        ArmObservation {
            shoulder,
            elbow_ray: ray_of(pe),
            wrist_ray: ray_of(pw),
            probes,
            shoulder_surface: Some(shoulder.norm() - surface_offset_m(j.shoulder)),
            wrist_surface,
        }
    }

    /// The joints of a successful fit: measured where they agree with their own depth.
    fn fitted_joints(input: &ArmInput, obs: &ArmObservation, fit: &ArmFit) -> [Keypoint3d; 3] {
        let j = input.joints;
        let placed = [
            fit.shoulder,
            obs.elbow_ray * fit.elbow_range,
            obs.wrist_ray * fit.wrist_range,
        ];
        let mut out = j.all().map(|joint| input.skeleton[joint]);
        for (k, p) in out.iter_mut().zip(placed) {
            let agrees = k
                .vector()
                .is_some_and(|m| (m.norm() - p.norm()).abs() <= OCCLUSION_M);
            *k = Keypoint3d {
                position: Some([p.x, p.y, p.z]),
                source: if agrees {
                    DepthSource::Measured
                } else {
                    DepthSource::Constrained
                },
                samples: k.samples,
            };
        }
        out
    }

    /// Elbow, then wrist, each on its viewing ray at segment length from its parent.
    fn resolved_joints(
        &self,
        input: &ArmInput,
        s: Vector3<f64>,
        wr: Vector3<f64>,
    ) -> Result<[Keypoint3d; 3], ArmFailure> {
        let j = input.joints;
        let k3 = input.skeleton;
        let mut out = j.all().map(|joint| k3[joint]);
        let (ray_e, ray_w) = (
            input.depth.ray(pixel(input, j.elbow)),
            input.depth.ray(pixel(input, j.wrist)),
        );
        let prefer_e = self.previous_elbow_range.or(Some(s.norm()));
        let elbow = resolve_on_ray(
            &ray_e,
            &s,
            input.upper_arm.m,
            k3[j.elbow].vector().map(|e| e.norm()),
            surface_offset_m(j.elbow),
            prefer_e,
            OCCLUSION_M,
        );
        let Some((te, e_constrained)) = elbow else {
            return Err(ArmFailure::new(
                Status::NoDepth,
                format!("no valid depth at {}", j.elbow.name()),
            ));
        };
        let e = ray_e * te;
        if e_constrained {
            out[1] = Keypoint3d {
                position: Some([e.x, e.y, e.z]),
                source: DepthSource::Constrained,
                samples: out[1].samples,
            };
        }
        if let Some((tw, true)) = resolve_on_ray(
            &ray_w,
            &e,
            input.forearm.m,
            Some(wr.norm()),
            surface_offset_m(j.wrist),
            None,
            OCCLUSION_M,
        ) {
            let w = ray_w * tw;
            out[2] = Keypoint3d {
                position: Some([w.x, w.y, w.z]),
                source: DepthSource::Constrained,
                samples: out[2].samples,
            };
        }
        Ok(out)
    }
}

impl ArmEstimator for RaysEstimator {
    fn name(&self) -> &'static str {
        "rays"
    }

    fn estimate(&mut self, input: &ArmInput) -> Result<ArmEstimate, ArmFailure> {
        let j = input.joints;
        let no_depth = |joint: crate::pose::Joint| {
            ArmFailure::new(
                Status::NoDepth,
                format!("no valid depth at {}", joint.name()),
            )
        };
        let s = input.skeleton[j.shoulder]
            .vector()
            .ok_or_else(|| no_depth(j.shoulder))?;
        let wr = input.skeleton[j.wrist]
            .vector()
            .ok_or_else(|| no_depth(j.wrist))?;
        let obs = self.observe(input, s);
        let priors = ArmPriors {
            upper: self.length_prior(input.upper_arm),
            fore: self.length_prior(input.forearm),
            previous: self
                .previous_ranges
                .map(|p| (p, self.priors.previous_sigma)),
            depth_sigma: self.priors.depth_sigma,
        };
        let joints = match fit_arm(&obs, &priors, &self.shape) {
            Some(fit) => {
                self.previous_ranges = Some((fit.elbow_range, fit.wrist_range));
                Self::fitted_joints(input, &obs, &fit)
            }
            None => self.resolved_joints(input, s, wr)?,
        };
        self.previous_elbow_range = joints[1].vector().map(|e| e.norm());
        Ok(ArmEstimate {
            joints,
            fit_residual: None,
            covariance: None,
            elbow_visible: None,
            cloud: None,
        })
    }
}
