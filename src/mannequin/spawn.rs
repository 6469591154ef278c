//! The mannequin as entities: for headless tests and for building clips.

use bevy::animation::{
    AnimatedBy, AnimationClip, AnimationPlayer, AnimationTargetId,
    graph::{AnimationGraph, AnimationGraphHandle, AnimationNodeIndex},
};
use bevy::asset::{Assets, Handle};
use bevy::ecs::entity::Entity;
use bevy::ecs::hierarchy::ChildOf;
use bevy::ecs::name::Name;
use bevy::ecs::world::World;
use bevy::math::Quat;
use bevy::transform::components::Transform;

use super::{Bone, ClipSamples, MannequinSpec};
use crate::bone_keys::add_bone_keys;

/// The entities of a spawned mannequin.
#[derive(Clone, Debug)]
pub struct MannequinBones {
    /// The character root: carries the `AnimationPlayer`; stands on the floor.
    pub root: Entity,
    /// Every bone, indexed like [`Bone::ALL`].
    pub bones: Vec<Entity>,
    /// The animation graph holding the clips.
    pub graph: Handle<AnimationGraph>,
    /// The graph node of each clip passed to [`spawn_mannequin`], in order.
    pub clips: Vec<AnimationNodeIndex>,
}

impl MannequinBones {
    /// The entity of `bone`.
    pub fn get(&self, bone: Bone) -> Entity {
        self.bones[bone.index()]
    }
}

impl MannequinSpec {
    /// The names from the character root to `bone`: what Bevy's glTF loader
    /// hashes into an [`AnimationTargetId`].
    pub fn bone_path(&self, bone: Bone) -> Vec<String> {
        let mut path = vec![self.naming.name(bone).to_string()];
        let mut current = bone;
        while let Some(parent) = current.parent() {
            path.push(self.naming.name(parent).to_string());
            current = parent;
        }
        path.extend(self.armature_name().map(str::to_string));
        path.push(self.name.clone());
        path.reverse();
        path
    }

    /// The animation target id of `bone`, as a glTF file of this mannequin
    /// gets it from Bevy's loader.
    pub fn target_id(&self, bone: Bone) -> AnimationTargetId {
        self.bone_path(bone).iter().collect()
    }

    /// An [`AnimationClip`] of `samples`: a rotation curve for every bone and
    /// a translation curve for the hips.
    pub fn animation_clip(&self, samples: &ClipSamples) -> AnimationClip {
        let mut clip = AnimationClip::default();
        for bone in Bone::ALL {
            let keys = &samples.keys[bone.index()];
            let transforms = samples.times.iter().zip(keys).map(|(t, key)| {
                let (translation, rotation) = self.in_armature(bone, key.translation, key.rotation);
                (
                    *t,
                    Transform::from_translation(translation).with_rotation(rotation),
                )
            });
            add_bone_keys(
                &mut clip,
                self.target_id(bone),
                transforms,
                bone == Bone::Hips,
            );
        }
        clip
    }
}

/// Spawns the mannequin's skeleton (no meshes) at `root_transform`, with an
/// `AnimationPlayer` on the root and `clips` in its graph (nothing playing
/// yet). Needs the `AnimationPlugin`'s assets.
pub fn spawn_mannequin(
    world: &mut World,
    spec: &MannequinSpec,
    root_transform: Transform,
    clips: &[ClipSamples],
) -> MannequinBones {
    let root = world
        .spawn((
            root_transform,
            Name::new(spec.name.clone()),
            AnimationPlayer::default(),
        ))
        .id();
    // Blender's armature node, if the spec has one.
    let top = match spec.armature_name() {
        Some(name) => world
            .spawn((spec.armature, Name::new(name), ChildOf(root)))
            .id(),
        None => root,
    };
    let mut bones: Vec<Entity> = Vec::with_capacity(Bone::ALL.len());
    for bone in Bone::ALL {
        let parent = bone.parent().map_or(top, |parent| bones[parent.index()]);
        let (translation, rotation) =
            spec.in_armature(bone, spec.rest_offset(bone), Quat::IDENTITY);
        let entity = world
            .spawn((
                Transform::from_translation(translation).with_rotation(rotation),
                Name::new(spec.naming.name(bone)),
                spec.target_id(bone),
                AnimatedBy(root),
                ChildOf(parent),
            ))
            .id();
        bones.push(entity);
    }
    let handles: Vec<_> = clips
        .iter()
        .map(|samples| {
            world
                .resource_mut::<Assets<AnimationClip>>()
                .add(spec.animation_clip(samples))
        })
        .collect();
    let (graph, nodes) = AnimationGraph::from_clips(handles);
    let graph = world.resource_mut::<Assets<AnimationGraph>>().add(graph);
    world
        .entity_mut(root)
        .insert(AnimationGraphHandle(graph.clone()));
    MannequinBones {
        root,
        bones,
        graph,
        clips: nodes,
    }
}
