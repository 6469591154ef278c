//! The data behind the tuning panel, without any UI: a list of every IK
//! chain, foot-planting rig and retarget in the world, the fields a user
//! may edit, and live figures. A UI (the `egui` feature's panel, or your
//! own) edits [`IkInspector::rigs`]; the edits are written back to the
//! components in the next `PostUpdate`, before the IK systems run.
//!
//! ```
//! # use bevy::prelude::*;
//! # use bevy_ik_rig::prelude::*;
//! # use bevy_ik_rig::inspector::{IkInspector, IkInspectorPlugin, IkRigSettings};
//! let mut app = App::new();
//! app.add_plugins((MinimalPlugins, TransformPlugin, IkPlugin, IkInspectorPlugin));
//! # let root = app.world_mut().spawn(Transform::default()).id();
//! # let knee = app.world_mut().spawn((Transform::from_xyz(0.0, -1.0, 0.0), ChildOf(root))).id();
//! # let foot = app.world_mut().spawn((Transform::from_xyz(0.0, -1.0, 0.0), ChildOf(knee))).id();
//! app.world_mut().entity_mut(foot).insert(TwoBoneIk::default());
//! app.update();
//! let mut inspector = app.world_mut().resource_mut::<IkInspector>();
//! if let IkRigSettings::Chain(chain) = &mut inspector.rigs[0].settings {
//!     chain.weight = 0.5; // applied in the next update
//! }
//! ```

mod apply;
mod model;
mod refresh;

pub use model::{
    AimRigSettings, ChainSettings, FootPlantingSettings, IkInspector, IkRig, IkRigKind,
    IkRigSettings, IkRigStatus, IkSolverKind, JointLimitSetting, JointReadout, RetargetSettings,
};

use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;
use bevy::transform::TransformSystems;

use crate::schedule::IkSystems;

/// Keeps [`IkInspector`] up to date and applies its edits. Add
/// [`IkPlugin`](crate::IkPlugin) too.
#[derive(Default)]
pub struct IkInspectorPlugin;

impl Plugin for IkInspectorPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<IkInspector>();
        app.init_resource::<IkInspector>().add_systems(
            PostUpdate,
            (
                apply::apply_inspector_edits.before(IkSystems::Retarget),
                refresh::refresh_inspector.after(TransformSystems::Propagate),
            ),
        );
    }
}
