//! The 7-DoF arm's Jacobian for the assessment: the shipped chain (`models/chains/arm7_*.toml`,
//! docs/CONVENTIONS.md "7-DoF arm") bound to the session's upper-arm, forearm and hand lengths,
//! differentiated at q1…q7: the 3×7 position Jacobian of the hand centre in the torso frame B.

use std::cell::RefCell;

use nalgebra::SMatrix;

use crate::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
use crate::kinematics::chain::{Chain, ChainError};
use crate::kinematics::{ArmAngles, ArmModel, Side};

/// The 3×7 position Jacobian of the hand centre.
pub type Jacobian7 = SMatrix<f64, 3, 7>;

thread_local! {
    /// The last chain bound, by side and lengths: binding parses the description, and the
    /// lengths change rarely (session medians).
    static CHAIN: RefCell<Option<(Side, [u64; 3], Chain)>> = const { RefCell::new(None) };
}

/// q1…q7 of `angles` (q5…q7 zero where the frame has none).
pub fn joint_angles(angles: &ArmAngles) -> [f64; 7] {
    let [q1, q2, q3, q4] = angles.q;
    let w = angles.wrist.map_or([0.0; 3], |w| w.q);
    [q1, q2, q3, q4, w[0], w[1], w[2]]
}

/// `∂hand/∂(q1…q7)` in B for the arm's lengths (`arm.hand` the hand's).
pub fn jacobian(arm: &ArmModel, angles: &ArmAngles) -> Result<Jacobian7, ChainError> {
    let key = [arm.upper, arm.fore, arm.hand].map(f64::to_bits);
    let q = joint_angles(angles);
    CHAIN.with(|cell| {
        let mut cached = cell.borrow_mut();
        let fresh = !matches!(&*cached, Some((s, k, _)) if *s == arm.side && *k == key);
        if fresh {
            let lengths = ArmLengths {
                upper_arm: arm.upper,
                forearm: arm.fore,
                hand: arm.hand,
            };
            *cached = Some((
                arm.side,
                key,
                human_arm(HumanArm::Seven, arm.side, lengths, None)?,
            ));
        }
        let (_, _, chain) = cached.as_ref().expect("bound above");
        let state = chain.state(&q)?;
        Ok(state
            .position_jacobian::<7>()
            .expect("the shipped 7-DoF arm has seven joints"))
    })
}
