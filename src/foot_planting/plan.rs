//! Foot planting's planning math, apart from the ECS: plain values in,
//! plain values out, like the solvers. The system reads the animated legs
//! and casts the rays; these say where each ankle goes, how far the pelvis
//! moves, which two-bone problem each leg is, and how the sole turns.

use bevy::ecs::entity::Entity;
use bevy::math::{Affine3A, Mat3A, Quat, Vec3, Vec3A};
use bevy::reflect::Reflect;

use super::component::{FootLocking, FootPlanting, LegReport, LockState};
use super::ground::GroundHit;
use crate::hierarchy::axes_rotation;
use crate::solvers::{
    JointPose, STRAIGHT_LEG, TwoBoneChain, TwoBoneSettings, knee_kept_back, knee_off_line,
    root_drop_within, rotate_joint, straighten_knee,
};
use core::f32::consts::FRAC_PI_2;

/// What planning a rig needs of the frame besides its settings.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RigFrameInput {
    /// World up, unit length.
    pub up: Vec3,
    /// The animation's floor: the root's height along up.
    pub floor: f32,
    /// Seconds since the last frame.
    pub dt: f32,
    /// The root jumped (or this is the first frame): no smoothing.
    pub teleported: bool,
    /// The character's forward, world space, unit: what a held foot's yaw
    /// is kept against.
    pub forward: Vec3,
    /// The root moved or turned enough since the last frame for a foot to
    /// be put down ([`FootLocking::min_root_speed`]).
    pub root_moving: bool,
}

/// One leg's smoothing state, carried from frame to frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub(crate) struct LegSmoothing {
    /// The smoothed world height of the ground under the foot (`None`:
    /// start afresh).
    pub ground_height: Option<f32>,
    /// The `up` that height is measured along.
    pub ground_up: Option<Vec3>,
    /// How much the foot is on the ground it found, 0 to 1.
    pub contact: f32,
    /// The foot's lock ([`FootLocking`]).
    pub lock: FootLock,
    /// The ground entity under the foot last frame and its world transform
    /// then: a held foot moves with it ([`FootLock::carry`]).
    pub ground: Option<(Entity, Affine3A)>,
    /// The leg was solved with its knee kept bent backward
    /// ([`knee_kept_back`]).
    pub knee_back: bool,
    /// The last ground the ray found: its height above the root's floor
    /// (so it rides a lift with the root) and its normal; kept for
    /// [`GROUND_MISS_GRACE`] through rays that find none.
    pub last_ground: Option<(f32, Vec3)>,
    /// Seconds since the ray last found ground.
    pub missed_for: f32,
}

impl LegSmoothing {
    /// Whether a ray that finds no ground this frame (`dt` on) keeps the
    /// last ground found: within [`GROUND_MISS_GRACE`] of its last hit.
    pub fn keeps_missed_ground(&self, dt: f32) -> bool {
        self.last_ground.is_some() && self.missed_for + dt <= GROUND_MISS_GRACE
    }
}

/// How long a foot keeps the ground it last found while its ray finds none
/// (a seam between tiles, a collider rebuilt for a frame): a held foot is
/// not let go, nor a stance foot dropped to the floor, for a ray that
/// misses a frame or two; a real edge is stepped off this much later.
pub(crate) const GROUND_MISS_GRACE: f32 = 0.1;

/// One foot's lock, carried from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub(crate) struct FootLock {
    /// Where the held ankle is, world space (its height is the planner's).
    pub held: Option<Vec3>,
    /// Let go: the held ankle's offset from the animated target when it
    /// was, the yaw turn it had then, and the seconds since.
    pub release: Option<(Vec3, Quat, f32)>,
    /// May be held when next in stance: it has lifted, or a blend back has
    /// ended, since it was last held.
    pub armed: bool,
    /// Held or let go: where the ankle was put last frame (the ground ray
    /// goes down there, not under the animated foot).
    pub placed: Option<Vec3>,
    /// Held: the character's forward when the foot was put down (the foot
    /// keeps its yaw while the character turns).
    pub facing: Option<Vec3>,
    /// The turn about up that keeps a held foot's yaw (identity when free;
    /// fading out while it is let go), applied to its animated rotation.
    pub turn: Quat,
    /// Held: seconds the root has stood still since it was put down (or
    /// since the root last moved).
    pub still_for: f32,
}

impl Default for FootLock {
    fn default() -> Self {
        Self::FREE
    }
}

impl FootLock {
    /// The ground the foot is held on moved by `motion` (its world
    /// transform now times its inverse last frame): the held and placed
    /// ankle, and the facing it keeps, move with it.
    pub fn carry(&mut self, motion: Affine3A) {
        if self.held.is_none() {
            return;
        }
        self.held = self.held.map(|held| motion.transform_point3(held));
        self.placed = self.placed.map(|placed| motion.transform_point3(placed));
        self.facing = self
            .facing
            .map(|facing| motion.transform_vector3(facing).normalize_or(facing));
    }

    /// Being let go: the ankle's offset from the animated target `dt` on
    /// (this frame, when `dt` is its length), what is left of the blend
    /// back; `None` when held, free, or the blend ends by then.
    pub fn release_offset_after(&self, locking: &FootLocking, dt: f32) -> Option<Vec3> {
        let (offset, _, since) = self.release?;
        release_left(locking, since + dt).map(|left| offset * left)
    }

    /// Free, ready to be held.
    pub const FREE: Self = Self {
        held: None,
        release: None,
        armed: true,
        placed: None,
        facing: None,
        turn: Quat::IDENTITY,
        still_for: 0.0,
    };
}

/// The share of the way to its goal a value smoothed at `rate` (1/s)
/// goes in `dt`: all of it after a teleport.
fn follow(rate: f32, dt: f32, teleported: bool) -> f32 {
    if teleported {
        1.0
    } else {
        1.0 - (-rate * dt).exp()
    }
}

/// A leg's pre-IK pose as the planner reads it: its hip, knee and ankle,
/// and its reach, the bones' lengths added up (through the hock in a leg
/// of three segments, which straightens with the rest: see
/// `solve_keeping_bend_ratio`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegPose {
    pub joints: [JointPose; 3],
    pub reach: f32,
}

impl LegPose {
    /// A leg of two segments: hip to knee to ankle.
    pub fn two_segment(joints: [JointPose; 3]) -> Self {
        let [hip, knee, ankle] = joints.map(|joint| joint.position);
        Self {
            joints,
            reach: hip.distance(knee) + knee.distance(ankle),
        }
    }

    /// A leg of three segments, whose `hock` is between knee and ankle.
    pub fn with_hock(joints: [JointPose; 3], hock: Vec3) -> Self {
        let [hip, knee, ankle] = joints.map(|joint| joint.position);
        Self {
            joints,
            reach: hip.distance(knee) + knee.distance(hock) + hock.distance(ankle),
        }
    }
}

