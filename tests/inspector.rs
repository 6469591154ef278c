//! The tuning panel's data model, without a window: the rig list reflects
//! what is spawned, and edits made to it reach the components and the
//! solved pose.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlanting, FootPlantingPlugin, HeightField, HeightFieldGround,
};
use bevy_ik_rig::inspector::*;
use bevy_ik_rig::mannequin::{MannequinSpec, spawn_mannequin};
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::Retarget;
use bevy_ik_rig::{IkGizmosHidden, IkTimings};
use common::*;

struct Scene {
    app: App,
    /// End joints.
    arm: Entity,
    tentacle: Entity,
    tentacle_bones: Vec<Entity>,
    walker: Entity,
    copy: Entity,
}

fn scene() -> Scene {
    let mut app = headless_app_with(|app| {
        app.insert_resource(HeightField::flat(0.0)).add_plugins((
            FootPlantingPlugin::<HeightFieldGround>::default(),
            IkInspectorPlugin,
        ));
    });
    let world = app.world_mut();
    let arm_bones = spawn_bones(world, None, &[Vec3::ZERO, Vec3::X * 3.0, Vec3::X * 2.0]);
    let arm = arm_bones[2];
    world.entity_mut(arm).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(-3.0, 7f32.sqrt(), 0.0)),
        hinge_axis: Some(Vec3::Z),
        pole: Some(IkPole::Direction(Vec3::Y)),
        ..default()
    });
    let tentacle_bones = spawn_bones(
        world,
        None,
        &[Vec3::new(0.0, 0.0, 5.0), Vec3::Y, Vec3::Y, Vec3::Y],
    );
    let tentacle = tentacle_bones[3];
    world.entity_mut(tentacle).insert(CcdIk {
        target: IkTarget::Position(Vec3::new(1.5, 1.5, 5.0)),
        chain_length: 3,
        ..default()
    });
    world
        .entity_mut(tentacle_bones[1])
        .insert(IkJointLimit::new(JointLimit::hinge(Vec3::Z, -1.0, 1.0)));

    let spec = MannequinSpec::standard();
    let walker = spawn_mannequin(world, &spec, Transform::from_xyz(5.0, 0.0, 0.0), &[]).root;
    world.entity_mut(walker).insert(spec.foot_planting());
    let source = spawn_mannequin(world, &spec, Transform::from_xyz(-5.0, 0.0, 0.0), &[]).root;
    let stocky = MannequinSpec::stocky();
    let copy = spawn_mannequin(world, &stocky, Transform::from_xyz(-8.0, 0.0, 0.0), &[]).root;
    world.entity_mut(copy).insert(Retarget::from(source));
    app.update();
    Scene {
        app,
        arm,
        tentacle,
        tentacle_bones,
        walker,
        copy,
    }
}

fn inspector_of(app: &mut App) -> Mut<'_, IkInspector> {
    app.world_mut().resource_mut::<IkInspector>()
}

fn chain_mut(
    app: &mut App,
    entity: Entity,
) -> impl std::ops::DerefMut<Target = ChainSettings> + '_ {
    Mut::map_unchanged(inspector_of(app), |inspector| {
        match &mut inspector
            .rig_mut(entity, IkRigKind::Chain)
            .unwrap()
            .settings
        {
            IkRigSettings::Chain(chain) => chain,
            other => panic!("not a chain: {other:?}"),
        }
    })
}

fn chain(app: &mut App, entity: Entity) -> ChainSettings {
    chain_mut(app, entity).clone()
}

