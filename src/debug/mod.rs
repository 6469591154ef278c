//! Debug drawing with Bevy's gizmos (feature `debug`): chain bones, joint
//! limits, targets, poles and the effector's error; aim rays and clamp
//! cones; foot planting's ground
//! rays, hits, ankle targets and pelvis offset; a retarget's source and
//! target limb directions.
//!
//! ```no_run
//! # use bevy::prelude::*;
//! # use bevy_ik_rig::prelude::*;
//! use bevy_ik_rig::debug::{IkDebugPlugin, IkDebugSettings};
//! App::new()
//!     .add_plugins((DefaultPlugins, IkPlugin, IkDebugPlugin))
//!     .insert_resource(IkDebugSettings { limits: false, ..default() })
//!     .run();
//! ```
//!
//! Each drawing system runs only while its kind is switched on in
//! [`IkDebugSettings`], so drawing that is off costs nothing; put
//! [`IkGizmosHidden`](crate::IkGizmosHidden) on a rig to leave it out.

mod draw;

use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::IntoScheduleConfigs;
use bevy::ecs::system::Res;
use bevy::gizmos::AppGizmoBuilder;
use bevy::gizmos::config::{GizmoConfigGroup, GizmoConfigStore};
use bevy::prelude::{ReflectDefault, ReflectResource};
use bevy::reflect::Reflect;
use bevy::transform::TransformSystems;

/// The gizmo group everything here draws in: set its line width, depth bias
/// or render layers through `GizmoConfigStore`.
#[derive(Default, Reflect, GizmoConfigGroup)]
pub struct IkGizmos;

/// What the debug drawing shows.
#[derive(Resource, Clone, Debug, PartialEq, Reflect)]
#[reflect(Resource, Default)]
pub struct IkDebugSettings {
    /// Master switch.
    pub enabled: bool,
    /// Chain bones and joints.
    pub bones: bool,
    /// Targets, poles, and a line from each end joint to its target (green
    /// within the chain's tolerance, red beyond: a `CcdIk`'s `tolerance`,
    /// 1e-3 for a `TwoBoneIk`, or 0.1 % of the chain's reach where that is
    /// more).
    pub targets: bool,
    /// CCD joint limits: hinge arcs, swing cones.
    pub limits: bool,
    /// Foot planting: ground rays (grey) and hits (blue), ankle targets
    /// (yellow in swing, green in stance), the pelvis offset (magenta),
    /// held feet and their release radius (red).
    pub foot_planting: bool,
    /// Retargets: source (orange) and target (cyan) limbs, and the
    /// source's direction drawn from each target limb (white).
    pub retarget: bool,
}

impl Default for IkDebugSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            bones: true,
            targets: true,
            limits: true,
            foot_planting: true,
            retarget: true,
        }
    }
}

/// Draws the IK rigs with gizmos, after transform propagation (so the
/// solved pose is drawn in the frame it was solved).
#[derive(Default)]
pub struct IkDebugPlugin;

impl Plugin for IkDebugPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<IkDebugSettings>()
            .register_type::<IkDebugSettings>()
            .init_gizmo_group::<IkGizmos>()
            .add_systems(
                PostUpdate,
                (
                    draw::draw_chains.run_if(showing(|s| s.bones || s.targets || s.limits)),
                    draw::draw_aims.run_if(showing(|s| s.bones || s.targets || s.limits)),
                    draw::draw_foot_planting.run_if(showing(|s| s.foot_planting)),
                    draw::draw_retargets.run_if(showing(|s| s.retarget)),
                )
                    .after(TransformSystems::Propagate),
            );
        // Drawn over the characters' meshes: bones are inside them.
        if let Some(mut store) = app.world_mut().get_resource_mut::<GizmoConfigStore>() {
            let (config, _) = store.config_mut::<IkGizmos>();
            config.depth_bias = -1.0;
            config.line.width = 2.5;
        }
    }
}

/// A run condition: debug drawing is on, and so is `kind`.
fn showing(kind: fn(&IkDebugSettings) -> bool) -> impl Fn(Option<Res<IkDebugSettings>>) -> bool {
    move |settings| settings.is_some_and(|settings| settings.enabled && kind(&settings))
}
