//! The aim's exact look rotation, written once over a number type
//! ([`Real`]: `f32` for one joint, [`Lanes`](super::lanes::Lanes) or,
//! compiled for AVX2, `Avx2Lanes` for eight side by side), so
//! that the batched aim ([`super::solve_aim_many`]) gives the one-joint
//! solve's bits: both run this code, only the number type differs.
//!
//! A look is built from two frames rather than turned toward the target
//! step by step: in the bone's frame, the point of its ray (an eye, a
//! muzzle) at the target's distance from the joint, with the bone's up
//! axis made perpendicular to it; in the world, the direction from the
//! joint to the target, with the roll's reference (the world's up, or the
//! animated up axis) made perpendicular to it. The rotation that takes the
//! first frame onto the second puts the target on the ray exactly and
//! keeps the up axis toward the reference, with one square root per
//! frame and no trigonometry. It is the same rotation as a turret turn
//! (a yaw about the up axis, then a pitch), an offset correction and a
//! roll about the line to the target, in a third of the operations.
//!
//! Where a frame has no direction (the target near the roll reference's
//! axis, where turret turns blend into a shortest arc; a ray that cannot
//! reach the target) the look says so and the caller takes the general,
//! step-by-step path.

use bevy::math::{Quat, Vec3A, Vec4};
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

use super::lanes::{LaneFloat, LaneMask, LaneVec3};

/// The numbers a look works in: `f32` (one joint),
/// [`Lanes`](super::lanes::Lanes) or `Avx2Lanes` (eight).
/// Every operation is a correctly rounded IEEE one, so both types give
/// the same bits lane for lane.
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// One yes or no (per lane).
    type Mask: Copy
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;
    fn splat(value: f32) -> Self;
    fn sqrt(self) -> Self;
    /// `f32::max` (per lane).
    fn max(self, other: Self) -> Self;
    fn gt(self, other: Self) -> Self::Mask;
    fn ge(self, other: Self) -> Self::Mask;
    fn lt(self, other: Self) -> Self::Mask;
    fn eq(self, other: Self) -> Self::Mask;
    /// `yes` where `mask` is set, `no` elsewhere.
    fn select(mask: Self::Mask, yes: Self, no: Self) -> Self;
    /// A vector of these numbers ([`Vector`]).
    type V: Vector<Self>;
}

