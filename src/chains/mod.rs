//! Chains: [`TwoBoneIk`] (legs, arms) and [`CcdIk`] (tails, spines) on a
//! joint and its ancestors, solved toward an [`IkTarget`] every frame, with
//! per-joint [`IkJointLimit`]s, and [`AimIk`] (heads, eyes, weapons) aimed
//! at one; [`IkChainState`] reports how it went.
//!
//! One file per component; the systems in `systems.rs`; [`ChainsPlugin`]
//! wires them (added by [`IkPlugin`](crate::IkPlugin)).

mod aim_ik;
mod aim_system;
mod ccd_ik;
mod ik_chain_state;
mod ik_joint_limit;
mod ik_target;
mod moved;
pub(crate) use moved::ChainOverlaps;
mod plugin;
pub(crate) mod systems;
mod two_bone_ik;

pub use aim_ik::AimIk;
pub use ccd_ik::{CcdIk, MAX_ITERATIONS};
pub use ik_chain_state::IkChainState;
pub use ik_joint_limit::IkJointLimit;
pub use ik_target::{IkPole, IkTarget};
pub use plugin::ChainsPlugin;
pub use two_bone_ik::TwoBoneIk;
