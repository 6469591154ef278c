//! Measuring and correcting a solve under a non-uniform or mirroring
//! scale: there the solvers' world rotations do not compose into local
//! rotations as they assume, so where the end really lands is measured
//! with the full transforms, and corrected by a few Newton steps on where
//! the solver aims. Used by the chains and by foot planting's legs.

use bevy::ecs::entity::Entity;
use bevy::math::{Mat3, Quat, Vec3};
use bevy::transform::components::Transform;

use crate::hierarchy::{HierarchyReader, WorldPose, uniform_scale};
use crate::solvers::{JointPose, TwoBoneSettings, chain_reach, chain_span, span_of};

/// What measuring a scaled chain's result takes: the world pose of its
/// root's parent, and each joint's pre-IK local transform and world pose.
#[derive(Default)]
pub(crate) struct ScaledStart {
    pub parent: WorldPose,
    pub locals: Vec<Transform>,
    pub poses: Vec<JointPose>,
}

impl ScaledStart {
    /// Where the chain's end really lands with the local rotations of the
    /// solved world poses `poses`.
    pub fn landed(&self, poses: &[JointPose]) -> Vec3 {
        self.landed_with(poses.iter().map(JointPose::local_rotation))
    }

    /// Where the chain's end really lands with the joints' local rotations
    /// `rotations` (root first).
    pub fn landed_with(&self, rotations: impl IntoIterator<Item = Quat>) -> Vec3 {
        self.positions(rotations)
            .last()
            .unwrap_or_else(|| self.parent.translation())
    }

    /// The chain's end's world pose with the joints' local rotations
    /// `rotations` (root first), by the full transforms.
    pub fn landed_pose_with(&self, rotations: impl IntoIterator<Item = Quat>) -> WorldPose {
        let mut pose = self.parent;
        for (local, rotation) in self.locals.iter().zip(rotations) {
            pose = pose.child(&local.with_rotation(rotation));
        }
        pose
    }

    /// [`correct`](Self::correct) for a two-bone chain that `solve` solves
    /// (from the start, toward an aim, with the settings it is given)
    /// with `settings`: corrected toward `target`; then, where its middle
    /// joint lands across the root-to-end line from `pole` (the pole as
    /// given: a mirror turns the solve's bend the other way), solved again
    /// with the pole across the line, and that kept where its knee is on
    /// the pole's side and it lands as near. Returns how far the one kept
    /// lands from `target`, measured.
    pub fn correct_two_bone(
        &self,
        joints: &mut [JointPose; 3],
        target: Vec3,
        tolerance: f32,
        (settings, pole): (TwoBoneSettings, Option<Vec3>),
        solve: impl Fn(&mut [JointPose; 3], Vec3, &TwoBoneSettings),
    ) -> f32 {
        let solve = &solve;
        let solve_with = |settings: TwoBoneSettings| {
            move |poses: &mut [JointPose], aim: Vec3| {
                let mut three = [poses[0], poses[1], poses[2]];
                solve(&mut three, aim, &settings);
                poses.copy_from_slice(&three);
            }
        };
        let mut measured = self.correct(joints, target, tolerance, solve_with(settings));
        if let Some(pole) = pole
            && self.knee_away_from(joints, pole)
        {
            let across = TwoBoneSettings {
                pole: Some(self.pole_across(target, pole)),
                ..settings
            };
            let mut other = [self.poses[0], self.poses[1], self.poses[2]];
            solve(&mut other, target, &across);
            let error = self.correct(&mut other, target, tolerance, solve_with(across));
            if !self.knee_away_from(&other, pole) && error <= measured.max(tolerance) {
                *joints = other;
                measured = error;
            }
        }
        measured
    }

    /// Where the two-bone chain `joints` really puts its middle joint (by
    /// the full transforms), it is across the root-to-end line from
    /// `pole`: a mirror turns the solve's bend the other way (its
    /// rotations turn the mirrored frame the other way round).
    fn knee_away_from(&self, joints: &[JointPose; 3], pole: Vec3) -> bool {
        let [hip, knee] = [0, 1].map(|bone| joints[bone].local_rotation());
        let knee = self.landed_pose_with([hip, knee]).translation();
        let (hip, ankle) = (self.poses[0].position, self.landed(joints));
        let Some(line) = (ankle - hip).try_normalize() else {
            return false;
        };
        let off = |point: Vec3| (point - hip) - line * line.dot(point - hip);
        off(knee).dot(off(pole)) < 0.0
    }

    /// `pole` as the solve must be given it for the middle joint to bend
    /// toward it under a mirroring parent, `None` when the root's parent
    /// does not mirror: the solve's turns `T` turn the bones by `D T D^-1`,
    /// `D` the parent's linear part over its rotation (a reflection under
    /// a mirror), so the bend it makes toward `D^-1` of the pole's offset
    /// lands toward the pole.
    pub fn pole_through_mirror(&self, pole: Vec3) -> Option<Vec3> {
        let linear = Mat3::from(self.parent.affine.matrix3);
        if linear.determinant() >= 0.0 {
            return None;
        }
        let turn_apart = linear * Mat3::from_quat(self.parent.rotation).transpose();
        let hip = self.poses[0].position;
        let mapped = hip + turn_apart.inverse() * (pole - hip);
        mapped.is_finite().then_some(mapped)
    }

