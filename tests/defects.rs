//! Defects found by trying to break it (issue 21), one scenario per test:
//! each either reaches its target within the usual tolerance or says
//! truthfully, in `problem()`, `error()` and one warning, why not.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::warnings::{capture_warnings, run, take_warnings};
use common::*;

/// A straight-ish three-joint arm along +Y with a `CcdIk` on its end, and
/// `limit` on its middle joint; returns the app, the bones and the target.
fn limited_arm(limit: IkJointLimit) -> (App, Vec<Entity>, Vec3) {
    let mut app = headless_app();
    let mut bones = arm_under(&mut app, None);
    let hand = spawn_bones(app.world_mut(), Some(bones[2]), &[Vec3::new(0.0, 0.3, 0.0)]);
    bones.extend(hand);
    let target = Vec3::new(0.45, 0.55, 0.2);
    app.world_mut().entity_mut(bones[1]).insert(limit);
    app.world_mut().entity_mut(bones[3]).insert(CcdIk {
        target: IkTarget::Position(target),
        chain_length: 3,
        iterations: 32,
        ..default()
    });
    (app, bones, target)
}

/// A joint limit with a NaN or infinite `field`: that joint turns freely,
/// the chain still reaches its target, and the problem names the joint and
/// the field, warned once. (On main at 32144e1 no joint moved, the effector
/// stayed 0.81 off, with no problem and no warning.)
fn non_finite_limit_frees_its_joint(limit: IkJointLimit, field: &str) {
    let _serial = capture_warnings();
    let (mut app, bones, target) = limited_arm(limit);
    let warnings = run(field, &mut app, 60);
    let state = app.world().get::<IkChainState>(bones[3]).unwrap();
    let reached = global_translation(&app, bones[3]).distance(target);
    println!(
        "non-finite {field}: effector {reached:.2e} from the target, error() {:.2e}",
        state.error()
    );
    assert!(
        reached < 1e-3,
        "the effector ends {reached} from the target"
    );
    assert!(
        (state.error() - reached).abs() < 1e-4,
        "error() says {}",
        state.error()
    );
    match state.problem() {
        Some(IkProblem::InvalidJointLimit {
            joint,
            field: named,
        }) => {
            assert_eq!((joint, named), (bones[1], field));
        }
        other => panic!("problem() is {other:?}"),
    }
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains(&format!("`{field}`")),
        "{}",
        warnings[0]
    );
}

#[test]
fn nan_hinge_axis_frees_its_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::hinge(Vec3::NAN, -1.0, 1.0)),
        "axis",
    );
}

#[test]
fn infinite_swing_twist_axis_frees_its_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::cone(
            Vec3::new(f32::INFINITY, 1.0, 0.0),
            0.5,
            0.5,
        )),
        "twist_axis",
    );
}

/// An axis of no length (a default left in by hand) has no direction:
/// the joint turns freely, and says so as a NaN axis does (before, it was
/// freed with no problem said).
#[test]
fn zero_length_limit_axes_free_their_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::hinge(Vec3::ZERO, -0.1, 0.1)),
        "axis",
    );
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::cone(Vec3::ZERO, 0.1, 0.1)),
        "twist_axis",
    );
    // A rest of no length is no rotation (before, the sweeps turned the
    // chain NaN: nothing written, `NonFiniteResult` said).
    non_finite_limit_frees_its_joint(
        IkJointLimit {
            rest: Some(Quat::from_xyzw(0.0, 0.0, 0.0, 0.0)),
            ..IkJointLimit::new(JointLimit::hinge(Vec3::X, -0.1, 0.1))
        },
        "rest",
    );
    // Nor is one so long its squared length overflows, which normalises
    // to zero (before, as the rest of no length did).
    non_finite_limit_frees_its_joint(
        IkJointLimit {
            rest: Some(Quat::from_xyzw(0.0, 0.0, 0.0, 2e19)),
            ..IkJointLimit::new(JointLimit::hinge(Vec3::X, -0.1, 0.1))
        },
        "rest",
    );
}

/// The hinge on [`arm_with_a_limited_end`]'s end joint.
const END_HINGE: JointLimit = JointLimit::Hinge {
    axis: Vec3::Z,
    min_angle: -0.1,
    max_angle: 0.1,
};

/// [`arm_under`] with [`END_HINGE`] on its end joint, and a target entity
/// turned a quarter turn about X (1.57 rad past the hinge).
fn arm_with_a_limited_end(app: &mut App) -> (Vec<Entity>, IkTarget) {
    let bones = arm_under(app, None);
    let target = app
        .world_mut()
        .spawn(
            Transform::from_xyz(0.3, 0.5, 0.2)
                .with_rotation(Quat::from_rotation_x(core::f32::consts::FRAC_PI_2)),
        )
        .id();
    app.world_mut()
        .entity_mut(bones[2])
        .insert(IkJointLimit::new(END_HINGE));
    (bones, IkTarget::Entity(target))
}

/// A CCD chain that takes its target's rotation keeps its end joint
/// within that joint's limit, as it keeps the others (before, the end
/// took the target's rotation whole: 1.57 rad past a hinge of 0.1, with
/// no problem said), and says the limit holds it (`EndRotationHeld`;
/// before, `problem()` was None); a target turned within the limit is
/// taken without a word.
#[test]
fn a_ccd_end_joint_takes_the_target_rotation_within_its_limit() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target) = arm_with_a_limited_end(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(CcdIk {
        target,
        chain_length: 2,
        match_target_rotation: true,
        ..default()
    });
    let warnings = run("a limited end joint", &mut app, 3);
    let local = app.world().get::<Transform>(bones[2]).unwrap().rotation;
    let violation =
        bevy_ik_rig::solvers::JointConstraint::new(Quat::IDENTITY, END_HINGE).violation(local);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    println!("the end joint's limit: violated by {violation:e} rad");
    assert!(violation < 1e-5, "violated by {violation} rad");
    assert_eq!(
        state.problem(),
        Some(IkProblem::EndRotationHeld(bones[2])),
        "{warnings:?}"
    );

    // A limit that holds nothing back (a swing and twist of half a turn):
    // the target's rotation is taken, without a word.
    let half_turn = core::f32::consts::PI;
    let everything = bevy_ik_rig::solvers::JointLimit::cone(Vec3::Y, half_turn, half_turn);
    app.world_mut()
        .entity_mut(bones[2])
        .insert(IkJointLimit::new(everything));
    run("a limit that holds nothing", &mut app, 3);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(state.problem(), None);
    let end = app
        .world()
        .get::<GlobalTransform>(bones[2])
        .unwrap()
        .rotation();
    let quarter = Quat::from_rotation_x(core::f32::consts::FRAC_PI_2);
    // (The turn between them by its sine: `angle_between`'s arccosine
    // cannot tell angles below 5e-4 apart.)
    let off = 2.0 * (end * quarter.inverse()).xyz().length();
    assert!(off < 1e-4, "{end}: {off} rad off");
}

/// A two-bone chain that takes its target's rotation turns its end joint
/// past that joint's limit, and says so, as it does for its other joints
/// (before, it said nothing); without `match_target_rotation` the end is
/// carried, and its limit left to another chain.
#[test]
fn a_two_bone_end_joint_turned_past_its_limit_says_so() {
    let _serial = capture_warnings();
    for matched in [true, false] {
        let mut app = headless_app();
        let (bones, target) = arm_with_a_limited_end(&mut app);
        app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
            target,
            match_target_rotation: matched,
            ..default()
        });
        run("a limited end joint", &mut app, 3);
        let state = app.world().get::<IkChainState>(bones[2]).unwrap();
        let said = matched.then_some(IkProblem::JointLimitIgnored(bones[2]));
        assert_eq!(state.problem(), said, "match_target_rotation {matched}");
    }
}

#[test]
fn nan_min_angle_frees_its_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::hinge(Vec3::X, f32::NAN, 1.0)),
        "min_angle",
    );
}

#[test]
fn infinite_max_angle_frees_its_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit::new(JointLimit::hinge(Vec3::X, -1.0, f32::INFINITY)),
        "max_angle",
    );
}

#[test]
fn nan_rest_rotation_frees_its_joint() {
    non_finite_limit_frees_its_joint(
        IkJointLimit {
            limit: JointLimit::hinge(Vec3::X, -1.0, 1.0),
            rest: Some(Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0)),
        },
        "rest",
    );
}

/// A retarget whose target character's bones are despawned and spawned
/// anew under the same root drives the new bones. (On main at 32144e1 the
/// new bones never moved: 0.000 rad while the source's thigh turned 0.6,
/// with no problem and no warning.)
#[test]
fn a_respawned_target_skeleton_is_driven_again() {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (standard, stocky) = (MannequinSpec::standard(), MannequinSpec::stocky());
    let source = walking_mannequin(&mut app, &standard, Vec3::ZERO);
    let target = spawn_mannequin(
        app.world_mut(),
        &stocky,
        Transform::from_xyz(1.0, 0.0, 0.0),
        &[],
    );
    // Added before the walk has moved anything: the rest poses.
    app.world_mut()
        .entity_mut(target.root)
        .insert(Retarget::from(source.root));
    run("before the respawn", &mut app, 20);

    // The target's skeleton goes, and a new one (other entities, the same
    // names) is put under the same root.
    app.world_mut().entity_mut(target.get(Bone::Hips)).despawn();
    let fresh = spawn_mannequin(app.world_mut(), &stocky, Transform::default(), &[]);
    let new_hips = fresh.get(Bone::Hips);
    app.world_mut()
        .entity_mut(new_hips)
        .insert(ChildOf(target.root));
    app.world_mut().entity_mut(fresh.root).despawn();

    let thigh = |app: &App, bone: Entity| app.world().get::<Transform>(bone).unwrap().rotation;
    let (source_thigh, new_thigh) = (source.get(Bone::UpperLegL), fresh.get(Bone::UpperLegL));
    let mut turned = (0.0f32, 0.0f32);
    let (source_start, target_start) = (thigh(&app, source_thigh), thigh(&app, new_thigh));
    let warnings = run("after the respawn", &mut app, 60);
    for _ in 0..30 {
        app.update();
        turned.0 = turned
            .0
            .max(thigh(&app, source_thigh).angle_between(source_start));
        turned.1 = turned
            .1
            .max(thigh(&app, new_thigh).angle_between(target_start));
    }
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    println!(
        "respawned target: source thigh turned up to {:.3} rad, the new target thigh {:.3} rad",
        turned.0, turned.1
    );
    assert!(turned.0 > 0.3, "the source walks: {turned:?}");
    assert!(
        turned.1 > 0.5 * turned.0,
        "the new thigh follows: {turned:?}"
    );
    assert_eq!(state.problem(), None);
    assert!(state.bones().unwrap().1.contains(&new_hips));
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A two-bone arm under `parent`; the end carries `ik`.
fn arm_under(app: &mut App, parent: Option<Entity>) -> Vec<Entity> {
    spawn_bones(
        app.world_mut(),
        parent,
        &[
            Vec3::ZERO,
            Vec3::new(0.0, 0.4, 0.02),
            Vec3::new(0.0, 0.35, -0.02),
        ],
    )
}

/// A NaN on an ancestor that is no joint is reported as such, not as the
/// root joint being gone. (On main at 32144e1: "joint <root> is gone".)
#[test]
fn a_nan_ancestor_is_named_as_an_ancestor() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let holder = app
        .world_mut()
        .spawn(Transform::from_xyz(f32::NAN, 0.0, 0.0))
        .id();
    let arm = arm_under(&mut app, Some(holder));
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.3, 0.4, 0.1)),
        ..default()
    });
    let rotations = |app: &App| local_rotations(app, &arm);
    let before = rotations(&app);
    // The NaN holder is the test's own doing: only the arm's transforms
    // are checked for finiteness here.
    let mut warnings = Vec::new();
    for _ in 0..30 {
        app.update();
    }
    warnings.extend(
        take_warnings()
            .into_iter()
            .filter(|w| w.contains("bevy_ik_rig")),
    );
    let state = app.world().get::<IkChainState>(arm[2]).unwrap();
    println!("NaN ancestor: {:?}; {warnings:?}", state.problem());
    assert_eq!(state.problem(), Some(IkProblem::BadAncestor(arm[0])));
    assert_eq!(rotations(&app), before, "the arm keeps its pose");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("an ancestor of its root joint"),
        "{}",
        warnings[0]
    );
}

