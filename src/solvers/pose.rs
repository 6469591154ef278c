use bevy::math::{Quat, Vec3, Vec3A};

use super::all_finite;

/// World-space pose of one joint of a chain.
///
/// `parent_rotation` is the world rotation of the frame the joint's local
/// rotation is expressed in (its parent's world rotation). Keeping it here lets
/// a solver read and limit local rotations without knowing the hierarchy, and
/// lets a chain skip rigid in-between bones (a twist bone between two chain
/// joints simply stays rigid with the joint above it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointPose {
    /// World-space position of the joint's origin.
    pub position: Vec3,
    /// World-space rotation of the joint.
    pub rotation: Quat,
    /// World-space rotation of the joint's parent frame.
    pub parent_rotation: Quat,
}

impl JointPose {
    /// A joint at `position` with world rotation `rotation` whose parent frame
    /// has world rotation `parent_rotation`.
    pub fn new(position: Vec3, rotation: Quat, parent_rotation: Quat) -> Self {
        Self {
            position,
            rotation,
            parent_rotation,
        }
    }

    /// The joint's rotation relative to its parent frame: what goes into its
    /// `Transform::rotation`.
    #[inline]
    pub fn local_rotation(&self) -> Quat {
        (self.parent_rotation.inverse() * self.rotation).normalize()
    }

    /// Every part of the pose is finite (no NaN, no infinity).
    #[inline]
    pub fn is_finite(&self) -> bool {
        all_finite(
            [Vec3A::from(self.position)],
            [self.rotation, self.parent_rotation],
        )
    }

    /// Sets the joint's rotation from a rotation relative to its parent frame.
    #[inline]
    pub fn set_local_rotation(&mut self, local: Quat) {
        self.rotation = (self.parent_rotation * local).normalize();
    }
}

/// Rotates joint `index` by the world-space rotation `delta` about its own
/// position, carrying every later joint of the chain along, as forward
/// kinematics would. An `index` past the chain's end changes nothing.
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{JointPose, rotate_joint};
/// let mut chain = [
///     JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY),
///     JointPose::new(Vec3::X, Quat::IDENTITY, Quat::IDENTITY),
/// ];
/// rotate_joint(&mut chain, 0, Quat::from_rotation_z(core::f32::consts::FRAC_PI_2));
/// assert!(chain[1].position.abs_diff_eq(Vec3::Y, 1e-6));
/// ```
pub fn rotate_joint(joints: &mut [JointPose], index: usize, delta: Quat) {
    let Some((pivot, below)) = joints.get_mut(index..).and_then(<[_]>::split_first_mut) else {
        return;
    };
    pivot.rotation = (delta * pivot.rotation).normalize();
    let origin = pivot.position;
    for joint in below {
        joint.position = origin + delta * (joint.position - origin);
        joint.rotation = (delta * joint.rotation).normalize();
        joint.parent_rotation = (delta * joint.parent_rotation).normalize();
    }
}

/// The end joint of a chain posed `poses` (root first, rigid bones) once
/// its joints take the local rotations `locals` instead: its world
/// position and rotation, by forward kinematics from the root's parent
/// frame. Each bone keeps its offset in its joint's frame, and each joint
/// its parent frame's rotation relative to the joint above (rigid
/// in-between bones).
pub(crate) fn end_with_locals(
    poses: &[JointPose],
    locals: impl IntoIterator<Item = Quat>,
) -> (Vec3, Quat) {
    let Some(root) = poses.first() else {
        return (Vec3::ZERO, Quat::IDENTITY);
    };
    let mut position = root.position;
    let mut rotation = root.parent_rotation;
    for (index, local) in locals.into_iter().take(poses.len()).enumerate() {
        let mut parent_rotation = root.parent_rotation;
        if index > 0 {
            let pair = &poses[index - 1..=index];
            position +=
                rotation * (pair[0].rotation.inverse() * (pair[1].position - pair[0].position));
            parent_rotation = rotation * link(pair);
        }
        rotation = (parent_rotation * local).normalize();
    }
    (position, rotation)
}

/// The rotation from a joint's frame (`pair[0]`) to the parent frame of the
/// next joint of the chain (`pair[1]`): identity when the next joint is its
/// direct child, rigid in-between bones otherwise.
#[inline]
pub(crate) fn link(pair: &[JointPose]) -> Quat {
    pair[0].rotation.inverse() * pair[1].parent_rotation
}

