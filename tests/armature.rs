//! The project's mannequin with an armature node between its root and its
//! hips, as Blender exports carry one (issue 16, item 2): scaled x100 (the
//! bones 0.01 long), x0.01, or x100 and turned Z-up. The character is the
//! same in the world either way, so foot planting and retargeting must
//! give the same world poses as on the plain mannequin: they work in the
//! character's model space, armature included.

mod common;

use bevy::animation::AnimationPlayer;
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlantingLeg, FootPlantingPlugin, HeightField, HeightFieldGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinBones, MannequinSpec, spawn_mannequin};
use bevy_ik_rig::prelude::IkProblem;
use bevy_ik_rig::retarget::{Retarget, RetargetState};
use common::*;
use std::f32::consts::FRAC_PI_2;

/// The armatures tried, with a name for the messages.
fn armatures() -> [(&'static str, Transform); 3] {
    [
        ("x100", Transform::from_scale(Vec3::splat(100.0))),
        ("x0.01", Transform::from_scale(Vec3::splat(0.01))),
        (
            "x100, Z-up",
            Transform::from_scale(Vec3::splat(100.0))
                .with_rotation(Quat::from_rotation_x(-FRAC_PI_2)),
        ),
    ]
}

/// Every bone's world position.
fn joints(app: &App, bones: &[Entity]) -> Vec<Vec3> {
    bones
        .iter()
        .map(|&bone| global_translation(app, bone))
        .collect()
}

fn worst_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

/// An app with the walking mannequin `spec` planting its feet on a step
/// (6 cm up for `x > 0`, 5 cm down for the other foot).
fn planting_on_a_step(spec: &MannequinSpec) -> (App, MannequinBones) {
    let ground = HeightField::new(|p: Vec2| if p.x > 0.0 { 0.06 } else { -0.05 });
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(ground);
    });
    let mannequin = walking_mannequin(&mut app, spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(spec.foot_planting());
    (app, mannequin)
}

/// The walking mannequin with foot planting on a step (6 cm up for
/// `x > 0`, 5 cm down for the other foot: the pelvis lowers), its joints
/// and pelvis offset per frame.
fn planted_walk(spec: &MannequinSpec, frames: usize) -> (Vec<Vec<Vec3>>, Vec<f32>) {
    let (mut app, mannequin) = planting_on_a_step(spec);
    let mut poses = Vec::new();
    let mut pelvis = Vec::new();
    for _ in 0..frames {
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), None);
        pelvis.push(state.pelvis_offset());
        poses.push(joints(&app, &mannequin.bones));
    }
    (poses, pelvis)
}

#[test]
fn the_armature_changes_nothing_in_the_world() {
    let plain = MannequinSpec::standard();
    for (name, armature) in armatures() {
        let spec = MannequinSpec {
            armature,
            ..MannequinSpec::standard()
        };
        let mut app = headless_app();
        let a = walking_mannequin(&mut app, &plain, Vec3::ZERO);
        let b = walking_mannequin(&mut app, &spec, Vec3::ZERO);
        let mut worst = 0.0f32;
        for _ in 0..40 {
            app.update();
            worst = worst.max(worst_distance(
                &joints(&app, &a.bones),
                &joints(&app, &b.bones),
            ));
        }
        println!("armature {name}: walk joints {worst:e} from the plain mannequin's");
        assert!(worst < 1e-4, "armature {name}: {worst}");
    }
}

