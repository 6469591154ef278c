//! Many one-joint aims at once (heads, eyes, turrets): [`solve_aim`]'s
//! look, worked on [`LANES`] joints side by side in SIMD lanes.
//!
//! A one-joint aim that nothing moves off its target (no clamp reached,
//! no speed limit, no hold) is one look: two frames and the rotation
//! between them ([`super::look`]); one that the hold, the clamp's cone or
//! the speed limit moves is that look's direction, moved, then one frame
//! onto another. That code is written once over a number type, and runs
//! here on eight joints in the lanes of the same instructions, as
//! [`solve_aim`] runs it on one: on x86 the rotations and reports are the
//! scalar solve's bit for bit. Joints the lanes do not finish (a yaw/pitch
//! box, a target or a clamped direction near the roll reference's axis,
//! an aim straight behind, degenerate or non-finite input) take
//! [`solve_aim`]'s general path.
//!
//! [`solve_aim`]: super::solve_aim

use bevy::math::{Quat, Vec3};

use super::aim::{AimAxis, AimConstants, AimReport, AimSettings, posed_aim, solve_aim_general};
#[cfg(target_arch = "x86_64")]
use super::lanes::avx2::Avx2Lanes;
use super::lanes::{LANES, LaneFloat, LaneMask, LaneVec3, Lanes};
use super::look::{JointAimConstants, PosedAim, Q4, aim_joint, joint_aim_input, move_aim};
use super::pose::JointPose;

/// One aiming joint for [`solve_aim_many`]: its pose (aimed in place), the
/// ray it aims, the target, the settings, last frame's direction, and
/// after the solve what it did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AimJoint {
    /// The joint's world pose, as for a one-joint
    /// [`solve_aim`](super::solve_aim).
    pub joint: JointPose,
    pub axis: AimAxis,
    pub target: Vec3,
    pub settings: AimSettings,
    /// Last frame's [`AimReport::direction`].
    pub previous: Option<Vec3>,
    /// Written by the solve.
    pub report: AimReport,
}

impl AimJoint {
    /// A joint to aim its `axis` at `target`.
    pub fn new(joint: JointPose, axis: AimAxis, target: Vec3, settings: AimSettings) -> Self {
        Self {
            joint,
            axis,
            target,
            settings,
            previous: None,
            report: AimReport::default(),
        }
    }
}

/// Aims every joint as a one-joint [`solve_aim`](super::solve_aim) would
/// (the same rotations and reports: bit for bit on x86, to rounding
/// elsewhere), eight at a time in SIMD lanes.
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{AimAxis, AimJoint, AimSettings, JointPose, solve_aim_many};
/// let head = JointPose::new(Vec3::Y * 1.6, Quat::IDENTITY, Quat::IDENTITY);
/// let eye = AimAxis { offset: Vec3::new(0.0, 0.09, 0.1), ..AimAxis::default() };
/// let level = AimSettings { up: Some(Vec3::Y), ..AimSettings::default() };
/// let mut heads: Vec<_> = (0..20)
///     .map(|i| AimJoint::new(head, eye, Vec3::new(i as f32 - 10.0, 2.0, 3.0), level))
///     .collect();
/// solve_aim_many(&mut heads);
/// for head in &heads {
///     assert!(head.report.miss < 1e-5);
/// }
/// ```
pub fn solve_aim_many(joints: &mut [AimJoint]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, just checked.
        unsafe { solve_batches_avx2(joints) };
        return;
    }
    solve_batches::<Lanes>(joints);
}

/// [`solve_batches`] compiled for AVX2, on lanes held in AVX registers:
/// each lane operation is one instruction on all eight lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_batches_avx2(joints: &mut [AimJoint]) {
    solve_batches::<Avx2Lanes>(joints);
}

#[inline(always)]
fn solve_batches<L: LaneFloat>(joints: &mut [AimJoint]) {
    let mut constants = AimConstants::default();
    for batch in joints.chunks_mut(LANES) {
        solve_batch::<L>(batch, &mut constants);
    }
}

