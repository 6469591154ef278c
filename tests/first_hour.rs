//! The mistakes a new user makes in the first hour, one test each: every
//! one gives the exact `problem()`, an `IkProblemChanged` on the rig, and
//! one warning that names the fix. Nothing is silent.

mod common;

use std::sync::{Arc, Mutex};

use bevy::mesh::skinning::SkinnedMesh;
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlanting, FootPlantingLeg, FootPlantingPlugin, FootPlantingState, HeightField,
    HeightFieldGround, MeshGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinSpec};
use bevy_ik_rig::prelude::*;
use common::warnings::{capture_warnings, run};
use common::*;

/// Every `IkProblemChanged` triggered in `app`, in order.
fn problem_events(app: &mut App) -> Arc<Mutex<Vec<IkProblemChanged>>> {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let sink = seen.clone();
    app.add_observer(move |changed: On<IkProblemChanged>| {
        sink.lock().unwrap().push(changed.event().clone());
    });
    seen
}

/// The one warning of `warnings`, checked to contain each of `fix`.
fn one_warning_naming(warnings: &[String], fix: &[&str]) {
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    for words in fix {
        assert!(warnings[0].contains(words), "no {words:?} in {warnings:?}");
    }
}

/// A walking mannequin with `rig` on its root, in a headless app with
/// foot planting on `ground`.
fn planted(ground: HeightField, rig: impl FnOnce(&MannequinSpec) -> FootPlanting) -> (App, Entity) {
    let mut app = headless_app_with(|app| {
        app.insert_resource(ground)
            .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let spec = MannequinSpec::standard();
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(rig(&spec));
    (app, mannequin.root)
}

/// Every `IkProblemChanged` of `app` from now, and a walking mannequin
/// spawned in it with its foot planting (the rig's root).
fn planted_walker_in(app: &mut App) -> (Arc<Mutex<Vec<IkProblemChanged>>>, Entity) {
    let events = problem_events(app);
    let spec = MannequinSpec::standard();
    let mannequin = walking_mannequin(app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(spec.foot_planting());
    (events, mannequin.root)
}

/// [`spawn_bones`] with a `Name` on each bone.
fn named_bones(world: &mut World, parent: Option<Entity>, bones: &[(&str, Vec3)]) -> Vec<Entity> {
    let offsets: Vec<Vec3> = bones.iter().map(|(_, offset)| *offset).collect();
    let entities = spawn_bones(world, parent, &offsets);
    for (entity, (name, _)) in entities.iter().zip(bones) {
        world
            .entity_mut(*entity)
            .insert(Name::new(name.to_string()));
    }
    entities
}

fn rig_problem(app: &App, root: Entity) -> Option<IkProblem> {
    app.world()
        .get::<FootPlantingState>(root)
        .unwrap()
        .problem()
}

fn chain_problem(app: &App, end: Entity) -> Option<IkProblem> {
    app.world().get::<IkChainState>(end).unwrap().problem()
}

/// The README's first example ("Add IK to a chain"), as it is there: the
/// foot reaches its target with no problem. (Before, its target was 0.94
/// from the hip, beyond the leg's 0.87: the leg stopped 7 cm short, the
/// warning unseen under `MinimalPlugins`, which log nothing.)
#[test]
fn the_readme_chain_reaches_its_target() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let commands = &mut app.world_mut().commands();
    let target = commands.spawn(Transform::from_xyz(0.2, 0.35, 0.3)).id();
    let hip = commands.spawn(Transform::from_xyz(0.0, 1.0, 0.0)).id();
    let knee = commands
        .spawn((Transform::from_xyz(0.0, -0.45, 0.0), ChildOf(hip)))
        .id();
    let foot = commands
        .spawn((
            Transform::from_xyz(0.0, -0.42, 0.0),
            ChildOf(knee),
            TwoBoneIk {
                target: IkTarget::Entity(target),
                pole: Some(IkPole::Local(Vec3::Z)),
                ..default()
            },
        ))
        .id();
    let warnings = run("the README's leg", &mut app, 3);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(chain_problem(&app, foot), None);
    let reached = global_translation(&app, foot).distance(Vec3::new(0.2, 0.35, 0.3));
    assert!(reached < 1e-4, "{reached}");
    // The knee bends forward, toward the pole.
    assert!(global_translation(&app, knee).z > 0.0);
}

#[test]
fn a_chain_in_an_app_without_ik_plugin_says_so() {
    let _serial = capture_warnings();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin));
    let events = problem_events(&mut app);
    let arm = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, Vec3::Y * 0.3, Vec3::Y * 0.3],
    );
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.2, 0.3, 0.0)),
        ..default()
    });
    let warnings = run("no IkPlugin", &mut app, 3);
    let problem = IkProblem::PluginMissing("IkPlugin");
    assert_eq!(chain_problem(&app, arm[2]), Some(problem.clone()));
    assert_eq!(
        *events.lock().unwrap(),
        [IkProblemChanged {
            entity: arm[2],
            component: "TwoBoneIk",
            problem: Some(problem),
        }]
    );
    one_warning_naming(&warnings, &["TwoBoneIk", "add `IkPlugin` to the app"]);
}

