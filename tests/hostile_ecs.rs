//! Hostile use of the ECS (issue 7): re-parenting, degenerate scales,
//! shared bones, legs that are no chain, a ground that answers NaN or
//! nothing, a retarget source despawned mid-clip, and heavy churn. Never a
//! panic, never a non-finite `Transform`, at most one warning per cause.
//!
//! One test per cause. Each counts the warnings a global log subscriber
//! captures, so each holds [`capture_warnings`]'s guard: they run one at a
//! time, each seeing its own warnings only. The churn test is
//! `tests/churn.rs`, a process of its own so that its memory figure is its
//! own.

mod common;

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlantingLeg, FootPlantingPlugin, FootPlantingState, GroundHit, GroundQuery, SharedGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::{Retarget, RetargetState};
use common::warnings::{capture_warnings, run};
use common::*;

/// A ground that answers every ray with NaN.
#[derive(SystemParam)]
struct NanGround<'w> {
    _time: Res<'w, Time>,
}

impl GroundQuery for NanGround<'static> {
    fn cast_down(_: &mut NanGround<'_>, _: Vec3, _: Vec3, _: f32) -> Option<GroundHit> {
        nan_hit()
    }
}

fn nan_hit() -> Option<GroundHit> {
    Some(GroundHit::new(
        Vec3::NAN,
        Vec3::new(f32::INFINITY, 0.0, 0.0),
    ))
}

/// [`NanGround`] answering through a shared borrow (`GroundQuery::shared`:
/// rays cast in the parallel pass).
#[derive(SystemParam)]
struct SharedNanGround<'w> {
    _time: Res<'w, Time>,
}

struct NanRays;

impl SharedGround for NanRays {
    fn cast_down(&self, _: Vec3, _: Vec3, _: f32) -> Option<GroundHit> {
        nan_hit()
    }
}

impl GroundQuery for SharedNanGround<'static> {
    fn cast_down(_: &mut SharedNanGround<'_>, _: Vec3, _: Vec3, _: f32) -> Option<GroundHit> {
        None
    }

    fn shared<'a>(_: &'a SharedNanGround<'_>) -> Option<&'a dyn SharedGround> {
        Some(&NanRays)
    }
}

/// A ground that is never there.
#[derive(SystemParam)]
struct NoGround<'w> {
    _time: Res<'w, Time>,
}

impl GroundQuery for NoGround<'static> {
    fn cast_down(_: &mut NoGround<'_>, _: Vec3, _: Vec3, _: f32) -> Option<GroundHit> {
        None
    }
}

const ARM: [Vec3; 3] = [
    Vec3::ZERO,
    Vec3::new(0.5, 0.0, 0.0),
    Vec3::new(0.4, 0.0, 0.0),
];

fn assert_one_per_cause(name: &str, warnings: &[String]) {
    let mut unique = warnings.to_vec();
    unique.sort();
    unique.dedup();
    assert_eq!(
        unique.len(),
        warnings.len(),
        "{name}: a cause was warned about twice: {warnings:?}"
    );
}

/// A joint of one chain re-parented under another chain's end, then back.
#[test]
fn joint_re_parented_under_another_chain_and_back() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let a = spawn_bones(app.world_mut(), None, &ARM);
    let b = spawn_bones(app.world_mut(), None, &ARM.map(|v| v + Vec3::Z));
    for (bones, target) in [
        (&a, Vec3::new(0.3, 0.5, 0.0)),
        (&b, Vec3::new(0.4, -0.3, 1.0)),
    ] {
        app.world_mut().entity_mut(bones[2]).insert(CcdIk {
            target: target.into(),
            chain_length: 2,
            ..default()
        });
    }
    run("before re-parenting", &mut app, 10);
    app.world_mut().entity_mut(a[1]).insert(ChildOf(b[2]));
    let warnings = run("re-parented under another chain", &mut app, 60);
    assert_one_per_cause("re-parented", &warnings);
    app.world_mut().entity_mut(a[1]).insert(ChildOf(a[0]));
    let warnings = run("re-parented back", &mut app, 60);
    assert_one_per_cause("re-parented back", &warnings);
    let end = global_translation(&app, a[2]);
    assert!(
        end.distance(Vec3::new(0.3, 0.5, 0.0)) < 1e-3,
        "chain a ends at {end}"
    );
}

