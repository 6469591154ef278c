//! The plugin in a headless app (issue 2, tests 5 to 7).

mod common;

use bevy::animation::{
    AnimatedBy, AnimationClip, AnimationPlayer, AnimationTargetId, animated_field,
    animation_curves::{AnimatableCurve, AnimatableKeyframeCurve},
    graph::{AnimationGraph, AnimationGraphHandle},
};
use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::*;

/// An arm (shoulder, elbow, hand along +X, 1 m + 0.8 m) whose shoulder and
/// elbow are animated by a looping two-second clip; returns the bones.
fn spawn_animated_arm(app: &mut App) -> Vec<Entity> {
    let world = app.world_mut();
    let player = world
        .spawn((Transform::default(), Name::new("player")))
        .id();
    let bones = spawn_bones(
        world,
        Some(player),
        &[
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.8, 0.0, 0.0),
        ],
    );
    let mut clip = AnimationClip::default();
    let keys = |a: Quat, b: Quat| {
        AnimatableKeyframeCurve::new([(0.0, a), (1.0, b), (2.0, a)]).expect("valid keyframes")
    };
    for (bone, (a, b)) in bones.iter().zip([
        (
            Quat::from_rotation_z(0.3),
            Quat::from_rotation_y(-0.6) * Quat::from_rotation_z(-0.4),
        ),
        (Quat::from_rotation_z(0.2), Quat::from_rotation_z(1.4)),
    ]) {
        let name = world.get::<Name>(*bone).unwrap().clone();
        let id = AnimationTargetId::from_name(&name);
        clip.add_curve_to_target(
            id,
            AnimatableCurve::new(animated_field!(Transform::rotation), keys(a, b)),
        );
        world.entity_mut(*bone).insert((id, AnimatedBy(player)));
    }
    let clip = world.resource_mut::<Assets<AnimationClip>>().add(clip);
    let (graph, node) = AnimationGraph::from_clip(clip);
    let graph = world.resource_mut::<Assets<AnimationGraph>>().add(graph);
    let mut animation_player = AnimationPlayer::default();
    animation_player.play(node).repeat();
    world
        .entity_mut(player)
        .insert((animation_player, AnimationGraphHandle(graph)));
    bones
}

fn rotations(app: &App, bones: &[Entity]) -> Vec<Quat> {
    bones
        .iter()
        .map(|bone| app.world().get::<Transform>(*bone).unwrap().rotation)
        .collect()
}

const ARM_TARGET: Vec3 = Vec3::new(0.9, 0.9, 0.4);

#[test]
fn weight_blends_ik_with_the_sampled_animation() {
    // Four apps in lock step: the animation alone, and IK at weight 1, 0.5, 0.
    let mut apps: Vec<(App, Vec<Entity>)> = (0..4)
        .map(|_| {
            let mut app = headless_app();
            let bones = spawn_animated_arm(&mut app);
            (app, bones)
        })
        .collect();
    for (index, weight) in [(1, 1.0), (2, 0.5), (3, 0.0)] {
        let (app, bones) = &mut apps[index];
        app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(ARM_TARGET),
            pole: Some(IkPole::Direction(Vec3::NEG_Y)),
            weight,
            ..default()
        });
    }
    let mut animation_moved = false;
    let mut first_frame = None;
    for frame in 0..150 {
        for (app, _) in &mut apps {
            app.update();
        }
        let animated = rotations(&apps[0].0, &apps[0].1);
        let full = rotations(&apps[1].0, &apps[1].1);
        let half = rotations(&apps[2].0, &apps[2].1);
        let none = rotations(&apps[3].0, &apps[3].1);
        animation_moved |= first_frame
            .as_ref()
            .is_some_and(|first: &Vec<Quat>| first[1] != animated[1]);
        first_frame.get_or_insert(animated.clone());

        // Weight 1: IK wins, the hand is on the target.
        let hand = global_translation(&apps[1].0, apps[1].1[2]);
        assert!(
            hand.distance(ARM_TARGET) < 1e-4,
            "frame {frame}: hand at {hand}"
        );
        // Weight 0: the sampled pose, bit for bit.
        assert_eq!(none, animated, "frame {frame}");
        // Weight 0.5: each joint's local rotation is halfway (slerp) between
        // the animated and the full-IK one.
        for joint in 0..3 {
            let expected = animated[joint].slerp(full[joint], 0.5);
            assert!(
                bevy_ik_rig::solvers::rotation_angle_between(half[joint], expected) < 1e-4,
                "frame {frame} joint {joint}"
            );
        }
        // ...so the hand lands between: closer than the animation, not on target.
        let animated_hand = global_translation(&apps[0].0, apps[0].1[2]);
        let half_hand = global_translation(&apps[2].0, apps[2].1[2]);
        assert!(
            half_hand.distance(ARM_TARGET) < animated_hand.distance(ARM_TARGET),
            "frame {frame}"
        );
    }
    assert!(animation_moved, "the clip did not play");
}

