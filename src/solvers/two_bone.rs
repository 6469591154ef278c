//! Analytic two-bone IK: a length step by the law of cosines about the
//! hinge, then an aim step, then (shortest-arc aim only) a twist about the
//! root-to-target axis that puts the knee on the pole's side.
//!
//! "The notes" below are the convention this follows (the project's IK
//! notes): root `p1`, middle joint `p2`, end `p3`, links `l1 = |p2 - p1|`
//! and `l2 = |p3 - p2|`, in world space; for a target `r` from the root the
//! hinge opens to `phi`, with `cos(phi) = (r^2 - l1^2 - l2^2) / (-2 l1 l2)`,
//! and turns the lower link by `theta_2 = phi - 180 deg` (negative:
//! clockwise about the hinge); the root then turns by `sin(theta_1) =
//! -l2 sin(theta_2) / r` onto the frame's forward axis (+X), and aims with
//! a pitch `gamma = asin(p_d.y / r)` about +Z and a yaw `beta =
//! atan2(-p_d.z, p_d.x)` about +Y: `R_1 = Ry(beta) Rz(gamma) Rz(theta_1)`,
//! `R_2 = Rz(theta_2)`. Their worked example (links 3 and 2 along +X,
//! target `(-3, sqrt 7, 0)`: `theta_2 = -75.5225 deg`, `theta_1 = 28.9550`,
//! `gamma = 41.4096`, `beta = 180`) is [`TwoBoneAngles`]' doc test. The
//! Euler aim breaks down straight up or down and cannot honour a pole, so
//! the default aim is the shortest arc.

use bevy::math::{Quat, Vec3, Vec3A};
use bevy::reflect::Reflect;
use core::f32::consts::PI;

use super::{
    JointPose, LENGTH_EPSILON, UnitScale, direction_a, far_target_error, rotation_from_cos_sin_a,
    shortest_arc, shortest_arc_a, tame_far_offset, tame_far_target, wide,
};

/// How the aim step turns the bent chain toward the target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
pub enum AimMethod {
    /// The shortest-arc rotation (about `a x b`), then a twist toward the
    /// pole. No gimbal lock; honours the pole.
    #[default]
    ShortestArc,
    /// The notes' Euler form: `Rz(theta_1)` puts the chain on the frame's
    /// forward axis (+X), then a pitch `gamma` about +Z and a yaw `beta`
    /// about +Y (up). Kept so the worked example can be checked angle by
    /// angle; it ignores the pole, and the bend plane flips as the target
    /// passes straight above or below the root.
    EulerYawPitch,
}

/// Options of [`solve_two_bone`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBoneSettings {
    /// World-space hinge axis of the middle joint. `None` bends the chain in
    /// the plane it already bends in (or toward the pole when it is straight).
    pub hinge_axis: Option<Vec3>,
    /// World-space point the middle joint (knee, elbow) should point toward.
    pub pole: Option<Vec3>,
    /// How the aim step is done.
    pub aim: AimMethod,
    /// World rotation of the frame whose +X is forward and +Y up, used by
    /// [`AimMethod::EulerYawPitch`] (usually the root's parent rotation).
    pub aim_frame: Quat,
    /// Soft reach: the last `soft_reach x reach` of the reach is eased
    /// (exponentially) so the knee does not pop straight as the target
    /// crosses full extension. `0` turns it off (the effector then reaches
    /// every reachable target exactly).
    pub soft_reach: f32,
}

impl Default for TwoBoneSettings {
    fn default() -> Self {
        Self {
            hinge_axis: None,
            pole: None,
            aim: AimMethod::ShortestArc,
            aim_frame: Quat::IDENTITY,
            soft_reach: 0.0,
        }
    }
}