/// Plans one leg: its stance, its smoothed ground offset, its ankle target
/// and sole normal, and how far it needs the pelvis to go. `animated` is
/// the leg's pre-IK pose (hip, knee, ankle), `hit` what its ray found;
/// `smoothing` is updated.
pub(crate) fn plan_leg(
    rig: &FootPlanting,
    frame: RigFrameInput,
    foot_height: f32,
    leg: &LegPose,
    hit: Option<GroundHit>,
    smoothing: &mut LegSmoothing,
) -> LegReport {
    let animated = &leg.joints;
    let RigFrameInput {
        up,
        floor,
        dt,
        teleported,
        ..
    } = frame;
    let ankle = animated[2].position;
    let lift = ankle.dot(up) - floor - foot_height;
    let stance = 1.0 - smoothstep(rig.swing_height, lift);
    // The ground planned on: the ray's, or for a moment after it finds
    // none the last it found (the report says what the ray found).
    let ground = match hit {
        Some(hit) => {
            smoothing.last_ground = Some((hit.point.dot(up) - floor, hit.normal));
            smoothing.missed_for = 0.0;
            Some(hit)
        }
        None => {
            let recent = smoothing.keeps_missed_ground(dt) && !teleported;
            smoothing.missed_for += dt;
            smoothing
                .last_ground
                .filter(|_| recent)
                .map(|(height, normal)| {
                    GroundHit::new(ankle + up * (floor + height - ankle.dot(up)), normal)
                })
        }
    };
    // The ground height is smoothed in world space, so a stance foot
    // (whose ground does not move) has no lag however the root moves; a
    // planted foot follows ten times faster than one in swing.
    let (goal, contact_goal, beyond_step) = match ground {
        Some(hit) => {
            let height = hit.point.dot(up);
            let goal = height.clamp(floor - rig.max_step_down, floor + rig.max_step_up);
            (goal, 1.0, goal != height)
        }
        None => (floor, 0.0, false),
    };
    let follow = follow(rig.smoothing * (1.0 + 9.0 * stance), dt, teleported);
    // A height measured along another up (a rig whose up turns: round a
    // planet, onto a wall) is taken along this one, at the point under
    // the ankle it stood for: a height is along its up, so far from the
    // origin even a small turn moves it a long way.
    if let (Some(height), Some(then)) = (smoothing.ground_height, smoothing.ground_up)
        && then != up
    {
        let point = ankle + then * (height - ankle.dot(then));
        smoothing.ground_height = Some(point.dot(up));
    }
    smoothing.ground_up = Some(up);
    let ground_height = smoothing.ground_height.unwrap_or(goal);
    // Exponential smoothing lags a slope under a moving foot by the
    // slope's rise per frame over `follow`; the ground also closes at
    // least `swing_height * smoothing` per second of the gap, so a rise
    // slower than that is followed within a frame of it, and only steps
    // are eased in.
    // (After a teleport `follow` is 1: the whole gap.)
    let gap = goal - ground_height;
    let least = rig.swing_height * rig.smoothing * dt;
    let closed = (gap * follow).abs().max(least.min(gap.abs()));
    let ground_height = ground_height + closed.copysign(gap);
    smoothing.ground_height = Some(ground_height);
    smoothing.contact += (contact_goal - smoothing.contact) * follow;
    let contact = smoothing.contact;
    let offset = (ground_height - floor).clamp(-rig.max_step_down, rig.max_step_up);

    // Stance feet go onto the ground along its normal; swing feet keep
    // their animated height above it.
    let normal = ground.map_or(up, |hit| limit_tilt(up, hit.normal, rig.max_foot_tilt));
    let target = ankle + up * (offset * contact) + (normal - up) * (foot_height * stance * contact);
    // With no ground under it a foot has nothing to be held on: it is let
    // go (blending back to the animation) and not put down.
    let lock_stance = if ground.is_some() { stance } else { 0.0 };
    // The pelvis goes down at least as far as this leg's lower ground: the
    // hip its stretch is measured from (the legs are solved with the
    // pelvis moved all the way, whatever the weight).
    let pelvis_drop = (offset * contact).min(0.0);
    let (target, lock, slide) = lock_foot(
        &rig.locking,
        frame,
        (leg, pelvis_drop),
        target,
        lock_stance,
        &mut smoothing.lock,
    );
    // A leg that reaches needs the pelvis moved by its ground offset (down
    // on lower ground; up on higher, where `raise_pelvis` allows it), so
    // the leg keeps its animated shape; one that cannot reach needs it at
    // least as far down as reaching takes.
    let drop = root_drop_within(animated, leg.reach, target, up);
    let lifted = offset * contact;
    let pelvis_need = if drop < 0.0 {
        lifted.min(drop)
    } else if lifted > 0.0 {
        // Raised (`raise_pelvis`) the hip must still reach the target: on
        // a slope the sole's standoff along the ground's normal takes a
        // nearly straight leg's target off the raised line. As far up as
        // the leg reaches from there.
        let raised = animated.map(|mut joint| {
            joint.position += up * lifted;
            joint
        });
        lifted + root_drop_within(&raised, leg.reach, target, up)
    } else {
        lifted
    };
    LegReport {
        ray_start: Vec3::ZERO,
        hit,
        animated_ankle: ankle,
        ankle_target: target,
        sole_normal: normal,
        offset,
        beyond_step,
        stance,
        pelvis_need,
        error: 0.0,
        foot_control: None,
        lock,
        slide,
    }
}

/// Foot locking ([`FootLocking`]) of one leg: `target` (where the planner
/// puts the ankle this frame) held, blended back, or left as it is, and
/// `lock` updated; the target, the lock's state and the slide it takes
/// out. `animated` is the leg's pre-IK pose (its hip and reach), and how
/// far along `up` (zero or negative) the pelvis is lowered at least this
/// frame (the leg's own lower ground: its hip is that much lower).
pub(crate) fn lock_foot(
    locking: &FootLocking,
    frame: RigFrameInput,
    animated: (&LegPose, f32),
    target: Vec3,
    stance: f32,
    lock: &mut FootLock,
) -> (Vec3, LockState, f32) {
    let (placed, state, slide) = place_foot(locking, frame, animated, target, stance, lock);
    lock.placed = (state != LockState::Free).then_some(placed);
    (placed, state, slide)
}