impl Real for f32 {
    type Mask = bool;
    type V = Vec3A;
    #[inline(always)]
    fn splat(value: f32) -> Self {
        value
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f32::max(self, other)
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn ge(self, other: Self) -> bool {
        self >= other
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn eq(self, other: Self) -> bool {
        self == other
    }
    #[inline(always)]
    fn select(mask: bool, yes: Self, no: Self) -> Self {
        if mask { yes } else { no }
    }
}

/// Lane types ([`Lanes`](super::lanes::Lanes), or `Avx2Lanes` compiled
/// for AVX2): eight numbers side by side.
impl<L: LaneFloat> Real for L {
    type Mask = L::Mask;
    type V = LaneVec3<L>;
    #[inline(always)]
    fn splat(value: f32) -> Self {
        LaneFloat::splat(value)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        LaneFloat::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        LaneFloat::max(self, other)
    }
    #[inline(always)]
    fn gt(self, other: Self) -> L::Mask {
        LaneFloat::gt(self, other)
    }
    #[inline(always)]
    fn ge(self, other: Self) -> L::Mask {
        LaneFloat::ge(self, other)
    }
    #[inline(always)]
    fn lt(self, other: Self) -> L::Mask {
        LaneFloat::lt(self, other)
    }
    #[inline(always)]
    fn eq(self, other: Self) -> L::Mask {
        LaneFloat::equal_to(self, other)
    }
    #[inline(always)]
    fn select(mask: L::Mask, yes: Self, no: Self) -> Self {
        mask.select(yes, no)
    }
}

/// A vector of [`Real`]s: glam's `Vec3A` for one joint, [`LaneVec3`] for
/// eight. On x86 `Vec3A`'s SSE2 lanes are the same IEEE
/// operations as `LaneVec3`'s components, its `dot` summed `(x x + y y) + z z`
/// and its `cross` of the same products and differences, so the bits are
/// the same; the one-joint solve takes about a quarter fewer instructions
/// than in scalar `f32` code, which LLVM packed into registers with
/// shuffles (BENCHMARKS.md, twenty-sixth session).
pub(crate) trait Vector<T: Real>: Copy + core::fmt::Debug {
    fn new(x: T, y: T, z: T) -> Self;
    fn x(self) -> T;
    fn y(self) -> T;
    fn z(self) -> T;
    fn dot(self, other: Self) -> T;
    fn cross(self, other: Self) -> Self;
    fn scale(self, by: T) -> Self;
    /// Each component divided by `by`.
    fn divided(self, by: T) -> Self;
    fn plus(self, other: Self) -> Self;
    fn minus(self, other: Self) -> Self;
    /// `yes` where `mask` is set, `no` elsewhere.
    fn select(mask: T::Mask, yes: Self, no: Self) -> Self;

    /// `self` over its length.
    #[inline(always)]
    fn normalized(self) -> Self {
        self.scale(T::splat(1.0) / self.dot(self).sqrt())
    }
}

impl Vector<f32> for Vec3A {
    #[inline(always)]
    fn new(x: f32, y: f32, z: f32) -> Self {
        // (Not `Vec3A::new`, which copies `z` into the unused lane.)
        Vec3A::from_vec4(Vec4::new(x, y, z, 0.0))
    }
    #[inline(always)]
    fn x(self) -> f32 {
        self.x
    }
    #[inline(always)]
    fn y(self) -> f32 {
        self.y
    }
    #[inline(always)]
    fn z(self) -> f32 {
        self.z
    }
    #[inline(always)]
    fn dot(self, other: Self) -> f32 {
        Vec3A::dot(self, other)
    }
    #[inline(always)]
    fn cross(self, other: Self) -> Self {
        Vec3A::cross(self, other)
    }
    #[inline(always)]
    fn scale(self, by: f32) -> Self {
        self * by
    }
    #[inline(always)]
    fn divided(self, by: f32) -> Self {
        self / by
    }
    #[inline(always)]
    fn plus(self, other: Self) -> Self {
        self + other
    }
    #[inline(always)]
    fn minus(self, other: Self) -> Self {
        self - other
    }
    #[inline(always)]
    fn select(mask: bool, yes: Self, no: Self) -> Self {
        if mask { yes } else { no }
    }
}

/// The lanes' vector: the same operations, in the same order.
impl<L: LaneFloat> Vector<L> for LaneVec3<L> {
    #[inline(always)]
    fn new(x: L, y: L, z: L) -> Self {
        Self { x, y, z }
    }
    #[inline(always)]
    fn x(self) -> L {
        self.x
    }
    #[inline(always)]
    fn y(self) -> L {
        self.y
    }
    #[inline(always)]
    fn z(self) -> L {
        self.z
    }
    #[inline(always)]
    fn dot(self, other: Self) -> L {
        LaneVec3::dot(self, other)
    }
    #[inline(always)]
    fn cross(self, other: Self) -> Self {
        LaneVec3::cross(self, other)
    }
    #[inline(always)]
    fn scale(self, by: L) -> Self {
        LaneVec3::scale(self, by)
    }
    #[inline(always)]
    fn divided(self, by: L) -> Self {
        self.divide(by)
    }
    #[inline(always)]
    fn plus(self, other: Self) -> Self {
        self + other
    }
    #[inline(always)]
    fn minus(self, other: Self) -> Self {
        self - other
    }
    #[inline(always)]
    fn select(mask: L::Mask, yes: Self, no: Self) -> Self {
        mask.select_vec(yes, no)
    }
}

/// A rotation quaternion of [`Real`]s.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Q4<T> {
    pub x: T,
    pub y: T,
    pub z: T,
    pub w: T,
}

impl<T: Real> Q4<T> {
    #[inline(always)]
    fn vector(self) -> T::V {
        T::V::new(self.x, self.y, self.z)
    }