/// Each one-call set-up says it misses `IkPlugin` (which adds them), in an
/// app with foot planting's plugin and in one with none. (Before, each sat
/// on its root forever, no warning and no event.)
#[test]
fn each_set_up_in_an_app_without_ik_plugin_says_so() {
    let _serial = capture_warnings();
    for with_foot_planting in [false, true] {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, TransformPlugin));
        if with_foot_planting {
            app.insert_resource(HeightField::flat(0.0))
                .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
        }
        let events = problem_events(&mut app);
        let world = app.world_mut();
        let chains = world
            .spawn(ChainsByName::default().with("hand.L", TwoBoneIk::default()))
            .id();
        let humanoid = world.spawn(PlantHumanoidFeet::default()).id();
        let by_ankles = world.spawn(PlantFeetByAnkles::new("hips", ["foot.L"])).id();
        let warnings = run("set-ups without IkPlugin", &mut app, 3);
        let warnings: Vec<&String> = warnings
            .iter()
            .filter(|warning| !warning.contains("FootPlantingPlugin is in the app"))
            .collect();
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        let problem = Some(IkProblem::PluginMissing("IkPlugin"));
        for (root, kind) in [
            (chains, "ChainsByName"),
            (humanoid, "PlantHumanoidFeet"),
            (by_ankles, "PlantFeetByAnkles"),
        ] {
            assert!(
                warnings
                    .iter()
                    .any(|warning| warning.contains(kind) && warning.contains("add `IkPlugin`")),
                "no warning names {kind}: {warnings:?}"
            );
            assert!(
                events.lock().unwrap().contains(&IkProblemChanged {
                    entity: root,
                    component: kind,
                    problem: problem.clone(),
                }),
                "{kind}: {:?}",
                events.lock().unwrap()
            );
        }
        assert_eq!(
            app.world().get::<ChainsByName>(chains).unwrap().problem(),
            problem
        );
    }
}

/// Every chain kind says it misses its plugin, once in each app: a
/// `CcdIk` and an `AimIk` after a `TwoBoneIk`, and a second app as the
/// first (one flag for the whole process and all three kinds said it for
/// the first chain only).
#[test]
fn each_chain_kind_in_each_app_says_it_misses_its_plugin() {
    let _serial = capture_warnings();
    for app_number in 0..2 {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, TransformPlugin));
        let world = app.world_mut();
        let target = IkTarget::Position(Vec3::new(0.2, 0.3, 0.0));
        for (index, kind) in ["TwoBoneIk", "CcdIk", "AimIk"].into_iter().enumerate() {
            let root = Vec3::X * index as f32;
            let arm = spawn_bones(world, None, &[root, Vec3::Y * 0.3, Vec3::Y * 0.3]);
            let mut end = world.entity_mut(arm[2]);
            match kind {
                "TwoBoneIk" => end.insert(TwoBoneIk {
                    target,
                    ..default()
                }),
                "CcdIk" => end.insert(CcdIk {
                    target,
                    ..default()
                }),
                _ => end.insert(AimIk {
                    target,
                    ..default()
                }),
            };
            // A second chain of the kind adds no warning.
            let other = spawn_bones(world, None, &[root, Vec3::Y * 0.3, Vec3::Y * 0.3]);
            world.entity_mut(other[2]).insert(TwoBoneIk {
                target,
                ..default()
            });
        }
        let warnings = run("no IkPlugin", &mut app, 3);
        assert_eq!(warnings.len(), 3, "app {app_number}: {warnings:?}");
        for kind in ["TwoBoneIk", "CcdIk", "AimIk"] {
            assert!(
                warnings.iter().any(|warning| warning.contains(kind)),
                "app {app_number}: no warning names {kind}: {warnings:?}"
            );
        }
    }
}