/// Sum of the bone lengths of a chain: the distance its root can reach.
pub fn chain_reach(joints: &[JointPose]) -> f32 {
    bone_lengths(joints).sum()
}

/// The lengths of a chain's bones, root first.
fn bone_lengths(joints: &[JointPose]) -> impl Iterator<Item = f32> + '_ {
    joints
        .windows(2)
        .map(|pair| pair[0].position.distance(pair[1].position))
}

/// The nearest a chain's end can come to its root, folded: its longest
/// bone less all the others (0 when the others are as long).
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{JointPose, chain_fold};
/// let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
/// // Bones 1.0 and 0.4: the end gets no nearer the root than 0.6.
/// assert!((chain_fold(&[joint(0.0), joint(1.0), joint(1.4)]) - 0.6).abs() < 1e-6);
/// ```
pub fn chain_fold(joints: &[JointPose]) -> f32 {
    chain_span(joints).0
}

/// How near and how far from its root a chain's end can come:
/// ([`chain_fold`], [`chain_reach`]), in one pass over the bones.
pub(crate) fn chain_span(joints: &[JointPose]) -> (f32, f32) {
    span_of(bone_lengths(joints))
}

/// [`chain_span`] of bones of the lengths `bones`.
pub(crate) fn span_of(bones: impl IntoIterator<Item = f32>) -> (f32, f32) {
    let (longest, sum) = bones
        .into_iter()
        .fold((0.0f32, 0.0f32), |(longest, sum), bone| {
            (longest.max(bone), sum + bone)
        });
    ((2.0 * longest - sum).max(0.0), sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A joint index past the chain's end changes nothing (it panicked on
    /// the slice).
    #[test]
    fn rotating_a_joint_past_the_end_changes_nothing() {
        let joint = JointPose::new(Vec3::X, Quat::IDENTITY, Quat::IDENTITY);
        let mut chain = [joint; 2];
        for index in [2, 3, usize::MAX] {
            rotate_joint(&mut chain, index, Quat::from_rotation_z(1.0));
            rotate_joint(&mut [], index, Quat::from_rotation_z(1.0));
        }
        assert_eq!(chain, [joint; 2]);
    }

    /// A chain whose joints hang from rigid in-between bones (a link
    /// rotation between each joint and its child's parent frame), posed by
    /// forward kinematics: the end that `end_with_locals` finds for new
    /// local rotations is where forward kinematics puts it.
    #[test]
    fn end_with_locals_follows_rigid_in_between_bones() {
        let links = [
            Quat::from_rotation_x(0.7),
            Quat::from_rotation_y(-1.1) * Quat::from_rotation_z(0.4),
            Quat::from_rotation_z(2.0),
        ];
        let offsets = [Vec3::new(0.3, 1.0, 0.0), Vec3::new(0.0, 0.8, -0.2), Vec3::X];
        let base = Quat::from_rotation_y(0.9);
        let pose = |locals: &[Quat]| {
            let (mut parent, mut position) = (base, Vec3::new(1.0, 2.0, 3.0));
            let mut poses = Vec::new();
            for (index, local) in locals.iter().enumerate() {
                let rotation = (parent * *local).normalize();
                poses.push(JointPose::new(position, rotation, parent));
                if index < offsets.len() {
                    position += rotation * offsets[index];
                    parent = (rotation * links[index]).normalize();
                }
            }
            poses
        };
        let rest = [
            Quat::IDENTITY,
            Quat::from_rotation_x(0.5),
            Quat::IDENTITY,
            Quat::IDENTITY,
        ];
        let turned = [
            Quat::from_rotation_z(0.8),
            Quat::from_rotation_x(-0.3),
            Quat::from_rotation_y(1.2),
            Quat::from_rotation_x(0.2),
        ];
        let expected = pose(&turned)[3];
        let (position, rotation) = end_with_locals(&pose(&rest), turned);
        assert!(
            position.distance(expected.position) < 1e-5,
            "{position} {}",
            expected.position
        );
        assert!(rotation.angle_between(expected.rotation) < 1e-5);
        assert_eq!(end_with_locals(&[], turned), (Vec3::ZERO, Quat::IDENTITY));
    }
}
