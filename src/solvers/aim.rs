//! Aim (look-at): turn a chain's end bone so that a ray it carries (an eye,
//! a muzzle: an axis of the bone from a point on or off it) passes through
//! a target, the turn shared out over the chain's joints, clamped and
//! speed-limited relative to the animated pose. Exact, not iterative.
//!
//! The turn is measured in the end bone's animated frame: its `forward`
//! axis, its `up` axis and the right-hand axis across them, as the
//! animation posed it this frame. A target straight ahead needs no turn;
//! one to the side is a yaw about the animated up axis, then a pitch. The
//! joints turn "turret" fashion (a yaw about the end's up axis, then a
//! pitch), which stays level and continuous as a target passes behind the
//! bone (where a shortest arc would swing over the top). The end joint
//! then takes the rest of the turn and the ray's offset in one step, a
//! look (`look.rs`): the rotation from the bone's frame (the point of its
//! ray at the target's distance from the joint, as ozz-animation's
//! `IKAimJob` takes it, and its up axis) onto the world's (the direction
//! to the target, and the world's up or the animated up), with no
//! trigonometry. A one-joint aim that no clamp, speed limit or hold moves
//! is that look alone, which [`super::solve_aim_many`] works eight at a
//! time.

use bevy::math::{Quat, Vec3};
use bevy::prelude::ReflectDefault;
use bevy::reflect::Reflect;
use core::f32::consts::{FRAC_PI_2, PI};

use super::look::{
    JointAimConstants, JointAimInput, LookInput, PosedAim, Q4, aim_joint, frame_onto_frame,
    joint_aim_input, least_across_squared, look, move_aim, step_chord_squared,
};
use super::pose::{JointPose, rotate_joint};
use super::quarter_turn::{half_turn_sin_cos, quarter_atan2, quarter_sin_cos};
use super::{
    LENGTH_EPSILON, direction, renormalize, shortest_arc, shortest_arc_between, tame_far_target,
    turn_about, wide,
};

/// Which axis of a chain's end bone aims, and from where.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Default)]
pub struct AimAxis {
    /// The axis that points at the target, in the end bone's local frame
    /// (any length but zero).
    pub forward: Vec3,
    /// The bone's up axis, local: what the yaw turns about, and (with
    /// [`AimSettings::up`]) what stays toward the world's up. Must not be
    /// parallel to `forward`.
    pub up: Vec3,
    /// Where the ray starts (an eye, a muzzle), in the end bone's axes and
    /// world units; `Vec3::ZERO` aims from the joint itself.
    pub offset: Vec3,
}

impl Default for AimAxis {
    fn default() -> Self {
        Self {
            forward: Vec3::Z,
            up: Vec3::Y,
            offset: Vec3::ZERO,
        }
    }
}

impl AimAxis {
    /// The forward axis and the up axis made perpendicular to it, both
    /// unit, and the right axis across them; `None` when either is zero,
    /// not finite, or they are parallel.
    pub fn frame(&self) -> Option<(Vec3, Vec3, Vec3)> {
        let forward = unit_direction(self.forward)?;
        let across = self.up - forward * forward.dot(self.up);
        if across.length_squared() <= 1e-6 * self.up.length_squared() {
            return None;
        }
        let up = unit_direction(across)?;
        Some((forward, up, up.cross(forward)))
    }

    /// The forward axis of [`frame`](Self::frame), unit (the same bits),
    /// without the up axis's work: `None` when it is zero or not finite.
    pub(crate) fn unit_forward(&self) -> Option<Vec3> {
        unit_direction(self.forward)
    }
}

/// [`direction`], without its square root and division where `v` is unit
/// already (an axis such as `Vec3::Z`): the same bits, as dividing by a
/// length of exactly 1 changes nothing.
#[inline]
fn unit_direction(v: Vec3) -> Option<Vec3> {
    if v.length_squared() == 1.0 {
        Some(v)
    } else {
        direction(v)
    }
}

/// How far an aim may turn from the animated direction (radians). A
/// target beyond is aimed at as near as the clamp allows: on its boundary.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Default)]
pub struct AimClamp {
    /// Largest angle between the animated aim direction and the aimed one;
    /// `PI` for none.
    pub cone: f32,
    /// Largest turn about the animated up axis, either way; `PI` for none.
    pub yaw: f32,
    /// Largest turn up or down; `FRAC_PI_2` for none.
    pub pitch: f32,
}

impl Default for AimClamp {
    fn default() -> Self {
        Self::NONE
    }
}

impl AimClamp {
    /// No clamp.
    pub const NONE: Self = Self {
        cone: PI,
        yaw: PI,
        pitch: FRAC_PI_2,
    };

    /// A cone of half-angle `cone` radians, no yaw/pitch box.
    pub fn cone(cone: f32) -> Self {
        Self { cone, ..Self::NONE }
    }

    /// The cone's half-angle, `None` for no cone (`PI` or more); a
    /// negative or NaN one counts as 0, as the box's limits do.
    pub(crate) fn cone_limit(&self) -> Option<f32> {
        (self.cone.is_nan() || self.cone < PI).then(|| self.cone.max(0.0))
    }

    /// Why the clamp cannot be used, if it cannot.
    pub fn invalid(&self) -> Option<&'static str> {
        [self.cone, self.yaw, self.pitch]
            .iter()
            .any(|angle| !(angle.is_finite() && *angle >= 0.0))
            .then_some("`clamp` angles must be finite and >= 0 (radians)")
    }
}

/// Options of [`solve_aim`] besides the aim axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AimSettings {
    /// How far the aim may turn from the animated direction.
    pub clamp: AimClamp,
    /// A world direction the end bone's up axis is kept toward (rolled
    /// about the aim), or `None` to keep the animation's roll. The roll
    /// fades out as the aim nears this direction, where it has none.
    pub up: Option<Vec3>,
    /// The most the aimed direction may move this frame from `previous`
    /// (radians; the angular speed times the frame's time), or infinite.
    pub max_step: f32,
}

impl Default for AimSettings {
    fn default() -> Self {
        Self {
            clamp: AimClamp::NONE,
            up: None,
            max_step: f32::INFINITY,
        }
    }
}

/// What [`solve_aim`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AimReport {
    /// The direction aimed in, in the end bone's animated frame: pass it
    /// as `previous` next frame (speed limit, hysteresis). `None` when
    /// nothing was aimed (the pose is unchanged).
    pub direction: Option<Vec3>,
    /// The clamp or the speed limit moved the aim off the target.
    pub clamped: bool,
    /// The target is behind the bone, within [`HOLD_BAND`] of straight
    /// behind, on the other side from the last direction: the aim was kept
    /// on the last direction's side (so it does not swap sides frame after
    /// frame).
    pub held: bool,
    /// Distance from the target to the solved ray (world units): 0 when
    /// aimed exactly.
    pub miss: f32,
    /// The target is on the ray's origin: no direction to aim in.
    pub target_at_eye: bool,
    /// The target is nearer the end joint than its ray passes (a large
    /// offset): the ray is pointed along the direction instead.
    pub unreachable: bool,
    /// A joint's pose or the target was not finite: nothing was changed.
    pub non_finite_input: bool,
}

impl AimReport {
    /// The report of a one-joint aim finished by a look: its direction and
    /// miss, and whether the clamp or the speed limit moved it (`clamped`;
    /// a look is never held: the general path takes those).
    #[inline]
    pub(crate) fn looked(direction: Vec3, miss: f32, clamped: bool) -> Self {
        Self {
            direction: Some(direction),
            miss,
            clamped,
            ..Self::default()
        }
    }
}

/// Within this angle of straight behind the animated aim direction, a
/// target keeps the last aimed direction instead of picking a side.
pub const HOLD_BAND: f32 = 20.0 * PI / 180.0;

/// The default share of the turn of joint `index` of a chain of `count`
/// aiming joints (root first): rising toward the end (spine 1, chest 2,
/// neck 3, head 4), as a body turns toward what it looks at.
pub fn default_aim_share(index: usize, _count: usize) -> f32 {
    (index + 1) as f32
}

