//! Which hand the dense fit models, chosen once per session from the depth itself.
//!
//! Hands differ more than any other part of the arm: a fist or a relaxed hand hanging along the
//! forearm is round, and the forearm's capsule continued past the wrist fits it; an open palm is
//! flat (8–9 cm across, 3–4 cm thick) and turned off the forearm's line by the wrist, and a
//! round capsule that must cover it drags the wrist towards the palm's centre (3 cm medially on
//! the developer mannequin's skinned human body, 7.5° of elbow flexion). Neither model suits
//! every subject: the flat one, on a round hand, lets the hand's turn absorb the forearm's
//! direction (2–4° of elbow flexion lost on capsule-handed subjects).
//!
//! So for the session's first [`DECIDE_FRAMES`] frames the fit runs with both hands and keeps
//! the one that explains the depth better, by the Bayesian information criterion: the flat hand
//! turns at the wrist by two more free angles ([`FLAT_EXTRA_PARAMETERS`]), and more freedom
//! always fits a little better — on round hands by 0–2 % of the residual. With `n` residuals
//! and residual sums `n·s²`, BIC prefers the flat hand when `n·ln(s_flat²/s_round²) + k·ln(n) <
//! 0`, i.e. when `s_flat/s_round < exp(−k·ln(n)/(2n))` ([`flat_threshold`]: 0.974 for the
//! fit's 200 points). `s` is the fits' square root of the variance factor, its median over the
//! deciding frames. Until the choice is made each frame answers with the hand the frames so
//! far prefer ([`HandChoice::tentative`]; the round hand for the first [`TENTATIVE_FRAMES`]),
//! each hand fitted on its own track. The flat palm is oriented by the pose model's knuckles,
//! or where it marks none by the depth's widest spread beyond the wrist
//! ([`super::palm_plane_from_depth`]).
//!
//! Measured with the bundled model, `s_flat/s_round` over the first 30 frames: 1.045, 1.136
//! and 1.018 on the developer mannequin's fists (D1–D3), 1.003–1.021 on the synth's capsule
//! hands, 0.851 on the skinned human body's open hand (D4) and 0.936 on a synth hand turning at
//! the wrist (`--wrist`). Over 30 frames the choice was the whole session's in every case.

/// Frames with both fits before the session's hand is chosen (one second at 30 frames/s).
pub const DECIDE_FRAMES: usize = 30;
/// Frames observed before the frames so far decide each deciding frame's answer
/// ([`HandChoice::tentative`]).
pub const TENTATIVE_FRAMES: usize = 5;
/// The flat hand's free parameters beyond the round hand's: the wrist's two deviations.
pub const FLAT_EXTRA_PARAMETERS: f64 = 2.0;

/// The ratio of residuals `s_flat/s_round` below which BIC prefers the flat hand, for `n`
/// residuals per fit.
pub fn flat_threshold(n: f64) -> f64 {
    if n <= 1.0 {
        return 0.0; // too few residuals to prefer the more complex model
    }
    (-FLAT_EXTRA_PARAMETERS * n.ln() / (2.0 * n)).exp()
}

/// The hand the fit models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HandModel {
    /// The forearm's capsule continued past the wrist.
    #[default]
    Round,
    /// A flat palm turned by the wrist, oriented by the knuckles.
    Flat,
}

impl HandModel {
    /// Its name in the log, the summary and the report.
    pub fn as_str(self) -> &'static str {
        match self {
            HandModel::Round => "round",
            HandModel::Flat => "flat",
        }
    }
}

/// The session's hand and what chose it: the flat and round fits' residual ratio over the
/// deciding frames against the criterion's threshold (flat when the ratio is below it).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct HandDecision {
    /// The hand chosen.
    pub model: HandModel,
    /// `s_flat/s_round`, the medians over the deciding frames.
    pub ratio: f64,
    /// [`flat_threshold`] for the fits' median number of residuals.
    pub threshold: f64,
}

/// The session's choice of hand, and the residuals it is made from.
#[derive(Debug, Clone, Default)]
pub struct HandChoice {
    round: Vec<f64>,
    flat: Vec<f64>,
    residuals: Vec<f64>,
    decision: Option<HandDecision>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

impl HandChoice {
    /// Whether the choice is still open.
    pub fn deciding(&self) -> bool {
        self.decision.is_none()
    }

    /// The hand to fit now: the choice, else the round hand.
    pub fn model(&self) -> HandModel {
        self.chosen().unwrap_or_default()
    }

    /// The chosen hand, once chosen.
    pub fn chosen(&self) -> Option<HandModel> {
        self.decision.map(|d| d.model)
    }

    /// The choice and the residuals it was made from, once made.
    pub fn decision(&self) -> Option<HandDecision> {
        self.decision
    }