#[test]
fn lists_every_rig_with_its_settings_and_figures() {
    let mut scene = scene();
    let app = &mut scene.app;
    let inspector = inspector_of(app).clone();
    let kinds: Vec<_> = inspector
        .rigs
        .iter()
        .map(|rig| (rig.kind(), rig.entity))
        .collect();
    assert_eq!(
        kinds,
        vec![
            (IkRigKind::Chain, scene.arm),
            (IkRigKind::Chain, scene.tentacle),
            (IkRigKind::FootPlanting, scene.walker),
            (IkRigKind::Retarget, scene.copy),
        ]
    );

    let arm = inspector.rig(scene.arm, IkRigKind::Chain).unwrap();
    assert_eq!(arm.label, "bone2");
    let IkRigSettings::Chain(arm_settings) = &arm.settings else {
        unreachable!()
    };
    assert_eq!(arm_settings.solver, IkSolverKind::Analytic);
    assert_eq!((arm_settings.weight, arm_settings.enabled), (1.0, true));
    assert!(arm.status.error.unwrap() < 1e-4, "{:?}", arm.status);
    // The seed example's elbow: theta_2 = -75.5225 deg about +Z.
    let elbow = &arm.status.joints[1];
    assert!((elbow.angle_degrees - 75.5225).abs() < 1e-2, "{elbow:?}");
    assert!(elbow.axis.abs_diff_eq(Vec3::NEG_Z, 1e-4), "{elbow:?}");

    let tentacle = inspector.rig(scene.tentacle, IkRigKind::Chain).unwrap();
    let IkRigSettings::Chain(tentacle_settings) = &tentacle.settings else {
        unreachable!()
    };
    assert_eq!(tentacle_settings.solver, IkSolverKind::Ccd);
    assert_eq!(tentacle_settings.chain_length, 3);
    let limited: Vec<_> = tentacle_settings
        .limits
        .iter()
        .map(|joint| (joint.joint, joint.limit.is_some()))
        .collect();
    assert_eq!(
        limited,
        vec![
            (scene.tentacle_bones[0], false),
            (scene.tentacle_bones[1], true),
            (scene.tentacle_bones[2], false),
        ]
    );
    assert!(tentacle.status.iterations.is_some());

    let walker = inspector
        .rig(scene.walker, IkRigKind::FootPlanting)
        .unwrap();
    assert_eq!(walker.status.legs.len(), 2);
    assert!(walker.status.pelvis_offset.is_some());
    let IkRigSettings::FootPlanting(feet) = &walker.settings else {
        unreachable!()
    };
    let component = app.world().get::<FootPlanting>(scene.walker).unwrap();
    assert_eq!(feet.rig, *component);

    let copy = inspector.rig(scene.copy, IkRigKind::Retarget).unwrap();
    assert!(
        copy.status.scale.unwrap() < 1.0,
        "stocky is shorter: {:?}",
        copy.status
    );
    assert_eq!(copy.status.problem, None);

    // The timings shown are the frame's `IkTimings`: every phase has work
    // here (chains, a foot planting rig, a retarget), so none is zero; and
    // they are that frame's alone (reset every frame, not summed over
    // frames), so together they fit in the frame's own wall time.
    let zero = std::time::Duration::ZERO;
    let check_timings = |app: &App, timings: IkTimings, frame: usize| {
        assert_eq!(
            timings,
            *app.world().resource::<IkTimings>(),
            "frame {frame}: the inspector's timings are not the frame's"
        );
        assert!(
            timings.retarget > zero && timings.foot_planting > zero && timings.solve > zero,
            "frame {frame}: a phase with work took no time: {timings:?}"
        );
    };
    check_timings(app, inspector.timings, 0);
    println!("IK timings of one headless frame: {:?}", inspector.timings);
    for frame in 1..6 {
        let started = std::time::Instant::now();
        app.update();
        let wall = started.elapsed();
        let timings = inspector_of(app).timings;
        check_timings(app, timings, frame);
        assert!(
            timings.total() <= wall,
            "frame {frame}: {:?} of IK in a {wall:?} frame: {timings:?}",
            timings.total()
        );
    }

    // A rig spawned later shows up; a despawned one goes.
    app.world_mut().despawn(scene.tentacle);
    app.update();
    assert!(
        inspector_of(app)
            .rig(scene.tentacle, IkRigKind::Chain)
            .is_none()
    );
    assert_eq!(inspector_of(app).rigs.len(), 3);
}