/// Turns the chain `joints` (root first, the aiming bone last, world
/// poses) so that the end bone's ray ([`AimAxis`]) passes through `target`
/// (within 1e-4 x distance), each joint taking its share of the turn
/// (`shares`, per joint; empty for [`default_aim_share`]; the end joint
/// always completes it). The aim direction this gives, measured in the
/// end bone's animated frame, is then clamped and speed-limited
/// ([`AimSettings`]); where that moves it, the chain is turned instead so
/// that the end's forward axis lies along the clamped direction exactly
/// (on the cone's boundary, say). `previous` is last frame's
/// [`AimReport::direction`].
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{AimAxis, AimSettings, JointPose, solve_aim};
/// // A head at 1.6 m looking along +Z; a target to its left.
/// let mut head = [JointPose::new(Vec3::Y * 1.6, Quat::IDENTITY, Quat::IDENTITY)];
/// let target = Vec3::new(2.0, 1.6, 0.0);
/// let report = solve_aim(&mut head, &AimAxis::default(), target, &[], &AimSettings::default(), None);
/// assert!(report.miss < 1e-5);
/// assert!((head[0].rotation * Vec3::Z).abs_diff_eq(Vec3::X, 1e-5));
/// ```
pub fn solve_aim(
    joints: &mut [JointPose],
    axis: &AimAxis,
    target: Vec3,
    shares: &[f32],
    settings: &AimSettings,
    previous: Option<Vec3>,
) -> AimReport {
    // One joint with nothing to move its aim off the target: one look.
    // One joint that the hold, the clamp's cone or the speed limit moves:
    // the moved direction, then one frame onto another.
    let mut try_end_look = true;
    if let [joint] = joints
        && let Some(constants) = joint_aim_constants(axis, settings)
        && let (input, true) = joint_aim_input(&posed_aim(joint, target, previous), &constants)
    {
        let aim = aim_joint(&input);
        if aim.done {
            joint.rotation = aim.rotation.into();
            return AimReport::looked(aim.direction.into(), aim.miss, false);
        }
        if aim.regular {
            let moved = move_one_aim(&input, &aim);
            if moved.done {
                joint.rotation = moved.rotation.into();
                return AimReport::looked(moved.direction.into(), moved.miss, true);
            }
        } else {
            // Not defined: the chain's turn would try the same look first.
            try_end_look = false;
        }
    }
    solve_aim_general(
        joints,
        axis,
        target,
        shares,
        settings,
        previous,
        try_end_look,
    )
}

/// [`solve_aim`] by turning the chain joint by joint (any number of
/// joints, any clamp). `try_end_look`: whether the end joint tries a
/// [`look`] first; `false` where the caller's one-joint look found it not
/// defined (a single joint's look takes the same input here).
pub(crate) fn solve_aim_general(
    joints: &mut [JointPose],
    axis: &AimAxis,
    target: Vec3,
    shares: &[f32],
    settings: &AimSettings,
    previous: Option<Vec3>,
    try_end_look: bool,
) -> AimReport {
    let mut report = AimReport::default();
    let Some(frame) = axis.frame() else {
        return report;
    };
    let (forward, up, _) = frame;
    if !target.is_finite() || !joints.iter().all(JointPose::is_finite) || !axis.offset.is_finite() {
        report.non_finite_input = true;
        return report;
    }
    let Some(end) = joints.last().copied() else {
        return report;
    };
    // The animated frame the turn is measured in.
    let animated = end.rotation;
    // A finite target whose squared distance overflows: the same direction
    // from far enough that the joints' moves change it by nothing
    // measurable (1e15 m: 1e-15 rad per metre moved). The miss is measured
    // to the target itself.
    let asked = target;
    let target = tame_far_target(end.position + end.rotation * axis.offset, target, FAR_AIM);
    if target_at_eye(&end, axis, target) {
        report.target_at_eye = true;
        return report;
    }
    let previous = previous.and_then(direction);
    // Behind the bone, a clamped aim or a chain's share of the turn must
    // pick a side; held, it does not swap sides frame after frame. (A
    // single free joint turns through behind smoothly.)
    let narrow = PI - HOLD_BAND;
    let picks_a_side = joints.len() > 1
        || settings
            .clamp
            .cone_limit()
            .is_some_and(|cone| cone < narrow)
        || settings.clamp.yaw < narrow;
    // The pose before the aim, for a second turn when the clamp, the speed
    // limit or the hold moves the aim: kept only when one of them can.
    let may_move = settings.clamp != AimClamp::NONE
        || settings.max_step < PI
        || (previous.is_some() && picks_a_side);
    let mut saved_short = None;
    let mut saved_long = Vec::new();
    let saved: &[JointPose] = if !may_move {
        &[]
    } else if joints.len() <= SAVED_JOINTS {
        let short = saved_short
            .insert([JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY); SAVED_JOINTS]);
        short[..joints.len()].copy_from_slice(joints);
        &short[..joints.len()]
    } else {
        saved_long.extend_from_slice(joints);
        &saved_long
    };

    // The exact aim first; then its direction, clamped and limited.
    let world_up = settings.up.and_then(unit_direction);
    let chain = AimChain {
        axis,
        shares,
        forward,
        up,
        world_up,
        try_end_look,
    };
    let turned = chain.turn(joints, Goal::Point(target));
    report.unreachable = turned.unreachable;
    let end_index = joints.len() - 1;
    // The roll toward the world's up comes before the direction is
    // measured: about the joint's line to the target, it keeps the target
    // on the ray but moves the forward axis when the eye is off it, and
    // the clamp must judge where the axis ends up.
    if !turned.rolled
        && let Some(world_up) = world_up
    {
        let pivot = joints[end_index].position;
        if let Some(line) = direction(target - pivot) {
            roll_toward(joints, line, up, world_up);
        }
    }
    let solved = joints[end_index].rotation * forward;
    let mut aim = (animated.inverse() * solved).normalize();
    if let Some(previous) = previous
        && picks_a_side
        && aim.dot(forward) < -HOLD_BAND.cos()
    {
        let held = on_the_side_of(aim, previous, forward);
        report.held = held != aim;
        aim = held;
    }
    let clamped = clamp_direction(aim, frame, &settings.clamp);
    let limited = limit_step(clamped, previous.unwrap_or(forward), settings.max_step, up);
    // A clamp wider than a quarter turn does not hold the great circle a
    // step takes (from one edge to the other through behind): the step
    // goes round the clamp's axis instead. (A narrower cone or yaw box
    // holds the step.) A step that still leaves the clamp, or jumps back
    // into it (a pitch limit's band, which no great circle keeps to; a wide
    // cone with a yaw box), is taken in the box's yaw and pitch.
    let limited = if limited != clamped {
        let from = previous.unwrap_or(forward);
        let clamp = &settings.clamp;
        let stepped = step_round_wide_clamp(clamped, from, frame, clamp, settings.max_step)
            .unwrap_or(limited);
        let has_box = clamp.yaw < PI || clamp.pitch < FRAC_PI_2;
        // (Out of the clamp, or clamped into it by a jump: a wide cone's
        // step round its axis, then into the box.)
        let left = || {
            let back = clamp_direction(stepped, frame, clamp);
            (back - stepped).length_squared() > OUTSIDE_SQUARED
                || (stepped - from).length_squared()
                    > step_chord_squared(settings.max_step) * STEP_SLACK
        };
        if has_box && left() {
            step_in_yaw_and_pitch(clamped, from, frame, clamp, settings.max_step)
        } else {
            stepped
        }
    } else {
        limited
    };
    // From a last aim outside the cone (the cone narrowed since), the
    // clamp holds: the step is taken back onto it (as a box's is).
    let limited = match settings.clamp.cone_limit() {
        Some(cone) if previous.unwrap_or(forward).dot(forward) < half_turn_sin_cos(cone).1 => {
            clamp_direction(limited, frame, &settings.clamp)
        }
        _ => limited,
    };
    if may_move && (report.held || limited != aim || clamped != aim) {
        report.clamped = true;
        // (`unreachable` stays: the target is as near as it was.)
        joints.copy_from_slice(saved);
        let toward = animated * limited;
        let turned = chain.turn(joints, Goal::Direction(toward));
        // About the aimed direction itself: the forward axis stays on it.
        if !turned.rolled
            && let Some(world_up) = world_up
        {
            roll_toward(joints, toward, up, world_up);
        }
    }
    report.direction = Some(limited);
    let end = joints[end_index];
    report.miss = distance_to_ray(
        asked,
        end.position + end.rotation * axis.offset,
        end.rotation * forward,
    );
    report
}

