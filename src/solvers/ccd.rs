//! Cyclic coordinate descent: from the joint nearest the
//! end effector back to the root, turn each joint so the joint-to-effector
//! direction points at the target, within the joint's limit.
//!
//! Plain CCD crawls when the chain must unfold toward a target near full
//! reach: each sweep moves the pose a little further along the same valley.
//! [`CcdSettings::accelerate`] therefore extrapolates each sweep's change
//! (doubling it while the error keeps dropping, in the spirit of a momentum
//! line search). Every accepted move lowers the error, so the result is never
//! worse than plain CCD's monotone descent.

use bevy::math::{Quat, Vec3};

use super::{
    JointConstraint, JointLimit, JointPose, UnitScale, chain_reach, clamp_rotation_angle,
    direction, far_target_error, link, renormalize, rotate_joint, shortest_arc_between,
    tame_far_target, turn_about,
};

/// Options of [`solve_ccd`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CcdSettings {
    /// Most sweeps from the end to the root.
    pub iterations: u32,
    /// Stop once the effector is this close to the target (world units).
    pub tolerance: f32,
    /// Largest turn of one joint in one step, radians (damping: avoids
    /// flips and whip-like motion). `None` for no cap. Extrapolation is off
    /// while a cap is set, so no joint turns more than this per sweep.
    pub max_step_angle: Option<f32>,
    /// Extrapolate each sweep's change while that lowers the error.
    pub accelerate: bool,
}

impl Default for CcdSettings {
    fn default() -> Self {
        Self {
            iterations: 16,
            tolerance: 1e-4,
            max_step_angle: None,
            accelerate: true,
        }
    }
}

/// What [`solve_ccd`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CcdReport {
    /// Distance from the effector to the target after the solve.
    pub error: f32,
    /// Sweeps run (0 when the effector started within tolerance, or when
    /// the bend that starts a straight chain with its target on its line,
    /// which is not a sweep, put it there).
    pub iterations: u32,
    /// A position, a rotation, a limit or the target was NaN or infinite:
    /// nothing was changed.
    pub non_finite_input: bool,
}

/// Most doublings tried by one extrapolation.
const MAX_DOUBLINGS: u32 = 4;

/// A CCD solver with its scratch buffers, so a solve allocates nothing once
/// the buffers have grown to the chain's length. Keep one per chain (or per
/// thread) and call [`CcdSolver::solve`].
///
/// The solve's state is the chain's local rotations (`current`): a sweep
/// and an extrapolation change only those, and world poses come from one
/// forward-kinematics pass at the start of each sweep. The joints are
/// written once, at the end.
#[derive(Clone, Debug, Default)]
pub struct CcdSolver {
    /// Local rotations before the last sweep.
    previous: Vec<Quat>,
    /// Local rotations now: the solve's state.
    current: Vec<Quat>,
    /// Local rotations being tried by an extrapolation.
    candidate: Vec<Quat>,
    /// The best extrapolation so far.
    best: Vec<Quat>,
    /// Per joint, the last sweep's change raised to the current factor.
    steps: Vec<Quat>,
    /// Offset from each joint to the next, in the joint's frame.
    offsets: Vec<Vec3>,
    /// Rotation from each joint's frame to the next joint's parent frame
    /// (identity for a direct child; rigid in-between bones otherwise).
    links: Vec<Quat>,
    /// Every link is the identity to rounding (each joint the direct child
    /// of the one before, the usual chain): forward kinematics skips them.
    direct_children: bool,
    /// World pose of each joint at the start of the sweep: its parent
    /// frame's rotation, its own rotation and its position.
    world: Vec<WorldJoint>,
    /// [`solve_ccd_many`](super::solve_ccd_many)'s scratch: which chains
    /// still wait for a lane.
    pub(super) lane_pending: Vec<bool>,
}

/// A joint's world pose within a sweep.
#[derive(Clone, Copy, Debug)]
struct WorldJoint {
    parent_rotation: Quat,
    rotation: Quat,
    position: Vec3,
}