#[test]
fn foot_planting_without_its_plugin_says_so() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (events, root) = planted_walker_in(&mut app);
    let warnings = run("no FootPlantingPlugin", &mut app, 3);
    let Some(IkProblem::PluginMissing(plugin)) = rig_problem(&app, root) else {
        panic!("{:?}", rig_problem(&app, root));
    };
    assert!(plugin.starts_with("FootPlantingPlugin::<G>"), "{plugin}");
    assert_eq!(events.lock().unwrap().len(), 1);
    one_warning_naming(
        &warnings,
        &[
            "FootPlanting",
            "add `FootPlantingPlugin::<G>::default()` with a ground",
            "`MeshGround`, with the `mesh_ground` feature",
        ],
    );
}

#[test]
fn mesh_ground_with_nothing_marked_ground_says_so() {
    let _serial = capture_warnings();
    let mut app = headless_app_with(|app| {
        app.add_plugins((
            bevy::mesh::MeshPlugin,
            FootPlantingPlugin::<MeshGround>::default(),
        ));
    });
    let (events, root) = planted_walker_in(&mut app);
    let warnings = run("nothing marked Ground", &mut app, 10);
    assert_eq!(rig_problem(&app, root), Some(IkProblem::NoGroundEntity));
    assert_eq!(events.lock().unwrap().len(), 1);
    one_warning_naming(&warnings, &["add the `Ground` component"]);
}

/// The README's "by hand" app has no `MeshPlugin`, so no `Assets<Mesh>`
/// for Bevy's mesh ray cast. (Before, the app panicked on its first frame:
/// "Parameter `Res<Assets<Mesh>>` failed validation", a rig or none.)
#[test]
fn mesh_ground_without_mesh_assets_says_so() {
    let _serial = capture_warnings();
    ground_without_its_resource_says_so::<MeshGround>(
        "Assets<Mesh>",
        &["Assets<Mesh>", "MeshPlugin", "DefaultPlugins"],
    );
}

/// `HeightFieldGround` (the plugin's default ground) with no `HeightField`
/// resource. (Before: after a second `NoGroundHit`, whose advice is where
/// to put the ground and how to mark a mesh.)
#[test]
fn a_height_field_ground_without_its_resource_says_so() {
    let _serial = capture_warnings();
    ground_without_its_resource_says_so::<HeightFieldGround>(
        "HeightField",
        &["HeightField", "insert_resource"],
    );
}

/// A walking mannequin planted on ground `G` in an app without the
/// resource `G` needs: the rig's problem names `resource`, once, and the
/// one warning names each of `fix`.
fn ground_without_its_resource_says_so<G: bevy_ik_rig::foot_planting::GroundQuery>(
    resource: &'static str,
    fix: &[&str],
) {
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<G>::default());
    });
    let (events, root) = planted_walker_in(&mut app);
    let warnings = run(resource, &mut app, 10);
    assert_eq!(
        rig_problem(&app, root),
        Some(IkProblem::GroundResourceMissing(resource))
    );
    assert_eq!(events.lock().unwrap().len(), 1);
    one_warning_naming(&warnings, fix);
}

#[test]
fn a_rig_that_finds_no_ground_for_a_second_says_so() {
    let _serial = capture_warnings();
    // The ground is 50 m down: no ray reaches it.
    let (mut app, root) = planted(HeightField::flat(-50.0), MannequinSpec::foot_planting);
    let events = problem_events(&mut app);
    let early = run("no ground, half a second", &mut app, 30);
    assert_eq!(rig_problem(&app, root), None, "said before a second");
    assert!(early.is_empty(), "{early:?}");
    let warnings = run("no ground, a second and more", &mut app, 40);
    assert_eq!(rig_problem(&app, root), Some(IkProblem::NoGroundHit));
    assert_eq!(events.lock().unwrap().len(), 1);
    one_warning_naming(&warnings, &["no leg's ray has hit the ground", "ray_below"]);
}

