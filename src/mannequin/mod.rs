//! A procedural, rigged humanoid ("mannequin") with walk and idle clips:
//! the project's own character for examples and tests (third-party
//! characters stay outside the repository).
//!
//! [`MannequinSpec`] holds the proportions and the bone naming; from it come
//! the skeleton ([`MannequinSpec::rest_offset`] per bone), the clips
//! ([`MannequinSpec::sample_walk`], [`MannequinSpec::sample_idle`], pure
//! keyframes), a world spawn for headless tests ([`spawn_mannequin`]) and a
//! `.glb` file ([`write_glb`]; `cargo run --example generate_mannequins --features mannequin`
//! writes the project's characters into `assets/`).
//!
//! The walk is made with this crate's own two-bone solver: each foot
//! follows a stance/swing path (flat on the floor while in stance, sliding
//! backward at walking speed, since the walk is in place) and the legs are
//! solved to it, so stance feet are exactly on the floor.

mod clips;
mod glb;
mod spawn;

pub use clips::{BoneKey, ClipSamples};
pub use glb::write_glb;
pub use spawn::{MannequinBones, spawn_mannequin};

use bevy::math::{Quat, Vec3};
use bevy::transform::components::Transform;

pub use crate::retarget::HumanoidBone as Bone;

/// How the bones are named: two common schemes, so a pair of mannequins
/// makes a real retargeting case.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoneNaming {
    /// Blender / Rigify style: `hips`, `thigh.L`, `shin.L`, `foot.L`.
    Rigify,
    /// Mixamo style: `mixamorig:Hips`, `mixamorig:LeftUpLeg`.
    Mixamo,
}

impl BoneNaming {
    /// The name of `bone` in this scheme.
    pub fn name(self, bone: Bone) -> &'static str {
        use Bone::*;
        match self {
            BoneNaming::Rigify => match bone {
                Hips => "hips",
                Spine => "spine",
                Chest => "chest",
                Neck => "neck",
                Head => "head",
                UpperLegL => "thigh.L",
                LowerLegL => "shin.L",
                FootL => "foot.L",
                ToeL => "toe.L",
                UpperLegR => "thigh.R",
                LowerLegR => "shin.R",
                FootR => "foot.R",
                ToeR => "toe.R",
                ShoulderL => "shoulder.L",
                UpperArmL => "upper_arm.L",
                LowerArmL => "forearm.L",
                HandL => "hand.L",
                ShoulderR => "shoulder.R",
                UpperArmR => "upper_arm.R",
                LowerArmR => "forearm.R",
                HandR => "hand.R",
            },
            BoneNaming::Mixamo => match bone {
                Hips => "mixamorig:Hips",
                Spine => "mixamorig:Spine",
                Chest => "mixamorig:Spine2",
                Neck => "mixamorig:Neck",
                Head => "mixamorig:Head",
                UpperLegL => "mixamorig:LeftUpLeg",
                LowerLegL => "mixamorig:LeftLeg",
                FootL => "mixamorig:LeftFoot",
                ToeL => "mixamorig:LeftToeBase",
                UpperLegR => "mixamorig:RightUpLeg",
                LowerLegR => "mixamorig:RightLeg",
                FootR => "mixamorig:RightFoot",
                ToeR => "mixamorig:RightToeBase",
                ShoulderL => "mixamorig:LeftShoulder",
                UpperArmL => "mixamorig:LeftArm",
                LowerArmL => "mixamorig:LeftForeArm",
                HandL => "mixamorig:LeftHand",
                ShoulderR => "mixamorig:RightShoulder",
                UpperArmR => "mixamorig:RightArm",
                LowerArmR => "mixamorig:RightForeArm",
                HandR => "mixamorig:RightHand",
            },
        }
    }
}

/// Proportions (metres) and naming of a mannequin. The character stands on
/// its root's origin, +Y up, facing +Z; left is +X.
#[derive(Clone, Debug, PartialEq)]
pub struct MannequinSpec {
    /// The root node's name.
    pub name: String,
    /// How the bones are named.
    pub naming: BoneNaming,
    /// Hips joint above the hip (thigh) joints.
    pub pelvis_drop: f32,
    /// Half the distance between the two hip joints.
    pub hip_half_width: f32,
    /// Hip to knee.
    pub thigh: f32,
    /// Knee to ankle.
    pub shin: f32,
    /// Ankle above the sole (the foot height foot planting needs).
    pub ankle_height: f32,
    /// Ankle to the ball of the foot (the toe joint), forward.
    pub foot_length: f32,
    /// Hips to chest.
    pub spine: f32,
    /// Chest to neck.
    pub chest: f32,
    /// Neck to head.
    pub neck: f32,
    /// Half the distance between the shoulder joints.
    pub shoulder_half_width: f32,
    /// Shoulder to elbow.
    pub upper_arm: f32,
    /// Elbow to wrist.
    pub forearm: f32,
    /// Distance the character travels in one walk cycle (two steps).
    pub stride: f32,
    /// Length of one walk cycle, seconds.
    pub walk_cycle: f32,
    /// A node between the root and the hips, as Blender exports carry
    /// (`Armature`, often scaled x100 or turned Z-up): the identity for
    /// none. The character is the same size and pose in the world either
    /// way: the bones' offsets, and the hips' rotation, are written in the
    /// armature's frame (its scale taken along X). Only a uniform scale is
    /// made up for: a non-uniform or mirroring one leaves the character
    /// bent by it (with (-1, 1, 1) the legs point up), as a rig exported
    /// with one is; to mirror a character, scale an entity above its root.
    pub armature: Transform,
}

