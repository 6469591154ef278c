//! Legs of three or more segments (digitigrade: a dog's hind leg, a
//! bird's, a mech's) reaching a target while keeping their shape.
//!
//! A two-bone leg has one bend, so its length fixes it. A longer leg has a
//! bend at every inner joint, and many shapes reach the same point; the one
//! wanted is the animation's, folded or unfolded. So every inner joint's
//! bend (the rotation from the bone before it to the bone after it) is
//! scaled by one common factor `s`: `s = 1` is the animated shape, `s = 0`
//! the leg straight, `s > 1` folded further. The ratio of the bends stays
//! the animation's, no joint changes its bend direction, and `s` is found
//! by bisection from the animated shape, so a target that moves a little
//! moves the leg a little (no jitter). Then the whole leg turns about its
//! root, the least turn, to put its end on the target. This is what
//! Unreal's Leg IK and Final IK's grounder do for such legs, closed form
//! but for the one-dimensional search.

use bevy::math::{Quat, Vec3};

use super::pose::JointPose;
use super::{LENGTH_EPSILON, shortest_arc};

/// How a [`solve_keeping_bend_ratio`] went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BendRatioReport {
    /// Distance from the end joint to the target after the solve.
    pub error: f32,
    /// The factor every inner joint's bend was scaled by (`1`: the
    /// animated shape; `0`: straight, the target out of reach).
    pub bend_scale: f32,
    /// A bone has about zero length; nothing was moved.
    pub zero_length_bone: bool,
}

/// Bisection steps: the bracket shrinks 2^-32 times, far below what `f32`
/// positions resolve.
const STEPS: usize = 32;

