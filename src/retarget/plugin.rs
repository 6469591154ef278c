use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::bake::RetargetRecorder;
use super::component::{Retarget, RetargetState};
use super::system::{capture_rest_on_add, retarget_poses};
use crate::hierarchy::add_hierarchy_epoch;
use crate::pose_ledger::{NotePreIkPoses, add_pose_ledger};
use crate::problem::{add_problem_changes, warn_without_plugin};
use crate::schedule::IkSystems;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::world::DeferredWorld;

/// Plays every [`Retarget`]'s source on its target in
/// [`IkSystems::Retarget`]; the target is back in its own pose when the
/// component goes or is off. Part of [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct RetargetPlugin;

impl Plugin for RetargetPlugin {
    fn build(&self, app: &mut App) {
        add_pose_ledger(app);
        // (The order the retargets play in is kept while it is unchanged.)
        add_hierarchy_epoch(app);
        add_problem_changes(app, |added| added.retarget = true);
        app.register_type::<Retarget>()
            .register_type::<RetargetState>()
            .register_type::<RetargetRecorder>()
            .add_systems(
                PostUpdate,
                retarget_poses
                    .in_set(IkSystems::Retarget)
                    .after(NotePreIkPoses),
            )
            .add_observer(capture_rest_on_add);
    }
}

/// The `on_add` hook of [`Retarget`]: one added to an app without
/// [`RetargetPlugin`] (nor [`IkPlugin`](crate::IkPlugin)) says so, once,
/// and its `problem()` is `PluginMissing`.
pub(super) fn warn_without_retarget_plugin(mut world: DeferredWorld, context: HookContext) {
    let entity = context.entity;
    if let Some(problem) =
        warn_without_plugin(&mut world, entity, "Retarget", "IkPlugin", |added| {
            added.retarget
        })
        && let Some(mut state) = world.get_mut::<RetargetState>(entity)
    {
        state.log.note(problem);
    }
}
