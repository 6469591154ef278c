//! The pose transfer itself, on plain arrays (no ECS): rest-pose
//! compensated rotations in model space, limb directions matched, hips
//! translation scaled.

use core::f32::consts::FRAC_PI_2;

use bevy::math::{Quat, Vec3};
use bevy::prelude::ReflectDefault;
use bevy::reflect::Reflect;
use bevy::transform::components::Transform;

use super::humanoid::HumanoidBone;
use crate::solvers::{
    JointPose, TwoBoneSettings, direction, root_drop_to_reach, shortest_arc, solve_two_bone,
};

/// A skeleton as arrays, parents before children: the parent of each bone
/// (`None`: a child of the character root) and its rest (bind) local
/// transform.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct Skeleton {
    /// Parent index of each bone.
    pub parents: Vec<Option<usize>>,
    /// Rest local transform of each bone.
    pub rest: Vec<Transform>,
    /// Index of each humanoid bone (indexed like `Bone::ALL`), if mapped.
    pub humanoid: Vec<Option<usize>>,
}

/// Model-space (character root space) rotations and positions.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct ModelPose {
    /// Per bone.
    pub rotations: Vec<Quat>,
    /// Per bone.
    pub positions: Vec<Vec3>,
    /// Per bone (accumulated scale, for positions).
    pub scales: Vec<Vec3>,
}

/// Of bones with parent indices `parents`, `ancestor` is above `bone` (its
/// parent, or further up). (At most every bone is walked: parents given by
/// hand may loop.)
pub(crate) fn is_above(parents: &[Option<usize>], ancestor: usize, bone: usize) -> bool {
    let mut current = parents.get(bone).copied().flatten();
    for _ in 0..parents.len() {
        match current {
            Some(parent) if parent == ancestor => return true,
            Some(parent) => current = parents.get(parent).copied().flatten(),
            None => return false,
        }
    }
    false
}

impl Skeleton {
    /// `ancestor` is above `bone` (its parent, or further up).
    pub(crate) fn is_above(&self, ancestor: usize, bone: usize) -> bool {
        is_above(&self.parents, ancestor, bone)
    }

    /// Model-space pose of local transforms `locals` (forward kinematics;
    /// scale is applied to positions).
    pub fn model_pose(&self, locals: &[Transform], out: &mut ModelPose) {
        out.rotations.clear();
        out.positions.clear();
        out.scales.clear();
        for (index, local) in locals.iter().enumerate() {
            let (rotation, position, scale) = match self.parents[index] {
                Some(parent) => (
                    out.rotations[parent] * local.rotation,
                    out.positions[parent]
                        + out.rotations[parent] * (out.scales[parent] * local.translation),
                    out.scales[parent] * local.scale,
                ),
                None => (local.rotation, local.translation, local.scale),
            };
            out.rotations.push(rotation.normalize());
            out.positions.push(position);
            out.scales.push(scale);
        }
    }

    /// The humanoid bone's index in this skeleton.
    pub fn bone(&self, bone: HumanoidBone) -> Option<usize> {
        self.humanoid.get(bone.index()).copied().flatten()
    }

    /// Leg length in the rest pose (hip joint to knee to ankle, the longer
    /// leg): what scales root motion and foot positions. Rigs put their
    /// hips joint anywhere relative to the legs (KayKit's sits well below
    /// its thighs), so the legs themselves are the measure; without legs,
    /// the hips' height above the ankles.
    pub fn leg_length(&self, rest: &ModelPose) -> Option<f32> {
        use HumanoidBone::*;
        let leg = |[upper, lower, foot]: [HumanoidBone; 3]| -> Option<f32> {
            let [u, l, f] = [upper, lower, foot].map(|b| self.bone(b).map(|i| rest.positions[i]));
            Some(u?.distance(l?) + l?.distance(f?))
        };
        let legs = [
            leg([UpperLegL, LowerLegL, FootL]),
            leg([UpperLegR, LowerLegR, FootR]),
        ];
        let length = legs.into_iter().flatten().fold(0.0f32, f32::max);
        if length > 1e-6 {
            return Some(length);
        }
        let hips = rest.positions[self.bone(Hips)?];
        Some((hips.y - self.ankle_level(rest)?).abs()).filter(|h| *h > 1e-6)
    }