/// An arm (`ARM`) under `parent` whose end, `bones[2]`, reaches `target`
/// with a `CcdIk` (`ccd`) or a `TwoBoneIk`.
fn arm_reaching(app: &mut App, parent: Option<Entity>, target: Vec3, ccd: bool) -> Vec<Entity> {
    let bones = spawn_bones(app.world_mut(), parent, &ARM);
    let target = IkTarget::Position(target);
    if ccd {
        app.world_mut().entity_mut(bones[2]).insert(CcdIk {
            target,
            chain_length: 2,
            ..default()
        });
    } else {
        app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
            target,
            ..default()
        });
    }
    bones
}

/// Where the arms of the re-parenting tests reach.
const ARMS_TARGET: Vec3 = Vec3::new(0.3, 0.5, 0.15);

/// A two-bone and a CCD arm (see [`arm_reaching`]) under `parent`, run
/// five frames (`name`) and checked on [`ARMS_TARGET`].
fn settled_arms(name: &str, app: &mut App, parent: Option<Entity>) -> [Vec<Entity>; 2] {
    let arms = [false, true].map(|ccd| arm_reaching(app, parent, ARMS_TARGET, ccd));
    run(name, app, 5);
    assert_arms_on(name, app, &arms, ARMS_TARGET);
    arms
}

/// One more frame (`name`), with no warning, both arms on [`ARMS_TARGET`].
fn one_frame_on(name: &str, app: &mut App, arms: &[Vec<Entity>; 2]) {
    let warnings = run(name, app, 1);
    assert!(warnings.is_empty(), "{name}: {warnings:?}");
    assert_arms_on(name, app, arms, ARMS_TARGET);
}

/// Both arms' ends on `target` (where the written `Transform`s put them,
/// and what `error()` says), in the frame just run.
fn assert_arms_on(name: &str, app: &App, arms: &[Vec<Entity>; 2], target: Vec3) {
    for bones in arms {
        let end = global_translation(app, bones[2]);
        let state = app.world().get::<IkChainState>(bones[2]).unwrap();
        assert!(
            end.distance(target) < 1e-3 && state.error() < 1e-3,
            "{name}: the end is at {end} for {target}, error() {}",
            state.error()
        );
    }
}

/// Chains at the top of the hierarchy put under a parent that moves them:
/// the root's ancestors the chains found (and keep while the hierarchy is
/// unchanged) are found again the same frame.
#[test]
fn chains_put_under_a_parent_reach_their_target_the_same_frame() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let arms = settled_arms("at the top", &mut app, None);
    let base = app
        .world_mut()
        .spawn(Transform::from_xyz(0.0, 0.0, 0.3).with_rotation(Quat::from_rotation_y(0.5)))
        .id();
    for bones in &arms {
        app.world_mut().entity_mut(bones[0]).insert(ChildOf(base));
    }
    one_frame_on("put under a parent", &mut app, &arms);
}

/// The same when a parent above the chains' roots is taken out of the
/// hierarchy (its `ChildOf` removed): the roots' ancestors are fewer.
#[test]
fn chains_whose_grandparent_goes_reach_their_target_the_same_frame() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let world = app.world_mut();
    let grandparent = world
        .spawn(Transform::from_xyz(0.0, 0.0, 0.3).with_rotation(Quat::from_rotation_x(0.4)))
        .id();
    let parent = world
        .spawn((Transform::default(), ChildOf(grandparent)))
        .id();
    let arms = settled_arms("under two parents", &mut app, Some(parent));
    app.world_mut().entity_mut(parent).remove::<ChildOf>();
    one_frame_on("grandparent gone", &mut app, &arms);
}

/// The same when a bone is put in between a chain's joints: the chain is
/// the two bones above its end, so its joints are others the same frame.
#[test]
fn chains_with_a_bone_put_in_between_solve_their_new_joints_the_same_frame() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let arms = settled_arms("three bones", &mut app, None);
    let mut inserted = Vec::new();
    for bones in &arms {
        let world = app.world_mut();
        let between = world
            .spawn((Transform::from_xyz(0.2, 0.0, 0.0), ChildOf(bones[1])))
            .id();
        world.entity_mut(bones[2]).insert(ChildOf(between));
        inserted.push(between);
    }
    one_frame_on("a bone put in between", &mut app, &arms);
    for (bones, between) in arms.iter().zip(inserted) {
        let state = app.world().get::<IkChainState>(bones[2]).unwrap();
        assert_eq!(
            state.joints().collect::<Vec<_>>(),
            [bones[1], between, bones[2]]
        );
    }
}