/// Moves `joints` (root first, end last; at least three) so the end lands
/// on `target`, every inner joint's bend scaled by one factor and the leg
/// then turned about its root. A leg with no bend at all (straight) is
/// given one at its first inner joint, toward `bend_hint` (the character's
/// forward). Returns how it went; with fewer than three joints, a bone of
/// about zero length or a non-finite input, nothing moves.
///
/// ```
/// use bevy::math::{Quat, Vec3};
/// use bevy_ik_rig::solvers::{JointPose, solve_keeping_bend_ratio};
/// // A dog's hind leg: hip, knee (bent forward), hock (bent back), paw.
/// let points = [
///     Vec3::new(0.0, 1.0, 0.0),
///     Vec3::new(0.0, 0.7, 0.15),
///     Vec3::new(0.0, 0.35, -0.05),
///     Vec3::new(0.0, 0.0, 0.0),
/// ];
/// let mut joints: Vec<JointPose> = points
///     .iter()
///     .map(|&p| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY))
///     .collect();
/// let target = Vec3::new(0.05, 0.1, 0.05);
/// let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Z);
/// assert!(joints[3].position.distance(target) < 1e-5);
/// assert!(report.bend_scale > 1.0); // folded further to reach up
/// ```
pub fn solve_keeping_bend_ratio(
    joints: &mut [JointPose],
    target: Vec3,
    bend_hint: Vec3,
) -> BendRatioReport {
    let unmoved = |joints: &[JointPose], zero_length_bone| BendRatioReport {
        error: joints
            .last()
            .map_or(f32::INFINITY, |end| end.position.distance(target)),
        bend_scale: 1.0,
        zero_length_bone,
    };
    let bones = joints.len().saturating_sub(1);
    if bones < 2 || !target.is_finite() || !joints.iter().all(JointPose::is_finite) {
        return unmoved(joints, false);
    }
    let mut lengths = [0.0f32; MAX_BONES];
    let mut directions = [Vec3::ZERO; MAX_BONES];
    if bones > MAX_BONES {
        return unmoved(joints, false);
    }
    for bone in 0..bones {
        let span = joints[bone + 1].position - joints[bone].position;
        lengths[bone] = span.length();
        if lengths[bone] <= LENGTH_EPSILON {
            return unmoved(joints, true);
        }
        directions[bone] = span / lengths[bone];
    }
    // Each inner joint's bend, as an axis and an angle (world space).
    let mut bends = [(Vec3::X, 0.0f32); MAX_BONES];
    let mut any_bend = false;
    for joint in 1..bones {
        let (axis, angle) = bend_between(directions[joint - 1], directions[joint]);
        bends[joint] = (axis, angle);
        any_bend |= angle > 1e-4;
    }
    if !any_bend {
        // Straight: bend the first inner joint a little toward the hint.
        let axis = directions[0]
            .cross(bend_hint)
            .try_normalize()
            .unwrap_or_else(|| directions[0].any_orthonormal_vector());
        bends[1] = (-axis, 1e-3);
    }
    let shape = Shape {
        lengths: &lengths[..bones],
        directions: &directions[..bones],
        bends: &bends[..bones],
    };
    let root = joints[0].position;
    let wanted = root.distance(target);
    let largest = bends[1..bones]
        .iter()
        .map(|&(_, angle)| angle)
        .fold(0.0f32, f32::max);
    // Every bend may grow until the largest folds to 180 degrees (a leg
    // animated nearly straight as far as one animated well bent: they
    // fold alike; the straight leg's made-up bend too).
    let max_scale = core::f32::consts::PI / largest;
    // The end's distance from the root falls as the bends grow (on a
    // zig-zag leg; a curl's comes back out: see `nearest_reaching`);
    // search from the animated shape (s = 1) toward the wanted distance.
    let reach_at = |scale: f32| shape.end(scale).length();
    let at_one = reach_at(1.0);
    let scale = if at_one == wanted {
        1.0
    } else if at_one < wanted && reach_at(0.0) <= wanted {
        // Beyond even the straight leg's reach.
        0.0
    } else {
        nearest_reaching(&reach_at, wanted, at_one, max_scale)
    };
    // The shape at that scale, turned about the root onto the target.
    let end = shape.end(scale);
    let aim = match ((target - root).try_normalize(), end.try_normalize()) {
        (Some(to), Some(from)) => shortest_arc(from, to),
        _ => Quat::IDENTITY,
    };
    let mut frame = Quat::IDENTITY;
    let mut position = root;
    let mut parent_rotation = joints[0].parent_rotation;
    for joint in 0..=bones {
        if (1..bones).contains(&joint) {
            frame = shape.frame_change(frame, joint, scale);
        }
        let pose = &mut joints[joint];
        pose.position = position;
        pose.rotation = (aim * frame * pose.rotation).normalize();
        pose.parent_rotation = parent_rotation;
        parent_rotation = pose.rotation;
        if joint < bones {
            position += aim * (frame * (lengths[joint] * directions[joint]));
        }
    }
    let error = joints[bones].position.distance(target);
    BendRatioReport {
        error,
        bend_scale: scale,
        zero_length_bone: false,
    }
}

/// The scale between `low` and `high` where the end's distance from the
/// root (`reach_at`) comes to `wanted`, from `reach_at(low) > wanted` and
/// `reach_at(high) <= wanted`.
fn bisect(reach_at: &impl Fn(f32) -> f32, wanted: f32, mut low: f32, mut high: f32) -> f32 {
    for _ in 0..STEPS {
        let middle = 0.5 * (low + high);
        if reach_at(middle) > wanted {
            low = middle;
        } else {
            high = middle;
        }
    }
    0.5 * (low + high)
}

/// The bend from unit direction `from` to unit direction `to`, as a unit
/// axis and an angle in `[0, pi]`: from their cross product and dot
/// product, which keep tiny angles (the angle of a quaternion's `w` reads
/// 0 below about 5e-4 rad); the axis is `X` where they are parallel.
fn bend_between(from: Vec3, to: Vec3) -> (Vec3, f32) {
    let across = from.cross(to);
    let sin = across.length();
    let angle = sin.atan2(from.dot(to));
    if sin > 0.0 && (across / sin).is_finite() {
        (across / sin, angle)
    } else if angle > 1.0 {
        // Opposite: any axis across `from`.
        (from.any_orthonormal_vector(), angle)
    } else {
        (Vec3::X, 0.0)
    }
}