/// Solves a chain (`joints`, root first, effector last) so the effector
/// reaches `target`. `constraints[i]` limits joint `i` (missing entries are
/// free); the effector's own rotation is not solved.
///
/// A joint that starts outside its limit is first moved to the nearest legal
/// rotation. After that no step moves the effector away from the target, so
/// the solve never ends farther away than that start.
///
/// This convenience allocates scratch space; per-frame callers keep a
/// [`CcdSolver`].
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{CcdSettings, JointPose, solve_ccd};
/// let mut tentacle: Vec<JointPose> = (0..5)
///     .map(|i| JointPose::new(Vec3::new(i as f32, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY))
///     .collect();
/// let target = Vec3::new(1.0, 2.0, 1.0);
/// let report = solve_ccd(&mut tentacle, &[], target, &CcdSettings { iterations: 32, ..Default::default() });
/// assert!(report.error < 1e-3);
/// ```
pub fn solve_ccd(
    joints: &mut [JointPose],
    constraints: &[JointConstraint],
    target: Vec3,
    settings: &CcdSettings,
) -> CcdReport {
    CcdSolver::default().solve(joints, constraints, target, settings)
}

impl CcdSolver {
    /// See [`solve_ccd`].
    pub fn solve(
        &mut self,
        joints: &mut [JointPose],
        constraints: &[JointConstraint],
        target: Vec3,
        settings: &CcdSettings,
    ) -> CcdReport {
        let mut report = CcdReport::default();
        let inputs_finite = target.is_finite()
            && joints.iter().all(JointPose::is_finite)
            && constraints.iter().all(constraint_is_finite);
        if !inputs_finite || joints.len() < 2 {
            report.non_finite_input = !inputs_finite;
            report.error = joints
                .last()
                .map_or(f32::INFINITY, |end| end.position.distance(target));
            return report;
        }
        let (mut report, far_in_unit) = match UnitScale::for_chain(joints) {
            Some(unit) => {
                // A small chain, solved at unit size (see `SMALL_BONE`).
                let settings = CcdSettings {
                    tolerance: settings.tolerance / unit.length_from_unit(1.0),
                    ..*settings
                };
                let mut report = unit.solve_in(joints, target, |joints, target| {
                    self.solve_at_scale(joints, constraints, target, &settings)
                });
                report.error = unit.length_from_unit(report.error);
                (report, unit.far_in_unit(joints[0].position, target))
            }
            None => (
                self.solve_at_scale(joints, constraints, target, settings),
                false,
            ),
        };
        let (root, end) = (joints[0].position, joints[joints.len() - 1].position);
        if let Some(error) = far_target_error(root, end, target, far_in_unit) {
            report.error = error;
        }
        report
    }

