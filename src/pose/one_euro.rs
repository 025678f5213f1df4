//! One Euro filter (Casiez, Roussel & Vogel, CHI 2012) for 2-D keypoint tracks: an adaptive
//! low-pass whose cutoff rises with the signal's speed, so a still arm is smoothed strongly
//! while a moving one lags little. Off by default in `assess`, as in the paper.

use serde::Serialize;

use super::{Body25, Keypoint, BODY25_LEN};

/// Filter parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OneEuroParams {
    /// Cutoff (Hz) at zero speed: lower = smoother when still.
    pub min_cutoff_hz: f64,
    /// Cutoff increase per unit of speed (per px/s for pixel tracks): higher = less lag.
    pub beta: f64,
    /// Cutoff (Hz) of the speed estimate itself.
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroParams {
    fn default() -> Self {
        OneEuroParams {
            min_cutoff_hz: 1.0,
            beta: 0.05,
            d_cutoff_hz: 1.0,
        }
    }
}

/// Smoothing factor of a first-order low-pass with cutoff `fc` sampled every `dt` seconds.
fn alpha(fc: f64, dt: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * fc);
    1.0 / (1.0 + tau / dt)
}

/// One scalar One Euro filter.
#[derive(Debug, Clone, Copy)]
pub struct OneEuro {
    params: OneEuroParams,
    /// `(time s, filtered value, filtered derivative)` of the last sample.
    last: Option<(f64, f64, f64)>,
}

impl OneEuro {
    /// A filter with no history.
    pub fn new(params: OneEuroParams) -> Self {
        OneEuro { params, last: None }
    }

    /// Forgets the history (the next sample passes unfiltered).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Filters sample `x` taken at time `t` (s). A sample not later than the previous one
    /// restarts the filter rather than dividing by a zero or negative interval.
    pub fn filter(&mut self, t: f64, x: f64) -> f64 {
        let Some((t0, x0, dx0)) = self.last else {
            self.last = Some((t, x, 0.0));
            return x;
        };
        let dt = t - t0;
        if !(dt > 0.0 && dt.is_finite() && x.is_finite()) {
            self.last = Some((t, x, 0.0));
            return x;
        }
        let p = &self.params;
        let dx = (x - x0) / dt;
        let edx = dx0 + alpha(p.d_cutoff_hz, dt) * (dx - dx0);
        let cutoff = p.min_cutoff_hz + p.beta * edx.abs();
        let y = x0 + alpha(cutoff, dt) * (x - x0);
        self.last = Some((t, y, edx));
        y
    }
}

/// One Euro filters for the 25 keypoints (x and y) of the tracked subject. A keypoint that
/// goes missing restarts its filters, so a reappearing joint is not dragged from where it was.
#[derive(Debug, Clone)]
pub struct KeypointSmoother {
    filters: Vec<[OneEuro; 2]>,
}

impl KeypointSmoother {
    /// Filters with no history.
    pub fn new(params: OneEuroParams) -> Self {
        KeypointSmoother {
            filters: vec![[OneEuro::new(params); 2]; BODY25_LEN],
        }
    }

    /// Forgets all history (e.g. when the subject is lost).
    pub fn reset(&mut self) {
        for f in self.filters.iter_mut().flatten() {
            f.reset();
        }
    }

    /// The body with its present keypoints smoothed, at capture time `t` (s); confidences are
    /// kept as detected.
    pub fn smooth(&mut self, t: f64, body: &Body25) -> Body25 {
        let mut out = body.clone();
        for (i, k) in body.keypoints.iter().enumerate() {
            let [fx, fy] = &mut self.filters[i];
            if k.is_present() {
                let x = fx.filter(t, k.x as f64) as f32;
                let y = fy.filter(t, k.y as f64) as f32;
                out.keypoints[i] = Keypoint::new(x, y, k.confidence);
            } else {
                fx.reset();
                fy.reset();
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_zero_beta_it_is_the_exponential_low_pass() {
        // Step response of y_n = y_{n-1} + α (1 − y_{n-1}) from 0: 1 − (1 − α)^n.
        let params = OneEuroParams {
            min_cutoff_hz: 2.0,
            beta: 0.0,
            d_cutoff_hz: 1.0,
        };
        let mut f = OneEuro::new(params);
        let dt = 1.0 / 30.0;
        let tau = 1.0 / (2.0 * std::f64::consts::PI * 2.0);
        let a = 1.0 / (1.0 + tau / dt);
        assert_eq!(f.filter(0.0, 0.0), 0.0);
        for n in 1..=60 {
            let y = f.filter(n as f64 * dt, 1.0);
            let expected = 1.0 - (1.0 - a).powi(n);
            assert!((y - expected).abs() < 1e-12, "n={n}: {y} vs {expected}");
        }
    }

    #[test]
    fn constant_signal_passes_unchanged() {
        let mut f = OneEuro::new(OneEuroParams::default());
        for n in 0..100 {
            assert_eq!(f.filter(n as f64 * 0.033, 123.25), 123.25);
        }
    }

    #[test]
    fn speed_raises_the_cutoff_and_cuts_the_lag() {
        // A ramp of 300 px/s: the steady lag of a low-pass is v·τ; beta > 0 must shrink it.
        let lag = |beta: f64| {
            let mut f = OneEuro::new(OneEuroParams {
                min_cutoff_hz: 1.0,
                beta,
                d_cutoff_hz: 1.0,
            });
            let dt = 1.0 / 30.0;
            let mut last = 0.0;
            for n in 0..300 {
                let t = n as f64 * dt;
                last = 300.0 * t - f.filter(t, 300.0 * t);
            }
            last
        };
        let (slow, fast) = (lag(0.0), lag(0.05));
        assert!(slow > 30.0, "plain low-pass lag {slow}");
        assert!(fast < 0.5 * slow, "adaptive lag {fast} vs {slow}");
    }

    #[test]
    fn noise_on_a_still_point_is_reduced() {
        let mut f = OneEuro::new(OneEuroParams::default());
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 4.0
        };
        let (mut raw, mut filt) = (0.0, 0.0);
        for n in 0..600 {
            let x = 100.0 + noise();
            let y = f.filter(n as f64 / 30.0, x);
            if n >= 60 {
                raw += (x - 100.0).powi(2);
                filt += (y - 100.0).powi(2);
            }
        }
        assert!(filt < 0.25 * raw, "filtered {filt} vs raw {raw}");
    }

    #[test]
    fn a_lost_keypoint_restarts_its_filter() {
        let mut s = KeypointSmoother::new(OneEuroParams::default());
        let mut b = Body25::default();
        b.keypoints[4] = Keypoint::new(10.0, 10.0, 0.9);
        s.smooth(0.0, &b);
        b.keypoints[4] = Keypoint::default();
        let out = s.smooth(0.033, &b);
        assert!(!out.keypoints[4].is_present());
        b.keypoints[4] = Keypoint::new(200.0, 50.0, 0.8);
        let out = s.smooth(0.066, &b);
        assert_eq!((out.keypoints[4].x, out.keypoints[4].y), (200.0, 50.0));
        assert_eq!(out.keypoints[4].confidence, 0.8);
    }
}
