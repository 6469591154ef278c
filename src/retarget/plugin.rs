use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use super::bake::RetargetRecorder;
use super::component::{Retarget, RetargetState};
use super::system::{capture_rest_on_add, retarget_poses};
use crate::pose_ledger::release_removed;
use crate::schedule::{IkSystems, configure_ik_sets};

/// Plays every [`Retarget`]'s source on its target in
/// [`IkSystems::Retarget`], and gives the target its own pose back when
/// the component goes. Part of [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct RetargetPlugin;

impl Plugin for RetargetPlugin {
    fn build(&self, app: &mut App) {
        configure_ik_sets(app);
        app.register_type::<Retarget>()
            .register_type::<RetargetState>()
            .register_type::<RetargetRecorder>()
            .add_systems(PostUpdate, retarget_poses.in_set(IkSystems::Retarget))
            .add_observer(capture_rest_on_add)
            .add_observer(release_removed::<Retarget, RetargetState>);
    }
}
