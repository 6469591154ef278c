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
/// kinematics would.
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
    let Some((pivot, below)) = joints[index..].split_first_mut() else {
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

/// Sum of the bone lengths of a chain: the distance its root can reach.
pub fn chain_reach(joints: &[JointPose]) -> f32 {
    joints
        .windows(2)
        .map(|pair| pair[0].position.distance(pair[1].position))
        .sum()
}
