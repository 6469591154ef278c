//! The generated `assets/*.glb` load through Bevy's glTF loader and play
//! exactly the motion of the in-world mannequin (issue 3: the project's own
//! characters).

mod common;

use bevy::animation::{
    AnimationClip, AnimationPlayer,
    graph::{AnimationGraph, AnimationGraphHandle},
};
use bevy::gltf::Gltf;
use bevy::prelude::*;
use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin, write_glb};
use common::*;

fn assets() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

#[test]
fn committed_assets_match_the_generator() {
    for spec in [MannequinSpec::standard(), MannequinSpec::stocky()] {
        let generated = write_glb(&spec, &[spec.sample_walk(48), spec.sample_idle(48)]);
        let committed = std::fs::read(assets().join(format!("{}.glb", spec.name))).unwrap();
        assert!(
            generated == committed,
            "assets/{}.glb is stale: run `cargo run --example generate_mannequins`",
            spec.name
        );
    }
}

#[test]
fn loaded_mannequin_walks_like_the_spawned_one() {
    for spec in [MannequinSpec::standard(), MannequinSpec::stocky()] {
        let mut app = gltf_app(&assets(), |_| {});
        let (holder, gltf) = spawn_gltf_scene(&mut app, &format!("{}.glb", spec.name));
        let loaded_root = find_named(&mut app, holder, &spec.name).expect("the root node");
        // Every bone is there, and the body is skinned.
        let loaded_bones: Vec<Entity> = Bone::ALL
            .iter()
            .map(|bone| {
                find_named(&mut app, holder, spec.naming.name(*bone))
                    .unwrap_or_else(|| panic!("{bone:?}"))
            })
            .collect();
        let mut skinned = app
            .world_mut()
            .query::<&bevy::mesh::skinning::SkinnedMesh>();
        assert_eq!(skinned.iter(app.world()).count(), 1);

        // Play the file's walk on it, and the generator's walk on a spawned twin.
        let gltf = app
            .world()
            .resource::<Assets<Gltf>>()
            .get(&gltf)
            .expect("the glTF loads");
        let walk = gltf
            .named_animations
            .get("walk")
            .expect("a walk clip")
            .clone();
        assert!(gltf.named_animations.contains_key("idle"));
        let (graph, node) = AnimationGraph::from_clip(walk);
        let graph = app
            .world_mut()
            .resource_mut::<Assets<AnimationGraph>>()
            .add(graph);
        let mut root = app.world_mut().entity_mut(loaded_root);
        root.insert(AnimationGraphHandle(graph));
        root.get_mut::<AnimationPlayer>()
            .expect("the loader's AnimationPlayer")
            .play(node)
            .repeat();
        let twin = spawn_mannequin(
            app.world_mut(),
            &spec,
            Transform::default(),
            &[spec.sample_walk(48)],
        );
        app.world_mut()
            .get_mut::<AnimationPlayer>(twin.root)
            .unwrap()
            .play(twin.clips[0])
            .repeat();
        assert!(app.world().resource::<Assets<AnimationClip>>().len() >= 3);

        let mut worst = 0.0f32;
        let foot = loaded_bones[Bone::FootL.index()];
        let (mut nearest, mut farthest) = (f32::INFINITY, f32::NEG_INFINITY);
        for _ in 0..90 {
            app.update();
            let z = app
                .world()
                .get::<GlobalTransform>(foot)
                .unwrap()
                .translation()
                .z;
            nearest = nearest.min(z);
            farthest = farthest.max(z);
            for bone in Bone::ALL {
                let entity = loaded_bones[bone.index()];
                let loaded = app
                    .world()
                    .get::<GlobalTransform>(entity)
                    .unwrap()
                    .translation();
                let spawned = app
                    .world()
                    .get::<GlobalTransform>(twin.get(bone))
                    .unwrap()
                    .translation();
                worst = worst.max(loaded.distance(spawned));
            }
        }
        println!(
            "{}: loaded vs spawned walk, worst joint distance {worst:e} m",
            spec.name
        );
        assert!(
            worst < 1e-4,
            "{}: the loaded walk differs by {worst} m",
            spec.name
        );
        assert!(
            farthest - nearest > 0.5 * spec.stride * 0.6,
            "{}: the loaded foot did not walk",
            spec.name
        );
    }
}