/// Up to [`LANES`] joints; missing lanes repeat the last joint and are
/// thrown away.
#[inline(always)]
fn solve_batch<L: LaneFloat>(batch: &mut [AimJoint], constants: &mut AimConstants) {
    let Some(last) = batch.len().checked_sub(1) else {
        return;
    };
    let zero = L::ZERO;
    let zeros = LaneVec3::ZERO;
    let mut posed = PosedAim {
        pivot: zeros,
        animated: Q4 {
            x: zero,
            y: zero,
            z: zero,
            w: zero,
        },
        target: zeros,
        previous: zeros,
        parent_finite: LaneMask::NONE,
    };
    let mut shared = JointAimConstants {
        forward: zeros,
        up: zeros,
        offset: zeros,
        world_up: zeros,
        keeps_world_up: LaneMask::NONE,
        least_across_squared: zero,
        least_cos: zero,
        cone_sin: zero,
        least_step_cos: zero,
        step_sin: zero,
        step_chord_squared: zero,
        hold_below_with_previous: zero,
    };
    // Lanes `solve_aim`'s general path is to aim instead.
    let mut one_by_one = L::Mask::NONE;
    for lane in 0..LANES {
        let joint = &batch[lane.min(last)];
        // A joint whose axis and settings are the last one's has its
        // constants in place already: each new set fills its lane and
        // those after it.
        match constants.get(&joint.axis, &joint.settings) {
            (Some(one), changed) => {
                if changed || lane == 0 {
                    fill_constants(&mut shared, lane, &one);
                }
            }
            (None, _) => one_by_one.set(lane),
        }
        set_posed(
            &mut posed,
            lane,
            &posed_aim(&joint.joint, joint.target, joint.previous),
        );
    }
    let (input, usable) = joint_aim_input(&posed, &shared);
    let one_by_one = one_by_one | !usable;
    let aimed = aim_joint(&input);
    // Moved only where some lane needs it (a batch of free looks skips it).
    let moved = (aimed.regular & !aimed.done)
        .any()
        .then(|| move_aim(&input, &aimed));
    for (lane, joint) in batch.iter_mut().enumerate() {
        let free = aimed.done.lane(lane);
        // (`move_aim` is done only where the look was regular and moved.)
        let moved = moved
            .as_ref()
            .filter(|moved| !free && moved.done.lane(lane));
        if one_by_one.lane(lane) || !(free || moved.is_some()) {
            // As `solve_aim` goes on where its look is not the answer: a
            // look found not defined is not tried again.
            let try_end_look = one_by_one.lane(lane) || aimed.regular.lane(lane);
            let mut pose = [joint.joint];
            joint.report = solve_aim_general(
                &mut pose,
                &joint.axis,
                joint.target,
                &[],
                &joint.settings,
                joint.previous,
                try_end_look,
            );
            joint.joint = pose[0];
            continue;
        }
        let (rotation, direction, miss, clamped) = match moved {
            None => (&aimed.rotation, &aimed.direction, aimed.miss, false),
            Some(moved) => (&moved.rotation, &moved.direction, moved.miss, true),
        };
        joint.joint.rotation = Quat::from_xyzw(
            rotation.x.lane(lane),
            rotation.y.lane(lane),
            rotation.z.lane(lane),
            rotation.w.lane(lane),
        );
        joint.report = AimReport::looked(direction.lane(lane), miss.lane(lane), clamped);
    }
}

/// Puts one joint's pose, target and last direction into lane `lane`.
#[inline(always)]
fn set_posed<L: LaneFloat>(lanes: &mut PosedAim<L>, lane: usize, one: &PosedAim<f32>) {
    lanes.pivot.set(lane, one.pivot.into());
    let animated = &mut lanes.animated;
    animated.x.set_lane(lane, one.animated.x);
    animated.y.set_lane(lane, one.animated.y);
    animated.z.set_lane(lane, one.animated.z);
    animated.w.set_lane(lane, one.animated.w);
    lanes.target.set(lane, one.target.into());
    lanes.previous.set(lane, one.previous.into());
    if one.parent_finite {
        lanes.parent_finite.set(lane);
    }
}

