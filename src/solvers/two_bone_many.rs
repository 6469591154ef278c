//! The analytic two-bone solve of many chains at once: [`solve_two_bone`]'s
//! arithmetic, worked on [`LANES`] chains side by side in SIMD lanes
//! (structure of arrays, as ozz-animation's jobs do).
//!
//! One solve waits on a dozen dependent square roots and divisions; solving
//! eight chains in the lanes of the same instructions costs little more
//! than one alone. The lanes take the scalar solve's steps in its order
//! (and sum as glam's SSE2 code does), so on x86 results and reports are
//! the scalar solve's bit for bit. Chains the lanes do not cover
//! (degenerate or non-finite input, a straight chain with neither a hinge,
//! a pole nor a target off its line, a target on the root, the Euler aim)
//! are handed to [`solve_two_bone`]; straight chains (a standing leg, a
//! rest pose) stay in the lanes.

use bevy::math::Vec3;

#[cfg(target_arch = "x86_64")]
use super::lanes::avx2::Avx2Lanes;
use super::lanes::{
    LANES, LaneFloat, LaneMask, LaneQuat, LaneVec3, Lanes, rotation_from_cos_sin, shortest_arc,
};
use super::{
    AimMethod, JointPose, LENGTH_EPSILON, SMALL_BONE, TwoBoneReport, TwoBoneSettings,
    soft_reach_distance, solve_two_bone,
};

/// One chain for [`solve_two_bone_many`]: the pose (solved in place), the
/// target, the settings, and after the solve what it did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBoneChain {
    /// `[root, middle, end]`, as for [`solve_two_bone`].
    pub joints: [JointPose; 3],
    pub target: Vec3,
    pub settings: TwoBoneSettings,
    /// Written by the solve.
    pub report: TwoBoneReport,
}

impl TwoBoneChain {
    /// A chain to solve toward `target`.
    pub fn new(joints: [JointPose; 3], target: Vec3, settings: TwoBoneSettings) -> Self {
        Self {
            joints,
            target,
            settings,
            report: TwoBoneReport::default(),
        }
    }
}

/// Solves every chain as [`solve_two_bone`] would (the same reports and
/// poses: bit for bit on x86, to rounding elsewhere), eight at a time in
/// SIMD lanes: for many chains, several times faster than one call per
/// chain.
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{JointPose, TwoBoneChain, TwoBoneSettings, solve_two_bone_many};
/// let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
/// let arm = [joint(0.0), joint(3.0), joint(5.0)];
/// let targets = (0..20).map(|i| Vec3::new(-3.0, 2.0 + 0.01 * i as f32, 0.5));
/// let mut chains: Vec<_> = targets
///     .map(|target| TwoBoneChain::new(arm, target, TwoBoneSettings::default()))
///     .collect();
/// solve_two_bone_many(&mut chains);
/// for chain in &chains {
///     assert!(chain.joints[2].position.distance(chain.target) < 1e-4);
///     assert!(chain.report.error < 1e-4);
/// }
/// ```
pub fn solve_two_bone_many(chains: &mut [TwoBoneChain]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, just checked.
        unsafe { solve_batches_avx2(chains) };
        return;
    }
    solve_batches::<Lanes>(chains);
}

/// [`solve_batches`] compiled for AVX2, on lanes held in AVX registers:
/// each lane operation is one instruction on all eight lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_batches_avx2(chains: &mut [TwoBoneChain]) {
    solve_batches::<Avx2Lanes>(chains);
}

#[inline(always)]
fn solve_batches<L: LaneFloat>(chains: &mut [TwoBoneChain]) {
    for batch in chains.chunks_mut(LANES) {
        solve_batch::<L>(batch);
    }
}

