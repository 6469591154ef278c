use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::bake::RetargetRecorder;
use super::component::{Retarget, RetargetState};
use super::system::{capture_rest_on_add, retarget_poses};
use crate::pose_ledger::add_pose_ledger;
use crate::schedule::IkSystems;

/// Plays every [`Retarget`]'s source on its target in
/// [`IkSystems::Retarget`]; the target is back in its own pose when the
/// component goes or is off. Part of [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct RetargetPlugin;

impl Plugin for RetargetPlugin {
    fn build(&self, app: &mut App) {
        add_pose_ledger(app);
        app.register_type::<Retarget>()
            .register_type::<RetargetState>()
            .register_type::<RetargetRecorder>()
            .add_systems(PostUpdate, retarget_poses.in_set(IkSystems::Retarget))
            .add_observer(capture_rest_on_add);
    }
}