#[test]
fn a_pelvis_that_is_not_above_the_hips_says_so() {
    let _serial = capture_warnings();
    let spec = MannequinSpec::standard();
    // The spine hangs from the hips beside the thighs: not their parent.
    let (mut app, root) = planted(HeightField::flat(0.0), |spec| FootPlanting {
        pelvis: spec.naming.name(Bone::Spine).into(),
        ..spec.foot_planting()
    });
    let warnings = run("pelvis beside the thighs", &mut app, 10);
    let rig = app.world().get::<FootPlanting>(root).unwrap().clone();
    let hip_name = match &rig.legs[0].hip {
        bevy_ik_rig::foot_planting::BoneRef::Name(name) => name.clone(),
        other => panic!("the mannequin's legs are named, not {other:?}"),
    };
    let hip = find_named(&mut app, root, &hip_name).unwrap();
    assert_eq!(spec.naming.name(Bone::UpperLegL), hip_name);
    assert_eq!(
        rig_problem(&app, root),
        Some(IkProblem::PelvisNotAboveHip { leg: 0, hip })
    );
    one_warning_naming(
        &warnings,
        &[
            "not an ancestor of leg 0's hip",
            "\"thigh.L\"",
            "`pelvis` should name",
        ],
    );
}

/// [`a_pelvis_that_is_not_above_the_hips_says_so`] on a ground that
/// answers NaN every other frame: the rig keeps saying what is wrong with
/// its set-up, once. (Before, the NaN frames' `NonFiniteGround` took the
/// set-up's warning's place: the problem changed kind each frame.)
#[test]
fn a_set_up_warning_is_not_replaced_by_a_ground_that_answers_nan() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let _serial = capture_warnings();
    let nan = Arc::new(AtomicBool::new(false));
    let flag = nan.clone();
    let ground = HeightField::new(move |_| {
        if flag.load(Ordering::Relaxed) {
            f32::NAN
        } else {
            0.0
        }
    });
    let (mut app, root) = planted(ground, |spec| FootPlanting {
        pelvis: spec.naming.name(Bone::Spine).into(),
        ..spec.foot_planting()
    });
    let events = problem_events(&mut app);
    for frame in 0..10 {
        nan.store(frame % 2 == 1, Ordering::Relaxed);
        app.update();
        assert!(
            matches!(
                rig_problem(&app, root),
                Some(IkProblem::PelvisNotAboveHip { .. })
            ),
            "frame {frame}: {:?}",
            rig_problem(&app, root)
        );
    }
    assert_eq!(
        events.lock().unwrap().len(),
        1,
        "{:?}",
        events.lock().unwrap()
    );
}

#[test]
fn a_misspelt_bone_name_gives_the_nearest_names() {
    let _serial = capture_warnings();
    let (mut app, root) = planted(HeightField::flat(0.0), |spec| {
        let mut rig = spec.foot_planting();
        rig.legs[0] = FootPlantingLeg {
            hip: "thigh.l".into(),
            ..rig.legs[0].clone()
        };
        rig
    });
    let warnings = run("thigh.l for thigh.L", &mut app, 3);
    assert_eq!(
        rig_problem(&app, root),
        Some(IkProblem::BoneNotFound {
            name: "thigh.l".into(),
            nearest: vec!["thigh.L".into(), "thigh.R".into()],
        })
    );
    one_warning_naming(
        &warnings,
        &[
            "no bone named \"thigh.l\"",
            "the nearest names are \"thigh.L\", \"thigh.R\"",
        ],
    );
}