/// A chain's follower re-parented under one of its joints (so it moves
/// with the chain already): refused the same frame, as a follower given
/// inside the chain is.
#[test]
fn a_follower_re_parented_into_its_chain_is_refused_the_same_frame() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(app.world_mut(), None, &ARM);
    let control = app
        .world_mut()
        .spawn(Transform::from_xyz(0.9, 0.05, 0.0))
        .id();
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(ARMS_TARGET),
        follower: Some(control),
        ..default()
    });
    let warnings = run("a follower outside the chain", &mut app, 5);
    assert!(warnings.is_empty(), "{warnings:?}");
    app.world_mut()
        .entity_mut(control)
        .insert(ChildOf(bones[1]));
    let warnings = run("the follower under the elbow", &mut app, 1);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::FollowerInChain(control)));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// `scale` on the middle joint of an arm, for both solvers.
fn scaled_middle_joint(scale: Vec3) {
    let _serial = capture_warnings();
    for ccd in [false, true] {
        let mut app = headless_app();
        let bones = arm_reaching(&mut app, None, Vec3::new(0.2, 0.6, 0.1), ccd);
        app.world_mut()
            .get_mut::<Transform>(bones[1])
            .unwrap()
            .scale = scale;
        let name = format!("scale {scale} on the middle joint (ccd: {ccd})");
        let warnings = run(&name, &mut app, 60);
        assert_one_per_cause(&name, &warnings);
        for bone in &bones {
            let rotation = app.world().get::<Transform>(*bone).unwrap().rotation;
            assert!(rotation.is_normalized(), "{name}: {rotation}");
        }
    }
}

#[test]
fn zero_scale_on_a_joint() {
    scaled_middle_joint(Vec3::ZERO);
}

#[test]
fn scale_zero_on_one_axis_of_a_joint() {
    scaled_middle_joint(Vec3::new(0.0, 1.0, 1.0));
}

#[test]
fn mirroring_scale_on_a_joint() {
    scaled_middle_joint(Vec3::new(-1.0, 1.0, 1.0));
}

#[test]
fn negative_uniform_scale_on_a_joint() {
    scaled_middle_joint(Vec3::splat(-2.0));
}

/// Chains that share bones: a CCD arm and a two-bone chain one joint
/// further down; two CCD fingers on one hand; both solvers on one entity.
#[test]
fn chains_sharing_bones() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, Vec3::X * 0.5, Vec3::X * 0.4, Vec3::X * 0.2],
    );
    app.world_mut().entity_mut(bones[2]).insert(CcdIk {
        target: Vec3::new(0.3, 0.6, 0.0).into(),
        chain_length: 2,
        ..default()
    });
    app.world_mut().entity_mut(bones[3]).insert(TwoBoneIk {
        target: Vec3::new(0.5, 0.5, 0.3).into(),
        ..default()
    });
    let hand = bones[2];
    let fingers: Vec<Entity> = [Vec3::Y, -Vec3::Y]
        .into_iter()
        .map(|side| {
            let finger = spawn_bones(
                app.world_mut(),
                Some(hand),
                &[side * 0.05, Vec3::X * 0.05, Vec3::X * 0.04],
            );
            app.world_mut().entity_mut(finger[2]).insert(CcdIk {
                target: (Vec3::new(1.0, 0.0, 0.0) + side * 0.1).into(),
                chain_length: 4,
                ..default()
            });
            finger[2]
        })
        .collect();
    app.world_mut().entity_mut(fingers[0]).insert(TwoBoneIk {
        target: Vec3::new(0.9, 0.2, 0.1).into(),
        ..default()
    });
    let warnings = run("chains sharing bones", &mut app, 300);
    assert_one_per_cause("shared bones", &warnings);
    // Nothing runs away: every joint stays where the arm can put it.
    let root = global_translation(&app, bones[0]);
    for entity in app
        .world_mut()
        .query_filtered::<Entity, With<Transform>>()
        .iter(app.world())
        .collect::<Vec<_>>()
    {
        if let Some(global) = app.world().get::<GlobalTransform>(entity) {
            assert!(
                global.translation().distance(root) < 1.5,
                "a shared joint ran away"
            );
        }
    }
}

