use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::aim_ik::AimIk;
use super::aim_system::solve_aim_chains;
use super::ccd_ik::CcdIk;
use super::ik_chain_state::IkChainState;
use super::ik_joint_limit::IkJointLimit;
use super::moved::{ChainOverlaps, measure_moved_chains, reparented, unparented};
use super::systems::{solve_ccd_chains, solve_two_bone_chains};
use super::two_bone_ik::TwoBoneIk;
use crate::pose_ledger::{SealPreIkPoses, add_pose_ledger};
use crate::schedule::IkSystems;

/// Aims [`AimIk`] chains in [`IkSystems::Aim`] and solves [`TwoBoneIk`]
/// and [`CcdIk`] chains in [`IkSystems::Solve`]; a
/// chain's joints are back in their pre-IK pose at the next IK pass after
/// its component goes ([`PreIkPose`](crate::PreIkPose)).
/// Part of [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct ChainsPlugin;

impl Plugin for ChainsPlugin {
    fn build(&self, app: &mut App) {
        add_pose_ledger(app);
        app.register_type::<TwoBoneIk>()
            .register_type::<CcdIk>()
            .register_type::<AimIk>()
            .register_type::<IkJointLimit>()
            .register_type::<IkChainState>()
            .init_resource::<ChainOverlaps>()
            .add_observer(reparented)
            .add_observer(unparented)
            .add_systems(
                PostUpdate,
                solve_aim_chains
                    .in_set(IkSystems::Aim)
                    .before(SealPreIkPoses),
            )
            .add_systems(
                PostUpdate,
                (
                    solve_ccd_chains,
                    solve_two_bone_chains,
                    measure_moved_chains,
                )
                    .chain()
                    .in_set(IkSystems::Solve)
                    .before(SealPreIkPoses),
            );
    }
}
