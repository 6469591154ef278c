#![doc = include_str!("../README.md")]

mod batches;
mod bone_keys;
pub mod components;
#[cfg(feature = "debug")]
pub mod debug;
pub mod foot_planting;
pub mod hierarchy;
pub mod inspector;
pub mod mannequin;
#[cfg(feature = "egui")]
pub mod panel;
mod plugins;
pub mod retarget;
pub mod solvers;
pub mod systems;
mod timings;

pub use components::{
    CcdIk, IkChainState, IkGizmosHidden, IkJointLimit, IkPole, IkProblem, IkTarget, TwoBoneIk,
};
pub use plugins::{IkPlugin, IkSystems};
pub use timings::IkTimings;

/// Everything a typical user needs: `use bevy_ik_rig::prelude::*;`.
pub mod prelude {
    pub use crate::components::{
        CcdIk, IkChainState, IkJointLimit, IkPole, IkProblem, IkTarget, TwoBoneIk,
    };
    pub use crate::plugins::{IkPlugin, IkSystems};
    pub use crate::solvers::{AimMethod, JointLimit};
}
