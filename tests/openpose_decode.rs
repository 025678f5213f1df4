//! OpenPose BODY_25 decoder on synthetic network outputs rendered from known skeletons: the
//! decoded keypoints must be the rendered ones (to sub-pixel) and grouped into the right people.

use manipulens::pose::openpose_decode::{
    decode, DecodeParams, DecodedPerson, PeakRefinement, MAP_INDEX, PAF_OFFSET,
};
use manipulens::pose::openpose_synth::{render, standing_person, RenderParams, Skeleton};
use manipulens::pose::{Joint, BODY25_LEN};

const W: usize = 656;
const H: usize = 368;

/// Three people: B's right forearm crosses A's left forearm; C has no left wrist.
fn scene() -> Vec<Skeleton> {
    let a = standing_person([150.3, 60.7], 30.0);
    let mut b = standing_person([330.6, 62.2], 28.0);
    b[Joint::RElbow.index()] = Some([250.4, 133.3]);
    b[Joint::RWrist.index()] = Some([180.7, 141.1]);
    let mut c = standing_person([520.9, 70.4], 27.0);
    c[Joint::LWrist.index()] = None;
    vec![a, b, c]
}

fn find_person<'a>(decoded: &'a [DecodedPerson], truth: &Skeleton) -> &'a DecodedPerson {
    let neck = truth[Joint::Neck.index()].unwrap();
    let hits: Vec<_> = decoded
        .iter()
        .filter(|p| {
            p.parts[Joint::Neck.index()].is_some_and(|k| (k.x - neck[0]).hypot(k.y - neck[1]) < 1.0)
        })
        .collect();
    assert_eq!(
        hits.len(),
        1,
        "exactly one decoded person with the neck at {neck:?}"
    );
    hits[0]
}

/// Every decoded person equals one true skeleton: same parts present, positions within `tol`.
fn assert_recovered(decoded: &[DecodedPerson], truth: &[Skeleton], tol: f32) {
    assert_eq!(decoded.len(), truth.len(), "number of people");
    for (n, t) in truth.iter().enumerate() {
        let p = find_person(decoded, t);
        for (part, (want, got)) in t.iter().zip(&p.parts).enumerate() {
            match (*want, *got) {
                (Some(want), Some(got)) => {
                    let err = (got.x - want[0]).hypot(got.y - want[1]);
                    assert!(
                        err <= tol,
                        "person {n} part {part}: got ({}, {}), want {want:?} (err {err} px)",
                        got.x,
                        got.y
                    );
                }
                (None, None) => {}
                (want, got) => panic!("person {n} part {part}: want {want:?}, got {got:?}"),
            }
        }
        let present = t.iter().filter(|x| x.is_some()).count();
        assert_eq!(p.part_count, present, "person {n} part count");
    }
}

#[test]
fn three_people_crossing_arms_and_missing_wrist_openpose_refinement() {
    let truth = scene();
    let maps = render(&truth, W, H, &RenderParams::default()); // σ = 1 px
    let people = decode(&maps, W, H, &DecodeParams::default()).unwrap();
    // OpenPose's 7×7 weighted centroid is biased by < 0.004 px for σ = 1.
    assert_recovered(&people, &truth, 0.01);
}

#[test]
fn log_parabola_refinement_is_exact_for_wide_peaks() {
    let truth = scene();
    let render_params = RenderParams {
        sigma: 4.0,
        limb_width: 3.0,
        peak: 1.0,
    };
    let maps = render(&truth, W, H, &render_params);
    let params = DecodeParams {
        refinement: PeakRefinement::LogParabola,
        ..DecodeParams::default()
    };
    let people = decode(&maps, W, H, &params).unwrap();
    assert_recovered(&people, &truth, 1e-3);

    // The same wide peaks through OpenPose's centroid are pulled towards the pixel centre,
    // which is why the refinement is selectable.
    let openpose = decode(&maps, W, H, &DecodeParams::default()).unwrap();
    let worst = truth
        .iter()
        .flat_map(|t| {
            let p = find_person(&openpose, t);
            (0..BODY25_LEN).filter_map(move |i| {
                let (w, g) = (t[i]?, p.parts[i]?);
                Some((g.x - w[0]).hypot(g.y - w[1]))
            })
        })
        .fold(0.0f32, f32::max);
    assert!(
        worst > 0.05,
        "centroid bias for σ = 4 should be visible, was {worst}"
    );
}