/// The Quaternius leg: `Foot.L` is Blender's IK control bone, a child of
/// the root, not of `LowerLeg.L` (whose child is the leaf `LowerLeg.L_end`).
#[test]
fn a_leg_whose_foot_does_not_hang_from_its_shin_names_both() {
    let _serial = capture_warnings();
    let mut app = headless_app_with(|app| {
        app.insert_resource(HeightField::flat(0.0))
            .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let world = app.world_mut();
    let root = world.spawn((Transform::default(), Name::new("Root"))).id();
    let bones = named_bones(
        world,
        Some(root),
        &[
            ("Hips", Vec3::Y * 0.9),
            ("UpperLeg.L", Vec3::new(0.1, -0.05, 0.0)),
            ("LowerLeg.L", Vec3::Y * -0.4),
            ("LowerLeg.L_end", Vec3::Y * -0.4),
        ],
    );
    let foot = world
        .spawn((
            Transform::from_xyz(0.1, 0.05, 0.0),
            Name::new("Foot.L"),
            ChildOf(root),
        ))
        .id();
    world.entity_mut(root).insert(FootPlanting {
        pelvis: "Hips".into(),
        legs: vec![FootPlantingLeg {
            hip: "UpperLeg.L".into(),
            knee: "LowerLeg.L".into(),
            ankle: "Foot.L".into(),
            ..default()
        }],
        ..default()
    });
    let warnings = run("Foot.L beside the leg", &mut app, 3);
    assert_eq!(
        rig_problem(&app, root),
        Some(IkProblem::LegNotAChain {
            leg: 0,
            bone: foot,
            parent: Some(root),
            expected: bones[2],
        })
    );
    one_warning_naming(
        &warnings,
        &[
            "in leg 0, the parent of",
            "\"Foot.L\"",
            "\"Root\"",
            "\"LowerLeg.L\"",
        ],
    );
}

/// A `TwoBoneIk` on the hips of a glTF-like scene (scene root, armature
/// node, then the skeleton): its root and middle joints are the scene's
/// nodes, not bones, and it would turn the whole character.
#[test]
fn a_chain_that_climbs_out_of_the_skeleton_is_refused() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let world = app.world_mut();
    let scene = world.spawn((Transform::default(), Name::new("scene"))).id();
    let armature = world
        .spawn((Transform::default(), Name::new("Armature"), ChildOf(scene)))
        .id();
    let skeleton = spawn_bones(
        world,
        Some(armature),
        &[Vec3::Y * 0.9, Vec3::new(0.1, -0.05, 0.0), Vec3::Y * -0.4],
    );
    world.spawn((
        Transform::default(),
        ChildOf(armature),
        SkinnedMesh {
            inverse_bindposes: Handle::default(),
            joints: skeleton.clone(),
        },
    ));
    world.entity_mut(skeleton[0]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.5, 0.5, 0.0)),
        ..default()
    });
    let warnings = run("TwoBoneIk on the hips", &mut app, 3);
    assert_eq!(
        chain_problem(&app, skeleton[0]),
        Some(IkProblem::NotABone(scene))
    );
    for node in [scene, armature, skeleton[0]] {
        let transform = app.world().get::<Transform>(node).unwrap();
        assert_eq!(transform.rotation, Quat::IDENTITY, "a node was turned");
    }
    one_warning_naming(
        &warnings,
        &[
            "is not one of the skin's joints",
            "\"scene\"",
            "put the chain on a deeper bone",
        ],
    );
}

/// An arm (upper arm 0.3, forearm 0.25, wrist 0.05, named) along +X and a
/// target 0.5 from the shoulder (the arm reaches 0.6), 0.4 from the
/// forearm (two bones up from the hand reach 0.3).
fn arm_with_a_wrist(app: &mut App) -> (Vec<Entity>, Vec3) {
    let arm = named_bones(
        app.world_mut(),
        None,
        &[
            ("upperarm", Vec3::ZERO),
            ("lowerarm", Vec3::X * 0.3),
            ("wrist", Vec3::X * 0.25),
            ("hand", Vec3::X * 0.05),
        ],
    );
    (arm, Vec3::new(0.3, 0.4, 0.0))
}

/// An arm with a wrist between forearm and hand: a `TwoBoneIk` on the hand
/// starts at the forearm, so the upper arm never turns and a target the
/// whole arm reaches is out of the chain's reach. It says by how much.
#[test]
fn a_chain_that_starts_late_says_how_far_short_it_ends() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (arm, target) = arm_with_a_wrist(&mut app);
    app.world_mut().entity_mut(arm[3]).insert(TwoBoneIk {
        target: IkTarget::Position(target),
        ..default()
    });
    let warnings = run("TwoBoneIk on the hand, a wrist between", &mut app, 3);
    let state = app.world().get::<IkChainState>(arm[3]).unwrap();
    let (root, distance, reach) = out_of_reach(state.problem());
    assert_eq!(root, arm[1]);
    assert!((distance - 0.4).abs() < 1e-5, "{distance}");
    assert!((reach - 0.3).abs() < 1e-5, "{reach}");
    assert!((state.error() - 0.1).abs() < 1e-4, "{}", state.error());
    one_warning_naming(
        &warnings,
        &[
            "0.1000 beyond",
            "\"lowerarm\"",
            "put it on the bone before the hand",
        ],
    );

    // On the wrist, the same target is in reach: no problem, no warning.
    let wrist_target = target - Vec3::X * 0.05;
    app.world_mut().entity_mut(arm[3]).remove::<TwoBoneIk>();
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Position(wrist_target),
        ..default()
    });
    let warnings = run("TwoBoneIk on the wrist", &mut app, 3);
    assert_eq!(chain_problem(&app, arm[2]), None);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A `CcdIk` whose chain is too short for its target says by how much, as