    /// `v` rotated (a unit quaternion): `v + w t + q x t`, `t = 2 q x v`.
    #[inline(always)]
    pub fn rotate(self, v: T::V) -> T::V {
        let q = self.vector();
        let t = q.cross(v).scale(T::splat(2.0));
        v.plus(t.scale(self.w)).plus(q.cross(t))
    }

    /// `v` rotated by the inverse (a unit quaternion).
    #[inline(always)]
    pub fn rotate_back(self, v: T::V) -> T::V {
        let zero = T::splat(0.0);
        Q4 {
            x: zero - self.x,
            y: zero - self.y,
            z: zero - self.z,
            w: self.w,
        }
        .rotate(v)
    }
}

impl From<Quat> for Q4<f32> {
    #[inline(always)]
    fn from(q: Quat) -> Self {
        Self {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        }
    }
}

impl From<Q4<f32>> for Quat {
    #[inline(always)]
    fn from(q: Q4<f32>) -> Self {
        Quat::from_xyzw(q.x, q.y, q.z, q.w)
    }
}

/// The squared sine of the least angle between the direction to the
/// target and the roll's reference for a look: 20 degrees from the world's
/// up (where the aim's roll starts to fade out), 60 degrees from the
/// animated up axis (where its turret turns start to blend into a shortest
/// arc).
pub(crate) fn least_across_squared(world_up: bool) -> f32 {
    if world_up {
        let sin = 20f32.to_radians().sin();
        sin * sin
    } else {
        let cos = 60f32.to_radians().cos();
        cos * cos
    }
}

/// One look: the aiming joint, the bone's ray and the roll's reference.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LookInput<T: Real> {
    /// The joint's world position.
    pub pivot: T::V,
    pub target: T::V,
    /// The ray in the bone's frame: its unit forward axis, the unit up
    /// axis perpendicular to it, and where it starts.
    pub forward: T::V,
    pub up: T::V,
    pub offset: T::V,
    /// The unit world direction the up axis is kept toward.
    pub roll_up: T::V,
    /// [`least_across_squared`] for `roll_up`.
    pub least_across_squared: T,
}

/// The joint's world rotation that puts `input.target` on its ray with
/// its up axis toward `input.roll_up`, and where that is well defined (a
/// target the ray reaches ahead of its start, the target off the roll
/// reference's axis, the ray off the up axis). Elsewhere the rotation is
/// garbage, to be thrown away.
#[inline(always)]
pub(crate) fn look<T: Real>(input: &LookInput<T>) -> (Q4<T>, T::Mask) {
    let (zero, one) = (T::splat(0.0), T::splat(1.0));
    let to_target = input.target.minus(input.pivot);
    let distance_squared = to_target.dot(to_target);
    // The ray's point at the target's distance from the joint.
    let along_offset = input.offset.dot(input.forward);
    let across_squared = input.offset.dot(input.offset) - along_offset * along_offset;
    let along_squared = distance_squared - across_squared;
    let along = along_squared.max(zero).sqrt();
    let reach = along - along_offset;
    let point = input.offset.plus(input.forward.scale(reach));
    let inverse_distance = one / distance_squared.sqrt();
    let local = point.scale(inverse_distance);
    let world = to_target.scale(inverse_distance);
    let tiny = T::splat(1e-12);
    let regular = along_squared.gt(zero)
        & reach.ge(zero)
        & distance_squared.gt(tiny)
        & distance_squared.lt(T::splat(f32::MAX));
    let (rotation, framed) = frame_onto_frame(
        local,
        input.up,
        world,
        input.roll_up,
        input.least_across_squared,
    );
    (rotation, regular & framed)
}