/// The scale nearest the animated shape's (`1`, whose end reaches
/// `at_one`) whose end reaches `wanted`: samples the bends folded from the
/// animated shape toward `max_scale` and unfolded from it toward straight,
/// nearest the animated shape first, as the reach need not move one way
/// (bends that all go one way, a curl, bring the end in and then out
/// again: a curl folded past its nearest reach reaches farther by folding
/// further, nearer by unfolding); the first that reaches, found by
/// bisection; else the nearest (the reach sampled nearest `wanted`, the
/// animated shape's included).
fn nearest_reaching(
    reach_at: &impl Fn(f32) -> f32,
    wanted: f32,
    at_one: f32,
    max_scale: f32,
) -> f32 {
    const SAMPLES: usize = 16;
    let farther = at_one < wanted;
    let (mut nearest, mut nearest_miss) = (1.0, (at_one - wanted).abs());
    let (mut folded, mut unfolded) = (1.0, 1.0);
    for sample in 1..=SAMPLES {
        let part = sample as f32 / SAMPLES as f32;
        for (previous, scale) in [
            (&mut folded, 1.0 + (max_scale - 1.0) * part),
            (&mut unfolded, 1.0 - part),
        ] {
            let reach = reach_at(scale);
            // (`bisect` takes the end of the bracket that reaches farther
            // than `wanted` first.)
            if farther && reach >= wanted {
                return bisect(reach_at, wanted, scale, *previous);
            }
            if !farther && reach <= wanted {
                return bisect(reach_at, wanted, *previous, scale);
            }
            let miss = (reach - wanted).abs();
            if miss < nearest_miss {
                (nearest, nearest_miss) = (scale, miss);
            }
            *previous = scale;
        }
    }
    nearest
}

/// Most bones a leg [`solve_keeping_bend_ratio`] takes has.
const MAX_BONES: usize = 8;

/// A leg's bones as the animation has them.
struct Shape<'a> {
    lengths: &'a [f32],
    directions: &'a [Vec3],
    /// Per joint (from 1), its bend as axis and angle.
    bends: &'a [(Vec3, f32)],
}