#[test]
fn edits_reach_the_components_and_the_pose() {
    let mut scene = scene();
    let app = &mut scene.app;

    chain_mut(app, scene.arm).weight = 0.5;
    chain_mut(app, scene.arm).show_gizmos = false;
    assert!(
        inspector_of(app)
            .rig(scene.arm, IkRigKind::Chain)
            .unwrap()
            .is_edited()
    );
    app.update();
    assert_eq!(app.world().get::<TwoBoneIk>(scene.arm).unwrap().weight, 0.5);
    assert!(app.world().get::<IkGizmosHidden>(scene.arm).is_some());
    let edited = inspector_of(app)
        .rig(scene.arm, IkRigKind::Chain)
        .unwrap()
        .clone();
    assert!(!edited.is_edited());
    assert_eq!(edited.edit_error, None);
    assert!(!chain(app, scene.arm).show_gizmos);

    // Analytic -> CCD keeps the target; CCD -> analytic gets the pole back.
    chain_mut(app, scene.arm).weight = 1.0;
    chain_mut(app, scene.arm).solver = IkSolverKind::Ccd;
    app.update();
    assert!(app.world().get::<TwoBoneIk>(scene.arm).is_none());
    let ccd = app.world().get::<CcdIk>(scene.arm).unwrap().clone();
    assert_eq!(ccd.chain_length, 2);
    app.update();
    let target = Vec3::new(-3.0, 7f32.sqrt(), 0.0);
    let reached = global_translation(app, scene.arm).distance(target);
    assert!(reached < 1e-3, "CCD left the arm {reached} from its target");
    assert_eq!(chain(app, scene.arm).solver, IkSolverKind::Ccd);

    chain_mut(app, scene.arm).solver = IkSolverKind::Analytic;
    app.update();
    let two_bone = app.world().get::<TwoBoneIk>(scene.arm).unwrap();
    assert_eq!(two_bone.pole, Some(IkPole::Direction(Vec3::Y)));
    assert_eq!(two_bone.hinge_axis, Some(Vec3::Z));
    assert!(app.world().get::<CcdIk>(scene.arm).is_none());

    // A three-bone CCD chain cannot go analytic: the row says why.
    chain_mut(app, scene.tentacle).solver = IkSolverKind::Analytic;
    app.update();
    assert!(app.world().get::<CcdIk>(scene.tentacle).is_some());
    let tentacle = inspector_of(app)
        .rig(scene.tentacle, IkRigKind::Chain)
        .unwrap()
        .clone();
    assert!(
        tentacle
            .edit_error
            .as_deref()
            .unwrap()
            .contains("exactly 2 bones"),
        "{tentacle:?}"
    );
    assert_eq!(chain(app, scene.tentacle).solver, IkSolverKind::Ccd);

    // A tighter limit on a running chain is obeyed from the next frame.
    chain_mut(app, scene.tentacle).iterations = 5;
    chain_mut(app, scene.tentacle).limits[1].limit = Some(JointLimit::hinge(Vec3::Z, -0.1, 0.1));
    chain_mut(app, scene.tentacle).limits[2].limit = Some(JointLimit::hinge(Vec3::Z, -0.2, 0.2));
    app.update();
    assert_eq!(
        app.world().get::<CcdIk>(scene.tentacle).unwrap().iterations,
        5
    );
    assert!(
        app.world()
            .get::<IkJointLimit>(scene.tentacle_bones[2])
            .is_some()
    );
    for (bone, max) in [
        (scene.tentacle_bones[1], 0.1),
        (scene.tentacle_bones[2], 0.2),
    ] {
        let rotation = app.world().get::<Transform>(bone).unwrap().rotation;
        let (axis, angle) = rotation.to_axis_angle();
        assert!(
            angle <= max + 1e-4 && (angle < 1e-6 || axis.abs().abs_diff_eq(Vec3::Z, 1e-4)),
            "joint turned {angle} rad about {axis}, limit {max}"
        );
    }

    // Foot planting and retarget fields.
    {
        let mut inspector = inspector_of(app);
        let rig = inspector
            .rig_mut(scene.walker, IkRigKind::FootPlanting)
            .unwrap();
        let IkRigSettings::FootPlanting(feet) = &mut rig.settings else {
            unreachable!()
        };
        feet.rig.foot_height = 0.123;
        feet.rig.smoothing = 3.0;
        feet.rig.enabled = false;
        let rig = inspector.rig_mut(scene.copy, IkRigKind::Retarget).unwrap();
        let IkRigSettings::Retarget(retarget) = &mut rig.settings else {
            unreachable!()
        };
        retarget.foot_contact = true;
        retarget.root_motion_scale = Vec3::new(1.0, 0.0, 1.0);
    }
    app.update();
    let feet = app.world().get::<FootPlanting>(scene.walker).unwrap();
    assert_eq!(
        (feet.foot_height, feet.smoothing, feet.enabled),
        (0.123, 3.0, false)
    );
    let retarget = app.world().get::<Retarget>(scene.copy).unwrap();
    assert!(retarget.settings.foot_contact);
    assert_eq!(
        retarget.settings.root_motion_scale,
        Vec3::new(1.0, 0.0, 1.0)
    );

    // An edit to a rig whose component went meanwhile is dropped with its row.
    chain_mut(app, scene.arm).weight = 0.25;
    app.world_mut().entity_mut(scene.arm).remove::<TwoBoneIk>();
    app.update();
    assert!(inspector_of(app).rig(scene.arm, IkRigKind::Chain).is_none());
    assert_all_transforms_finite(app);
}