/// Puts one joint's constants into lane `from` and every lane after it.
#[inline(always)]
fn fill_constants<L: LaneFloat>(
    lanes: &mut JointAimConstants<L>,
    from: usize,
    one: &JointAimConstants<f32>,
) {
    for lane in from..LANES {
        lanes.forward.set(lane, one.forward.into());
        lanes.up.set(lane, one.up.into());
        lanes.offset.set(lane, one.offset.into());
        lanes.world_up.set(lane, one.world_up.into());
        if one.keeps_world_up {
            lanes.keeps_world_up.set(lane);
        } else {
            lanes.keeps_world_up.clear(lane);
        }
        lanes
            .least_across_squared
            .set_lane(lane, one.least_across_squared);
        lanes.least_cos.set_lane(lane, one.least_cos);
        lanes.cone_sin.set_lane(lane, one.cone_sin);
        lanes.least_step_cos.set_lane(lane, one.least_step_cos);
        lanes.step_sin.set_lane(lane, one.step_sin);
        lanes
            .step_chord_squared
            .set_lane(lane, one.step_chord_squared);
        lanes
            .hold_below_with_previous
            .set_lane(lane, one.hold_below_with_previous);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solvers::AimClamp;
    use crate::solvers::solve_aim;

    /// Heads in every direction around, some clamped, some held, some
    /// speed-limited, a few degenerate: the batched solve, in either lane
    /// type, is the scalar one bit for bit.
    #[test]
    fn batched_aims_are_the_scalar_aims_bit_for_bit() {
        let mut random = crate::solvers::test_random(0x9e37_79b9);
        let mut joints = Vec::new();
        for index in 0..203 {
            let rotation = Quat::from_euler(
                bevy::math::EulerRot::YXZ,
                random() * 3.0,
                random() * 0.4,
                random() * 0.2,
            );
            let head = JointPose::new(Vec3::new(random(), 1.6, random()), rotation, Quat::IDENTITY);
            let axis = AimAxis {
                offset: Vec3::new(0.0, 0.09, 0.1) * (index % 3) as f32,
                ..AimAxis::default()
            };
            let target = match index % 17 {
                // On the eye; straight above; not finite.
                0 => head.position + head.rotation * axis.offset,
                1 => head.position + Vec3::Y * 2.0,
                2 => Vec3::new(f32::NAN, 0.0, 0.0),
                _ => Vec3::new(random(), 1.6 + random(), random()) * 4.0,
            };
            let settings = AimSettings {
                clamp: match index % 4 {
                    0 => AimClamp::NONE,
                    1 => AimClamp::cone(80f32.to_radians()),
                    2 => AimClamp {
                        yaw: 1.0,
                        ..AimClamp::NONE
                    },
                    _ => AimClamp::cone(120f32.to_radians()),
                },
                up: (index % 5 != 0).then_some(Vec3::Y),
                max_step: if index % 7 == 0 { 0.05 } else { f32::INFINITY },
            };
            let mut joint = AimJoint::new(head, axis, target, settings);
            joint.previous = (index % 2 == 0).then(|| Vec3::new(random(), random(), -1.0));
            joints.push(joint);
        }
        let mut in_lanes = 0;
        let mut single = joints.clone();
        for one in &mut single {
            let mut pose = [one.joint];
            one.report = solve_aim(
                &mut pose,
                &one.axis,
                one.target,
                &[],
                &one.settings,
                one.previous,
            );
            one.joint = pose[0];
            in_lanes += usize::from(!one.report.clamped && one.report.direction.is_some());
        }
        // `solve_aim_many` takes the AVX2 lanes where the CPU has AVX2; the
        // portable lanes are what other CPUs run.
        let paths: [fn(&mut [AimJoint]); 2] = [solve_aim_many, solve_batches::<Lanes>];
        for solve in paths {
            let mut batched = joints.clone();
            solve(&mut batched);
            for (one, many) in single.iter().zip(&batched) {
                same_aim(one, many);
            }
        }
        println!("{in_lanes} of {} aimed without a clamp", joints.len());
        assert!(in_lanes > joints.len() / 3);
    }

    /// The same rotation and report, bit for bit.
    fn same_aim(one: &AimJoint, many: &AimJoint) {
        assert_eq!(
            (
                one.joint.rotation.to_array().map(f32::to_bits),
                one.report.miss.to_bits()
            ),
            (
                many.joint.rotation.to_array().map(f32::to_bits),
                many.report.miss.to_bits()
            ),
            "{one:?}\n{many:?}"
        );
        assert_eq!(one.report.direction, many.report.direction);
        assert_eq!(one.report, many.report);
    }
}