/// A mannequin under a mirroring parent plants as the mirror image of the
/// plain mannequin on the mirrored ground: on a side slope each foot's
/// axes, sole tilt included, are the plain foot's mirrored (before, the
/// tilt was put on the foot's rotation, which the mirror turns the other
/// way: the sole leaned 2 x 11.3 degrees off, down the slope).
#[test]
fn a_mirrored_character_tilts_its_soles_as_the_mirror_image() {
    let mirror = Vec3::new(-1.0, 1.0, 1.0);
    // Each frame, each foot's world axes.
    let run = |scale: Vec3, ground: fn(Vec2) -> f32| {
        let spec = MannequinSpec::standard();
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::new(ground));
        });
        let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
        let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
        app.world_mut()
            .entity_mut(mannequin.root)
            .insert((spec.foot_planting(), ChildOf(parent)));
        let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
        (0..60)
            .map(|_| {
                let state = next_rig_frame(&mut app, mannequin.root);
                assert!(
                    matches!(state.problem(), None | Some(IkProblem::ScaledJoint(_))),
                    "{:?}",
                    state.problem()
                );
                feet.map(|foot| {
                    let matrix = app
                        .world()
                        .get::<GlobalTransform>(foot)
                        .unwrap()
                        .affine()
                        .matrix3;
                    Mat3::from(matrix)
                })
            })
            .collect::<Vec<_>>()
    };
    let plain = run(Vec3::ONE, |p| -0.2 * p.x);
    let mirrored = run(mirror, |p| 0.2 * p.x);
    let mirror = Mat3::from_diagonal(mirror);
    let mut worst = 0.0f32;
    for (plain, mirrored) in plain.iter().zip(&mirrored) {
        for (plain, got) in plain.iter().zip(mirrored) {
            let wanted = mirror * *plain;
            for (a, b) in [
                (wanted.x_axis, got.x_axis),
                (wanted.y_axis, got.y_axis),
                (wanted.z_axis, got.z_axis),
            ] {
                worst = worst.max(a.angle_between(b).to_degrees());
            }
        }
    }
    println!("side slope: the mirrored feet's axes {worst:.4} deg from the plain ones' mirrored");
    assert!(worst < 0.05, "{worst} deg");
}

#[test]
fn foot_planting_under_an_armature_plants_as_without() {
    let frames = 90;
    let (plain, plain_pelvis) = planted_walk(&MannequinSpec::standard(), frames);
    for (name, armature) in armatures() {
        let spec = MannequinSpec {
            armature,
            ..MannequinSpec::standard()
        };
        let (poses, pelvis) = planted_walk(&spec, frames);
        let worst = plain
            .iter()
            .zip(&poses)
            .map(|(a, b)| worst_distance(a, b))
            .fold(0.0f32, f32::max);
        let pelvis_worst = plain_pelvis
            .iter()
            .zip(&pelvis)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        println!(
            "armature {name}: planted joints {worst:e} m from the plain mannequin's, pelvis offset {pelvis_worst:e} m"
        );
        assert!(worst < 1e-3, "armature {name}: joints {worst} m apart");
        assert!(
            pelvis_worst < 1e-4,
            "armature {name}: pelvis {pelvis_worst} m apart"
        );
    }
}

#[test]
fn retargeting_onto_a_mannequin_under_an_armature_scales_as_without() {
    let standard = MannequinSpec::standard();
    let run = |target_spec: &MannequinSpec| {
        let mut app = headless_app();
        let source = spawn_mannequin(
            app.world_mut(),
            &standard,
            Transform::default(),
            &[standard.sample_walk(48)],
        );
        let target = spawn_mannequin(
            app.world_mut(),
            target_spec,
            Transform::from_xyz(1.0, 0.0, 0.0),
            &[],
        );
        let mut retarget = Retarget::from(source.root);
        retarget.settings.foot_contact = true;
        app.world_mut().entity_mut(target.root).insert(retarget);
        app.world_mut()
            .get_mut::<AnimationPlayer>(source.root)
            .unwrap()
            .play(source.clips[0])
            .repeat();
        let mut poses = Vec::new();
        for _ in 0..60 {
            app.update();
            assert_all_transforms_finite(&mut app);
            let state = app.world().get::<RetargetState>(target.root).unwrap();
            assert_eq!(state.problem(), None, "{:?}", state.map_error());
            poses.push(joints(&app, &target.bones));
        }
        let scale = retarget_scale(&app, target.root);
        (scale, poses)
    };
    let (plain_scale, plain) = run(&MannequinSpec::stocky());
    for (name, armature) in armatures() {
        let spec = MannequinSpec {
            armature,
            ..MannequinSpec::stocky()
        };
        let (scale, poses) = run(&spec);
        let worst = plain
            .iter()
            .zip(&poses)
            .map(|(a, b)| worst_distance(a, b))
            .fold(0.0f32, f32::max);
        println!(
            "armature {name}: scale() {scale:.4} (plain {plain_scale:.4}); joints {worst:e} m from the plain target's"
        );
        assert!(
            (scale / plain_scale - 1.0).abs() < 0.02,
            "armature {name}: scale {scale}"
        );
        assert!(worst < 1e-3, "armature {name}: joints {worst} m apart");
    }
}