/// The rotation taking the bone's frame (the unit direction `local`, the
/// `up` axis made perpendicular to it, the third axis across both) onto
/// the world's (the unit direction `world`, `roll_up` made perpendicular
/// to it), and where that is well defined: `up` off `local`, and `world`
/// off `roll_up`'s axis by at least the angle whose squared sine is
/// `least_across_squared`.
#[inline(always)]
pub(crate) fn frame_onto_frame<T: Real>(
    local: T::V,
    up: T::V,
    world: T::V,
    roll_up: T::V,
    least_across_squared: T,
) -> (Q4<T>, T::Mask) {
    let one = T::splat(1.0);
    let local_up = up.minus(local.scale(local.dot(up)));
    let local_up_squared = local_up.dot(local_up);
    let world_up = roll_up.minus(world.scale(world.dot(roll_up)));
    let world_up_squared = world_up.dot(world_up);
    let regular = local_up_squared.gt(T::splat(1e-6)) & world_up_squared.ge(least_across_squared);
    let local_up = local_up.scale(one / local_up_squared.sqrt());
    let world_up = world_up.scale(one / world_up_squared.sqrt());
    let local_side = local.cross(local_up);
    let world_side = world.cross(world_up);

    // The rotation taking the local frame onto the world one, as a matrix
    // (`m[row][column]`), then as a quaternion.
    let local_frame = [local, local_up, local_side];
    let m = [
        matrix_row(local_frame, world.x(), world_up.x(), world_side.x()),
        matrix_row(local_frame, world.y(), world_up.y(), world_side.y()),
        matrix_row(local_frame, world.z(), world_up.z(), world_side.z()),
    ];
    (quat_from_matrix(m), regular)
}

/// One row of the matrix taking the frame `[a, b, c]` onto a world frame
/// whose axes have the components `wa`, `wb`, `wc` on this row's axis.
/// (A function rather than a closure: it must be inlined into the AVX2
/// build of the batched aim, where a call would run it without AVX2.)
#[inline(always)]
fn matrix_row<T: Real>([a, b, c]: [T::V; 3], wa: T, wb: T, wc: T) -> [T; 3] {
    // `a.x wa + b.x wb + c.x wc` per column: the same products and sums,
    // worked as vectors.
    let row = a.scale(wa).plus(b.scale(wb)).plus(c.scale(wc));
    [row.x(), row.y(), row.z()]
}

/// The unit quaternion of the rotation matrix `m` (rows), from its
/// largest component (the usual four cases, chosen per lane).
#[inline(always)]
fn quat_from_matrix<T: Real>(m: [[T; 3]; 3]) -> Q4<T> {
    let one = T::splat(1.0);
    let trace = m[0][0] + m[1][1] + m[2][2];
    let w_largest = trace.gt(T::splat(0.0));
    let x_largest = !w_largest & m[0][0].ge(m[1][1]) & m[0][0].ge(m[2][2]);
    let y_largest = !w_largest & !x_largest & m[1][1].ge(m[2][2]);
    let radicand = T::select(
        w_largest,
        one + trace,
        T::select(
            x_largest,
            one + m[0][0] - m[1][1] - m[2][2],
            T::select(
                y_largest,
                one - m[0][0] + m[1][1] - m[2][2],
                one - m[0][0] - m[1][1] + m[2][2],
            ),
        ),
    );
    let largest = T::splat(0.5) * radicand.sqrt();
    let quarter = T::splat(0.25) / largest;
    let for_x = (m[2][1] - m[1][2]) * quarter;
    let for_y = (m[0][2] - m[2][0]) * quarter;
    let for_z = (m[1][0] - m[0][1]) * quarter;
    let xy = (m[0][1] + m[1][0]) * quarter;
    let xz = (m[0][2] + m[2][0]) * quarter;
    let yz = (m[1][2] + m[2][1]) * quarter;
    // (x, y, z, w) per case: w, x, y or z largest.
    let cases = [w_largest, x_largest, y_largest];
    let q = Q4 {
        x: pick_case(cases, [for_x, largest, xy, xz]),
        y: pick_case(cases, [for_y, xy, largest, yz]),
        z: pick_case(cases, [for_z, xz, yz, largest]),
        w: pick_case(cases, [largest, for_x, for_y, for_z]),
    };
    let inverse_length = one / (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    Q4 {
        x: q.x * inverse_length,
        y: q.y * inverse_length,
        z: q.z * inverse_length,
        w: q.w * inverse_length,
    }
}

/// The first of `values` whose case is set, the last where none is. (Not
/// a closure, for the reason [`matrix_row`] gives.)
#[inline(always)]
fn pick_case<T: Real>([first, second, third]: [T::Mask; 3], values: [T; 4]) -> T {
    T::select(
        first,
        values[0],
        T::select(second, values[1], T::select(third, values[2], values[3])),
    )
}

/// A one-joint aim as [`super::solve_aim`] takes it when nothing moves
/// the aim off the target: the look, and the checks that it is the whole
/// answer.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JointAimInput<T: Real> {
    pub look: LookInput<T>,
    /// The joint's animated world rotation (what the clamp and the speed
    /// limit are measured from).
    pub animated: Q4<T>,
    /// The cosine of the clamp's cone (-2 for none), and its sine (0 for
    /// none).
    pub least_cos: T,
    pub cone_sin: T,
    /// The direction the speed limit measures from, in the animated frame
    /// (last frame's aim, or the forward axis), the cosine of the most the
    /// aim may move from it (-2 for no limit), and its sine (0 for none).
    pub step_from: T::V,
    pub least_step_cos: T,
    pub step_sin: T,
    /// The squared chord of that most ([`step_chord_squared`]): what the
    /// limit is checked against, as a cosine cannot tell small steps apart.
    pub step_chord_squared: T,
    /// Aims whose cosine to the forward axis is below this are held
    /// (`-cos(HOLD_BAND)`, or -2 where nothing holds).
    pub hold_below: T,
}