/// A target that is part of its own chain (its middle joint, or a child of
/// its end) is refused with a problem, not chased. (On main at 32144e1 it
/// chased itself 0.4 per frame, silently.)
fn a_target_in_its_own_chain_is_refused(target_of: impl Fn(&mut App, &[Entity]) -> Entity) {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let arm = arm_under(&mut app, None);
    let target = target_of(&mut app, &arm);
    app.world_mut().entity_mut(arm[2]).insert(CcdIk {
        target: IkTarget::Entity(target),
        chain_length: 2,
        ..default()
    });
    let rotations = |app: &App| local_rotations(app, &arm);
    let before = rotations(&app);
    let warnings = run("target in its own chain", &mut app, 30);
    let state = app.world().get::<IkChainState>(arm[2]).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::TargetInChain(target)));
    assert_eq!(rotations(&app), before, "the chain keeps its pose");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("chase itself"), "{}", warnings[0]);
}

#[test]
fn a_target_on_the_middle_joint_is_refused() {
    a_target_in_its_own_chain_is_refused(|_, arm| arm[1]);
}

#[test]
fn a_target_below_the_end_is_refused() {
    a_target_in_its_own_chain_is_refused(|app, arm| {
        app.world_mut()
            .spawn((Transform::from_xyz(0.0, 0.1, 0.0), ChildOf(arm[2])))
            .id()
    });
}

/// A height field that answers NaN is reported (and treated as no
/// ground). (On main at 32144e1 it was treated as no ground silently.)
#[test]
fn a_nan_height_field_is_reported() {
    use bevy_ik_rig::mannequin::MannequinSpec;
    let _serial = capture_warnings();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::new(|_| f32::NAN));
    });
    let spec = MannequinSpec::standard();
    let walker = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(walker.root)
        .insert(spec.foot_planting());
    let warnings = run("NaN height field", &mut app, 30);
    let state = app.world().get::<FootPlantingState>(walker.root).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::NonFiniteGround));
    assert!(state.legs().iter().all(|leg| leg.hit.is_none()));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// The project's mannequin in its rest pose (straight legs, facing +Z)
/// planting on flat ground `height` up, its left leg first shaped by
/// `pose` (thigh, shin); returns how the left knee moved and the leg's
/// animated hip, knee and ankle.
fn planted_rest_pose(height: f32, pose: (Quat, Quat)) -> (Vec3, [Vec3; 3], [Vec3; 3]) {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(height));
    });
    let spec = MannequinSpec::standard();
    let mannequin = spawn_mannequin(app.world_mut(), &spec, Transform::default(), &[]);
    let [thigh, shin] = [Bone::UpperLegL, Bone::LowerLegL].map(|b| mannequin.get(b));
    app.world_mut()
        .get_mut::<Transform>(thigh)
        .unwrap()
        .rotation = pose.0;
    app.world_mut().get_mut::<Transform>(shin).unwrap().rotation = pose.1;
    let leg = [Bone::UpperLegL, Bone::LowerLegL, Bone::FootL].map(|b| mannequin.get(b));
    let rig = FootPlanting {
        enabled: false,
        ..spec.foot_planting()
    };
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    app.update();
    let animated = leg.map(|b| global_translation(&app, b));
    app.world_mut()
        .get_mut::<FootPlanting>(mannequin.root)
        .unwrap()
        .enabled = true;
    run("planted rest pose", &mut app, 30);
    let planted = leg.map(|b| global_translation(&app, b));
    let state = app
        .world()
        .get::<FootPlantingState>(mannequin.root)
        .unwrap();
    assert!(state.legs()[0].error < 1e-3, "{:?}", state.legs()[0]);
    (planted[1] - animated[1], animated, planted)
}

/// Straight and nearly straight legs bend their knees forward (the
/// character's forward), not sideways. (On main at 32144e1, ground 10 cm
/// up: both knees moved 0.204 m along X and none forward; 2 cm up, 0.093 m
/// sideways.)
#[test]
fn straight_legs_bend_their_knees_forward() {
    let _serial = capture_warnings();
    for (height, shin) in [(0.1, 0.0), (0.02, 0.0), (0.1, 0.01), (0.1, -0.01)] {
        let (moved, _, _) =
            planted_rest_pose(height, (Quat::IDENTITY, Quat::from_rotation_z(shin)));
        let sideways = moved.x.abs();
        let angle = Vec2::new(moved.x, moved.z)
            .angle_to(Vec2::Y)
            .abs()
            .to_degrees();
        println!(
            "ground {height} m up, shin turned {shin} rad: knee moved {moved:.4} ({angle:.1} deg from forward, {sideways:.4} m sideways)"
        );
        assert!(moved.z > 0.0 && angle < 30.0, "knee moved {moved}");
    }
}

/// A leg the animation bends sideways (a wide stance) keeps its own plane.
#[test]
fn a_leg_bent_sideways_keeps_its_plane() {
    let _serial = capture_warnings();
    let (thigh, shin) = (Quat::from_rotation_z(-0.35), Quat::from_rotation_z(0.7));
    let (moved, animated, planted) = planted_rest_pose(0.1, (thigh, shin));
    let normal = (animated[1] - animated[0])
        .cross(animated[2] - animated[0])
        .normalize();
    let off_plane = (planted[1] - planted[0]).dot(normal).abs();
    println!("sideways-bent leg: knee moved {moved:.4}, {off_plane:.2e} m off its plane");
    assert!(moved.length() > 0.01, "the knee bends further: {moved}");
    assert!(off_plane < 1e-3, "the knee leaves its plane by {off_plane}");
}

/// A chain under `parent` (scaled by `parent_scale`, turned by
/// `parent_turn`), its joint `scaled_joint` (if any) scaled by
/// `joint_scale`, solving toward a target its own geometry can reach (the
/// end's place with the joints turned by a known pose); returns the
/// measured distance from the end to the target, `error()` and the
/// problem.
fn scaled_chain(
    parent_scale: Vec3,
    parent_turn: Quat,
    scaled_joint: Option<(usize, Vec3)>,
    ccd: bool,
) -> (f32, f32, Option<IkProblem>, Vec<Entity>) {
    let mut app = headless_app();
    let parent = app
        .world_mut()
        .spawn(
            Transform::from_xyz(0.2, 0.1, -0.3)
                .with_rotation(parent_turn)
                .with_scale(parent_scale),
        )
        .id();
    let mut bones = vec![parent];
    bones.extend(arm_under(&mut app, Some(parent)));
    if let Some((joint, scale)) = scaled_joint {
        app.world_mut()
            .get_mut::<Transform>(bones[1 + joint])
            .unwrap()
            .scale = scale;
    }
    // Where the end goes with the root and middle joint turned: reachable.
    let turns = [
        Quat::from_euler(EulerRot::XYZ, 0.4, 0.2, 0.3),
        Quat::from_rotation_x(-0.9),
    ];
    for (bone, turn) in bones[1..3].iter().zip(turns) {
        app.world_mut()
            .get_mut::<Transform>(*bone)
            .unwrap()
            .rotation = turn;
    }
    app.update();
    let target = global_translation(&app, bones[3]);
    for bone in &bones[1..3] {
        app.world_mut()
            .get_mut::<Transform>(*bone)
            .unwrap()
            .rotation = Quat::IDENTITY;
    }
    let end = bones[3];
    let target = IkTarget::Position(target);
    if ccd {
        app.world_mut().entity_mut(end).insert(CcdIk {
            target,
            chain_length: 2,
            iterations: 32,
            ..default()
        });
    } else {
        app.world_mut().entity_mut(end).insert(TwoBoneIk {
            target,
            pole: Some(IkPole::Direction(Vec3::Z)),
            ..default()
        });
    }
    run("scaled chain", &mut app, 10);
    let IkTarget::Position(target) = target else {
        unreachable!()
    };
    let state = app.world().get::<IkChainState>(end).unwrap();
    let landed = global_translation(&app, end).distance(target);
    (landed, state.error(), state.problem(), bones)
}

/// Non-uniform and mirroring scales above and in a chain: the end lands on
/// the reachable target, or the problem names the scaled entity and
/// `error()` is the real, measured distance. (On main at 32144e1, parent
/// scale (1, 3, 1): 1.0 off; mirrored parent: 1.08; mirrored chain root
/// 0.80; root joint (1, 2, 1) 0.37; each with error() near 0, no problem.)
fn scaled_chain_lands_or_says_so(
    name: &str,
    parent_scale: Vec3,
    parent_turn: Quat,
    scaled_joint: Option<(usize, Vec3)>,
) {
    let _serial = capture_warnings();
    for ccd in [false, true] {
        let (landed, error, problem, bones) =
            scaled_chain(parent_scale, parent_turn, scaled_joint, ccd);
        let solver = if ccd { "CcdIk" } else { "TwoBoneIk" };
        println!(
            "{name}, {solver}: end {landed:.2e} from the target, error() {error:.2e}, {problem:?}"
        );
        assert!(
            (error - landed).abs() < 1e-4,
            "{name}, {solver}: error() says {error}, the end is {landed} off"
        );
        if landed > 1e-3 {
            let scaled = match scaled_joint {
                Some((joint, _)) => bones[1 + joint],
                None => bones[0],
            };
            assert_eq!(
                problem,
                Some(IkProblem::ScaledJoint(scaled)),
                "{name}, {solver}"
            );
        } else {
            assert!(
                matches!(problem, None | Some(IkProblem::ScaledJoint(_))),
                "{name}, {solver}: {problem:?}"
            );
        }
    }
}

#[test]
fn a_parent_scaled_non_uniformly() {
    scaled_chain_lands_or_says_so(
        "parent (1, 3, 1)",
        Vec3::new(1.0, 3.0, 1.0),
        Quat::IDENTITY,
        None,
    );
}

#[test]
fn a_mirrored_parent() {
    scaled_chain_lands_or_says_so(
        "parent (-1, 1, 1)",
        Vec3::new(-1.0, 1.0, 1.0),
        Quat::IDENTITY,
        None,
    );
}

#[test]
fn a_mirrored_and_rotated_parent() {
    scaled_chain_lands_or_says_so(
        "parent (-1, 1, 1), turned",
        Vec3::new(-1.0, 1.0, 1.0),
        Quat::from_rotation_y(0.8),
        None,
    );
}

#[test]
fn a_mirrored_chain_root() {
    scaled_chain_lands_or_says_so(
        "root joint (-1, 1, 1)",
        Vec3::ONE,
        Quat::IDENTITY,
        Some((0, Vec3::new(-1.0, 1.0, 1.0))),
    );
}

#[test]
fn a_root_joint_scaled_non_uniformly() {
    scaled_chain_lands_or_says_so(
        "root joint (1, 2, 1)",
        Vec3::ONE,
        Quat::IDENTITY,
        Some((0, Vec3::new(1.0, 2.0, 1.0))),
    );
}

#[test]
fn uniform_negative_scale_still_lands() {
    scaled_chain_lands_or_says_so("parent -2", Vec3::splat(-2.0), Quat::IDENTITY, None);
}

/// Each different problem warns once, not each kind once for a chain's
/// whole life: a second despawned target, later, warns again (on main at
/// 32144e1 it was silent, though `problem()` named the new target).
#[test]
fn a_second_despawned_target_warns_again() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let arm = arm_under(&mut app, None);
    let first = app
        .world_mut()
        .spawn(Transform::from_xyz(0.3, 0.4, 0.1))
        .id();
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Entity(first),
        ..default()
    });
    run("first target alive", &mut app, 5);
    app.world_mut().despawn(first);
    let warnings = run("first target despawned", &mut app, 30);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let second = app
        .world_mut()
        .spawn(Transform::from_xyz(0.2, 0.5, 0.0))
        .id();
    app.world_mut().get_mut::<TwoBoneIk>(arm[2]).unwrap().target = IkTarget::Entity(second);
    let warnings = run("second target alive", &mut app, 30);
    assert!(warnings.is_empty(), "{warnings:?}");
    app.world_mut().despawn(second);
    let warnings = run("second target despawned", &mut app, 30);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains(&second.to_string()), "{}", warnings[0]);
    let state = app.world().get::<IkChainState>(arm[2]).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::TargetMissing(second)));
}

/// A straight `CcdIk` chain of `bones` bones along +Y (0.2 each) and a
/// target at `target`; returns the chain's error and the largest angle
/// between consecutive bones after 5 frames.
fn straight_ccd_chain(bones: usize, target: Vec3) -> (f32, f32) {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let offsets: Vec<Vec3> = (0..=bones)
        .map(|index| {
            if index == 0 {
                Vec3::ZERO
            } else {
                Vec3::Y * 0.2
            }
        })
        .collect();
    let joints = spawn_bones(app.world_mut(), None, &offsets);
    app.world_mut().entity_mut(joints[bones]).insert(CcdIk {
        target: IkTarget::Position(target),
        chain_length: bones,
        ..default()
    });
    let warnings = run("straight CCD chain", &mut app, 5);
    assert!(warnings.is_empty(), "{warnings:?}");
    let positions: Vec<Vec3> = joints
        .iter()
        .map(|joint| global_translation(&app, *joint))
        .collect();
    let fold = positions
        .windows(3)
        .map(|p| (p[1] - p[0]).angle_between(p[2] - p[1]))
        .fold(0.0, f32::max);
    let state = app.world().get::<IkChainState>(joints[bones]).unwrap();
    let landed = positions[bones].distance(target);
    assert!(
        (state.error() - landed).abs() < 1e-5,
        "error() says {} where the end landed {landed} off",
        state.error()
    );
    (landed, fold)
}