/// What differs between the chains the tests below put on an end joint.
#[derive(Default)]
struct ChainOptions {
    pole: Option<IkPole>,
    /// CCD tolerance (`None`: the default).
    tolerance: Option<f32>,
    match_target_rotation: bool,
}

/// Puts a CCD chain (the end's 3 ancestors, 32 sweeps) or a two-bone chain
/// on `end`, reaching for `target`.
fn insert_chain(app: &mut App, end: Entity, ccd: bool, target: Entity, options: ChainOptions) {
    let mut end = app.world_mut().entity_mut(end);
    if ccd {
        let defaults = CcdIk::default();
        end.insert(CcdIk {
            target: target.into(),
            chain_length: 3,
            iterations: 32,
            tolerance: options.tolerance.unwrap_or(defaults.tolerance),
            match_target_rotation: options.match_target_rotation,
            ..defaults
        });
    } else {
        end.insert(TwoBoneIk {
            target: target.into(),
            pole: options.pole,
            match_target_rotation: options.match_target_rotation,
            ..default()
        });
    }
}

/// Turns the chain on `end` on or off.
fn set_chain_enabled(app: &mut App, end: Entity, ccd: bool, enabled: bool) {
    if ccd {
        app.world_mut().get_mut::<CcdIk>(end).unwrap().enabled = enabled;
    } else {
        app.world_mut().get_mut::<TwoBoneIk>(end).unwrap().enabled = enabled;
    }
}

#[test]
fn no_build_up_on_bones_without_curves() {
    for ccd in [false, true] {
        let mut app = headless_app();
        let bones = spawn_bones(
            app.world_mut(),
            None,
            &[Vec3::ZERO, Vec3::X, Vec3::X * 0.8, Vec3::X * 0.6],
        );
        let start = Vec3::new(1.2, 1.0, 0.3);
        let target = app
            .world_mut()
            .spawn(Transform::from_translation(start))
            .id();
        let pole = Some(IkPole::Direction(Vec3::Z));
        insert_chain(
            &mut app,
            bones[3],
            ccd,
            target,
            ChainOptions { pole, ..default() },
        );
        app.update();
        let first = rotations(&app, &bones);
        for frame in 1..=1000 {
            // Away and back: a loop that ends where it started.
            let phase = frame as f32 / 1000.0 * core::f32::consts::TAU;
            let offset = Vec3::new(
                phase.sin() * 0.8,
                (1.0 - phase.cos()) * 0.5,
                phase.sin() * 0.3,
            );
            app.world_mut()
                .get_mut::<Transform>(target)
                .unwrap()
                .translation = start + offset;
            app.update();
        }
        let last = rotations(&app, &bones);
        for (joint, (a, b)) in first.iter().zip(&last).enumerate() {
            let angle = bevy_ik_rig::solvers::rotation_angle_between(*a, *b);
            assert!(
                angle < 1e-5,
                "ccd={ccd} joint {joint} drifted {angle} rad over 1000 frames"
            );
        }
        // Turning IK off gives back the original pose exactly.
        set_chain_enabled(&mut app, bones[3], ccd, false);
        app.update();
        assert!(
            rotations(&app, &bones).iter().all(|q| *q == Quat::IDENTITY),
            "ccd={ccd}"
        );
        // So does removing the component.
        set_chain_enabled(&mut app, bones[3], ccd, true);
        app.update();
        assert!(
            rotations(&app, &bones).iter().any(|q| *q != Quat::IDENTITY),
            "ccd={ccd}"
        );
        if ccd {
            app.world_mut().entity_mut(bones[3]).remove::<CcdIk>();
        } else {
            app.world_mut().entity_mut(bones[3]).remove::<TwoBoneIk>();
        }
        app.update();
        assert!(
            rotations(&app, &bones).iter().all(|q| *q == Quat::IDENTITY),
            "ccd={ccd}: removing the component left the chain bent"
        );
    }
}