    /// [`solve`](Self::solve) for finite input of two joints or more, at
    /// the chain's own scale.
    fn solve_at_scale(
        &mut self,
        joints: &mut [JointPose],
        constraints: &[JointConstraint],
        target: Vec3,
        settings: &CcdSettings,
    ) -> CcdReport {
        let mut report = CcdReport::default();
        let effector = joints.len() - 1;
        bend_if_singular(joints, constraints, target, settings);
        let target = tame_far_target(joints[0].position, target, chain_reach(joints));

        // Start from a legal pose.
        for (index, constraint) in constraints.iter().enumerate().take(effector) {
            let local = joints[index].local_rotation();
            if constraint.limit != JointLimit::Free && constraint.violation(local) > 1e-6 {
                let allowed = joints[index].parent_rotation * constraint.clamp_local(local);
                let turn = allowed * joints[index].rotation.inverse();
                rotate_joint(joints, index, turn);
            }
        }

        // Every buffer at the chain's length up front: the extrapolation
        // swaps buffers, which would otherwise hand a short one to a later
        // frame (and allocate then).
        for buffer in [
            &mut self.previous,
            &mut self.current,
            &mut self.candidate,
            &mut self.best,
            &mut self.steps,
            &mut self.links,
        ] {
            buffer.reserve(joints.len().saturating_sub(buffer.len()));
        }
        self.offsets
            .reserve(joints.len().saturating_sub(self.offsets.len()));
        self.world
            .reserve(joints.len().saturating_sub(self.world.len()));
        self.capture_structure(joints);
        let root = joints[0];
        self.current.clear();
        self.current
            .extend(joints[..effector].iter().map(JointPose::local_rotation));
        let accelerate = settings.accelerate && settings.max_step_angle.is_none();
        if accelerate {
            self.previous.clear();
            self.previous.extend_from_slice(&self.current);
        }
        // Squared distances throughout: no square root per comparison.
        let tolerance = settings.tolerance.max(0.0);
        let tolerance_squared = tolerance * tolerance;
        let mut error_squared = joints[effector].position.distance_squared(target);
        while report.iterations < settings.iterations && error_squared > tolerance_squared {
            report.iterations += 1;
            error_squared = self.sweep(&root, constraints, target, settings, tolerance_squared);
            if accelerate && error_squared > tolerance_squared {
                error_squared = self.extrapolate(&root, constraints, target, error_squared);
            }
        }
        // Positions come from the final rotations and the bones' offsets,
        // so rounding over many steps cannot stretch or shrink a bone.
        self.write_current(joints);
        report.error = joints[effector].position.distance(target);
        report
    }

    /// Records the chain's rigid structure: bone offsets and links. They do
    /// not change while the chain is solved.
    fn capture_structure(&mut self, joints: &[JointPose]) {
        self.offsets.clear();
        self.offsets.extend(
            joints
                .windows(2)
                .map(|pair| pair[0].rotation.inverse() * (pair[1].position - pair[0].position)),
        );
        self.links.clear();
        self.links.push(Quat::IDENTITY);
        self.links.extend(joints.windows(2).map(link));
        self.direct_children = joints.windows(2).all(is_direct_child);
    }

    /// Tries the last sweep's change again, 1, 2, 4 ... times over, and keeps
    /// the best pose if it beats `error_squared`. Returns the new squared
    /// error. (Each doubling squares the per-joint change: no
    /// trigonometry.)
    fn extrapolate(
        &mut self,
        root: &JointPose,
        constraints: &[JointConstraint],
        target: Vec3,
        error_squared: f32,
    ) -> f32 {
        self.steps.clear();
        self.steps.extend(
            self.previous
                .iter()
                .zip(&self.current)
                .map(|(previous, current)| (previous.inverse() * *current).normalize()),
        );
        let mut best_error_squared = error_squared;
        for attempt in 0..MAX_DOUBLINGS {
            if attempt > 0 {
                for step in &mut self.steps {
                    *step = (*step * *step).normalize();
                }
            }
            self.fill_candidate(constraints);
            let tried = self
                .forward_kinematics(root, &self.candidate, |_| {})
                .0
                .distance_squared(target);
            if tried < best_error_squared {
                best_error_squared = tried;
                core::mem::swap(&mut self.best, &mut self.candidate);
            } else {
                break;
            }
        }
        // The next extrapolation continues from this sweep's result.
        core::mem::swap(&mut self.previous, &mut self.current);
        if best_error_squared < error_squared {
            core::mem::swap(&mut self.current, &mut self.best);
        } else {
            self.current.clear();
            self.current.extend_from_slice(&self.previous);
        }
        best_error_squared
    }

    /// `candidate = current * step`, within limits.
    fn fill_candidate(&mut self, constraints: &[JointConstraint]) {
        self.candidate.clear();
        for (index, (current, step)) in self.current.iter().zip(&self.steps).enumerate() {
            let stepped = (*current * *step).normalize();
            self.candidate.push(match constraints.get(index) {
                Some(constraint) => constraint.clamp_local(stepped),
                None => stepped,
            });
        }
    }