    /// The hand the frames observed so far prefer: the choice once made; before, the same
    /// criterion over the frames so far once there are [`TENTATIVE_FRAMES`], else the round
    /// hand. While the choice is open both hands are fitted, and the frame's answer is this
    /// one's: a flat-handed subject's first second is not assessed with the round hand's
    /// error (7–10° of elbow flexion on the developer mannequin's skinned human body).
    pub fn tentative(&self) -> HandModel {
        match self.chosen() {
            Some(c) => c,
            None if self.round.len() >= TENTATIVE_FRAMES => self.criterion().model,
            None => HandModel::Round,
        }
    }

    /// BIC over the frames observed so far.
    fn criterion(&self) -> HandDecision {
        let ratio = median(&self.flat) / median(&self.round);
        let threshold = flat_threshold(median(&self.residuals));
        let model = match ratio < threshold {
            true => HandModel::Flat,
            false => HandModel::Round,
        };
        HandDecision {
            model,
            ratio,
            threshold,
        }
    }

    /// One frame's residuals `s` of the round and the flat fit (both must have run), and how
    /// many residuals the fit has (its arm points). Returns the choice on the frame it is made.
    pub fn observe(&mut self, round: f64, flat: f64, n: usize) -> Option<HandModel> {
        if self.decision.is_some() || !(round.is_finite() && flat.is_finite()) || round <= 0.0 {
            return None;
        }
        self.round.push(round);
        self.flat.push(flat);
        self.residuals.push(n as f64);
        if self.round.len() < DECIDE_FRAMES {
            return None;
        }
        let d = self.criterion();
        tracing::debug!(d.ratio, d.threshold, ?d.model, "hand residuals (flat/round)");
        self.decision = Some(d);
        Some(d.model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flat_hand_must_fit_better_by_more_than_its_extra_freedom_buys() {
        let mut c = HandChoice::default();
        assert_eq!(c.model(), HandModel::Round);
        // The flat fit is worse on a few frames (a start-up transient) but clearly better on
        // most: 0.44/0.49 = 0.90 < 0.974.
        for i in 0..DECIDE_FRAMES - 1 {
            let flat = if i < 5 { 1.5 } else { 0.44 };
            assert_eq!(c.observe(0.49, flat, 200), None);
            assert!(c.deciding());
        }
        // Non-finite residuals are not counted.
        assert_eq!(c.observe(f64::NAN, 0.4, 200), None);
        assert_eq!(c.observe(0.49, 0.44, 200), Some(HandModel::Flat));
        assert_eq!(c.model(), HandModel::Flat);
        // Later frames change nothing.
        assert_eq!(c.observe(0.1, 9.0, 200), None);
        assert_eq!(c.chosen(), Some(HandModel::Flat));

        // 1 % better is what two more free angles buy anyway: round.
        let mut c = HandChoice::default();
        for _ in 0..DECIDE_FRAMES - 1 {
            c.observe(0.50, 0.495, 200);
        }
        assert_eq!(c.observe(0.50, 0.495, 200), Some(HandModel::Round));
        // The same 1 % over 2000 residuals is evidence: flat.
        let mut c = HandChoice::default();
        for _ in 0..DECIDE_FRAMES - 1 {
            c.observe(0.50, 0.495, 2000);
        }
        assert_eq!(c.observe(0.50, 0.495, 2000), Some(HandModel::Flat));
    }

    #[test]
    fn the_deciding_frames_answer_with_the_hand_the_frames_so_far_prefer() {
        let mut c = HandChoice::default();
        // Too few frames to judge: round.
        for _ in 0..TENTATIVE_FRAMES - 1 {
            c.observe(0.49, 0.40, 200);
            assert_eq!(c.tentative(), HandModel::Round);
        }
        // Enough: the criterion over them, while the choice stays open.
        c.observe(0.49, 0.40, 200);
        assert_eq!(c.tentative(), HandModel::Flat);
        assert!(c.deciding());
        // A run of frames the round hand explains better turns it back.
        for _ in 0..2 * TENTATIVE_FRAMES {
            c.observe(0.49, 0.55, 200);
        }
        assert_eq!(c.tentative(), HandModel::Round);
        assert!(c.deciding());
        // Once chosen, the choice.
        while c.deciding() {
            c.observe(0.49, 0.55, 200);
        }
        assert_eq!(c.tentative(), HandModel::Round);
        assert_eq!(c.tentative(), c.model());
    }

    #[test]
    fn the_threshold_is_the_information_criterion_for_two_parameters() {
        // n·ln(t²) + 2·ln(n) = 0 at the threshold t.
        for n in [30.0, 200.0, 5000.0] {
            let t = flat_threshold(n);
            assert!(
                (n * (t * t).ln() + 2.0 * f64::ln(n)).abs() < 1e-9,
                "{n}: {t}"
            );
        }
        assert!((flat_threshold(200.0) - 0.9738).abs() < 1e-4);
        assert_eq!(flat_threshold(1.0), 0.0);
    }
}
