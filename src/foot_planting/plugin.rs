use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;
use core::marker::PhantomData;

use super::component::{FootPlanting, FootPlantingState};
use super::ground::{GroundQuery, HeightField, HeightFieldGround};
use super::system::plant_feet;
use crate::hierarchy::add_hierarchy_epoch;
use crate::pose_ledger::add_pose_ledger;
use crate::problem::{add_problem_changes, warn_without_plugin};
use crate::schedule::IkSystems;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::world::DeferredWorld;
use core::sync::atomic::AtomicBool;

/// Runs [`FootPlanting`] rigs against the ground `G`, in
/// [`IkSystems::FootPlanting`]. Add [`IkPlugin`](crate::IkPlugin) too.
pub struct FootPlantingPlugin<G: GroundQuery = HeightFieldGround<'static>>(PhantomData<fn() -> G>);

impl<G: GroundQuery> Default for FootPlantingPlugin<G> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<G: GroundQuery> Plugin for FootPlantingPlugin<G> {
    fn build(&self, app: &mut App) {
        add_pose_ledger(app);
        add_hierarchy_epoch(app);
        add_problem_changes(app, |added| added.foot_planting = true);
        #[cfg(feature = "mesh_ground")]
        app.register_type::<super::ground::Ground>();
        #[cfg(feature = "avian")]
        app.register_type::<super::AvianGroundFilter>();
        app.register_type::<FootPlanting>()
            .register_type::<FootPlantingState>()
            .register_type::<HeightField>()
            .add_systems(PostUpdate, plant_feet::<G>.in_set(IkSystems::FootPlanting));
    }
}

/// The `on_add` hook of [`FootPlanting`]: a rig added to an app without a
/// [`FootPlantingPlugin`] says so, once, and its `problem()` is
/// `PluginMissing`.
pub(super) fn warn_without_foot_planting_plugin(mut world: DeferredWorld, context: HookContext) {
    static WARNED: AtomicBool = AtomicBool::new(false);
    let entity = context.entity;
    if let Some(problem) = warn_without_plugin(
        &mut world,
        entity,
        "FootPlanting",
        "FootPlantingPlugin::<MeshGround>::default() (or another ground)",
        |added| added.foot_planting,
        &WARNED,
    ) && let Some(mut state) = world.get_mut::<FootPlantingState>(entity)
    {
        state.log.note(problem);
    }
}