/// a `TwoBoneIk` does (it said nothing, its hand 0.1 short); one long
/// enough reaches it and says nothing.
#[test]
fn a_ccd_chain_too_short_says_how_far_short_it_ends() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (arm, target) = arm_with_a_wrist(&mut app);
    app.world_mut().entity_mut(arm[3]).insert(CcdIk {
        target: IkTarget::Position(target),
        chain_length: 2,
        ..default()
    });
    let warnings = run("CcdIk of two bones on the hand", &mut app, 3);
    let state = app.world().get::<IkChainState>(arm[3]).unwrap();
    let (root, distance, reach) = out_of_reach(state.problem());
    assert_eq!(root, arm[1]);
    assert!((distance - 0.4).abs() < 1e-5, "{distance}");
    assert!((reach - 0.3).abs() < 1e-5, "{reach}");
    assert!((state.error() - 0.1).abs() < 1e-3, "{}", state.error());
    one_warning_naming(
        &warnings,
        &["0.1000 beyond", "\"lowerarm\"", "a longer chain_length"],
    );

    app.world_mut()
        .get_mut::<CcdIk>(arm[3])
        .unwrap()
        .chain_length = 3;
    let warnings = run("CcdIk of three bones on the hand", &mut app, 3);
    assert_eq!(chain_problem(&app, arm[3]), None);
    assert!(app.world().get::<IkChainState>(arm[3]).unwrap().error() < 1e-3);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A `TwoBoneIk` and an `AimIk` on one bone share its `IkChainState`: it
/// said no problem and `error()` 4e-8 (the reach's) while the aim missed
/// by 0.86 rad, the reach having turned the bone after it. Now it says
/// the bone carries both, once; the fix it names (the reach takes a
/// turned target's rotation) reaches and turns the bone, with no problem.
#[test]
fn two_chains_on_one_bone_say_so() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let events = problem_events(&mut app);
    let (arm, target) = arm_with_a_wrist(&mut app);
    let wrist = arm[2];
    let reach = target - Vec3::X * 0.05;
    app.world_mut().entity_mut(wrist).insert((
        TwoBoneIk {
            target: IkTarget::Position(reach),
            ..default()
        },
        AimIk {
            target: IkTarget::Position(Vec3::new(2.0, 0.5, 0.0)),
            ..default()
        },
    ));
    let warnings = run("TwoBoneIk and AimIk on the wrist", &mut app, 4);
    assert_eq!(
        chain_problem(&app, wrist),
        Some(IkProblem::SeveralChainsOnOneBone(wrist))
    );
    one_warning_naming(
        &warnings,
        &[
            "\"wrist\"",
            "more than one of TwoBoneIk, CcdIk and AimIk",
            "match_target_rotation",
        ],
    );
    let changes: Vec<_> = events
        .lock()
        .unwrap()
        .iter()
        .filter(|changed| changed.entity == wrist)
        .map(|changed| changed.problem.clone())
        .collect();
    assert_eq!(
        changes,
        vec![Some(IkProblem::SeveralChainsOnOneBone(wrist))],
        "one event as it appears"
    );

    // One chain on the bone, its target turned as the bone should be.
    let turned = Quat::from_rotation_z(0.7);
    let grip = app
        .world_mut()
        .spawn(Transform::from_translation(reach).with_rotation(turned))
        .id();
    let mut wrist_entity = app.world_mut().entity_mut(wrist);
    wrist_entity.remove::<AimIk>();
    wrist_entity.insert(TwoBoneIk {
        target: IkTarget::Entity(grip),
        match_target_rotation: true,
        ..default()
    });
    let warnings = run("TwoBoneIk on the wrist, turned", &mut app, 3);
    assert_eq!(chain_problem(&app, wrist), None);
    assert!(warnings.is_empty(), "{warnings:?}");
    let state = app.world().get::<IkChainState>(wrist).unwrap();
    assert!(state.error() < 1e-4, "{}", state.error());
    let landed = app.world().get::<GlobalTransform>(wrist).unwrap();
    assert!(landed.translation().distance(reach) < 1e-4);
    assert!(landed.rotation().angle_between(turned) < 1e-4);
}