/// Up to [`LANES`] chains; missing lanes repeat the last chain and are
/// thrown away.
///
/// The batch functions are inlined into the AVX2 entry point so they are
/// compiled for it (and `Avx2Lanes`' intrinsics inlined into them); not in
/// debug builds, where one function holding all of them would need a stack
/// frame bigger than a test thread has (there each intrinsic is a call).
#[cfg_attr(not(debug_assertions), inline(always))]
fn solve_batch<L: LaneFloat>(batch: &mut [TwoBoneChain]) {
    let Some(last) = batch.len().checked_sub(1) else {
        return;
    };
    let mut input = BatchInput {
        positions: [LaneVec3::ZERO; 3],
        rotations: [LaneQuat::IDENTITY; 3],
        parent_rotations: [LaneQuat::IDENTITY; 3],
        target: LaneVec3::ZERO,
        hinge: LaneVec3::ZERO,
        has_hinge: L::Mask::NONE,
        pole: LaneVec3::ZERO,
        has_pole: L::Mask::NONE,
        soft_reach: L::ZERO,
        one_by_one: L::Mask::NONE,
    };
    for lane in 0..LANES {
        let chain = &batch[lane.min(last)];
        for (joint, pose) in chain.joints.iter().enumerate() {
            input.positions[joint].set(lane, pose.position);
            input.rotations[joint].set(lane, pose.rotation);
            input.parent_rotations[joint].set(lane, pose.parent_rotation);
        }
        input.target.set(lane, chain.target);
        let settings = &chain.settings;
        if let Some(hinge) = settings.hinge_axis {
            input.hinge.set(lane, hinge);
            input.has_hinge.set(lane);
        }
        if let Some(pole) = settings.pole {
            input.pole.set(lane, pole);
            input.has_pole.set(lane);
        }
        input.soft_reach.set_lane(lane, settings.soft_reach);
        if settings.aim != AimMethod::ShortestArc || !settings.aim_frame.is_finite() {
            input.one_by_one.set(lane);
        }
    }
    let solved = solve_lanes(&input);
    for (lane, chain) in batch.iter_mut().enumerate() {
        if solved.one_by_one.lane(lane) {
            chain.report = solve_two_bone(&mut chain.joints, chain.target, &chain.settings);
            continue;
        }
        let [root, middle, end] = &mut chain.joints;
        root.rotation = solved.rotations[0].lane(lane);
        middle.position = solved.positions[0].lane(lane);
        middle.rotation = solved.rotations[1].lane(lane);
        middle.parent_rotation = solved.parent_rotations[0].lane(lane);
        end.position = solved.positions[1].lane(lane);
        end.rotation = solved.rotations[2].lane(lane);
        end.parent_rotation = solved.parent_rotations[1].lane(lane);
        chain.report = TwoBoneReport {
            error: solved.error.lane(lane),
            out_of_reach: solved.out_of_reach.lane(lane),
            hinge_reach: solved.hinge_bound.lane(lane).then(|| {
                (
                    solved.hinge_reach.0.lane(lane),
                    solved.hinge_reach.1.lane(lane),
                )
            }),
            ..TwoBoneReport::default()
        };
    }
}

/// The unit vector across `unit_upper` toward `other`, and the lanes
/// where there is one.
#[inline(always)]
fn across<L: LaneFloat>(unit_upper: LaneVec3<L>, other: LaneVec3<L>) -> (LaneVec3<L>, L::Mask) {
    let v = unit_upper.cross(other.divide(other.length()));
    let length_squared = v.length_squared();
    let valid = length_squared.gt(L::splat(LENGTH_EPSILON * LENGTH_EPSILON))
        & length_squared.lt(L::splat(f32::INFINITY));
    (v.divide(length_squared.sqrt()), valid)
}

/// How far a straight chain bent to `lower` puts its knee toward the
/// pole (`pole_offset` from the root), across the line from the root to
/// the end; minus infinity where there is no line.
#[inline(always)]
fn pole_score<L: LaneFloat>(upper: LaneVec3<L>, lower: LaneVec3<L>, pole_offset: LaneVec3<L>) -> L {
    let line = upper + lower;
    let length_squared = line.length_squared();
    let valid = length_squared.gt(L::splat(LENGTH_EPSILON * LENGTH_EPSILON))
        & length_squared.lt(L::splat(f32::INFINITY));
    let line = line.divide(length_squared.sqrt());
    let knee = upper - line.scale(line.dot(upper));
    let pole_across = pole_offset - line.scale(line.dot(pole_offset));
    valid.select(knee.dot(pole_across), L::splat(f32::NEG_INFINITY))
}