/// What a run of one-joint aims shares: [`super::solve_aim`]'s axis and
/// settings, worked out once (unit axes, cosines and sines), per lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JointAimConstants<T: Real> {
    /// The axis's unit forward and up (perpendicular to it), and its ray's
    /// start.
    pub forward: T::V,
    pub up: T::V,
    pub offset: T::V,
    /// The unit world up the roll is kept toward, where `keeps_world_up`
    /// (elsewhere the animated up axis is).
    pub world_up: T::V,
    pub keeps_world_up: T::Mask,
    /// [`least_across_squared`] for the roll's reference.
    pub least_across_squared: T,
    /// As in [`JointAimInput`].
    pub least_cos: T,
    pub cone_sin: T,
    pub least_step_cos: T,
    pub step_sin: T,
    pub step_chord_squared: T,
    /// [`JointAimInput::hold_below`] for an aim with a last direction.
    pub hold_below_with_previous: T,
}

/// One aiming joint as posed this frame, and its target.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PosedAim<T: Real> {
    pub pivot: T::V,
    pub animated: Q4<T>,
    pub target: T::V,
    /// Last frame's aim direction (any length), NaN for none.
    pub previous: T::V,
    /// The joint's parent rotation is finite: the aim does not use it, but
    /// a pose that is not finite is refused whole, as the general path does.
    pub parent_finite: T::Mask,
}

