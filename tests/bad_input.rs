//! Bad input through the ECS (issue 2, test 8): no panic, no non-finite
//! value in any `Transform`, and one warning per cause, not one per frame.
//!
//! One test per cause. Each counts the warnings a global log subscriber
//! captures, so each holds [`capture_warnings`]'s guard: they run one at a
//! time, each seeing its own warnings only.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::warnings::{capture_warnings, run, take_warnings};
use common::*;

/// A three-bone leg (hip, knee, foot) with the component given by `ik`
/// on the foot; `offsets` shape it.
fn leg_app(offsets: [Vec3; 3], ik: impl FnOnce(&mut World, &[Entity])) -> (App, Vec<Entity>) {
    let mut app = headless_app();
    let bones = spawn_bones(app.world_mut(), None, &offsets);
    ik(app.world_mut(), &bones);
    (app, bones)
}

const LEG: [Vec3; 3] = [
    Vec3::ZERO,
    Vec3::new(0.0, -0.45, 0.02),
    Vec3::new(0.0, -0.42, -0.02),
];

/// The leg with a `CcdIk` of `chain_length` on its foot, reaching in
/// front of it.
fn ccd_leg(chain_length: usize) -> (App, Vec<Entity>) {
    leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(CcdIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
            chain_length,
            ..default()
        });
    })
}

fn problem(app: &App, entity: Entity) -> Option<IkProblem> {
    app.world()
        .get::<IkChainState>(entity)
        .and_then(IkChainState::problem)
}

/// NaN and infinite targets, for one solver.
fn non_finite_target(ccd: bool) {
    let _serial = capture_warnings();
    for target in [Vec3::NAN, Vec3::new(f32::INFINITY, 0.0, 0.0)] {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            let mut foot = world.entity_mut(bones[2]);
            if ccd {
                foot.insert(CcdIk {
                    target: target.into(),
                    ..default()
                });
            } else {
                foot.insert(TwoBoneIk {
                    target: target.into(),
                    ..default()
                });
            }
        });
        let warnings = run("non-finite target", &mut app, 100);
        assert_eq!(warnings.len(), 1, "{target}: {warnings:?}");
        assert!(warnings[0].contains(if ccd { "CcdIk" } else { "TwoBoneIk" }));
        assert!(
            warnings[0].contains("\"bone2\""),
            "names the entity: {}",
            warnings[0]
        );
        assert_eq!(problem(&app, bones[2]), Some(IkProblem::NonFiniteTarget));
        // The pose is untouched.
        assert!(app.world().get::<Transform>(bones[0]).unwrap().rotation == Quat::IDENTITY);
    }
}

#[test]
fn non_finite_target_two_bone() {
    non_finite_target(false);
}

#[test]
fn non_finite_target_ccd() {
    non_finite_target(true);
}

/// A zero-length bone: the knee sits on the hip.
#[test]
fn zero_length_bone() {
    let _serial = capture_warnings();
    let (mut app, bones) = leg_app(
        [Vec3::ZERO, Vec3::ZERO, Vec3::new(0.0, -0.8, 0.0)],
        |world, bones| {
            world.entity_mut(bones[2]).insert(TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.3, -0.5, 0.2)),
                ..default()
            });
        },
    );
    let warnings = run("zero-length bone", &mut app, 100);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(problem(&app, bones[2]), Some(IkProblem::ZeroLengthBone));
}

/// The target on the root joint.
#[test]
fn target_at_root() {
    let _serial = capture_warnings();
    let (mut app, bones) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::ZERO),
            ..default()
        });
    });
    let warnings = run("target at root", &mut app, 100);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(problem(&app, bones[2]), Some(IkProblem::TargetAtRoot));
}

/// A leg whose target and pole are entities, solved for 10 frames; returns
/// the app, the bones and the target and pole entities.
fn leg_with_target_and_pole_entities() -> (App, Vec<Entity>, Entity, Entity) {
    let (mut app, bones) = leg_app(LEG, |world, bones| {
        let target = world.spawn(Transform::from_xyz(0.1, -0.6, 0.2)).id();
        let pole = world.spawn(Transform::from_xyz(0.0, -0.4, 1.0)).id();
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: target.into(),
            pole: Some(pole.into()),
            ..default()
        });
    });
    run("before despawn", &mut app, 10);
    let solved = app.world().get::<Transform>(bones[0]).unwrap().rotation;
    assert_ne!(solved, Quat::IDENTITY, "the leg was solved");
    let ik = app.world().get::<TwoBoneIk>(bones[2]).unwrap().clone();
    let IkPole::Entity(pole) = ik.pole.unwrap() else {
        unreachable!()
    };
    let IkTarget::Entity(target) = ik.target else {
        unreachable!()
    };
    (app, bones, target, pole)
}