/// [`move_aim`] for one joint, out of line: the free look, the common
/// case, stays as short as it was.
#[inline(never)]
fn move_one_aim(
    input: &JointAimInput<f32>,
    aim: &super::look::JointAim<f32>,
) -> super::look::MovedAim<f32> {
    move_aim(input, aim)
}

/// Half the distance [`solve_aim_general`] moves a far target in to.
const FAR_AIM: f32 = 5e14;

/// The target is on the ray's origin (the joint's eye as animated): there
/// is no direction to aim in.
fn target_at_eye(end: &JointPose, axis: &AimAxis, target: Vec3) -> bool {
    let length_squared = (target - (end.position + end.rotation * axis.offset)).length_squared();
    !(length_squared > LENGTH_EPSILON * LENGTH_EPSILON && length_squared.is_finite())
}

/// What a run of one-joint aims works out once and reuses while it stays
/// the same from one joint to the next (all of a crowd's heads share
/// their axis, clamp and speed): the same bits as working it out each time.
#[derive(Default)]
pub(crate) struct AimConstants {
    last: Option<(AimAxis, AimSettings, Option<JointAimConstants<f32>>)>,
}

impl AimConstants {
    /// [`joint_aim_constants`] for `axis` and `settings`, and whether they
    /// differ from the last call's.
    #[inline]
    pub(crate) fn get(
        &mut self,
        axis: &AimAxis,
        settings: &AimSettings,
    ) -> (Option<JointAimConstants<f32>>, bool) {
        match &self.last {
            Some((last_axis, last_settings, constants))
                if last_axis == axis && last_settings == settings =>
            {
                (*constants, false)
            }
            _ => {
                let constants = joint_aim_constants(axis, settings);
                self.last = Some((*axis, *settings, constants));
                (constants, true)
            }
        }
    }
}

/// A one-joint aim's axis and settings as [`aim_joint`] takes them, or
/// `None` where it takes [`solve_aim`]'s general path: a bad axis or
/// offset, a yaw/pitch box.
pub(crate) fn joint_aim_constants(
    axis: &AimAxis,
    settings: &AimSettings,
) -> Option<JointAimConstants<f32>> {
    let clamp = &settings.clamp;
    if clamp.yaw < PI || clamp.pitch < FRAC_PI_2 || !axis.offset.is_finite() {
        return None;
    }
    let (forward, up, _) = axis.frame()?;
    let world_up = settings.up.and_then(unit_direction);
    // (A cone this wide never makes the aim pick a side behind.)
    let cone = clamp.cone_limit();
    let picks_a_side = cone.is_some_and(|cone| cone < PI - HOLD_BAND);
    let (least_cos, cone_sin) = match cone {
        None => (-2.0, 0.0),
        Some(cone) => {
            let (sin, cos) = half_turn_sin_cos(cone);
            (cos, sin)
        }
    };
    // The cosine and sine of the most a step may turn (see
    // [`limit_step`]), -2 and 0 for no limit.
    let (least_step_cos, step_sin) = if settings.max_step.is_nan() || settings.max_step >= PI {
        (-2.0, 0.0)
    } else {
        let (sin, cos) = half_turn_sin_cos(settings.max_step.max(0.0));
        (cos, sin)
    };
    Some(JointAimConstants {
        forward: wide(forward),
        up: wide(up),
        offset: wide(axis.offset),
        world_up: wide(world_up.unwrap_or(Vec3::ZERO)),
        keeps_world_up: world_up.is_some(),
        least_across_squared: least_across_squared(world_up.is_some()),
        least_cos,
        cone_sin,
        least_step_cos,
        step_sin,
        step_chord_squared: step_chord_squared(settings.max_step),
        hold_below_with_previous: if picks_a_side { -HOLD_BAND.cos() } else { -2.0 },
    })
}

/// One joint's pose, target and last direction as [`joint_aim_input`]
/// takes them.
#[inline(always)]
pub(crate) fn posed_aim(joint: &JointPose, target: Vec3, previous: Option<Vec3>) -> PosedAim<f32> {
    PosedAim {
        pivot: wide(joint.position),
        animated: joint.rotation.into(),
        target: wide(target),
        previous: wide(previous.unwrap_or(Vec3::NAN)),
        parent_finite: joint.parent_rotation.is_finite(),
    }
}

/// Chains up to this long are kept on the stack while they are aimed
/// (longer ones in a `Vec`).
const SAVED_JOINTS: usize = 6;

/// What a chain's turn aims at.
#[derive(Clone, Copy)]
enum Goal {
    /// The ray passes through this point.
    Point(Vec3),
    /// The forward axis lies along this direction (unit).
    Direction(Vec3),
}

/// An aim chain's axis (and its unit forward and up axes) and shares, for
/// [`AimChain::turn`].
struct AimChain<'a> {
    axis: &'a AimAxis,
    shares: &'a [f32],
    forward: Vec3,
    up: Vec3,
    /// [`AimSettings::up`], unit.
    world_up: Option<Vec3>,
    /// The end joint tries a [`look`] first.
    try_end_look: bool,
}

/// What [`AimChain::turn`] did.
struct Turned {
    /// The point is too near the end joint for the ray to pass through it.
    unreachable: bool,
    /// The end joint's roll is already toward the world's up.
    rolled: bool,
}

