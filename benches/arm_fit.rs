//! Cost of placing one arm per frame at 640×480 (issue "the arm from the depth itself": the
//! dense fit ≤ 3 ms per arm per frame on one core): the dense estimator tracking (previous
//! frame available, the normal case), from scratch (first frame: several starts), the torso
//! surface every dense fit starts with, and the rays estimator for comparison. The input is a
//! rendered configuration-2 frame with RealSense noise, its depth aligned to colour, and the
//! true 2-D keypoints.

use criterion::{criterion_group, criterion_main, Criterion};
use manipulens::arm::dense::DenseEstimator;
use manipulens::arm::rays::RaysEstimator;
use manipulens::arm::torso::TorsoSurface;
use manipulens::arm::{
    AlignedDepth, ArmEstimator, ArmInput, ArmJoints, DepthView, DepthWindow, Length, LengthSource,
};
use manipulens::camera::{AlignContext, AlignMethod, PixelRect};
use manipulens::kinematics::Side;
use manipulens::pose::{Body25, Keypoint};
use manipulens::synth::{self, BodyDims, Degradations, Rig, StartConfig, SynthOptions};

fn arm_fit(c: &mut Criterion) {
    let opts = SynthOptions::default();
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let q = StartConfig::Two.q();
    let pair = synth::render_pair(
        &rig,
        &dims,
        &q,
        &synth::LEFT_ARM_REST,
        &Degradations::realsense(),
        7,
    );
    let aligned = AlignContext::new(
        rig.depth.intrinsics,
        rig.color.intrinsics,
        rig.depth_to_color,
        rig.depth_units,
        AlignMethod::default(),
    )
    .align(&pair.depth)
    .expect("align");
    let mut body = Body25::default();
    for (i, p) in synth::body::keypoints(&dims, &q, &synth::LEFT_ARM_REST)
        .iter()
        .enumerate()
    {
        let px = rig.color.project(&rig.color.to_camera(p));
        body.keypoints[i] = Keypoint::new(px[0] as f32, px[1] as f32, 1.0);
    }
    let (w, h) = (opts.width, opts.height);
    let depth = DepthView {
        aligned: AlignedDepth {
            width: w,
            height: h,
            data: (&aligned).into(),
            scale: rig.depth_units,
            valid: PixelRect::whole(w, h),
        },
        intrinsics: rig.color.intrinsics,
        window: DepthWindow::default(),
    };
    let (skeleton, torso) = depth.lift_with_torso(&body);
    let input = ArmInput {
        side: Side::Right,
        joints: ArmJoints::of(Side::Right),
        body: &body,
        skeleton: &skeleton,
        depth: &depth,
        torso: torso.as_ref(),
        upper_arm: Length {
            m: dims.upper_arm,
            source: LengthSource::Height,
        },
        forearm: Length {
            m: dims.forearm,
            source: LengthSource::Height,
        },
        // As the subject model learns it from the lifted shoulders.
        shoulder_breadth: Some(2.0 * dims.shoulder_half_width),
        up: rig.up_color(),
        hand: None,
    };
    let mut g = c.benchmark_group("arm_fit_640x480");
    g.sample_size(30);
    let mut tracking = DenseEstimator::default();
    tracking.estimate(&input).expect("dense fit");
    g.bench_function("dense_tracking", |b| {
        b.iter(|| tracking.estimate(&input).expect("dense fit"))
    });
    g.bench_function("dense_first_frame", |b| {
        b.iter(|| {
            DenseEstimator::default()
                .estimate(&input)
                .expect("dense fit")
        })
    });
    // The torso's surface, part of each dense fit above.
    g.bench_function("torso_surface", |b| {
        b.iter(|| TorsoSurface::fit(&depth, &body).expect("torso"))
    });
    let mut rays = RaysEstimator::default();
    g.bench_function("rays", |b| b.iter(|| rays.estimate(&input).expect("rays")));
    g.finish();
}

criterion_group!(benches, arm_fit);
criterion_main!(benches);