impl MannequinSpec {
    /// A 1.8 m human with Rigify names.
    pub fn standard() -> Self {
        Self {
            name: "mannequin".into(),
            naming: BoneNaming::Rigify,
            pelvis_drop: 0.06,
            hip_half_width: 0.1,
            thigh: 0.45,
            shin: 0.43,
            ankle_height: 0.08,
            foot_length: 0.14,
            spine: 0.22,
            chest: 0.26,
            neck: 0.1,
            shoulder_half_width: 0.19,
            upper_arm: 0.29,
            forearm: 0.26,
            stride: 0.97,
            walk_cycle: 1.0,
            armature: Transform::IDENTITY,
        }
    }

    /// A shorter, stockier character with Mixamo names: short legs (shin
    /// shorter than thigh), long arms. The retargeting partner of
    /// [`MannequinSpec::standard`].
    pub fn stocky() -> Self {
        Self {
            name: "stocky".into(),
            naming: BoneNaming::Mixamo,
            pelvis_drop: 0.05,
            hip_half_width: 0.13,
            thigh: 0.36,
            shin: 0.3,
            ankle_height: 0.07,
            foot_length: 0.13,
            spine: 0.2,
            chest: 0.24,
            neck: 0.08,
            shoulder_half_width: 0.22,
            upper_arm: 0.28,
            forearm: 0.25,
            stride: 0.73,
            walk_cycle: 0.85,
            armature: Transform::IDENTITY,
        }
    }

    /// The armature node's name, when it has one (see
    /// [`armature`](Self::armature)).
    pub fn armature_name(&self) -> Option<&'static str> {
        (self.armature != Transform::IDENTITY).then_some("Armature")
    }

    /// A bone's local pose, given in the root's frame (its rest offset or a
    /// clip's key), in its parent's frame: for the hips, the armature's.
    pub fn in_armature(&self, bone: Bone, translation: Vec3, rotation: Quat) -> (Vec3, Quat) {
        let armature = &self.armature;
        if *armature == Transform::IDENTITY {
            // Bit for bit as given (the committed files are compared).
            (translation, rotation)
        } else if bone == Bone::Hips {
            let inverse = armature.rotation.inverse();
            (
                inverse * (translation - armature.translation) / armature.scale.x,
                (inverse * rotation).normalize(),
            )
        } else {
            (translation / armature.scale.x, rotation)
        }
    }

    /// Height of the hips joint above the floor when standing straight.
    pub fn hips_height(&self) -> f32 {
        self.pelvis_drop + self.thigh + self.shin + self.ankle_height
    }

    /// Approximate standing height (soles to the top of the head).
    pub fn height(&self) -> f32 {
        self.hips_height() + self.spine + self.chest + self.neck + 0.22
    }

    /// The rest (bind) offset of `bone` from its parent; for the hips, from
    /// the character root. Every rest rotation is the identity.
    pub fn rest_offset(&self, bone: Bone) -> Vec3 {
        use Bone::*;
        let side = |left: bool| if left { 1.0 } else { -1.0 };
        match bone {
            Hips => Vec3::new(0.0, self.hips_height(), 0.0),
            Spine => Vec3::new(0.0, 0.02, 0.0),
            Chest => Vec3::new(0.0, self.spine, 0.0),
            Neck => Vec3::new(0.0, self.chest, 0.0),
            Head => Vec3::new(0.0, self.neck, 0.0),
            UpperLegL | UpperLegR => Vec3::new(
                side(bone == UpperLegL) * self.hip_half_width,
                -self.pelvis_drop,
                0.0,
            ),
            LowerLegL | LowerLegR => Vec3::new(0.0, -self.thigh, 0.0),
            FootL | FootR => Vec3::new(0.0, -self.shin, 0.0),
            ToeL | ToeR => Vec3::new(0.0, -self.ankle_height * 0.75, self.foot_length),
            ShoulderL | ShoulderR => {
                Vec3::new(side(bone == ShoulderL) * 0.04, self.chest * 0.85, 0.0)
            }
            UpperArmL | UpperArmR => Vec3::new(
                side(bone == UpperArmL) * (self.shoulder_half_width - 0.04),
                0.0,
                0.0,
            ),
            // Arms hang down in the rest pose (an A-pose would do as well).
            LowerArmL | LowerArmR => Vec3::new(0.0, -self.upper_arm, 0.0),
            HandL | HandR => Vec3::new(0.0, -self.forearm, 0.0),
        }
    }

    /// A [`FootPlanting`](crate::foot_planting::FootPlanting) for this
    /// mannequin: its hips, its legs by name, its ankle height; every other
    /// length scaled to its legs.
    pub fn foot_planting(&self) -> crate::foot_planting::FootPlanting {
        use crate::foot_planting::{FootPlanting, FootPlantingLeg};
        let name = |bone| self.naming.name(bone);
        FootPlanting {
            pelvis: name(Bone::Hips).into(),
            legs: [true, false]
                .map(|left| {
                    let [hip, knee, ankle, _] = Self::leg(left);
                    FootPlantingLeg::named(name(hip), name(knee), name(ankle))
                })
                .into(),
            foot_height: self.ankle_height,
            ..FootPlanting::scaled(self.leg_length())
        }
    }

    /// The leg bones `[upper leg, lower leg, foot, toe]` of one side.
    pub fn leg(left: bool) -> [Bone; 4] {
        if left {
            [Bone::UpperLegL, Bone::LowerLegL, Bone::FootL, Bone::ToeL]
        } else {
            [Bone::UpperLegR, Bone::LowerLegR, Bone::FootR, Bone::ToeR]
        }
    }
}