impl AimChain<'_> {
    /// Joint `index`'s share of the turn, of a chain of `count`.
    fn share(&self, index: usize, count: usize) -> f32 {
        let share = self
            .shares
            .get(index)
            .copied()
            .unwrap_or_else(|| default_aim_share(index, count));
        if share.is_finite() {
            share.max(0.0)
        } else {
            0.0
        }
    }

    /// The end joint's rotation that puts `point` on its ray, its up axis
    /// toward the world's up (or as animated), by one [`look`], where that
    /// is well defined.
    fn look(&self, end: &JointPose, point: Vec3) -> Option<Quat> {
        let input = LookInput::<f32> {
            pivot: wide(end.position),
            target: wide(point),
            forward: wide(self.forward),
            up: wide(self.up),
            offset: wide(self.axis.offset),
            // (As `joint_aim_input` has it, so that a single joint's look
            // here is the one `solve_aim` tried.)
            roll_up: match self.world_up {
                Some(world_up) => wide(world_up),
                None => Q4::from(end.rotation).rotate(wide(self.up)),
            },
            least_across_squared: least_across_squared(self.world_up.is_some()),
        };
        let (rotation, regular) = look(&input);
        regular.then(|| rotation.into())
    }

    /// The end joint's rotation that lays its forward axis along `toward`
    /// (unit) with its up axis toward the world's up (or its own, turned
    /// no more than the direction needs), where that is well defined: the
    /// turret turn and the roll it replaces end in that frame exactly.
    fn face(&self, end: &JointPose, toward: Vec3) -> Option<Quat> {
        let roll_up = match self.world_up {
            Some(world_up) => world_up,
            None => end.rotation * self.up,
        };
        let (rotation, regular) = frame_onto_frame(
            wide(self.forward),
            wide(self.up),
            wide(toward),
            wide(roll_up),
            least_across_squared(self.world_up.is_some()),
        );
        regular.then(|| rotation.into())
    }

    /// Turns `joints` toward `goal`: the joints above the end each take
    /// their share of one turret turn (see [`AimChain::share_turn`]); for a
    /// point, the end joint then takes the rest of the turn and the ray's
    /// offset exactly (one [`look`], or a turret turn and an offset
    /// correction where a look is not defined); for a direction, the rest
    /// of the turn ([`AimChain::face`], or a turret turn where that is not
    /// defined).
    fn turn(&self, joints: &mut [JointPose], goal: Goal) -> Turned {
        let (forward, up) = (self.forward, self.up);
        let end_index = joints.len() - 1;
        if end_index > 0 {
            self.share_turn(joints, goal);
        }
        let end = joints[end_index];
        let rotation = match goal {
            Goal::Point(point) if self.try_end_look => self.look(&end, point),
            Goal::Direction(toward) => self.face(&end, toward),
            Goal::Point(_) => None,
        };
        if let Some(rotation) = rotation {
            joints[end_index].rotation = rotation;
            return Turned {
                unreachable: false,
                rolled: self.world_up.is_some(),
            };
        }
        if let Some(toward) = self.toward(&end, goal) {
            let turn = turret_turn(end.rotation * forward, toward, end.rotation * up);
            rotate_joint(joints, end_index, turn);
        }
        let unrolled = |unreachable| Turned {
            unreachable,
            rolled: false,
        };
        let Goal::Point(point) = goal else {
            return unrolled(false);
        };
        // The ray's offset from the joint, exactly: the point of the ray at
        // the aim point's distance from the joint is turned onto it.
        let end = joints[end_index];
        let ray = end.rotation * forward;
        let from_pivot = end.rotation * self.axis.offset;
        let across = from_pivot - ray * ray.dot(from_pivot);
        let to_point = point - end.position;
        let along_squared = to_point.length_squared() - across.length_squared();
        let along = along_squared.max(0.0).sqrt();
        if along_squared <= 0.0 || along < ray.dot(from_pivot) {
            return unrolled(self.axis.offset != Vec3::ZERO);
        }
        if let Some(turn) = shortest_arc_between(across + ray * along, to_point) {
            rotate_joint(joints, end_index, turn);
        }
        unrolled(false)
    }

    /// The end joint's direction toward `goal` (from its eye, for a point;
    /// from the joint for a point too near it, see [`AimChain::too_near`]);
    /// none for a point on the eye.
    fn toward(&self, end: &JointPose, goal: Goal) -> Option<Vec3> {
        match goal {
            // No ray from the eye passes through a point too near the
            // joint: the forward axis points at it from the joint instead
            // (from the eye it would point away from a point between the
            // two, the muzzle turned half a turn from its target).
            Goal::Point(point) if self.too_near(point - end.position) => {
                direction(point - end.position)
            }
            Goal::Point(point) => {
                direction(point - (end.position + end.rotation * self.axis.offset))
            }
            Goal::Direction(toward) => Some(toward),
        }
    }

    /// A point `to_point` from the end joint is too near it for the ray
    /// (from its eye, along its forward axis) to pass through it, however
    /// the joint turns: [`AimChain::turn`]'s test, which depends on the
    /// offset's parts along and across the axis only.
    fn too_near(&self, to_point: Vec3) -> bool {
        let offset = self.axis.offset;
        let along_offset = offset.dot(self.forward);
        let across_squared = offset.length_squared() - along_offset * along_offset;
        let along_squared = to_point.length_squared() - across_squared;
        along_squared <= 0.0 || along_squared.sqrt() < along_offset
    }

    /// Turns each joint above the end by its share of the turret turn that
    /// points the end's forward axis toward `goal`, as measured before any
    /// of them turns: each share is a turn about that turn's axis by a part
    /// of its angle, so the shares add up to it whatever order they are
    /// taken in. A joint's part is its share of all the chain's shares
    /// (the end's included; the end then takes what is left); once the
    /// shares are spent, nothing. With no shares at all (every one 0)
    /// none of them turns: the end takes the whole turn.
    fn share_turn(&self, joints: &mut [JointPose], goal: Goal) {
        let count = joints.len();
        let end = joints[count - 1];
        let Some(toward) = self.toward(&end, goal) else {
            return;
        };
        let mut turn = turret_turn(end.rotation * self.forward, toward, end.rotation * self.up);
        // The short way round (as a slerp from no turn takes it).
        if turn.w < 0.0 {
            turn = -turn;
        }
        // The turn's axis and half angle (0 to pi/2, the short way round).
        let vector = Vec3::new(turn.x, turn.y, turn.z);
        let sin = vector.length();
        if sin.is_nan() || sin < 1e-8 {
            return;
        }
        let axis = vector / sin;
        let half_angle = quarter_atan2(sin, turn.w);
        // Shares so large that their sum overflows: the same parts, of the
        // shares divided by the largest.
        let mut scale_down = 1.0;
        let mut total: f32 = (0..count).map(|index| self.share(index, count)).sum();
        if !total.is_finite() {
            scale_down = (0..count)
                .map(|index| self.share(index, count))
                .fold(0.0, f32::max);
            total = (0..count)
                .map(|index| self.share(index, count) / scale_down)
                .sum();
        }
        // One pass down the chain: all the parts turn about the one axis,
        // so a joint ends up turned by its part and those above it (its
        // bone to the next joint with it), and its parent frame by those
        // above it; the end joint is carried by them all.
        let mut taken = 0.0;
        let mut spent = 0.0;
        let mut turned = Quat::IDENTITY;
        let (mut above_before, mut above_after) = (joints[0].position, joints[0].position);
        for (index, joint) in joints.iter_mut().enumerate() {
            let before = joint.position;
            if taken > 0.0 {
                joint.position = above_after + turned * (before - above_before);
                joint.parent_rotation = (turned * joint.parent_rotation).normalize();
            }
            if index + 1 < count {
                spent += self.share(index, count) / scale_down;
                let part = if total > 0.0 {
                    (spent / total).min(1.0)
                } else {
                    0.0
                };
                if part > taken {
                    let (sin, cos) = quarter_sin_cos(half_angle * part);
                    turned = Quat::from_vec4((axis * sin).extend(cos));
                    taken = part;
                }
            }
            if taken > 0.0 {
                joint.rotation = (turned * joint.rotation).normalize();
            }
            (above_before, above_after) = (before, joint.position);
        }
    }
}

/// `aim` (unit, in the animated frame `forward`, `up`, `right`) clamped to
/// the cone and the yaw/pitch box.
fn clamp_direction(aim: Vec3, (forward, up, right): (Vec3, Vec3, Vec3), clamp: &AimClamp) -> Vec3 {
    let mut aim = aim;
    if let Some(cone) = clamp.cone_limit() {
        let (cone_sin, cone_cos) = half_turn_sin_cos(cone);
        if aim.dot(forward) < cone_cos {
            // The turn's axis (across `forward`); straight behind, any is
            // as good: yaw.
            let axis = direction(forward.cross(aim)).unwrap_or(up);
            aim = forward * cone_cos + axis.cross(forward) * cone_sin;
        }
    }
    if clamp.yaw < PI || clamp.pitch < FRAC_PI_2 {
        let yaw = aim.dot(right).atan2(aim.dot(forward));
        let pitch = aim.dot(up).clamp(-1.0, 1.0).asin();
        // (A negative or NaN limit counts as 0: `max`, not a `clamp` that
        // would panic on it.)
        let (yaw_limit, pitch_limit) = (clamp.yaw.max(0.0), clamp.pitch.max(0.0));
        let (clamped_yaw, clamped_pitch) = (
            yaw.clamp(-yaw_limit, yaw_limit),
            pitch.clamp(-pitch_limit, pitch_limit),
        );
        if clamped_yaw != yaw || clamped_pitch != pitch {
            let (sin_yaw, cos_yaw) = clamped_yaw.sin_cos();
            let (sin_pitch, cos_pitch) = clamped_pitch.sin_cos();
            aim = (forward * cos_yaw + right * sin_yaw) * cos_pitch + up * sin_pitch;
        }
    }
    aim
}