/// An `AimIk` shows in the rig list with its status, and an edit to its
/// clamp reaches the component and the pose.
#[test]
fn aim_chains_show_and_edit() {
    let mut app = headless_app_with(|app| {
        app.add_plugins(IkInspectorPlugin);
    });
    let world = app.world_mut();
    let bones = spawn_bones(world, None, &[Vec3::Y * 1.6]);
    let head = bones[0];
    world.entity_mut(head).insert(AimIk {
        target: IkTarget::Position(Vec3::new(3.0, 1.6, 0.0)),
        ..default()
    });
    app.update();
    app.update();
    let inspector = app.world().resource::<IkInspector>();
    let rig = inspector
        .rig(head, IkRigKind::Aim)
        .expect("the aim chain is listed");
    assert_eq!(rig.status.clamped, Some(false));
    assert!(rig.status.error.unwrap() < 1e-4);
    // Clamp it to 30 degrees from the panel's model.
    let mut inspector = app.world_mut().resource_mut::<IkInspector>();
    let rig = inspector.rig_mut(head, IkRigKind::Aim).unwrap();
    let IkRigSettings::Aim(settings) = &mut rig.settings else {
        panic!("an aim row holds aim settings");
    };
    settings.aim.clamp = AimClamp::cone(30f32.to_radians());
    app.update();
    app.update();
    assert_eq!(
        app.world().get::<AimIk>(head).unwrap().clamp.cone,
        30f32.to_radians()
    );
    let turned = app
        .world()
        .get::<Transform>(head)
        .unwrap()
        .rotation
        .angle_between(Quat::IDENTITY);
    assert!((turned - 30f32.to_radians()).abs() < 1e-3, "{turned}");
    let rig = app
        .world()
        .resource::<IkInspector>()
        .rig(head, IkRigKind::Aim)
        .unwrap();
    assert_eq!(rig.status.clamped, Some(true));
}

/// An edit from the panel writes the fields it changed and no others: the
/// app moves an aim's target and a rig's weight after the panel read
/// them, and the panel's edit of the clamp and of the smoothing leaves
/// them as the app set them (it wrote its whole old copy back, so the
/// target jumped back and a change made that frame was lost).
#[test]
fn a_panel_edit_leaves_the_fields_it_did_not_change() {
    let mut app = headless_app_with(|app| {
        app.insert_resource(HeightField::flat(0.0)).add_plugins((
            FootPlantingPlugin::<HeightFieldGround>::default(),
            IkInspectorPlugin,
        ));
    });
    let world = app.world_mut();
    let head = spawn_bones(world, None, &[Vec3::Y * 1.6])[0];
    world.entity_mut(head).insert(AimIk {
        target: IkTarget::Position(Vec3::new(3.0, 1.6, 0.0)),
        ..default()
    });
    let spec = MannequinSpec::standard();
    let walker = walking_mannequin(&mut app, &spec, Vec3::ZERO).root;
    app.world_mut()
        .entity_mut(walker)
        .insert(spec.foot_planting());
    app.update();
    app.update();
    // The panel edits; then, before the edit is applied, the app moves
    // the target and the weight.
    let mut inspector = app.world_mut().resource_mut::<IkInspector>();
    let rig = inspector.rig_mut(head, IkRigKind::Aim).unwrap();
    let IkRigSettings::Aim(settings) = &mut rig.settings else {
        panic!("an aim row holds aim settings");
    };
    settings.aim.clamp = AimClamp::cone(30f32.to_radians());
    let rig = inspector.rig_mut(walker, IkRigKind::FootPlanting).unwrap();
    let IkRigSettings::FootPlanting(feet) = &mut rig.settings else {
        panic!("a foot-planting row holds its settings");
    };
    feet.rig.smoothing = 3.0;
    let moved = IkTarget::Position(Vec3::new(0.0, 1.6, 3.0));
    app.world_mut().get_mut::<AimIk>(head).unwrap().target = moved;
    app.world_mut()
        .get_mut::<FootPlanting>(walker)
        .unwrap()
        .weight = 0.25;
    app.update();
    let aim = app.world().get::<AimIk>(head).unwrap();
    assert_eq!(aim.clamp.cone, 30f32.to_radians());
    assert_eq!(aim.target, moved);
    let rig = app.world().get::<FootPlanting>(walker).unwrap();
    assert_eq!((rig.smoothing, rig.weight), (3.0, 0.25));
}