/// A straight 5-bone `CcdIk` with the target on its own axis, at 0.5, 0.7
/// and -0.5 of its reach (on main at 32144e1: 0.10 off each, and at 0.7
/// the last bone folded back 180 degrees onto the one before).
#[test]
fn ccd_reaches_a_target_on_its_own_axis() {
    for fraction in [0.5, 0.7, -0.5] {
        let (error, fold) = straight_ccd_chain(5, Vec3::Y * fraction);
        println!(
            "5 bones, target at {fraction} x reach on the axis: {error:e} off, sharpest bend {fold:.2} rad"
        );
        assert!(error < 1e-4, "at {fraction} x reach: {error} off");
        assert!(
            fold < 3.0,
            "at {fraction} x reach a bone folded back ({fold} rad)"
        );
    }
}

/// A straight 2-bone `CcdIk` with the target on its middle joint (on main
/// at 32144e1 nothing moved: 0.4 off).
#[test]
fn ccd_reaches_a_target_on_its_middle_joint() {
    let (error, _) = straight_ccd_chain(2, Vec3::Y * 0.2);
    println!("2 bones, target on the middle joint: {error:e} off");
    assert!(error < 1e-4, "{error} off");
}

/// Bones 1e-7 long, below the solvers' absolute length threshold: the
/// chain is solved at its own size (on main at 32144e1 `TwoBoneIk` called
/// them zero length and only aimed, and `CcdIk` silently did nothing, 0.9
/// x reach off).
fn tiny_chain_reaches(ik: impl Bundle, end: usize) {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, Vec3::Y * 1e-7, Vec3::Y * 1e-7, Vec3::Y * 1e-7],
    );
    app.world_mut().entity_mut(bones[end]).insert(ik);
    let warnings = run("tiny chain", &mut app, 10);
    assert!(warnings.is_empty(), "{warnings:?}");
    let state = app.world().get::<IkChainState>(bones[end]).unwrap();
    assert_eq!(state.problem(), None);
    let landed = global_translation(&app, bones[end]).distance(TINY_TARGET);
    println!("tiny chain: {landed:e} off (reach 3e-7 or less)");
    assert!(landed < 1e-10, "{landed} off");
    assert!((state.error() - landed).abs() < 1e-11);
}

const TINY_TARGET: Vec3 = Vec3::new(1e-7, 1e-7, 0.0);

#[test]
fn a_ccd_chain_of_tiny_bones_reaches() {
    tiny_chain_reaches(
        CcdIk {
            target: IkTarget::Position(TINY_TARGET),
            chain_length: 3,
            tolerance: 1e-11,
            ..default()
        },
        3,
    );
}

#[test]
fn a_two_bone_chain_of_tiny_bones_reaches() {
    tiny_chain_reaches(
        TwoBoneIk {
            target: IkTarget::Position(TINY_TARGET),
            ..default()
        },
        2,
    );
}

/// An arm (`offsets`, three joints) under a parent scaled `(1, 1.3, 0.8)`,
/// a `CcdIk` (with `ccd`) or a `TwoBoneIk` on its end toward `target`,
/// run 5 frames: the app, the arm, and how far from `target` its end
/// landed.
fn squashed_arm(offsets: &[Vec3; 3], ccd: bool, target: Vec3) -> (App, Vec<Entity>, f32) {
    arm_under_scale(SQUASH, offsets, ccd, target)
}

/// The squashed arms' parent's scale.
const SQUASH: Vec3 = Vec3::new(1.0, 1.3, 0.8);

/// [`squashed_arm`] under a parent scaled by `scale`.
fn arm_under_scale(
    scale: Vec3,
    offsets: &[Vec3; 3],
    ccd: bool,
    target: Vec3,
) -> (App, Vec<Entity>, f32) {
    let mut app = headless_app();
    let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
    let arm = spawn_bones(app.world_mut(), Some(parent), offsets);
    let goal = IkTarget::Position(target);
    if ccd {
        app.world_mut().entity_mut(arm[2]).insert(CcdIk {
            target: goal,
            chain_length: 2,
            iterations: 32,
            ..default()
        });
    } else {
        app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
            target: goal,
            pole: Some(IkPole::Direction(Vec3::Z)),
            ..default()
        });
    }
    run("a squashed arm", &mut app, 5);
    let landed = global_translation(&app, arm[2]).distance(target);
    (app, arm, landed)
}

/// A chain under a parent squashed non-uniformly, its target beyond its
/// bones' reach: it says the target is out of reach (it said
/// `ScaledJoint`, blaming the scale for what no pose could do), and
/// `error()` is where its end landed.
#[test]
fn a_scaled_chain_out_of_reach_says_so() {
    let _serial = capture_warnings();
    let offsets = [
        Vec3::ZERO,
        Vec3::new(0.0, 0.4, 0.02),
        Vec3::new(0.0, 0.35, -0.02),
    ];
    let far = Vec3::new(5.0, 1.0, 0.0);
    for ccd in [false, true] {
        let (app, arm, landed) = squashed_arm(&offsets, ccd, far);
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        let (root, distance, reach) = out_of_reach(state.problem());
        assert_eq!(root, arm[0]);
        let root_position = global_translation(&app, arm[0]);
        assert!((distance - root_position.distance(far)).abs() < 1e-5);
        assert!(distance - reach > 1.0, "{distance} {reach}");
        assert!(
            (state.error() - landed).abs() < 1e-4,
            "ccd {ccd}: error() {} but landed {landed} off",
            state.error()
        );
    }
}

/// A two-bone or CCD arm of a long and a short bone (1.0 and 0.4: folded,
/// its end gets no nearer the root than 0.6), its target 0.27 from the
/// root: the end stops short of it, and the chain says so with the
/// distances (it said nothing, `problem()` None, while `error()` was
/// 0.33). A target within the span (1.0 away) is reached without a
/// word, under a squashed parent too (where the fold is measured).
#[test]
fn a_target_inside_the_fold_says_so() {
    let _serial = capture_warnings();
    let offsets = [
        Vec3::ZERO,
        Vec3::new(0.0, 1.0, 0.05),
        Vec3::new(0.0, -0.4, -0.05),
    ];
    let near = Vec3::new(0.1, 0.25, 0.0);
    let within = Vec3::new(0.6, 0.8, 0.0);
    for (ccd, squashed) in [(false, false), (true, false), (false, true), (true, true)] {
        let scale = if squashed { SQUASH } else { Vec3::ONE };
        let (app, arm, landed) = arm_under_scale(scale, &offsets, ccd, near);
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        let Some(IkProblem::TargetTooNear {
            root,
            distance,
            nearest,
        }) = state.problem()
        else {
            panic!(
                "ccd {ccd}, squashed {squashed}: {:?}, error() {}",
                state.problem(),
                state.error()
            );
        };
        assert_eq!(root, arm[0]);
        let root_position = global_translation(&app, arm[0]);
        assert!((distance - root_position.distance(near)).abs() < 1e-5);
        assert!(nearest - distance > 0.2, "{nearest} {distance}");
        assert!(
            (state.error() - landed).abs() < 1e-4 && landed > 0.2,
            "ccd {ccd}, squashed {squashed}: error() {} but landed {landed} off",
            state.error()
        );
        let (app, arm, landed) = arm_under_scale(scale, &offsets, ccd, within);
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        assert!(landed < 1e-3, "ccd {ccd}, squashed {squashed}: {landed}");
        assert_eq!(state.problem(), None, "ccd {ccd}, squashed {squashed}");
    }
}

/// A `hinge_axis` along the bones (it cannot bend the arm) under a parent
/// scaled non-uniformly: the hinge is blamed, as without the scale
/// (before, `ScaledJoint`: the scale blamed for what the hinge did).
#[test]
fn a_hinge_that_cannot_bend_is_blamed_under_a_scale_too() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let parent = app
        .world_mut()
        .spawn(Transform::from_scale(Vec3::new(1.0, 1.1, 0.9)))
        .id();
    let down = Vec3::new(0.0, -1.0, 0.0);
    let arm = spawn_bones(app.world_mut(), Some(parent), &[Vec3::ZERO, down, down]);
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.8, -0.6, 0.0)),
        hinge_axis: Some(Vec3::Y),
        ..default()
    });
    let warnings = run("a hinge along the bones, scaled", &mut app, 3);
    let state = app.world().get::<IkChainState>(arm[2]).unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::HingeCannotReach { .. })),
        "{:?}",
        state.problem()
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// A straight leg under a parent mirrored along X or Z, its pole a world
/// direction (+X, +Z, between them) or point: the knee bends toward the
/// pole, as without the mirror. (The mirror turns the solve's bend the
/// other way: the knee went to the pole's opposite side, or a quarter
/// turn off it, with `error()` 0 and no problem.)
#[test]
fn a_knee_under_a_mirror_bends_toward_a_world_pole() {
    let _serial = capture_warnings();
    for (scale, pole) in [
        (Vec3::new(-1.0, 1.0, 1.0), IkPole::Direction(Vec3::X)),
        (Vec3::new(1.0, 1.0, -1.0), IkPole::Direction(Vec3::Z)),
        (
            Vec3::new(-1.0, 1.0, 1.0),
            IkPole::Position(Vec3::new(1.0, -0.45, 0.0)),
        ),
        (
            Vec3::new(-1.0, 1.0, 1.0),
            IkPole::Direction(Vec3::new(1.0, 0.0, 1.0)),
        ),
    ] {
        let mut app = headless_app();
        let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
        let down = Vec3::new(0.0, -0.45, 0.0);
        let leg = spawn_bones(app.world_mut(), Some(parent), &[Vec3::ZERO, down, down]);
        let target = Vec3::new(0.0, -0.7, 0.0);
        app.world_mut().entity_mut(leg[2]).insert(TwoBoneIk {
            target: IkTarget::Position(target),
            pole: Some(pole),
            ..default()
        });
        run("a mirrored leg", &mut app, 3);
        let state = app.world().get::<IkChainState>(leg[2]).unwrap();
        let toward = match pole {
            IkPole::Direction(direction) => direction,
            IkPole::Position(position) => position.with_y(0.0),
            _ => unreachable!(),
        };
        let knee = global_translation(&app, leg[1]);
        assert!(
            global_translation(&app, leg[2]).distance(target) < 1e-3,
            "{scale} {pole:?}"
        );
        assert_eq!(state.problem(), None, "{scale} {pole:?}");
        // (Straight down: the knee's offset from the line is across Y.)
        let off = knee.with_y(0.0).angle_between(toward.normalize());
        assert!(
            off < 1e-3,
            "{scale} {pole:?}: knee at {knee}, {off} rad off"
        );
    }
}

/// An arm with `soft_reach` reaching for a target near full extension:
/// it stops short by the same, under a parent scaled a hair off uniform
/// (the chain corrected for the scale) as under none. Before, the
/// correction took the soft stop for the scale's error and pushed the
/// hand onto the target: the knee snapped straight, as without soft reach.
#[test]
fn soft_reach_holds_under_a_scale() {
    let _serial = capture_warnings();
    let down = Vec3::new(0.0, -1.0, 0.0);
    let short = [Vec3::ONE, Vec3::new(1.0, 1.001, 1.0)].map(|scale| {
        let mut app = headless_app();
        let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
        let arm = spawn_bones(
            app.world_mut(),
            Some(parent),
            &[Vec3::ZERO, down + Vec3::Z * 0.1, down - Vec3::Z * 0.1],
        );
        let target = Vec3::new(0.3, -1.98, 0.0);
        app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
            target: IkTarget::Position(target),
            soft_reach: 0.05,
            ..default()
        });
        run("soft reach", &mut app, 3);
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        let landed = global_translation(&app, arm[2]).distance(target);
        assert!((state.error() - landed).abs() < 1e-4, "{scale}");
        assert_eq!(state.problem(), None, "{scale}");
        landed
    });
    println!(
        "soft reach stops {:.4} short unscaled, {:.4} scaled",
        short[0], short[1]
    );
    assert!(short[0] > 1e-3, "{short:?}");
    assert!((short[0] - short[1]).abs() < 0.1 * short[0], "{short:?}");
}