    /// Forward kinematics of `locals` from `root`: calls `visit` with each
    /// joint's world pose, and returns where the effector lands and its
    /// parent frame's rotation.
    /// (The same arithmetic as the final write, so a stop decided on this
    /// effector is where the written chain ends.)
    #[inline]
    fn forward_kinematics(
        &self,
        root: &JointPose,
        locals: &[Quat],
        mut visit: impl FnMut(WorldJoint),
    ) -> (Vec3, Quat) {
        // The products run unrenormalised (their length drifts by
        // rounding, their rotation does not); the poses read off them are
        // renormalised beside that chain, not on it, so the next joint need
        // not wait for a renormalisation.
        let mut parent_product = root.parent_rotation;
        let mut parent_rotation = root.parent_rotation;
        let mut position = root.position;
        for (index, local) in locals.iter().enumerate() {
            let product = parent_product * *local;
            let rotation = renormalize(product);
            visit(WorldJoint {
                parent_rotation,
                rotation,
                position,
            });
            position += rotation * self.offsets[index];
            parent_product = if self.direct_children {
                product
            } else {
                product * self.links[index + 1]
            };
            parent_rotation = renormalize(parent_product);
        }
        (position, parent_rotation)
    }

    /// Writes the current locals into `joints` by forward kinematics.
    fn write_current(&self, joints: &mut [JointPose]) {
        let effector = joints.len() - 1;
        let effector_local = joints[effector].local_rotation();
        let root = joints[0];
        let mut solved = joints[..effector].iter_mut();
        let (position, parent_rotation) = self.forward_kinematics(&root, &self.current, |world| {
            if let Some(joint) = solved.next() {
                *joint = JointPose::new(world.position, world.rotation, world.parent_rotation);
            }
        });
        joints[effector] = JointPose::new(
            position,
            (parent_rotation * effector_local).normalize(),
            parent_rotation,
        );
    }

    /// One CCD sweep from the effector's parent back to the root, on the
    /// current locals. Returns the new squared error.
    ///
    /// A step at joint `i` moves only joint `i` and what hangs below it,
    /// and the steps after it are at `i`'s ancestors, which need only their
    /// own pose and the effector's position: so one forward-kinematics pass
    /// at the start gives every pose the sweep reads, and a step turns only
    /// joint `i`'s local rotation and the effector.
    fn sweep(
        &mut self,
        root: &JointPose,
        constraints: &[JointConstraint],
        target: Vec3,
        settings: &CcdSettings,
        tolerance_squared: f32,
    ) -> f32 {
        let mut world = core::mem::take(&mut self.world);
        world.clear();
        let (mut effector_position, _) =
            self.forward_kinematics(root, &self.current, |joint| world.push(joint));
        let mut error_squared = effector_position.distance_squared(target);
        for (index, joint) in world.iter().enumerate().rev() {
            let constraint = constraints.get(index);
            let limited = constraint.is_some_and(|c| c.limit != JointLimit::Free);
            let to_effector = effector_position - joint.position;
            let to_target = target - joint.position;
            let Some(turn) = step_turn(joint, to_effector, to_target, constraint) else {
                continue;
            };
            let (local, moved) = if !limited && settings.max_step_angle.is_none() {
                // A free, uncapped step lays the effector on the line from
                // the joint to the target, at its own distance from the
                // joint: where it lands needs no rotation, so the next step
                // waits for one length only.
                let local = joint.parent_rotation.inverse() * turn * joint.rotation;
                // (`1 / |to_target|` does not depend on the effector.)
                let ratio = to_effector.length() * to_target.length_recip();
                (local.normalize(), joint.position + to_target * ratio)
            } else {
                let turn = match settings.max_step_angle {
                    Some(max) => clamp_rotation_angle(turn, max.max(0.0)),
                    None => turn,
                };
                let wanted = joint.parent_rotation.inverse() * turn * joint.rotation;
                let (turn, local) = match constraint {
                    Some(constraint) if limited => {
                        let allowed = constraint.clamp_local(wanted);
                        let turn = joint.parent_rotation * allowed * joint.rotation.inverse();
                        (turn, allowed)
                    }
                    _ => (turn, wanted.normalize()),
                };
                (local, joint.position + turn * to_effector)
            };
            let moved_error_squared = moved.distance_squared(target);
            if moved_error_squared >= error_squared {
                // A clamped step can make things worse; never take one.
                continue;
            }
            self.current[index] = local;
            effector_position = moved;
            error_squared = moved_error_squared;
            if error_squared <= tolerance_squared {
                break;
            }
        }
        self.world = world;
        if error_squared <= tolerance_squared {
            // The effector moved step by step carries each step's rounding:
            // stop on where forward kinematics puts it.
            error_squared = self
                .forward_kinematics(root, &self.current, |_| {})
                .0
                .distance_squared(target);
        }
        error_squared
    }
}