/// A chain edit in the panel writes only the fields it changed: what the
/// app set meanwhile (a chain turned off, a CCD chain's sweeps, a joint
/// limit added) stays (before, every field was written back from the
/// panel's copy, and the limit added was made `Free`).
#[test]
fn a_chain_edit_leaves_the_fields_it_did_not_change() {
    let Scene {
        mut app,
        arm,
        tentacle,
        tentacle_bones,
        ..
    } = scene();
    let app = &mut app;
    app.update();
    chain_mut(app, arm).weight = 0.5;
    chain_mut(app, tentacle).weight = 0.5;
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().enabled = false;
    app.world_mut()
        .get_mut::<CcdIk>(tentacle)
        .unwrap()
        .iterations = 7;
    let limit = IkJointLimit::new(JointLimit::hinge(Vec3::Z, -0.5, 0.5));
    app.world_mut().entity_mut(tentacle_bones[2]).insert(limit);
    app.update();
    let two_bone = app.world().get::<TwoBoneIk>(arm).unwrap();
    assert_eq!((two_bone.enabled, two_bone.weight), (false, 0.5));
    let ccd = app.world().get::<CcdIk>(tentacle).unwrap();
    assert_eq!((ccd.iterations, ccd.weight), (7, 0.5));
    assert_eq!(
        app.world().get::<IkJointLimit>(tentacle_bones[2]),
        Some(&limit)
    );
}

/// Switching a chain's solver in the panel keeps the bone that follows its
/// end (before, the CCD chain got none: a carried prop let go).
#[test]
fn a_solver_switch_keeps_the_follower() {
    let Scene { mut app, arm, .. } = scene();
    let app = &mut app;
    let prop = app.world_mut().spawn(Transform::default()).id();
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().follower = Some(prop);
    app.update();
    chain_mut(app, arm).solver = IkSolverKind::Ccd;
    app.update();
    assert_eq!(app.world().get::<CcdIk>(arm).unwrap().follower, Some(prop));
    chain_mut(app, arm).solver = IkSolverKind::Analytic;
    app.update();
    assert_eq!(
        app.world().get::<TwoBoneIk>(arm).unwrap().follower,
        Some(prop)
    );
}

/// The panel's foot height moves the legs' own heights (which the humanoid
/// set-ups give each leg) by as much (before, only the rig's, which a leg
/// with its own does not read: the slider moved nothing).
#[test]
fn the_foot_height_edit_moves_the_legs_own_heights() {
    let Scene {
        mut app, walker, ..
    } = scene();
    let app = &mut app;
    let own = [0.07, 0.09];
    {
        let mut rig = app.world_mut().get_mut::<FootPlanting>(walker).unwrap();
        for (leg, height) in rig.legs.iter_mut().zip(own) {
            leg.foot_height = Some(height);
        }
    }
    app.update();
    let mut inspector = inspector_of(app);
    let rig = inspector.rig_mut(walker, IkRigKind::FootPlanting).unwrap();
    let IkRigSettings::FootPlanting(feet) = &mut rig.settings else {
        panic!("a foot-planting row holds its settings");
    };
    feet.rig.foot_height += 0.05;
    app.update();
    let rig = app.world().get::<FootPlanting>(walker).unwrap();
    for (leg, height) in rig.legs.iter().zip(own) {
        let moved = leg.foot_height.unwrap();
        assert!(
            (moved - height - 0.05).abs() < 1e-6,
            "{moved} from {height}"
        );
    }
}