/// [`lock_foot`] but for noting where the foot was put.
fn place_foot(
    locking: &FootLocking,
    frame: RigFrameInput,
    (leg, pelvis_drop): (&LegPose, f32),
    target: Vec3,
    stance: f32,
    lock: &mut FootLock,
) -> (Vec3, LockState, f32) {
    let animated = &leg.joints;
    if !locking.enabled || frame.teleported || !target.is_finite() {
        *lock = FootLock::FREE;
        return (target, LockState::Free, 0.0);
    }
    let up = frame.up;
    let across = |v: Vec3| across_up(up, v);
    let hip = animated[0].position;
    let length = leg.reach;
    if stance < locking.release_stance {
        lock.armed = true;
    }
    lock.turn = Quat::IDENTITY;
    if let Some(held) = lock.held {
        // Held along the ground; its height is this frame's.
        let held = across(held) + up * target.dot(up);
        let slide = across(held - target).length();
        // A leg the animation itself straightens that far may be held as
        // far (the lowered pelvis gives it the reach); measured from the
        // hip as lowered for the leg's ground (a foot put down on lower
        // ground is reached as the animated one is).
        let stretch = held.distance(hip + up * pelvis_drop);
        let most = (locking.max_stretch * length).max(animated[2].position.distance(hip));
        // The character's turn since the foot was put down, undone.
        let turn = lock.facing.map_or(Quat::IDENTITY, |facing| {
            yaw_between(up, frame.forward, facing)
        });
        // (Half the turn's angle from its `w`: a yaw's quaternion.)
        let turned_within = turn.w.abs() >= (0.5 * locking.release_turn).min(FRAC_PI_2).cos();
        // A root that stopped (into an idle, which never lifts the foot)
        // has nothing to hold the foot against: after `release_time` it
        // goes back to the animation's stance.
        lock.still_for = if frame.root_moving {
            0.0
        } else {
            lock.still_for + frame.dt
        };
        let keep = stance >= locking.release_stance
            && slide <= locking.release_radius
            && stretch <= most
            && turned_within
            && lock.still_for <= locking.release_time;
        if keep {
            lock.turn = turn;
            return (held, LockState::Held, slide);
        }
        lock.held = None;
        lock.facing = None;
        lock.release = Some((held - target, turn, 0.0));
    }
    if let Some((offset, turn, since)) = lock.release {
        let since = since + frame.dt;
        if let Some(left) = release_left(locking, since) {
            lock.release = Some((offset, turn, since));
            lock.turn = Quat::IDENTITY.slerp(turn, left).normalize();
            return (target + offset * left, LockState::Releasing, 0.0);
        }
        lock.release = None;
        lock.armed = true;
    }
    if lock.armed && stance >= locking.lock_stance && frame.root_moving {
        lock.held = Some(target);
        lock.facing = Some(frame.forward);
        lock.still_for = 0.0;
        lock.armed = false;
        return (target, LockState::Held, 0.0);
    }
    (target, LockState::Free, 0.0)
}

/// What is left (1 to 0) of the blend back of a foot let go `since`
/// seconds ago; `None` once the blend has ended.
fn release_left(locking: &FootLocking, since: f32) -> Option<f32> {
    (since < locking.release_time).then(|| 1.0 - smoothstep(locking.release_time, since))
}

/// Whether the root moved enough from `last` to `now` (position and the
/// character's forward, world space) in `dt` seconds for a foot to be put
/// down ([`FootLocking::min_root_speed`], [`FootLocking::min_root_turn`]);
/// never with locking off.
pub(crate) fn root_moving(
    locking: &FootLocking,
    up: Vec3,
    last: (Vec3, Vec3),
    now: (Vec3, Vec3),
    dt: f32,
) -> bool {
    if !locking.enabled || dt <= 0.0 {
        return false;
    }
    // Moving across the ground (the usual case) is told without a root.
    let least = locking.min_root_speed * dt;
    if across_up(up, now.0 - last.0).length_squared() >= least * least {
        return true;
    }
    let flat = |v: Vec3| across_up(up, v).try_normalize();
    let turned = match (flat(last.1), flat(now.1)) {
        (Some(from), Some(to)) => from.cross(to).length().atan2(from.dot(to)),
        _ => 0.0,
    };
    turned >= locking.min_root_turn * dt
}

/// How long ago the root must have been for its motion since to count
/// (seconds): a root that shakes (a character controller's noise, a
/// millimetre a frame) moves each frame, but not over this.
pub(crate) const ROOT_WINDOW: f32 = 0.1;

/// The root as foot locking follows it: last frame's place (position and
/// the character's forward, world space) and two marks of it taken
/// [`ROOT_WINDOW`] apart, each with the seconds since (the older, once that
/// old, is what [`moving`](Self::moving) measures from besides last frame).
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub(crate) struct RootTrack {
    pub last: (Vec3, Vec3),
    pub marks: [(Vec3, Vec3, f32); 2],
}

impl RootTrack {
    /// The root first seen (or seen again after a jump) at `now`.
    pub fn new(now: (Vec3, Vec3)) -> Self {
        Self {
            last: now,
            marks: [(now.0, now.1, 0.0); 2],
        }
    }

    /// Whether the root at `now`, `dt` after last frame, moves enough for a
    /// foot to be put down: since last frame ([`root_moving`]) and since the
    /// older mark, when it is [`ROOT_WINDOW`] old, at the same speed.
    pub fn moving(&self, locking: &FootLocking, up: Vec3, now: (Vec3, Vec3), dt: f32) -> bool {
        let (position, forward, age) = self.marks[0];
        root_moving(locking, up, self.last, now, dt)
            && (age < ROOT_WINDOW || root_moving(locking, up, (position, forward), now, age + dt))
    }

    /// The track a frame (`dt`) on, the root at `now`.
    pub fn after(mut self, now: (Vec3, Vec3), dt: f32) -> Self {
        self.last = now;
        for mark in &mut self.marks {
            mark.2 += dt;
        }
        if self.marks[1].2 >= ROOT_WINDOW {
            self.marks = [self.marks[1], (now.0, now.1, 0.0)];
        }
        self
    }

    /// Every place of the track carried by `motion` (the ground's, which
    /// carries the root).
    pub fn carry(&mut self, motion: Affine3A) {
        let carry = |(position, forward): (Vec3, Vec3)| {
            (
                motion.transform_point3(position),
                motion.transform_vector3(forward),
            )
        };
        self.last = carry(self.last);
        for mark in &mut self.marks {
            let (position, forward) = carry((mark.0, mark.1));
            *mark = (position, forward, mark.2);
        }
    }
}

/// `v` laid flat: its part across `up` (unit).
fn across_up(up: Vec3, v: Vec3) -> Vec3 {
    v - up * v.dot(up)
}

/// The turn about `up` (unit) that carries `from` to `to` once both are
/// laid flat; none when either has no direction across `up`.
fn yaw_between(up: Vec3, from: Vec3, to: Vec3) -> Quat {
    let flat = |v: Vec3| across_up(up, v).try_normalize();
    match (flat(from), flat(to)) {
        // (Opposite, the arc's axis is any across `from`, which is `up`
        // only when `up` is Y: a half turn about `up` then, not a flip.)
        (Some(from), Some(to)) if from.dot(to) < -1.0 + 1e-6 => {
            Quat::from_axis_angle(up.normalize(), core::f32::consts::PI)
        }
        (Some(from), Some(to)) => Quat::from_rotation_arc(from, to),
        _ => Quat::IDENTITY,
    }
}

/// How far the pelvis moves along up: as far down as the most demanding
/// leg needs (`needs`: each leg's [`LegReport::pelvis_need`]), never up
/// unless `raise` (and then up to the least demanding leg), scaled by
/// `weight`; 0 for no legs.
pub(crate) fn pelvis_offset(needs: impl Iterator<Item = f32>, raise: bool, weight: f32) -> f32 {
    let mut lowest = f32::INFINITY;
    let mut any = false;
    for need in needs {
        lowest = lowest.min(need);
        any = true;
    }
    if !any {
        0.0
    } else if raise {
        lowest * weight
    } else {
        lowest.min(0.0) * weight
    }
}