/// Moves the target's parent in `Update`, the same frame IK runs.
#[derive(Component)]
struct Mover {
    center: Vec3,
}

fn move_in_update(mut movers: Query<(&mut Transform, &Mover)>, time: Res<Time>) {
    for (mut transform, mover) in &mut movers {
        let t = 3.0 * time.elapsed_secs();
        transform.translation =
            mover.center + 0.05 * Vec3::new(t.sin(), (2.0 * t).cos(), (3.0 * t).sin());
        transform.rotation = Quat::from_rotation_y(t) * Quat::from_rotation_x(0.5 * t);
    }
}

#[test]
fn same_frame_target_under_a_moving_parent_and_a_scaled_rotated_rig() {
    for ccd in [false, true] {
        let mut app = headless_app();
        app.add_systems(Update, move_in_update);
        // A Mixamo-style armature: rotated and scaled by 0.01, bones in cm.
        let armature = app
            .world_mut()
            .spawn(Transform {
                translation: Vec3::new(0.5, 1.0, -0.2),
                rotation: Quat::from_rotation_x(-core::f32::consts::FRAC_PI_2)
                    * Quat::from_rotation_z(0.4),
                scale: Vec3::splat(0.01),
            })
            .id();
        let bones = spawn_bones(
            app.world_mut(),
            Some(armature),
            &[
                Vec3::new(0.0, 0.0, 10.0),
                Vec3::new(40.0, 0.0, 0.0),
                Vec3::new(0.0, 35.0, 5.0),
                Vec3::new(20.0, 0.0, 0.0),
            ],
        );
        app.update();
        // The target circles the chain's root 0.21 to 0.39 m away (the chain
        // reaches 0.15 to 0.55 m), on a parent that moves and turns in Update.
        let center = global_translation(&app, bones[1]);
        let mover = app
            .world_mut()
            .spawn((Transform::from_translation(center), Mover { center }))
            .id();
        let target = app
            .world_mut()
            .spawn((
                Transform::from_translation(Vec3::new(0.3, 0.0, 0.0)),
                ChildOf(mover),
            ))
            .id();
        let tolerance = Some(1e-6);
        insert_chain(
            &mut app,
            bones[3],
            ccd,
            target,
            ChainOptions {
                tolerance,
                ..default()
            },
        );
        for frame in 0..120 {
            app.update();
            let end = global_translation(&app, bones[3]);
            let goal = global_translation(&app, target);
            let error = end.distance(goal);
            assert!(
                error < 1e-4,
                "ccd={ccd} frame {frame}: effector {error} m from its target"
            );
        }
    }
}

/// Four bones along +X (0.5, 0.4, 0.3 m apart) under a parent posed
/// `parent`; returns the bones, root first.
fn arm_under(app: &mut App, parent: Transform) -> Vec<Entity> {
    let parent = app.world_mut().spawn(parent).id();
    spawn_bones(
        app.world_mut(),
        Some(parent),
        &[Vec3::ZERO, Vec3::X * 0.5, Vec3::X * 0.4, Vec3::X * 0.3],
    )
}

#[test]
fn end_joint_matches_the_target_rotation() {
    for ccd in [false, true] {
        let mut app = headless_app();
        let bones = arm_under(
            &mut app,
            Transform::from_rotation(Quat::from_rotation_z(0.7)).with_scale(Vec3::splat(2.0)),
        );
        let goal = Quat::from_euler(EulerRot::XYZ, 0.4, -1.1, 2.0);
        let target = app
            .world_mut()
            .spawn(Transform::from_xyz(0.4, 1.1, 0.5).with_rotation(goal))
            .id();
        let options = ChainOptions {
            match_target_rotation: true,
            ..default()
        };
        insert_chain(&mut app, bones[3], ccd, target, options);
        app.update();
        let end = app
            .world()
            .get::<GlobalTransform>(bones[3])
            .unwrap()
            .compute_transform();
        assert!(
            end.translation.distance(Vec3::new(0.4, 1.1, 0.5)) < 1e-4,
            "ccd={ccd}"
        );
        let angle = bevy_ik_rig::solvers::rotation_angle_between(end.rotation, goal);
        assert!(angle < 1e-4, "ccd={ccd}: end rotation {angle} rad off");
    }
}

