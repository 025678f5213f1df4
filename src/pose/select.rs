//! Subject selection: which of the persons in view is *the* subject, and keeping their
//! identity across frames.
//!
//! The default policy ([`SelectionPolicy::CentredLargest`]) prefers the person whose
//! shoulders are nearest the image centre and, among similarly centred people, the largest
//! (widest shoulders): the assessed person normally stands in front of the camera, centred.
//! Score = `(1 − d) · (½ + ½ · s / s_max)`, with `d` the distance of the shoulder midpoint from
//! the image centre divided by half the image diagonal and `s` the person's size (`s_max` the
//! largest among the candidates): the larger of the shoulder width and the neck–mid-hip
//! distance, so that a person turned sideways (narrow shoulders in the image) is not taken
//! for a small one. Candidates without both shoulders are never chosen.
//!
//! Identity: once a subject is chosen it gets a track id. When the subject is found again
//! (by a tracker or after re-acquisition) near where it was last seen — shoulder midpoint
//! within [`SubjectSelector::match_radius`] shoulder widths — the id is kept and that person
//! is preferred over the policy; otherwise the policy picks again and a new id is issued.

use super::body25::{Body25, Joint};

/// A person's size in pixels: the larger of the shoulder width and the neck–mid-hip distance.
pub fn person_size(body: &Body25) -> Option<f32> {
    let (_, shoulders) = body.shoulders()?;
    let torso = match (body.position(Joint::Neck), body.position(Joint::MidHip)) {
        (Some(n), Some(h)) => (n[0] - h[0]).hypot(n[1] - h[1]),
        _ => 0.0,
    };
    Some(shoulders.max(torso))
}

/// How the subject is chosen among several persons when there is no identity to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SelectionPolicy {
    /// Shoulders nearest the image centre, then largest (the default).
    #[default]
    CentredLargest,
    /// The largest person (see [`person_size`]).
    Largest,
}

/// Picks the subject among candidates and keeps its identity across frames.
#[derive(Debug, Clone)]
pub struct SubjectSelector {
    policy: SelectionPolicy,
    /// A candidate whose shoulder midpoint is within this many (last seen) shoulder widths of
    /// the subject's last position is the same person.
    pub match_radius: f32,
    last: Option<(u64, [f32; 2], f32)>,
    next_id: u64,
}

impl Default for SubjectSelector {
    fn default() -> Self {
        SubjectSelector::new(SelectionPolicy::default())
    }
}

impl SubjectSelector {
    /// A selector with the given policy and no subject yet.
    pub fn new(policy: SelectionPolicy) -> Self {
        SubjectSelector {
            policy,
            match_radius: 1.0,
            last: None,
            next_id: 1,
        }
    }

    /// The policy score of one candidate (higher is better); `None` without both shoulders.
    pub fn policy_score(
        &self,
        body: &Body25,
        width: u32,
        height: u32,
        max_shoulder: f32,
    ) -> Option<f32> {
        let (mid, _) = body.shoulders()?;
        let s = person_size(body)?;
        let size = if max_shoulder > 0.0 {
            s / max_shoulder
        } else {
            1.0
        };
        match self.policy {
            SelectionPolicy::Largest => Some(s),
            SelectionPolicy::CentredLargest => {
                // Keypoints use the centre convention: the image centre is at (w−1)/2, (h−1)/2.
                let cx = (width as f32 - 1.0) * 0.5;
                let cy = (height as f32 - 1.0) * 0.5;
                let half_diag = 0.5 * (width as f32).hypot(height as f32);
                let d = ((mid[0] - cx).hypot(mid[1] - cy) / half_diag).min(1.0);
                Some((1.0 - d) * (0.5 + 0.5 * size))
            }
        }
    }

    /// Chooses the subject among `candidates`; returns its index and track id and remembers
    /// it. Keeps the previous id when a candidate matches the subject's last position.
    pub fn select(
        &mut self,
        candidates: &[Body25],
        width: u32,
        height: u32,
    ) -> Option<(usize, u64)> {
        if let Some((id, pos, s)) = self.last {
            let best = candidates
                .iter()
                .enumerate()
                .filter_map(|(i, b)| {
                    let (mid, _) = b.shoulders()?;
                    let d = (mid[0] - pos[0]).hypot(mid[1] - pos[1]);
                    (d <= self.match_radius * s).then_some((i, d))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, _)) = best {
                self.update(id, &candidates[i]);
                return Some((i, id));
            }
        }
        let max_shoulder = candidates
            .iter()
            .filter_map(person_size)
            .fold(0.0f32, f32::max);
        let (i, _) = candidates
            .iter()
            .enumerate()
            .filter_map(|(i, b)| Some((i, self.policy_score(b, width, height, max_shoulder)?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let id = self.next_id;
        self.next_id += 1;
        self.update(id, &candidates[i]);
        Some((i, id))
    }

    /// Records where subject `id` is now (called by trackers on every tracked frame).
    pub fn update(&mut self, id: u64, body: &Body25) {
        if let Some((mid, s)) = body.shoulders() {
            self.last = Some((id, mid, s.max(1.0)));
        }
    }

    /// The current subject's track id, if any.
    pub fn current_id(&self) -> Option<u64> {
        self.last.map(|(id, _, _)| id)
    }

    /// Forgets the subject (the next selection issues a new id).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::body25::Keypoint;

    fn person(cx: f32, cy: f32, half: f32) -> Body25 {
        let mut b = Body25::default();
        b.set(Joint::RShoulder, Keypoint::new(cx - half, cy, 0.9));
        b.set(Joint::LShoulder, Keypoint::new(cx + half, cy, 0.9));
        b
    }

    #[test]
    fn prefers_centred_then_larger() {
        let mut sel = SubjectSelector::default();
        let c = [
            person(100.0, 100.0, 30.0),
            person(320.0, 230.0, 25.0),
            person(500.0, 240.0, 40.0),
        ];
        assert_eq!(sel.select(&c, 640, 480).map(|x| x.0), Some(1));
        // Two equally centred: the larger wins.
        let mut sel = SubjectSelector::default();
        let c = [person(300.0, 240.0, 10.0), person(340.0, 240.0, 40.0)];
        assert_eq!(sel.select(&c, 640, 480).map(|x| x.0), Some(1));
    }

    #[test]
    fn keeps_identity_when_subject_moves_off_centre() {
        let mut sel = SubjectSelector::default();
        let (_, id) = sel.select(&[person(320.0, 240.0, 30.0)], 640, 480).unwrap();
        // Subject walked right; a newcomer is now at the centre.
        let c = [person(330.0, 240.0, 30.0), person(370.0, 240.0, 30.0)];
        let c2 = [c[1].clone(), person(360.0, 240.0, 30.0)];
        assert_eq!(sel.select(&c, 640, 480), Some((0, id)));
        sel.update(id, &person(400.0, 240.0, 30.0));
        assert_eq!(sel.select(&c2, 640, 480), Some((0, id)));
        // Lost entirely, someone far away → new id.
        let (_, id2) = sel.select(&[person(50.0, 50.0, 30.0)], 640, 480).unwrap();
        assert_ne!(id, id2);
    }

    #[test]
    fn needs_shoulders() {
        let mut sel = SubjectSelector::default();
        assert!(sel.select(&[Body25::default()], 640, 480).is_none());
    }
}