/// A walking standard mannequin with its foot planting rig, on the ground
/// `G`; returns the app and the mannequin's root.
fn planted_walker<G: GroundQuery>() -> (App, Entity) {
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<G>::default());
    });
    let mannequin = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(MannequinSpec::standard().foot_planting());
    (app, mannequin.root)
}

/// Foot planting on the NaN ground `G` warns once, names the cause.
fn nan_ground_warns_once<G: GroundQuery>(name: &str) {
    let _serial = capture_warnings();
    let (mut app, _) = planted_walker::<G>();
    let warnings = run(name, &mut app, 60);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("NaN or infinite hit"), "{warnings:?}");
}

/// Foot planting on a ground that answers NaN, its rays cast in the
/// parallel pass.
#[test]
fn nan_ground_cast_in_parallel() {
    nan_ground_warns_once::<SharedNanGround>("NaN ground, cast in parallel");
}

/// Foot planting on a ground that answers NaN, its rays cast one after
/// another.
#[test]
fn nan_ground() {
    nan_ground_warns_once::<NanGround>("NaN ground");
}

/// A running foot planting rig (on the NaN ground) given a leg whose bones
/// are no parent path: hip -> ankle, knee skipped.
#[test]
fn leg_that_is_no_chain() {
    let _serial = capture_warnings();
    let (mut app, root) = planted_walker::<NanGround>();
    run("NaN ground, before the leg changes", &mut app, 60);
    let spec = MannequinSpec::standard();
    let mut rig = spec.foot_planting();
    rig.legs[0] = FootPlantingLeg {
        knee: spec.naming.name(Bone::FootR).into(),
        ..rig.legs[0].clone()
    };
    app.world_mut().entity_mut(root).insert(rig);
    let warnings = run("leg that is no chain", &mut app, 60);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("in leg 0, the parent of")
            && warnings[0].contains("a leg is hip, knee, ankle"),
        "{warnings:?}"
    );
}

/// The project's mannequin walking on flat ground with foot planting, its
/// rig (the standard one) first given to `edit`, with the root.
fn walker_on_flat_ground(
    edit: impl FnOnce(&mut World, Entity, &mut FootPlanting),
) -> (App, bevy_ik_rig::mannequin::MannequinBones) {
    use bevy_ik_rig::foot_planting::{HeightField, HeightFieldGround};
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(0.05));
    });
    let spec = MannequinSpec::standard();
    let walker = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let mut rig = spec.foot_planting();
    edit(app.world_mut(), walker.root, &mut rig);
    app.world_mut().entity_mut(walker.root).insert(rig);
    (app, walker)
}

/// A running foot planting rig whose leg stops being a parent path the
/// other way: its bones named as before, the ankle re-parented under the
/// hip (the knee skipped). Noticed the same frame, like a leg named wrong.
#[test]
fn leg_that_is_no_chain_after_re_parenting() {
    let _serial = capture_warnings();
    let (mut app, walker) = walker_on_flat_ground(|_, _, _| {});
    let warnings = run("planted, before the leg changes", &mut app, 30);
    assert!(warnings.is_empty(), "{warnings:?}");
    let hip = walker.get(Bone::UpperLegR);
    let ankle = walker.get(Bone::FootR);
    app.world_mut().entity_mut(ankle).insert(ChildOf(hip));
    let warnings = run("the ankle under the hip", &mut app, 1);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("the parent of") && warnings[0].contains("a leg is hip, knee, ankle"),
        "{warnings:?}"
    );
    let state = app.world().get::<FootPlantingState>(walker.root).unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::LegNotAChain { .. })),
        "{:?}",
        state.problem()
    );
}

/// A rig's foot control bone re-parented under the leg's shin (so it
/// moves with the leg already): refused the same frame, as a foot control
/// given inside the leg is.
#[test]
fn a_foot_control_re_parented_into_its_leg_is_refused_the_same_frame() {
    use bevy_ik_rig::foot_planting::FootControl;
    let _serial = capture_warnings();
    let mut control = Entity::PLACEHOLDER;
    let (mut app, walker) = walker_on_flat_ground(|world, root, rig| {
        control = world
            .spawn((Transform::from_xyz(0.1, 0.1, 0.0), ChildOf(root)))
            .id();
        rig.legs[0].foot_control = FootControl::Bone(control.into());
    });
    let warnings = run("a foot control outside the leg", &mut app, 30);
    assert!(warnings.is_empty(), "{warnings:?}");
    // Leg 0 is the left leg.
    let shin = walker.get(Bone::LowerLegL);
    app.world_mut().entity_mut(control).insert(ChildOf(shin));
    let warnings = run("the foot control under the shin", &mut app, 1);
    let state = app.world().get::<FootPlantingState>(walker.root).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::FollowerInChain(control)));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// Foot planting on a ground that is never there.