    /// Height of the lowest foot joint (ankle) in the rest pose: where the
    /// ankles are when the character stands.
    pub fn ankle_level(&self, rest: &ModelPose) -> Option<f32> {
        [HumanoidBone::FootL, HumanoidBone::FootR]
            .iter()
            .filter_map(|bone| self.bone(*bone))
            .map(|index| rest.positions[index].y)
            .min_by(f32::total_cmp)
    }
}

/// The humanoid bone whose direction from `bone` a limb is checked and
/// matched by.
pub fn direction_child(bone: HumanoidBone) -> Option<HumanoidBone> {
    use HumanoidBone::*;
    Some(match bone {
        Spine => Chest,
        Chest => Neck,
        Neck => Head,
        UpperLegL => LowerLegL,
        LowerLegL => FootL,
        FootL => ToeL,
        UpperLegR => LowerLegR,
        LowerLegR => FootR,
        FootR => ToeR,
        ShoulderL => UpperArmL,
        UpperArmL => LowerArmL,
        LowerArmL => HandL,
        ShoulderR => UpperArmR,
        UpperArmR => LowerArmR,
        LowerArmR => HandR,
        _ => return None,
    })
}

/// Options of [`Transfer::transfer_pose`].
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Default)]
pub struct TransferSettings {
    /// Compensate rest poses and match limb directions (`false`: copy local
    /// rotations as they are, to see what compensation is for; the hips
    /// then keep their rest translation, and `root_motion_scale` and
    /// `foot_contact` do nothing).
    pub compensate: bool,
    /// Multiplies the hips translation, per axis, after scaling by the ratio
    /// of leg lengths ([`Transfer::scale`]).
    pub root_motion_scale: Vec3,
    /// Contact pass: after the transfer, drive each foot with the two-bone
    /// solver to the source foot's offset from its hip joint, scaled by the
    /// same ratio, from the target's hip joint (and its height above the
    /// ground, scaled alike); with the hips' motion scaled alike, a
    /// shorter- or longer-legged character does not skate or sink. (Not
    /// by `root_motion_scale`, which scales the hips alone: in place, the
    /// feet step under the hips as the source's do.) Leg directions then
    /// follow the feet.
    pub foot_contact: bool,
}

impl Default for TransferSettings {
    fn default() -> Self {
        Self {
            compensate: true,
            root_motion_scale: Vec3::ONE,
            foot_contact: false,
        }
    }
}

/// Scratch and rest data of one source/target pair.
#[derive(Clone, Debug, Default, Reflect)]
pub struct Transfer {
    /// The source skeleton's rest pose in model space, turned onto the
    /// target's where the two stand differently in their roots (see
    /// `Transfer::new`).
    pub source_rest: ModelPose,
    /// The target skeleton's rest pose in model space.
    pub target_rest: ModelPose,
    source_pose: ModelPose,
    target_pose: ModelPose,
    target_rotations: Vec<Quat>,
    /// For each target bone, the humanoid bone and source bone it follows.
    mapped_source: Vec<Option<(HumanoidBone, usize)>>,
    /// The target's bones that a limb's end carries (see [`CarriedBone`]).
    carried: Vec<CarriedBone>,
    /// The source's limb ends that carry a bone, and that bone: the source
    /// animates the carried bone (its foot control bone), whose turn is
    /// then the end's (the leaf only follows the shin).
    source_carried: Vec<(usize, usize)>,
    /// The turn from the source's model space onto the target's
    /// ([`model_turn`]); `None` where they stand alike. The source's
    /// model-space poses (`source_rest`, `source_pose`) are turned by it.
    facing: Option<Quat>,
}

