//! A pose "model" that serves the ground-truth keypoints, optionally with injected noise: the
//! experiment's way to sweep how errors in the estimated configuration reach r and l.

use serde::Serialize;

use crate::camera::{deproject_pixel_to_point, project_point_to_pixel, Intrinsics};
use crate::pose::{Body25, Keypoint, Person, PoseError, PoseModel, RgbImage, BODY25_LEN};

/// Noise added to each true keypoint, independently per frame and keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct KeypointNoise {
    /// Standard deviation (px) of the 2-D position, per image axis.
    pub pixel_sigma: f64,
    /// Standard deviation (m) of the depth.
    pub depth_sigma_m: f64,
}

impl KeypointNoise {
    /// No noise: the truth passes bit for bit.
    pub fn is_none(&self) -> bool {
        self.pixel_sigma == 0.0 && self.depth_sigma_m == 0.0
    }
}

/// SplitMix64 with Box–Muller: small, seedable and the same on every platform.
#[derive(Debug, Clone)]
struct Gaussian(u64);

impl Gaussian {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Serves the truth of frame `n` at the `n`-th call of [`PoseModel::estimate`] as 2-D
/// keypoints (their projections) and, unless it is to be lifted from depth, as 3-D keypoints
/// (the pipeline then skips lifting).
#[derive(Debug, Clone)]
pub struct NoisyTruthPose {
    intrinsics: Intrinsics,
    frames: Vec<Vec<Option<[f64; 3]>>>,
    noise: KeypointNoise,
    lift: bool,
    rng: Gaussian,
    next: usize,
    last: Vec<Option<[f64; 3]>>,
}

impl NoisyTruthPose {
    /// Truth per frame (BODY-25 order, colour camera frame, m) seen through `intrinsics`;
    /// with `lift` only the 2-D keypoints are served (depth noise then does not apply: the
    /// depth comes from the capture).
    pub fn new(
        intrinsics: Intrinsics,
        frames: Vec<Vec<Option<[f64; 3]>>>,
        noise: KeypointNoise,
        seed: u64,
        lift: bool,
    ) -> Self {
        NoisyTruthPose {
            intrinsics,
            frames,
            noise,
            lift,
            rng: Gaussian(seed),
            next: 0,
            last: Vec::new(),
        }
    }

    fn perturb(&mut self, p: [f64; 3]) -> [f64; 3] {
        if self.noise.is_none() {
            return p;
        }
        let px = project_point_to_pixel(&self.intrinsics, [p[0] as f32, p[1] as f32, p[2] as f32]);
        let du = self.noise.pixel_sigma * self.rng.normal();
        let dv = self.noise.pixel_sigma * self.rng.normal();
        let z = p[2] + self.noise.depth_sigma_m * self.rng.normal();
        let q = deproject_pixel_to_point(
            &self.intrinsics,
            [(px[0] as f64 + du) as f32, (px[1] as f64 + dv) as f32],
            z as f32,
        );
        [q[0] as f64, q[1] as f64, q[2] as f64]
    }
}

impl PoseModel for NoisyTruthPose {
    fn name(&self) -> &str {
        "ground-truth"
    }

    fn estimate(&mut self, _frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        let Some(truth) = self.frames.get(self.next).cloned() else {
            return Err(PoseError::SourceExhausted {
                frames: self.frames.len(),
            });
        };
        self.next += 1;
        self.last = truth
            .iter()
            .map(|p| p.filter(|p| p[2] > 0.0).map(|p| self.perturb(p)))
            .collect();
        self.last.resize(BODY25_LEN, None);
        let mut body = Body25::default();
        for (i, p) in self.last.iter().enumerate() {
            if let Some(p) = p {
                let px = project_point_to_pixel(
                    &self.intrinsics,
                    [p[0] as f32, p[1] as f32, p[2] as f32],
                );
                body.keypoints[i] = Keypoint::new(px[0], px[1], 1.0);
            }
        }
        Ok(vec![Person {
            track_id: 1,
            score: 1.0,
            body,
            hands: Default::default(),
        }])
    }

    fn reset(&mut self) {
        self.next = 0;
    }

    fn keypoints_3d(&self, person: usize) -> Option<Vec<Option<[f64; 3]>>> {
        (person == 0 && !self.lift).then(|| self.last.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intr() -> Intrinsics {
        Intrinsics::pinhole(640, 480, 600.0)
    }

    #[test]
    fn without_noise_the_truth_passes_exactly() {
        let p = [0.1234567890123, -0.2, 2.0];
        let mut m = NoisyTruthPose::new(
            intr(),
            vec![vec![Some(p)]],
            KeypointNoise::default(),
            1,
            false,
        );
        let frame = vec![0u8; 640 * 480 * 3];
        m.estimate(RgbImage::new(640, 480, &frame).unwrap())
            .unwrap();
        assert_eq!(m.keypoints_3d(0).unwrap()[0], Some(p));
        assert!(m
            .estimate(RgbImage::new(640, 480, &frame).unwrap())
            .is_err());
    }

    #[test]
    fn pixel_noise_has_the_requested_spread() {
        let p = [0.0, 0.0, 2.0];
        let n = 4000;
        let noise = KeypointNoise {
            pixel_sigma: 3.0,
            depth_sigma_m: 0.01,
        };
        let mut m = NoisyTruthPose::new(intr(), vec![vec![Some(p)]; n], noise, 7, false);
        let frame = vec![0u8; 640 * 480 * 3];
        let (mut su, mut sz) = (0.0, 0.0);
        for _ in 0..n {
            let persons = m
                .estimate(RgbImage::new(640, 480, &frame).unwrap())
                .unwrap();
            let k = persons[0].body.keypoints[0];
            let q = m.keypoints_3d(0).unwrap()[0].unwrap();
            su += (k.x as f64 - 320.0).powi(2);
            sz += (q[2] - 2.0).powi(2);
        }
        let (su, sz) = ((su / n as f64).sqrt(), (sz / n as f64).sqrt());
        assert!((su - 3.0).abs() < 0.15, "pixel σ {su}");
        assert!((sz - 0.01).abs() < 0.0005, "depth σ {sz}");
    }

    #[test]
    fn to_be_lifted_it_serves_only_2d() {
        let p = [0.1, -0.2, 2.0];
        let mut m = NoisyTruthPose::new(
            intr(),
            vec![vec![Some(p)]],
            KeypointNoise::default(),
            1,
            true,
        );
        let frame = vec![0u8; 640 * 480 * 3];
        let persons = m
            .estimate(RgbImage::new(640, 480, &frame).unwrap())
            .unwrap();
        let k = persons[0].body.keypoints[0];
        assert!((k.x - 350.0).abs() < 1e-4 && (k.y - 180.0).abs() < 1e-4);
        assert_eq!(m.keypoints_3d(0), None);
    }
}