/// What [`solve_two_bone`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TwoBoneReport {
    /// Distance from the effector to the target after the solve.
    pub error: f32,
    /// The target lay beyond the chain's reach (or inside its smallest fold):
    /// the chain stopped at the nearest length it can make.
    pub out_of_reach: bool,
    /// A bone had zero length: only the aim step ran.
    pub zero_length_bone: bool,
    /// The target sat on the root joint: no aim direction, only the length
    /// step ran.
    pub target_at_root: bool,
    /// A position or the target was NaN or infinite (or the bones so long
    /// that their squared reach overflows f32): nothing was changed.
    pub non_finite_input: bool,
    /// Bending about the given `hinge_axis` cannot put the end the wanted
    /// distance from the root: it reaches only from the first distance to
    /// the second (the hinge tilted off the bones' plane, or along a bone).
    /// The chain stopped at the nearest of them.
    pub hinge_reach: Option<(f32, f32)>,
}

/// The notes' closed form for the canonical chain: both links along +X from
/// the root at the origin, hinge about +Z, up +Y (see the module's notes).
///
/// ```
/// # use bevy::math::Vec3;
/// # use bevy_ik_rig::solvers::TwoBoneAngles;
/// let angles = TwoBoneAngles::solve(3.0, 2.0, Vec3::new(-3.0, 7f32.sqrt(), 0.0)).unwrap();
/// assert!((angles.theta_2.to_degrees() - -75.5225).abs() < 1e-3);
/// assert!((angles.theta_1.to_degrees() - 28.9550).abs() < 1e-3);
/// assert!((angles.gamma.to_degrees() - 41.4096).abs() < 1e-3);
/// assert!((angles.beta.to_degrees() - 180.0).abs() < 1e-3);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct TwoBoneAngles {
    /// Root angle that puts `p3 - p1` on +X: `sin(theta_1) = -l2 sin(theta_2) / r`.
    pub theta_1: f32,
    /// Hinge angle, `phi - 180 deg`: negative, clockwise about +Z.
    pub theta_2: f32,
    /// Pitch about +Z: `asin(p_d.y / r)`.
    pub gamma: f32,
    /// Yaw about +Y: `atan2(-p_d.z, p_d.x)`.
    pub beta: f32,
}