/// The two-bone problem of one leg: its animated pose (moved with the
/// pelvis by `pelvis_shift` along up when the pelvis is its ancestor) to
/// `target`, bending in the plane the animation bends it in; a straight or
/// nearly straight leg bends its knee toward `forward` (the character's
/// forward, world space, unit), unless its knee is kept bent backward
/// ([`knee_kept_back`], `was_back` last frame's answer, returned with the
/// problem).
pub(crate) fn leg_problem(
    animated: &[JointPose; 3],
    below_pelvis: bool,
    up: Vec3,
    pelvis_shift: f32,
    target: Vec3,
    (forward, was_back): (Vec3, bool),
) -> (TwoBoneChain, bool) {
    // Moving the pelvis moves every leg below it the same way.
    let mut chain = *animated;
    if below_pelvis {
        for pose in &mut chain {
            pose.position += up * pelvis_shift;
        }
    }
    let measure = knee_off_line(&chain);
    let kept_back = knee_kept_back(measure, forward, was_back);
    let (off_line, length, axis) = if !kept_back && measure.0.dot(forward) < 0.0 {
        straighten_knee(&mut chain);
        knee_off_line(&chain)
    } else {
        measure
    };
    let across = |v: Vec3| v - axis * v.dot(axis);
    let straight = STRAIGHT_LEG * length - off_line.length();
    let off_line = if straight > 0.0 {
        off_line + across(forward) * straight
    } else {
        off_line
    };
    // The pole stands off the line to the target as the knee stood off the
    // animated line: a target well above or ahead of the animated ankle
    // (a slope, a lowered pelvis) turns the bend plane with the leg, and
    // the knee keeps its side.
    let hip = chain[0].position;
    let turn = match (target - hip).try_normalize() {
        Some(to) if axis != Vec3::ZERO => Quat::from_rotation_arc(axis, to),
        _ => Quat::IDENTITY,
    };
    let pole = 0.5 * (hip + target) + turn * off_line.normalize_or_zero() * length;
    let settings = TwoBoneSettings {
        pole: Some(pole),
        ..Default::default()
    };
    (TwoBoneChain::new(chain, target, settings), kept_back)
}

/// A solved leg with its sole turned to the ground: the foot takes its
/// animated world rotation turned by `held_turn` (a held foot's yaw kept)
/// and tilted toward `report.sole_normal`, as far as the foot is planted
/// (`stance`, times `contact`). Both are world turns. Under a scale
/// (`foot_axes`: the axes of the foot's parent over its rotation,
/// [`WorldPose::axes_over`], animated and solved) a world turn of the
/// rotations is not one of the foot: the turns are taken into the
/// rotations' terms ([`axes_rotation`]; a mirror turns them the other way,
/// and a scale below the hip changes with the solve), and then the sole,
/// flat in the animation, is laid on the ground (a plane's normal `n` is
/// the rotations' `C^T n`).
///
/// [`WorldPose::axes_over`]: crate::hierarchy::WorldPose::axes_over
pub(crate) fn tilt_sole(
    solved: &[JointPose; 3],
    report: &LegReport,
    contact: f32,
    up: Vec3,
    (held_turn, animated_foot_rotation): (Quat, Quat),
    foot_axes: Option<[Mat3A; 2]>,
) -> [JointPose; 3] {
    let mut chain = *solved;
    let tilt = Quat::from_rotation_arc(up, report.sole_normal);
    let tilt = Quat::IDENTITY.slerp(tilt, report.stance * contact);
    let foot_turn = match foot_axes {
        None => tilt * (held_turn * animated_foot_rotation) * chain[2].rotation.inverse(),
        Some([animated, solved]) => {
            let (from, to) = match (axes_rotation(animated), axes_rotation(solved)) {
                (Some(from), Some(to)) => (from, to),
                // Flattened axes (such a leg is not finite, and refused).
                _ => (Quat::IDENTITY, Quat::IDENTITY),
            };
            let turn = to.inverse() * (tilt * held_turn) * from;
            let normal_in = |axes: Mat3A, normal: Vec3| {
                Vec3::from(axes.transpose() * Vec3A::from(normal)).try_normalize()
            };
            let settle = match (normal_in(animated, up), normal_in(solved, tilt * up)) {
                (Some(flat), Some(tilted)) => Quat::from_rotation_arc(turn * flat, tilted),
                _ => Quat::IDENTITY,
            };
            settle * turn * animated_foot_rotation * chain[2].rotation.inverse()
        }
    };
    rotate_joint(&mut chain, 2, foot_turn);
    chain
}