/// An arm along a squashed axis of its parent (scale 0.8 along its bones,
/// 1.3 across): a target 0.85 away, beyond the 0.6 the arm reaches as
/// posed but within the 0.975 it reaches turned along the stretched axis.
/// The solver, which knows the 0.6, stretched the arm straight toward it
/// and its corrections had no slope there: it ended 0.12 off, blaming the
/// scale. Now the correction aims inside the solver's reach first and the
/// hand gets there.
#[test]
fn a_squashed_arm_reaches_what_it_can_turned_along_the_stretch() {
    let _serial = capture_warnings();
    let offsets = [
        Vec3::ZERO,
        Vec3::new(0.02, 0.0, 0.4),
        Vec3::new(-0.02, 0.0, 0.35),
    ];
    for ccd in [false, true] {
        let (app, arm, landed) = squashed_arm(&offsets, ccd, Vec3::new(0.0, 0.85, 0.1));
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        assert!((state.error() - landed).abs() < 1e-4);
        assert!(
            landed < 1e-3,
            "ccd {ccd}: {landed} off ({:?})",
            state.problem()
        );
        assert_eq!(state.problem(), None, "ccd {ccd}");
    }
}

/// Two 1 m bones hanging straight down from a root joint at `at`: the
/// root, the elbow and the end.
fn hanging_arm(app: &mut App, at: Vec3) -> Vec<Entity> {
    let down = Vec3::new(0.0, -1.0, 0.0);
    spawn_bones(app.world_mut(), None, &[at, down, down])
}

/// [`hanging_arm`] at the origin with a hinge of +-0.05 rad on its elbow,
/// and a target that needs the elbow at a right angle; the bones, the
/// target, the limit and a `CcdIk` for the arm that keeps to it.
fn arm_with_a_tight_elbow(app: &mut App) -> (Vec<Entity>, Vec3, IkJointLimit, CcdIk) {
    use bevy_ik_rig::solvers::JointLimit;
    let bones = hanging_arm(app, Vec3::ZERO);
    let target = Vec3::new(0.0, -1.0, 1.0);
    let limit = IkJointLimit::new(JointLimit::hinge(Vec3::X, -0.05, 0.05));
    app.world_mut().entity_mut(bones[1]).insert(limit);
    let ccd = CcdIk {
        target: IkTarget::Position(target),
        chain_length: 2,
        iterations: 32,
        ..default()
    };
    (bones, target, limit, ccd)
}

/// An `IkJointLimit` taken off a CCD joint frees it that frame, and one
/// put back holds again (before, the joint kept its old limit after the
/// component was removed, the chain stopping short of a target it could
/// reach, with no problem and no warning).
#[test]
fn a_joint_limit_taken_off_frees_its_joint() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, limit, ccd) = arm_with_a_tight_elbow(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    let error = |app: &App| app.world().get::<IkChainState>(bones[2]).unwrap().error();
    run("limited", &mut app, 30);
    let held = reached(&app);
    assert!(held > 0.05, "the limit holds the arm back: {held}");
    assert!((error(&app) - held).abs() < 1e-4);

    app.world_mut()
        .entity_mut(bones[1])
        .remove::<IkJointLimit>();
    let warnings = run("limit taken off", &mut app, 1);
    println!(
        "held back {held:.3}, then {:.2e} from the target",
        reached(&app)
    );
    assert!(reached(&app) < 1e-3, "{}", reached(&app));
    assert!((error(&app) - reached(&app)).abs() < 1e-4);
    assert!(warnings.is_empty(), "{warnings:?}");

    app.world_mut().entity_mut(bones[1]).insert(limit);
    run("limit put back", &mut app, 30);
    assert!(
        (reached(&app) - held).abs() < 1e-3,
        "{} against {held}",
        reached(&app)
    );
}

/// [`arm_with_a_tight_elbow`], its limit kept aside (not on the elbow).
fn arm_with_its_elbow_limit_off(app: &mut App) -> (Vec<Entity>, Vec3, IkJointLimit, CcdIk) {
    let arm = arm_with_a_tight_elbow(app);
    app.world_mut()
        .entity_mut(arm.0[1])
        .remove::<IkJointLimit>();
    arm
}

/// A limit put on a CCD joint while the chain's end is disabled (Bevy's
/// `Disabled`: left out of every query, the IK's too) holds once it is
/// enabled again. (Before, the chain's joints were found unchanged when it
/// came back, the limit's insertion long read and gone: the elbow 1.5 rad
/// past it, the arm reaching, no problem.)
#[test]
fn a_limit_put_on_while_a_chain_is_disabled_holds_when_it_is_enabled() {
    use bevy::ecs::entity_disabling::Disabled;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, limit, ccd) = arm_with_its_elbow_limit_off(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    run("free", &mut app, 10);
    assert!(reached(&app) < 1e-3, "{}", reached(&app));
    app.world_mut().entity_mut(bones[2]).insert(Disabled);
    app.world_mut().entity_mut(bones[1]).insert(limit);
    run("disabled", &mut app, 2);
    app.world_mut().entity_mut(bones[2]).remove::<Disabled>();
    run("enabled", &mut app, 30);
    assert!(
        reached(&app) > 0.05,
        "the limit does not hold: {}",
        reached(&app)
    );
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert!(
        matches!(
            state.problem(),
            Some(IkProblem::TargetNotReached { limited: true, .. })
        ),
        "{:?}",
        state.problem()
    );
}

/// A setting mended while a chain's end is disabled is taken when it is
/// enabled again. (Before, the chain kept saying `InvalidSetting`, never
/// solved, until the component was touched again.)
#[test]
fn a_setting_mended_while_a_chain_is_disabled_is_taken_when_it_is_enabled() {
    use bevy::ecs::entity_disabling::Disabled;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, _, ccd) = arm_with_its_elbow_limit_off(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(CcdIk {
        tolerance: f32::NAN,
        ..ccd
    });
    run("a NaN tolerance", &mut app, 2);
    let problem = |app: &App| app.world().get::<IkChainState>(bones[2]).unwrap().problem();
    assert!(matches!(problem(&app), Some(IkProblem::InvalidSetting(_))));
    app.world_mut().entity_mut(bones[2]).insert(Disabled);
    run("disabled", &mut app, 1);
    app.world_mut()
        .entity_mut(bones[2])
        .get_mut::<CcdIk>()
        .unwrap()
        .tolerance = 1e-4;
    run("mended", &mut app, 1);
    app.world_mut().entity_mut(bones[2]).remove::<Disabled>();
    run("enabled", &mut app, 5);
    assert_eq!(problem(&app), None);
    let reached = global_translation(&app, bones[2]).distance(target);
    assert!(reached < 1e-3, "{reached}");
}

/// A CCD chain that stops short of a target within its reach says why:
/// its joint limits hold it ([`arm_with_a_tight_elbow`]), or its sweeps
/// ran out (one sweep, no extrapolation, on a six-joint chain). Before,
/// `problem()` was None though `error()` was above 0.05. The same arm
/// with plenty of sweeps and no limit reaches, and says nothing.
#[test]
fn a_ccd_chain_that_stops_short_says_why() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, _, _, ccd) = arm_with_a_tight_elbow(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    run("held by its limit", &mut app, 5);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert!(state.error() > 0.05, "{}", state.error());
    assert!(
        matches!(
            state.problem(),
            Some(IkProblem::TargetNotReached { limited: true, .. })
        ),
        "{:?}",
        state.problem()
    );

    let mut app = headless_app();
    let step = Vec3::new(0.0, 0.2, 0.03);
    let arm = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, step, step, step, step, step, step],
    );
    let far_round = Vec3::new(0.6, 0.2, 0.3);
    app.world_mut().entity_mut(arm[6]).insert(CcdIk {
        target: IkTarget::Position(far_round),
        chain_length: 6,
        iterations: 1,
        accelerate: false,
        ..default()
    });
    run("one sweep", &mut app, 5);
    let state = app.world().get::<IkChainState>(arm[6]).unwrap();
    assert!(state.error() > 0.01, "{}", state.error());
    assert_eq!(
        state.problem(),
        Some(IkProblem::TargetNotReached {
            sweeps: 1,
            limited: false
        })
    );
    app.world_mut().get_mut::<CcdIk>(arm[6]).unwrap().iterations = 64;
    run("sweeps enough", &mut app, 5);
    let state = app.world().get::<IkChainState>(arm[6]).unwrap();
    assert!(
        global_translation(&app, arm[6]).distance(far_round) < 1e-3,
        "{}",
        state.error()
    );
    assert_eq!(state.problem(), None);

    // Just beyond the reach of two 1 m bones (by 1e-4, less than the
    // 2e-4 a target must be out by to be called out of reach): the arm
    // stretches straight, as near as it gets, and that is no sweep's
    // fault (a first try said `TargetNotReached`).
    let mut app = headless_app();
    let arm = hanging_arm(&mut app, Vec3::ZERO);
    let beyond = Vec3::new(0.0, -1.2, 1.6) * (2.0001 / 2.0);
    app.world_mut().entity_mut(arm[2]).insert(CcdIk {
        target: IkTarget::Position(beyond),
        chain_length: 2,
        iterations: 64,
        ..default()
    });
    run("just beyond the reach", &mut app, 5);
    let state = app.world().get::<IkChainState>(arm[2]).unwrap();
    assert!(state.error() > 1e-4 * 0.9, "{}", state.error());
    assert_eq!(state.problem(), None, "error() {}", state.error());
}

/// An `IkJointLimit`'s own `rest` taken off (`Some` to `None`) measures
/// the limit from the joint's rotation when its chain found it, as a limit
/// that never had one is (before, it kept measuring from the rest taken
/// off: the arm reached a target its limit holds it back from, with
/// `error()` about 0 and no problem).
#[test]
fn a_joint_limit_rest_taken_off_measures_from_the_found_rotation() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, limit, ccd) = arm_with_a_tight_elbow(&mut app);
    // Bent a right angle toward the target: the limit allows reaching it.
    let bent = Quat::from_rotation_x(-core::f32::consts::FRAC_PI_2);
    app.world_mut().entity_mut(bones[1]).insert(IkJointLimit {
        rest: Some(bent),
        ..limit
    });
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    let rest = |app: &App| {
        app.world()
            .get::<IkChainState>(bones[2])
            .unwrap()
            .constraints()[1]
            .rest
    };
    run("measured from a bent rest", &mut app, 30);
    assert!(reached(&app) < 1e-3, "{}", reached(&app));
    assert_eq!(rest(&app), bent);

    app.world_mut()
        .get_mut::<IkJointLimit>(bones[1])
        .unwrap()
        .rest = None;
    run("the rest taken off", &mut app, 30);
    assert_eq!(rest(&app), Quat::IDENTITY);
    assert!(reached(&app) > 0.05, "not held back: {}", reached(&app));
}

/// Bones along `offsets` under a parent scaled `scale`, a hinge of 0.05
/// rad either way about X on joint `limited`, `ccd` on the last bone: after
/// 10 frames it says it stopped short, its limits blamed or not (`blamed`).
fn ccd_stops_short(scale: Vec3, offsets: &[Vec3], limited: usize, ccd: CcdIk, blamed: bool) {
    use bevy_ik_rig::solvers::JointLimit;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
    let bones = spawn_bones(app.world_mut(), Some(parent), offsets);
    app.world_mut()
        .entity_mut(bones[limited])
        .insert(IkJointLimit::new(JointLimit::hinge(Vec3::X, -0.05, 0.05)));
    let end = *bones.last().unwrap();
    app.world_mut().entity_mut(end).insert(ccd);
    run("a limited chain", &mut app, 10);
    let problem = app.world().get::<IkChainState>(end).unwrap().problem();
    assert!(
        matches!(
            problem,
            Some(IkProblem::TargetNotReached { limited, .. }) if limited == blamed
        ),
        "{problem:?}"
    );
}

/// The tight elbow under a parent stretched along Y (a non-uniform scale,
/// which the chain is corrected for): the limit holding the arm back is
/// said as without the scale. Before, the scale was blamed
/// (`ScaledJoint`), for what the limit did.
#[test]
fn a_limit_holding_a_scaled_chain_back_is_said_as_the_limit() {
    let down = Vec3::new(0.0, -1.0, 0.0);
    let ccd = CcdIk {
        target: IkTarget::Position(Vec3::new(0.0, -1.0, 1.0)),
        chain_length: 2,
        iterations: 32,
        ..default()
    };
    ccd_stops_short(
        Vec3::new(1.0, 1.2, 1.0),
        &[Vec3::ZERO, down, down],
        1,
        ccd,
        true,
    );
}

/// A `CcdIk` whose only limit is on its end joint (which turns but is
/// not placed), its sweeps run out: no limit holds its end, so none is
/// blamed (`limited` false). Before, every limit counted.
#[test]
fn a_limit_on_the_end_joint_alone_is_not_blamed_for_the_reach() {
    let down = Vec3::new(0.0, -1.0, 0.0);
    let ccd = CcdIk {
        target: IkTarget::Position(Vec3::new(0.0, -0.5, 2.0)),
        chain_length: 3,
        iterations: 1,
        accelerate: false,
        ..default()
    };
    ccd_stops_short(Vec3::ONE, &[Vec3::ZERO, down, down, down], 3, ccd, false);
}