/// An armature scaled non-uniformly or mirrored, under the target or the
/// source: the transfer's model space holds a rotation and one scale per
/// bone, so its limb directions are off (a (1, 1, 0.5) target armature
/// swung a 30 degree stride 16 degrees), and the retarget says so by
/// naming the scaled bone (before, it said nothing).
#[test]
fn a_retarget_across_a_non_uniform_armature_says_so() {
    let standard = MannequinSpec::standard();
    for (name, scale, on_target) in [
        ("target (1, 1, 0.5)", Vec3::new(1.0, 1.0, 0.5), true),
        (
            "target mirrored (-1, 1, 1)",
            Vec3::new(-1.0, 1.0, 1.0),
            true,
        ),
        ("source (1, 2, 1)", Vec3::new(1.0, 2.0, 1.0), false),
        ("source x100 (uniform)", Vec3::splat(100.0), false),
    ] {
        let _serial = common::warnings::capture_warnings();
        let armature = Transform::from_scale(scale);
        let (source_spec, target_spec) = if on_target {
            (
                standard.clone(),
                MannequinSpec {
                    armature,
                    ..MannequinSpec::stocky()
                },
            )
        } else {
            (
                MannequinSpec {
                    armature,
                    ..standard.clone()
                },
                MannequinSpec::stocky(),
            )
        };
        let mut app = headless_app();
        let source = spawn_mannequin(
            app.world_mut(),
            &source_spec,
            Transform::default(),
            &[source_spec.sample_walk(48)],
        );
        let target = spawn_mannequin(
            app.world_mut(),
            &target_spec,
            Transform::from_xyz(1.0, 0.0, 0.0),
            &[],
        );
        app.world_mut()
            .entity_mut(target.root)
            .insert(Retarget::from(source.root));
        app.world_mut()
            .get_mut::<AnimationPlayer>(source.root)
            .unwrap()
            .play(source.clips[0])
            .repeat();
        let warnings: Vec<String> = common::warnings::run(name, &mut app, 10)
            .into_iter()
            .filter(|warning| warning.contains("Retarget on"))
            .collect();
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        println!("{name}: {:?}", state.problem());
        if scale.x == scale.y && scale.y == scale.z {
            assert_eq!(state.problem(), None, "{name}");
            assert!(warnings.is_empty(), "{name}: {warnings:?}");
        } else {
            assert!(
                matches!(state.problem(), Some(IkProblem::ScaledBone(_))),
                "{name}: {:?}",
                state.problem()
            );
            assert_eq!(warnings.len(), 1, "{name}: {warnings:?}");
            // It still plays.
            let thigh = target.get(Bone::UpperLegL);
            assert_ne!(
                app.world().get::<Transform>(thigh).unwrap().rotation,
                Quat::IDENTITY,
                "{name}"
            );
        }
    }
}