/// A pole that gets despawned.
#[test]
fn despawned_pole() {
    let _serial = capture_warnings();
    let (mut app, bones, _, pole) = leg_with_target_and_pole_entities();
    app.world_mut().despawn(pole);
    let warnings = run("despawned pole", &mut app, 100);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(problem(&app, bones[2]), Some(IkProblem::PoleMissing(pole)));
    // Without its pole the chain goes back to the animated (here: rest) pose.
    assert_eq!(
        app.world().get::<Transform>(bones[0]).unwrap().rotation,
        Quat::IDENTITY
    );
}

/// A target that gets despawned (the pole dropped first).
#[test]
fn despawned_target() {
    let _serial = capture_warnings();
    let (mut app, bones, target, _) = leg_with_target_and_pole_entities();
    app.world_mut().get_mut::<TwoBoneIk>(bones[2]).unwrap().pole = None;
    app.world_mut().despawn(target);
    let warnings = run("despawned target", &mut app, 100);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("target entity"), "{}", warnings[0]);
    assert_eq!(
        problem(&app, bones[2]),
        Some(IkProblem::TargetMissing(target))
    );
}

/// A joint despawned (with the chain below it), and the root's parent
/// despawned from under a chain.
#[test]
fn despawned_joint() {
    let _serial = capture_warnings();
    let (mut app, bones) = ccd_leg(2);
    run("before joint despawn", &mut app, 5);
    app.world_mut().despawn(bones[1]);
    let warnings = run("despawned joint", &mut app, 50);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A chain longer than the hierarchy.
#[test]
fn chain_longer_than_the_hierarchy() {
    let _serial = capture_warnings();
    let (mut app, bones) = ccd_leg(10);
    let warnings = run("chain too long", &mut app, 100);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("11 joints") && warnings[0].contains("only 3"),
        "{}",
        warnings[0]
    );
    assert_eq!(
        problem(&app, bones[2]),
        Some(IkProblem::ChainTooLong {
            wanted: 11,
            found: 3
        })
    );
}

/// A `chain_length` of `usize::MAX` (a CCD chain's, an aim chain's) is a
/// chain longer than the hierarchy, said as any is (before, counting its
/// joints overflowed: a panic in a debug build).
#[test]
fn a_chain_length_of_usize_max_is_too_long() {
    let _serial = capture_warnings();
    let (mut ccd, bones) = ccd_leg(usize::MAX);
    let (mut aim, aimed) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(AimIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 1.0)),
            chain_length: usize::MAX,
            ..default()
        });
    });
    for (what, app, end) in [("ccd", &mut ccd, bones[2]), ("aim", &mut aim, aimed[2])] {
        let warnings = run(what, app, 5);
        assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");
        assert!(
            matches!(
                problem(app, end),
                Some(IkProblem::ChainTooLong { found: 3, .. })
            ),
            "{what}: {:?}",
            problem(app, end)
        );
    }
}

/// A hinge axis too long to normalise (`Vec3::X * 1e20`: its squared
/// length overflows) is an invalid setting (before, the solver dropped it
/// and bent the knee in the bones' plane, with no problem).
#[test]
fn a_hinge_axis_too_long_to_normalise_is_invalid() {
    let _serial = capture_warnings();
    let (mut app, bones) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
            hinge_axis: Some(Vec3::X * 1e20),
            ..default()
        });
    });
    invalid_setting_keeps_the_pose("a long hinge", &mut app, &bones, "`hinge_axis`");
}

/// A two-bone chain of bones so long that their squared reach overflows
/// f32 (1e19 each) is not solved, and says so (before: `error()`
/// infinite, `problem()` None).
#[test]
fn bones_too_long_to_square_are_said() {
    let _serial = capture_warnings();
    let offsets = [
        Vec3::ZERO,
        Vec3::new(0.0, -1e19, 1e17),
        Vec3::new(0.0, -1e19, -1e17),
    ];
    let (mut app, bones) = leg_app(offsets, |world, bones| {
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(1e19, -1e19, 0.0)),
            ..default()
        });
    });
    let before = local_rotations(&app, &bones);
    let warnings = run("bones of 1e19", &mut app, 5);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(problem(&app, bones[2]), Some(IkProblem::NonFiniteResult));
    assert_eq!(local_rotations(&app, &bones), before);
}