/// The problems triggered on `entity` so far, in order.
fn changes_on(events: &Mutex<Vec<IkProblemChanged>>, entity: Entity) -> Vec<Option<IkProblem>> {
    let events = events.lock().unwrap();
    let on_entity = events.iter().filter(|changed| changed.entity == entity);
    on_entity.map(|changed| changed.problem.clone()).collect()
}

/// An `IkJointLimit` on a two-bone chain's elbow, which the analytic solve
/// does not read: said once, naming the joint and the chain that would keep
/// to it; the elbow bends past it, the hand still reaches. A limit on the
/// end joint (which the chain carries, not turns) is not its business, nor
/// is a `Free` one.
#[test]
fn a_joint_limit_on_a_two_bone_elbow_says_it_is_ignored() {
    use bevy_ik_rig::solvers::JointLimit;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let events = problem_events(&mut app);
    let (arm, target) = arm_with_a_wrist(&mut app);
    let (elbow, wrist) = (arm[1], arm[2]);
    let limit = IkJointLimit::new(JointLimit::hinge(Vec3::Z, 0.0, 0.2));
    app.world_mut().entity_mut(elbow).insert(limit);
    app.world_mut().entity_mut(wrist).insert(TwoBoneIk {
        target: IkTarget::Position(target),
        ..default()
    });
    let warnings = run("a limit on the elbow", &mut app, 4);
    assert_eq!(
        chain_problem(&app, wrist),
        Some(IkProblem::JointLimitIgnored(elbow))
    );
    one_warning_naming(&warnings, &["\"lowerarm\"", "IkJointLimit", "CcdIk"]);
    let state = app.world().get::<IkChainState>(wrist).unwrap();
    assert!(state.error() < 1e-4, "solved as usual: {}", state.error());
    let bent = app.world().get::<Transform>(elbow).unwrap().rotation;
    assert!(bent.angle_between(Quat::IDENTITY) > 0.5, "{bent:?}");

    // A `Free` limit (what the tuning panel leaves of a cleared one) is
    // none to ignore.
    let free = IkJointLimit::new(JointLimit::Free);
    app.world_mut().entity_mut(elbow).insert(free);
    app.world_mut().entity_mut(wrist).insert(limit);
    let warnings = run("a free elbow, a limit on the wrist", &mut app, 3);
    assert_eq!(chain_problem(&app, wrist), None);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(
        changes_on(&events, wrist),
        vec![Some(IkProblem::JointLimitIgnored(elbow)), None],
        "one event as it appears, one as it goes"
    );
}

/// An `IkJointLimit` on an aimed joint: the aim turns it within its own
/// clamp, not the limit, and says so until the limit is taken off.
#[test]
fn a_joint_limit_on_an_aimed_joint_says_it_is_ignored() {
    use bevy_ik_rig::solvers::JointLimit;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (arm, _) = arm_with_a_wrist(&mut app);
    let hand = arm[3];
    let limit = IkJointLimit::new(JointLimit::hinge(Vec3::Z, 0.0, 0.1));
    app.world_mut().entity_mut(hand).insert((
        limit,
        AimIk {
            target: IkTarget::Position(Vec3::new(0.6, 1.0, 0.5)),
            ..default()
        },
    ));
    let warnings = run("a limit on the aimed hand", &mut app, 3);
    assert_eq!(
        chain_problem(&app, hand),
        Some(IkProblem::JointLimitIgnored(hand))
    );
    one_warning_naming(&warnings, &["\"hand\"", "IkJointLimit", "AimIk"]);
    let state = app.world().get::<IkChainState>(hand).unwrap();
    assert!(state.error() < 1e-4, "aimed as usual: {}", state.error());

    app.world_mut().entity_mut(hand).remove::<IkJointLimit>();
    let warnings = run("no limit", &mut app, 2);
    assert_eq!(chain_problem(&app, hand), None);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A problem is triggered on the rig when it appears and when it goes, not
/// every frame it lasts.
#[test]
fn problems_are_triggered_when_they_change_only() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let events = problem_events(&mut app);
    let arm = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, Vec3::Y * 0.3, Vec3::Y * 0.3],
    );
    let target = app
        .world_mut()
        .spawn(Transform::from_xyz(0.2, 0.3, 0.0))
        .id();
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Entity(target),
        ..default()
    });
    run("target alive", &mut app, 5);
    assert!(events.lock().unwrap().is_empty());
    app.world_mut().despawn(target);
    run("target despawned", &mut app, 10);
    app.world_mut().get_mut::<TwoBoneIk>(arm[2]).unwrap().target =
        IkTarget::Position(Vec3::new(0.2, 0.3, 0.0));
    run("target a position", &mut app, 5);
    let change = |problem| IkProblemChanged {
        entity: arm[2],
        component: "TwoBoneIk",
        problem,
    };
    assert_eq!(
        *events.lock().unwrap(),
        [change(Some(IkProblem::TargetMissing(target))), change(None)]
    );
}