/// A rig on an unnamed entity (a glTF scene's root) is labelled by what is
/// named near it, not by its id alone.
#[test]
fn unnamed_rigs_are_labelled_by_their_named_neighbours() {
    let mut scene = scene();
    let app = &mut scene.app;
    let walker = scene.walker;
    let armature = app.world().get::<Children>(walker).unwrap()[0];
    let armature_name = app.world().get::<Name>(armature).unwrap().to_string();
    app.world_mut().entity_mut(walker).remove::<Name>();
    let holder = app.world_mut().spawn(Name::new("level")).id();
    let arm = scene.arm;
    let arm_root = app.world().get::<ChildOf>(arm).unwrap().parent();
    let arm_root = app.world().get::<ChildOf>(arm_root).unwrap().parent();
    app.world_mut().entity_mut(arm_root).insert(ChildOf(holder));
    app.world_mut().entity_mut(arm).remove::<Name>();
    app.update();
    let inspector = inspector_of(app).clone();
    let label = |entity, kind| inspector.rig(entity, kind).unwrap().label.clone();
    assert_eq!(
        label(walker, IkRigKind::FootPlanting),
        format!("{walker} above \"{armature_name}\"")
    );
    // The arm's end: the nearest named ancestor is its parent "bone1", not
    // the "level" it now hangs in.
    assert_eq!(label(arm, IkRigKind::Chain), format!("{arm} in \"bone1\""));
}

/// A value the app sets to NaN for a frame (a normalisation of nothing),
/// then mends: the mended value stays. Before, the inspector's copy, NaN,
/// never equalled itself, so it counted as an edit waiting to be applied
/// for good: every frame it wrote the NaN back over the app's value (the
/// chain stopped, said `InvalidSetting`) and every later change of the
/// app's was reverted.
#[test]
fn a_nan_the_app_mends_is_not_written_back() {
    let Scene { mut app, arm, .. } = scene();
    for _ in 0..3 {
        app.update();
    }
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().weight = f32::NAN;
    app.update();
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().weight = 0.5;
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(app.world().get::<TwoBoneIk>(arm).unwrap().weight, 0.5);
    let target = IkTarget::Position(Vec3::new(-3.0, 2.0, 1.0));
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().target = target;
    app.update();
    assert_eq!(app.world().get::<TwoBoneIk>(arm).unwrap().target, target);
    let rig = app
        .world()
        .resource::<IkInspector>()
        .rigs
        .iter()
        .find(|rig| rig.entity == arm)
        .unwrap();
    assert!(!rig.is_edited());
}

/// An edit made in the panel after the edits are applied and before the
/// rows are read again (the panel draws anywhere in `PostUpdate`), on a
/// frame the app changed another field of the same chain: the app's
/// change stays, the edit lands. Before, the row kept the edit over the
/// copy read the frame before, so the next apply wrote the app's field
/// back to its old value (a chain the app turned off was turned on).
#[test]
fn an_edit_pending_over_a_refresh_keeps_the_apps_changes() {
    #[derive(Resource)]
    struct EditWeight(Option<(Entity, f32)>);
    fn edit_in_panel(mut edit: ResMut<EditWeight>, mut inspector: ResMut<IkInspector>) {
        if let Some((entity, weight)) = edit.0.take()
            && let Some(rig) = inspector.rig_mut(entity, IkRigKind::Chain)
            && let IkRigSettings::Chain(chain) = &mut rig.settings
        {
            chain.weight = weight;
        }
    }
    let Scene { mut app, arm, .. } = scene();
    app.insert_resource(EditWeight(None)).add_systems(
        PostUpdate,
        edit_in_panel
            .after(IkSystems::Solve)
            .before(bevy::transform::TransformSystems::Propagate),
    );
    for _ in 0..2 {
        app.update();
    }
    app.world_mut().get_mut::<TwoBoneIk>(arm).unwrap().enabled = false;
    app.world_mut().resource_mut::<EditWeight>().0 = Some((arm, 0.3));
    app.update();
    app.update();
    let ik = app.world().get::<TwoBoneIk>(arm).unwrap();
    assert_eq!((ik.enabled, ik.weight), (false, 0.3));
}

/// A retarget's panel edit writes the field edited: an `enabled` the app
/// set the same frame stays (before, every field was written from the
/// panel's copy: the retarget the app turned off was turned back on).
#[test]
fn a_retarget_edit_leaves_the_fields_it_did_not_change() {
    let Scene { mut app, copy, .. } = scene();
    app.update();
    app.world_mut().get_mut::<Retarget>(copy).unwrap().enabled = false;
    {
        let mut inspector = inspector_of(&mut app);
        let rig = inspector.rig_mut(copy, IkRigKind::Retarget).unwrap();
        let IkRigSettings::Retarget(retarget) = &mut rig.settings else {
            unreachable!()
        };
        retarget.foot_contact = !retarget.foot_contact;
    }
    let foot_contact = !app
        .world()
        .get::<Retarget>(copy)
        .unwrap()
        .settings
        .foot_contact;
    app.update();
    let retarget = app.world().get::<Retarget>(copy).unwrap();
    assert_eq!(
        (retarget.enabled, retarget.settings.foot_contact),
        (false, foot_contact)
    );
}