/// A one-joint aim's input for [`aim_joint`], and where it is usable: the
/// pose and target finite, the target off the eye. (Where not, the caller
/// takes [`super::solve_aim`]'s general path, which reports why.)
#[inline(always)]
pub(crate) fn joint_aim_input<T: Real>(
    posed: &PosedAim<T>,
    constants: &JointAimConstants<T>,
) -> (JointAimInput<T>, T::Mask) {
    let zero = T::splat(0.0);
    let least_squared = T::splat(super::LENGTH_EPSILON * super::LENGTH_EPSILON);
    let infinity = T::splat(f32::INFINITY);
    // Zero times a number is zero unless it is infinite or NaN, and a NaN
    // stays in a sum: the sum is zero only where every number is finite.
    let (p, q, t) = (posed.pivot, posed.animated, posed.target);
    let finite = ((p.x() * zero + p.y() * zero) + (p.z() * zero + t.x() * zero))
        + ((t.y() * zero + t.z() * zero) + ((q.x * zero + q.y * zero) + (q.z * zero + q.w * zero)));
    let eye = p.plus(q.rotate(constants.offset));
    let from_eye = t.minus(eye);
    let eye_distance_squared = from_eye.dot(from_eye);
    let usable = finite.eq(zero)
        & posed.parent_finite
        & eye_distance_squared.gt(least_squared)
        & eye_distance_squared.lt(infinity);
    // Last frame's direction, unit (as `direction` makes it), where there
    // is one.
    let previous = posed.previous;
    let previous_squared = previous.dot(previous);
    let has_previous = previous_squared.gt(least_squared) & previous_squared.lt(infinity);
    let previous_length = previous_squared.sqrt();
    let previous = previous.divided(previous_length);
    let input = JointAimInput {
        look: LookInput {
            pivot: p,
            target: t,
            forward: constants.forward,
            up: constants.up,
            offset: constants.offset,
            roll_up: T::V::select(
                constants.keeps_world_up,
                constants.world_up,
                q.rotate(constants.up),
            ),
            least_across_squared: constants.least_across_squared,
        },
        animated: q,
        least_cos: constants.least_cos,
        cone_sin: constants.cone_sin,
        step_from: T::V::select(has_previous, previous, constants.forward),
        least_step_cos: constants.least_step_cos,
        step_sin: constants.step_sin,
        step_chord_squared: constants.step_chord_squared,
        hold_below: T::select(
            has_previous,
            constants.hold_below_with_previous,
            T::splat(-2.0),
        ),
    };
    (input, usable)
}

/// What a one-joint aim gives where `done` is set: the joint's world
/// rotation, the aim direction in the animated frame and the target's
/// distance from the ray.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JointAim<T: Real> {
    pub rotation: Q4<T>,
    pub direction: T::V,
    pub miss: T,
    /// The look is well defined (`direction` is the aim at the target).
    pub regular: T::Mask,
    pub done: T::Mask,
}

/// Aims one joint by [`look`], and tells where that is the whole answer:
/// well defined, inside the clamp's cone, within the speed limit and not
/// held. (A yaw/pitch box is not checked here: a caller with one takes the
/// general path.)
#[inline(always)]
pub(crate) fn aim_joint<T: Real>(input: &JointAimInput<T>) -> JointAim<T> {
    let (rotation, regular) = look(&input.look);
    let forward = input.look.forward;
    let aimed = rotation.rotate(forward);
    let direction = input.animated.rotate_back(aimed).normalized();
    let cos = direction.dot(forward);
    let done = regular
        & cos.ge(input.least_cos)
        & !cos.lt(input.hold_below)
        & input
            .step_chord_squared
            .ge(chord_squared(input.step_from, direction));
    JointAim {
        rotation,
        direction,
        miss: ray_miss(&input.look, rotation, aimed),
        regular,
        done,
    }
}

/// The squared distance between two unit directions: it grows with the
/// angle between them on all of `[0, pi]`, and unlike a cosine it keeps
/// its digits for tiny angles (`(2 sin(angle / 2))^2`).
#[inline(always)]
fn chord_squared<T: Real>(a: T::V, b: T::V) -> T {
    let chord = a.minus(b);
    chord.dot(chord)
}

/// The squared chord ([`chord_squared`]) of a turn by `angle` (in
/// `[0, pi)`; infinite, so that nothing is too far, for no limit).
pub(crate) fn step_chord_squared(angle: f32) -> f32 {
    if angle.is_nan() || angle >= core::f32::consts::PI {
        return f32::INFINITY;
    }
    let chord = 2.0 * super::quarter_turn::quarter_sin_cos(0.5 * angle.max(0.0)).0;
    chord * chord
}