/// The generator writes the armature into the `.glb`; loaded, the file
/// walks like the spawned mannequin, and a retarget onto it (bind pose
/// from its skin) scales as onto the plain one.
#[test]
fn a_written_glb_with_an_armature_loads_walks_and_retargets() {
    use bevy::animation::graph::{AnimationGraph, AnimationGraphHandle};
    use bevy::gltf::Gltf;
    use bevy_ik_rig::mannequin::{Bone, write_glb};
    let dir = std::env::temp_dir().join(format!("bevy_ik_rig_armature_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (_, armature) = armatures()[2];
    let spec = MannequinSpec {
        armature,
        ..MannequinSpec::stocky()
    };
    std::fs::write(
        dir.join("zup.glb"),
        write_glb(&spec, &[spec.sample_walk(48)]),
    )
    .unwrap();
    let mut app = gltf_app(&dir, |_| {});
    let (holder, gltf) = spawn_gltf_scene(&mut app, "zup.glb");
    let loaded_root = find_named(&mut app, holder, &spec.name).expect("the root node");
    let loaded: Vec<Entity> = Bone::ALL
        .iter()
        .map(|bone| find_named(&mut app, holder, spec.naming.name(*bone)).unwrap())
        .collect();
    let walk = app
        .world()
        .resource::<Assets<Gltf>>()
        .get(&gltf)
        .unwrap()
        .named_animations["walk"]
        .clone();
    let (graph, node) = AnimationGraph::from_clip(walk);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    let mut root = app.world_mut().entity_mut(loaded_root);
    root.insert(AnimationGraphHandle(graph));
    root.get_mut::<AnimationPlayer>()
        .unwrap()
        .play(node)
        .repeat();
    let twin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let mut worst = 0.0f32;
    for _ in 0..40 {
        app.update();
        worst = worst.max(worst_distance(
            &joints(&app, &loaded),
            &joints(&app, &twin.bones),
        ));
    }
    println!("x100 Z-up armature, loaded vs spawned walk: worst joint {worst:e} m");
    assert!(worst < 1e-4, "the loaded walk differs by {worst} m");

    // Retarget the standard mannequin's walk onto the loaded file.
    let standard = MannequinSpec::standard();
    let source = walking_mannequin(&mut app, &standard, Vec3::new(-1.0, 0.0, 0.0));
    app.world_mut()
        .entity_mut(holder)
        .insert(Retarget::from(source.root));
    for _ in 0..30 {
        app.update();
        assert_all_transforms_finite(&mut app);
    }
    let state = app.world().get::<RetargetState>(holder).unwrap();
    assert_eq!(state.problem(), None, "{:?}", state.map_error());
    let scale = state.scale().unwrap();
    let expected = (spec.thigh + spec.shin) / (standard.thigh + standard.shin);
    println!(
        "retarget onto the loaded x100 Z-up file: scale() {scale:.4}, leg ratio {expected:.4}"
    );
    assert!(
        (scale / expected - 1.0).abs() < 0.02,
        "scale() {scale} against {expected}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs the rig at `root` 90 frames (`each_frame` sees its state after
/// each) and checks every leg's reported error is its ankle's propagated
/// distance to its target (within 1e-4 m), and every planted ankle after
/// the first 10 frames within 1 mm of its target.
fn lands_where_it_reports(
    app: &mut App,
    root: Entity,
    each_frame: impl FnMut(&bevy_ik_rig::foot_planting::FootPlantingState),
) {
    let (planted, worst_planted) = reports_where_it_lands(app, root, each_frame);
    assert!(
        worst_planted < 1e-3,
        "a planted ankle {worst_planted} m off"
    );
    assert!(planted > 40, "{planted} planted leg-frames");
}

/// Runs the rig at `root` 90 frames (`each_frame` sees its state after
/// each) and checks every leg's reported error is its ankle's propagated
/// distance to its target (within 1e-4 m). Returns how many leg-frames
/// after the first 10 were planted, and the farthest of those ankles from
/// its target.
fn reports_where_it_lands(
    app: &mut App,
    root: Entity,
    mut each_frame: impl FnMut(&bevy_ik_rig::foot_planting::FootPlantingState),
) -> (usize, f32) {
    let (mut planted, mut worst_planted, mut worst_report) = (0, 0.0f32, 0.0f32);
    for frame in 0..90 {
        let state = next_rig_frame(app, root);
        each_frame(state);
        let ankles: Vec<Entity> = state.bones().skip(3).step_by(3).collect();
        let legs = state.legs().to_vec();
        for (leg, &ankle) in legs.iter().zip(&ankles) {
            let landed = global_translation(app, ankle).distance(leg.ankle_target);
            worst_report = worst_report.max((landed - leg.error).abs());
            if frame >= 10 && leg.hit.is_some() && leg.stance > 0.5 {
                planted += 1;
                worst_planted = worst_planted.max(landed);
            }
        }
    }
    println!(
        "{planted} planted leg-frames, worst {worst_planted:e} m from target; reports off by {worst_report:e} m"
    );
    assert!(worst_report < 1e-4, "a report {worst_report} m off");
    (planted, worst_planted)
}

/// A rig at `weight` below 1 puts each ankle between the animation's and
/// its target: each leg's report is where the ankle landed, not where the
/// full solve would have put it (it said 0 while the ankle was centimetres
/// off), on plain legs, under a stretched armature (measured with the full
/// transforms) and on legs of three segments.
fn at_half_weight_reports_where_it_lands(spec: &MannequinSpec, three_segments: bool) {
    let (mut app, mannequin) = planting_on_a_step(spec);
    let name = |bone| spec.naming.name(bone);
    let mut rig = spec.foot_planting();
    if three_segments {
        rig.legs = [true, false]
            .map(|left| {
                let [thigh, shin, foot, toe] = MannequinSpec::leg(left);
                FootPlantingLeg::named_digitigrade(name(thigh), name(shin), name(foot), name(toe))
            })
            .into();
    }
    rig.weight = 0.5;
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let (planted, worst_planted) = reports_where_it_lands(&mut app, mannequin.root, |state| {
        assert_eq!(state.problem(), None);
    });
    assert!(
        planted > 40 && worst_planted > 0.01,
        "{planted} planted leg-frames, the farthest {worst_planted} m off"
    );
}

#[test]
fn foot_planting_at_half_weight_reports_where_the_ankles_land() {
    at_half_weight_reports_where_it_lands(&MannequinSpec::standard(), false);
}

#[test]
fn foot_planting_at_half_weight_under_a_stretched_armature_reports_where_the_ankles_land() {
    let spec = MannequinSpec {
        armature: Transform::from_scale(Vec3::new(1.0, 1.2, 0.9)),
        ..MannequinSpec::standard()
    };
    at_half_weight_reports_where_it_lands(&spec, false);
}

/// Under a stretched armature at half weight on ground 20 cm below the
/// animation's floor, the pelvis goes down half as far as the legs need:
/// the planted legs stretch toward targets out of their reach, as on an
/// unscaled rig, and that is no problem. (It was `ScaledJoint`, the
/// scale blamed for what no pose could do.)
#[test]
fn stretched_legs_out_of_reach_are_not_blamed_on_the_scale() {
    let spec = MannequinSpec {
        armature: Transform::from_scale(Vec3::new(1.0, 1.2, 0.9)),
        ..MannequinSpec::standard()
    };
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(-0.2));
    });
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let mut rig = spec.foot_planting();
    rig.weight = 0.5;
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let mut short = 0;
    for _ in 0..90 {
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), None);
        short += state.legs().iter().filter(|leg| leg.error > 0.02).count();
    }
    assert!(short > 40, "{short} leg-frames short of their targets");
}