#[test]
fn no_ground() {
    let _serial = capture_warnings();
    let (mut app, root) = planted_walker::<NoGround>();
    let warnings = run("no ground", &mut app, 60);
    assert!(warnings.is_empty(), "{warnings:?}");
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert!(
        state
            .legs()
            .iter()
            .all(|leg| leg.hit.is_none() && leg.offset.abs() < 1e-6)
    );
}

/// A retarget whose source is despawned mid-clip.
#[test]
fn retarget_source_despawned_mid_clip() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let source = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    let target = spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::stocky(),
        Transform::from_xyz(1.0, 0.0, 0.0),
        &[],
    );
    app.world_mut()
        .entity_mut(target.root)
        .insert(Retarget::from(source.root));
    let own_thigh = app
        .world()
        .get::<Transform>(target.get(Bone::UpperLegL))
        .unwrap()
        .rotation;
    run("retarget before despawn", &mut app, 30);
    let thigh = app
        .world()
        .get::<Transform>(target.get(Bone::UpperLegL))
        .unwrap()
        .rotation;
    assert!(
        thigh.angle_between(own_thigh) > 0.01,
        "the retarget drove the thigh"
    );
    app.world_mut().entity_mut(source.root).despawn();
    let warnings = run("retarget source despawned", &mut app, 60);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("Retarget") && warnings[0].contains("source entity"),
        "{warnings:?}"
    );
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert!(state.problem().is_some());
    // Like any IK feature whose solve stopped, the retarget leaves the
    // target in its own (pre-IK) pose.
    let now = app
        .world()
        .get::<Transform>(target.get(Bone::UpperLegL))
        .unwrap()
        .rotation;
    assert_eq!(now, own_thigh);
}

/// Retargets in a loop (two characters each the other's source, one its
/// own): never a panic or a non-finite pose; the two in the loop say so
/// and keep their own poses, the first walking its own walk (before, both
/// said nothing, and the first stood in the second's rest pose).
#[test]
fn retargets_in_a_loop() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let spec = MannequinSpec::standard();
    let first = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let second = spawn_mannequin(
        app.world_mut(),
        &spec,
        Transform::from_xyz(1.0, 0.0, 0.0),
        &[],
    );
    let third = spawn_mannequin(
        app.world_mut(),
        &spec,
        Transform::from_xyz(2.0, 0.0, 0.0),
        &[],
    );
    app.world_mut()
        .entity_mut(first.root)
        .insert(Retarget::from(second.root));
    app.world_mut()
        .entity_mut(second.root)
        .insert(Retarget::from(first.root));
    app.world_mut()
        .entity_mut(third.root)
        .insert(Retarget::from(third.root));
    let thigh = first.get(Bone::UpperLegL);
    let (mut first_rotation, mut swing) = (None, 0.0f32);
    for _ in 0..30 {
        app.update();
        assert_all_transforms_finite(&mut app);
        let rotation = app.world().get::<Transform>(thigh).unwrap().rotation;
        let first_rotation = *first_rotation.get_or_insert(rotation);
        swing = swing.max(rotation.angle_between(first_rotation));
    }
    for (name, root) in [("first", first.root), ("second", second.root)] {
        let state = app.world().get::<RetargetState>(root).unwrap();
        assert!(
            matches!(state.problem(), Some(IkProblem::InvalidSetting(what)) if what.contains("loop")),
            "{name}: {:?}",
            state.problem()
        );
    }
    let third_state = app.world().get::<RetargetState>(third.root).unwrap();
    assert_eq!(third_state.problem(), None);
    assert!(swing > 0.2, "the first's thigh swung {swing} rad");
}

