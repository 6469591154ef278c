//! Retargeting: a motion made for one humanoid plays on another whose bones
//! have other names, lengths, rest poses and root set-up.
//!
//! - [`HumanoidMap`] finds which bone is which: an explicit map, or a
//!   normalised name matcher for the common naming schemes; missing and
//!   ambiguous bones are reported, not guessed.
//! - [`Transfer`] moves a pose across (pure math on [`Skeleton`] arrays):
//!   each mapped bone's model-space change from its own skeleton's rest pose
//!   is applied to the target's rest, then swung so its limb direction
//!   matches the source's; hips translation scales with hip height.
//! - [`Retarget`] does it live, every frame, in [`IkSystems::Retarget`]
//!   (before foot planting, which can then fix contacts); with a
//!   [`RetargetRecorder`] beside it, the result bakes into an
//!   `AnimationClip` for the target.
//!
//! [`IkSystems::Retarget`]: crate::schedule::IkSystems::Retarget

mod bake;
mod bone_map;
mod component;
mod humanoid;
mod plugin;
mod system;
mod transfer;

pub use bake::{BakeError, RetargetRecorder};
pub use bone_map::{BoneMapError, HumanoidMap};
pub use component::{Retarget, RetargetState};
pub use humanoid::HumanoidBone;
pub use plugin::RetargetPlugin;
pub use transfer::{CarriedBone, ModelPose, Skeleton, Transfer, TransferSettings, direction_child};

use bevy::animation::{AnimatedBy, AnimationTargetId};
use bevy::ecs::{entity::Entity, hierarchy::Children, name::Name, world::World};

/// Gives every named node under `rig` (itself included) the
/// [`AnimationTargetId`] Bevy's glTF loader gives the nodes of a file with
/// clips (the names from `rig` down), animated by `rig`. For characters
/// whose own file has no clips (KayKit's `mannequin.glb`), so that clips
/// from another file of the same rig (`Med_MovementBasic.glb`) play on them:
/// add an `AnimationPlayer` on `rig` afterwards.
pub fn add_animation_targets(world: &mut World, rig: Entity) {
    let mut stack = vec![(rig, Vec::<Name>::new())];
    while let Some((entity, mut path)) = stack.pop() {
        let Some(name) = world.get::<Name>(entity).cloned() else {
            continue;
        };
        path.push(name);
        let id = AnimationTargetId::from_names(path.iter());
        world.entity_mut(entity).insert((id, AnimatedBy(rig)));
        if let Some(children) = world.get::<Children>(entity) {
            stack.extend(children.iter().map(|child| (*child, path.clone())));
        }
    }
}
