use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::aim_ik::AimIk;
use super::aim_system::solve_aim_chains;
use super::ccd_ik::CcdIk;
use super::ik_chain_state::IkChainState;
use super::ik_joint_limit::IkJointLimit;
use super::moved::{ChainOverlaps, enabled_again, measure_moved_chains, reparented, unparented};
use super::systems::ChainComponent;
use super::systems::{solve_ccd_chains, solve_two_bone_chains};
use super::two_bone_ik::TwoBoneIk;
use crate::hierarchy::{add_hierarchy_epoch, add_skin_joints};
use crate::pose_ledger::{SealPreIkPoses, add_pose_ledger};
use crate::problem::{add_problem_changes, warn_without_plugin};
use crate::schedule::IkSystems;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::world::DeferredWorld;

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
        add_hierarchy_epoch(app);
        add_skin_joints(app);
        add_problem_changes(app, |added| added.chains = true);
        app.register_type::<TwoBoneIk>()
            .register_type::<CcdIk>()
            .register_type::<AimIk>()
            .register_type::<IkJointLimit>()
            .register_type::<IkChainState>()
            .init_resource::<ChainOverlaps>()
            .add_observer(reparented)
            .add_observer(unparented)
            .add_observer(enabled_again)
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

/// The `on_add` hook of the chain components: a chain added to an app
/// without [`ChainsPlugin`] (nor [`IkPlugin`](crate::IkPlugin)) says so,
/// once, and its `problem()` is `PluginMissing`.
pub(super) fn warn_without_chains_plugin<C: ChainComponent>(
    mut world: DeferredWorld,
    context: HookContext,
) {
    let entity = context.entity;
    if let Some(problem) = warn_without_plugin(&mut world, entity, C::NAME, "IkPlugin", |added| {
        added.chains
    }) && let Some(mut state) = world.get_mut::<IkChainState>(entity)
    {
        state.log.note(problem);
    }
}

/// The `on_remove` hook of the chain components: the state no longer
/// reports the last result (its joints go back to their pre-IK pose), and
/// a chain put back starts afresh, not from the warm turns or the aim of
/// the one taken off. The problem log stays (what was warned about once
/// is not warned about again).
pub(super) fn forget_removed_chain(mut world: DeferredWorld, context: HookContext) {
    if let Some(mut state) = world.get_mut::<IkChainState>(context.entity) {
        state.forget_result();
    }
}