/// A target entity that stood alone, put under a parent that is moved
/// (a hand picked up by a moving cart), is reached where it now is the
/// same frame, and one put under the chain's own end is refused the same
/// frame: a root target is looked up afresh once the hierarchy changes.
#[test]
fn a_target_re_parented_is_followed_the_same_frame() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(app.world_mut(), None, &ARM);
    let target = app
        .world_mut()
        .spawn(Transform::from_translation(ARMS_TARGET))
        .id();
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Entity(target),
        ..default()
    });
    let warnings = run("a target alone", &mut app, 5);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!(global_translation(&app, bones[2]).distance(ARMS_TARGET) < 1e-4);
    // Under a cart 10 cm up: the same local translation, 10 cm higher.
    let cart = app
        .world_mut()
        .spawn(Transform::from_xyz(0.0, 0.1, 0.0))
        .id();
    app.world_mut().entity_mut(target).insert(ChildOf(cart));
    run("the target on a cart", &mut app, 1);
    let lifted = ARMS_TARGET + Vec3::Y * 0.1;
    let off = global_translation(&app, bones[2]).distance(lifted);
    assert!(off < 1e-4, "{off}");
    // Under the chain's own end: refused.
    app.world_mut().entity_mut(target).insert(ChildOf(bones[2]));
    let warnings = run("the target under the hand", &mut app, 1);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::TargetInChain(target)));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// The reaching chains' set paused by a run condition of the app's own
/// (`IkSystems::Solve.run_if(..)`) while an aim keeps running: the aim
/// does not build up on itself, and turned off its bone goes back to its
/// own pose (before, what IK wrote was no longer noted while `Solve` did
/// not run, so each frame's aim became the next frame's pre-IK pose: a
/// head clamped to 0.3 rad turned on past it, and stayed turned).
#[test]
fn an_aim_does_not_build_up_while_the_reaching_chains_are_paused() {
    let _serial = capture_warnings();
    let mut app = headless_app_with(|app| {
        app.configure_sets(PostUpdate, IkSystems::Solve.run_if(|| false));
    });
    let bones = spawn_bones(app.world_mut(), None, &[Vec3::ZERO, Vec3::Y * 0.2]);
    let head = bones[1];
    app.world_mut().entity_mut(head).insert(AimIk {
        target: IkTarget::Position(Vec3::new(1.0, 0.2, 0.0)),
        clamp: bevy_ik_rig::solvers::AimClamp::cone(0.3),
        ..default()
    });
    let turn = |app: &App| {
        app.world()
            .get::<Transform>(head)
            .unwrap()
            .rotation
            .angle_between(Quat::IDENTITY)
    };
    run("an aim, the reaching chains paused", &mut app, 10);
    assert!((turn(&app) - 0.3).abs() < 1e-4, "{}", turn(&app));
    app.world_mut().get_mut::<AimIk>(head).unwrap().enabled = false;
    run("the aim off", &mut app, 2);
    assert!(turn(&app) < 1e-6, "{}", turn(&app));
}

/// Two entities whose `ChildOf`s name each other (Bevy allows it, and its
/// propagation skips them): returns the one named "root".
fn spawn_parent_loop(app: &mut App) -> Entity {
    let root = app
        .world_mut()
        .spawn((Name::new("root"), Transform::IDENTITY))
        .id();
    let other = app
        .world_mut()
        .spawn((Name::new("other"), Transform::IDENTITY, ChildOf(root)))
        .id();
    app.world_mut().entity_mut(root).insert(ChildOf(other));
    root
}

/// A foot-planting rig on an entity whose parents loop (`ChildOf` on each
/// of two entities naming the other: Bevy allows it, and its propagation
/// skips them). Before, looking for the rig's bones walked down the loop
/// for ever (a queue growing without end); now the bone is not found, and
/// the problem says so.
#[test]
fn a_rig_on_a_loop_of_parents_says_its_bones_are_missing() {
    let _serial = capture_warnings();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let root = spawn_parent_loop(&mut app);
    app.world_mut()
        .entity_mut(root)
        .insert(MannequinSpec::standard().foot_planting());
    let warnings = run("a loop of parents", &mut app, 3);
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::BoneNotFound { .. })),
        "{:?}",
        state.problem()
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// A retarget whose target is an entity in a loop of parents: reading
/// the target's skeleton walked down the loop for ever, its list of bones
/// growing without end. Now it reads no bones and says so.
#[test]
fn a_retarget_onto_a_loop_of_parents_says_it_found_no_skeleton() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let spec = MannequinSpec::standard();
    let source = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let root = spawn_parent_loop(&mut app);
    app.world_mut()
        .entity_mut(root)
        .insert(Retarget::from(source.root));
    let warnings = run("a retarget onto a loop", &mut app, 3);
    let state = app.world().get::<RetargetState>(root).unwrap();
    assert!(state.problem().is_some(), "no problem reported");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}