/// The batch, one lane per chain.
struct BatchInput<L: LaneFloat> {
    positions: [LaneVec3<L>; 3],
    rotations: [LaneQuat<L>; 3],
    parent_rotations: [LaneQuat<L>; 3],
    target: LaneVec3<L>,
    hinge: LaneVec3<L>,
    has_hinge: L::Mask,
    pole: LaneVec3<L>,
    has_pole: L::Mask,
    soft_reach: L,
    /// Lanes already known to need [`solve_two_bone`].
    one_by_one: L::Mask,
}

/// What changes: the middle and end positions, the three rotations, the
/// middle and end parent rotations.
struct BatchOutput<L: LaneFloat> {
    positions: [LaneVec3<L>; 2],
    rotations: [LaneQuat<L>; 3],
    parent_rotations: [LaneQuat<L>; 2],
    error: L,
    out_of_reach: L::Mask,
    /// Lanes whose given hinge cannot make the wanted length, and the
    /// nearest and farthest lengths it can make (`TwoBoneReport::hinge_reach`).
    hinge_bound: L::Mask,
    hinge_reach: (L, L),
    /// Lanes whose results are not valid: solve them with [`solve_two_bone`].
    one_by_one: L::Mask,
}

/// [`solve_two_bone`] on every lane, for the cases it covers; the others
/// are marked in `one_by_one`. Same steps, in the same order, as the scalar
/// solve; comments there say why.
#[cfg_attr(not(debug_assertions), inline(always))]
fn solve_lanes<L: LaneFloat>(input: &BatchInput<L>) -> BatchOutput<L> {
    let zero = L::ZERO;
    let one = L::ONE;
    let mut one_by_one = input.one_by_one;

    // NaN or infinite anywhere: the scalar solve reports it.
    // (Loops, not folds: a closure the compiler leaves out of line is
    // compiled without AVX2, and its lane operations become calls.)
    let mut positions = zero;
    for v in &input.positions {
        positions = positions + v.non_finite_marker();
    }
    let (mut rotations, mut parent_rotations) = (zero, zero);
    for (q, parent) in input.rotations.iter().zip(&input.parent_rotations) {
        rotations = rotations + q.non_finite_marker();
        parent_rotations = parent_rotations + parent.non_finite_marker();
    }
    let marker = positions
        + rotations
        + parent_rotations
        + input.target.non_finite_marker()
        + input.hinge.non_finite_marker()
        + input.pole.non_finite_marker();
    one_by_one = one_by_one | !marker.equal_to(zero);

    let [root, middle, end] = input.positions;
    let upper = middle - root;
    let lower = end - middle;
    let upper_squared = upper.length_squared();
    let (l1, l2) = (upper_squared.sqrt(), lower.length());
    let reach = l1 + l2;
    // Bones whose squared reach overflows: the scalar solve says so.
    one_by_one = one_by_one | !(reach * reach).lt(L::splat(f32::INFINITY));
    let to_target = input.target - root;
    let distance_squared = to_target.length_squared();
    // Targets whose squared distance overflows are moved by the scalar solve.
    one_by_one = one_by_one | !distance_squared.lt(L::splat(f32::INFINITY));
    let distance = distance_squared.sqrt();
    // Small chains are solved at unit size by the scalar solve.
    // (The same squared test as the scalar solve's, not `l1 < SMALL_BONE`:
    // the square root can round a bone just under it up to it.)
    one_by_one = one_by_one
        | upper_squared.lt(L::splat(SMALL_BONE * SMALL_BONE))
        | l2.le(L::splat(LENGTH_EPSILON));

    // Length step (`bend_to_length`), for bones that are not straight.
    let shortest = (l1 - l2).abs();
    let mut wanted = distance;
    let soft = input.soft_reach.gt(zero);
    if soft.any() {
        for lane in 0..LANES {
            if soft.lane(lane) {
                let soft = soft_reach_distance(
                    distance.lane(lane),
                    reach.lane(lane),
                    input.soft_reach.lane(lane),
                );
                wanted.set_lane(lane, soft);
            }
        }
    }
    let out_of_reach = distance.gt(reach) | distance.lt(shortest);
    let wanted = wanted.clamp(shortest, reach);

    let bend_normal = upper.cross(lower);
    let bend_area = bend_normal.length();
    let straight = bend_area.le(L::splat(1e-4) * l1 * l2);
    let hinge_squared = input.hinge.length_squared();
    one_by_one = one_by_one
        | (input.has_hinge
            & !(hinge_squared.gt(L::splat(LENGTH_EPSILON * LENGTH_EPSILON))
                & hinge_squared.lt(L::splat(f32::INFINITY))));
    let mut hinge = input.has_hinge.select_vec(
        input.hinge.divide(hinge_squared.sqrt()),
        bend_normal.divide(bend_area),
    );
    let pole_offset = input.pole - root;
    // A pole so far that its squared offset overflows: the scalar solve
    // scales it down.
    one_by_one =
        one_by_one | (input.has_pole & !pole_offset.length_squared().lt(L::splat(f32::INFINITY)));
    // A straight chain without a hinge bends across the upper bone, toward
    // the pole, or else toward the target (`across` in the scalar solve).
    let free_straight = straight & !input.has_hinge;
    // Straight lanes bending across the upper bone toward the pole.
    let mut pole_hinge = L::Mask::NONE;
    if free_straight.any() {
        let unit_upper = upper.divide(l1);
        let (toward_pole, pole_valid) = across(unit_upper, pole_offset);
        let (toward_target, target_valid) = across(unit_upper, to_target);
        let by_pole = input.has_pole & pole_valid;
        pole_hinge = free_straight & by_pole;
        // Neither gives a plane: the scalar solve picks any axis.
        one_by_one = one_by_one | (free_straight & !by_pole & !target_valid);
        let straight_hinge = by_pole.select_vec(toward_pole, toward_target);
        hinge = free_straight.select_vec(straight_hinge, hinge);
    }
    let lower_along = hinge.scale(hinge.dot(lower));
    let lower_across = lower - lower_along;
    let hinge_cross_lower = hinge.cross(lower_across);
    let b = upper.dot(lower_across);
    let c = upper.dot(hinge_cross_lower);
    let (mut amplitude, mut w_min, mut w_max) = (l1 * l2, shortest, reach);
    // The law of cosines holds for a hinge across both bones (a straight
    // chain's is across its upper bone, and so to rounding across its
    // lower one); a given hinge takes the general form.
    if input.has_hinge.any() {
        let axial = hinge.dot(upper) + hinge.dot(lower);
        let axial = axial * axial;
        let upper_across = (upper - hinge.scale(hinge.dot(upper))).length();
        let lower_across_length = lower_across.length();
        let nearest = upper_across - lower_across_length;
        let farthest = upper_across + lower_across_length;
        let general = input.has_hinge;
        amplitude = general.select((b * b + c * c).sqrt(), amplitude);
        w_min = general.select((axial + nearest * nearest).sqrt(), w_min);
        w_max = general.select((axial + farthest * farthest).sqrt(), w_max);
    }
    // A hinge along a bone cannot change the length.
    one_by_one = one_by_one | amplitude.le(L::splat(LENGTH_EPSILON * LENGTH_EPSILON));
    let hinge_bound = input.has_hinge & (wanted.lt(w_min) | wanted.gt(w_max));
    let wanted = wanted.clamp(w_min, w_max);
    let farther = ((w_max - wanted) * (w_max + wanted)).max(zero);
    let nearer = ((wanted - w_min) * (wanted + w_min)).max(zero);
    let (cos_phase, sin_phase) = (b / amplitude, c / amplitude);
    let total = nearer + farther;
    let has_total = total.gt(zero);
    let cos_spread = has_total.select((nearer - farther) / total, one);
    let sin_spread = has_total.select((nearer * farther).sqrt() * 2.0 / total, zero);
    let candidates = [
        (
            cos_phase * cos_spread + sin_phase * sin_spread,
            sin_phase * cos_spread - cos_phase * sin_spread,
        ),
        (
            cos_phase * cos_spread - sin_phase * sin_spread,
            sin_phase * cos_spread + cos_phase * sin_spread,
        ),
    ];
    // (Pairs written out, not `array::map`s of closures: a closure the
    // compiler leaves out of line is compiled without AVX2, and its lane
    // operations become calls.)
    let turned = [
        lower_along
            + lower_across.scale(candidates[0].0)
            + hinge_cross_lower.scale(candidates[0].1),
        lower_along
            + lower_across.scale(candidates[1].0)
            + hinge_cross_lower.scale(candidates[1].1),
    ];
    // Keep the bend the chain already has, or else move least.
    let bends_negative = bend_normal.dot(hinge).sign_bit();
    let bends = [
        upper.cross(turned[0]).dot(hinge),
        upper.cross(turned[1]).dot(hinge),
    ];
    let keeps_first = bends[0].sign_bit().equals(bends_negative);
    let keeps_second = bends[1].sign_bit().equals(bends_negative);
    let first_moves_least = candidates[0].0.ge(candidates[1].0);
    let mut take_first = keeps_first
        .equals(keeps_second)
        .select_mask(first_moves_least, keeps_first);
    if straight.any() {
        // Straight: bend so the knee already points toward the pole; with
        // no pole, clockwise about the hinge (the notes' theta_2 < 0).
        let by_bend = bends[0].le(bends[1]);
        // Across the upper bone toward the pole: the bend and the end's
        // reach along the upper bone of opposite signs (the scalar solve's
        // `key`).
        let by_sign = if pole_hinge.any() {
            let keys = [
                bends[0] * upper.dot(upper + turned[0]),
                bends[1] * upper.dot(upper + turned[1]),
            ];
            keys[0].le(keys[1])
        } else {
            L::Mask::NONE
        };
        // Other straight lanes with a pole score both bends.
        let by_score = if (straight & input.has_pole & !pole_hinge).any() {
            let first = pole_score(upper, turned[0], pole_offset);
            first.ge(pole_score(upper, turned[1], pole_offset))
        } else {
            L::Mask::NONE
        };
        let by_pole = pole_hinge.select_mask(by_sign, by_score);
        let straight_first = input.has_pole.select_mask(by_pole, by_bend);
        take_first = straight.select_mask(straight_first, take_first);
    }
    let (cos, sin) = (
        take_first.select(candidates[0].0, candidates[1].0),
        take_first.select(candidates[0].1, candidates[1].1),
    );
    let bend = rotation_from_cos_sin(hinge, cos, sin, one);
    let lower = take_first.select_vec(turned[0], turned[1]);

    // Aim step, then the twist toward the pole.
    let shortest_direction = reach * LENGTH_EPSILON;
    let end_offset = upper + lower;
    let end_length = end_offset.length();
    one_by_one = one_by_one | distance.le(shortest_direction) | end_length.le(shortest_direction);
    let aim = to_target.divide(distance);
    let current = end_offset.divide(end_length);
    let (aim_turn, degenerate_arc) = shortest_arc(current, aim);
    one_by_one = one_by_one | degenerate_arc;
    let mut root_turn = aim_turn;
    if input.has_pole.any() {
        let knee_offset = aim_turn.rotate(upper);
        let pole_offset = input.pole - root;
        let knee_across = knee_offset - aim.scale(aim.dot(knee_offset));
        let pole_across = pole_offset - aim.scale(aim.dot(pole_offset));
        let no_plane = knee_across
            .length_squared()
            .le(knee_offset.length_squared() * 1e-10)
            | pole_across
                .length_squared()
                .le(pole_offset.length_squared() * 1e-10);
        let cos = knee_across.dot(pole_across);
        let sin = aim.dot(knee_across.cross(pole_across));
        let scale_squared = cos * cos + sin * sin;
        // Overflowing (a far pole): the scalar solve scales them down.
        one_by_one = one_by_one | (input.has_pole & !scale_squared.lt(L::splat(f32::INFINITY)));
        let twist = rotation_from_cos_sin(aim, cos, sin, scale_squared.sqrt());
        root_turn = (input.has_pole & !no_plane).select_quat(twist * aim_turn, aim_turn);
    }

    // Forward kinematics of the two rotations.
    let below_middle = root_turn * bend;
    let middle = root + root_turn.rotate(upper);
    let end = middle + root_turn.rotate(lower);
    let [root_rotation, middle_rotation, end_rotation] = input.rotations;
    let [_, middle_parent, end_parent] = input.parent_rotations;
    BatchOutput {
        positions: [middle, end],
        rotations: [
            (root_turn * root_rotation).normalize(),
            (below_middle * middle_rotation).normalize(),
            (below_middle * end_rotation).normalize(),
        ],
        parent_rotations: [
            (root_turn * middle_parent).normalize(),
            (below_middle * end_parent).normalize(),
        ],
        error: (end - input.target).length(),
        out_of_reach,
        hinge_bound,
        hinge_reach: (w_min, w_max),
        one_by_one,
    }
}

