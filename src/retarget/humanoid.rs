//! The humanoid vocabulary: which bone is which, whatever a rig names it.

use bevy::reflect::Reflect;

/// The bones of a humanoid skeleton, parents first: what retargeting maps
/// between characters, and the bones of the project's own mannequin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Reflect)]
#[allow(missing_docs)]
pub enum HumanoidBone {
    Hips,
    Spine,
    Chest,
    Neck,
    Head,
    UpperLegL,
    LowerLegL,
    FootL,
    ToeL,
    UpperLegR,
    LowerLegR,
    FootR,
    ToeR,
    ShoulderL,
    UpperArmL,
    LowerArmL,
    HandL,
    ShoulderR,
    UpperArmR,
    LowerArmR,
    HandR,
}

impl HumanoidBone {
    /// Every bone, parents first.
    pub const ALL: [HumanoidBone; 21] = [
        HumanoidBone::Hips,
        HumanoidBone::Spine,
        HumanoidBone::Chest,
        HumanoidBone::Neck,
        HumanoidBone::Head,
        HumanoidBone::UpperLegL,
        HumanoidBone::LowerLegL,
        HumanoidBone::FootL,
        HumanoidBone::ToeL,
        HumanoidBone::UpperLegR,
        HumanoidBone::LowerLegR,
        HumanoidBone::FootR,
        HumanoidBone::ToeR,
        HumanoidBone::ShoulderL,
        HumanoidBone::UpperArmL,
        HumanoidBone::LowerArmL,
        HumanoidBone::HandL,
        HumanoidBone::ShoulderR,
        HumanoidBone::UpperArmR,
        HumanoidBone::LowerArmR,
        HumanoidBone::HandR,
    ];

    /// Index into [`HumanoidBone::ALL`].
    pub fn index(self) -> usize {
        HumanoidBone::ALL
            .iter()
            .position(|b| *b == self)
            .unwrap_or(0)
    }

    /// The parent bone; `None` for the hips (a child of the character root).
    pub fn parent(self) -> Option<HumanoidBone> {
        use HumanoidBone::*;
        Some(match self {
            Hips => return None,
            Spine | UpperLegL | UpperLegR => Hips,
            Chest => Spine,
            Neck | ShoulderL | ShoulderR => Chest,
            Head => Neck,
            LowerLegL => UpperLegL,
            FootL => LowerLegL,
            ToeL => FootL,
            LowerLegR => UpperLegR,
            FootR => LowerLegR,
            ToeR => FootR,
            UpperArmL => ShoulderL,
            LowerArmL => UpperArmL,
            HandL => LowerArmL,
            UpperArmR => ShoulderR,
            LowerArmR => UpperArmR,
            HandR => LowerArmR,
        })
    }
}
