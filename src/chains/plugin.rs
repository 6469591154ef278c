use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::ccd_ik::CcdIk;
use super::ik_chain_state::IkChainState;
use super::ik_joint_limit::IkJointLimit;
use super::systems::{solve_ccd_chains, solve_two_bone_chains};
use super::two_bone_ik::TwoBoneIk;
use crate::pose_ledger::release_removed;
use crate::schedule::{IkSystems, configure_ik_sets};

/// Solves [`TwoBoneIk`] and [`CcdIk`] chains in [`IkSystems::Solve`], and
/// gives a chain's joints their pre-IK pose back when its component goes.
/// Part of [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct ChainsPlugin;

impl Plugin for ChainsPlugin {
    fn build(&self, app: &mut App) {
        configure_ik_sets(app);
        app.register_type::<TwoBoneIk>()
            .register_type::<CcdIk>()
            .register_type::<IkJointLimit>()
            .register_type::<IkChainState>()
            .add_systems(
                PostUpdate,
                (solve_ccd_chains, solve_two_bone_chains)
                    .chain()
                    .in_set(IkSystems::Solve),
            )
            .add_observer(release_removed::<TwoBoneIk, IkChainState>)
            .add_observer(release_removed::<CcdIk, IkChainState>);
    }
}