/// `add_animation_targets` given the scene root (unnamed) instead of the
/// armature: nothing added, and the warning names the node to pass.
#[test]
fn animation_targets_on_the_scene_root_name_the_armature() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let world = app.world_mut();
    let scene = world.spawn(Transform::default()).id();
    let armature = world
        .spawn((Transform::default(), Name::new("Armature"), ChildOf(scene)))
        .id();
    world.spawn((Transform::default(), Name::new("Hips"), ChildOf(armature)));
    let added = bevy_ik_rig::retarget::add_animation_targets(world, scene);
    assert_eq!(added, 0);
    let warnings = run("animation targets on the scene root", &mut app, 1);
    one_warning_naming(&warnings, &["has no Name", "\"Armature\""]);
    let added = bevy_ik_rig::retarget::add_animation_targets(app.world_mut(), armature);
    assert_eq!(added, 2);
}

/// A `hinge_axis` the chain cannot bend about to make the length its
/// target needs (one along the bones, as `Vec3::Y` is on a Blender limb
/// whose bones point along +Y; one tilted off the bones' plane) says so
/// and how far the hinge lets the end get (before, the chain only aimed,
/// its error honest, with no problem and no warning: the setting seemed
/// to do nothing).
#[test]
fn a_hinge_axis_that_cannot_make_the_length_says_so() {
    let _serial = capture_warnings();
    // Two 1 m bones hanging straight down; the target 1 m from the root.
    let target = Vec3::new(0.8, -0.6, 0.0);
    let tilted = Vec3::new(1.0, 1.0, 0.0).normalize();
    for (what, hinge, range) in [
        ("a hinge along the bones", Vec3::Y, (2.0, 2.0)),
        ("a hinge tilted 45 degrees", tilted, (2f32.sqrt(), 2.0)),
    ] {
        let mut app = headless_app();
        let down = Vec3::new(0.0, -1.0, 0.0);
        let arm = spawn_bones(app.world_mut(), None, &[Vec3::ZERO, down, down]);
        app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
            target: IkTarget::Position(target),
            hinge_axis: Some(hinge),
            ..default()
        });
        let warnings = run(what, &mut app, 3);
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        let Some(IkProblem::HingeCannotReach {
            distance,
            nearest,
            farthest,
        }) = state.problem()
        else {
            panic!("{what}: {:?}", state.problem());
        };
        assert!((distance - 1.0).abs() < 1e-5, "{what}: {distance}");
        assert!(
            (nearest - range.0).abs() < 1e-4 && (farthest - range.1).abs() < 1e-4,
            "{what}: {nearest} to {farthest}"
        );
        let off = global_translation(&app, arm[2]).distance(target);
        assert!(
            (state.error() - off).abs() < 1e-4,
            "{what}: {}",
            state.error()
        );
        assert!((off - (nearest - 1.0)).abs() < 1e-3, "{what}: {off}");
        assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");
        assert!(
            warnings[0].contains("hinge_axis"),
            "{what}: {}",
            warnings[0]
        );
    }
}

/// `ChainsByName` given two chains of one kind for one bone (a copy and
/// paste that kept the name): the later one is the one put on it, and the
/// set-up says so. Before, the first was dropped without a word.
#[test]
fn chains_by_name_says_when_a_bone_is_given_two_chains_of_a_kind() {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec};
    use bevy_ik_rig::set_up::ChainsByName;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let mannequin = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    let [first, second] = [0.3, -0.3].map(|x| TwoBoneIk {
        target: IkTarget::Position(Vec3::new(x, 1.0, 0.3)),
        ..default()
    });
    app.world_mut().entity_mut(mannequin.root).insert(
        ChainsByName::default()
            .with("hand.L", first)
            .with("hand.L", second.clone()),
    );
    let warnings = run("two chains for a hand", &mut app, 2);
    let put = app.world().get::<TwoBoneIk>(mannequin.get(Bone::HandL));
    assert_eq!(put, Some(&second));
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("hand.L") && w.contains("two")),
        "{warnings:?}"
    );
}