impl TwoBoneAngles {
    /// Solves the canonical chain with links `l1`, `l2` for `target`.
    /// A target out of reach is aimed at with the chain at its nearest
    /// length. `None` when a link has no length (or the links are so long
    /// their squares overflow f32) or the target sits on the root (no
    /// direction to aim in) or is not finite.
    pub fn solve(l1: f32, l2: f32, target: Vec3) -> Option<Self> {
        let r = target.length();
        let links =
            l1 > LENGTH_EPSILON && l2 > LENGTH_EPSILON && ((l1 + l2) * (l1 + l2)).is_finite();
        if !(links && r > LENGTH_EPSILON && r.is_finite()) {
            return None;
        }
        let reach = r.clamp((l1 - l2).abs(), l1 + l2);
        let cos_phi = ((reach * reach - l1 * l1 - l2 * l2) / (-2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let theta_2 = cos_phi.acos() - PI;
        // atan2 form of sin(theta_1) = -l2 sin(theta_2) / r: right on both
        // branches (an obtuse root angle happens when l2 > l1).
        let theta_1 = (-l2 * theta_2.sin()).atan2(l1 + l2 * theta_2.cos());
        let gamma = (target.y / r).clamp(-1.0, 1.0).asin();
        // `0.0 - z`, not `-z`: for z = 0 it gives +0, so a target straight
        // behind the root yaws +180 deg as in the notes, not -180.
        let beta = (0.0 - target.z).atan2(target.x);
        Some(Self {
            theta_1,
            theta_2,
            gamma,
            beta,
        })
    }

    /// `R_1 = Ry(beta) * Rz(gamma) * Rz(theta_1)`.
    pub fn root_rotation(&self) -> Quat {
        Quat::from_rotation_y(self.beta)
            * Quat::from_rotation_z(self.gamma)
            * Quat::from_rotation_z(self.theta_1)
    }

    /// `R_2 = Rz(theta_2)`.
    pub fn hinge_rotation(&self) -> Quat {
        Quat::from_rotation_z(self.theta_2)
    }
}

/// The distance the chain should stretch to for a target at `distance`, with
/// the last `softness x reach` of the reach eased in (soft IK): the result
/// approaches `reach` smoothly instead of hitting it with a kink.
///
/// ```
/// # use bevy_ik_rig::solvers::soft_reach_distance;
/// assert_eq!(soft_reach_distance(0.5, 1.0, 0.1), 0.5);
/// assert!(soft_reach_distance(1.0, 1.0, 0.1) < 1.0);
/// assert!(soft_reach_distance(10.0, 1.0, 0.1) <= 1.0);
/// ```
pub fn soft_reach_distance(distance: f32, reach: f32, softness: f32) -> f32 {
    let soft = (softness.clamp(0.0, 1.0)) * reach;
    let hard = reach - soft;
    if soft <= LENGTH_EPSILON || distance <= hard {
        return distance.min(reach);
    }
    hard + soft * (1.0 - (-(distance - hard) / soft).exp())
}

/// Solves a two-bone chain (`joints = [root, middle, end]`) so the end
/// reaches `target`, rotating the root and the middle joint in place.
///
/// Unreachable targets: the chain straightens (or folds) and points at the
/// target. Degenerate input is reported and leaves the chain finite.
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{JointPose, TwoBoneSettings, solve_two_bone};
/// let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
/// let mut arm = [joint(0.0), joint(3.0), joint(5.0)];
/// let target = Vec3::new(-3.0, 7f32.sqrt(), 0.0);
/// let report = solve_two_bone(&mut arm, target, &TwoBoneSettings::default());
/// assert!(report.error < 1e-4);
/// assert!(arm[2].position.distance(target) < 1e-4);
/// ```
pub fn solve_two_bone(
    joints: &mut [JointPose; 3],
    target: Vec3,
    settings: &TwoBoneSettings,
) -> TwoBoneReport {
    let mut report = TwoBoneReport::default();
    let settings_finite = settings.hinge_axis.is_none_or(Vec3::is_finite)
        && settings.pole.is_none_or(Vec3::is_finite)
        && settings.aim_frame.is_finite();
    if !target.is_finite() || !settings_finite || !joints.iter().all(JointPose::is_finite) {
        report.non_finite_input = true;
        report.error = f32::INFINITY;
        return report;
    }
    let (mut report, far_in_unit) = match UnitScale::for_chain(joints) {
        Some(unit) => {
            // A small chain, solved at unit size (see `SMALL_BONE`).
            let settings = TwoBoneSettings {
                pole: settings.pole.map(|pole| unit.pole_to_unit(pole)),
                ..*settings
            };
            let mut report = unit.solve_in(joints, target, |joints, target| {
                solve_two_bone_at_scale(joints, target, &settings)
            });
            report.error = unit.length_from_unit(report.error);
            report.hinge_reach = report.hinge_reach.map(|(nearest, farthest)| {
                (
                    unit.length_from_unit(nearest),
                    unit.length_from_unit(farthest),
                )
            });
            (report, unit.far_in_unit(joints[0].position, target))
        }
        None => (solve_finite(joints, target, settings), false),
    };
    let [root, _, end] = joints.map(|joint| joint.position);
    if !report.non_finite_input
        && let Some(error) = far_target_error(root, end, target, far_in_unit)
    {
        report.error = error;
    }
    report
}

/// [`solve_two_bone_at_scale`], compiled for AVX2 where the CPU has it:
/// three-operand instructions for the same arithmetic, so the same bits
/// (no fused multiply-add: AVX2 does not enable it). With the `Vec3A`
/// arithmetic this takes a third fewer instructions per solve (callgrind:
/// 1,166 to 771 on random chains), but the solve waits mostly on its chain
/// of square roots and divisions, so the time falls by about a tenth.
#[inline]
fn solve_finite(
    joints: &mut [JointPose; 3],
    target: Vec3,
    settings: &TwoBoneSettings,
) -> TwoBoneReport {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, just checked.
        return unsafe { solve_two_bone_avx2(joints, target, settings) };
    }
    solve_two_bone_at_scale(joints, target, settings)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_two_bone_avx2(
    joints: &mut [JointPose; 3],
    target: Vec3,
    settings: &TwoBoneSettings,
) -> TwoBoneReport {
    solve_two_bone_at_scale(joints, target, settings)
}

/// [`solve_two_bone`] for finite input, at the chain's own scale.
#[inline(always)]
fn solve_two_bone_at_scale(
    joints: &mut [JointPose; 3],
    target: Vec3,
    settings: &TwoBoneSettings,
) -> TwoBoneReport {
    let mut report = TwoBoneReport::default();
    let [root, middle, end] = joints.map(|joint| wide(joint.position));
    let upper = middle - root;
    let lower = end - middle;
    let (l1, l2) = (upper.length(), lower.length());
    let reach = l1 + l2;
    if !(reach * reach).is_finite() {
        // Finite positions, but bones so long their squares overflow.
        report.non_finite_input = true;
        report.error = f32::INFINITY;
        return report;
    }
    let target = wide(tame_far_target(root.into(), target, reach));
    let to_target = target - root;
    let distance = to_target.length();

    // The whole solve is two rotations, worked out on the bone vectors and
    // applied once at the end: `bend` turns the lower bone about the middle
    // joint, `root_turn` (aim, then pole twist) turns the whole chain.
    let (bend, lower, hinge_reach) = if l1 > LENGTH_EPSILON && l2 > LENGTH_EPSILON {
        let shortest = (l1 - l2).abs();
        let wanted = if settings.soft_reach > 0.0 {
            soft_reach_distance(distance, reach, settings.soft_reach)
        } else {
            distance
        };
        report.out_of_reach = distance > reach || distance < shortest;
        bend_to_length(
            upper,
            lower,
            (l1, l2),
            wanted.clamp(shortest, reach),
            to_target,
            settings.hinge_axis.map(wide),
            settings.pole.map(|pole| tame_far_offset(wide(pole) - root)),
        )
    } else {
        report.zero_length_bone = true;
        (Quat::IDENTITY, lower, None)
    };
    report.hinge_reach = hinge_reach;

    // Directions judged relative to the chain's size (a millimetre chain's
    // target a micrometre away is not "at the root").
    let shortest_direction = if reach > 0.0 && reach.is_finite() {
        LENGTH_EPSILON * reach
    } else {
        LENGTH_EPSILON
    };
    let direction_of = |v: Vec3A, length: f32| {
        (length > shortest_direction && length.is_finite()).then(|| v / length)
    };
    let end_offset = upper + lower;
    let root_turn = match direction_of(to_target, distance) {
        Some(aim) => {
            let aim_turn = match direction_of(end_offset, end_offset.length()) {
                Some(current) => match settings.aim {
                    AimMethod::ShortestArc => shortest_arc_a(current, aim),
                    AimMethod::EulerYawPitch => {
                        euler_aim(current.into(), to_target.into(), settings.aim_frame)
                    }
                },
                None => Quat::IDENTITY,
            };
            match settings.pole {
                Some(pole) if settings.aim == AimMethod::ShortestArc => {
                    let pole_offset = tame_far_offset(wide(pole) - root);
                    twist_toward_pole(aim, aim_turn * upper, pole_offset) * aim_turn
                }
                _ => aim_turn,
            }
        }
        None => {
            report.target_at_root = true;
            Quat::IDENTITY
        }
    };

    // Forward kinematics of the two rotations, as `rotate_joint` would do
    // them one after the other.
    let [root_joint, middle_joint, end_joint] = joints;
    let below_middle = root_turn * bend;
    root_joint.rotation = (root_turn * root_joint.rotation).normalize();
    let middle = root + root_turn * upper;
    middle_joint.position = middle.into();
    middle_joint.rotation = (below_middle * middle_joint.rotation).normalize();
    middle_joint.parent_rotation = (root_turn * middle_joint.parent_rotation).normalize();
    let end = middle + root_turn * lower;
    end_joint.position = end.into();
    end_joint.rotation = (below_middle * end_joint.rotation).normalize();
    end_joint.parent_rotation = (below_middle * end_joint.parent_rotation).normalize();

    report.error = end.distance(target);
    report
}

/// Length step: the turn of the lower bone about the hinge (and the bone
/// so turned) that puts the end `wanted` away from the root, and, where a
/// given hinge cannot make that length, the nearest and farthest it can.
/// The bones are offsets (`upper` from the root, `lower` from the middle
/// joint).
///
/// For a hinge `h` through the middle joint the end moves on a circle; with
/// `u` the upper bone and `v` the lower one split along and across `h`,
/// `|u + R(theta) v|^2 = wanted^2` reads `B cos(theta) + C sin(theta) = k`, a
/// closed form with two mirrored answers. When `h` is perpendicular to both
/// bones this is exactly the law of cosines of the notes.
#[inline(always)]
fn bend_to_length(
    upper: Vec3A,
    lower: Vec3A,
    (l1, l2): (f32, f32),
    wanted: f32,
    to_target: Vec3A,
    hinge_axis: Option<Vec3A>,
    pole_offset: Option<Vec3A>,
) -> (Quat, Vec3A, Option<(f32, f32)>) {
    let bend_normal = upper.cross(lower);
    let bend_area = bend_normal.length();
    let straight = bend_area <= 1e-4 * l1 * l2;

    // Cross products of bones are areas: normalise them by the bones'
    // lengths first, so a millimetre-sized chain is judged like a big one.
    let unit_upper = upper / l1;
    let across = |other: Vec3A| direction_a(unit_upper.cross(other / other.length()));
    let given_hinge = hinge_axis.and_then(direction_a);
    // Bending in the plane the bones already span: the hinge is across both.
    let across_both = given_hinge.is_none() && !straight;
    // A straight chain with no hinge given bends across the upper bone
    // toward the pole, or else toward the target.
    let pole_hinge = if given_hinge.is_none() && straight {
        pole_offset.and_then(across)
    } else {
        None
    };
    let hinge = if across_both {
        bend_normal / bend_area
    } else {
        given_hinge
            .or(pole_hinge)
            .or_else(|| across(to_target))
            .unwrap_or_else(|| unit_upper.any_orthonormal_vector())
    };

    let lower_along = hinge * hinge.dot(lower);
    let lower_across = lower - lower_along;
    let hinge_cross_lower = hinge.cross(lower_across);
    let b = upper.dot(lower_across);
    let c = upper.dot(hinge_cross_lower);
    // `cos(theta - phase) = k / amplitude`; near full extension or a full
    // fold `acos` of that ratio loses half the digits, so the half-angle
    // comes from the distances to the nearest and farthest reachable
    // lengths instead (no cancellation): with `u` and `v` split along and
    // across the hinge, the end reaches from `w_min` to `w_max`, and
    // `tan^2(spread / 2) = (amplitude - k) / (amplitude + k)
    //                    = (w_max^2 - wanted^2) / (wanted^2 - w_min^2)`.
    let (amplitude, w_min, w_max) = if given_hinge.is_none() {
        // Both bones lie across the hinge: the notes' law of cosines, with
        // `(u . v)^2 + |u x v|^2 = l1^2 l2^2`. A straight chain's hinge is
        // across its upper bone, and its lower bone is within 1e-4 rad of
        // the upper's line, so across the hinge to rounding as well.
        (l1 * l2, (l1 - l2).abs(), l1 + l2)
    } else {
        let axial = (hinge.dot(upper) + hinge.dot(lower)).powi(2);
        let upper_across = (upper - hinge * hinge.dot(upper)).length();
        let lower_across_length = lower_across.length();
        (
            (b * b + c * c).sqrt(),
            (axial + (upper_across - lower_across_length).powi(2)).sqrt(),
            (axial + (upper_across + lower_across_length).powi(2)).sqrt(),
        )
    };
    let hinge_reach =
        (given_hinge.is_some() && (wanted < w_min || wanted > w_max)).then_some((w_min, w_max));
    if amplitude <= LENGTH_EPSILON * LENGTH_EPSILON {
        // The hinge is parallel to a bone: turning it cannot change the length.
        let length = (upper + lower).length();
        return (Quat::IDENTITY, lower, given_hinge.map(|_| (length, length)));
    }
    let wanted = wanted.clamp(w_min, w_max);
    let farther = ((w_max - wanted) * (w_max + wanted)).max(0.0);
    let nearer = ((wanted - w_min) * (wanted + w_min)).max(0.0);
    // The two answers `phase -+ spread`, as cosines and sines (no
    // trigonometry): `phase` from `(b, c)`, `spread` from its half-angle.
    let (cos_phase, sin_phase) = (b / amplitude, c / amplitude);
    let total = nearer + farther;
    let (cos_spread, sin_spread) = if total > 0.0 {
        (
            (nearer - farther) / total,
            2.0 * (nearer * farther).sqrt() / total,
        )
    } else {
        (1.0, 0.0)
    };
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
    // The lower bone turned by a candidate (Rodrigues).
    let turned =
        |(cos, sin): (f32, f32)| lower_along + lower_across * cos + hinge_cross_lower * sin;
    let bend_of = |candidate| upper.cross(turned(candidate)).dot(hinge);
    // The candidate that moves least: the larger cosine.
    let smallest =
        |[first, second]: [(f32, f32); 2]| if first.0 >= second.0 { first } else { second };
    let chosen = if !straight {
        // Keep the bend the chain already has (no knee flip), or else move least.
        let current_sign = bend_normal.dot(hinge).signum();
        let keeps = |candidate| bend_of(candidate).signum() == current_sign;
        match [keeps(candidates[0]), keeps(candidates[1])] {
            [true, false] => candidates[0],
            [false, true] => candidates[1],
            _ => smallest(candidates),
        }
    } else if pole_hinge.is_some() {
        // Straight, bending in the plane of the upper bone and the pole: the
        // knee points toward the pole (the score below) for the candidate
        // whose bend and whose end's reach along the upper bone have
        // opposite signs. The two candidates' scores differ by that product
        // times the pole's offset across the upper bone (its part along the
        // bone adds the same to both), so this picks what the score picks,
        // without the score's two normalisations.
        let key = |candidate| bend_of(candidate) * upper.dot(upper + turned(candidate));
        if key(candidates[0]) <= key(candidates[1]) {
            candidates[0]
        } else {
            candidates[1]
        }
    } else if let Some(pole_offset) = pole_offset {
        // Straight, the hinge given (or the pole on the upper bone's line):
        // bend so the knee already points toward the pole.
        let score = |candidate| {
            let Some(line) = direction_a(upper + turned(candidate)) else {
                return f32::NEG_INFINITY;
            };
            let knee = upper - line * line.dot(upper);
            let pole_across = pole_offset - line * line.dot(pole_offset);
            knee.dot(pole_across)
        };
        if score(candidates[0]) >= score(candidates[1]) {
            candidates[0]
        } else {
            candidates[1]
        }
    } else if bend_of(candidates[0]) <= bend_of(candidates[1]) {
        // Straight, no pole: bend clockwise about the hinge, the notes'
        // `theta_2 = phi - 180 deg < 0`.
        candidates[0]
    } else {
        candidates[1]
    };
    // The turned bone by Rodrigues, not by the quaternion: the aim that
    // follows need not wait for the quaternion's normalisation.
    (
        rotation_from_cos_sin_a(hinge, chosen.0, chosen.1, 1.0),
        turned(chosen),
        hinge_reach,
    )
}

/// The notes' Euler aim in `frame` (+X forward, +Y up):
/// `Ry(beta) * Rz(gamma) * Rz(theta_1)`, where the last factor is the
/// shortest arc that puts the current root-to-end direction on +X (a turn
/// about +Z for a chain bending in the XY plane, as in the notes).
fn euler_aim(current: Vec3, to_target: Vec3, frame: Quat) -> Quat {
    let to_frame = frame.inverse();
    let current = (to_frame * current).normalize();
    let target = to_frame * to_target;
    let distance = target.length();
    let gamma = (target.y / distance).clamp(-1.0, 1.0).asin();
    let beta = (0.0 - target.z).atan2(target.x);
    let local =
        Quat::from_rotation_y(beta) * Quat::from_rotation_z(gamma) * shortest_arc(current, Vec3::X);
    (frame * local * to_frame).normalize()
}

/// The twist of the whole chain about the root-to-target `axis` that puts
/// the middle joint (at `knee_offset` from the root) in the half-plane of
/// the pole; the end stays where it is.
#[inline(always)]
fn twist_toward_pole(axis: Vec3A, knee_offset: Vec3A, pole_offset: Vec3A) -> Quat {
    let knee_across = knee_offset - axis * axis.dot(knee_offset);
    let pole_across = pole_offset - axis * axis.dot(pole_offset);
    // A knee on the axis (straight chain) or a pole on it gives no plane.
    if knee_across.length_squared() <= 1e-10 * knee_offset.length_squared()
        || pole_across.length_squared() <= 1e-10 * pole_offset.length_squared()
    {
        return Quat::IDENTITY;
    }
    // The turn's cosine and sine, both scaled by |knee_across| |pole_across|.
    let cos = knee_across.dot(pole_across);
    let sin = axis.dot(knee_across.cross(pole_across));
    let scale_squared = cos * cos + sin * sin;
    if !scale_squared.is_finite() {
        // A far pole: the same turn from the cosine and sine scaled down.
        let largest = cos.abs().max(sin.abs());
        let (cos, sin) = (cos / largest, sin / largest);
        return rotation_from_cos_sin_a(axis, cos, sin, (cos * cos + sin * sin).sqrt());
    }
    rotation_from_cos_sin_a(axis, cos, sin, scale_squared.sqrt())
}

/// How far along `up` (zero or negative) the root of a two-bone chain
/// (`[hip, knee, ankle]`) must move so the chain reaches `target`: never
/// more stretched than 99.9 % of its reach, nor than it already is (so a
/// straight leg that already reaches needs nothing). `0` when no move along
/// `up` can help (the target is too far sideways).
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{JointPose, root_drop_to_reach};
/// let joint = |y: f32| JointPose::new(Vec3::new(0.0, y, 0.0), Quat::IDENTITY, Quat::IDENTITY);
/// let leg = [joint(1.0), joint(0.5), joint(0.0)];
/// let drop = root_drop_to_reach(&leg, Vec3::new(0.0, -0.2, 0.0), Vec3::Y);
/// assert!((drop + 0.2).abs() < 1e-6);
/// ```
pub fn root_drop_to_reach(leg: &[JointPose; 3], target: Vec3, up: Vec3) -> f32 {
    let [hip, knee, ankle] = leg.map(|joint| joint.position);
    root_drop_within(leg, hip.distance(knee) + knee.distance(ankle), target, up)
}

/// [`root_drop_to_reach`] for a leg that reaches `reach` (a leg of three
/// segments reaches through its hock).
pub(crate) fn root_drop_within(leg: &[JointPose; 3], reach: f32, target: Vec3, up: Vec3) -> f32 {
    let [hip, _, ankle] = leg.map(|joint| joint.position);
    let allowed = (0.999 * reach).max(hip.distance(ankle));
    let to_target = target - hip;
    let along = to_target.dot(up);
    let across_squared = (to_target.length_squared() - along * along).max(0.0);
    if across_squared >= allowed * allowed {
        // Out of reach sideways: lowering the pelvis cannot help.
        return 0.0;
    }
    (along + (allowed * allowed - across_squared).sqrt()).min(0.0)
}
