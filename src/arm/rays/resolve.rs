//! A joint on its viewing ray at a segment's length from its parent: the fallback of the rays
//! estimator when the capsule fit has nothing to work with.

use nalgebra::Vector3;

/// Ranges `t` along the unit `ray` (from the camera centre) at which a point lies at
/// `radius` from `centre`: the two intersections of the ray with that sphere, or, when the ray
/// misses it, the single point of closest approach (the best the length allows).
pub fn ray_sphere(ray: &Vector3<f64>, centre: &Vector3<f64>, radius: f64) -> Vec<f64> {
    let Some(d) = ray.try_normalize(1e-12) else {
        return Vec::new();
    };
    let b = d.dot(centre);
    let disc = b * b - centre.norm_squared() + radius * radius;
    let mut out = if disc > 0.0 {
        vec![b - disc.sqrt(), b + disc.sqrt()]
    } else {
        vec![b]
    };
    out.retain(|t| t.is_finite() && *t > 0.05);
    out
}

/// Places a joint on its viewing ray at `length` from its parent joint, treating the measured
/// range as what it physically is: a *lower bound* (the joint centre cannot be in front of the
/// surface the camera sees along its ray; an occluder — the hand in front of the elbow — only
/// makes the measurement nearer).
///
/// Returns the chosen range and whether it replaces the measurement:
/// * candidates nearer than the visible surface (`measured − offset − 2 cm`) are dropped;
/// * the candidate nearest the measurement (else nearest `prefer`) is chosen;
/// * the measurement is kept when it is not more than `occlusion_m` in front of that candidate.
pub fn resolve_on_ray(
    ray: &Vector3<f64>,
    parent: &Vector3<f64>,
    length: f64,
    measured: Option<f64>,
    offset: f64,
    prefer: Option<f64>,
    occlusion_m: f64,
) -> Option<(f64, bool)> {
    let mut cands = ray_sphere(ray, parent, length);
    if let Some(m) = measured {
        let visible = m - offset;
        let behind: Vec<f64> = cands
            .iter()
            .copied()
            .filter(|t| *t >= visible - 0.02)
            .collect();
        if !behind.is_empty() {
            cands = behind;
        }
    }
    let target = measured.or(prefer)?;
    let t = cands
        .into_iter()
        .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))?;
    match measured {
        Some(m) if m >= t - occlusion_m => Some((m, false)),
        _ => Some((t, true)),
    }
}