    /// `pole` mirrored across the line from the chain's root to `target`:
    /// solved toward it, a knee the mirror turns the other way lands on
    /// `pole`'s side.
    fn pole_across(&self, target: Vec3, pole: Vec3) -> Vec3 {
        let hip = self.poses[0].position;
        let line = (target - hip).normalize_or_zero();
        let on_line = hip + line * line.dot(pole - hip);
        2.0 * on_line - pole
    }

    /// How near the chain folds and how far it reaches, measured, for
    /// telling a target out of reach from one the scale kept it off: a
    /// non-uniform scale makes a bone's world length depend on its
    /// direction, so the nearer of the pre-IK pose's fold and the
    /// solution's (`solved`), and the longer of their reaches: `(fold,
    /// reach)`, as [`chain_span`] gives them unscaled.
    pub fn span(&self, solved: &[JointPose]) -> (f32, f32) {
        let (posed_fold, posed_reach) = chain_span(&self.poses);
        let (solved_fold, solved_reach) = span_of(self.bones_with(solved));
        (posed_fold.min(solved_fold), posed_reach.max(solved_reach))
    }

    /// The chain's bones' world lengths, measured, with the joints' local
    /// rotations those of `solved` (root first).
    fn bones_with(&self, solved: &[JointPose]) -> impl Iterator<Item = f32> {
        let mut positions = self.positions(solved.iter().map(JointPose::local_rotation));
        let mut previous = positions.next().unwrap_or_default();
        positions.map(move |position| {
            let bone = position.distance(previous);
            previous = position;
            bone
        })
    }

    /// Each joint's world position, root first, with the joints' local
    /// rotations `rotations`, by the full transforms.
    fn positions(&self, rotations: impl IntoIterator<Item = Quat>) -> impl Iterator<Item = Vec3> {
        let mut pose = self.parent;
        self.locals
            .iter()
            .zip(rotations)
            .map(move |(local, rotation)| {
                pose = pose.child(&local.with_rotation(rotation));
                pose.translation()
            })
    }

    /// Corrects `poses`, a solution toward `target`, for the scale, by
    /// Newton's method on where the end lands as a function of where the
    /// solver aims: each step measures that function's derivative (three
    /// solves aimed a little aside), aims anew, and re-solves from the
    /// start pose (`solve(poses, aim)`); the best try is kept. Returns how
    /// far that one lands from the target, measured.
    pub fn correct(
        &self,
        poses: &mut [JointPose],
        target: Vec3,
        tolerance: f32,
        mut solve: impl FnMut(&mut [JointPose], Vec3),
    ) -> f32 {
        /// Newton steps: each costs four solves; a smooth scale needs two
        /// or three.
        const STEPS: usize = 4;
        /// Longest chain corrected (the best try is kept on the stack).
        const MAX_JOINTS: usize = 32;
        let mut landed = self.landed(poses);
        let mut best_error = landed.distance(target);
        if poses.len() > MAX_JOINTS || self.poses.len() != poses.len() {
            return best_error;
        }
        let mut best = [JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY); MAX_JOINTS];
        best[..poses.len()].copy_from_slice(poses);
        let reach = chain_reach(&self.poses);
        let step = 1e-3 * reach;
        let mut aim = target;
        let mut try_aim = |poses: &mut [JointPose], aim: Vec3| {
            poses.copy_from_slice(&self.poses);
            solve(poses, aim);
            self.landed(poses)
        };
        // A target beyond the reach the solver knows has the chain
        // stretched straight, where moving the aim changes nothing; under
        // the scale the straight chain may reach past it. Then the aim
        // starts as far inside the solver's reach as the target is inside
        // the stretched one, where the solve bends and Newton has a slope.
        let root = self.poses.first().map_or(target, |pose| pose.position);
        let (wanted, stretched) = ((target - root).length(), (landed - root).length());
        if best_error > tolerance && wanted > reach && wanted < stretched {
            aim = root + (target - root) * (reach / stretched);
            landed = try_aim(poses, aim);
            let error = landed.distance(target);
            if error < best_error {
                best_error = error;
                best[..poses.len()].copy_from_slice(poses);
            }
        }
        for _ in 0..STEPS {
            if best_error <= tolerance || !landed.is_finite() || step <= 0.0 {
                break;
            }
            let columns = [Vec3::X, Vec3::Y, Vec3::Z]
                .map(|axis| (try_aim(poses, aim + axis * step) - landed) / step);
            let derivative = Mat3::from_cols(columns[0], columns[1], columns[2]);
            let miss = target - landed;
            let correction = if derivative.determinant().abs() > 1e-6 {
                derivative.inverse() * miss
            } else {
                miss
            };
            if !correction.is_finite() {
                break;
            }
            aim += correction;
            landed = try_aim(poses, aim);
            let error = landed.distance(target);
            if error < best_error {
                best_error = error;
                best[..poses.len()].copy_from_slice(poses);
            }
        }
        poses.copy_from_slice(&best[..poses.len()]);
        best_error
    }
}

/// The nearest ancestor of `root` whose own scale is not uniform (the one
/// to name), else `root`'s parent.
pub(crate) fn scaled_ancestor(root: Entity, hierarchy: &HierarchyReader) -> Entity {
    let parent = hierarchy.parent(root).unwrap_or(root);
    hierarchy
        .nearest_up(parent, |transform| !uniform_scale(transform.scale))
        .unwrap_or(parent)
}