#[test]
fn three_segment_legs_at_half_weight_report_where_the_ankles_land() {
    at_half_weight_reports_where_it_lands(&MannequinSpec::standard(), true);
}

/// Under an armature stretched along one axis (a non-uniform scale, as
/// some exports carry), each planted ankle lands where its leg's report
/// says: the reported error is the distance from the ankle's propagated
/// world position to its target, and a planted leg's is under a millimetre.
/// (Forward kinematics that took the stretch for a uniform scale would put
/// the legs elsewhere than the report says.)
#[test]
fn foot_planting_under_a_stretched_armature_lands_where_it_reports() {
    let spec = MannequinSpec {
        armature: Transform::from_scale(Vec3::new(1.0, 1.2, 0.9)),
        ..MannequinSpec::standard()
    };
    let (mut app, mannequin) = planting_on_a_step(&spec);
    lands_where_it_reports(&mut app, mannequin.root, |_| {});
}

/// Thighs hung from a node under the hips that is scaled `(1, 1.25, 1)`
/// (not an ancestor of the pelvis, so not in the pelvis' own check): each
/// leg's space is bent, so its result is measured and corrected, and each
/// reported error is where its ankle really is. Before, the legs were
/// solved as if the node's scale were uniform and their reports gave the
/// solver's error, not the ankle's.
#[test]
fn foot_planting_with_thighs_under_a_stretched_node_reports_where_they_land() {
    let spec = MannequinSpec::standard();
    let (mut app, mannequin) = planting_on_a_step(&spec);
    let hips = mannequin.get(Bone::Hips);
    let node = app
        .world_mut()
        .spawn((
            Name::new("Legs"),
            Transform::from_scale(Vec3::new(1.0, 1.25, 1.0)),
            ChildOf(hips),
        ))
        .id();
    for thigh in [Bone::UpperLegL, Bone::UpperLegR] {
        app.world_mut()
            .entity_mut(mannequin.get(thigh))
            .insert(ChildOf(node));
    }
    lands_where_it_reports(&mut app, mannequin.root, |state| {
        assert!(
            state
                .problem()
                .is_none_or(|problem| problem == IkProblem::ScaledJoint(node)),
            "{:?}",
            state.problem()
        );
    });
}

/// A leg of three segments whose hock is scaled `(1, 1.2, 1)`: its
/// bend-ratio solve is not corrected for the stretch, so the rig says
/// `ScaledJoint` naming the hock and keeps the animation, instead of
/// planting the foot where the uniform solve would have it and calling
/// that a fit.
#[test]
fn a_stretched_hock_is_said_not_solved_as_uniform() {
    let spec = MannequinSpec::standard();
    let (mut app, mannequin) = planting_on_a_step(&spec);
    let name = |bone| spec.naming.name(bone);
    let mut rig = spec.foot_planting();
    rig.legs = [true, false]
        .map(|left| {
            let [thigh, shin, foot, toe] = MannequinSpec::leg(left);
            FootPlantingLeg::named_digitigrade(name(thigh), name(shin), name(foot), name(toe))
        })
        .into();
    let hock = mannequin.get(Bone::FootL);
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    app.world_mut().get_mut::<Transform>(hock).unwrap().scale = Vec3::new(1.0, 1.2, 1.0);
    for _ in 0..10 {
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), Some(IkProblem::ScaledJoint(hock)));
    }
}