/// The turn that takes the source's model space onto the target's, judged
/// by their rest poses: first its up (the hips to the head, else to the
/// neck, chest or spine) onto the target's, each taken as the nearest of
/// the six axes (an armature node turned a quarter about X, as Blender
/// exports a Z-up rig, and the source named by that node); then about the
/// target's up, the way it faces by its sides (the right thigh to the left
/// one; else the upper arms, else the shoulders), within 10 degrees of a
/// quarter turn that quarter turn (rigs stand a little turned each in its
/// own way, which is not a way of facing). `None` where they stand alike.
/// A node above the hips turned in the file (a visual child turned to face
/// along +X), or an exporter's convention, turns one model space from the
/// other; the source's model-space pose is taken through this into the
/// target's.
fn model_turn(
    (source, source_rest): (&Skeleton, &ModelPose),
    (target, target_rest): (&Skeleton, &ModelPose),
) -> Option<Quat> {
    use HumanoidBone::*;
    let at =
        |skeleton: &Skeleton, rest: &ModelPose, bone| Some(rest.positions[skeleton.bone(bone)?]);
    // The nearest axis to the way from the hips up the spine.
    let up_axis = |skeleton: &Skeleton, rest: &ModelPose| -> Option<Vec3> {
        let hips = at(skeleton, rest, Hips)?;
        let above = [Head, Neck, Chest, Spine]
            .into_iter()
            .find_map(|bone| at(skeleton, rest, bone))?;
        nearest_axis(above - hips)
    };
    let target_up = up_axis(target, target_rest);
    let upright = match (up_axis(source, source_rest), target_up) {
        (Some(from), Some(to)) if from == -to => {
            // Upside down: half a turn about an axis across both.
            Quat::from_axis_angle(from.any_orthonormal_vector(), core::f32::consts::PI)
        }
        (Some(from), Some(to)) if from != to => Quat::from_rotation_arc(from, to),
        _ => Quat::IDENTITY,
    };
    let up = target_up.unwrap_or(Vec3::Y);
    let side =
        |skeleton: &Skeleton, rest: &ModelPose, turn: Quat, [left, right]: [HumanoidBone; 2]| {
            let across = turn * (at(skeleton, rest, left)? - at(skeleton, rest, right)?);
            (across - up * across.dot(up)).try_normalize()
        };
    let facing = [
        [UpperLegL, UpperLegR],
        [UpperArmL, UpperArmR],
        [ShoulderL, ShoulderR],
    ]
    .into_iter()
    .find_map(|pair| {
        Some((
            side(source, source_rest, upright, pair)?,
            side(target, target_rest, Quat::IDENTITY, pair)?,
        ))
    })
    .map_or(0.0, |(from, to)| {
        let angle = from.cross(to).dot(up).atan2(from.dot(to));
        let quarters = (angle / FRAC_PI_2).round();
        if (angle - quarters * FRAC_PI_2).abs() < 10f32.to_radians() {
            quarters * FRAC_PI_2
        } else {
            angle
        }
    });
    let turn = if facing == 0.0 {
        upright
    } else {
        Quat::from_axis_angle(up, facing) * upright
    };
    (turn != Quat::IDENTITY).then_some(turn)
}

/// `pose` (model space) turned by `turn` about the model's origin.
fn turn_model_pose(pose: &mut ModelPose, turn: Quat) {
    for (rotation, position) in pose.rotations.iter_mut().zip(&mut pose.positions) {
        *rotation = (turn * *rotation).normalize();
        *position = turn * *position;
    }
}

/// The one of `±X`, `±Y`, `±Z` nearest to `v`; `None` for no direction.
fn nearest_axis(v: Vec3) -> Option<Vec3> {
    let along = v.abs();
    let axis = if along.x >= along.y && along.x >= along.z {
        Vec3::X * v.x.signum()
    } else if along.y >= along.z {
        Vec3::Y * v.y.signum()
    } else {
        Vec3::Z * v.z.signum()
    };
    (v.length_squared() > 0.0 && v.is_finite()).then_some(axis)
}

/// A bone of the target that is not part of a limb but stands where the
/// limb ends, as Blender's IK control bones do (`Foot.L` under `Root` while
/// the shin ends in a leaf `LowerLeg.L_end`): the skin of the foot hangs
/// from it, so it moves with the limb's end, keeping its rest offset. On
/// a source it is the other way round: the animation turns the carried
/// bone, and the end's turn is read from it.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct CarriedBone {
    /// The carried bone's index in the target skeleton.
    pub bone: usize,
    /// The limb's end (the foot or hand the humanoid map names) that
    /// carries it.
    pub by: usize,
    /// Its rest rotation in the end's frame.
    rotation: Quat,
    /// Its rest offset from the end, in the end's frame (model units).
    offset: Vec3,
    /// Its children that the transfer drives (they keep their model
    /// rotation when it moves).
    mapped_children: Vec<usize>,
}

