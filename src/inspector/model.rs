use bevy::ecs::entity::Entity;
use bevy::ecs::resource::Resource;
use bevy::math::Vec3;
use bevy::prelude::{ReflectDefault, ReflectResource};
use bevy::reflect::Reflect;

use crate::chains::AimIk;
use crate::foot_planting::{FootPlanting, LegReport};
use crate::solvers::JointLimit;
use crate::timings::IkTimings;

/// Every rig in the world, what may be edited of each, and how each did in
/// the last frame. Filled by [`IkInspectorPlugin`](super::IkInspectorPlugin).
#[derive(Resource, Clone, Debug, Default, Reflect)]
#[reflect(Resource, Default)]
pub struct IkInspector {
    /// Chains, foot-planting rigs and retargets, ordered by kind, then by
    /// entity index.
    pub rigs: Vec<IkRig>,
    /// Time spent in the IK systems in the last frame.
    pub timings: IkTimings,
    /// Extra lines an app shows under the rigs (the seed example's angles).
    pub notes: Vec<String>,
}

impl IkInspector {
    /// The rig of `kind` on `entity`, if there is one.
    pub fn rig(&self, entity: Entity, kind: IkRigKind) -> Option<&IkRig> {
        self.rigs
            .iter()
            .find(|rig| rig.entity == entity && rig.kind() == kind)
    }

    /// The same, to edit.
    pub fn rig_mut(&mut self, entity: Entity, kind: IkRigKind) -> Option<&mut IkRig> {
        self.rigs
            .iter_mut()
            .find(|rig| rig.entity == entity && rig.kind() == kind)
    }
}

/// What kind of rig a row is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Reflect)]
pub enum IkRigKind {
    /// A [`TwoBoneIk`](crate::TwoBoneIk) or [`CcdIk`](crate::CcdIk) chain.
    Chain,
    /// An [`AimIk`] chain.
    Aim,
    /// A [`FootPlanting`](crate::foot_planting::FootPlanting) rig.
    FootPlanting,
    /// A [`Retarget`](crate::retarget::Retarget).
    Retarget,
}

/// One rig: its entity, its editable settings and its live figures.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct IkRig {
    /// The entity with the rig's component.
    pub entity: Entity,
    /// Its name (or entity id), for lists.
    pub label: String,
    /// Edit these; they are written to the components in the next update.
    pub settings: IkRigSettings,
    /// The settings as last read from the components (what an edit is told
    /// apart from).
    pub(crate) read: IkRigSettings,
    /// How it did in the last frame.
    pub status: IkRigStatus,
    /// Why the last edit could not be applied, if it could not.
    pub edit_error: Option<String>,
}

impl IkRig {
    /// The kind of rig.
    pub fn kind(&self) -> IkRigKind {
        self.settings.kind()
    }

    /// `true` while an edit waits to be applied.
    pub fn is_edited(&self) -> bool {
        !same_values(&self.settings, &self.read)
    }
}

/// `a` and `b` hold the same values, a NaN the same as a NaN (which
/// `PartialEq` says differ): a NaN the app set, read into the panel's copy,
/// is no edit of the panel's to write back.
pub(crate) fn same_values<T: PartialEq + core::fmt::Debug + ?Sized>(a: &T, b: &T) -> bool {
    a == b || format!("{a:?}") == format!("{b:?}")
}

/// The editable fields of a rig, by kind.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub enum IkRigSettings {
    /// A chain.
    Chain(ChainSettings),
    /// An aim chain.
    Aim(AimRigSettings),
    /// A foot-planting rig.
    FootPlanting(FootPlantingSettings),
    /// A retarget.
    Retarget(RetargetSettings),
}

impl IkRigSettings {
    /// The kind of rig these settings are for.
    pub fn kind(&self) -> IkRigKind {
        match self {
            Self::Chain(_) => IkRigKind::Chain,
            Self::Aim(_) => IkRigKind::Aim,
            Self::FootPlanting(_) => IkRigKind::FootPlanting,
            Self::Retarget(_) => IkRigKind::Retarget,
        }
    }