/// `0` at and below 0, `1` at and above `edge`, smooth in between.
pub(crate) fn smoothstep(edge: f32, x: f32) -> f32 {
    if edge <= 0.0 {
        return if x > 0.0 { 1.0 } else { 0.0 };
    }
    let t = (x / edge).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `normal`, turned back toward `up` so it leans at most `max_tilt`.
pub(crate) fn limit_tilt(up: Vec3, normal: Vec3, max_tilt: f32) -> Vec3 {
    let angle = up.angle_between(normal);
    if angle <= max_tilt || angle < 1e-6 {
        return normal;
    }
    let axis = up.cross(normal).try_normalize().unwrap_or(Vec3::X);
    Quat::from_axis_angle(axis, max_tilt.max(0.0)) * up
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A half turn of the character about an up that is not Y (Z up) turns
    /// a held foot about that up: the arc between opposite directions has
    /// any axis across them, and it flipped the foot over (about X).
    #[test]
    fn a_half_turn_about_another_up_keeps_the_foot_upright() {
        for forward in [Vec3::X, Vec3::Y, Vec3::new(0.6, 0.8, 0.0)] {
            let turn = yaw_between(Vec3::Z, forward, -forward);
            assert!(
                (turn * Vec3::Z).abs_diff_eq(Vec3::Z, 1e-6),
                "{forward}: {turn:?}"
            );
            assert!(
                (turn * forward).abs_diff_eq(-forward, 1e-6),
                "{forward}: {turn:?}"
            );
        }
    }

    const FRAME: RigFrameInput = RigFrameInput {
        up: Vec3::Y,
        floor: 0.0,
        dt: 1.0 / 60.0,
        teleported: false,
        forward: Vec3::Z,
        root_moving: true,
    };

    /// A straight leg standing on the floor, ankle `foot_height` up.
    fn standing_leg(foot_height: f32) -> [JointPose; 3] {
        [0.9, 0.45, foot_height]
            .map(|y| JointPose::new(Vec3::new(0.0, y, 0.0), Quat::IDENTITY, Quat::IDENTITY))
    }

    fn standing(foot_height: f32) -> LegPose {
        LegPose::two_segment(standing_leg(foot_height))
    }

    fn hit_at(height: f32, normal: Vec3) -> Option<GroundHit> {
        Some(GroundHit::new(Vec3::new(0.0, height, 0.0), normal))
    }

    #[test]
    fn smoothstep_with_a_zero_edge_is_a_step() {
        assert_eq!(smoothstep(0.0, 0.0), 0.0);
        assert_eq!(smoothstep(0.0, 1e-6), 1.0);
        assert_eq!(smoothstep(-1.0, 0.5), 1.0);
        assert_eq!(smoothstep(0.1, 0.05), 0.5);
    }

    #[test]
    fn tilt_is_limited_and_degenerate_normals_are_safe() {
        // Within the limit: unchanged.
        let normal = Vec3::new(0.0, 1.0, 0.2).normalize();
        assert_eq!(limit_tilt(Vec3::Y, normal, 0.5), normal);
        // Beyond it: on the limit's boundary.
        let steep = Vec3::new(1.0, 0.2, 0.0).normalize();
        let limited = limit_tilt(Vec3::Y, steep, 0.3);
        assert!((limited.angle_between(Vec3::Y) - 0.3).abs() < 1e-5);
        // Upside down (no plane to turn in): a fixed axis, still finite.
        let flipped = limit_tilt(Vec3::Y, -Vec3::Y, 0.3);
        assert!(flipped.is_finite() && (flipped.angle_between(Vec3::Y) - 0.3).abs() < 1e-5);
        // A negative limit tilts nothing.
        assert!(limit_tilt(Vec3::Y, steep, -1.0).abs_diff_eq(Vec3::Y, 1e-6));
    }

    #[test]
    fn no_hit_eases_the_offset_and_the_contact_back() {
        let rig = FootPlanting::scaled(0.9);
        let mut smoothing = LegSmoothing {
            ground_height: Some(0.2),
            contact: 1.0,
            ..LegSmoothing::default()
        };
        let report = plan_leg(&rig, FRAME, 0.08, &standing(0.08), None, &mut smoothing);
        assert!(report.offset > 0.0 && report.offset < 0.2, "{report:?}");
        assert!(smoothing.contact < 1.0 && smoothing.contact > 0.0);
        assert_eq!(report.sole_normal, Vec3::Y);
    }

    #[test]
    fn a_teleport_takes_the_ground_at_once() {
        let rig = FootPlanting::scaled(0.9);
        let mut smoothing = LegSmoothing {
            ground_height: Some(-0.3),
            contact: 0.0,
            ..LegSmoothing::default()
        };
        let frame = RigFrameInput {
            teleported: true,
            ..FRAME
        };
        let report = plan_leg(
            &rig,
            frame,
            0.08,
            &standing(0.08),
            hit_at(0.1, Vec3::Y),
            &mut smoothing,
        );
        assert!((smoothing.ground_height.unwrap() - 0.1).abs() < 1e-6);
        assert_eq!(smoothing.contact, 1.0);
        assert!((report.ankle_target.y - 0.18).abs() < 1e-6, "{report:?}");
    }

    /// A foot standing a kilometre from the origin, its rig's `up` then
    /// turning a hundredth of a radian (walking on round a planet): the
    /// ground under it stays where it is. Before, the smoothed ground
    /// height, measured along last frame's up, was taken along this
    /// one's: 10 m off, the foot lifted by the step limit.
    #[test]
    fn a_turn_of_up_far_from_the_origin_keeps_the_ground_under_the_foot() {
        let rig = FootPlanting::scaled(0.9);
        let at = Vec3::new(1000.0, 0.0, 0.0);
        let leg_at = |turn: Quat| {
            LegPose::two_segment(
                standing_leg(0.08)
                    .map(|joint| JointPose::new(at + turn * joint.position, turn, turn)),
            )
        };
        let mut smoothing = LegSmoothing::default();
        for _ in 0..30 {
            let frame = RigFrameInput {
                floor: at.dot(Vec3::Y),
                ..FRAME
            };
            let hit = Some(GroundHit::new(at, Vec3::Y));
            plan_leg(
                &rig,
                frame,
                0.08,
                &leg_at(Quat::IDENTITY),
                hit,
                &mut smoothing,
            );
        }
        let turn = Quat::from_rotation_z(0.01);
        let up = turn * Vec3::Y;
        let frame = RigFrameInput {
            up,
            floor: at.dot(up),
            ..FRAME
        };
        let hit = Some(GroundHit::new(at, up));
        let report = plan_leg(&rig, frame, 0.08, &leg_at(turn), hit, &mut smoothing);
        assert!(report.offset.abs() < 1e-3, "{report:?}");
    }

    #[test]
    fn ground_beyond_the_step_limits_is_clamped() {
        let rig = FootPlanting::scaled(0.9);
        let frame = RigFrameInput {
            teleported: true,
            ..FRAME
        };
        for (height, limit) in [(5.0, rig.max_step_up), (-5.0, -rig.max_step_down)] {
            let mut smoothing = LegSmoothing::default();
            let report = plan_leg(
                &rig,
                frame,
                0.08,
                &standing(0.08),
                hit_at(height, Vec3::Y),
                &mut smoothing,
            );
            assert_eq!(report.offset, limit);
            assert!(report.beyond_step, "{report:?}");
        }
        // Within the limits, the foot is on the ground.
        let mut smoothing = LegSmoothing::default();
        let within = hit_at(0.9 * rig.max_step_up, Vec3::Y);
        let report = plan_leg(&rig, frame, 0.08, &standing(0.08), within, &mut smoothing);
        assert!(!report.beyond_step, "{report:?}");
    }

    #[test]
    fn a_swing_foot_follows_a_rising_slope_within_a_frame_and_eases_onto_a_step() {
        let rig = FootPlanting::scaled(0.9);
        let mut leg = standing_leg(0.08);
        leg[2].position.y = 0.08 + 2.0 * rig.swing_height;
        let dt = FRAME.dt;
        // The ground under the foot rises 4 mm a frame (a swing foot moving
        // forward over a slope): the smoothed ground trails it by at most
        // that, where smoothing alone trailed it by 15 mm.
        let rise = 0.004;
        let mut smoothing = LegSmoothing::default();
        let mut lag = 0.0f32;
        for frame in 0..30 {
            let ground = rise * frame as f32;
            plan_leg(
                &rig,
                FRAME,
                0.08,
                &LegPose::two_segment(leg),
                hit_at(ground, Vec3::Y),
                &mut smoothing,
            );
            lag = lag.max(ground - smoothing.ground_height.unwrap());
        }
        assert!(lag <= rise + 1e-6, "trails the slope by {lag}");
        // A 20 cm step is eased in: a frame closes at most the larger of
        // the smoothing's share and `swing_height * smoothing` per second.
        let mut smoothing = LegSmoothing::default();
        plan_leg(
            &rig,
            FRAME,
            0.08,
            &LegPose::two_segment(leg),
            hit_at(0.0, Vec3::Y),
            &mut smoothing,
        );
        plan_leg(
            &rig,
            FRAME,
            0.08,
            &LegPose::two_segment(leg),
            hit_at(0.2, Vec3::Y),
            &mut smoothing,
        );
        let step = smoothing.ground_height.unwrap();
        let least = rig.swing_height * rig.smoothing * dt;
        assert!(step > 0.0 && step < 0.2 * 0.5, "{step}");
        assert!(step >= least - 1e-6);
    }

    #[test]
    fn a_foot_in_swing_is_not_planted() {
        let rig = FootPlanting::scaled(0.9);
        let mut leg = standing_leg(0.08);
        leg[2].position.y = 0.08 + 2.0 * rig.swing_height;
        let mut smoothing = LegSmoothing::default();
        let report = plan_leg(
            &rig,
            FRAME,
            0.08,
            &LegPose::two_segment(leg),
            hit_at(0.0, Vec3::X),
            &mut smoothing,
        );
        assert_eq!(report.stance, 0.0);
    }

    #[test]
    fn the_pelvis_offset_of_no_legs_is_zero_and_it_rises_only_when_asked() {
        assert_eq!(pelvis_offset([].into_iter(), false, 1.0), 0.0);
        assert_eq!(pelvis_offset([].into_iter(), true, 1.0), 0.0);
        assert_eq!(pelvis_offset([0.1, 0.2].into_iter(), false, 1.0), 0.0);
        assert_eq!(pelvis_offset([0.1, 0.2].into_iter(), true, 1.0), 0.1);
        assert_eq!(pelvis_offset([0.1, -0.2].into_iter(), false, 0.5), -0.1);
    }

    /// `leg`'s problem toward a target 0.1 up, the pelvis lowered 5 cm,
    /// and the direction its knee is sent (horizontal, unit).
    fn knee_direction(leg: &[JointPose; 3], below_pelvis: bool) -> (TwoBoneChain, Vec3) {
        let (problem, _) = leg_problem(
            leg,
            below_pelvis,
            Vec3::Y,
            -0.05,
            Vec3::Y * 0.1,
            (Vec3::Z, false),
        );
        let pole = problem.settings.pole.unwrap() - problem.joints[1].position;
        (problem, pole.reject_from(Vec3::Y).normalize())
    }

    #[test]
    fn a_straight_leg_still_gives_a_finite_problem() {
        let (problem, knee) = knee_direction(&standing_leg(0.08), true);
        assert!(problem.joints.iter().all(|pose| pose.position.is_finite()));
        assert!((problem.joints[0].position.y - 0.85).abs() < 1e-6);
        // The straight leg's knee bends forward.
        assert!(knee.abs_diff_eq(Vec3::Z, 1e-6), "{knee}");
        // Not below the pelvis: the leg does not move with it.
        let (problem, _) = knee_direction(&standing_leg(0.08), false);
        assert_eq!(problem.joints[0].position.y, 0.9);
    }

    /// A knee locked a little behind the hip-ankle line (0.1 % to 1.9 %
    /// of the leg), the foot lifted 12 cm: the knee bends forward, the
    /// thigh bent, not turned half a turn about the line. (Before, below
    /// 1 % the leg kept its backward bend and was turned round to the
    /// forward pole; above, the knee bent backward.)
    #[test]
    fn a_locked_knee_bends_forward_without_a_half_turn() {
        use crate::solvers::{rotation_angle_between, solve_two_bone};
        for behind in [0.0008, 0.005, 0.012, 0.0155] {
            let mut leg = standing_leg(0.08);
            leg[1].position.z = -behind;
            let target = Vec3::new(0.0, 0.2, 0.02);
            let (problem, _) = leg_problem(&leg, false, Vec3::Y, 0.0, target, (Vec3::Z, false));
            let mut solved = problem.joints;
            let report = solve_two_bone(&mut solved, target, &problem.settings);
            assert!(report.error < 1e-5, "{behind}: {report:?}");
            let (off_line, _, _) = knee_off_line(&solved);
            assert!(off_line.z > 0.01, "{behind}: the knee bends backward");
            let turn = rotation_angle_between(solved[0].rotation, leg[0].rotation);
            assert!(turn < 1.0, "{behind}: the thigh turned {turn} rad");
        }
    }

    /// A knee behind the hip-ankle line is kept bent backward from 2 % of
    /// the leg on, and once it was, down to 1 %: between, last frame's side
    /// (a knee about 2 % behind does not change sides frame after frame);
    /// kept, it is solved bent backward, not turned round.
    #[test]
    fn a_knee_behind_its_line_keeps_its_side_within_the_band() {
        use crate::solvers::{rotation_angle_between, solve_two_bone};
        let length = 0.9;
        for (behind, was_back, kept) in [
            (0.008, true, false),
            (0.015, false, false),
            (0.015, true, true),
            (0.025, false, true),
            (-0.015, true, false),
        ] {
            let mut leg = standing_leg(0.08);
            leg[1].position.z = -behind * length;
            let target = Vec3::new(0.0, 0.2, 0.02);
            let (problem, kept_back) =
                leg_problem(&leg, false, Vec3::Y, 0.0, target, (Vec3::Z, was_back));
            assert_eq!(kept_back, kept, "{behind} behind, was back {was_back}");
            let mut solved = problem.joints;
            let report = solve_two_bone(&mut solved, target, &problem.settings);
            assert!(report.error < 1e-5, "{behind}: {report:?}");
            let (off_line, _, _) = knee_off_line(&solved);
            assert_eq!(off_line.z < 0.0, kept, "{behind}: the knee's side");
            let turn = rotation_angle_between(solved[0].rotation, leg[0].rotation);
            assert!(turn < 1.0, "{behind}: the thigh turned {turn} rad");
        }
    }

    #[test]
    fn a_leg_bent_sideways_keeps_its_own_plane() {
        let mut leg = standing_leg(0.08);
        leg[1].position.x = 0.1;
        let (_, knee) = knee_direction(&leg, false);
        assert!(knee.abs_diff_eq(Vec3::X, 1e-6), "{knee}");
    }

    #[test]
    fn a_swing_foot_keeps_its_animated_rotation() {
        let leg = standing_leg(0.08);
        let report = LegReport {
            sole_normal: Vec3::new(0.3, 1.0, 0.0).normalize(),
            stance: 0.0,
            ..Default::default()
        };
        let animated = Quat::from_rotation_y(0.4);
        let tilted = tilt_sole(
            &leg,
            &report,
            1.0,
            Vec3::Y,
            (Quat::IDENTITY, animated),
            None,
        );
        assert!(tilted[2].rotation.angle_between(animated) < 1e-5);
        // In stance, the sole's up is the ground's normal.
        let report = LegReport {
            stance: 1.0,
            ..report
        };
        let tilted = tilt_sole(
            &leg,
            &report,
            1.0,
            Vec3::Y,
            (Quat::IDENTITY, Quat::IDENTITY),
            None,
        );
        assert!((tilted[2].rotation * Vec3::Y).abs_diff_eq(report.sole_normal, 1e-5));
    }

    /// Under a leg's frame scaled (1, 1.2, 0.9), or mirrored, the planted
    /// sole's plane (normal `C^-T (r Y)` for axes `C`, rotation `r`), flat
    /// in the animation, lies on the ground; flattened axes leave the foot
    /// finite.
    #[test]
    fn a_sole_under_scaled_axes_lies_on_the_ground() {
        let leg = standing_leg(0.08);
        let report = LegReport {
            sole_normal: Vec3::new(0.3, 1.0, 0.2).normalize(),
            stance: 1.0,
            ..Default::default()
        };
        let held = Quat::from_rotation_y(0.3);
        for axes in [
            Mat3A::from_diagonal(Vec3::new(1.0, 1.2, 0.9)),
            Mat3A::from_diagonal(Vec3::new(-1.0, 1.0, 1.0)),
            Mat3A::from_quat(Quat::from_rotation_x(0.5))
                * Mat3A::from_diagonal(Vec3::new(1.0, 1.2, -0.9)),
        ] {
            // The animated foot flat: its sole's normal up.
            let flat = Vec3::from(axes.transpose() * Vec3A::Y).normalize();
            let tilted = tilt_sole(
                &leg,
                &report,
                1.0,
                Vec3::Y,
                (held, Quat::from_rotation_arc(Vec3::Y, flat)),
                Some([axes; 2]),
            );
            let normal = axes.inverse().transpose() * Vec3A::from(tilted[2].rotation * Vec3::Y);
            let normal = Vec3::from(normal).normalize();
            assert!(
                normal.abs_diff_eq(report.sole_normal, 1e-5),
                "{axes}: {normal}"
            );
        }
        let tilted = tilt_sole(
            &leg,
            &report,
            1.0,
            Vec3::Y,
            (held, Quat::IDENTITY),
            Some([Mat3A::ZERO; 2]),
        );
        assert!(tilted.iter().all(JointPose::is_finite));
    }

    fn locking() -> FootLocking {
        FootLocking::on(0.9)
    }

    /// A standing leg whose foot was just put down (held) at its ankle.
    fn held_foot() -> (LegPose, FootLock, Vec3) {
        let leg = standing(0.08);
        let mut lock = FootLock::FREE;
        let down = Vec3::new(0.0, 0.08, 0.0);
        let (_, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), down, 1.0, &mut lock);
        assert_eq!(state, LockState::Held);
        (leg, lock, down)
    }

    #[test]
    fn a_foot_with_no_ground_under_it_is_let_go_and_not_put_down() {
        let rig = FootPlanting::scaled(0.9);
        let leg = standing(0.08);
        let mut smoothing = LegSmoothing::default();
        let mut plan = |hit| plan_leg(&rig, FRAME, 0.08, &leg, hit, &mut smoothing).lock;
        assert_eq!(plan(hit_at(0.0, Vec3::Y)), LockState::Held);
        // The ground goes: held through a ray or two that miss, then let
        // go, blending back.
        let grace = (GROUND_MISS_GRACE / FRAME.dt).floor() as usize;
        for _ in 0..grace {
            assert_eq!(plan(None), LockState::Held);
        }
        assert_eq!(plan(None), LockState::Releasing);
        while plan(None) == LockState::Releasing {}
        // Still none: not put down again.
        assert_eq!(plan(None), LockState::Free);
        // The ground is back: held again.
        assert_eq!(plan(hit_at(0.0, Vec3::Y)), LockState::Held);
    }

    #[test]
    fn a_foot_in_stance_is_held_then_let_go_when_lifted() {
        let leg = standing(0.08);
        let mut lock = FootLock::FREE;
        let down = Vec3::new(0.0, 0.08, 0.0);
        let (at, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), down, 1.0, &mut lock);
        assert_eq!((at, state), (down, LockState::Held));
        // The animation slides it back 5 cm: held where it touched down.
        let slid = down - Vec3::Z * 0.05;
        let (at, state, slide) = lock_foot(&locking(), FRAME, (&leg, 0.0), slid, 1.0, &mut lock);
        assert_eq!((at, state), (down, LockState::Held));
        assert!((slide - 0.05).abs() < 1e-6);
        // Lifted: let go, blending from where it was held.
        let (at, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), slid, 0.0, &mut lock);
        assert_eq!(state, LockState::Releasing);
        assert!(at.z < 0.0 && at.z > -0.05, "{at}");
    }

    #[test]
    fn a_foot_let_go_is_where_its_ray_was_told_it_would_be() {
        // The system casts a releasing foot's ray at the animated target
        // plus `release_offset_after`: that must be where the plan puts it.
        let (leg, mut lock, down) = held_foot();
        let mut target = down - Vec3::Z * 0.05;
        lock_foot(&locking(), FRAME, (&leg, 0.0), target, 0.0, &mut lock);
        let mut frames = 0;
        while let Some(offset) = lock.release_offset_after(&locking(), FRAME.dt) {
            target += Vec3::Z * 0.02;
            let (at, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), target, 0.0, &mut lock);
            assert_eq!(state, LockState::Releasing);
            assert!(
                at.abs_diff_eq(target + offset, 1e-6),
                "{at} {target} {offset}"
            );
            frames += 1;
        }
        assert!(frames > 2, "the blend back lasted {frames} frames");
        // The blend over, the foot is the animation's.
        let (at, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), target, 0.0, &mut lock);
        assert_eq!((at, state), (target, LockState::Free));
        assert_eq!(lock.release_offset_after(&locking(), FRAME.dt), None);
    }

    #[test]
    fn only_a_root_that_moves_or_turns_puts_feet_down() {
        let locking = locking();
        let dt = FRAME.dt;
        let moving = |from, to, dt| root_moving(&locking, Vec3::Y, from, to, dt);
        let at = |z: f32, forward: Vec3| (Vec3::new(0.0, 0.3, z), forward);
        let still = at(1.0, Vec3::Z);
        assert!(!moving(still, still, dt));
        // Up and down (a bob, a lift) is not moving across the ground.
        assert!(!moving(still, (still.0 + Vec3::Y * 0.5, Vec3::Z), dt));
        let speed = |v: f32| at(1.0 + v * dt, Vec3::Z);
        let turned = |rate: f32| at(1.0, Quat::from_rotation_y(rate * dt) * Vec3::Z);
        for (just_under, just_over) in [
            (
                speed(0.9 * locking.min_root_speed),
                speed(1.1 * locking.min_root_speed),
            ),
            (
                turned(0.9 * locking.min_root_turn),
                turned(1.1 * locking.min_root_turn),
            ),
        ] {
            assert!(!moving(still, just_under, dt));
            assert!(moving(still, just_over, dt));
        }
        // No time passed (a paused app); a forward along up has no yaw.
        assert!(!moving(still, speed(10.0), 0.0));
        assert!(!moving(at(1.0, Vec3::Y), at(1.0, Vec3::Z), dt));
        let always = FootLocking {
            min_root_speed: 0.0,
            min_root_turn: 0.0,
            ..locking
        };
        assert!(root_moving(&always, Vec3::Y, still, still, dt));
        // Locking off: never.
        let off = FootLocking::off(0.9);
        assert!(!root_moving(&off, Vec3::Y, still, speed(10.0), dt));
    }

    #[test]
    fn a_root_that_shakes_in_place_is_not_moving() {
        let locking = locking();
        let dt = FRAME.dt;
        let at = |x: f32, z: f32| (Vec3::new(x, 0.3, z), Vec3::Z);
        let mut track = RootTrack::new(at(0.0, 0.0));
        let mut moving_frames = 0;
        for frame in 1..60 {
            // 1 mm each way, each frame: 2 mm a frame, far over
            // `min_root_speed * dt` (0.75 mm), none over a window.
            let now = at(if frame % 2 == 0 { 0.001 } else { -0.001 }, 0.0);
            assert!(root_moving(&locking, Vec3::Y, track.last, now, dt));
            moving_frames += usize::from(track.moving(&locking, Vec3::Y, now, dt));
            track = track.after(now, dt);
        }
        // Only before the first window has passed.
        assert!(moving_frames <= 6, "{moving_frames} frames moving");
        // A walk from there is moving from its first frame.
        let mut walked = 0.0;
        for _ in 0..30 {
            walked += 1.0 * dt;
            let now = at(0.0, walked);
            assert!(track.moving(&locking, Vec3::Y, now, dt), "{walked} m");
            track = track.after(now, dt);
        }
        // And stopped, not moving from the frame it stops.
        assert!(!track.moving(&locking, Vec3::Y, at(0.0, walked), dt));
    }

    #[test]
    fn a_root_standing_still_puts_no_foot_down() {
        let leg = standing(0.08);
        let mut lock = FootLock::FREE;
        let still = RigFrameInput {
            root_moving: false,
            ..FRAME
        };
        let down = Vec3::new(0.0, 0.08, 0.0);
        let (at, state, _) = lock_foot(&locking(), still, (&leg, 0.0), down, 1.0, &mut lock);
        assert_eq!((at, state), (down, LockState::Free));
        // A foot held when the root stops stays held, for `release_time`;
        // then it is let go (the root stopped into an idle, say).
        let (_, mut lock, down) = held_foot();
        let slid = down - Vec3::Z * 0.05;
        let frames = (locking().release_time / still.dt) as usize;
        for _ in 0..frames {
            let (at, state, _) = lock_foot(&locking(), still, (&leg, 0.0), slid, 1.0, &mut lock);
            assert_eq!((at, state), (down, LockState::Held));
        }
        for _ in 0..2 {
            lock_foot(&locking(), still, (&leg, 0.0), slid, 1.0, &mut lock);
        }
        let (_, state, _) = lock_foot(&locking(), still, (&leg, 0.0), slid, 1.0, &mut lock);
        assert_eq!(state, LockState::Releasing);
    }

    /// A leg of three segments reaches through its hock (which
    /// straightens with the rest): a foot held 0.86 from the hip stays
    /// held, beyond the 0.83 that `max_stretch` allows hip, knee and ankle
    /// alone (before, the leg's length left the hock out, and the foot
    /// was let go early).
    #[test]
    fn a_leg_of_three_segments_is_held_as_far_as_its_hock_lets_it_reach() {
        let joint =
            |y: f32, z: f32| JointPose::new(Vec3::new(0.0, y, z), Quat::IDENTITY, Quat::IDENTITY);
        let joints = [joint(0.9, 0.0), joint(0.6, 0.1), joint(0.08, 0.0)];
        let hock = Vec3::new(0.0, 0.35, -0.05);
        let held_after_a_drop = |leg: LegPose| {
            let mut lock = FootLock::FREE;
            let down = Vec3::new(0.0, 0.08, 0.0);
            let (_, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), down, 1.0, &mut lock);
            assert_eq!(state, LockState::Held);
            // The ground 4 cm lower under the held foot: 0.86 from the hip.
            let lower = Vec3::new(0.0, 0.04, 0.0);
            lock_foot(&locking(), FRAME, (&leg, 0.0), lower, 1.0, &mut lock).1
        };
        assert!((LegPose::with_hock(joints, hock).reach - 0.882).abs() < 1e-3);
        assert_eq!(
            held_after_a_drop(LegPose::with_hock(joints, hock)),
            LockState::Held
        );
        assert_eq!(
            held_after_a_drop(LegPose::two_segment(joints)),
            LockState::Releasing
        );
        // The pelvis lowered with the ground (the leg's own need): the
        // two-segment leg reaches the lower foot, and it stays held.
        let leg = LegPose::two_segment(joints);
        let mut lock = FootLock::FREE;
        let down = Vec3::new(0.0, 0.08, 0.0);
        lock_foot(&locking(), FRAME, (&leg, 0.0), down, 1.0, &mut lock);
        let lower = Vec3::new(0.0, 0.04, 0.0);
        let (_, state, _) = lock_foot(&locking(), FRAME, (&leg, -0.04), lower, 1.0, &mut lock);
        assert_eq!(state, LockState::Held);
    }

    #[test]
    fn a_held_foot_too_far_from_the_animation_is_let_go() {
        let (leg, mut lock, down) = held_foot();
        let far = down + Vec3::X * (locking().release_radius + 0.01);
        let (_, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), far, 1.0, &mut lock);
        assert_eq!(state, LockState::Releasing);
    }

    #[test]
    fn a_teleport_or_locking_off_frees_the_foot_at_once() {
        let (leg, mut lock, down) = held_foot();
        let jumped = RigFrameInput {
            teleported: true,
            ..FRAME
        };
        let away = down + Vec3::Z * 3.0;
        let (at, state, _) = lock_foot(&locking(), jumped, (&leg, 0.0), away, 1.0, &mut lock);
        assert_eq!((at, state), (away, LockState::Free));
        let off = FootLocking::off(0.9);
        let (at, state, _) = lock_foot(&off, FRAME, (&leg, 0.0), away, 1.0, &mut lock);
        assert_eq!((at, state), (away, LockState::Free));
    }

    #[test]
    fn a_non_finite_target_is_never_held() {
        let leg = standing(0.08);
        let mut lock = FootLock::FREE;
        let nan = Vec3::new(f32::NAN, 0.0, 0.0);
        let (_, state, _) = lock_foot(&locking(), FRAME, (&leg, 0.0), nan, 1.0, &mut lock);
        assert_eq!(state, LockState::Free);
        assert_eq!(lock, FootLock::FREE);
    }

    #[test]
    fn a_held_foot_keeps_its_yaw_while_the_character_turns() {
        let (leg, mut lock, down) = held_foot();
        assert_eq!(lock.turn, Quat::IDENTITY);
        // The character turns 30 degrees left: the held foot is turned back.
        let turned = RigFrameInput {
            forward: Quat::from_rotation_y(30f32.to_radians()) * Vec3::Z,
            ..FRAME
        };
        let (_, state, _) = lock_foot(&locking(), turned, (&leg, 0.0), down, 1.0, &mut lock);
        assert_eq!(state, LockState::Held);
        let back = lock.turn * turned.forward;
        assert!(back.abs_diff_eq(Vec3::Z, 1e-5), "{back}");
    }
}