/// The speed limit's step from `from` toward `aim` (both unit, in the
/// animated frame; `aim` within the clamp) where the short great circle
/// between them leaves a clamp wider than a quarter turn (a cone's, or a
/// yaw box's: from one edge to the other through behind): round the
/// clamp's axis instead, keeping `from`'s angle to it (the cone's about
/// `forward`; the box's about `up`, through straight ahead), by at most
/// `max_step`, then clamped (for a `from` outside the clamp, or the other
/// of a cone and a box). `None` where the great circle stays within.
fn step_round_wide_clamp(
    aim: Vec3,
    from: Vec3,
    (forward, up, right): (Vec3, Vec3, Vec3),
    clamp: &AimClamp,
    max_step: f32,
) -> Option<Vec3> {
    let cone = clamp.cone_limit().filter(|&cone| cone > FRAC_PI_2);
    let wide_yaw = FRAC_PI_2 < clamp.yaw && clamp.yaw < PI;
    if cone.is_none() && !wide_yaw {
        return None;
    }
    // Angles about the clamp's axis, read from `first` toward `second`
    // (`axis` crossed with `first`): about a cone's `forward`, or a yaw
    // box's `up` (there the yaw).
    let (axis, first, second) = if cone.is_some() {
        (forward, right, up)
    } else {
        (up, forward, right)
    };
    let angle_of = |v: Vec3| v.dot(second).atan2(v.dot(first));
    let turn = angle_of(aim) - angle_of(from);
    // The great circle's turn, from `from` to `aim`; none between
    // opposite directions (where any great circle is as short, and the
    // speed limit's takes one through `up`: round the axis instead).
    let leaves = match direction(from.cross(aim)) {
        None => from.dot(aim) < 0.0,
        Some(normal) => match cone {
            Some(cone) => {
                // The arc's point farthest from `forward` (away from its
                // foot on the arc's plane), where it lies between the two.
                direction(normal * normal.dot(forward) - forward).is_some_and(|farthest| {
                    from.cross(farthest).dot(normal) >= 0.0
                        && farthest.cross(aim).dot(normal) >= 0.0
                        && farthest.dot(forward) < cone.cos()
                })
            }
            // A short arc turns less than half a turn about `up`: so it
            // goes round through straight behind where the two yaws are
            // more than half a turn apart.
            None => turn.abs() > PI,
        },
    };
    if !leaves {
        return None;
    }
    // About the cone's axis the short way round (both stay within it); in
    // the box between the two yaws, which are within it.
    let turn = if cone.is_some() && turn.abs() > PI {
        turn - (2.0 * PI).copysign(turn)
    } else {
        turn
    };
    let radius = (from - axis * axis.dot(from)).length();
    let most = if radius > 0.0 {
        max_step.max(0.0) / radius
    } else {
        PI
    };
    let turn = turn.clamp(-most, most);
    let stepped = (Quat::from_axis_angle(axis, turn) * from).normalize();
    Some(clamp_direction(stepped, (forward, up, right), clamp))
}

/// A step this far out of the clamp (squared chord; about 1e-5 rad) has
/// left it.
const OUTSIDE_SQUARED: f32 = 1e-10;

/// A step may be this much longer than the speed limit's (squared chord)
/// for the roundings of its construction.
const STEP_SLACK: f32 = 1.0 + 1e-3;

/// The speed limit's step from `from` toward `aim` (both unit, in the
/// animated frame; `aim` within the clamp) along the straight line between
/// their yaws and pitches, which stays within a yaw-and-pitch box as no
/// great circle need (the short way round where the yaw is not limited):
/// the farthest point of it at most `max_step` radians from `from`, found
/// by walking the line, then clamped (a cone, or a `from` outside).
fn step_in_yaw_and_pitch(
    aim: Vec3,
    from: Vec3,
    (forward, up, right): (Vec3, Vec3, Vec3),
    clamp: &AimClamp,
    max_step: f32,
) -> Vec3 {
    let angles = |v: Vec3| {
        let yaw = v.dot(right).atan2(v.dot(forward));
        (yaw, v.dot(up).clamp(-1.0, 1.0).asin())
    };
    let ((from_yaw, from_pitch), (aim_yaw, aim_pitch)) = (angles(from), angles(aim));
    let mut yaw_turn = aim_yaw - from_yaw;
    if clamp.yaw >= PI && yaw_turn.abs() > PI {
        yaw_turn -= (2.0 * PI).copysign(yaw_turn);
    }
    let along = |share: f32| {
        let (sin_yaw, cos_yaw) = (from_yaw + yaw_turn * share).sin_cos();
        let (sin_pitch, cos_pitch) = (from_pitch + (aim_pitch - from_pitch) * share).sin_cos();
        (forward * cos_yaw + right * sin_yaw) * cos_pitch + up * sin_pitch
    };
    let chord_squared = step_chord_squared(max_step);
    let within = |share: f32| (along(share) - from).length_squared() <= chord_squared;
    // The first of `POINTS` points along the line too far away, then
    // halved `HALVINGS` times between it and the one before (the distance
    // from `from` need not grow all along: a line round through behind
    // comes back). Taken only where a step leaves the clamp: up to 76
    // points of the line (two `sin_cos` each) on those frames.
    const POINTS: usize = 64;
    const HALVINGS: usize = 12;
    let Some(beyond) = (1..=POINTS).find(|&point| !within(point as f32 / POINTS as f32)) else {
        return clamp_direction(aim, (forward, up, right), clamp);
    };
    let (mut near, mut far) = (
        (beyond - 1) as f32 / POINTS as f32,
        beyond as f32 / POINTS as f32,
    );
    for _ in 0..HALVINGS {
        let middle = 0.5 * (near + far);
        if within(middle) {
            near = middle;
        } else {
            far = middle;
        }
    }
    clamp_direction(along(near), (forward, up, right), clamp)
}

/// `aim` (unit, within [`HOLD_BAND`] of straight behind) held on the side
/// of `previous` (last frame's aim): its lean away from straight behind
/// taken toward where `previous` leans across `forward`, so a target that
/// passes behind does not swap the aim's side, and a clamp puts the aim on
/// its boundary on that side. `aim` itself where `previous` has no side
/// (straight ahead or behind: a target first seen behind picks its own) or
/// `aim` already leans its way (to rounding).
fn on_the_side_of(aim: Vec3, previous: Vec3, forward: Vec3) -> Vec3 {
    let Some(side) = direction(previous - forward * previous.dot(forward)) else {
        return aim;
    };
    let along = aim.dot(forward);
    // (At least a hair of lean, so that straight behind has the side too.)
    let lean = (aim - forward * along).length().max(1e-4);
    let held = (forward * along + side * lean).normalize();
    if (held - aim).length_squared() <= 1e-12 {
        aim
    } else {
        held
    }
}

/// `aim` moved from `from` by at most `max_step` radians (both unit).
fn limit_step(aim: Vec3, from: Vec3, max_step: f32, up: Vec3) -> Vec3 {
    if max_step.is_nan() || max_step >= PI {
        return aim;
    }
    // (Measured by the chord: an angle from a cosine loses small steps.)
    if (aim - from).length_squared() <= step_chord_squared(max_step) {
        return aim;
    }
    // Straight back, any turn is as short: about `up` (a yaw), or where
    // `from` is along `up` (straight up to straight down), across it.
    let axis = direction(from.cross(aim)).unwrap_or_else(|| {
        if direction(from.cross(up)).is_some() {
            up
        } else {
            from.any_orthonormal_vector()
        }
    });
    // `from` turned about `axis` by the step (Rodrigues' formula; `axis`
    // is across `from` but where it is the fallback `up`).
    let (sin, cos) = half_turn_sin_cos(max_step.max(0.0));
    (from * cos + axis.cross(from) * sin + axis * (axis.dot(from) * (1.0 - cos))).normalize()
}

/// The turn that points `ray` along `toward` (both unit) turret fashion:
/// a yaw about `up`, then a pitch. Level, and continuous as a direction
/// passes behind, where a shortest arc swings over the top; near `up` (or
/// straight down), where a yaw has no meaning and would spin half a turn
/// as the direction passes over, it blends into the shortest arc (from 60
/// to 80 degrees of pitch). Both turns, and so every blend of them, point
/// `ray` along `toward`.
fn turret_turn(ray: Vec3, toward: Vec3, up: Vec3) -> Quat {
    let pitch_sin = toward.dot(up).abs();
    let (low, high) = (60f32.to_radians().sin(), 80f32.to_radians().sin());
    let blend = smoothstep((pitch_sin - low) / (high - low));
    if blend >= 1.0 {
        return shortest_arc(ray, toward);
    }
    let yaw = turn_about(up, ray, toward);
    let turret = renormalize(shortest_arc(yaw * ray, toward) * yaw);
    if blend <= 0.0 {
        turret
    } else {
        turret.slerp(shortest_arc(ray, toward), blend).normalize()
    }
}

