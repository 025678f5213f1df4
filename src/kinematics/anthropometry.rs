//! Segment inertia parameters of the human arm, for the mobility tensor `Υ = M⁻¹(q)`.
//!
//! Source: P. de Leva, "Adjustments to Zatsiorsky–Seluyanov's segment inertia parameters",
//! *J. Biomechanics* 29(9):1223–1230, 1996, Table 4 (masses as % of body mass; centre of mass
//! and radii of gyration as % of the segment's length between the joint centres named there)
//! and the mean segment lengths, statures and masses of its subjects. Those segment endpoints
//! are the ones the arm model uses: shoulder joint centre → elbow joint centre (upper arm),
//! elbow → wrist joint centre (forearm), wrist joint centre → third metacarpale (hand), which the
//! midpoint of a pose model's index and pinky knuckles approximates.
//!
//! The radii of gyration are about the segment's sagittal (anterior–posterior), transverse
//! (medio-lateral) and longitudinal axes through its centre of mass. In the arm model's zero
//! posture (arm hanging, docs/CONVENTIONS.md) these are the x, y and z axes of the torso frame
//! B, and every segment frame of the chain coincides with B there, so a body's inertia is
//! `diag(m k_sag², m k_trans², m k_long²) · L²` in its joint's moving frame with the longitudinal
//! axis along the segment.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use super::chain::Body;

/// An arm segment with de Leva's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Segment {
    /// Shoulder joint centre → elbow joint centre.
    UpperArm,
    /// Elbow joint centre → wrist joint centre.
    Forearm,
    /// Wrist joint centre → third metacarpale.
    Hand,
}

impl Segment {
    /// The name used in chain descriptions.
    pub fn as_str(self) -> &'static str {
        match self {
            Segment::UpperArm => "upper_arm",
            Segment::Forearm => "forearm",
            Segment::Hand => "hand",
        }
    }
}

impl fmt::Display for Segment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Segment {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "upper_arm" => Ok(Segment::UpperArm),
            "forearm" => Ok(Segment::Forearm),
            "hand" => Ok(Segment::Hand),
            _ => Err(format!(
                "unknown anthropometric segment {s:?} (known: upper_arm, forearm, hand)"
            )),
        }
    }
}

/// Which of de Leva's two tables.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sex {
    /// The male table (the default when the subject's sex is not given).
    #[default]
    Male,
    /// The female table.
    Female,
}

/// One segment's row of de Leva's Table 4, as fractions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentParameters {
    /// Segment mass / body mass.
    pub mass: f64,
    /// Distance of the centre of mass from the proximal endpoint / segment length.
    pub com: f64,
    /// Radius of gyration about the sagittal axis / segment length.
    pub k_sagittal: f64,
    /// About the transverse axis.
    pub k_transverse: f64,
    /// About the longitudinal axis.
    pub k_longitudinal: f64,
    /// The mean segment length of de Leva's subjects (m).
    pub mean_length: f64,
}

/// De Leva (1996), Table 4 and the mean lengths of its subjects.
pub fn de_leva(segment: Segment, sex: Sex) -> SegmentParameters {
    let p = |mass: f64, com: f64, s: f64, t: f64, l: f64, len_mm: f64| SegmentParameters {
        mass: mass / 100.0,
        com: com / 100.0,
        k_sagittal: s / 100.0,
        k_transverse: t / 100.0,
        k_longitudinal: l / 100.0,
        mean_length: len_mm / 1000.0,
    };
    match (segment, sex) {
        (Segment::UpperArm, Sex::Male) => p(2.71, 57.72, 28.5, 26.9, 15.8, 281.7),
        (Segment::UpperArm, Sex::Female) => p(2.55, 57.54, 27.8, 26.0, 14.8, 275.1),
        (Segment::Forearm, Sex::Male) => p(1.62, 45.74, 27.6, 26.5, 12.1, 268.9),
        (Segment::Forearm, Sex::Female) => p(1.38, 45.59, 26.1, 25.7, 9.4, 264.3),
        (Segment::Hand, Sex::Male) => p(0.61, 79.00, 62.8, 51.3, 40.1, 86.2),
        (Segment::Hand, Sex::Female) => p(0.56, 74.74, 53.1, 45.4, 33.5, 78.0),
    }
}

/// Mean stature (m) and body mass (kg) of de Leva's subjects.
pub fn de_leva_subject(sex: Sex) -> (f64, f64) {
    match sex {
        Sex::Male => (1.741, 73.0),
        Sex::Female => (1.735, 61.9),
    }
}

/// Plausible body masses (kg) for `--subject-mass`.
pub const MASS_RANGE: (f64, f64) = (20.0, 250.0);

/// Where a subject's body mass came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MassSource {
    /// `--subject-mass`.
    User,
    /// De Leva's mean subject of the chosen sex.
    DeLevaMean,
}

/// The person whose segments are scaled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Subject {
    /// Body mass (kg).
    pub mass_kg: f64,
    /// Where the mass came from.
    pub mass_source: MassSource,
    /// Stature (m), if known: scales the lengths the chain does not get otherwise.
    pub height_m: Option<f64>,
    /// Which table.
    pub sex: Sex,
}