impl Shape<'_> {
    /// The world rotation a bone's frame undergoes when the bends are
    /// scaled by `scale`, given the previous bone's (`frame`): the bend at
    /// `joint` scaled, in place of the animated one.
    #[inline]
    fn frame_change(&self, frame: Quat, joint: usize, scale: f32) -> Quat {
        let (axis, angle) = self.bends[joint];
        let animated = Quat::from_axis_angle(axis, angle);
        let scaled = Quat::from_axis_angle(axis, scale * angle);
        // The bend's axis moves with the bone before it.
        (frame * scaled * animated.inverse()).normalize()
    }

    /// Where the end is, from the root, with the bends scaled by `scale`.
    fn end(&self, scale: f32) -> Vec3 {
        let mut frame = Quat::IDENTITY;
        let mut end = self.lengths[0] * self.directions[0];
        for joint in 1..self.lengths.len() {
            frame = self.frame_change(frame, joint, scale);
            end += frame * (self.lengths[joint] * self.directions[joint]);
        }
        end
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bends that all go one way (a curl: both 0.5 rad about +Z) and a
    /// target nearer the root than the most folded leg's end: a fold in
    /// between reaches it (both bends about 1.8 rad), and that is the
    /// answer. Before, the leg was folded all the way (the bones on each
    /// other, 0.5 m off), because the most folded shape reached farther.
    #[test]
    fn a_curled_leg_folds_only_as_far_as_the_target_needs() {
        let mut joints = leg(&[
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(1.877_582_6, 0.479_425_54, 0.0),
            Vec3::new(2.417_885_3, 1.320_895_1, 0.0),
        ]);
        let target = Vec3::new(0.5, 0.0, 0.0);
        let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Y);
        assert!(report.error < 1e-4, "{report:?}");
        assert!(
            report.bend_scale > 1.0 && report.bend_scale < 6.0,
            "{report:?}"
        );
    }

    /// The animated leg with its end swung a little about the root (the
    /// same distance from it): the leg turns onto it exactly, however
    /// small the swing. (Before, glam's `from_rotation_arc` took a turn
    /// below 7e-4 rad for none: a 0.5 mm swing was left 0.5 mm off.)
    #[test]
    fn a_small_swing_of_the_target_is_followed() {
        let animated = leg(&[
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.7, 0.15),
            Vec3::new(0.0, 0.35, -0.05),
            Vec3::new(0.0, 0.0, 0.02),
        ]);
        let root = animated[0].position;
        for swing in [1e-5, 1e-4, 5e-4, 1e-2] {
            let target = root + Quat::from_rotation_z(swing) * (animated[3].position - root);
            let mut joints = animated.clone();
            let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Z);
            assert!(report.error < 1e-6, "swing {swing}: {report:?}");
        }
    }

    /// A curl already folded past its nearest reach (each bend 2.5 rad,
    /// the end coming back out) and a target nearer: it unfolds to reach
    /// it (each bend about 2.28 rad). Before, only folding further was
    /// searched, which takes the end farther out: 0.35 off, worse than
    /// the animated pose's 0.30.
    #[test]
    fn a_curl_folded_past_its_nearest_reach_unfolds_to_the_target() {
        let p2 = Vec3::new(1.0 + 2.5f32.cos(), 2.5f32.sin(), 0.0);
        let p3 = p2 + Vec3::new(5f32.cos(), 5f32.sin(), 0.0);
        let mut joints = leg(&[Vec3::ZERO, Vec3::X, p2, p3]);
        let target = p3 * (0.3 / p3.length());
        let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Y);
        assert!(report.error < 1e-4, "{report:?}");
        assert!(report.bend_scale < 1.0, "{report:?}");
        // The bends keep their ratio (1:1).
        let bent = bends(&joints, Vec3::Z);
        assert!((bent[0] - bent[1]).abs() < 1e-4, "{bent:?}");
    }

    /// The same curl (its end 0.6023 from the root) and a target a little
    /// farther or nearer: it folds or unfolds a little, the bends staying
    /// near the animation's 2.5 rad. Before, for a target farther out only
    /// unfolding was searched: at 0.61 the bends jumped to 1.77 rad (a
    /// 1 cm move, 42 degrees a joint), where folding 0.5 % further reaches.
    #[test]
    fn a_curl_moves_little_for_a_target_that_moves_little() {
        let p2 = Vec3::new(1.0 + 2.5f32.cos(), 2.5f32.sin(), 0.0);
        let p3 = p2 + Vec3::new(5f32.cos(), 5f32.sin(), 0.0);
        let animated = leg(&[Vec3::ZERO, Vec3::X, p2, p3]);
        for distance in [0.59, 0.60, 0.61, 0.62] {
            let mut joints = animated.clone();
            let target = p3 * (distance / p3.length());
            let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Y);
            assert!(report.error < 1e-4, "{distance}: {report:?}");
            let bent = bends(&joints, Vec3::Z);
            assert!(
                bent.iter().all(|bend| (bend - 2.5).abs() < 0.05),
                "{distance}: {bent:?}"
            );
        }
    }

    fn leg(points: &[Vec3]) -> Vec<JointPose> {
        points
            .iter()
            .map(|&p| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY))
            .collect()
    }

    /// The signed bend at each inner joint about `axis`.
    fn bends(joints: &[JointPose], axis: Vec3) -> Vec<f32> {
        (1..joints.len() - 1)
            .map(|joint| {
                let before = joints[joint].position - joints[joint - 1].position;
                let after = joints[joint + 1].position - joints[joint].position;
                let (a, b) = (before.normalize(), after.normalize());
                a.cross(b).dot(axis).atan2(a.dot(b))
            })
            .collect()
    }

    #[test]
    fn a_digitigrade_leg_reaches_near_and_far_keeping_its_bend_ratio() {
        let animated = leg(&[
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.7, 0.15),
            Vec3::new(0.0, 0.35, -0.05),
            Vec3::new(0.0, 0.0, 0.02),
        ]);
        let before = bends(&animated, Vec3::X);
        for target in [
            Vec3::new(0.0, 0.0, 0.02),
            Vec3::new(0.0, 0.15, 0.0),
            Vec3::new(0.05, -0.05, 0.1),
            Vec3::new(0.0, 0.4, 0.1),
            Vec3::new(0.1, 0.05, -0.1),
        ] {
            let mut joints = animated.clone();
            let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Z);
            assert!(report.error < 1e-5, "{target}: {report:?}");
            assert!(joints[3].position.distance(target) < 1e-5);
            // Bone lengths kept.
            for bone in 0..3 {
                let was = animated[bone]
                    .position
                    .distance(animated[bone + 1].position);
                let now = joints[bone].position.distance(joints[bone + 1].position);
                assert!((was - now).abs() < 1e-5);
            }
            // Same signs, same ratio (the plane may turn a little with the
            // aim: measured about the turned plane's normal).
            let normal = (joints[1].position - joints[0].position)
                .cross(joints[2].position - joints[1].position)
                .normalize();
            let normal = if normal.dot(Vec3::X) < 0.0 {
                -normal
            } else {
                normal
            };
            let after = bends(&joints, normal);
            for (was, now) in before.iter().zip(&after) {
                assert_eq!(
                    was.signum(),
                    now.signum(),
                    "{target}: {before:?} -> {after:?}"
                );
            }
            let ratio = |b: &[f32]| b[0] / b[1];
            assert!(
                (ratio(&before) - ratio(&after)).abs() < 1e-3 * ratio(&before).abs(),
                "{target}: {before:?} -> {after:?}"
            );
        }
    }

    #[test]
    fn the_animated_target_changes_nothing_and_out_of_reach_straightens() {
        let animated = leg(&[
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.7, 0.15),
            Vec3::new(0.0, 0.35, -0.05),
            Vec3::new(0.0, 0.0, 0.02),
        ]);
        let mut joints = animated.clone();
        let report = solve_keeping_bend_ratio(&mut joints, animated[3].position, Vec3::Z);
        assert!((report.bend_scale - 1.0).abs() < 1e-5);
        for (a, b) in joints.iter().zip(&animated) {
            assert!(a.position.distance(b.position) < 1e-5);
        }
        let far = Vec3::new(0.0, -5.0, 0.0);
        let report = solve_keeping_bend_ratio(&mut joints, far, Vec3::Z);
        assert_eq!(report.bend_scale, 0.0);
        assert!(report.error > 3.0);
    }

    #[test]
    fn a_straight_leg_bends_toward_the_hint_and_bad_input_moves_nothing() {
        let straight = leg(&[
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.6, 0.0),
            Vec3::new(0.0, 0.3, 0.0),
            Vec3::new(0.0, 0.0, 0.0),
        ]);
        let mut joints = straight.clone();
        let target = Vec3::new(0.0, 0.2, 0.0);
        let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Z);
        assert!(report.error < 1e-5, "{report:?}");
        assert!(
            joints[1].position.z > 0.0,
            "the knee went {}",
            joints[1].position
        );

        let mut joints = straight.clone();
        let report = solve_keeping_bend_ratio(&mut joints, Vec3::NAN, Vec3::Z);
        assert_eq!(joints[3].position, straight[3].position);
        assert!(!report.zero_length_bone);
        let mut joints = leg(&[Vec3::ZERO, Vec3::ZERO, Vec3::Y, Vec3::Y * 2.0]);
        let report = solve_keeping_bend_ratio(&mut joints, Vec3::X, Vec3::Z);
        assert!(report.zero_length_bone);
    }

    /// Legs animated nearly straight (a mech's or a bird's, zig-zag bends
    /// of 2e-4 rad to 3 degrees) and a target at half their length: they
    /// fold to reach it, as an exactly straight leg does. Before, a bend
    /// was scaled by at most 8 whatever its size: the leg stayed nearly
    /// straight, 0.48 to 0.5 off, with no problem said.
    #[test]
    fn a_nearly_straight_leg_folds_to_a_near_target() {
        for bend in [0.0, 2e-4, 1e-3, 3f32.to_radians(), 10f32.to_radians()] {
            // Hip, knee bent forward by `bend`, hock back by as much, paw.
            let knee = Vec3::new(0.0, 0.6, 0.0);
            let shin = Quat::from_rotation_x(bend) * Vec3::NEG_Y * 0.4;
            let hock = knee + shin;
            let paw = hock + Vec3::NEG_Y * 0.2;
            let mut joints = leg(&[Vec3::Y, knee, hock, paw]);
            let target = Vec3::new(0.0, 0.5, 0.0);
            let report = solve_keeping_bend_ratio(&mut joints, target, Vec3::Z);
            assert!(report.error < 1e-4, "bend {bend}: {report:?}");
        }
    }
}