/// 0 below 0, 1 above 1, smooth between.
fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Rolls the end joint about `line` (unit, through the joint: its line to
/// the aim point, which then stays on the ray, or its aimed direction) to
/// bring its up axis toward `world_up`; the roll fades out as `line` nears
/// `world_up` (between 20 and 5 degrees off it), where there is no roll to
/// take.
fn roll_toward(joints: &mut [JointPose], line: Vec3, up: Vec3, world_up: Vec3) {
    let index = joints.len() - 1;
    let end = joints[index];
    let sin = line.cross(world_up).length();
    let (low, high) = (5.0f32.to_radians().sin(), 20.0f32.to_radians().sin());
    let fade = smoothstep((sin - low) / (high - low));
    if fade <= 0.0 {
        return;
    }
    let roll = turn_about(line, end.rotation * up, world_up);
    let roll = if fade >= 1.0 {
        roll
    } else {
        Quat::IDENTITY.slerp(roll, fade).normalize()
    };
    rotate_joint(joints, index, roll);
}

/// Distance from `point` to the ray from `origin` along `ray` (unit); a
/// miss a thousandth of [`LENGTH_EPSILON`] or less reads 0 (what the
/// solve and the measures after it report).
pub(crate) fn distance_to_ray(point: Vec3, origin: Vec3, ray: Vec3) -> f32 {
    let offset = point - origin;
    // A point so far that the squares overflow: the same measure of the
    // offset scaled down, exactly, by its largest component (the distance
    // grows with the offset in proportion), then scaled back.
    let (offset, scale) = if offset.length_squared().is_finite() {
        (offset, 1.0)
    } else {
        let largest = offset.abs().max_element();
        (offset / largest, largest)
    };
    let along = offset.dot(ray).max(0.0);
    let miss = (offset - ray * along).length() * scale;
    if miss < LENGTH_EPSILON * 1e-3 {
        0.0
    } else {
        miss
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`solve_aim`] with the default axis (forward +Z, up +Y, from the
    /// joint), no shares and no last direction.
    fn aim_default_axis(
        joints: &mut [JointPose],
        target: Vec3,
        settings: &AimSettings,
    ) -> AimReport {
        solve_aim(joints, &AimAxis::default(), target, &[], settings, None)
    }

    fn head() -> [JointPose; 1] {
        [JointPose::new(
            Vec3::Y * 1.6,
            Quat::IDENTITY,
            Quat::IDENTITY,
        )]
    }

    #[test]
    fn a_target_in_front_needs_no_turn() {
        let mut joints = head();
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            Vec3::new(0.0, 1.6, 5.0),
            &[],
            &AimSettings::default(),
            None,
        );
        assert!(report.miss < 1e-6 && !report.clamped);
        assert!(joints[0].rotation.abs_diff_eq(Quat::IDENTITY, 1e-6));
    }

    #[test]
    fn target_on_the_eye_keeps_the_pose() {
        let mut joints = head();
        let axis = AimAxis {
            offset: Vec3::new(0.03, 0.05, 0.08),
            ..AimAxis::default()
        };
        let eye = Vec3::new(0.03, 1.65, 0.08);
        let report = solve_aim(&mut joints, &axis, eye, &[], &AimSettings::default(), None);
        assert!(report.target_at_eye && report.direction.is_none());
        assert_eq!(joints, head());
    }

    #[test]
    fn up_parallel_to_forward_is_refused() {
        let axis = AimAxis {
            up: Vec3::Z * 2.0,
            ..AimAxis::default()
        };
        assert_eq!(axis.frame(), None);
        let mut joints = head();
        let report = solve_aim(
            &mut joints,
            &axis,
            Vec3::X,
            &[],
            &AimSettings::default(),
            None,
        );
        assert_eq!(report.direction, None);
        assert_eq!(joints, head());
    }

    #[test]
    fn non_finite_target_keeps_the_pose() {
        let mut joints = head();
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            Vec3::new(f32::NAN, 0.0, 1.0),
            &[],
            &AimSettings::default(),
            None,
        );
        assert!(report.non_finite_input);
        assert_eq!(joints, head());
    }

    #[test]
    fn an_offset_ray_passes_through_the_target() {
        let axis = AimAxis {
            offset: Vec3::new(0.04, 0.06, 0.09),
            ..AimAxis::default()
        };
        for target in [
            Vec3::new(1.0, 2.0, 0.5),
            Vec3::new(-0.5, 1.0, 0.3),
            Vec3::new(0.2, 1.7, -2.0),
        ] {
            let mut joints = head();
            let report = solve_aim(
                &mut joints,
                &axis,
                target,
                &[],
                &AimSettings::default(),
                None,
            );
            let distance = target.distance(joints[0].position);
            assert!(
                report.miss <= 1e-4 * distance,
                "{target}: missed by {}",
                report.miss
            );
        }
    }

    #[test]
    fn a_zero_length_offset_is_the_joint_itself() {
        let mut joints = head();
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            Vec3::new(0.0, 1.6, 0.0) + Vec3::new(1.0, -1.0, 1.0),
            &[],
            &AimSettings::default(),
            None,
        );
        assert!(report.miss < 1e-5 && !report.unreachable);
    }

    /// A negative or NaN cone counts as 0 too, as the box's limits do
    /// (before, a negative one clamped the aim to the opposite side, and a
    /// NaN one clamped nothing).
    #[test]
    fn a_negative_or_nan_cone_counts_as_zero() {
        // To the side, and just off forward (inside a cone of 0.5 rad).
        for target in [Vec3::new(2.0, 1.6, 0.0), Vec3::new(0.3, 1.6, 2.0)] {
            let cone_of = |cone: f32| {
                let mut joints = head();
                let report = aim_default_axis(
                    &mut joints,
                    target,
                    &AimSettings {
                        clamp: AimClamp::cone(cone),
                        ..AimSettings::default()
                    },
                );
                (report, joints)
            };
            let (_, zero) = cone_of(0.0);
            for cone in [-0.5, f32::NAN] {
                let (report, joints) = cone_of(cone);
                assert!(report.clamped, "{cone} {target}");
                assert_eq!(joints, zero, "{cone} {target}");
            }
        }
    }

    /// The pure solver takes any clamp without a panic: a negative or NaN
    /// yaw or pitch limit counts as 0 (the components call them invalid
    /// settings before they get here). It panicked in `f32::clamp`.
    #[test]
    fn a_negative_or_nan_box_limit_counts_as_zero() {
        let target = Vec3::new(1.0, 2.6, 1.0);
        for (yaw, pitch) in [(-0.1, FRAC_PI_2), (1.0, f32::NAN), (f32::NAN, 0.5)] {
            let settings = AimSettings {
                clamp: AimClamp {
                    cone: PI,
                    yaw,
                    pitch,
                },
                ..AimSettings::default()
            };
            let mut joints = head();
            let report = aim_default_axis(&mut joints, target, &settings);
            let mut zeroed = head();
            let zero = AimClamp {
                cone: PI,
                yaw: yaw.max(0.0),
                pitch: pitch.max(0.0),
            };
            aim_default_axis(
                &mut zeroed,
                target,
                &AimSettings {
                    clamp: zero,
                    ..settings
                },
            );
            assert!(
                report.clamped && joints[0].rotation.is_finite(),
                "{yaw} {pitch}"
            );
            assert_eq!(joints, zeroed, "{yaw} {pitch}");
        }
    }

    #[test]
    fn clamp_holds_for_a_target_behind() {
        let cone = 60f32.to_radians();
        let settings = AimSettings {
            clamp: AimClamp::cone(cone),
            ..AimSettings::default()
        };
        let mut joints = head();
        let target = Vec3::new(0.5, 1.6, -3.0);
        let report = aim_default_axis(&mut joints, target, &settings);
        let turned = (joints[0].rotation * Vec3::Z).angle_between(Vec3::Z);
        assert!(report.clamped);
        assert!((turned - cone).abs() < 1e-4, "turned {turned}");
    }

    /// A clamped head aimed ahead, its target then jumping behind (a
    /// little to +X, within the hold band): the aim goes onto the cone's
    /// boundary on the target's side, as for a target first seen there;
    /// aimed at the boundary's -X edge instead, it keeps that side. Before,
    /// the hold kept last frame's direction itself: the head stayed looking
    /// ahead, for as long as the target stayed behind.
    #[test]
    fn a_target_jumping_behind_is_clamped_on_a_side() {
        let cone = 70f32.to_radians();
        let settings = AimSettings {
            clamp: AimClamp::cone(cone),
            ..AimSettings::default()
        };
        let behind = Vec3::new(0.5, 1.6, -5.0);
        for (aimed_at, side) in [
            (Vec3::new(0.0, 1.6, 5.0), 1.0),
            (Vec3::new(-5.0, 1.6, 0.0), -1.0),
        ] {
            let mut joints = head();
            let before = aim_default_axis(&mut joints, aimed_at, &settings);
            let mut joints = head();
            let report = solve_aim(
                &mut joints,
                &AimAxis::default(),
                behind,
                &[],
                &settings,
                before.direction,
            );
            let aim = joints[0].rotation * Vec3::Z;
            assert!(report.clamped, "{aimed_at}");
            assert!(
                (aim.angle_between(Vec3::Z) - cone).abs() < 1e-4,
                "{aimed_at}: {aim}"
            );
            assert!(aim.x * side > 0.99 * cone.sin(), "{aimed_at}: {aim}");
        }
        // Free, a chain of three aimed ahead aims at it exactly.
        let (spine, _) = spine_and_a_target_to_the_left();
        let mut joints = spine;
        let before = aim_default_axis(
            &mut joints,
            Vec3::new(0.0, 1.6, 5.0),
            &AimSettings::default(),
        );
        let mut joints = spine;
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            behind,
            &[],
            &AimSettings::default(),
            before.direction,
        );
        assert!(report.miss < 1e-4 * 5.0, "{report:?}");
    }

    /// A speed-limited head looking straight up, its target then straight
    /// below: it turns by the step (before, the step's axis was `up`
    /// itself, along the head's aim, and it stayed looking up for good).
    #[test]
    fn a_speed_limited_aim_turns_from_straight_up_to_straight_down() {
        let step = 2f32.to_radians();
        let settings = AimSettings {
            max_step: step,
            ..AimSettings::default()
        };
        let mut joints = head();
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            Vec3::new(0.0, -5.0, 0.0),
            &[],
            &settings,
            Some(Vec3::Y),
        );
        let aim = joints[0].rotation * Vec3::Z;
        assert!(report.clamped);
        assert!(
            (aim.angle_between(Vec3::Y) - step).abs() < 1e-4,
            "{aim}, {:.3} rad from up",
            aim.angle_between(Vec3::Y)
        );
    }

    /// A target so far that its squared distance overflows (1e20 m), the
    /// aim clamped short of it: the miss is measured to the target itself,
    /// 1e20 x sin(60 deg) off the ray (before, to the point 1e15 m out the
    /// solve aimed at, 1e5 times less), for one joint and for a chain.
    #[test]
    fn a_clamped_aim_at_a_far_target_reports_its_miss() {
        let settings = AimSettings {
            clamp: AimClamp::cone(30f32.to_radians()),
            ..AimSettings::default()
        };
        let target = Vec3::new(1e20, 0.0, 0.0);
        let single = aim_default_axis(
            &mut [JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY)],
            target,
            &settings,
        );
        let mut spine = spine_and_a_target_to_the_left().0;
        let chain = solve_aim(
            &mut spine,
            &AimAxis::default(),
            target,
            &[],
            &settings,
            None,
        );
        for report in [single, chain] {
            let expected = 1e20 * 60f32.to_radians().sin();
            assert!(report.clamped, "{report:?}");
            assert!(
                (report.miss / expected - 1.0).abs() < 1e-3,
                "miss {} against {expected}",
                report.miss
            );
        }
    }

    /// A spine, chest and head clamped short of a target high to the side:
    /// the head's forward axis on the cone's boundary toward the target,
    /// its up axis level (in the plane of that direction and the world's
    /// up) where the world's up is kept, and up all the same where the
    /// turns leave the animated roll.
    #[test]
    fn a_clamped_chain_ends_on_the_cone_and_level() {
        let cone = 40f32.to_radians();
        let target = Vec3::new(3.0, 3.5, 1.0);
        for world_up in [Some(Vec3::Y), None] {
            let mut joints = [0.9f32, 1.2, 1.5]
                .map(|y| JointPose::new(Vec3::Y * y, Quat::IDENTITY, Quat::IDENTITY));
            let settings = AimSettings {
                clamp: AimClamp::cone(cone),
                up: world_up,
                ..AimSettings::default()
            };
            let report = aim_default_axis(&mut joints, target, &settings);
            assert!(report.clamped);
            let head = joints[2];
            let forward = head.rotation * Vec3::Z;
            let up = head.rotation * Vec3::Y;
            assert!((forward.angle_between(Vec3::Z) - cone).abs() < 1e-4);
            // Along the reported direction (the animated frame is the
            // world's here), toward the target's side and height.
            assert!(forward.abs_diff_eq(report.direction.unwrap(), 1e-5));
            assert!(forward.x > 0.0 && forward.y > 0.0);
            assert!(up.dot(Vec3::Y) > 0.0);
            if world_up.is_some() {
                let side = forward.cross(Vec3::Y).normalize();
                assert!(up.dot(side).abs() < 1e-5, "up {up} not level");
            }
        }
    }

    #[test]
    fn a_yaw_pitch_box_clamps_each_angle() {
        let settings = AimSettings {
            clamp: AimClamp {
                yaw: 30f32.to_radians(),
                pitch: 10f32.to_radians(),
                ..AimClamp::NONE
            },
            ..AimSettings::default()
        };
        let mut joints = head();
        let target = Vec3::new(3.0, 4.6, 3.0);
        aim_default_axis(&mut joints, target, &settings);
        let aim = joints[0].rotation * Vec3::Z;
        let yaw = aim.x.atan2(aim.z).to_degrees();
        let pitch = aim.y.asin().to_degrees();
        assert!(
            (yaw - 30.0).abs() < 1e-3 && (pitch - 10.0).abs() < 1e-3,
            "{yaw} {pitch}"
        );
    }

    /// A speed-limited head aimed 80 degrees aside within a 90 degree
    /// cone, the cone then narrowed to 30: the aim is on the new cone at
    /// once (a clamp holds; the speed limit then turns it on from there),
    /// for one joint and for a chain. Before, the step from the last aim,
    /// outside the new cone, left it there for twenty frames (a yaw box
    /// snapped in).
    #[test]
    fn a_narrowed_cone_holds_the_next_frame() {
        let (spine, _) = spine_and_a_target_to_the_left();
        let target = Vec3::new(80f32.to_radians().sin(), 0.0, 80f32.to_radians().cos()) * 5.0
            + Vec3::Y * 1.6;
        for joints in [&head()[..], &spine[..]] {
            let settings = |cone: f32| AimSettings {
                clamp: AimClamp::cone(cone.to_radians()),
                max_step: 1.5f32.to_radians(),
                ..AimSettings::default()
            };
            let mut previous = None;
            for _ in 0..120 {
                let mut posed = joints.to_vec();
                let report = solve_aim(
                    &mut posed,
                    &AimAxis::default(),
                    target,
                    &[],
                    &settings(90.0),
                    previous,
                );
                previous = report.direction;
            }
            let mut posed = joints.to_vec();
            solve_aim(
                &mut posed,
                &AimAxis::default(),
                target,
                &[],
                &settings(30.0),
                previous,
            );
            let aim = posed.last().unwrap().rotation * Vec3::Z;
            let off = aim.angle_between(Vec3::Z).to_degrees();
            assert!(off < 30.0 + 1e-3, "{} joints: {off} degrees", joints.len());
        }
    }

    #[test]
    fn speed_limit_holds() {
        let step = 2f32.to_radians();
        let settings = AimSettings {
            max_step: step,
            ..AimSettings::default()
        };
        let mut previous = None;
        let mut last = Vec3::Z;
        for _ in 0..20 {
            let mut joints = head();
            let report = solve_aim(
                &mut joints,
                &AimAxis::default(),
                Vec3::new(3.0, 1.6, 0.0),
                &[],
                &settings,
                previous,
            );
            previous = report.direction;
            let aim = joints[0].rotation * Vec3::Z;
            assert!(aim.angle_between(last) <= step + 1e-5);
            last = aim;
        }
        assert!((last.angle_between(Vec3::Z) - 20.0 * step).abs() < 1e-4);
    }

    /// The angle between two directions, accurate for tiny angles (an
    /// `acos` of the dot product cannot tell apart angles below 5e-4).
    fn precise_angle(a: Vec3, b: Vec3) -> f32 {
        a.cross(b).length().atan2(a.dot(b))
    }

    /// A speed limit below what a cosine can tell (3.5e-4 rad a frame: 5
    /// degrees a second at 240 frames a second) still holds, for one joint
    /// (the lanes' path) and for a chain (the general path), and the aim
    /// still turns as far as it may.
    #[test]
    fn a_tiny_speed_limit_holds() {
        for step in [1e-5, 1e-4, 2e-4, 3e-4, 1e-3] {
            for share_of_step in [0.5, 0.9, 1.5, 2.0, 3.0, 10.0] {
                let angle = step * share_of_step;
                let toward = Quat::from_rotation_y(angle) * Vec3::Z;
                let settings = AimSettings {
                    max_step: step,
                    ..AimSettings::default()
                };
                for length in [1, 2] {
                    let mut joints: Vec<JointPose> = (0..length)
                        .map(|index| {
                            JointPose::new(
                                Vec3::Y * (1.45 + 0.15 * index as f32),
                                Quat::IDENTITY,
                                Quat::IDENTITY,
                            )
                        })
                        .collect();
                    let eye = joints[length - 1].position;
                    let report = solve_aim(
                        &mut joints,
                        &AimAxis::default(),
                        eye + toward * 5.0,
                        &[],
                        &settings,
                        Some(Vec3::Z),
                    );
                    let aim = joints[length - 1].rotation * Vec3::Z;
                    let moved = precise_angle(aim, Vec3::Z);
                    let allowed = angle.min(step);
                    assert!(
                        (moved - allowed).abs() <= 1e-3 * allowed + 1e-7,
                        "{length} joints, step {step}, target {angle} off: moved {moved}"
                    );
                    let reported = report.direction.unwrap();
                    assert!(precise_angle(reported, aim) < 1e-6, "{reported} {aim}");
                }
            }
        }
    }

    /// Spine, chest, neck, head on a vertical line, and a far target 60
    /// degrees to the left at eye height.
    fn spine_and_a_target_to_the_left() -> ([JointPose; 4], Vec3) {
        let heights = [1.0, 1.2, 1.45, 1.6];
        let joints = heights.map(|y| JointPose::new(Vec3::Y * y, Quat::IDENTITY, Quat::IDENTITY));
        let target = Vec3::new(60f32.to_radians().sin(), 0.0, 60f32.to_radians().cos()) * 1000.0
            + Vec3::Y * 1.6;
        (joints, target)
    }

    #[test]
    fn shares_follow_the_weights_and_sum_to_the_turn() {
        let (mut joints, target) = spine_and_a_target_to_the_left();
        let report = aim_default_axis(&mut joints, target, &AimSettings::default());
        assert!(report.miss < 1e-4 * 1000.0);
        let angles: Vec<f32> = joints
            .iter()
            .map(|joint| {
                joint
                    .local_rotation()
                    .angle_between(Quat::IDENTITY)
                    .to_degrees()
            })
            .collect();
        let total: f32 = angles.iter().sum();
        assert!((total - 60.0).abs() < 0.01, "{angles:?}");
        for (angle, share) in angles.iter().zip([1.0, 2.0, 3.0, 4.0]) {
            assert!((angle - 6.0 * share).abs() < 0.01, "{angles:?}");
        }
    }

    /// Shares each finite but so large that their sum overflows split the
    /// turn as the same shares made small do. (Before, the sum was
    /// infinite: `[1e38; 4]` left the whole turn to the head, and
    /// `[2e38, 2e38, 0, 0]` all of it to the second joint.)
    #[test]
    fn huge_shares_split_the_turn_as_small_ones() {
        for (huge, small) in [
            ([1e38; 4], [1.0; 4]),
            ([2e38, 2e38, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]),
            (
                [f32::MAX, 0.0, f32::MAX, 1e30],
                [1.0, 0.0, 1.0, 1e30 / f32::MAX],
            ),
        ] {
            let solved = |shares: &[f32]| {
                let (mut joints, target) = spine_and_a_target_to_the_left();
                let report = solve_aim(
                    &mut joints,
                    &AimAxis::default(),
                    target,
                    shares,
                    &AimSettings::default(),
                    None,
                );
                assert!(report.miss < 1e-4 * 1000.0, "{shares:?}: {}", report.miss);
                joints.map(|joint| joint.local_rotation())
            };
            let (huge_turns, small_turns) = (solved(&huge), solved(&small));
            for (a, b) in huge_turns.iter().zip(&small_turns) {
                // (The angle from the relative turn's sine: `angle_between`
                // takes an arc cosine, which reads 4e-4 for equal turns.)
                let relative = a.inverse() * *b;
                assert!(
                    2.0 * relative.xyz().length() < 1e-5,
                    "{huge:?}: {huge_turns:?} against {small_turns:?}"
                );
            }
        }
    }

    #[test]
    fn zero_shares_leave_the_turn_to_the_end() {
        // As `shares_follow_the_weights_and_sum_to_the_turn`, every share 0:
        // the joints above the head keep their pose, the head turns alone.
        let (mut joints, target) = spine_and_a_target_to_the_left();
        let shares = [0.0; 4];
        let settings = AimSettings::default();
        let report = solve_aim(
            &mut joints,
            &AimAxis::default(),
            target,
            &shares,
            &settings,
            None,
        );
        assert!(report.miss < 1e-4 * 1000.0, "{}", report.miss);
        let angles = joints.map(|joint| joint.local_rotation().angle_between(Quat::IDENTITY));
        assert!(angles[..3].iter().all(|&angle| angle < 1e-6), "{angles:?}");
        assert!((angles[3].to_degrees() - 60.0).abs() < 0.01, "{angles:?}");
    }

    #[test]
    fn a_target_orbiting_never_flips_the_aim() {
        // A target circling the head in planes from level to through the
        // up axis: a free head follows it all round without a flip (a flip
        // is a half turn between frames, 360 times the target's step; near
        // the poles a yaw turns faster than the target moves, and the
        // blend into the shortest arc keeps that under 10 times) and never
        // rolls over while it looks about level.
        let step_angle = 0.5f32.to_radians();
        for tilt in [0.0f32, 30.0, 60.0, 85.0, 90.0] {
            let mut previous = None;
            let mut last: Option<Quat> = None;
            let mut worst = 0.0f32;
            let tilt = tilt.to_radians();
            for step in 0..=720 {
                let angle = step as f32 * step_angle;
                let around =
                    Quat::from_rotation_x(-tilt) * Vec3::new(angle.sin(), 0.0, angle.cos());
                let mut joints = head();
                let report = solve_aim(
                    &mut joints,
                    &AimAxis::default(),
                    Vec3::Y * 1.6 + around * 2.0,
                    &[],
                    &AimSettings::default(),
                    previous,
                );
                assert!(report.miss < 1e-4 * 2.0, "missed by {}", report.miss);
                previous = report.direction;
                let rotation = joints[0].rotation;
                let aim = rotation * Vec3::Z;
                if aim.y.abs() < 0.5 {
                    assert!((rotation * Vec3::Y).y > 0.0, "rolled over at {angle}");
                }
                if let Some(last) = last {
                    worst = worst.max(last.angle_between(rotation) / step_angle);
                }
                last = Some(rotation);
            }
            println!(
                "tilt {:.0}: worst turn {worst:.2}x the target's step",
                tilt.to_degrees()
            );
            assert!(
                worst < 10.0,
                "tilt {}: a jump of {worst}x",
                tilt.to_degrees()
            );
        }
    }

    #[test]
    fn a_clamped_chain_swaps_sides_once_per_pass_behind() {
        // Chest, neck and head clamped to 80 degrees; a target circling
        // level: behind, the aim holds its side, then swaps once.
        let mut previous = None;
        let settings = AimSettings {
            clamp: AimClamp::cone(80f32.to_radians()),
            ..AimSettings::default()
        };
        let mut swaps = 0;
        let mut side = 0.0f32;
        for step in 0..=1440 {
            let angle = (step as f32 * 0.5).to_radians();
            let mut joints = [1.2, 1.45, 1.6]
                .map(|y| JointPose::new(Vec3::Y * y, Quat::IDENTITY, Quat::IDENTITY));
            let target = Vec3::new(angle.sin(), 0.0, angle.cos()) * 3.0 + Vec3::Y * 1.6;
            let report = solve_aim(
                &mut joints,
                &AimAxis::default(),
                target,
                &[],
                &settings,
                previous,
            );
            previous = report.direction;
            let aim = joints[2].rotation * Vec3::Z;
            assert!(aim.angle_between(Vec3::Z) <= 80f32.to_radians() + 1e-3);
            let now = aim.x.signum();
            if aim.x.abs() > 0.5 && now != side {
                if side != 0.0 {
                    swaps += 1;
                }
                side = now;
            }
        }
        // Two revolutions: the target passes in front twice and behind twice.
        println!("side swaps over two revolutions: {swaps}");
        assert!(swaps <= 4, "{swaps} swaps");
    }
}