/// Most a singular chain's joint is bent from straight (radians): short of
/// a fold, which would put the chain back on one line.
const MAX_SINGULAR_BEND: f32 = core::f32::consts::PI - 0.3;

/// How far off a line (the sine of the angle) a joint or a target may be
/// and still count as on it, for [`bend_if_singular`].
const ON_LINE: f32 = 1e-5;

/// Solves CCD's singularity: a straight chain
/// (its joints in order on one line through its root) with the target on
/// that line, within reach, not reached. There every CCD step is a zero
/// turn (effector and target in one direction from the joint) or a half
/// turn that folds a bone back onto the line, and a bend would be
/// straightened by the next step, so CCD stalls. Instead the chain is
/// solved as a triangle: the inner joint nearest half the reach bends (the
/// law of cosines gives how far) about its hinge axis where it has one
/// across the line, else about one fixed axis across the line (the root's
/// parent frame's X, or its Z when X is near the line), the way its limit
/// allows where it has one, and the root then turns the end onto the
/// target. A target on the line behind the root at or beyond the reach:
/// the root turns half a turn about such an axis (its own hinge's), where
/// its limit allows. With a `max_step_angle`, each turn is at most that
/// (the sweeps then go on from the bent chain). Deterministic, and the
/// same for one solve or many.
pub(super) fn bend_if_singular(
    joints: &mut [JointPose],
    constraints: &[JointConstraint],
    target: Vec3,
    settings: &CcdSettings,
) {
    let Some((root, end)) = joints.first().zip(joints.last()) else {
        return;
    };
    let (root, end) = (*root, end.position);
    let tolerance = settings.tolerance.max(0.0);
    if joints.len() < 3
        || settings.iterations == 0
        || end.distance_squared(target) <= tolerance * tolerance
    {
        return;
    }
    let Some(line) = direction(end - root.position) else {
        return;
    };
    let on_line = |point: Vec3| {
        let offset = point - root.position;
        line.cross(offset).length_squared() <= ON_LINE * ON_LINE * offset.length_squared()
    };
    // The target first: off the line is the usual case, and the cheap one.
    if !on_line(target) {
        return;
    }
    let inner = 1..joints.len() - 1;
    let straight = joints.windows(2).all(|pair| {
        on_line(pair[1].position) && line.dot(pair[1].position - pair[0].position) > 0.0
    });
    if !straight {
        return;
    }
    let reach = line.dot(end - root.position);
    let distance = target.distance(root.position);
    // An axis's part across the line, when it is most of it.
    let across = |axis: Vec3| {
        let part = axis - line * line.dot(axis);
        (part.length_squared() > 0.25).then(|| part.normalize())
    };
    // A fixed axis across the line, about the joint's hinge where it has
    // one across it.
    let turn_axis = |joint: usize| {
        constraints
            .get(joint)
            .and_then(|constraint| constraint.world_hinge_axis(joints[joint].parent_rotation))
            .filter(|axis| line.dot(*axis).abs() < 0.9)
            .or_else(|| across(root.parent_rotation * Vec3::X))
            .or_else(|| across(root.parent_rotation * Vec3::Z))
    };
    // Whether `joint`'s limit allows it `turn` (world).
    let allows = |joint: usize, turn: Quat| {
        let pose = joints[joint];
        constraints.get(joint).is_none_or(|constraint| {
            let local = pose.parent_rotation.inverse() * (turn * pose.rotation);
            constraint.limit == JointLimit::Free || constraint.violation(local) <= 1e-6
        })
    };
    if distance >= reach - tolerance {
        // Straight toward a target out of reach is the answer; away from
        // it, after a half turn of the root where its limit allows (which
        // CCD's steps cannot find: they fold the end back onto the root,
        // and stall there).
        if line.dot(target - root.position) < 0.0
            && let Some(axis) = turn_axis(0)
        {
            let half_turn = core::f32::consts::PI;
            let angle = settings
                .max_step_angle
                .map_or(half_turn, |most| half_turn.min(most.max(0.0)));
            let turn = Quat::from_axis_angle(axis, angle);
            if allows(0, turn) {
                rotate_joint(joints, 0, turn);
            }
        }
        return;
    }
    // The inner joint that splits the chain nearest its middle.
    let Some((knee, upper)) = inner
        .map(|index| (index, line.dot(joints[index].position - root.position)))
        .min_by(|a, b| {
            (a.1 - 0.5 * reach)
                .abs()
                .total_cmp(&(b.1 - 0.5 * reach).abs())
        })
    else {
        return;
    };
    let lower = reach - upper;
    // The knee's inner angle for the end to lie `distance` from the root,
    // as a bend from straight.
    let cos_inner = ((upper * upper + lower * lower - distance * distance) / (2.0 * upper * lower))
        .clamp(-1.0, 1.0);
    let bend = (core::f32::consts::PI - cos_inner.acos()).min(MAX_SINGULAR_BEND);
    let Some(axis) = turn_axis(knee) else {
        return;
    };
    let step = settings
        .max_step_angle
        .map_or(bend, |most| bend.min(most.max(0.0)));
    // The bend its limit allows, where it allows only the other way.
    let bent = |angle: f32| Quat::from_axis_angle(axis, angle);
    let turn = if !allows(knee, bent(step)) && allows(knee, bent(-step)) {
        bent(-step)
    } else {
        bent(step)
    };
    rotate_joint(joints, knee, turn);
    let end = joints[joints.len() - 1].position;
    if let Some(turn) = shortest_arc_between(end - root.position, target - root.position) {
        let turn = match settings.max_step_angle {
            Some(most) => clamp_rotation_angle(turn, most.max(0.0)),
            None => turn,
        };
        rotate_joint(joints, 0, turn);
    }
}

/// Whether `pair[1]` hangs directly from `pair[0]` (no rigid in-between
/// bone), to rounding.
#[inline]
pub(super) fn is_direct_child(pair: &[JointPose]) -> bool {
    link(pair).abs_diff_eq(Quat::IDENTITY, 1e-6)
}

/// The turn of one CCD step at `joint`, from the directions to the effector
/// and to the target: about its hinge axis when it has one (both directions
/// projected on the hinge plane), else the shortest arc.
#[inline]
fn step_turn(
    joint: &WorldJoint,
    to_effector: Vec3,
    to_target: Vec3,
    constraint: Option<&JointConstraint>,
) -> Option<Quat> {
    match constraint.and_then(|c| c.world_hinge_axis(joint.parent_rotation)) {
        Some(axis) => Some(turn_about(axis, to_effector, to_target)),
        None => shortest_arc_between(to_effector, to_target),
    }
}

fn constraint_is_finite(constraint: &JointConstraint) -> bool {
    constraint.rest.is_finite() && constraint.limit.non_finite_field().is_none()
}