/// A mannequin under a parent scaled (1, 1.2, 0.9), or with its thighs
/// scaled (mirrored, stretched), walking on a slope across and along its
/// walk: each planted sole's plane is its animated plane (a twin without
/// foot planting, in step) tilted as the ground is, as closely as the
/// unscaled mannequin's. The planes' world normals are the sole's normal
/// through each foot's inverse transposed world matrix. (Before, the tilt
/// was put on the foot's rotation as a world turn, which the scale bends:
/// the 11.3 degree slope came out 2.2 degrees off under the parent's
/// scale; a first mend that took the hip's parent's axes alone left the
/// thighs' 2.5 to 6.3 degrees off.)
#[test]
fn a_stretched_character_lays_its_planted_soles_on_the_slope() {
    let sole_normal = |app: &App, foot: Entity| {
        let matrix = Mat3::from(
            app.world()
                .get::<GlobalTransform>(foot)
                .unwrap()
                .affine()
                .matrix3,
        );
        (matrix.inverse().transpose() * Vec3::Y).normalize()
    };
    // The worst angle, in degrees, between a planted sole's plane and its
    // animated plane tilted to the reported ground normal, over a walk, and
    // how many soles were planted.
    let run = |parent_scale: Vec3, thigh_scale: Vec3, ground: fn(Vec2) -> f32| {
        let spec = MannequinSpec::standard();
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::new(ground));
        });
        let [planted, twin] = [true, false].map(|planted| {
            let parent = app
                .world_mut()
                .spawn(Transform::from_scale(parent_scale))
                .id();
            let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
            app.world_mut()
                .entity_mut(mannequin.root)
                .insert(ChildOf(parent));
            if planted {
                // The ankles stand `parent_scale.y` times as high.
                let mut rig = spec.foot_planting();
                rig.foot_height *= parent_scale.y;
                app.world_mut().entity_mut(mannequin.root).insert(rig);
            }
            for bone in [Bone::UpperLegL, Bone::UpperLegR] {
                app.world_mut()
                    .get_mut::<Transform>(mannequin.get(bone))
                    .unwrap()
                    .scale = thigh_scale;
            }
            mannequin
        });
        let feet =
            |mannequin: &MannequinBones| [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
        let (mut worst, mut soles) = (0.0f32, 0);
        for _ in 0..90 {
            let state = next_rig_frame(&mut app, planted.root).clone();
            assert!(
                matches!(state.problem(), None | Some(IkProblem::ScaledJoint(_))),
                "{:?}",
                state.problem()
            );
            for ((foot, animated), report) in feet(&planted)
                .into_iter()
                .zip(feet(&twin))
                .zip(state.legs())
            {
                if report.stance < 0.999 || report.hit.is_none() {
                    continue;
                }
                let wanted = Quat::from_rotation_arc(Vec3::Y, report.sole_normal)
                    * sole_normal(&app, animated);
                worst = worst.max(sole_normal(&app, foot).angle_between(wanted).to_degrees());
                soles += 1;
            }
        }
        (worst, soles)
    };
    for (name, ground) in [
        ("across", (|p: Vec2| -0.2 * p.x) as fn(Vec2) -> f32),
        ("along", |p: Vec2| 0.2 * p.y),
    ] {
        let (plain, plain_soles) = run(Vec3::ONE, Vec3::ONE, ground);
        println!("slope {name}: planted soles {plain:.3} deg off unscaled ({plain_soles} soles)");
        assert!(plain_soles > 20, "{name}");
        for (parent_scale, thigh_scale) in [
            (Vec3::new(1.0, 1.2, 0.9), Vec3::ONE),
            (Vec3::ONE, Vec3::new(-1.0, 1.0, 1.0)),
            (Vec3::ONE, Vec3::new(1.0, 1.1, 1.0)),
            (Vec3::ONE, Vec3::new(-1.0, 1.1, 1.0)),
        ] {
            let (worst, soles) = run(parent_scale, thigh_scale, ground);
            println!(
                "slope {name}, parent scaled {parent_scale}, thighs {thigh_scale}: {worst:.3} deg off ({soles} soles)"
            );
            assert!(soles > 20, "{name}, {parent_scale}, {thigh_scale}");
            assert!(
                worst < plain + 0.1,
                "{name}, {parent_scale}, {thigh_scale}: {worst} deg"
            );
        }
    }
}
