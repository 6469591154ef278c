//! Cyclic coordinate descent (`IK_NOTES.md` §2): from the joint nearest the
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
    JointConstraint, JointLimit, JointPose, clamp_rotation_angle, direction, rotate_joint,
    shortest_arc, tame_far_target, turn_about,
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
    /// Sweeps run (0 when the effector started within tolerance).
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
#[derive(Clone, Debug, Default)]
pub struct CcdSolver {
    /// Local rotations before the last sweep.
    previous: Vec<Quat>,
    /// Local rotations after the last sweep.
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
            && joints.iter().all(|j| {
                j.position.is_finite() && j.rotation.is_finite() && j.parent_rotation.is_finite()
            })
            && constraints.iter().all(constraint_is_finite);
        if !inputs_finite || joints.len() < 2 {
            report.non_finite_input = !inputs_finite;
            report.error = joints
                .last()
                .map_or(f32::INFINITY, |end| end.position.distance(target));
            return report;
        }
        let effector = joints.len() - 1;
        let reach: f32 = joints
            .windows(2)
            .map(|pair| pair[0].position.distance(pair[1].position))
            .sum();
        let target = tame_far_target(joints[0].position, target, reach);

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
        self.capture_structure(joints);
        let accelerate = settings.accelerate && settings.max_step_angle.is_none();
        if accelerate {
            self.previous.clear();
            self.previous
                .extend(joints[..effector].iter().map(JointPose::local_rotation));
        }
        let tolerance = settings.tolerance.max(0.0);
        let mut error = joints[effector].position.distance(target);
        while report.iterations < settings.iterations && error > tolerance {
            report.iterations += 1;
            error = self.sweep(joints, constraints, target, settings, error);
            if accelerate && error > tolerance {
                error = self.extrapolate(joints, constraints, target, error);
            }
        }
        // Rebuild positions from the final rotations and the bones' offsets,
        // so rounding over many steps cannot stretch or shrink a bone.
        self.candidate.clear();
        self.candidate
            .extend(joints[..effector].iter().map(JointPose::local_rotation));
        self.write_candidate(joints);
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
        self.links.extend(
            joints
                .windows(2)
                .map(|pair| pair[0].rotation.inverse() * pair[1].parent_rotation),
        );
    }

    /// Tries the last sweep's change again, 1, 2, 4 ... times over, and keeps
    /// the best pose if it beats `error`. Returns the new error. (Each
    /// doubling squares the per-joint change: no trigonometry.)
    fn extrapolate(
        &mut self,
        joints: &mut [JointPose],
        constraints: &[JointConstraint],
        target: Vec3,
        error: f32,
    ) -> f32 {
        let effector = joints.len() - 1;
        // The sweep just left the chain's locals in `candidate`.
        self.current.clear();
        self.current.extend_from_slice(&self.candidate);
        self.steps.clear();
        self.steps.extend(
            self.previous
                .iter()
                .zip(&self.current)
                .map(|(previous, current)| (previous.inverse() * *current).normalize()),
        );
        let mut best_error = error;
        for attempt in 0..MAX_DOUBLINGS {
            if attempt > 0 {
                for step in &mut self.steps {
                    *step = (*step * *step).normalize();
                }
            }
            self.fill_candidate(constraints);
            let tried = self.effector_position(&joints[0]).distance(target);
            if tried < best_error {
                best_error = tried;
                core::mem::swap(&mut self.best, &mut self.candidate);
            } else {
                break;
            }
        }
        let error = if best_error < error {
            core::mem::swap(&mut self.best, &mut self.candidate);
            self.write_candidate(joints);
            joints[effector].position.distance(target)
        } else {
            error
        };
        // The next extrapolation continues from this sweep's result.
        core::mem::swap(&mut self.previous, &mut self.current);
        error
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

    /// Forward kinematics of the candidate locals: where the effector lands.
    fn effector_position(&self, root: &JointPose) -> Vec3 {
        let mut parent = root.parent_rotation;
        let mut position = root.position;
        for (index, local) in self.candidate.iter().enumerate() {
            let rotation = parent * *local;
            position += rotation * self.offsets[index];
            parent = rotation * self.links[index + 1];
        }
        position
    }

    /// Writes the candidate locals into `joints` by forward kinematics.
    fn write_candidate(&self, joints: &mut [JointPose]) {
        let effector = joints.len() - 1;
        let effector_local = joints[effector].local_rotation();
        let mut parent = joints[0].parent_rotation;
        let mut position = joints[0].position;
        for (index, joint) in joints.iter_mut().enumerate() {
            let local = self.candidate.get(index).copied().unwrap_or(effector_local);
            joint.parent_rotation = parent;
            joint.position = position;
            joint.rotation = (parent * local).normalize();
            if index < effector {
                position += joint.rotation * self.offsets[index];
                parent = joint.rotation * self.links[index + 1];
            }
        }
    }
}