/// A chain's solve carries its end joint with the joint above it: unless
/// it takes the target's rotation, the end keeps its local rotation
/// exactly (the write of a rotation measured back through the world
/// rotations would leave rounding noise in it every frame).
#[test]
fn end_joint_keeps_its_local_rotation_to_the_bit() {
    for ccd in [false, true] {
        let mut app = headless_app();
        let bones = arm_under(
            &mut app,
            Transform::from_rotation(Quat::from_rotation_z(0.7)),
        );
        let end_rotation = Quat::from_euler(EulerRot::XYZ, 0.3, -0.8, 1.9);
        app.world_mut()
            .get_mut::<Transform>(bones[3])
            .unwrap()
            .rotation = end_rotation;
        let target = app
            .world_mut()
            .spawn(Transform::from_xyz(0.3, 0.7, 0.3))
            .id();
        insert_chain(&mut app, bones[3], ccd, target, ChainOptions::default());
        for frame in 0..5 {
            app.world_mut()
                .get_mut::<Transform>(target)
                .unwrap()
                .translation
                .z = 0.3 - 0.05 * frame as f32;
            app.update();
            let end = app.world().get::<Transform>(bones[3]).unwrap().rotation;
            assert_eq!(
                end.to_array().map(f32::to_bits),
                end_rotation.to_array().map(f32::to_bits),
                "ccd={ccd}, frame {frame}"
            );
        }
        let reached = global_translation(&app, bones[3]).distance(Vec3::new(0.3, 0.7, 0.1));
        assert!(reached < 1e-3, "ccd={ccd}: end {reached} from the target");
    }
}

/// `IkPole::Local` is in the frame of the chain root's parent: a
/// character turned round bends its knee its own way; a world
/// `IkPole::Direction` keeps the old one.
#[test]
fn a_local_pole_turns_with_the_character() {
    let knee_z = |pole: IkPole| {
        let mut app = headless_app();
        let hips = app
            .world_mut()
            .spawn(
                Transform::from_xyz(0.0, 1.0, 0.0)
                    .with_rotation(Quat::from_rotation_y(std::f32::consts::PI)),
            )
            .id();
        let leg = spawn_bones(
            app.world_mut(),
            Some(hips),
            &[Vec3::ZERO, Vec3::Y * -0.45, Vec3::Y * -0.45],
        );
        app.world_mut().entity_mut(leg[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.0, 0.3, 0.0)),
            pole: Some(pole),
            ..default()
        });
        for _ in 0..2 {
            app.update();
        }
        let end = global_translation(&app, leg[2]);
        assert!(end.distance(Vec3::new(0.0, 0.3, 0.0)) < 1e-4, "{end}");
        global_translation(&app, leg[1]).z
    };
    let local = knee_z(IkPole::Local(Vec3::Z));
    let world = knee_z(IkPole::Direction(Vec3::Z));
    println!("hips turned round: knee z {local:.4} with a local pole, {world:.4} with a world one");
    assert!(local < -0.1 && world > 0.1);
}