/// `match_target_rotation` with a target position, which has no rotation
/// to take, is an invalid setting of either reaching chain (before, it
/// was ignored in silence).
#[test]
fn a_target_rotation_asked_of_a_position_is_invalid() {
    let _serial = capture_warnings();
    let at = IkTarget::Position(Vec3::new(0.2, -0.5, 0.1));
    for ccd in [false, true] {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            let mut end = world.entity_mut(bones[2]);
            if ccd {
                end.insert(CcdIk {
                    target: at,
                    match_target_rotation: true,
                    ..default()
                });
            } else {
                end.insert(TwoBoneIk {
                    target: at,
                    match_target_rotation: true,
                    ..default()
                });
            }
        });
        let what = if ccd { "ccd" } else { "two-bone" };
        invalid_setting_keeps_the_pose(what, &mut app, &bones, "`match_target_rotation`");
    }
}

/// A non-finite weight and CCD settings do not leak into transforms.
#[test]
fn nan_weight_and_ccd_settings() {
    let _serial = capture_warnings();
    let (mut app, _) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(CcdIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
            weight: f32::NAN,
            tolerance: f32::NAN,
            max_step_angle: Some(f32::NAN),
            ..default()
        });
    });
    let warnings = run("NaN weight and settings", &mut app, 20);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("`weight`"), "{}", warnings[0]);
}

/// CCD settings that would make every solve say nothing (no sweep at
/// all, an infinite tolerance) or never say it reached (a negative
/// tolerance) are invalid settings, each warned once and the animated
/// pose kept (before, the chain stayed put with no problem: with an
/// infinite tolerance even a target out of reach was not reported); so
/// are more sweeps than a frame can take (`u32::MAX`: before, a target
/// it could not reach ran them all, the frame stalled for hours).
#[test]
fn ccd_settings_that_solve_nothing_are_invalid() {
    let _serial = capture_warnings();
    type Case = (&'static str, fn(&mut CcdIk), &'static str);
    let cases: [Case; 5] = [
        ("no iterations", |ik| ik.iterations = 0, "`iterations`"),
        // (Before, solved as 1, the parent turned without a word.)
        (
            "a chain length of 0",
            |ik| ik.chain_length = 0,
            "`chain_length`",
        ),
        // (Would stall the frame on a target it cannot reach.)
        (
            "u32::MAX iterations",
            |ik| ik.iterations = u32::MAX,
            "`iterations`",
        ),
        (
            "infinite tolerance",
            |ik| ik.tolerance = f32::INFINITY,
            "`tolerance`",
        ),
        (
            "negative tolerance",
            |ik| ik.tolerance = -0.01,
            "`tolerance`",
        ),
    ];
    for (what, edit, named) in cases {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            let mut ik = CcdIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
                chain_length: 2,
                ..default()
            };
            edit(&mut ik);
            world.entity_mut(bones[2]).insert(ik);
        });
        invalid_setting_keeps_the_pose(what, &mut app, &bones, named);
    }
}

/// Runs `app` (its chain ending at `bones[2]`) for five frames: one
/// warning naming `named`, an invalid setting, and the pose kept.
fn invalid_setting_keeps_the_pose(what: &str, app: &mut App, bones: &[Entity], named: &str) {
    let before = local_rotations(app, bones);
    let warnings = run(what, app, 5);
    assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");
    assert!(warnings[0].contains(named), "{what}: {}", warnings[0]);
    assert!(
        matches!(problem(app, bones[2]), Some(IkProblem::InvalidSetting(_))),
        "{what}: {:?}",
        problem(app, bones[2])
    );
    assert_eq!(local_rotations(app, bones), before, "{what}");
}

/// Pole settings a two-bone chain would ignore in silence are invalid
/// settings, each warned once and the animated pose kept: a zero pole
/// direction (world or local), and a pole with the Euler aim, which keeps
/// the plane its yaw and pitch give (before, the knee bent wherever, with
/// no problem).
/// A pole entity that is one of the chain's own joints points to no side
/// of it: an invalid setting, warned once, the animated pose kept. (Before,
/// on the root joint it was ignored, on the knee it kept the animated bend,
/// without a word.)
#[test]
fn a_pole_on_one_of_the_chains_joints_is_invalid() {
    let _serial = capture_warnings();
    for joint in [0, 1, 2] {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            world.entity_mut(bones[2]).insert(TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
                pole: Some(IkPole::Entity(bones[joint])),
                ..default()
            });
        });
        invalid_setting_keeps_the_pose(
            &format!("a pole on joint {joint}"),
            &mut app,
            &bones,
            "`pole`",
        );
    }
}

