//! The arm points the fit uses: the segmented arm ([`crate::arm::segment`]) without the torso
//! beside and above the shoulder, thinned to a fixed budget.
//!
//! The segmentation grows the arm in the image from the 2-D skeleton; around the shoulder its
//! band also takes the chest and the trapezius, which continue the arm's surface without a
//! depth edge. In 3-D, with the shoulder and a first elbow, they are easy to tell: the upper arm
//! reaches at most one radius (plus a margin) medially from its axis and not above the joint
//! by more than a radius, and above the joint only on the lateral side (the deltoid); a point
//! near the shoulder farther medial than that, or higher, is torso.

use nalgebra::Vector3;

/// Margin (m) beyond the upper arm's radius before a point near the shoulder is torso.
const MARGIN_M: f64 = 0.015;

/// The points (camera frame) that may be the arm, given the shoulder `s`, a first elbow `e`,
/// the other shoulder and the upper arm's radius `r`; at most `max` of them, evenly thinned.
pub fn fit_points(
    points: &[[f64; 3]],
    s: &Vector3<f64>,
    e: &Vector3<f64>,
    other_shoulder: Option<&Vector3<f64>>,
    r: f64,
    max: usize,
) -> Vec<Vector3<f64>> {
    let Some(axis) = (e - s).try_normalize(1e-6) else {
        return thin(points.iter().map(|p| Vector3::from(*p)).collect(), max);
    };
    let length = (e - s).norm();
    let medial = other_shoulder
        .map(|o| o - s)
        .and_then(|m| (m - axis * m.dot(&axis)).try_normalize(1e-6));
    let kept: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| Vector3::from(*p))
        .filter(|p| {
            let d = p - s;
            let along = d.dot(&axis);
            if along < -(r + MARGIN_M) {
                return false; // above the shoulder
            }
            match medial {
                // Above the joint only the deltoid's lateral cap is arm; the slope towards
                // the neck is torso.
                Some(m) if along < 0.0 => d.dot(&m) <= 0.0,
                Some(m) if along < 0.5 * length => d.dot(&m) <= r + MARGIN_M,
                _ => true,
            }
        })
        .collect();
    thin(kept, max)
}

fn thin(points: Vec<Vector3<f64>>, max: usize) -> Vec<Vector3<f64>> {
    let stride = points.len().div_ceil(max.max(1)).max(1);
    points.into_iter().step_by(stride).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chest_beside_and_neck_above_the_shoulder_are_not_the_arm() {
        // Right shoulder at the origin, arm hanging down (−y is up in the camera), the other
        // shoulder 0.36 m to the subject's left (+x here).
        let s = Vector3::zeros();
        let e = Vector3::new(0.0, 0.30, 0.0);
        let other = Vector3::new(0.36, 0.0, 0.0);
        let arm_front = [0.0, 0.10, -0.04];
        let arm_medial_edge = [0.04, 0.12, -0.01];
        let chest = [0.12, 0.05, -0.02];
        let neck = [0.05, -0.10, -0.02];
        let forearm_across_chest = [0.15, 0.28, -0.15];
        let pts = [
            arm_front,
            arm_medial_edge,
            chest,
            neck,
            forearm_across_chest,
        ];
        let kept = fit_points(&pts, &s, &e, Some(&other), 0.04, 100);
        let has = |p: [f64; 3]| kept.contains(&Vector3::from(p));
        assert!(has(arm_front) && has(arm_medial_edge) && has(forearm_across_chest));
        assert!(!has(chest) && !has(neck));
    }

    #[test]
    fn thinning_keeps_at_most_the_budget_spread_over_the_arm() {
        let pts: Vec<[f64; 3]> = (0..1000).map(|i| [0.0, i as f64 * 1e-4, 0.0]).collect();
        let kept = fit_points(&pts, &Vector3::zeros(), &Vector3::y(), None, 0.04, 200);
        assert!(kept.len() <= 200 && kept.len() >= 190);
        assert!(kept.last().unwrap().y > 0.09);
    }
}