/// The chain ending at `end` stops short of `target` (more than 5 cm), and
/// says its limits may hold it there.
fn held_back_by_a_limit(app: &App, end: Entity, target: Vec3, case: &str) {
    let held = global_translation(app, end).distance(target);
    assert!(held > 0.05, "{case}: not held back: {held}");
    let problem = app.world().get::<IkChainState>(end).unwrap().problem();
    assert!(
        matches!(
            problem,
            Some(IkProblem::TargetNotReached { limited: true, .. })
        ),
        "{case}: {problem:?}"
    );
}

/// A joint limit put on while its `CcdIk` is taken off holds once the
/// chain is put back, and one taken off meanwhile frees its joint (before,
/// the limits were read as they were when the chain was taken off: the
/// arm turned past the new limit, 1e-4 from its target and no problem
/// said, or stopped short of it for a limit no longer there).
#[test]
fn a_joint_limit_edited_while_the_chain_is_taken_off_holds_when_it_is_back() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, limit, ccd) = arm_with_its_elbow_limit_off(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(ccd.clone());
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    let problem = |app: &App| app.world().get::<IkChainState>(bones[2]).unwrap().problem();
    run("free", &mut app, 10);
    assert!(reached(&app) < 1e-3, "{}", reached(&app));

    app.world_mut().entity_mut(bones[2]).remove::<CcdIk>();
    run("taken off", &mut app, 1);
    app.world_mut().entity_mut(bones[1]).insert(limit);
    run("a limit put on meanwhile", &mut app, 2);
    app.world_mut().entity_mut(bones[2]).insert(ccd.clone());
    run("put back", &mut app, 10);
    held_back_by_a_limit(&app, bones[2], target, "the new limit");

    app.world_mut().entity_mut(bones[2]).remove::<CcdIk>();
    run("taken off again", &mut app, 1);
    app.world_mut()
        .entity_mut(bones[1])
        .remove::<IkJointLimit>();
    run("the limit taken off meanwhile", &mut app, 2);
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    run("put back again", &mut app, 10);
    assert!(reached(&app) < 1e-3, "{}", reached(&app));
    assert_eq!(problem(&app), None);
}

/// A joint limit edited on a frame the chain cannot be solved (too long
/// while its elbow is off its shoulder) holds once the chain is whole
/// again (before, the edit was read on that frame and lost: the old limit
/// kept holding the arm back, with no problem).
#[test]
fn a_joint_limit_edited_while_the_chain_is_broken_holds_once_it_is_whole() {
    use bevy_ik_rig::solvers::JointLimit;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, _, ccd) = arm_with_a_tight_elbow(&mut app);
    app.world_mut().entity_mut(bones[2]).insert(ccd);
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    run("a tight elbow", &mut app, 10);
    assert!(reached(&app) > 0.05, "held back: {}", reached(&app));

    // The elbow taken off the shoulder, and its limit freed, on one frame.
    app.world_mut().entity_mut(bones[1]).remove::<ChildOf>();
    app.world_mut()
        .entity_mut(bones[1])
        .insert(IkJointLimit::new(JointLimit::Free));
    run("the elbow off its shoulder", &mut app, 1);
    let problem = app.world().get::<IkChainState>(bones[2]).unwrap().problem();
    assert!(
        matches!(problem, Some(IkProblem::ChainTooLong { .. })),
        "{problem:?}"
    );
    app.world_mut()
        .entity_mut(bones[1])
        .insert(ChildOf(bones[0]));
    run("the elbow back on, free", &mut app, 10);
    assert!(reached(&app) < 1e-3, "{}", reached(&app));
}

/// A chain switched from one kind to another on the same bones (as the
/// tuning panel's solver switch does: the old component removed, the new
/// one inserted) reads the joint limits the new kind's way: a two-bone
/// chain that becomes a CCD chain keeps to its elbow's limit, and back
/// again it says the limit is ignored (before, the joints and their
/// constraints were kept from the kind that found them: the CCD chain
/// turned past the limit while saying it was ignored, and a CCD chain
/// made two-bone turned past it with no problem).
#[test]
fn a_chain_switched_to_another_kind_reads_its_limits_again() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, target, _, ccd) = arm_with_a_tight_elbow(&mut app);
    let two_bone = TwoBoneIk {
        target: IkTarget::Position(target),
        ..default()
    };
    let reached = |app: &App| global_translation(app, bones[2]).distance(target);
    let problem = |app: &App| app.world().get::<IkChainState>(bones[2]).unwrap().problem();
    let ignored = Some(IkProblem::JointLimitIgnored(bones[1]));
    app.world_mut()
        .entity_mut(bones[2])
        .insert(two_bone.clone());
    let warnings = run("two-bone", &mut app, 3);
    assert!(reached(&app) < 1e-4, "{}", reached(&app));
    assert_eq!(problem(&app), ignored);
    assert_eq!(warnings.len(), 1, "{warnings:?}");

    // Switched as the panel switches solvers.
    app.world_mut()
        .entity_mut(bones[2])
        .remove::<TwoBoneIk>()
        .insert(ccd);
    run("switched to CCD", &mut app, 10);
    held_back_by_a_limit(&app, bones[2], target, "switched to CCD");

    app.world_mut()
        .entity_mut(bones[2])
        .remove::<CcdIk>()
        .insert(two_bone);
    // (Warned once per chain already.)
    run("switched back to two-bone", &mut app, 3);
    assert!(reached(&app) < 1e-4, "{}", reached(&app));
    assert_eq!(problem(&app), ignored);
}

/// Where each chain's end is against its target, measured on the
/// propagated pose: the end joint's distance, or an aim's ray's miss.
fn measured_miss(app: &App, end: Entity, target: Vec3, aimed: bool) -> f32 {
    let pose = app.world().get::<GlobalTransform>(end).unwrap();
    if !aimed {
        return pose.translation().distance(target);
    }
    let ray = pose.rotation() * Vec3::Z;
    let offset = target - pose.translation();
    (offset - ray * offset.dot(ray).max(0.0)).length()
}

/// Chains of each kind (a `CcdIk` with `warm_start`), disabled and then
/// at weight 0: `error()` says where the animated pose leaves the end,
/// not where the last solve put it (before, it kept saying about 0 with
/// the end 1.4 m off, a turned-off aim 3 m off its ray).
#[test]
fn a_chain_turned_off_says_where_its_end_is() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let two_bone = hanging_arm(&mut app, Vec3::ZERO);
    let ccd = hanging_arm(&mut app, Vec3::new(-5.0, 0.0, 0.0));
    let aimed = spawn_bones(app.world_mut(), None, &[Vec3::new(5.0, 0.0, 0.0), Vec3::Y]);
    let targets = [
        Vec3::new(0.0, -1.0, 1.0),
        Vec3::new(-5.0, -1.0, 1.0),
        Vec3::new(8.0, 1.0, 3.0),
    ];
    let ends = [two_bone[2], ccd[2], aimed[1]];
    let world = app.world_mut();
    world.entity_mut(ends[0]).insert(TwoBoneIk {
        target: IkTarget::Position(targets[0]),
        ..default()
    });
    world.entity_mut(ends[1]).insert(CcdIk {
        target: IkTarget::Position(targets[1]),
        chain_length: 2,
        warm_start: true,
        ..default()
    });
    world.entity_mut(ends[2]).insert(AimIk {
        target: IkTarget::Position(targets[2]),
        ..default()
    });
    let check = |app: &App, on: bool| {
        for (index, (end, target)) in ends.into_iter().zip(targets).enumerate() {
            let state = app.world().get::<IkChainState>(end).unwrap();
            let miss = measured_miss(app, end, target, index == 2);
            assert!(
                (state.error() - miss).abs() < 1e-4,
                "chain {index}: error() {} but the end misses by {miss}",
                state.error()
            );
            assert_eq!(miss < 1e-3, on, "chain {index} misses by {miss}");
            assert_eq!(state.problem(), None);
        }
    };
    // Every chain's `enabled` and `weight`.
    let switch = |app: &mut App, enabled: bool, weight: f32| {
        let world = app.world_mut();
        let mut two_bone = world.get_mut::<TwoBoneIk>(ends[0]).unwrap();
        (two_bone.enabled, two_bone.weight) = (enabled, weight);
        let mut ccd = world.get_mut::<CcdIk>(ends[1]).unwrap();
        (ccd.enabled, ccd.weight) = (enabled, weight);
        let mut aim = world.get_mut::<AimIk>(ends[2]).unwrap();
        (aim.enabled, aim.weight) = (enabled, weight);
    };
    run("on", &mut app, 3);
    check(&app, true);
    switch(&mut app, false, 1.0);
    // (The first frame off: a warm start's turns are not taken.)
    run("disabled", &mut app, 1);
    check(&app, false);
    switch(&mut app, true, 1.0);
    run("on again", &mut app, 2);
    check(&app, true);
    switch(&mut app, true, 0.0);
    let warnings = run("weight 0", &mut app, 2);
    check(&app, false);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A head (at 1.2 m, `aim` on it) on a two-joint spine whose `CcdIk`
/// reaches for a point beside it, carrying the head (an aim is set up
/// before the spine is solved); the head.
fn head_on_a_turning_spine(app: &mut App, aim: AimIk) -> Entity {
    let spine = spawn_bones(app.world_mut(), None, &[Vec3::ZERO, Vec3::Y, Vec3::Y]);
    let head = spawn_bones(app.world_mut(), Some(spine[1]), &[Vec3::Y * 0.2])[0];
    let world = app.world_mut();
    world.entity_mut(spine[2]).insert(CcdIk {
        target: IkTarget::Position(Vec3::new(1.0, 1.0, 0.0)),
        chain_length: 2,
        ..default()
    });
    world.entity_mut(head).insert(aim);
    head
}

/// A chain that is off, on a head that a spine chain turns: its
/// `error()` is where the spine's turn leaves its ray (an aim is set up
/// before the spine is solved), measured after every chain was written,
/// and no chain is said to have moved it (it was not solved).
#[test]
fn a_chain_turned_off_on_a_moving_spine_says_where_its_end_is() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let target = Vec3::new(0.5, 1.8, 2.0);
    let head = head_on_a_turning_spine(
        &mut app,
        AimIk {
            target: IkTarget::Position(target),
            enabled: false,
            ..default()
        },
    );
    let warnings = run("spine on, head off", &mut app, 3);
    let state = app.world().get::<IkChainState>(head).unwrap();
    let miss = measured_miss(&app, head, target, true);
    assert!(
        (state.error() - miss).abs() < 1e-4,
        "error() {} but the ray misses by {miss}",
        state.error()
    );
    assert_eq!(state.problem(), None);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// An aim stopped by its target sitting on its eye, on a head that a spine
/// chain turns: it wrote nothing, so its `error()` stays infinite after
/// the moved-chain pass (which measured it anyway, as if it had aimed).
#[test]
fn a_stopped_aim_on_a_moving_spine_measures_nothing() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let aim_at_the_eye = AimIk {
        target: IkTarget::Position(Vec3::Y * 1.2),
        ..default()
    };
    let head = head_on_a_turning_spine(&mut app, aim_at_the_eye);
    run("the target on the eye", &mut app, 3);
    let state = app.world().get::<IkChainState>(head).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::TargetAtRoot));
    assert_eq!(state.error(), f32::INFINITY);
}

