//! The components users put on their bones, one file each.

mod ccd_ik;
mod ik_chain_state;
mod ik_gizmos_hidden;
mod ik_joint_limit;
mod ik_target;
mod two_bone_ik;

pub use ccd_ik::CcdIk;
pub use ik_chain_state::{IkChainState, IkProblem};
pub(crate) use ik_chain_state::{JointRecord, PendingSolve, pre_ik_value};
pub use ik_gizmos_hidden::IkGizmosHidden;
pub use ik_joint_limit::IkJointLimit;
pub use ik_target::{IkPole, IkTarget};
pub use two_bone_ik::TwoBoneIk;