/// Finds the [`CarriedBone`]s of `skeleton` (rest pose `rest`): for each
/// limb whose end is a leaf, the nearest bone within 5 % of the limb's
/// length of that end that is neither the limb's, nor above or below it,
/// nor a humanoid bone.
fn find_carried_bones(skeleton: &Skeleton, rest: &ModelPose) -> Vec<CarriedBone> {
    use HumanoidBone::*;
    let is_ancestor = |ancestor: usize, mut bone: usize| loop {
        if bone == ancestor {
            return true;
        }
        match skeleton.parents[bone] {
            Some(parent) => bone = parent,
            None => return false,
        }
    };
    let mapped = |bone: usize| skeleton.humanoid.contains(&Some(bone));
    let mut carried = Vec::new();
    for (limb, end) in [
        (UpperLegL, FootL),
        (UpperLegR, FootR),
        (UpperArmL, HandL),
        (UpperArmR, HandR),
    ] {
        let (Some(limb), Some(end)) = (skeleton.bone(limb), skeleton.bone(end)) else {
            continue;
        };
        if skeleton.parents.contains(&Some(end)) || !is_ancestor(limb, end) {
            continue;
        }
        let mut length = 0.0;
        let mut bone = end;
        while bone != limb
            && let Some(parent) = skeleton.parents[bone]
        {
            length += rest.positions[bone].distance(rest.positions[parent]);
            bone = parent;
        }
        let at = rest.positions[end];
        let found = (0..skeleton.parents.len())
            .filter(|&bone| !mapped(bone) && !is_ancestor(bone, end) && !is_ancestor(limb, bone))
            .map(|bone| (bone, rest.positions[bone].distance(at)))
            .filter(|&(_, distance)| distance <= 0.05 * length)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((bone, _)) = found {
            let end_rotation = rest.rotations[end].inverse();
            carried.push(CarriedBone {
                bone,
                by: end,
                rotation: (end_rotation * rest.rotations[bone]).normalize(),
                offset: end_rotation * (rest.positions[bone] - at),
                mapped_children: (0..skeleton.parents.len())
                    .filter(|&child| skeleton.parents[child] == Some(bone) && mapped(child))
                    .collect(),
            });
        }
    }
    carried
}

impl Transfer {
    /// Prepares a pair (rest poses in model space; the source's turned onto
    /// the target's where its up or the way it faces is another, as a Z-up
    /// armature node or a turned visual child makes it).
    pub fn new(source: &Skeleton, target: &Skeleton) -> Self {
        let mut transfer = Self::default();
        source.model_pose(&source.rest, &mut transfer.source_rest);
        target.model_pose(&target.rest, &mut transfer.target_rest);
        transfer.facing = model_turn(
            (source, &transfer.source_rest),
            (target, &transfer.target_rest),
        );
        if let Some(turn) = transfer.facing {
            turn_model_pose(&mut transfer.source_rest, turn);
        }
        transfer.mapped_source = vec![None; target.rest.len()];
        for bone in HumanoidBone::ALL {
            if let (Some(s), Some(t)) = (source.bone(bone), target.bone(bone)) {
                transfer.mapped_source[t] = Some((bone, s));
            }
        }
        transfer.carried = find_carried_bones(target, &transfer.target_rest);
        transfer.source_carried = find_carried_bones(source, &transfer.source_rest)
            .into_iter()
            .map(|carried| (carried.by, carried.bone))
            .collect();
        transfer
    }

    /// The source bone whose model-space turn from rest is source bone
    /// `bone`'s: the bone it carries, if it is a limb's end that carries
    /// one, else itself.
    fn source_turning(&self, bone: usize) -> usize {
        self.source_carried
            .iter()
            .find(|(end, _)| *end == bone)
            .map_or(bone, |(_, carried)| *carried)
    }