/// Aim chains that move each other (before, only a reaching chain was
/// counted as moving one: each of these said `error()` about 0 and no
/// problem while its ray missed): a head aim whose neck a later aim on
/// the neck turns again; a turret aiming at a socket on a head that its
/// own aim turns in the same wave; two aims that share a chest.
#[test]
fn an_aim_that_another_aim_moves_says_so() {
    let _serial = capture_warnings();
    let aim = |target: Vec3, chain_length| AimIk {
        target: IkTarget::Position(target),
        chain_length,
        ..default()
    };
    // The chest, neck and head of a spine, each 0.2 m above the last.
    let spine = |app: &mut App| {
        spawn_bones(
            app.world_mut(),
            None,
            &[Vec3::Y, Vec3::Y * 0.2, Vec3::Y * 0.2, Vec3::Y * 0.2],
        )
    };
    // Each case: the app, the chain to check, its target, its mover.
    let nested = || {
        let mut app = headless_app();
        let bones = spine(&mut app);
        let target = Vec3::new(1.0, 1.8, 2.0);
        let world = app.world_mut();
        world.entity_mut(bones[3]).insert(aim(target, 3));
        world
            .entity_mut(bones[2])
            .insert(aim(Vec3::new(-2.0, 1.4, 1.0), 1));
        (app, bones[3], target, bones[2])
    };
    let socket_on_a_head = || {
        let mut app = headless_app();
        let bones = spine(&mut app);
        let socket = spawn_bones(app.world_mut(), Some(bones[3]), &[Vec3::Y * 0.1])[0];
        let turret = spawn_bones(app.world_mut(), None, &[Vec3::new(2.0, 1.0, 2.0)])[0];
        let world = app.world_mut();
        world
            .entity_mut(bones[3])
            .insert(aim(Vec3::new(-1.0, 2.0, 1.0), 2));
        world.entity_mut(turret).insert(AimIk {
            target: IkTarget::Entity(socket),
            ..default()
        });
        (app, turret, Vec3::NAN, bones[3])
    };
    let shared_chest = || {
        let mut app = headless_app();
        let bones = spine(&mut app);
        let arm = spawn_bones(
            app.world_mut(),
            Some(bones[1]),
            &[Vec3::X * 0.2, Vec3::X * 0.3],
        );
        let target = Vec3::new(1.0, 1.8, 2.0);
        let world = app.world_mut();
        world.entity_mut(bones[3]).insert(aim(target, 3));
        world
            .entity_mut(arm[1])
            .insert(aim(Vec3::new(2.0, 0.5, -1.0), 3));
        (app, bones[3], target, arm[1])
    };
    type Case<'a> = &'a dyn Fn() -> (App, Entity, Vec3, Entity);
    let cases: [(&str, Case); 3] = [
        ("an aim nested in another", &nested),
        ("a turret's socket on an aimed head", &socket_on_a_head),
        ("two aims on one chest", &shared_chest),
    ];
    for (what, case) in cases {
        let (mut app, end, target, mover) = case();
        let warnings = run(what, &mut app, 3);
        let target = if target.is_nan() {
            let socket = app.world().get::<AimIk>(end).unwrap().target;
            let IkTarget::Entity(socket) = socket else {
                unreachable!()
            };
            global_translation(&app, socket)
        } else {
            target
        };
        let state = app.world().get::<IkChainState>(end).unwrap();
        let miss = measured_miss(&app, end, target, true);
        assert!(miss > 0.01, "{what}: the ray was moved off, {miss}");
        assert!(
            (state.error() - miss).abs() < 1e-4,
            "{what}: error() {} against {miss}",
            state.error()
        );
        assert_eq!(
            state.problem(),
            Some(IkProblem::MovedByChain(mover)),
            "{what}"
        );
        assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");
    }
}

/// How the app turns an arm's shoulder each frame in `Update`.
#[derive(Component, Clone, Copy)]
enum Spun {
    /// `rotate_local_y(0.02)`: a turn from the pose it has.
    ByDelta,
    /// The rotation set outright, 0.02 rad more each frame.
    Outright(u32),
}

fn spin_shoulders(mut shoulders: Query<(&mut Transform, &mut Spun)>) {
    for (mut transform, mut spun) in &mut shoulders {
        match &mut *spun {
            Spun::ByDelta => transform.rotate_local_y(0.02),
            Spun::Outright(frames) => {
                *frames += 1;
                transform.rotation = Quat::from_rotation_y(0.02 * *frames as f32);
            }
        }
    }
}

/// A bone without an animation curve that the app turns by a delta in
/// `Update` (`rotate_local`) while a chain at half weight writes it: the
/// turns add up on its pose before IK, as turning it outright does, and
/// the IK does not. Before, the turn was made from last frame's IK result,
/// which so became the next frame's pre-IK pose: the half-weight arm
/// crept toward the full solve (its shoulder 0.115 rad from the outright
/// twin's on the second frame).
#[test]
fn a_bone_turned_by_a_delta_in_update_does_not_take_in_the_ik() {
    let mut app = headless_app();
    app.add_systems(Update, spin_shoulders);
    let arms = half_weight_arms(&mut app);
    app.world_mut().entity_mut(arms[0][0]).insert(Spun::ByDelta);
    app.world_mut()
        .entity_mut(arms[1][0])
        .insert(Spun::Outright(0));
    for frame in 0..60 {
        app.update();
        assert_twins(&app, &arms, 1e-4, frame);
    }
}

/// Two arms two metres apart, each with a `TwoBoneIk` at half weight
/// reaching to the same point beside it: twins.
fn half_weight_arms(app: &mut App) -> [Vec<Entity>; 2] {
    [0.0, 2.0].map(|x| {
        let root = Vec3::X * x;
        let bones = spawn_bones(
            app.world_mut(),
            None,
            &[root, Vec3::Y * 0.5, Vec3::new(0.1, 0.5, 0.0)],
        );
        app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(root + Vec3::new(0.5, 0.4, 0.3)),
            weight: 0.5,
            ..default()
        });
        bones
    })
}

/// The twins of [`half_weight_arms`] have their joints turned alike,
/// within `tolerance` radians.
fn assert_twins(app: &App, arms: &[Vec<Entity>; 2], tolerance: f32, frame: usize) {
    for joint in 0..3 {
        let [first, second] = arms
            .each_ref()
            .map(|bones| app.world().get::<Transform>(bones[joint]).unwrap().rotation);
        let apart = bevy_ik_rig::solvers::rotation_angle_between(first, second);
        assert!(
            apart < tolerance,
            "frame {frame}, joint {joint}: {apart} rad apart"
        );
    }
}

/// A half-weight arm whose bones' `PreIkPose` records the app removes
/// (all of them, on frame 10): the arm goes on from its pose before IK, as
/// its twin does, and does not creep toward the full solve. Before, the
/// bones were never claimed again, so nothing restored them and each frame
/// went half the rest of the way.
#[test]
fn removing_the_pre_ik_records_does_not_build_up_the_ik() {
    let mut app = headless_app();
    let arms = half_weight_arms(&mut app);
    for frame in 0..30 {
        if frame == 10 {
            for bone in &arms[0] {
                app.world_mut().entity_mut(*bone).remove::<PreIkPose>();
            }
        }
        app.update();
        assert_twins(&app, &arms, 1e-5, frame);
    }
    assert!(
        app.world().get::<PreIkPose>(arms[0][0]).is_some(),
        "not recorded again"
    );
}

/// As above, the records removed on a frame the arm's chain is off (both
/// twins off that frame, on again the next): the arm is recorded again
/// when its chain next writes it, and does not creep toward the full
/// solve. Before, its ledger had claimed the bones long ago and nothing
/// claimed them again: no record, each frame's half-weight blend taken
/// from the last, the arm 0.3 rad from its twin within 20 frames.
#[test]
fn records_removed_while_the_chain_is_off_are_made_again() {
    let mut app = headless_app();
    let arms = half_weight_arms(&mut app);
    let set_enabled = |app: &mut App, enabled: bool| {
        for bones in &arms {
            app.world_mut()
                .get_mut::<TwoBoneIk>(bones[2])
                .unwrap()
                .enabled = enabled;
        }
    };
    for frame in 0..30 {
        if frame == 10 {
            set_enabled(&mut app, false);
            for bone in &arms[0] {
                app.world_mut().entity_mut(*bone).remove::<PreIkPose>();
            }
        }
        if frame == 11 {
            set_enabled(&mut app, true);
        }
        app.update();
        assert_twins(&app, &arms, 1e-5, frame);
    }
    assert!(
        app.world().get::<PreIkPose>(arms[0][0]).is_some(),
        "not recorded again"
    );
}

/// An aim under a parent scaled `-1` on every axis (a uniform scale, but
/// a mirror: positions are right under it, axes point the other way from
/// the rotations'): the aim would face away from its target while its
/// ray, measured by the rotation, said it was on it (`error()` 0, no
/// problem). It is now `ScaledJoint` naming the parent, and the head keeps
/// its pose.
#[test]
fn an_aim_under_a_mirroring_scale_says_so() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (parent, head) = head_under_a_mirror(&mut app);
    app.world_mut().entity_mut(head).insert(AimIk {
        target: IkTarget::Position(Vec3::new(0.0, -1.6, -3.0)),
        ..default()
    });
    let warnings = run("mirrored", &mut app, 3);
    let state = app.world().get::<IkChainState>(head).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::ScaledJoint(parent)));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(
        app.world().get::<Transform>(head).unwrap().rotation,
        Quat::IDENTITY
    );
    // Mirrored twice is not mirrored: aimed, and the face (+Z as shown)
    // points at the target.
    let grandparent = app
        .world_mut()
        .spawn(Transform::from_scale(Vec3::splat(-1.0)))
        .id();
    app.world_mut()
        .entity_mut(parent)
        .insert(ChildOf(grandparent));
    app.world_mut().entity_mut(head).insert(AimIk {
        target: IkTarget::Position(Vec3::new(2.0, 1.6, 3.0)),
        ..default()
    });
    run("mirrored twice", &mut app, 3);
    let state = app.world().get::<IkChainState>(head).unwrap();
    assert_eq!(state.problem(), None);
    let shown = app.world().get::<GlobalTransform>(head).unwrap();
    let facing = shown.affine().matrix3 * bevy::math::Vec3A::Z;
    let toward = Vec3::new(2.0, 1.6, 3.0) - shown.translation();
    let apart = Vec3::from(facing).angle_between(toward);
    assert!(apart < 1e-3, "the face is {apart} rad off the target");
}

/// A parent scaled -1 (a mirror) and a head bone 1.6 up under it (at
/// world (0, -1.6, 0)).
fn head_under_a_mirror(app: &mut App) -> (Entity, Entity) {
    let parent = app
        .world_mut()
        .spawn(Transform::from_scale(Vec3::splat(-1.0)))
        .id();
    let head = spawn_bones(app.world_mut(), Some(parent), &[Vec3::Y * 1.6])[0];
    (parent, head)
}

/// An aim turned off (disabled, then at weight 0) under a mirroring scale:
/// `error()` measures the ray as shown, along the bone's shown axes.
/// (Before, it measured along the rotation: 0, the face pointing away
/// from a target 3 m off.) Turned on it says `ScaledJoint`, as above.
#[test]
fn an_aim_turned_off_under_a_mirror_measures_the_ray_as_shown() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (_, head) = head_under_a_mirror(&mut app);
    let target = Vec3::new(0.0, -1.6, 3.0);
    for (enabled, weight) in [(false, 1.0), (true, 0.0)] {
        app.world_mut().entity_mut(head).insert(AimIk {
            target: IkTarget::Position(target),
            enabled,
            weight,
            ..default()
        });
        let warnings = run("off under a mirror", &mut app, 3);
        assert!(warnings.is_empty(), "{warnings:?}");
        let shown = app.world().get::<GlobalTransform>(head).unwrap();
        let face = Vec3::from(shown.affine().matrix3 * bevy::math::Vec3A::Z).normalize();
        let off = target - shown.translation();
        let miss = (off - face * off.dot(face).max(0.0)).length();
        let state = app.world().get::<IkChainState>(head).unwrap();
        assert!(
            (state.error() - miss).abs() < 1e-5,
            "enabled {enabled}, weight {weight}: error() {}, the face misses by {miss}",
            state.error()
        );
        assert_eq!(state.problem(), None);
    }
}

/// An aim at a finite target so far away (1e20 m) that its squared
/// distance overflows f32: there is a direction to aim in, one or three
/// joints. Before, it was taken for a target on the eye: `TargetAtRoot`
/// and the animated pose.
#[test]
fn an_aim_at_a_far_target_faces_it() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let direction = Vec3::new(1.0, 0.0, 1.0).normalize();
    let mut ends = Vec::new();
    for (index, chain_length) in [1, 3].into_iter().enumerate() {
        let bones = spawn_bones(
            app.world_mut(),
            None,
            &[Vec3::X * index as f32, Vec3::Y * 0.5, Vec3::Y * 0.3],
        );
        let end = bones[2];
        app.world_mut().entity_mut(end).insert(AimIk {
            target: IkTarget::Position(direction * 1e20),
            chain_length,
            axis: AimAxis {
                offset: Vec3::new(0.0, 0.1, 0.05),
                ..default()
            },
            ..default()
        });
        ends.push(end);
    }
    let warnings = run("far aim", &mut app, 3);
    assert!(warnings.is_empty(), "{warnings:?}");
    for end in ends {
        let state = app.world().get::<IkChainState>(end).unwrap();
        assert_eq!(state.problem(), None);
        let facing = app.world().get::<GlobalTransform>(end).unwrap().rotation() * Vec3::Z;
        let off = facing.angle_between(direction);
        assert!(off < 1e-4, "{off} rad off");
        println!("error {} off {off}", state.error());
        // The ray's miss at 1e20 m: the angle's, no more.
        assert!(
            state.error().is_finite() && state.error() < 1e20 * 1e-6,
            "{}",
            state.error()
        );
    }
}

