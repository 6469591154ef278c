use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;
use core::marker::PhantomData;

use super::component::{FootPlanting, FootPlantingState};
use super::ground::{GroundQuery, HeightField, HeightFieldGround};
use super::system::plant_feet;
use crate::hierarchy::{add_hierarchy_epoch, add_skin_joints};
use crate::pose_ledger::add_pose_ledger;
use crate::problem::{AddedPlugins, add_problem_changes, warn_without_plugin};
use crate::schedule::IkSystems;
use bevy::ecs::entity_disabling::Disabled;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::lifecycle::Remove;
use bevy::ecs::observer::On;
use bevy::ecs::query::With;
use bevy::ecs::system::Query;
use bevy::ecs::world::DeferredWorld;
use bevy::log::warn;

/// Runs [`FootPlanting`] rigs against the ground `G`, in
/// [`IkSystems::FootPlanting`]. Add [`IkPlugin`](crate::IkPlugin) too
/// (before or after this one): it measures planted legs that a chain or
/// another rig moves; without it this plugin warns at start-up.
pub struct FootPlantingPlugin<G: GroundQuery = HeightFieldGround<'static>>(PhantomData<fn() -> G>);

impl<G: GroundQuery> Default for FootPlantingPlugin<G> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<G: GroundQuery> Plugin for FootPlantingPlugin<G> {
    fn build(&self, app: &mut App) {
        // One ground plants every rig (a rig cannot pick one): a second
        // plugin would plant each rig again from the pose the first wrote.
        if app
            .world()
            .get_resource::<AddedPlugins>()
            .is_some_and(|added| added.foot_planting)
        {
            warn!(
                "bevy_ik_rig: a second FootPlantingPlugin (ground {}) is not added: one ground \
                 plants every rig, and two would plant each twice a frame. Answer every ground \
                 from one GroundQuery of your own.",
                core::any::type_name::<G>()
            );
            return;
        }
        add_pose_ledger(app);
        add_hierarchy_epoch(app);
        add_skin_joints(app);
        add_problem_changes(app, |added| added.foot_planting = true);
        #[cfg(feature = "mesh_ground")]
        app.register_type::<super::ground::Ground>();
        #[cfg(feature = "avian")]
        app.register_type::<super::AvianGroundFilter>();
        app.register_type::<FootPlanting>()
            .register_type::<FootPlantingState>()
            .register_type::<HeightField>()
            .add_observer(enabled_again)
            .add_systems(PostUpdate, plant_feet::<G>.in_set(IkSystems::FootPlanting));
        // For `MeshGround`, and for a ground of the user's own that casts
        // with it (nothing to do where no mesh is marked `Ground`).
        #[cfg(feature = "mesh_ground")]
        app.add_systems(
            PostUpdate,
            super::ground::bring_ground_transforms_up_to_date
                .in_set(IkSystems::FootPlanting)
                .before(plant_feet::<G>),
        );
    }

    /// Without `IkPlugin` the rigs plant, but nothing measures a leg that
    /// another rig (or a chain) moves after it was planted, so its report
    /// would say "fine" where the ankle is not: say so once, at start-up.
    fn finish(&self, app: &mut App) {
        let checked = app
            .world()
            .get_resource::<AddedPlugins>()
            .is_some_and(|added| added.moved_legs);
        if !checked {
            warn!(
                "bevy_ik_rig: FootPlantingPlugin is in the app without IkPlugin: feet are \
                 planted, but a leg that another rig or a chain moves afterwards is not \
                 measured again, so its LegReport could say it is planted when it is not, \
                 and the one-call set-ups (PlantHumanoidFeet, PlantFeetByAnkles) plant \
                 nothing without SetUpPlugin. Add IkPlugin too."
            );
        }
    }
}

/// A rig's root enabled again (Bevy's `Disabled` taken off): its edits
/// meanwhile went unseen (it was left out of every query), so its settings
/// and bones are read afresh.
fn enabled_again(
    enabled: On<Remove, Disabled>,
    mut rigs: Query<&mut FootPlantingState, With<Disabled>>,
) {
    if let Ok(mut state) = rigs.get_mut(enabled.entity) {
        state.read_afresh = true;
    }
}

/// The `on_add` hook of [`FootPlanting`]: a rig added to an app without a
/// [`FootPlantingPlugin`] says so, once, and its `problem()` is
/// `PluginMissing`.
pub(super) fn warn_without_foot_planting_plugin(mut world: DeferredWorld, context: HookContext) {
    let entity = context.entity;
    if let Some(problem) = warn_without_plugin(
        &mut world,
        entity,
        "FootPlanting",
        "FootPlantingPlugin::<G>::default()` with a ground `G` (`MeshGround`, with the `mesh_ground` feature; `HeightFieldGround`; `AvianGround`, with `avian`; or your own `GroundQuery`",
        |added| added.foot_planting,
    ) && let Some(mut state) = world.get_mut::<FootPlantingState>(entity)
    {
        state.log.note(problem);
    }
}