    /// The target's bones that a limb's end carries ([`CarriedBone`]).
    pub fn carried_bones(&self) -> &[CarriedBone] {
        &self.carried
    }

    /// The source's limb ends whose turn is read from another bone (a
    /// foot or hand control standing where a leaf end is), as `(end,
    /// bone)`.
    pub fn source_carried_bones(&self) -> &[(usize, usize)] {
        &self.source_carried
    }

    /// The target's local transforms for the source's local transforms
    /// `source_locals`, written into `target_locals` (which starts as the
    /// target's rest; bones that are not mapped keep their rest).
    ///
    /// Per mapped bone: its model-space change from the source's rest,
    /// `S * S_rest^-1`, is applied to the target's rest, `T = D * T_rest`;
    /// then the bone is swung so its direction to its limb child matches
    /// the source's exactly. The hips move by the source's hips translation
    /// from rest, scaled by the ratio of leg lengths ([`Self::scale`]).
    pub fn transfer_pose(
        &mut self,
        source: &Skeleton,
        source_locals: &[Transform],
        target: &Skeleton,
        settings: &TransferSettings,
        target_locals: &mut Vec<Transform>,
    ) {
        target_locals.clear();
        target_locals.extend_from_slice(&target.rest);
        if !settings.compensate {
            for bone in HumanoidBone::ALL {
                if let (Some(s), Some(t)) = (source.bone(bone), target.bone(bone)) {
                    target_locals[t].rotation = source_locals[s].rotation;
                }
            }
            self.carry_bones(target, target_locals);
            return;
        }
        source.model_pose(source_locals, &mut self.source_pose);
        if let Some(turn) = self.facing {
            turn_model_pose(&mut self.source_pose, turn);
        }

        // Model rotations of the target, parents first.
        self.target_rotations.clear();
        for (index, local) in target_locals.iter_mut().enumerate() {
            let parent_rotation =
                target.parents[index].map_or(Quat::IDENTITY, |p| self.target_rotations[p]);
            let rotation = match self.mapped_source.get(index).copied().flatten() {
                Some((bone, s)) => {
                    let turning = self.source_turning(s);
                    let change = self.source_pose.rotations[turning]
                        * self.source_rest.rotations[turning].inverse();
                    let mut rotation = (change * self.target_rest.rotations[index]).normalize();
                    if let Some(child) = direction_child(bone)
                        && let (Some(sc), Some(tc)) = (source.bone(child), target.bone(child))
                    {
                        let wanted = direction(
                            self.source_pose.positions[sc] - self.source_pose.positions[s],
                        );
                        // The rest offset to the child, in the bone's frame, turned by the new rotation.
                        let rest_offset = self.target_rest.rotations[index].inverse()
                            * (self.target_rest.positions[tc] - self.target_rest.positions[index]);
                        let current = direction(rotation * rest_offset);
                        if let (Some(wanted), Some(current)) = (wanted, current) {
                            rotation = (shortest_arc(current, wanted) * rotation).normalize();
                        }
                    }
                    rotation
                }
                None => (parent_rotation * target.rest[index].rotation).normalize(),
            };
            local.rotation = (parent_rotation.inverse() * rotation).normalize();
            self.target_rotations.push(rotation);
        }

        // Hips: the source's translation from rest, scaled by leg length.
        if let (Some(s), Some(t)) = (
            source.bone(HumanoidBone::Hips),
            target.bone(HumanoidBone::Hips),
        ) {
            let ratio = self.scale(source, target);
            let moved = self.source_pose.positions[s] - self.source_rest.positions[s];
            let position =
                self.target_rest.positions[t] + moved * ratio * settings.root_motion_scale;
            // Into the hips' parent frame (scaled, under a x100 armature).
            let parent = target.parents[t];
            let (parent_rotation, parent_position, parent_scale) =
                parent.map_or((Quat::IDENTITY, Vec3::ZERO, Vec3::ONE), |p| {
                    (
                        self.target_rotations[p],
                        self.target_rest.positions[p],
                        self.target_rest.scales[p],
                    )
                });
            let local = parent_rotation.inverse() * (position - parent_position) / parent_scale;
            if local.is_finite() {
                target_locals[t].translation = local;
            }
        }
        if settings.foot_contact {
            self.plant_feet(source, target, target_locals);
        }
        self.carry_bones(target, target_locals);
    }