/// `IkPole::Local` is a direction in the root's parent's frame as it
/// stands, mirror included: under a parent scaled by -1 (the knee's
/// "forward" is then world -Z) or mirrored in one axis, turned or not,
/// the knee bends toward the parent's own +Z, the way it would were the
/// whole character mirrored.
#[test]
fn a_local_pole_mirrors_with_the_character() {
    let cases = [
        ("unscaled", Quat::IDENTITY, Vec3::ONE),
        ("scaled by -1", Quat::IDENTITY, Vec3::splat(-1.0)),
        // (Set up the general way, as the frame before was not uniform.)
        (
            "scaled (1, 2, 1), then by -1",
            Quat::IDENTITY,
            Vec3::splat(-1.0),
        ),
        (
            "scaled by -2, turned",
            Quat::from_rotation_y(0.8),
            Vec3::splat(-2.0),
        ),
        ("mirrored in x", Quat::IDENTITY, Vec3::new(-1.0, 1.0, 1.0)),
        ("mirrored in z", Quat::IDENTITY, Vec3::new(1.0, 1.0, -1.0)),
        (
            "mirrored in z, turned",
            Quat::from_euler(EulerRot::YXZ, 0.8, 0.3, 0.2),
            Vec3::new(1.0, 1.0, -1.0),
        ),
    ];
    for (name, turn, scale) in cases {
        // Sideways and forward poles alike follow the parent's axes.
        for pole in [Vec3::Z, Vec3::X, Vec3::new(1.0, 0.0, 1.0)] {
            let hips = Transform::from_xyz(0.1, 1.0, -0.2)
                .with_rotation(turn)
                .with_scale(scale);
            let mut app = headless_app();
            let parent = app.world_mut().spawn(hips).id();
            let leg = spawn_bones(
                app.world_mut(),
                Some(parent),
                &[Vec3::ZERO, Vec3::Y * -0.45, Vec3::Y * -0.45],
            );
            // Straight down the parent's -Y, 0.7 of the leg's reach: the
            // knee bends, and the pole alone says which way.
            let target = hips.transform_point(Vec3::Y * -0.7);
            app.world_mut().entity_mut(leg[2]).insert(TwoBoneIk {
                target: IkTarget::Position(target),
                pole: Some(IkPole::Local(pole)),
                ..default()
            });
            if name.starts_with("scaled (1, 2, 1)") {
                let mut first = app.world_mut().get_mut::<Transform>(parent).unwrap();
                first.scale = Vec3::new(1.0, 2.0, 1.0);
                app.update();
                app.world_mut().get_mut::<Transform>(parent).unwrap().scale = scale;
            }
            app.update();
            let end = global_translation(&app, leg[2]);
            assert!(end.distance(target) < 1e-4, "{name}: end {end}");
            let hip = global_translation(&app, leg[0]);
            let line = (target - hip).normalize();
            let knee = global_translation(&app, leg[1]) - hip;
            let bend = (knee - line * knee.dot(line)).normalize();
            let wanted = (hips.transform_point(pole) - hips.translation).normalize();
            let off = bend.angle_between(wanted);
            println!("{name}, pole {pole}: knee {off:.2e} rad from the parent's pole direction");
            assert!(
                off < 1e-3,
                "{name}, pole {pole}: the knee bends {off} rad away from the parent's {wanted}"
            );
        }
    }
}

/// Below full weight the hand lands between the animation and the solve;
/// `error()` is how far from the target it landed (it said 2e-7, the full
/// solve's, while the hand was 0.43 m off at weight 0.5), also under a
/// parent scaled non-uniformly, where the solve is measured and corrected.
fn partial_weight_reports_where_the_hand_landed(ccd: bool, parent_scale: Vec3) {
    for weight in [0.5, 0.25, 0.9] {
        let mut app = headless_app();
        let bones = spawn_animated_arm(&mut app);
        let player = app.world().get::<ChildOf>(bones[0]).unwrap().parent();
        app.world_mut().get_mut::<Transform>(player).unwrap().scale = parent_scale;
        let target = IkTarget::Position(ARM_TARGET);
        if ccd {
            app.world_mut().entity_mut(bones[2]).insert(CcdIk {
                target,
                chain_length: 2,
                weight,
                ..default()
            });
        } else {
            app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
                target,
                weight,
                ..default()
            });
        }
        for frame in 0..40 {
            app.update();
            let landed = global_translation(&app, bones[2]).distance(ARM_TARGET);
            let state = app.world().get::<IkChainState>(bones[2]).unwrap();
            assert!(
                landed > 0.01 && (state.error() - landed).abs() < 1e-5,
                "weight {weight}, frame {frame}: error() {} but the hand landed {landed} off ({:?})",
                state.error(),
                state.problem()
            );
        }
    }
}

#[test]
fn partial_weight_two_bone_reports_where_the_hand_landed() {
    partial_weight_reports_where_the_hand_landed(false, Vec3::ONE);
}

#[test]
fn partial_weight_ccd_reports_where_the_hand_landed() {
    partial_weight_reports_where_the_hand_landed(true, Vec3::ONE);
}

#[test]
fn partial_weight_under_a_squashed_parent_reports_where_the_hand_landed() {
    partial_weight_reports_where_the_hand_landed(false, Vec3::new(1.0, 1.3, 0.8));
    partial_weight_reports_where_the_hand_landed(true, Vec3::new(1.0, 1.3, 0.8));
}