/// The target's distance from the ray as written (`aimed`: the rotated
/// forward axis), `0` below a thousandth of `LENGTH_EPSILON`.
#[inline(always)]
fn ray_miss<T: Real>(look: &LookInput<T>, rotation: Q4<T>, aimed: T::V) -> T {
    let eye = look.pivot.plus(rotation.rotate(look.offset));
    let offset = look.target.minus(eye);
    let along = offset.dot(aimed).max(T::splat(0.0));
    let across = offset.minus(aimed.scale(along));
    let miss = across.dot(across).sqrt();
    T::select(
        miss.lt(T::splat(super::LENGTH_EPSILON * 1e-3)),
        T::splat(0.0),
        miss,
    )
}

/// What a one-joint aim gives whose look the hold, the clamp's cone or
/// the speed limit moved ([`move_aim`]), where `done` is set.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MovedAim<T: Real> {
    pub rotation: Q4<T>,
    /// The aim direction as moved, in the animated frame.
    pub direction: T::V,
    pub miss: T,
    pub done: T::Mask,
}

/// A one-joint aim whose look ([`aim_joint`], `aim.regular`) the clamp's
/// cone or the speed limit moves: the direction turned back onto the
/// cone's boundary, then at most the speed limit's step from `step_from`;
/// the joint's rotation puts its forward axis along that direction with
/// its up axis toward the roll's reference (one frame onto another, as a
/// look). Not `done` where the hold may move it (behind, with a last
/// direction: which side to hold is the general path's), where the last
/// direction is outside the cone (narrowed since), where a turn has
/// no axis (an aim straight behind, a step to the opposite direction, a
/// speed-limited step in a cone wider than a quarter turn) or the
/// direction is near the roll reference's axis: the general path takes
/// those.
#[inline(always)]
pub(crate) fn move_aim<T: Real>(input: &JointAimInput<T>, aim: &JointAim<T>) -> MovedAim<T> {
    let tiny = T::splat(1e-12);
    let forward = input.look.forward;
    let hold = aim.direction.dot(forward).lt(input.hold_below);
    let unclamped = aim.direction;
    // Onto the cone: `forward` turned toward the aim by the cone's angle.
    let outside = unclamped.dot(forward).lt(input.least_cos);
    let across = forward.cross(unclamped);
    let across_squared = across.dot(across);
    let toward = across
        .cross(forward)
        .scale(T::splat(1.0) / across_squared.sqrt());
    let clamped = T::V::select(
        outside,
        forward
            .scale(input.least_cos)
            .plus(toward.scale(input.cone_sin)),
        unclamped,
    );
    // At most the speed limit's step from `step_from`.
    let from = input.step_from;
    let too_far = chord_squared::<T>(from, clamped).gt(input.step_chord_squared);
    let step_across = from.cross(clamped);
    let step_across_squared = step_across.dot(step_across);
    let step_toward = step_across
        .cross(from)
        .scale(T::splat(1.0) / step_across_squared.sqrt());
    let limited = T::V::select(
        too_far,
        from.scale(input.least_step_cos)
            .plus(step_toward.scale(input.step_sin)),
        clamped,
    )
    .normalized();
    // A cone wider than a quarter turn does not hold the great circle a
    // step may take (from one edge to the other through behind): the
    // general path judges that, and steps round the cone's axis instead.
    // (`least_cos` below -1: no cone at all.)
    let stepped_out =
        too_far & input.least_cos.lt(T::splat(0.0)) & input.least_cos.ge(T::splat(-1.0));
    let world = input.animated.rotate(limited);
    let (rotation, framed) = frame_onto_frame(
        forward,
        input.look.up,
        world,
        input.look.roll_up,
        input.look.least_across_squared,
    );
    // (Held at the very direction it had, nothing moved: the general path
    // reports that as not clamped.)
    let done = aim.regular
        & framed
        & (outside | too_far)
        & !hold
        // (From a last aim outside the cone, narrowed since: the general
        // path takes the step back onto it.)
        & !input.step_from.dot(forward).lt(input.least_cos)
        & !(outside & !across_squared.gt(tiny))
        & !(too_far & !step_across_squared.gt(tiny))
        & !stepped_out;
    MovedAim {
        rotation,
        direction: limited,
        miss: ray_miss(&input.look, rotation, rotation.rotate(forward)),
        done,
    }
}