    /// Moves each [`CarriedBone`] with the limb's end that carries it, at
    /// its rest offset from it.
    fn carry_bones(&mut self, target: &Skeleton, target_locals: &mut [Transform]) {
        if self.carried.is_empty() {
            return;
        }
        target.model_pose(target_locals, &mut self.target_pose);
        let pose = &self.target_pose;
        for carried in &self.carried {
            let end_rotation = pose.rotations[carried.by];
            let rotation = (end_rotation * carried.rotation).normalize();
            let position = pose.positions[carried.by] + end_rotation * carried.offset;
            let (parent_rotation, parent_position, parent_scale) = target.parents[carried.bone]
                .map_or((Quat::IDENTITY, Vec3::ZERO, Vec3::ONE), |p| {
                    (pose.rotations[p], pose.positions[p], pose.scales[p])
                });
            let local_rotation = (parent_rotation.inverse() * rotation).normalize();
            let local_translation =
                parent_rotation.inverse() * (position - parent_position) / parent_scale;
            if !(local_rotation.is_finite() && local_translation.is_finite()) {
                continue;
            }
            target_locals[carried.bone].rotation = local_rotation;
            target_locals[carried.bone].translation = local_translation;
            for &child in &carried.mapped_children {
                target_locals[child].rotation =
                    (rotation.inverse() * pose.rotations[child]).normalize();
            }
        }
    }

    /// The ratio of the target's leg length to the source's
    /// ([`Skeleton::leg_length`]), 1 where either has none.
    pub fn scale(&self, source: &Skeleton, target: &Skeleton) -> f32 {
        match (
            source.leg_length(&self.source_rest),
            target.leg_length(&self.target_rest),
        ) {
            (Some(source_height), Some(target_height)) => target_height / source_height,
            _ => 1.0,
        }
    }

    /// The contact pass (see [`TransferSettings::foot_contact`]).
    fn plant_feet(
        &mut self,
        source: &Skeleton,
        target: &Skeleton,
        target_locals: &mut [Transform],
    ) {
        use HumanoidBone::*;
        // (By the legs' ratio alone: `root_motion_scale` is the hips'; a
        // foot keeps its steps, from the hip wherever it went.)
        let scale = self.scale(source, target);
        let source_level = source.ankle_level(&self.source_rest).unwrap_or(0.0);
        let target_level = target.ankle_level(&self.target_rest).unwrap_or(0.0);
        // Each leg: its bones, the goal of its foot.
        let mut legs: Vec<([usize; 3], Vec3)> = Vec::with_capacity(2);
        target.model_pose(target_locals, &mut self.target_pose);
        for [upper, lower, foot] in [[UpperLegL, LowerLegL, FootL], [UpperLegR, LowerLegR, FootR]] {
            let (Some(source_hip), Some(source_foot), Some(u), Some(l), Some(f)) = (
                source.bone(upper),
                source.bone(foot),
                target.bone(upper),
                target.bone(lower),
                target.bone(foot),
            ) else {
                continue;
            };
            // The solver needs a parent path: thigh -> shin -> foot (a
            // twist segment between is carried with the bone above it).
            if !target.is_above(u, l) || !target.is_above(l, f) {
                continue;
            }
            // Across the ground: the source foot's offset from its hip
            // joint, scaled, from the target's hip joint (rigs of other
            // widths keep their stance). Up: its height above the standing
            // ankle level, scaled.
            let source_foot = self.source_pose.positions[source_foot];
            let offset = (source_foot - self.source_pose.positions[source_hip]) * scale;
            let mut goal = self.target_pose.positions[u] + offset;
            goal.y = (source_foot.y - source_level) * scale + target_level;
            legs.push(([u, l, f], goal));
        }
        // Lower the hips as far as the most stretched leg needs.
        let drop = legs
            .iter()
            .map(|(bones, goal)| root_drop_to_reach(&self.leg(target, *bones), *goal, Vec3::Y))
            .fold(0.0f32, f32::min);
        if drop < 0.0
            && let Some(hips) = target.bone(Hips)
        {
            let (parent_rotation, parent_scale) = target.parents[hips]
                .map_or((Quat::IDENTITY, Vec3::ONE), |p| {
                    (self.target_pose.rotations[p], self.target_pose.scales[p])
                });
            target_locals[hips].translation +=
                parent_rotation.inverse() * (Vec3::Y * drop) / parent_scale;
            target.model_pose(target_locals, &mut self.target_pose);
        }
        for ([u, l, f], goal) in legs {
            let mut leg = self.leg(target, [u, l, f]);
            let foot_rotation = leg[2].rotation;
            let bend = leg[1].position - 0.5 * (leg[0].position + leg[2].position);
            let settings = TwoBoneSettings {
                pole: Some(leg[1].position + bend),
                ..Default::default()
            };
            solve_two_bone(&mut leg, goal, &settings);
            let locals = [
                leg[0].local_rotation(),
                leg[1].local_rotation(),
                (leg[2].parent_rotation.inverse() * foot_rotation).normalize(),
            ];
            if locals.iter().all(|q| q.is_finite()) {
                for (index, rotation) in [u, l, f].into_iter().zip(locals) {
                    target_locals[index].rotation = rotation;
                }
            }
        }
    }