#[test]
fn pole_settings_a_two_bone_chain_would_ignore_are_invalid() {
    let _serial = capture_warnings();
    let cases = [
        (
            "a zero world direction",
            IkPole::Direction(Vec3::ZERO),
            AimMethod::ShortestArc,
        ),
        (
            "a zero local direction",
            IkPole::Local(Vec3::ZERO),
            AimMethod::ShortestArc,
        ),
        (
            "a pole with the Euler aim",
            IkPole::Local(Vec3::Z),
            AimMethod::EulerYawPitch,
        ),
    ];
    for (what, pole, aim) in cases {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            world.entity_mut(bones[2]).insert(TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
                pole: Some(pole),
                aim,
                ..default()
            });
        });
        invalid_setting_keeps_the_pose(what, &mut app, &bones, "`pole`");
    }
}

/// A non-finite hinge axis and soft reach do not leak into transforms.
#[test]
fn nan_hinge_and_soft_reach() {
    let _serial = capture_warnings();
    let (mut app, _) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
            hinge_axis: Some(Vec3::NAN),
            soft_reach: f32::NAN,
            ..default()
        });
    });
    let warnings = run("NaN hinge and soft reach", &mut app, 20);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("`soft_reach`"), "{}", warnings[0]);
}

/// A soft reach above 1 (more than the whole reach eased) is an invalid
/// setting, warned once with the animated pose kept (before, it was taken
/// as 1 in silence).
#[test]
fn a_soft_reach_above_the_whole_reach_is_invalid() {
    let _serial = capture_warnings();
    let (mut app, bones) = leg_app(LEG, |world, bones| {
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
            soft_reach: 1.5,
            ..default()
        });
    });
    invalid_setting_keeps_the_pose("a soft reach of 1.5", &mut app, &bones, "`soft_reach`");
}

/// Breaks a chain's setting after it has solved, then mends it, with
/// `edit` (`true`: break, `false`: mend) on the foot: the frame after each
/// edit reports the new verdict, and the frames between keep it (the
/// settings are checked when the component changes, not every frame).
fn break_and_mend(
    insert: impl FnOnce(&mut EntityWorldMut),
    edit: impl Fn(&mut World, Entity, bool),
) {
    let _serial = capture_warnings();
    let (mut app, bones) = leg_app(LEG, |world, bones| insert(&mut world.entity_mut(bones[2])));
    let foot = bones[2];
    run("valid", &mut app, 3);
    assert_eq!(problem(&app, foot), None);
    let solved = app.world().get::<IkChainState>(foot).unwrap().error();
    assert!(solved < 1e-3, "{solved}");

    edit(app.world_mut(), foot, true);
    let warnings = run("broken", &mut app, 5);
    assert!(
        matches!(problem(&app, foot), Some(IkProblem::InvalidSetting(_))),
        "{:?}",
        problem(&app, foot)
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_all_transforms_finite(&mut app);
    // Nothing written: `error()` does not keep the last solve's distance.
    let error = app.world().get::<IkChainState>(foot).unwrap().error();
    assert_eq!(error, f32::INFINITY);

    edit(app.world_mut(), foot, false);
    run("mended", &mut app, 3);
    assert_eq!(problem(&app, foot), None);
    let error = app.world().get::<IkChainState>(foot).unwrap().error();
    assert!(error < 1e-3, "{error}");
}

#[test]
fn a_two_bone_setting_broken_then_mended_is_reported_then_cleared() {
    break_and_mend(
        |foot| {
            foot.insert(TwoBoneIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
                ..default()
            });
        },
        |world, foot, broken| {
            world.get_mut::<TwoBoneIk>(foot).unwrap().soft_reach =
                if broken { f32::NAN } else { 0.0 };
        },
    );
}

#[test]
fn a_ccd_setting_broken_then_mended_is_reported_then_cleared() {
    break_and_mend(
        |foot| {
            foot.insert(CcdIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.1)),
                ..default()
            });
        },
        |world, foot, broken| {
            world.get_mut::<CcdIk>(foot).unwrap().max_step_angle = broken.then_some(-1.0);
        },
    );
}

#[test]
fn an_aim_setting_broken_then_mended_is_reported_then_cleared() {
    break_and_mend(
        |foot| {
            foot.insert(AimIk {
                target: IkTarget::Position(Vec3::new(0.2, -0.5, 0.6)),
                chain_length: 2,
                ..default()
            });
        },
        |world, foot, broken| {
            let mut aim = world.get_mut::<AimIk>(foot).unwrap();
            aim.axis.up = if broken { aim.axis.forward } else { Vec3::Y };
        },
    );
}

