//! Retargeting: a motion made for one humanoid plays on another whose bones
//! have other names, lengths, rest poses and root set-up.
//!
//! - [`HumanoidMap`] finds which bone is which: an explicit map, or a
//!   normalised name matcher for the common naming schemes; missing and
//!   ambiguous bones are reported, not guessed.
//! - [`Transfer`] moves a pose across (pure math on [`Skeleton`] arrays):
//!   each mapped bone's model-space change from its own skeleton's rest pose
//!   is applied to the target's rest, then swung so its limb direction
//!   matches the source's; hips translation scales with leg length. Two
//!   skeletons that stand differently in their roots' space (a node above
//!   the hips turned, a Z-up armature node named as the source) are
//!   turned onto each other first, judged by their rest poses' up and
//!   sides.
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

pub use bake::{BakeError, RecordLength, RetargetRecorder};
pub use bone_map::{BoneMapError, HumanoidMap};
pub use component::{Retarget, RetargetState};
pub use humanoid::HumanoidBone;
pub use plugin::RetargetPlugin;
pub use transfer::{CarriedBone, ModelPose, Skeleton, Transfer, TransferSettings, direction_child};

use bevy::animation::{AnimatedBy, AnimationTargetId};
use bevy::ecs::{entity::Entity, hierarchy::Children, name::Name, world::World};
use bevy::log::warn;

/// Gives every named node under `rig` (itself included) the
/// [`AnimationTargetId`] Bevy's glTF loader gives the nodes of a file with
/// clips (the names from `rig` down), animated by `rig`. For characters
/// whose own file has no clips (KayKit's `mannequin.glb`), so that clips
/// from another file of the same rig (`Med_MovementBasic.glb`) play on them:
/// add an `AnimationPlayer` on `rig` afterwards. `rig` is the armature
/// node, the first named node of the file (`Rig`, `Armature`), not the
/// scene root Bevy spawns the file under (which has no name).
///
/// Returns how many nodes it gave an id; warns when none, naming the named
/// nodes below `rig` to pass instead.
pub fn add_animation_targets(world: &mut World, rig: Entity) -> usize {
    let mut added = 0;
    let mut stack = vec![(rig, Vec::<Name>::new())];
    while let Some((entity, mut path)) = stack.pop() {
        let Some(name) = world.get::<Name>(entity).cloned() else {
            continue;
        };
        path.push(name);
        let id = AnimationTargetId::from_names(path.iter());
        world.entity_mut(entity).insert((id, AnimatedBy(rig)));
        added += 1;
        if let Some(children) = world.get::<Children>(entity) {
            stack.extend(children.iter().map(|child| (*child, path.clone())));
        }
    }
    if added == 0 {
        warn!(
            "bevy_ik_rig: add_animation_targets on {rig}: it has no Name, so no node under it got an AnimationTargetId; pass the armature node, the first named node below it: {}",
            first_named_below(world, rig)
        );
    }
    added
}

/// The shallowest named nodes below `root` (labels, for a message).
fn first_named_below(world: &World, root: Entity) -> String {
    let mut level = vec![root];
    for _ in 0..16 {
        let next: Vec<Entity> = level
            .iter()
            .filter_map(|entity| world.get::<Children>(*entity))
            .flat_map(|children| children.iter().copied())
            .collect();
        let named: Vec<String> = next
            .iter()
            .filter_map(|entity| Some(format!("{entity} (\"{}\")", world.get::<Name>(*entity)?)))
            .collect();
        if !named.is_empty() {
            return named.join(", ");
        }
        if next.is_empty() {
            break;
        }
        level = next;
    }
    "none (has the scene spawned yet?)".to_string()
}