impl Subject {
    /// A subject from what the user said; the mass defaults to de Leva's mean subject.
    pub fn new(mass_kg: Option<f64>, height_m: Option<f64>, sex: Sex) -> Result<Self, String> {
        if let Some(m) = mass_kg {
            if !(m.is_finite() && (MASS_RANGE.0..=MASS_RANGE.1).contains(&m)) {
                return Err(format!(
                    "subject mass {m} kg is outside {}–{} kg",
                    MASS_RANGE.0, MASS_RANGE.1
                ));
            }
        }
        if let Some(h) = height_m {
            if !(h.is_finite() && (1.0..=2.3).contains(&h)) {
                return Err(format!("subject height {h} m is outside 1.0–2.3 m"));
            }
        }
        let (mass_kg, mass_source) = match mass_kg {
            Some(m) => (m, MassSource::User),
            None => (de_leva_subject(sex).1, MassSource::DeLevaMean),
        };
        Ok(Subject {
            mass_kg,
            mass_source,
            height_m,
            sex,
        })
    }

    /// A segment's length from the stature (de Leva's mean length scaled by H / mean stature),
    /// or de Leva's mean length when the stature is unknown.
    pub fn segment_length(&self, segment: Segment) -> f64 {
        let mean = de_leva(segment, self.sex).mean_length;
        match self.height_m {
            Some(h) => mean * h / de_leva_subject(self.sex).0,
            None => mean,
        }
    }

    /// The body of `segment` running from `from` to `to` in a joint's moving frame. The
    /// sagittal axis is the frame's x made orthogonal to the segment (y when the segment lies
    /// along x), the transverse axis completes a right-handed triple.
    pub fn body(
        &self,
        segment: Segment,
        from: Vector3<f64>,
        to: Vector3<f64>,
    ) -> Result<Body, String> {
        let axis = to - from;
        let length = axis.norm();
        if !(length.is_finite() && length > 1e-6) {
            return Err(format!("segment {segment} has zero length"));
        }
        let long = axis / length;
        let pick = if long.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let sag = (pick - long * long.dot(&pick)).normalize();
        let trans = long.cross(&sag);
        let p = de_leva(segment, self.sex);
        let mass = p.mass * self.mass_kg;
        let l2 = length * length;
        let principal = Matrix3::from_diagonal(&Vector3::new(
            mass * p.k_sagittal.powi(2) * l2,
            mass * p.k_transverse.powi(2) * l2,
            mass * p.k_longitudinal.powi(2) * l2,
        ));
        let frame = Matrix3::from_columns(&[sag, trans, long]);
        let inertia = frame * principal * frame.transpose();
        Ok(Body {
            name: segment.as_str().to_string(),
            mass,
            com: from + axis * p.com,
            inertia: (inertia + inertia.transpose()) * 0.5,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hanging_segment_has_the_table_inertia_about_b_axes() {
        let s = Subject::new(Some(80.0), None, Sex::Male).unwrap();
        let b = s
            .body(
                Segment::UpperArm,
                Vector3::zeros(),
                Vector3::new(0.0, 0.0, -0.3),
            )
            .unwrap();
        assert!((b.mass - 0.0271 * 80.0).abs() < 1e-12);
        assert!((b.com - Vector3::new(0.0, 0.0, -0.3 * 0.5772)).norm() < 1e-12);
        let m = b.mass * 0.09;
        let want = Matrix3::from_diagonal(&Vector3::new(
            m * 0.285f64.powi(2),
            m * 0.269f64.powi(2),
            m * 0.158f64.powi(2),
        ));
        assert!((b.inertia - want).amax() < 1e-15, "{}", b.inertia);
    }

    #[test]
    fn lengths_scale_with_stature_and_mass_defaults_to_the_mean_subject() {
        let s = Subject::new(None, Some(1.741 * 1.1), Sex::Male).unwrap();
        assert_eq!(s.mass_source, MassSource::DeLevaMean);
        assert_eq!(s.mass_kg, 73.0);
        assert!((s.segment_length(Segment::Forearm) - 0.2689 * 1.1).abs() < 1e-12);
        let f = Subject::new(Some(60.0), None, Sex::Female).unwrap();
        assert_eq!(f.segment_length(Segment::Hand), 0.078);
        assert!(Subject::new(Some(5.0), None, Sex::Male).is_err());
        assert!(Subject::new(None, Some(3.0), Sex::Male).is_err());
    }

    #[test]
    fn inertia_is_rotated_with_the_segment() {
        let s = Subject::new(Some(70.0), None, Sex::Female).unwrap();
        let b = s
            .body(
                Segment::Forearm,
                Vector3::zeros(),
                Vector3::new(0.25, 0.0, 0.0),
            )
            .unwrap();
        // Longitudinal along x: the smallest moment is about x.
        let e = b.inertia.symmetric_eigenvalues();
        let smallest = e.min();
        assert!((b.inertia[(0, 0)] - smallest).abs() < 1e-15);
        assert!((b.com.x - 0.25 * 0.4559).abs() < 1e-15);
    }
}