/// A target entity's rotation counts only for a chain that takes it: a
/// NaN one leaves a chain that only reaches for the target solving (before,
/// refused as `NonFiniteTarget`), and one that is no rotation (zero, or so
/// large its squared length overflows) is refused for a chain that takes
/// it, with the animated pose kept (before, a zero one went through: a
/// hinge-limited end pinned at its limit, with `problem()` None).
#[test]
fn a_target_rotation_counts_only_where_the_chain_takes_it() {
    let _serial = capture_warnings();
    let target_with = |rotation: Quat, world: &mut World| {
        world
            .spawn(Transform {
                translation: Vec3::new(0.2, -0.5, 0.1),
                rotation,
                ..default()
            })
            .id()
    };
    let (mut app, bones) = leg_app(LEG, |world, bones| {
        let target = target_with(Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0), world);
        world.entity_mut(bones[2]).insert(TwoBoneIk {
            target: target.into(),
            ..default()
        });
    });
    // (`run` would find the target's own NaN.)
    for _ in 0..5 {
        app.update();
    }
    let warnings = take_warnings();
    assert!(warnings.is_empty(), "{warnings:?}");
    for &bone in &bones {
        let transform = app.world().get::<Transform>(bone).unwrap();
        assert!(transform.rotation.is_finite(), "{transform:?}");
    }
    assert_eq!(problem(&app, bones[2]), None);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert!(state.error() < 1e-4, "{}", state.error());

    for rotation in [
        Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        Quat::from_xyzw(0.0, 0.0, 0.0, 1e20),
    ] {
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            let target = target_with(rotation, world);
            world.entity_mut(bones[1]).insert(IkJointLimit {
                limit: JointLimit::hinge(Vec3::X, -0.5, 0.5),
                ..default()
            });
            world.entity_mut(bones[2]).insert((
                CcdIk {
                    target: target.into(),
                    chain_length: 2,
                    match_target_rotation: true,
                    ..default()
                },
                IkJointLimit {
                    limit: JointLimit::hinge(Vec3::X, -0.3, 0.3),
                    ..default()
                },
            ));
        });
        let warnings = run("a rotation that is no rotation, taken", &mut app, 5);
        assert_eq!(warnings.len(), 1, "{rotation}: {warnings:?}");
        assert_eq!(problem(&app, bones[2]), Some(IkProblem::NonFiniteTarget));
        for &bone in &bones {
            let world = app.world();
            assert_eq!(
                world.get::<Transform>(bone).unwrap().rotation,
                Quat::IDENTITY,
                "{rotation}: the pose was written"
            );
        }
    }
}

/// A follower whose parent is scaled to zero (a prop hidden that way) has
/// no place to be carried to: the chain is still solved and written, the
/// follower left as it is, and the problem names the flattening parent
/// (before, nothing of the chain was written, and `NonFiniteResult`'s
/// advice named a solver fault or over-long bones).
#[test]
fn a_follower_under_a_parent_scaled_to_zero_leaves_the_chain_solved() {
    for scale in [Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0)] {
        let _serial = capture_warnings();
        let mut prop = Entity::PLACEHOLDER;
        let mut holder = Entity::PLACEHOLDER;
        let target = Vec3::new(0.2, -0.5, 0.1);
        let (mut app, bones) = leg_app(LEG, |world, bones| {
            holder = world.spawn(Transform::from_scale(scale)).id();
            prop = world
                .spawn((Transform::from_xyz(0.0, -0.9, 0.0), ChildOf(holder)))
                .id();
            world.entity_mut(bones[2]).insert(TwoBoneIk {
                target: IkTarget::Position(target),
                follower: Some(prop),
                ..default()
            });
        });
        let warnings = run("a follower under a zero scale", &mut app, 3);
        assert_eq!(
            problem(&app, bones[2]),
            Some(IkProblem::FollowerScaledToZero(holder)),
            "{scale}"
        );
        assert_eq!(warnings.len(), 1, "{scale}: {warnings:?}");
        let foot = global_translation(&app, bones[2]);
        assert!(foot.distance(target) < 1e-4, "{scale}: the foot at {foot}");
        let local = app.world().get::<Transform>(prop).unwrap();
        assert_eq!(local.translation, Vec3::new(0.0, -0.9, 0.0), "{scale}");
        // The chain turned off (the prop holstered): nothing to tell of.
        app.world_mut()
            .get_mut::<TwoBoneIk>(bones[2])
            .unwrap()
            .enabled = false;
        app.update();
        assert_eq!(problem(&app, bones[2]), None, "{scale}: off");
    }
}
