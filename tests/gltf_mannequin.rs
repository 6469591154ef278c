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
use bevy_ik_rig::mannequin::{Bone, MannequinSpec, write_glb};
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
        let twin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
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

/// The README's "Add IK to your glTF character", run headless: the hand of
/// the loaded mannequin, walking, reaches the target.
#[test]
fn readme_walkthrough_hand_reaches_its_target() {
    use bevy::gltf::GltfAssetLabel;
    use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
    use bevy_ik_rig::prelude::*;

    #[derive(Component)]
    struct HandTarget;

    // Step 3 of the README, as written there.
    fn add_arm_ik(
        ready: On<WorldInstanceReady>,
        mut commands: Commands,
        children: Query<&Children>,
        names: Query<&Name>,
        target: Single<Entity, With<HandTarget>>,
    ) {
        let hand = children
            .iter_descendants(ready.entity)
            .find(|bone| names.get(*bone).is_ok_and(|name| name.as_str() == "hand.L"));
        let Some(hand) = hand else {
            warn!("the character has no bone named hand.L");
            return;
        };
        commands.entity(hand).insert(TwoBoneIk {
            target: IkTarget::Entity(*target),
            pole: Some(IkPole::Direction(Vec3::NEG_Z)), // elbow back
            ..default()
        });
    }

    let mut app = gltf_app(&assets(), |_| {});
    let goal = Vec3::new(0.45, 1.3, 0.3);
    app.world_mut()
        .spawn((HandTarget, Transform::from_translation(goal)));
    let assets = app.world().resource::<AssetServer>();
    let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
    // Loaded up front, as an app would: loading the clip only after the
    // scene had spawned made the scene despawn and respawn here.
    let walk = assets.load(GltfAssetLabel::Animation(0).from_asset("mannequin.glb"));
    app.world_mut()
        .spawn(WorldAssetRoot(scene))
        .observe(add_arm_ik);
    let mut hand = None;
    for _ in 0..3000 {
        app.update();
        let mut chains = app.world_mut().query_filtered::<Entity, With<TwoBoneIk>>();
        hand = chains.iter(app.world()).next();
        if hand.is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    hand.expect("the observer put TwoBoneIk on hand.L");

    // Step 4: the walk plays; the hand still lands on the target every frame.
    let (graph, node) = AnimationGraph::from_clip(walk);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    // Every player the walk does not play yet, each frame: the scene may
    // still despawn and respawn while its assets settle (seen here now and
    // then; once in CI the walk did not play at all, most likely started
    // on a player that a respawn then replaced).
    let play_walk = |app: &mut App| {
        let mut players = app
            .world_mut()
            .query_filtered::<(Entity, &mut AnimationPlayer), Without<AnimationGraphHandle>>();
        let started: Vec<Entity> = players
            .iter_mut(app.world_mut())
            .map(|(player, mut animation)| {
                animation.play(node).repeat();
                player
            })
            .collect();
        for player in started {
            app.world_mut()
                .entity_mut(player)
                .insert(AnimationGraphHandle(graph.clone()));
        }
    };
    play_walk(&mut app);
    // Found again each frame, for the same reason; the observer then puts
    // the chain on the new hand.
    let find = |app: &mut App| {
        let mut names = app.world_mut().query::<(Entity, &Name, Has<TwoBoneIk>)>();
        let mut thigh = None;
        let mut hand = None;
        for (entity, name, chain) in names.iter(app.world()) {
            match name.as_str() {
                "thigh.L" => thigh = Some(entity),
                "hand.L" if chain => hand = Some(entity),
                _ => {}
            }
        }
        thigh.zip(hand)
    };
    let mut worst = 0.0f32;
    let mut thigh_rotations = Vec::new();
    for frame in 0..90 {
        play_walk(&mut app);
        app.update();
        // Right after a respawn the new hand has no chain yet: skip.
        let Some((thigh, hand)) = find(&mut app) else {
            continue;
        };
        if frame >= 10 {
            worst = worst.max(global_translation(&app, hand).distance(goal));
        }
        thigh_rotations.push(app.world().get::<Transform>(thigh).unwrap().rotation);
    }
    let swing = thigh_rotations[10].angle_between(thigh_rotations[40]);
    assert!(
        swing > 0.1,
        "the walk does not play (thigh turned {swing} rad)"
    );
    println!(
        "README walk-through: walking mannequin's hand, worst distance to target {worst:.6} m"
    );
    assert!(worst < 1e-3, "the hand missed the target by {worst} m");
}