#[cfg(test)]
mod tests {
    use bevy::math::Quat;

    use super::*;

    /// The portable lanes (what a CPU without AVX2 runs) give what
    /// `solve_two_bone_many` gives here, and so (tests/two_bone.rs) what
    /// the scalar solve gives: bent, straight and folded arms, with and
    /// without hinge, pole and soft reach, a target on the root, NaN.
    #[test]
    fn portable_lanes_match_solve_two_bone_many() {
        let mut random = crate::solvers::test_random(0x1234_5679);
        let mut chains = Vec::new();
        for case in 0..403 {
            let rotation = Quat::from_xyzw(random(), random(), random(), 1.0).normalize();
            let root = Vec3::new(random(), random(), random());
            let upper =
                Vec3::new(random(), random(), random()).normalize() * (0.3 + random().abs());
            let lower = match case % 4 {
                0 => upper * 0.8,
                1 => -upper * 0.5,
                _ => Vec3::new(random(), random(), random()).normalize() * 0.6,
            };
            let joints = [
                JointPose::new(root, rotation, Quat::IDENTITY),
                JointPose::new(root + upper, rotation, rotation),
                JointPose::new(root + upper + lower, rotation, rotation),
            ];
            let mut target = root + Vec3::new(random(), random(), random()) * 1.5;
            match case % 41 {
                7 => target = root,
                8 => target.y = f32::NAN,
                _ => {}
            }
            let settings = TwoBoneSettings {
                hinge_axis: (case % 3 == 0).then_some(Vec3::new(random(), 1.0, random())),
                pole: (case % 2 == 0).then_some(root + Vec3::new(random(), random(), 2.0)),
                soft_reach: if case % 5 == 0 { 0.05 } else { 0.0 },
                ..Default::default()
            };
            chains.push(TwoBoneChain::new(joints, target, settings));
        }
        let mut portable = chains.clone();
        solve_batches::<Lanes>(&mut portable);
        solve_two_bone_many(&mut chains);
        for (case, (portable, many)) in portable.iter().zip(&chains).enumerate() {
            // Debug text: NaN != NaN.
            assert_eq!(format!("{portable:?}"), format!("{many:?}"), "case {case}");
        }
    }
}
