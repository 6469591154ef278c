use bevy::app::{AnimationSystems, App, Plugin, PostUpdate};
use bevy::ecs::schedule::{IntoScheduleConfigs, SystemSet};
use bevy::transform::TransformSystems;

use crate::components::{CcdIk, IkJointLimit, TwoBoneIk};
use crate::retarget::{capture_rest_on_add, retarget_poses};
use crate::systems::{release_removed_chain, solve_ccd_chains, solve_two_bone_chains};
use crate::timings::{IkTimings, reset_ik_timings};

/// The IK systems, in `PostUpdate`, after animation sampling
/// ([`AnimationSystems`]) and before transform propagation
/// ([`TransformSystems::Propagate`]): IK corrects the pose the animation
/// produced this frame, and propagation then carries it to
/// `GlobalTransform`. Order your own systems against these sets.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IkSystems {
    /// Retargets ([`Retarget`](crate::retarget::Retarget)): a source pose
    /// played on another skeleton, before anything corrects it.
    Retarget,
    /// Foot planting rigs ([`FootPlantingPlugin`](crate::foot_planting::FootPlantingPlugin)):
    /// pelvis and legs, before the chains so arms solve against the
    /// lowered body.
    FootPlanting,
    /// Solves [`CcdIk`] chains, then [`TwoBoneIk`] chains (so a limb whose
    /// root hangs from a CCD spine solves against the spine's new pose).
    Solve,
}

/// Adds the IK systems. Needs Bevy's `TransformPlugin` (part of
/// `DefaultPlugins`); plays along with `AnimationPlugin` when present.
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
        app.register_type::<TwoBoneIk>()
            .register_type::<CcdIk>()
            .register_type::<IkJointLimit>()
            .configure_sets(
                PostUpdate,
                (
                    IkSystems::Retarget,
                    IkSystems::FootPlanting,
                    IkSystems::Solve,
                )
                    .chain()
                    .after(AnimationSystems)
                    .before(TransformSystems::Propagate),
            )
            .add_systems(
                PostUpdate,
                (solve_ccd_chains, solve_two_bone_chains)
                    .chain()
                    .in_set(IkSystems::Solve),
            )
            .add_systems(PostUpdate, retarget_poses.in_set(IkSystems::Retarget))
            .init_resource::<IkTimings>()
            .add_systems(
                PostUpdate,
                reset_ik_timings
                    .after(AnimationSystems)
                    .before(IkSystems::Retarget),
            )
            .add_observer(capture_rest_on_add)
            .add_observer(release_removed_chain::<TwoBoneIk>)
            .add_observer(release_removed_chain::<CcdIk>);
    }
}
