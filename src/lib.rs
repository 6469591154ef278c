#![doc = include_str!("../README.md")]

// The rooms, lowest first; each imports only from rooms before it in this
// order (and from Bevy): solvers; schedule, timings, bone_keys; problem;
// hierarchy, scaled, batches, pose_ledger, ik_gizmos_hidden; then the
// features chains, foot_planting, retarget; then set_up, mannequin,
// inspector, debug, panel; plugins last. (rustfmt sorts the declarations below.)
mod batches;
mod bone_keys;
pub mod chains;
#[cfg(feature = "debug")]
pub mod debug;
pub mod foot_planting;
pub mod hierarchy;
mod ik_gizmos_hidden;
pub mod inspector;
mod legs_moved;
#[cfg(feature = "mannequin")]
pub mod mannequin;
#[cfg(feature = "egui")]
pub mod panel;
mod plugins;
mod pose_ledger;
mod problem;
pub mod retarget;
mod scaled;
mod schedule;
pub mod set_up;
pub mod solvers;
mod timings;

pub use chains::{
    AimIk, CcdIk, ChainsPlugin, IkChainState, IkJointLimit, IkPole, IkTarget, TwoBoneIk,
};
pub use ik_gizmos_hidden::IkGizmosHidden;
pub use plugins::IkPlugin;
pub use pose_ledger::PreIkPose;
pub use problem::{IkProblem, IkProblemChanged};
pub use schedule::IkSystems;
pub use timings::IkTimings;

/// Everything a typical user needs: `use bevy_ik_rig::prelude::*;`.
pub mod prelude {
    pub use crate::chains::{
        AimIk, CcdIk, IkChainState, IkJointLimit, IkPole, IkTarget, TwoBoneIk,
    };
    #[cfg(feature = "debug")]
    pub use crate::debug::{IkDebugPlugin, IkDebugSettings};
    #[cfg(feature = "avian")]
    pub use crate::foot_planting::AvianGround;
    pub use crate::foot_planting::{
        BoneRef, FootControl, FootLocking, FootPlanting, FootPlantingLeg, FootPlantingPlugin,
        FootPlantingState, GroundHit, GroundQuery, HeightField, HeightFieldGround, LegReport,
        LockState,
    };
    #[cfg(feature = "mesh_ground")]
    pub use crate::foot_planting::{Ground, MeshGround};
    pub use crate::ik_gizmos_hidden::IkGizmosHidden;
    pub use crate::inspector::IkInspectorPlugin;
    #[cfg(feature = "egui")]
    pub use crate::panel::IkPanelPlugin;
    pub use crate::plugins::IkPlugin;
    pub use crate::pose_ledger::PreIkPose;
    pub use crate::problem::{IkProblem, IkProblemChanged};
    pub use crate::retarget::{
        HumanoidBone, HumanoidMap, Retarget, RetargetRecorder, RetargetState, TransferSettings,
    };
    pub use crate::schedule::IkSystems;
    pub use crate::set_up::{ChainsByName, PlantFeetByAnkles, PlantHumanoidFeet};
    pub use crate::solvers::{AimAxis, AimClamp, AimMethod, JointLimit};
    pub use crate::timings::IkTimings;
}