/// A prop under the character named like one of its bones (`hand.L` in a
/// `Props` node): `ChainsByName` cannot tell which is meant on a rig with
/// no skin to tell it, so it says so and puts the chain on neither.
/// (Before, the chain went on the prop, the first so named breadth first,
/// and turned the character's root and the `Props` node, said nothing.)
#[test]
fn a_prop_named_like_a_bone_is_not_taken_for_it() {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec};
    use bevy_ik_rig::set_up::ChainsByName;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let mannequin = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    let props = app
        .world_mut()
        .spawn((
            Name::new("Props"),
            Transform::default(),
            ChildOf(mannequin.root),
        ))
        .id();
    let prop = app
        .world_mut()
        .spawn((
            Name::new("hand.L"),
            Transform::from_xyz(0.3, 1.0, 0.0),
            ChildOf(props),
        ))
        .id();
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(ChainsByName::default().with(
            "hand.L",
            TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.4, 1.2, 0.3)),
                ..default()
            },
        ));
    let warnings = run("a prop named like a bone", &mut app, 3);
    assert!(app.world().get::<TwoBoneIk>(prop).is_none(), "on the prop");
    assert!(
        app.world()
            .get::<TwoBoneIk>(mannequin.get(Bone::HandL))
            .is_none(),
        "on the hand, with a prop named the same"
    );
    let set_up = app.world().get::<ChainsByName>(mannequin.root).unwrap();
    assert_eq!(
        set_up.problem(),
        Some(IkProblem::BoneNameTwice {
            name: "hand.L".into(),
            entities: [prop, mannequin.get(Bone::HandL)],
        })
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(
        *app.world().get::<Transform>(mannequin.root).unwrap(),
        Transform::default()
    );
    // A skin whose joints are the bones tells: the chain goes on the hand.
    app.world_mut().spawn((
        bevy::mesh::skinning::SkinnedMesh {
            inverse_bindposes: Default::default(),
            joints: mannequin.bones.clone(),
        },
        ChildOf(mannequin.root),
    ));
    // (The skin's joints are known before the set-up looks, the frame
    // the skin comes.)
    app.update();
    assert!(
        app.world()
            .get::<TwoBoneIk>(mannequin.get(Bone::HandL))
            .is_some(),
        "the chain on the skin's hand"
    );
    assert!(app.world().get::<TwoBoneIk>(prop).is_none(), "on the prop");
}

/// `PlantFeetByAnkles` on a skinned character with a prop named like an
/// ankle, both there from the first frame: the skin tells the bone, and
/// the rig is set up the first frame. (With the skin's joints read after
/// the set-ups, the first look found the name twice, and the set-up
/// waited for a change of the hierarchy that never came.)
#[test]
fn a_rig_by_ankles_beside_a_prop_named_like_one_is_set_up() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::MannequinSpec;
    use bevy_ik_rig::set_up::PlantFeetByAnkles;
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let mannequin = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    app.world_mut().spawn((
        Name::new("foot.L"),
        Transform::from_xyz(0.3, 1.0, 0.0),
        ChildOf(mannequin.root),
    ));
    app.world_mut().spawn((
        bevy::mesh::skinning::SkinnedMesh {
            inverse_bindposes: Default::default(),
            joints: mannequin.bones.clone(),
        },
        ChildOf(mannequin.root),
    ));
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantFeetByAnkles::new("hips", ["foot.L", "foot.R"]));
    let warnings = run("a prop named like an ankle", &mut app, 3);
    assert!(
        app.world().get::<FootPlanting>(mannequin.root).is_some(),
        "no rig set up: {warnings:?}"
    );
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A chain under a mirroring parent (-1, 1, 1) whose end takes its
/// target's rotation: no rotation turns a mirrored frame onto the
/// target's (one axis of it always points the other way), so the chain
/// says so, naming the mirror, where the end's axes are not the target's.
/// Before: the end's X axis pointed opposite the target's, `error()` 0,
/// no problem.
fn a_taken_rotation_under_a_mirror_is_reported(ccd: bool) {
    let mirror = Vec3::new(-1.0, 1.0, 1.0);
    let (worst, problem, [chain_parent, _]) = taken_rotation(ccd, mirror, Vec3::ONE, false);
    if worst > 1e-3 {
        assert_eq!(problem, Some(IkProblem::ScaledJoint(chain_parent)));
    }
}

/// An end taking its target's rotation where the two frames are not
/// alike: the target under a mirror, the chain or the target under a
/// non-uniform scale (1, 2, 1) (no rotation lays skewed axes on square
/// ones), each said naming the scale; and both under one mirror, which
/// is fine (the same frames) and says nothing. (Before, the target's frame
/// was not looked at: a target under a mirror had the end's axes 2.3 rad
/// off its own with no problem, both under one mirror said `ScaledJoint`
/// where the axes matched, a skewed chain's end was 0.34 rad off, no
/// problem.)
fn taken_rotations_in_frames_not_alike_are_reported(ccd: bool) {
    let mirror = Vec3::new(-1.0, 1.0, 1.0);
    let squash = Vec3::new(1.0, 2.0, 1.0);
    for (chain_scale, target_scale, shared, scale_of) in [
        (Vec3::ONE, mirror, false, 1),
        (squash, Vec3::ONE, false, 0),
        (Vec3::ONE, squash, false, 1),
    ] {
        let (worst, problem, parents) = taken_rotation(ccd, chain_scale, target_scale, shared);
        let case = format!("ccd {ccd}, chain {chain_scale}, target {target_scale}");
        assert!(worst > 1e-3, "{case}: the axes {worst} rad apart");
        assert_eq!(
            problem,
            Some(IkProblem::ScaledJoint(parents[scale_of])),
            "{case}"
        );
    }
    let (worst, problem, _) = taken_rotation(ccd, mirror, mirror, true);
    assert!(
        worst < 1e-4,
        "ccd {ccd}, one mirror: the axes {worst} rad apart"
    );
    assert_eq!(problem, None, "ccd {ccd}, one mirror");
}

/// A two-bone (or, with `ccd`, CCD) chain under a parent scaled
/// `chain_scale` reaching, end turned to it, a target at (0.3, 0.6, 0.3)
/// under a parent scaled `target_scale` (with `shared`, the chain's
/// parent): how far apart the end's axes and the target's are as shown
/// (the worst axis, radians), the chain's problem, and the two parents.
fn taken_rotation(
    ccd: bool,
    chain_scale: Vec3,
    target_scale: Vec3,
    shared: bool,
) -> (f32, Option<IkProblem>, [Entity; 2]) {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let world = app.world_mut();
    let chain_parent = world.spawn(Transform::from_scale(chain_scale)).id();
    let target_parent = if shared {
        chain_parent
    } else {
        world.spawn(Transform::from_scale(target_scale)).id()
    };
    let bones = spawn_bones(
        world,
        Some(chain_parent),
        &[
            Vec3::ZERO,
            Vec3::new(0.0, 0.5, 0.05) / chain_scale,
            Vec3::new(0.0, 0.5, -0.05) / chain_scale,
        ],
    );
    let grip = Quat::from_rotation_x(0.6) * Quat::from_rotation_y(0.4);
    let target = world
        .spawn((
            Transform::from_translation(Vec3::new(0.3, 0.6, 0.3) / target_scale)
                .with_rotation(grip),
            ChildOf(target_parent),
        ))
        .id();
    let end = bones[2];
    if ccd {
        world.entity_mut(end).insert(CcdIk {
            target: IkTarget::Entity(target),
            chain_length: 2,
            match_target_rotation: true,
            ..default()
        });
    } else {
        world.entity_mut(end).insert(TwoBoneIk {
            target: IkTarget::Entity(target),
            match_target_rotation: true,
            ..default()
        });
    }
    run("a taken rotation", &mut app, 3);
    let axes = |entity: Entity| {
        app.world()
            .get::<GlobalTransform>(entity)
            .unwrap()
            .affine()
            .matrix3
    };
    let (shown, wanted) = (axes(end), axes(target));
    let worst = [Vec3::X, Vec3::Y, Vec3::Z]
        .map(|axis| {
            let axis = bevy::math::Vec3A::from(axis);
            Vec3::from(shown * axis).angle_between(Vec3::from(wanted * axis))
        })
        .into_iter()
        .fold(0f32, f32::max);
    let state = app.world().get::<IkChainState>(end).unwrap();
    println!(
        "ccd {ccd}, chain {chain_scale}, target {target_scale}, shared {shared}: an axis {worst} rad off the target's, error() {}, {:?}",
        state.error(),
        state.problem()
    );
    // (A skewed chain's lands as close as it can, `error()` away.)
    let missed = global_translation(&app, end).distance(global_translation(&app, target));
    assert!(
        (state.error() - missed).abs() < 1e-4,
        "error() {} for {missed}",
        state.error()
    );
    assert!(
        state.error() < 1e-3 || matches!(state.problem(), Some(IkProblem::ScaledJoint(_))),
        "{}",
        state.error()
    );
    (worst, state.problem(), [chain_parent, target_parent])
}

/// [`taken_rotations_in_frames_not_alike_are_reported`] where the scale is
/// a joint's own: an elbow scaled (1, 1.5, 1) skews the hand's frame, said;
/// a target scaled (1, 2, 1) of its own has its rotation's axes, fine.
/// (Before, the elbow's skew was looked for in its own axes, which its
/// scale only lengthens: the hand's axes 0.4 rad off the grip's, no
/// problem.)
#[test]
fn a_taken_rotation_under_a_scaled_elbow_says_so_and_a_scaled_target_does_not() {
    for ccd in [false, true] {
        let _serial = capture_warnings();
        let mut app = headless_app();
        let world = app.world_mut();
        let bones = spawn_bones(
            world,
            None,
            &[
                Vec3::ZERO,
                Vec3::new(0.0, 0.5, 0.05),
                Vec3::new(0.0, 0.5, -0.05),
            ],
        );
        let grip = Quat::from_rotation_x(0.6) * Quat::from_rotation_y(0.4);
        // (The last: a target turned as its holder, stretched along its own
        // axis: its axes are its rotation's.)
        for (elbow_scale, target_scale, holder_scale, turn) in [
            (Vec3::new(1.0, 1.5, 1.0), Vec3::ONE, Vec3::ONE, grip),
            (Vec3::ONE, Vec3::new(1.0, 2.0, 1.0), Vec3::ONE, grip),
            (
                Vec3::ONE,
                Vec3::ONE,
                Vec3::new(1.0, 1.0, 2.0),
                Quat::IDENTITY,
            ),
        ] {
            let world = app.world_mut();
            world.get_mut::<Transform>(bones[1]).unwrap().scale = elbow_scale;
            let holder = world.spawn(Transform::from_scale(holder_scale)).id();
            let target = world
                .spawn((
                    Transform::from_translation(Vec3::new(0.3, 0.6, 0.3) / holder_scale)
                        .with_rotation(turn)
                        .with_scale(target_scale),
                    ChildOf(holder),
                ))
                .id();
            let ik = IkTarget::Entity(target);
            if ccd {
                world.entity_mut(bones[2]).insert(CcdIk {
                    target: ik,
                    chain_length: 2,
                    match_target_rotation: true,
                    ..default()
                });
            } else {
                world.entity_mut(bones[2]).insert(TwoBoneIk {
                    target: ik,
                    match_target_rotation: true,
                    ..default()
                });
            }
            run("a scaled elbow or target", &mut app, 3);
            let axes = |entity: Entity| {
                app.world()
                    .get::<GlobalTransform>(entity)
                    .unwrap()
                    .affine()
                    .matrix3
            };
            let (shown, wanted) = (axes(bones[2]), axes(target));
            let worst = [Vec3::X, Vec3::Y, Vec3::Z]
                .map(|axis| {
                    let axis = bevy::math::Vec3A::from(axis);
                    Vec3::from(shown * axis).angle_between(Vec3::from(wanted * axis))
                })
                .into_iter()
                .fold(0f32, f32::max);
            let problem = app.world().get::<IkChainState>(bones[2]).unwrap().problem();
            let case = format!("ccd {ccd}, elbow {elbow_scale}, target {target_scale}");
            if elbow_scale != Vec3::ONE {
                assert!(worst > 1e-3, "{case}: {worst}");
                assert_eq!(problem, Some(IkProblem::ScaledJoint(bones[1])), "{case}");
            } else {
                assert!(worst < 1e-3, "{case}: {worst}");
                assert_eq!(problem, None, "{case}");
            }
            app.world_mut().entity_mut(target).despawn();
        }
    }
}

#[test]
fn a_two_bone_end_taking_a_rotation_under_a_mirror_says_so() {
    a_taken_rotation_under_a_mirror_is_reported(false);
}

#[test]
fn a_ccd_end_taking_a_rotation_under_a_mirror_says_so() {
    a_taken_rotation_under_a_mirror_is_reported(true);
}

#[test]
fn a_two_bone_end_taking_a_rotation_in_a_frame_not_alike_says_so() {
    taken_rotations_in_frames_not_alike_are_reported(false);
}