    /// The target leg `[thigh, shin, foot]` as solver joints, from the
    /// current target model pose (each with its own parent's rotation: a
    /// twist segment may hang between).
    fn leg(&self, target: &Skeleton, bones: [usize; 3]) -> [JointPose; 3] {
        let pose = &self.target_pose;
        bones.map(|bone| {
            let parent_rotation =
                target.parents[bone].map_or(Quat::IDENTITY, |p| pose.rotations[p]);
            JointPose::new(pose.positions[bone], pose.rotations[bone], parent_rotation)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two thighs 0.2 apart, the left one on the side `left` (in the
    /// horizontal plane), as a skeleton and its rest pose.
    fn hips_facing(left: Vec3) -> (Skeleton, ModelPose) {
        let mut skeleton = Skeleton {
            parents: vec![None, None],
            rest: vec![
                Transform::from_translation(0.1 * left),
                Transform::from_translation(-0.1 * left),
            ],
            humanoid: vec![None; HumanoidBone::ALL.len()],
        };
        skeleton.humanoid[HumanoidBone::UpperLegL.index()] = Some(0);
        skeleton.humanoid[HumanoidBone::UpperLegR.index()] = Some(1);
        let mut rest = ModelPose::default();
        skeleton.model_pose(&skeleton.rest.clone(), &mut rest);
        (skeleton, rest)
    }

    #[test]
    fn a_turned_skeleton_is_turned_back_to_the_other() {
        let (target, target_rest) = hips_facing(Vec3::X);
        for (turn, wanted) in [
            // Alike, or a few degrees apart: none.
            (0.0, 0.0),
            (0.1, 0.0),
            // A quarter turn, nearly: exactly.
            (FRAC_PI_2 + 0.05, -FRAC_PI_2),
            (-FRAC_PI_2, FRAC_PI_2),
            // Half a turn; and a turn of its own.
            (core::f32::consts::PI, core::f32::consts::PI),
            (0.5, -0.5),
        ] {
            let (source, source_rest) = hips_facing(Quat::from_rotation_y(turn) * Vec3::X);
            let facing = model_turn((&source, &source_rest), (&target, &target_rest));
            let angle = facing.map_or(0.0, |facing| {
                let (axis, angle) = facing.to_axis_angle();
                angle * axis.y.signum()
            });
            let apart = (angle - wanted).abs();
            assert!(
                apart < 1e-5 || (apart - 2.0 * core::f32::consts::PI).abs() < 1e-5,
                "turned {turn}: {facing:?}"
            );
            assert_eq!(facing.is_none(), wanted == 0.0, "turned {turn}");
        }
        // Without sides to judge by: none.
        let (mut sideless, rest) = hips_facing(Vec3::Z);
        sideless.humanoid[HumanoidBone::UpperLegR.index()] = None;
        assert_eq!(
            model_turn((&sideless, &rest), (&target, &target_rest)),
            None
        );
    }
}
