use bevy::app::{AnimationSystems, App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;

use crate::chains::ChainsPlugin;
use crate::ik_gizmos_hidden::IkGizmosHidden;
use crate::legs_moved::MovedLegsPlugin;
use crate::retarget::RetargetPlugin;
use crate::schedule::{IkSystems, configure_ik_sets};
use crate::set_up::SetUpPlugin;
use crate::timings::{FrameStartBookkeeping, IkTimings, reset_ik_timings};

/// Adds the IK systems: the [`IkSystems`] sets, chains ([`ChainsPlugin`]),
/// retargeting ([`RetargetPlugin`]), the one-call set-ups
/// ([`SetUpPlugin`]), the check of planted legs that a chain or another
/// rig moves after foot planting (`IkProblem::LegMovedByChain`,
/// `IkProblem::LegMovedByRig`) and the frame's [`IkTimings`]. Foot
/// planting needs a ground, so it has a plugin of its own to add beside
/// this one ([`FootPlantingPlugin`](crate::foot_planting::FootPlantingPlugin)).
/// Needs Bevy's `TransformPlugin` (part of `DefaultPlugins`); plays along
/// with `AnimationPlugin` when present.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// App::new().add_plugins((MinimalPlugins, TransformPlugin, IkPlugin)).run();
/// ```
#[derive(Default)]
pub struct IkPlugin;

impl Plugin for IkPlugin {
    fn build(&self, app: &mut App) {
        configure_ik_sets(app);
        app.add_plugins((ChainsPlugin, RetargetPlugin, SetUpPlugin, MovedLegsPlugin))
            .register_type::<IkGizmosHidden>()
            .register_type::<IkTimings>()
            .init_resource::<IkTimings>()
            .init_resource::<FrameStartBookkeeping>()
            .add_systems(
                PostUpdate,
                reset_ik_timings
                    .after(AnimationSystems)
                    .before(IkSystems::Retarget),
            );
    }
}