#[test]
fn a_ccd_end_taking_a_rotation_in_a_frame_not_alike_says_so() {
    taken_rotations_in_frames_not_alike_are_reported(true);
}

/// [`a_rig_by_ankles_beside_a_prop_named_like_one_is_set_up`] with
/// `PlantHumanoidFeet`: the legs are measured from the bones foot planting
/// drives (the skin's joints), not from the prop named like the left foot
/// a metre up. Before, the prop was measured: the left foot's height 1.0
/// (it was 0.08), the legs' length taken through it, no warning.
#[test]
fn a_humanoid_rig_beside_a_prop_named_like_a_foot_measures_the_foot() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::MannequinSpec;
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let mannequin = walking_mannequin(&mut app, &MannequinSpec::standard(), Vec3::ZERO);
    let foot = mannequin.get(bevy_ik_rig::mannequin::Bone::FootL);
    let name = app.world().get::<Name>(foot).unwrap().to_string();
    app.world_mut().spawn((
        Name::new(name),
        Transform::from_xyz(0.3, 1.0, 0.0),
        ChildOf(mannequin.root),
    ));
    app.world_mut().spawn((
        bevy::mesh::skinning::SkinnedMesh {
            inverse_bindposes: Default::default(),
            joints: mannequin.bones.clone(),
        },
        ChildOf(mannequin.root),
    ));
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantHumanoidFeet::default());
    let warnings = run("a prop named like a foot", &mut app, 3);
    let rig = app
        .world()
        .get::<FootPlanting>(mannequin.root)
        .unwrap_or_else(|| panic!("no rig set up: {warnings:?}"));
    let heights: Vec<Option<f32>> = rig.legs.iter().map(|leg| leg.foot_height).collect();
    println!("foot heights {heights:?}");
    assert_eq!(heights.len(), 2);
    for height in heights {
        assert!(height.is_some_and(|h| h < 0.2), "{height:?}");
    }
}

/// `PlantHumanoidFeet` on a character whose left foot is posed NaN the
/// frame it is measured: no rig (a leg that cannot be measured), and a
/// warning that says why. Before, `max` took the NaN for nothing: the left
/// foot's height 0 (it is 0.08), the rig set up without a word.
#[test]
fn a_humanoid_rig_with_a_foot_posed_nan_is_not_set_up() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::MannequinSpec;
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let mannequin = bevy_ik_rig::mannequin::spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::standard(),
        Transform::default(),
        &[],
    );
    let foot = mannequin.get(bevy_ik_rig::mannequin::Bone::FootL);
    app.world_mut()
        .get_mut::<Transform>(foot)
        .unwrap()
        .translation
        .x = f32::NAN;
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantHumanoidFeet::default());
    // (Not `run`: it checks every `Transform` is finite.)
    for _ in 0..2 {
        app.update();
    }
    let warnings = take_warnings();
    let rig = app.world().get::<FootPlanting>(mannequin.root);
    assert!(rig.is_none(), "{:?}", rig.map(|rig| rig.legs.clone()));
    assert!(
        warnings.iter().any(|w| w.contains("finite")),
        "{warnings:?}"
    );
}

/// `PlantHumanoidFeet` on a character whose root is pitched 30 degrees
/// when it is measured (spawned on a tilted deck, its root aligned to it):
/// the feet's heights are measured in the character's own frame, along
/// its root's up. Before, along the world's: the ankles 0.069 high where
/// they stand 0.08 above the character's floor (planted 11 mm low for
/// good), no warning.
#[test]
fn a_humanoid_rig_measured_on_a_tilted_root_measures_along_its_up() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::MannequinSpec;
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let tilted = Transform::from_rotation(Quat::from_rotation_x(30f32.to_radians()));
    let mannequin = bevy_ik_rig::mannequin::spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::standard(),
        tilted,
        &[],
    );
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantHumanoidFeet::default());
    let warnings = run("a tilted root", &mut app, 2);
    let rig = app
        .world()
        .get::<FootPlanting>(mannequin.root)
        .unwrap_or_else(|| panic!("no rig: {warnings:?}"));
    let heights: Vec<Option<f32>> = rig.legs.iter().map(|leg| leg.foot_height).collect();
    println!("foot heights {heights:?}, forward {}", rig.forward);
    for height in heights {
        assert!(
            height.is_some_and(|h| (h - 0.08).abs() < 1e-4),
            "{height:?}"
        );
    }
    assert!(rig.forward.abs_diff_eq(Vec3::Z, 1e-4), "{}", rig.forward);
}

/// An unskinned character carrying a skinned rider of the same bone
/// names (its root under the carrier's chest): `ChainsByName` on the
/// carrier cannot take the rider's `hand.L` for its own because only the
/// rider's is a skin's joint (the skin is the rider's, not the carrier's);
/// it says the name is there twice. Before, the chain went on the rider's
/// hand, no warning.
#[test]
fn a_skinned_rider_s_bone_is_not_taken_for_its_carrier_s() {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
    use bevy_ik_rig::set_up::ChainsByName;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let spec = MannequinSpec::standard();
    let carrier = spawn_mannequin(app.world_mut(), &spec, Transform::default(), &[]);
    let rider = spawn_mannequin(
        app.world_mut(),
        &spec,
        Transform::from_xyz(0.0, 0.3, 0.0),
        &[],
    );
    app.world_mut()
        .entity_mut(rider.root)
        .insert(ChildOf(carrier.get(Bone::Chest)));
    app.world_mut().spawn((
        bevy::mesh::skinning::SkinnedMesh {
            inverse_bindposes: Default::default(),
            joints: rider.bones.clone(),
        },
        ChildOf(rider.root),
    ));
    app.world_mut()
        .entity_mut(carrier.root)
        .insert(ChainsByName::default().with(
            "hand.L",
            TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.4, 1.2, 0.3)),
                ..default()
            },
        ));
    let warnings = run("a skinned rider", &mut app, 3);
    assert!(
        app.world()
            .get::<TwoBoneIk>(rider.get(Bone::HandL))
            .is_none(),
        "on the rider's hand"
    );
    let set_up = app.world().get::<ChainsByName>(carrier.root).unwrap();
    assert!(
        matches!(set_up.problem(), Some(IkProblem::BoneNameTwice { .. })),
        "{:?}",
        set_up.problem()
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// A Blender-like character (its skinned mesh under the armature node)
/// with an empty named like its hand beside the armature (a target the
/// user placed and named after the bone): the skin tells the hand, and the
/// chain goes on it. (A rule that took only the nodes below the armature
/// for the skin's character called the name ambiguous here.)
#[test]
fn a_skinned_bone_beside_an_empty_of_its_name_is_taken() {
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
    use bevy_ik_rig::set_up::ChainsByName;
    let _serial = capture_warnings();
    let mut app = headless_app();
    let spec = MannequinSpec {
        armature: Transform::from_xyz(0.0, 0.01, 0.0),
        ..MannequinSpec::standard()
    };
    let mannequin = spawn_mannequin(app.world_mut(), &spec, Transform::default(), &[]);
    let armature = app
        .world()
        .get::<ChildOf>(mannequin.get(Bone::Hips))
        .unwrap()
        .parent();
    app.world_mut().spawn((
        bevy::mesh::skinning::SkinnedMesh {
            inverse_bindposes: Default::default(),
            joints: mannequin.bones.clone(),
        },
        ChildOf(armature),
    ));
    app.world_mut().spawn((
        Name::new("hand.L"),
        Transform::from_xyz(0.4, 1.2, 0.3),
        ChildOf(mannequin.root),
    ));
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(ChainsByName::default().with(
            "hand.L",
            TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.4, 1.2, 0.3)),
                ..default()
            },
        ));
    run("an empty named like the hand", &mut app, 3);
    assert!(
        app.world()
            .get::<TwoBoneIk>(mannequin.get(Bone::HandL))
            .is_some(),
        "not on the hand: {:?}",
        app.world()
            .get::<ChainsByName>(mannequin.root)
            .and_then(ChainsByName::problem)
    );
}

/// `PlantHumanoidFeet` on a character spawned at a scale of 0 and grown
/// to full size a few frames later (a spawn-in effect): measured once it
/// has a size, as a character spawned at full size is. Before, it could
/// not be measured at 0 (its legs measure 0) and waited for a change of
/// the hierarchy that never came: no rig, ever.
#[test]
fn a_humanoid_rig_spawned_at_no_size_is_set_up_once_it_grows() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::MannequinSpec;
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let mannequin = bevy_ik_rig::mannequin::spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::standard(),
        Transform::from_scale(Vec3::ZERO),
        &[],
    );
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantHumanoidFeet::default());
    for _ in 0..3 {
        app.update();
    }
    app.world_mut()
        .get_mut::<Transform>(mannequin.root)
        .unwrap()
        .scale = Vec3::ONE;
    for _ in 0..3 {
        app.update();
    }
    let rig = app
        .world()
        .get::<FootPlanting>(mannequin.root)
        .expect("a rig once the character has a size");
    let heights: Vec<Option<f32>> = rig.legs.iter().map(|leg| leg.foot_height).collect();
    for height in heights {
        assert!(
            height.is_some_and(|h| (h - 0.08).abs() < 1e-4),
            "{height:?}"
        );
    }
    take_warnings();
}

/// A headless app planting feet on flat ground at 0.
fn planting_on_flat_ground() -> App {
    use bevy_ik_rig::foot_planting::{FootPlantingPlugin, HeightField, HeightFieldGround};
    headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(0.0));
    })
}

/// A leg whose knee stands 1 mm behind its hip-ankle line (a locked,
/// over-straightened knee, or float noise on a straight rest pose), a
/// pole forward: it bends forward as the straight leg does. (Before, it
/// kept its backward bend and was turned half a turn about the line to
/// put the knee toward the pole: the foot facing backward, the thigh
/// twisted round, `error()` 0, no problem.)
#[test]
fn a_locked_knee_bends_toward_its_pole_without_a_half_turn() {
    let mut app = headless_app();
    let target = Vec3::new(0.0, 0.2, 0.1);
    let mut legs = Vec::new();
    for (index, behind) in [0.0, 0.0001, 0.001, 0.005].into_iter().enumerate() {
        let at = Vec3::new(index as f32, 1.0, 0.0);
        let leg = spawn_bones(
            app.world_mut(),
            None,
            &[
                at,
                Vec3::new(0.0, -0.5, -behind),
                Vec3::new(0.0, -0.5, behind),
            ],
        );
        app.world_mut().entity_mut(leg[2]).insert(TwoBoneIk {
            target: IkTarget::Position(target + Vec3::X * index as f32),
            pole: Some(IkPole::Direction(Vec3::Z)),
            ..default()
        });
        legs.push(leg);
    }
    for _ in 0..3 {
        app.update();
    }
    let thigh = |leg: &[Entity]| app.world().get::<Transform>(leg[0]).unwrap().rotation;
    let foot = |leg: &[Entity]| {
        app.world()
            .get::<GlobalTransform>(leg[2])
            .unwrap()
            .rotation()
    };
    for leg in &legs[1..] {
        let state = app.world().get::<IkChainState>(leg[2]).unwrap();
        assert!(state.error() < 1e-4, "{}", state.error());
        let apart = thigh(&legs[0]).angle_between(thigh(leg));
        let turned = foot(leg).angle_between(Quat::IDENTITY);
        assert!(apart < 0.1, "the thigh {apart} rad off the straight leg's");
        assert!(turned < 1.0, "the foot turned {turned} rad");
        let knee = global_translation(&app, leg[1]);
        assert!(knee.z > 0.0, "the knee bent backward: {knee}");
    }
}

/// A CCD chain with two joints at one place (a twist bone on its parent's
/// origin) still reaches through its other joints: nothing to tell, and
/// its warm start is kept. (Before, it said `ZeroLengthBone` every frame,
/// which hid its other problems, and never kept a warm start.)
#[test]
fn a_ccd_chain_with_a_bone_of_no_length_that_reaches_says_nothing() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(
        app.world_mut(),
        None,
        &[Vec3::ZERO, Vec3::Y * 0.5, Vec3::ZERO, Vec3::Y * 0.5],
    );
    let target = Vec3::new(0.4, 0.6, 0.2);
    app.world_mut().entity_mut(bones[3]).insert(CcdIk {
        target: IkTarget::Position(target),
        chain_length: 3,
        iterations: 32,
        warm_start: true,
        ..default()
    });
    let warnings = run("a bone of no length", &mut app, 30);
    let reached = global_translation(&app, bones[3]).distance(target);
    let state = app.world().get::<IkChainState>(bones[3]).unwrap();
    assert!(reached < 1e-3, "{reached}");
    assert_eq!(state.problem(), None);
    assert!(warnings.is_empty(), "{warnings:?}");
}