#[test]
fn a_perfect_person_scores_one() {
    // Integer positions: every peak is exactly 1 and every PAF sample exactly 1.
    let mut person = standing_person([300.0, 60.0], 30.0);
    for p in person.iter_mut().flatten() {
        *p = [p[0].round(), p[1].round()];
    }
    let maps = render(&[person], W, H, &RenderParams::default());
    let people = decode(&maps, W, H, &DecodeParams::default()).unwrap();
    assert_eq!(people.len(), 1);
    // 25 peaks + the 24 tree limbs that brought in a part (the two ear–shoulder loop limbs
    // add nothing).
    assert!(
        (people[0].raw_score - 49.0).abs() < 1e-3,
        "{}",
        people[0].raw_score
    );
    assert!((people[0].score() - 1.0).abs() < 1e-4);
}

#[test]
fn a_reversed_paf_breaks_the_limb_and_splits_the_person() {
    let person = standing_person([300.3, 60.6], 30.0);
    let mut maps = render(&[person], W, H, &RenderParams::default());
    // Neck→MidHip's PAF pointing hip→neck: the torso limb fails the line integral.
    let plane = W * H;
    let (mx, my) = MAP_INDEX[0];
    for c in [PAF_OFFSET + mx, PAF_OFFSET + my] {
        maps[c * plane..(c + 1) * plane]
            .iter_mut()
            .for_each(|v| *v = -*v);
    }
    let people = decode(&maps, W, H, &DecodeParams::default()).unwrap();
    assert_eq!(people.len(), 2, "upper and lower body apart");
    for p in &people {
        assert!(p.parts[Joint::Neck.index()].is_none() || p.parts[Joint::MidHip.index()].is_none());
    }
    let total: usize = people.iter().map(|p| p.part_count).sum();
    assert_eq!(total, BODY25_LEN);
}

#[test]
fn too_few_parts_or_weak_evidence_is_not_a_person() {
    // Two parts only.
    let mut pair: Skeleton = [None; BODY25_LEN];
    pair[Joint::Nose.index()] = Some([100.2, 100.0]);
    pair[Joint::Neck.index()] = Some([100.2, 140.0]);
    let maps = render(&[pair], W, H, &RenderParams::default());
    assert!(decode(&maps, W, H, &DecodeParams::default())
        .unwrap()
        .is_empty());

    // A whole person with faint heatmaps (0.06) and faint PAFs (0.1): per-part raw score
    // ≈ 0.16 < 0.4, dropped by default, kept when the threshold is off.
    let person = standing_person([300.3, 60.6], 30.0);
    let faint = RenderParams {
        peak: 0.06,
        ..RenderParams::default()
    };
    let mut maps = render(&[person], W, H, &faint);
    maps[PAF_OFFSET * W * H..]
        .iter_mut()
        .for_each(|v| *v *= 0.1);
    assert!(decode(&maps, W, H, &DecodeParams::default())
        .unwrap()
        .is_empty());
    let lenient = DecodeParams {
        min_person_score: 0.0,
        ..DecodeParams::default()
    };
    let people = decode(&maps, W, H, &lenient).unwrap();
    assert_eq!(people.len(), 1);
    assert_eq!(people[0].part_count, BODY25_LEN);
}

#[test]
fn nothing_in_empty_maps() {
    let maps = vec![0.0f32; 78 * W * H];
    assert!(decode(&maps, W, H, &DecodeParams::default())
        .unwrap()
        .is_empty());
}