impl CcdSolver {
    /// One CCD sweep from the effector's parent back to the root. Returns
    /// the new error.
    ///
    /// A step at joint `i` moves only joint `i` and what hangs below it,
    /// and the steps after it are at `i`'s ancestors, which need only their
    /// own pose and the effector's position: so a step turns joint `i` and
    /// the effector, and one forward-kinematics pass at the end puts every
    /// joint in between where its unchanged local rotation says. Leaves the
    /// chain's local rotations in `candidate`.
    fn sweep(
        &mut self,
        joints: &mut [JointPose],
        constraints: &[JointConstraint],
        target: Vec3,
        settings: &CcdSettings,
        mut error: f32,
    ) -> f32 {
        let effector = joints.len() - 1;
        self.candidate.clear();
        self.candidate
            .extend(joints[..effector].iter().map(JointPose::local_rotation));
        let mut effector_position = joints[effector].position;
        let mut lowest_turned = None;
        for index in (0..effector).rev() {
            let constraint = constraints.get(index);
            let Some(turn) = step_turn(&joints[index], effector_position, target, constraint)
            else {
                continue;
            };
            let turn = match settings.max_step_angle {
                Some(max) => clamp_rotation_angle(turn, max.max(0.0)),
                None => turn,
            };
            let turn = match constraint {
                Some(constraint) if constraint.limit != JointLimit::Free => {
                    let joint = &joints[index];
                    let wanted = joint.parent_rotation.inverse() * turn * joint.rotation;
                    let allowed = joint.parent_rotation * constraint.clamp_local(wanted);
                    allowed * joint.rotation.inverse()
                }
                _ => turn,
            };
            let pivot = joints[index].position;
            let moved = pivot + turn * (effector_position - pivot);
            let moved_error = moved.distance(target);
            if moved_error >= error {
                // A clamped step can make things worse; never take one.
                continue;
            }
            let joint = &mut joints[index];
            joint.rotation = (turn * joint.rotation).normalize();
            self.candidate[index] = joint.local_rotation();
            effector_position = moved;
            lowest_turned = Some(index);
            error = moved_error;
            if error <= settings.tolerance {
                break;
            }
        }
        if lowest_turned.is_some() {
            self.write_candidate(joints);
            error = joints[effector].position.distance(target);
        }
        error
    }
}

/// The turn of one CCD step at `joint`: about its hinge axis when it has one
/// (both directions projected on the hinge plane), else the shortest arc.
#[inline]
fn step_turn(
    joint: &JointPose,
    effector: Vec3,
    target: Vec3,
    constraint: Option<&JointConstraint>,
) -> Option<Quat> {
    let to_effector = effector - joint.position;
    let to_target = target - joint.position;
    match constraint.and_then(|c| c.world_hinge_axis(joint.parent_rotation)) {
        Some(axis) => Some(turn_about(axis, to_effector, to_target)),
        None => Some(shortest_arc(direction(to_effector)?, direction(to_target)?)),
    }
}

fn constraint_is_finite(constraint: &JointConstraint) -> bool {
    let limit_finite = match constraint.limit {
        JointLimit::Free => true,
        JointLimit::Hinge {
            axis,
            min_angle,
            max_angle,
        } => axis.is_finite() && min_angle.is_finite() && max_angle.is_finite(),
        JointLimit::SwingTwist {
            twist_axis,
            max_swing,
            min_twist,
            max_twist,
        } => {
            twist_axis.is_finite()
                && max_swing.is_finite()
                && min_twist.is_finite()
                && max_twist.is_finite()
        }
    };
    constraint.rest.is_finite() && limit_finite
}