/// A bone with a `TwoBoneIk` and a `CcdIk` (which it says is a problem,
/// `SeveralChainsOnOneBone`): each has its own row, and an edit of the CCD
/// row's weight goes to the `CcdIk`, the `TwoBoneIk` left on the bone.
/// Before, the two rows were one for the carrying of edits: the CCD row's
/// edit was taken for a switch of the two-bone chain's solver, the
/// `TwoBoneIk` removed and the `CcdIk` replaced by a new one (its own
/// target lost).
#[test]
fn two_chain_kinds_on_one_bone_are_edited_each_in_its_row() {
    let mut scene = scene();
    let app = &mut scene.app;
    let ccd_target = IkTarget::Position(Vec3::new(-2.0, 3.0, 1.0));
    app.world_mut().entity_mut(scene.arm).insert(CcdIk {
        target: ccd_target,
        chain_length: 2,
        ..default()
    });
    app.update();
    app.update();
    let mut inspector = inspector_of(app);
    let rows: Vec<IkSolverKind> = inspector
        .rigs
        .iter()
        .filter(|rig| rig.entity == scene.arm)
        .filter_map(|rig| match &rig.settings {
            IkRigSettings::Chain(read) => Some(read.solver),
            _ => None,
        })
        .collect();
    assert_eq!(rows.len(), 2, "{rows:?}");
    let ccd_row = inspector
        .rigs
        .iter_mut()
        .find(|rig| {
            rig.entity == scene.arm
                && matches!(&rig.settings, IkRigSettings::Chain(read) if read.solver == IkSolverKind::Ccd)
        })
        .unwrap();
    let IkRigSettings::Chain(settings) = &mut ccd_row.settings else {
        unreachable!()
    };
    settings.weight = 0.5;
    app.update();
    app.update();
    let world = app.world();
    assert!(
        world.get::<TwoBoneIk>(scene.arm).is_some(),
        "the TwoBoneIk is gone"
    );
    let ccd = world.get::<CcdIk>(scene.arm).unwrap();
    assert_eq!((ccd.weight, ccd.target), (0.5, ccd_target));
    assert_eq!(world.get::<TwoBoneIk>(scene.arm).unwrap().weight, 1.0);
}

/// The panel's foot height dragged down to 0 and back, on a rig whose legs
/// have heights of their own (0.05 and 0.10, the rig's 0.08): the legs'
/// heights go down with it until the lower reaches 0, where the drag stops,
/// and come back as they were. Before, the lower leg's was clamped at 0 as
/// the drag went on, and came back 3 cm higher (0.08).
#[test]
fn a_foot_height_dragged_down_and_back_keeps_the_legs_heights() {
    let mut scene = scene();
    let app = &mut scene.app;
    let walker = scene.walker;
    {
        let mut rig = app.world_mut().get_mut::<FootPlanting>(walker).unwrap();
        rig.foot_height = 0.08;
        rig.legs[0].foot_height = Some(0.05);
        rig.legs[1].foot_height = Some(0.10);
    }
    app.update();
    let drag = |app: &mut App, to: f32| {
        let mut inspector = inspector_of(app);
        let rig = inspector.rig_mut(walker, IkRigKind::FootPlanting).unwrap();
        let IkRigSettings::FootPlanting(feet) = &mut rig.settings else {
            unreachable!()
        };
        feet.rig.foot_height = to;
        app.update();
    };
    for step in (0..=8).rev() {
        drag(app, 0.01 * step as f32);
    }
    for step in 0..=8 {
        drag(app, 0.01 * step as f32);
    }
    let rig = app.world().get::<FootPlanting>(walker).unwrap();
    let legs: Vec<f32> = rig
        .legs
        .iter()
        .map(|leg| leg.foot_height.unwrap())
        .collect();
    println!("rig {}, legs {legs:?}", rig.foot_height);
    assert!(
        (legs[0] - 0.05).abs() < 1e-5 && (legs[1] - 0.10).abs() < 1e-5,
        "{legs:?}"
    );
}