    /// A chain's solver (`None` for the other kinds).
    pub fn solver(&self) -> Option<IkSolverKind> {
        match self {
            Self::Chain(chain) => Some(chain.solver),
            _ => None,
        }
    }
}

/// Which solver a chain uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Reflect)]
pub enum IkSolverKind {
    /// [`TwoBoneIk`](crate::TwoBoneIk): exact, for chains of two bones.
    Analytic,
    /// [`CcdIk`](crate::CcdIk): iterative, any length, joint limits.
    Ccd,
}

/// Editable fields of a chain. Changing `solver` swaps the component
/// (`TwoBoneIk` for `CcdIk` or back, keeping the target, the weight and,
/// when switching back, the other solver's own settings).
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct ChainSettings {
    /// Analytic (two bones only) or CCD.
    pub solver: IkSolverKind,
    /// `false` leaves the animated pose untouched.
    pub enabled: bool,
    /// Blend with the animated pose, 0 to 1.
    pub weight: f32,
    /// Bones in the chain (2 for the analytic solver).
    pub chain_length: usize,
    /// CCD: most sweeps per frame.
    pub iterations: u32,
    /// CCD: stop this close to the target.
    pub tolerance: f32,
    /// CCD: start from last frame's solution (`CcdIk::warm_start`).
    pub warm_start: bool,
    /// Analytic: soft reach as a fraction of the reach.
    pub soft_reach: f32,
    /// CCD: each joint's limit (`None`: no [`IkJointLimit`](crate::IkJointLimit)).
    pub limits: Vec<JointLimitSetting>,
    /// Draw this chain's gizmos.
    pub show_gizmos: bool,
}

/// An aim chain's settings: its whole [`AimIk`], written back as it is
/// edited.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct AimRigSettings {
    /// The component as it was read, with the edits.
    pub aim: AimIk,
    /// Draw this chain's gizmos.
    pub show_gizmos: bool,
}

/// One joint of a CCD chain and its limit.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct JointLimitSetting {
    /// The joint.
    pub joint: Entity,
    /// Its name.
    pub label: String,
    /// Its limit; `None` when it has no `IkJointLimit` (setting one adds it).
    pub limit: Option<JointLimit>,
}

/// A foot-planting rig's settings: its whole [`FootPlanting`], edited
/// field by field through reflection (so a field added to the component
/// shows and edits with no change here), and written back with
/// `PartialReflect::apply`.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct FootPlantingSettings {
    /// The component as it was read, with the edits.
    pub rig: FootPlanting,
    pub show_gizmos: bool,
}

/// Editable fields of a retarget (see
/// [`TransferSettings`](crate::retarget::TransferSettings)).
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct RetargetSettings {
    pub enabled: bool,
    pub compensate: bool,
    pub foot_contact: bool,
    pub root_motion_scale: Vec3,
    pub show_gizmos: bool,
}

/// How a rig did in the last frame.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct IkRigStatus {
    /// Chains: end joint to target; foot planting: the worst leg's ankle to
    /// its target (world units).
    pub error: Option<f32>,
    /// CCD sweeps used.
    pub iterations: Option<u32>,
    /// Aim: the clamp or the speed limit held the aim back.
    pub clamped: Option<bool>,
    /// What went wrong, in words, if anything.
    pub problem: Option<String>,
    /// Chains: each joint's local rotation.
    pub joints: Vec<JointReadout>,
    /// Foot planting: each leg.
    pub legs: Vec<LegReport>,
    /// Foot planting: how far the pelvis moved along up.
    pub pelvis_offset: Option<f32>,
    /// Retarget: the target's leg length over the source's
    /// ([`RetargetState::scale`](crate::retarget::RetargetState::scale)).
    pub scale: Option<f32>,
}

/// A chain joint's local rotation as an angle about an axis.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct JointReadout {
    /// The joint's name.
    pub label: String,
    /// Angle of its local rotation, degrees, in [0, 180].
    pub angle_degrees: f32,
    /// The axis (its local frame), unit; `Vec3::X` for no rotation.
    pub axis: Vec3,
}
