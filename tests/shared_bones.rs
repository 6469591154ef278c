//! Chains of different kinds on shared bones (issue 21, item 2): every
//! frame starts from the same pre-IK pose, so nothing builds up, and
//! taking the chains away (removing or disabling them) gives the bones
//! back the pose they had. The arms here have no animation curves: the
//! case where IK's own writes would otherwise feed the next frame.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::warnings::{capture_warnings, run};
use common::*;

// Every test here takes the warnings' guard: their chains warn (one moves
// another), which the test that counts warnings would otherwise see.

/// A five-bone arm along +Y, slightly bent, without animation: shoulder,
/// elbow, wrist, hand, finger.
fn arm(app: &mut App) -> Vec<Entity> {
    spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::ZERO,
            Vec3::new(0.0, 0.4, 0.02),
            Vec3::new(0.0, 0.35, -0.02),
            Vec3::new(0.0, 0.1, 0.01),
            Vec3::new(0.0, 0.06, 0.0),
        ],
    )
}

/// A shoulder, elbow, wrist and hand under a parent scaled by `scale`:
/// the parent and the bones.
fn arm_under_scale(app: &mut App, scale: Vec3) -> (Entity, Vec<Entity>) {
    let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
    let bones = spawn_bones(
        app.world_mut(),
        Some(parent),
        &[
            Vec3::ZERO,
            Vec3::new(0.0, 0.4, 0.02),
            Vec3::new(0.0, 0.35, -0.02),
            Vec3::new(0.0, 0.1, 0.01),
        ],
    );
    (parent, bones)
}

/// A `CcdIk` (`ccd`) or a `TwoBoneIk` on `wrist`, its two bones reaching
/// for `target` at `weight`, carrying `follower`.
fn reach_carrying(
    app: &mut App,
    wrist: Entity,
    ccd: bool,
    target: IkTarget,
    follower: Entity,
    weight: f32,
) {
    if ccd {
        app.world_mut().entity_mut(wrist).insert(CcdIk {
            target,
            chain_length: 2,
            follower: Some(follower),
            weight,
            ..default()
        });
    } else {
        app.world_mut().entity_mut(wrist).insert(TwoBoneIk {
            target,
            follower: Some(follower),
            weight,
            ..default()
        });
    }
}

/// Where the chain ending at `end` really landed, from the propagated
/// transforms, checked against what its `error()` says; prints both.
fn measured_error(app: &App, what: &str, end: Entity, target: Vec3) -> (f32, Option<IkProblem>) {
    let off = global_translation(app, end).distance(target);
    let state = app.world().get::<IkChainState>(end).unwrap();
    println!("{what}: error() {}, measured {off}", state.error());
    assert!(
        (state.error() - off).abs() < 1e-4,
        "{what}: error() {} vs {off}",
        state.error()
    );
    (off, state.problem())
}

/// The wrist's target, for the two-bone chain.
const WRIST_TARGET: Vec3 = Vec3::new(0.35, 0.45, 0.2);

/// [`arm`] with a `CcdIk` over shoulder to hand and a `TwoBoneIk` over
/// shoulder to wrist, on two entities; returns the bones and their pose
/// before IK.
fn arm_with_two_chains(app: &mut App) -> (Vec<Entity>, Vec<Quat>) {
    let bones = arm(app);
    let rest = local_rotations(app, &bones);
    app.world_mut().entity_mut(bones[3]).insert(CcdIk {
        target: IkTarget::Position(Vec3::new(-0.3, 0.5, 0.3)),
        chain_length: 3,
        ..default()
    });
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(WRIST_TARGET),
        ..default()
    });
    (bones, rest)
}

/// A `CcdIk` over shoulder to hand and a `TwoBoneIk` over shoulder to
/// wrist, on two entities: the pose is the same every frame (on main at
/// 32144e1 it drifted 2.2 rad in 30 frames), and the two-bone chain, which
/// solves after the CCD chain, lands on its target.
#[test]
fn ccd_and_two_bone_on_shared_bones_do_not_build_up() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, rest) = arm_with_two_chains(&mut app);
    let wrist_target = WRIST_TARGET;
    // The two-bone chain rewrites the shoulder and elbow the CCD chain
    // solved: the CCD chain says so, once.
    let mut warnings = run("the first frame", &mut app, 1);
    // The first frame's pose, solved from the rest pose: every later frame
    // is solved from it again, so gives it to the bit (a pose fed back
    // into the next frame would differ, if only on the second frame).
    let first = format!("{:?}", local_rotations(&app, &bones));
    warnings.extend(run("next frames", &mut app, 2));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("CcdIk") && warnings[0].contains("writes one of its joints"));
    let warnings = run("1,000 frames", &mut app, 1000);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(
        format!("{:?}", local_rotations(&app, &bones)),
        first,
        "the shared pose moved from the first frame's"
    );
    let wrist = global_translation(&app, bones[2]);
    assert!(
        wrist.distance(wrist_target) < 1e-4,
        "the wrist ended {} from its target",
        wrist.distance(wrist_target)
    );

    // Removing them, in either order, gives the arm its pose back.
    app.world_mut().entity_mut(bones[2]).remove::<TwoBoneIk>();
    app.update();
    app.world_mut().entity_mut(bones[3]).remove::<CcdIk>();
    app.update();
    let left = largest_angle(&rest, &local_rotations(&app, &bones));
    println!("after removal: {left:e} rad from the rest pose");
    assert!(left < 1e-6, "the arm was left bent by {left} rad");
}

/// The `CcdIk` of [`arm_with_two_chains`] is moved by the `TwoBoneIk`,
/// which rewrites its shoulder and elbow after it: its `error()` is where
/// its hand really ended, and `problem()` names the chain that moved it
/// (on 0106210 it said 7e-5 and no problem, with the hand 0.5 off).
#[test]
fn a_chain_moved_by_a_later_chain_reports_where_it_ended() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, _) = arm_with_two_chains(&mut app);
    for _ in 0..3 {
        app.update();
    }
    let (off, problem) = measured_error(
        &app,
        "CCD chain moved by the two-bone chain",
        bones[3],
        Vec3::new(-0.3, 0.5, 0.3),
    );
    assert!(off > 0.05, "the hand should be off its target ({off})");
    assert_eq!(problem, Some(IkProblem::MovedByChain(bones[2])));
    // The two-bone chain, solved last on its own joints, is fine.
    let two_bone = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(two_bone.problem(), None);
    assert!(two_bone.error() < 1e-4);
}

/// Nested two-bone chains, shoulder to wrist and elbow to hand: each
/// solves from the same pose, and each rewrites a joint the other's pose
/// hangs from, so neither lands. Both say so, with the measured error.
#[test]
fn nested_two_bone_chains_report_each_other() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = arm(&mut app);
    let wrist_target = Vec3::new(0.3, 0.5, 0.2);
    let hand_target = Vec3::new(-0.2, 0.6, 0.3);
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(wrist_target),
        ..default()
    });
    app.world_mut().entity_mut(bones[3]).insert(TwoBoneIk {
        target: IkTarget::Position(hand_target),
        ..default()
    });
    for _ in 0..3 {
        app.update();
    }
    for (end, target, other) in [
        (bones[2], wrist_target, bones[3]),
        (bones[3], hand_target, bones[2]),
    ] {
        let (off, problem) = measured_error(&app, &format!("nested chain on {end}"), end, target);
        assert!(off > 1e-3, "the chain on {end} landed ({off} m off)");
        assert_eq!(problem, Some(IkProblem::MovedByChain(other)));
    }
}

/// A second arm (shoulder, elbow, wrist) half a metre beside [`arm`].
fn other_arm(app: &mut App) -> Vec<Entity> {
    spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::new(0.0, 0.4, 0.02),
            Vec3::new(0.0, 0.35, -0.02),
        ],
    )
}

/// The right arm reaching out to a point, the left hand for `grip`.
fn reach_for_a_grip(app: &mut App, left: &[Entity], right: &[Entity], grip: Entity) {
    app.world_mut().entity_mut(right[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.3, 0.5, 0.3)),
        ..default()
    });
    app.world_mut().entity_mut(left[2]).insert(TwoBoneIk {
        target: IkTarget::Entity(grip),
        ..default()
    });
}

/// A hand reaching for an entity on the other arm's hand (a two-handed
/// grip): the other arm's chain moves the target after the first chain
/// solved; the measured error says how far the grip is.
#[test]
fn a_target_on_another_chain_is_measured_where_it_ended() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let left = arm(&mut app);
    let right = other_arm(&mut app);
    let grip = spawn_bones(
        app.world_mut(),
        Some(right[2]),
        &[Vec3::new(0.0, 0.05, 0.0)],
    )[0];
    reach_for_a_grip(&mut app, &left, &right, grip);
    for _ in 0..3 {
        app.update();
    }
    let grip_at = global_translation(&app, grip);
    let (off, problem) = measured_error(&app, "reaching a moved grip", left[2], grip_at);
    // (The other arm's solve carries the grip 0.33 m away.)
    assert!(off > 1e-3, "{off}");
    assert_eq!(problem, Some(IkProblem::MovedByChain(right[2])));
    // Two arms that share nothing: no problem, and nothing measured again.
    let other = app.world().get::<IkChainState>(right[2]).unwrap();
    assert_eq!(other.problem(), None);
}

/// A hand reaching for a grip that hangs below the other arm's
/// `follower` (a Blender rig's hand control, which the other arm's chain
/// carries along with its end): the grip moves after the first chain
/// solved, and its error and problem say so (before, a follower's writes
/// were not counted as the chain's: `error()` said about 0 and no problem
/// with the hand 0.48 m off the grip).
#[test]
fn a_target_below_another_chains_follower_is_measured_where_it_ended() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let left = arm(&mut app);
    let right = other_arm(&mut app);
    // The right hand's control, under no bone and within the left arm's
    // reach (it keeps its offset from the right wrist); the grip on it.
    let control = app
        .world_mut()
        .spawn(Transform::from_xyz(0.2, 0.5, 0.1))
        .id();
    let grip = spawn_bones(app.world_mut(), Some(control), &[Vec3::new(0.0, 0.05, 0.0)])[0];
    reach_for_a_grip(&mut app, &left, &right, grip);
    let warnings = run("a grip on a control that follows nothing", &mut app, 3);
    let grip_at = global_translation(&app, grip);
    let (off, problem) = measured_error(&app, "reaching a still grip", left[2], grip_at);
    assert!(off < 1e-4 && problem.is_none(), "{off} {problem:?}");
    assert!(warnings.is_empty(), "{warnings:?}");

    // The control made the right arm's follower, on a running app.
    let set_follower = |app: &mut App, follower| {
        app.world_mut()
            .get_mut::<TwoBoneIk>(right[2])
            .unwrap()
            .follower = follower;
    };
    set_follower(&mut app, Some(control));
    let warnings = run("a grip on a follower", &mut app, 3);
    let grip_at = global_translation(&app, grip);
    let (off, problem) = measured_error(&app, "reaching a grip on a follower", left[2], grip_at);
    assert!(off > 0.05, "the follower carried the grip away: {off}");
    assert_eq!(problem, Some(IkProblem::MovedByChain(right[2])));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("writes one of its joints"),
        "{}",
        warnings[0]
    );

    set_follower(&mut app, None);
    run("the follower let go", &mut app, 3);
    let grip_at = global_translation(&app, grip);
    let (off, problem) = measured_error(&app, "reaching the grip let go", left[2], grip_at);
    assert!(off < 1e-4 && problem.is_none(), "{off} {problem:?}");
}

/// Two arms that share nothing, then one re-parented under the other's
/// hand: from that frame the inner chain is moved by the outer one, and
/// says so.
#[test]
fn re_parenting_one_chain_under_another_is_noticed() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let events = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = events.clone();
    app.add_observer(move |changed: On<IkProblemChanged>| {
        sink.lock().unwrap().push(changed.event().problem.clone());
    });
    let outer = arm(&mut app);
    let inner = spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::new(0.0, 0.2, 0.01),
            Vec3::new(0.0, 0.2, -0.01),
        ],
    );
    let inner_target = Vec3::new(0.3, 0.9, 0.1);
    app.world_mut().entity_mut(outer[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.3, 0.5, 0.2)),
        ..default()
    });
    app.world_mut().entity_mut(inner[2]).insert(TwoBoneIk {
        target: IkTarget::Position(inner_target),
        ..default()
    });
    for _ in 0..3 {
        app.update();
    }
    // The inner arm (reach 0.4) cannot get to its target (0.93 away), and
    // says so; nothing moves it yet.
    let state = app.world().get::<IkChainState>(inner[2]).unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::TargetOutOfReach { .. })),
        "{:?}",
        state.problem()
    );
    app.world_mut()
        .entity_mut(inner[0])
        .insert(ChildOf(outer[1]));
    for _ in 0..10 {
        app.update();
    }
    let (off, problem) = measured_error(&app, "re-parented under a chain", inner[2], inner_target);
    assert!(off > 1e-3);
    assert_eq!(problem, Some(IkProblem::MovedByChain(outer[2])));
    // Announced once each (a moved chain's solve clears its problem, the
    // audit after it finds it again: no event for that, every frame).
    let events = events.lock().unwrap();
    assert_eq!(events.len(), 2, "{events:?}");
    assert!(matches!(
        events[0],
        Some(IkProblem::TargetOutOfReach { .. })
    ));
    assert_eq!(events[1], Some(IkProblem::MovedByChain(outer[2])));
}

/// The same two chains, removed the other way round.
#[test]
fn removing_the_ccd_chain_first_gives_the_pose_back() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, rest) = arm_with_two_chains(&mut app);
    for _ in 0..30 {
        app.update();
    }
    app.world_mut().entity_mut(bones[3]).remove::<CcdIk>();
    app.update();
    // The two-bone chain alone now: solved from the rest pose.
    let alone = local_rotations(&app, &bones);
    app.world_mut().entity_mut(bones[2]).remove::<TwoBoneIk>();
    app.update();
    let left = largest_angle(&rest, &local_rotations(&app, &bones));
    assert!(left < 1e-6, "the arm was left bent by {left} rad");

    // And the two-bone chain alone gives what it gives on a fresh arm.
    let mut fresh = headless_app();
    let fresh_bones = arm(&mut fresh);
    fresh
        .world_mut()
        .entity_mut(fresh_bones[2])
        .insert(TwoBoneIk {
            target: IkTarget::Position(WRIST_TARGET),
            ..default()
        });
    fresh.update();
    let difference = largest_angle(&alone, &local_rotations(&fresh, &fresh_bones));
    assert!(
        difference < 1e-5,
        "after the CCD chain went, the two-bone chain solved from a pose {difference} rad off the rest pose"
    );
}

/// Disabling both chains gives the arm its pose back (on main at 32144e1
/// it stayed bent 120 degrees).
#[test]
fn disabling_shared_chains_gives_the_pose_back() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (bones, rest) = arm_with_two_chains(&mut app);
    for _ in 0..30 {
        app.update();
    }
    app.world_mut().get_mut::<CcdIk>(bones[3]).unwrap().enabled = false;
    app.world_mut()
        .get_mut::<TwoBoneIk>(bones[2])
        .unwrap()
        .enabled = false;
    app.update();
    let left = largest_angle(&rest, &local_rotations(&app, &bones));
    assert!(
        left < 1e-6,
        "the disabled chains left the arm bent by {left} rad"
    );
}

/// A `CcdIk` and a `TwoBoneIk` on the same entity (one chain state): no
/// build-up, and removal gives the pose back (on main at 32144e1: 2.1 rad
/// of drift, 3.0 rad still bent after removal).
#[test]
fn both_kinds_on_one_entity() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = arm(&mut app);
    let rest = local_rotations(&app, &bones);
    app.world_mut().entity_mut(bones[2]).insert((
        CcdIk {
            target: IkTarget::Position(Vec3::new(-0.3, 0.5, 0.3)),
            chain_length: 2,
            ..default()
        },
        TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.35, 0.45, 0.2)),
            ..default()
        },
    ));
    for _ in 0..3 {
        app.update();
    }
    let settled = local_rotations(&app, &bones);
    for _ in 0..1000 {
        app.update();
    }
    let drift = largest_angle(&settled, &local_rotations(&app, &bones));
    assert!(drift < 1e-5, "the shared pose drifted {drift} rad");
    // One state cannot report two chains (the CcdIk's target is 0.66 m
    // from where the end is): it says they share it.
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(
        state.problem(),
        Some(IkProblem::SeveralChainsOnOneBone(bones[2]))
    );
    app.world_mut()
        .entity_mut(bones[2])
        .remove::<(CcdIk, TwoBoneIk)>();
    app.update();
    let left = largest_angle(&rest, &local_rotations(&app, &bones));
    assert!(left < 1e-6, "the arm was left bent by {left} rad");
}

/// Five `CcdIk` and five `TwoBoneIk` chains over the same arm, on five
/// fingers under the hand (on main at 32144e1: 0.30 rad of drift, 2.2 rad
/// left after removal).
#[test]
fn five_and_five_chains_on_one_arm() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = arm(&mut app);
    let mut fingers = Vec::new();
    for index in 0..5 {
        let offset = Vec3::new(0.02 * index as f32 - 0.04, 0.05, 0.0);
        fingers.extend(spawn_bones(app.world_mut(), Some(bones[3]), &[offset]));
    }
    let mut all = bones.clone();
    all.extend(&fingers);
    let rest = local_rotations(&app, &all);
    for (index, &finger) in fingers.iter().enumerate() {
        let t = index as f32;
        // Each finger gets both kinds, on a different span of the arm.
        app.world_mut().entity_mut(finger).insert(CcdIk {
            target: IkTarget::Position(Vec3::new(0.3 - 0.1 * t, 0.6, 0.1 * t - 0.2)),
            chain_length: 2 + index % 3,
            iterations: 12,
            ..default()
        });
    }
    // Two-bone chains on the hand and on the wrist, and three more on
    // fresh tips under the fingers.
    app.world_mut().entity_mut(bones[3]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.3, 0.55, 0.1)),
        ..default()
    });
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.25, 0.5, -0.1)),
        ..default()
    });
    for (index, &finger) in fingers.iter().take(3).enumerate() {
        let tip = spawn_bones(app.world_mut(), Some(finger), &[Vec3::new(0.0, 0.03, 0.0)]);
        all.extend(&tip);
        app.world_mut().entity_mut(tip[0]).insert(TwoBoneIk {
            target: IkTarget::Position(Vec3::new(0.1 * index as f32, 0.6, 0.2)),
            ..default()
        });
    }
    let rest: Vec<Quat> = rest
        .into_iter()
        .chain(core::iter::repeat_n(Quat::IDENTITY, 3))
        .collect();
    for _ in 0..3 {
        app.update();
    }
    let settled = local_rotations(&app, &all);
    for _ in 0..1000 {
        app.update();
    }
    let drift = largest_angle(&settled, &local_rotations(&app, &all));
    println!("5 + 5 chains: drift {drift:e} rad over 1,000 frames");
    assert!(drift < 1e-5, "the shared pose drifted {drift} rad");
    let mut chains = app
        .world_mut()
        .query_filtered::<Entity, With<IkChainState>>();
    let ends: Vec<Entity> = chains.iter(app.world()).collect();
    for end in ends {
        app.world_mut()
            .entity_mut(end)
            .remove::<(CcdIk, TwoBoneIk)>();
        app.update();
    }
    let left = largest_angle(&rest, &local_rotations(&app, &all));
    assert!(left < 1e-6, "the arm was left bent by {left} rad");
}

/// A one-off edit of a bone's rotation, made by [`edit_once`].
#[derive(Resource)]
struct Edit(Option<(Entity, Quat)>);

fn edit_once(mut edit: ResMut<Edit>, mut transforms: Query<&mut Transform>) {
    if let Some((bone, rotation)) = edit.0.take() {
        transforms.get_mut(bone).unwrap().rotation = rotation;
    }
}

/// In `app`, which runs [`edit_once`]: two chains on an arm for five
/// frames, then taken off, the elbow (a bone IK wrote, keeping its
/// record) edited once; the edit is there five frames on.
fn an_edit_of_a_bone_ik_wrote_is_kept(mut app: App, case: &str) {
    app.insert_resource(Edit(None));
    let (bones, _) = arm_with_two_chains(&mut app);
    for _ in 0..5 {
        app.update();
    }
    app.world_mut().entity_mut(bones[2]).remove::<TwoBoneIk>();
    app.world_mut().entity_mut(bones[3]).remove::<CcdIk>();
    app.update();
    let edited = Quat::from_rotation_z(0.4);
    app.world_mut().resource_mut::<Edit>().0 = Some((bones[1], edited));
    for _ in 0..5 {
        app.update();
    }
    let now = app.world().get::<Transform>(bones[1]).unwrap().rotation;
    assert_eq!(now, edited, "{case}: the edit was undone");
}

/// A bone IK once wrote keeps an edit made after the IK sets (a system of
/// the user's ordered after `IkSystems::Solve`): the edit counts as the
/// animation's, the bone's new pre-IK pose, not as IK's to undo.
#[test]
fn an_edit_after_the_ik_sets_is_kept() {
    let _serial = capture_warnings();
    let app = headless_app_with(|app| {
        app.add_systems(PostUpdate, edit_once.after(IkSystems::Solve));
    });
    an_edit_of_a_bone_ik_wrote_is_kept(app, "after the sets");
}

/// As above, the edit made before the IK sets (after animation, as a
/// procedural touch to the animated pose is): it is kept too, as the pose
/// IK starts from, however the system is added. (The pass noting the
/// pre-IK poses had no order against such a system; made between the IK
/// sets, an edit of a bone IK recorded is taken as IK's, and undone the
/// next frame: see `IkSystems`.)
#[test]
fn an_edit_before_the_ik_sets_is_kept() {
    use bevy::app::AnimationSystems;
    let _serial = capture_warnings();
    let before_ik = |app: &mut App| {
        app.add_systems(
            PostUpdate,
            edit_once
                .after(AnimationSystems)
                .before(IkSystems::Retarget),
        );
    };
    // Added after the IK plugin, and before it (the order systems of no
    // order between them run in follows how they were added).
    an_edit_of_a_bone_ik_wrote_is_kept(headless_app_with(before_ik), "added after IkPlugin");
    an_edit_of_a_bone_ik_wrote_is_kept(
        headless_app_around(before_ik, |_| {}),
        "added before IkPlugin",
    );
}

/// A chain's `follower`: a bone outside the chain (a Blender IK rig's hand
/// or foot control under the root) keeps the offset from the end joint it
/// had before IK, for both kinds of chain; one inside the chain is refused
/// with the animated pose kept; removing the chain gives it its pose back.
/// A `CcdIk` with `warm_start` too (whose start poses are not the pre-IK
/// pose the follower keeps its offset from).
#[test]
fn a_follower_bone_keeps_its_offset_from_the_chain_end() {
    let _serial = capture_warnings();
    for (ccd, warm_start) in [(false, false), (true, false), (true, true)] {
        let mut app = headless_app();
        let bones = arm(&mut app);
        // At the wrist (0, 0.75, 0), a little off it and turned.
        let control_rest =
            Transform::from_xyz(0.01, 0.77, 0.02).with_rotation(Quat::from_rotation_z(0.4));
        let control = app.world_mut().spawn(control_rest).id();
        let target = IkTarget::Position(Vec3::new(0.3, 0.5, 0.2));
        if ccd {
            app.world_mut().entity_mut(bones[2]).insert(CcdIk {
                target,
                chain_length: 2,
                follower: Some(control),
                warm_start,
                ..default()
            });
        } else {
            app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
                target,
                follower: Some(control),
                ..default()
            });
        }
        let offset = |app: &App| {
            let wrist = app
                .world()
                .get::<GlobalTransform>(bones[2])
                .unwrap()
                .compute_transform();
            let hand = app
                .world()
                .get::<GlobalTransform>(control)
                .unwrap()
                .compute_transform();
            (
                wrist.rotation.inverse() * (hand.translation - wrist.translation),
                wrist.rotation.inverse() * hand.rotation,
            )
        };
        app.update();
        let before = {
            // The offset before IK: the arm's rest wrist (identity rotations).
            (
                control_rest.translation - Vec3::new(0.0, 0.75, 0.0),
                control_rest.rotation,
            )
        };
        for _ in 0..10 {
            app.update();
        }
        let (position, rotation) = offset(&app);
        let moved = global_translation(&app, bones[2]).distance(Vec3::new(0.0, 0.75, 0.0));
        let turn = bevy_ik_rig::solvers::rotation_angle_between(rotation, before.1);
        println!(
            "{} follower: the wrist moved {moved:.3}; the offset changed {:e}, turned {turn:e}",
            match (ccd, warm_start) {
                (false, _) => "TwoBoneIk",
                (true, false) => "CcdIk",
                (true, true) => "CcdIk (warm_start)",
            },
            position.distance(before.0)
        );
        assert!(moved > 0.1);
        assert!(position.distance(before.0) < 1e-5 && turn < 1e-5);
        // Removed: the control is back where it was.
        if ccd {
            app.world_mut().entity_mut(bones[2]).remove::<CcdIk>();
        } else {
            app.world_mut().entity_mut(bones[2]).remove::<TwoBoneIk>();
        }
        app.update();
        let back = *app.world().get::<Transform>(control).unwrap();
        assert_eq!(back, control_rest);
    }

    // A follower that is the chain's own elbow: refused, pose kept.
    let mut app = headless_app();
    let bones = arm(&mut app);
    let rest = local_rotations(&app, &bones);
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.3, 0.5, 0.2)),
        follower: Some(bones[1]),
        ..default()
    });
    let warnings = run("follower in the chain", &mut app, 3);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::FollowerInChain(bones[1])));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(largest_angle(&rest, &local_rotations(&app, &bones)) < 1e-6);
}

/// The follower stays with the end joint as written: below full weight
/// (the end then lands between its pre-IK and solved poses, on an arc),
/// and under a squashed parent (where the solver's own poses are not where
/// the bones land). Before, it went where the solve would have put the
/// end at full weight, blended on a straight line (0.5), or where the
/// solver's unscaled model put it (the squash): centimetres off the wrist,
/// with no problem said.
#[test]
fn a_follower_stays_on_the_end_as_written() {
    let _serial = capture_warnings();
    for ccd in [false, true] {
        for (weight, squash) in [(0.5, 1.0), (1.0, 0.5), (0.5, 0.5)] {
            let what = format!(
                "{} weight {weight} squash {squash}",
                if ccd { "CcdIk" } else { "TwoBoneIk" }
            );
            let mut app = headless_app();
            let (_, bones) = arm_under_scale(&mut app, Vec3::new(1.0, squash, 1.0));
            app.update();
            // The control on the wrist, where it is before IK.
            let wrist_before = global_translation(&app, bones[2]);
            let control = app
                .world_mut()
                .spawn(Transform::from_translation(wrist_before))
                .id();
            let target = IkTarget::Position(Vec3::new(0.3, 0.4 * squash, 0.2));
            reach_carrying(&mut app, bones[2], ccd, target, control, weight);
            let warnings = run(&what, &mut app, 5);
            assert!(warnings.is_empty(), "{what}: {warnings:?}");
            let wrist = global_translation(&app, bones[2]);
            let off = global_translation(&app, control).distance(wrist);
            let moved = wrist.distance(wrist_before);
            println!("{what}: the wrist moved {moved:.3}, the control is {off:e} off it");
            assert!(moved > 0.05, "{what}: moved {moved}");
            assert!(off < 1e-4, "{what}: the control is {off} off the wrist");
            let state = app.world().get::<IkChainState>(bones[2]).unwrap();
            assert_eq!(state.problem(), None, "{what}");
        }
    }
}

/// A follower beside the chain (a child of the chest, the chain's root's
/// parent) is refused once the chain grows to take the chest in: it is
/// then below the chain's root, which would carry it twice. Before, the
/// check ran only when the follower or the hierarchy changed, not the
/// chain's length: no problem, and the control moved off the hand.
#[test]
fn a_follower_taken_into_a_lengthened_chain_is_refused() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::ZERO,
            Vec3::new(0.2, 0.0, 0.0),
            Vec3::new(0.3, 0.0, 0.0),
            Vec3::new(0.3, 0.0, 0.0),
        ],
    );
    let [chest, hand] = [bones[0], bones[3]];
    let control = app
        .world_mut()
        .spawn((Transform::from_xyz(0.8, 0.0, 0.05), ChildOf(chest)))
        .id();
    app.world_mut().entity_mut(hand).insert(CcdIk {
        target: IkTarget::Position(Vec3::new(0.1, 0.7, 0.0)),
        chain_length: 2,
        follower: Some(control),
        ..default()
    });
    run("two joints", &mut app, 3);
    let state = app.world().get::<IkChainState>(hand).unwrap();
    assert_ne!(state.problem(), Some(IkProblem::FollowerInChain(control)));
    app.world_mut().get_mut::<CcdIk>(hand).unwrap().chain_length = 3;
    let warnings = run("three joints", &mut app, 1);
    let state = app.world().get::<IkChainState>(hand).unwrap();
    assert_eq!(
        state.problem(),
        Some(IkProblem::FollowerInChain(control)),
        "{warnings:?}"
    );
}

/// A target that is the chain's own follower, or hangs below it, is
/// refused as a target in the chain is: the chain moves the follower, so
/// it would chase it. (Before, it was taken: the hand went to the control,
/// the control moved on with the hand, and `error()` said about 0.)
#[test]
fn a_target_on_the_chain_s_own_follower_is_refused() {
    let _serial = capture_warnings();
    for below in [false, true] {
        let mut app = headless_app();
        let bones = arm(&mut app);
        let control = app
            .world_mut()
            .spawn(Transform::from_xyz(0.3, 0.5, 0.2))
            .id();
        let target = if below {
            app.world_mut()
                .spawn((Transform::from_xyz(0.0, 0.05, 0.0), ChildOf(control)))
                .id()
        } else {
            control
        };
        app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
            target: IkTarget::Entity(target),
            follower: Some(control),
            ..default()
        });
        let rest = local_rotations(&app, &bones);
        run("a target on the follower", &mut app, 3);
        let state = app.world().get::<IkChainState>(bones[2]).unwrap();
        assert_eq!(
            state.problem(),
            Some(IkProblem::TargetInChain(target)),
            "below {below}"
        );
        assert!(largest_angle(&rest, &local_rotations(&app, &bones)) < 1e-6);
    }
}

/// A `TwoBoneIk` whose wrist takes its target's rotation, and a second
/// one from that wrist to the finger: it turns the wrist after the first
/// chain gave it the target's rotation, so the wrist is where it
/// should be but not turned as it should be. The two-bone chain says the
/// other chain moved it. Before, only distances were compared: `error()`
/// 0, no problem, the wrist 2.6 rad off its target's rotation. (The
/// finger's chain is added first: it is solved, and written, after.)
#[test]
fn a_taken_rotation_a_later_chain_turns_is_reported() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = arm(&mut app);
    let grip = Quat::from_rotation_x(0.7) * Quat::from_rotation_z(0.3);
    let target = app
        .world_mut()
        .spawn(Transform::from_translation(WRIST_TARGET).with_rotation(grip))
        .id();
    app.world_mut().entity_mut(bones[4]).insert(TwoBoneIk {
        target: IkTarget::Position(WRIST_TARGET + Vec3::new(0.1, -0.1, 0.05)),
        ..default()
    });
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Entity(target),
        match_target_rotation: true,
        ..default()
    });
    for _ in 0..3 {
        app.update();
    }
    let wrist = app
        .world()
        .get::<GlobalTransform>(bones[2])
        .unwrap()
        .rotation();
    let off = wrist.angle_between(grip);
    let state = app.world().get::<IkChainState>(bones[2]).unwrap();
    println!(
        "wrist {off} rad off its target's rotation: error() {}, {:?}",
        state.error(),
        state.problem()
    );
    assert!(
        off > 0.01,
        "the finger's chain should turn the wrist ({off})"
    );
    assert_eq!(state.problem(), Some(IkProblem::MovedByChain(bones[4])));
}

/// A follower off the wrist (a control bone at the root, 5 cm below and
/// 10 cm ahead of it, turned) of a chain under a mirroring parent: it
/// keeps its place and turn in the wrist's frame as the chain moves it,
/// as without the mirror. Before, it was turned by the solve's turn,
/// which under a mirror is not the wrist's: the control 3.3 cm off its
/// place by the wrist and its axes turned about 50 degrees off, no
/// problem.
#[test]
fn a_follower_off_the_end_under_a_mirror_keeps_its_offset() {
    for ccd in [false, true] {
        let _serial = capture_warnings();
        let mut app = headless_app();
        let (_, bones) = arm_under_scale(&mut app, Vec3::new(-1.0, 1.0, 1.0));
        let (moved, off, turned, _) =
            follower_kept_by_the_wrist(&mut app, bones[2], ccd, |app, before| {
                app.world_mut()
                    .spawn(
                        Transform::from_translation(
                            before.transform_point3(Vec3::new(0.0, -0.05, 0.1)),
                        )
                        .with_rotation(Quat::from_rotation_x(0.4)),
                    )
                    .id()
            });
        println!(
            "ccd {ccd}: the wrist moved {moved:.3}; the control {off:e} off its place, its axes {turned:e} off"
        );
        assert!(moved > 0.05, "ccd {ccd}: moved {moved}");
        assert!(off < 1e-4 && turned < 1e-4, "ccd {ccd}: {off}, {turned}");
    }
}

/// The wrist `wrist` reaching (two-bone, or CCD with `ccd`) for (0.3,
/// 0.5, 0.2), carrying the control `spawn_control` puts by the wrist as
/// found (its world pose given): how far the wrist moved, how far the
/// control ends off its place by the wrist and its axes off (the largest
/// element), and the warnings.
fn follower_kept_by_the_wrist(
    app: &mut App,
    wrist: Entity,
    ccd: bool,
    spawn_control: impl FnOnce(&mut App, bevy::math::Affine3A) -> Entity,
) -> (f32, f32, f32, Vec<String>) {
    app.update();
    let wrist_frame = |app: &App| app.world().get::<GlobalTransform>(wrist).unwrap().affine();
    let before = wrist_frame(app);
    let control = spawn_control(app, before);
    let in_wrist = |app: &App, wrist: bevy::math::Affine3A| {
        wrist.inverse()
            * app
                .world()
                .get::<GlobalTransform>(control)
                .unwrap()
                .affine()
    };
    app.update();
    let offset = in_wrist(app, before);
    let target = IkTarget::Position(Vec3::new(0.3, 0.5, 0.2));
    reach_carrying(app, wrist, ccd, target, control, 1.0);
    let warnings = run("a follower by the wrist", app, 5);
    let now_wrist = wrist_frame(app);
    let moved = now_wrist.translation.distance(before.translation);
    let now = in_wrist(app, now_wrist);
    let off = now.translation.distance(offset.translation);
    let turned = (now.matrix3 - offset.matrix3)
        .abs()
        .to_cols_array()
        .into_iter()
        .fold(0f32, f32::max);
    (moved, off, turned, warnings)
}

/// A follower whose own parent mirrors it (-1, 1, 1: a left copy of a
/// right hand's control), on a chain under no scale: carried by the
/// wrist as it turns, it keeps its offset from the wrist. (Before, it was
/// turned by the wrist's turn in its parent's rotation, which under the
/// mirror is not its frame's: its axes 0.89 off, no problem.)
#[test]
fn a_follower_under_a_mirror_of_its_own_keeps_its_offset() {
    for (ccd, scale) in [
        (false, Vec3::new(-1.0, 1.0, 1.0)),
        (true, Vec3::new(-1.0, 1.0, 1.0)),
        (false, Vec3::new(1.0, 1.0, -1.0)),
    ] {
        let _serial = capture_warnings();
        let mut app = headless_app();
        let bones = arm(&mut app);
        let (moved, off, turned, warnings) =
            follower_kept_by_the_wrist(&mut app, bones[2], ccd, |app, before| {
                let at = before.transform_point3(Vec3::new(0.0, -0.05, 0.1));
                let parent = app.world_mut().spawn(Transform::from_scale(scale)).id();
                app.world_mut()
                    .spawn((
                        Transform::from_translation(at / scale)
                            .with_rotation(Quat::from_rotation_x(0.4)),
                        ChildOf(parent),
                    ))
                    .id()
            });
        println!(
            "ccd {ccd}, {scale}: the wrist moved {moved:.3}; the control {off:e} off its place, its axes {turned:e} off"
        );
        assert!(moved > 0.05, "ccd {ccd}, {scale}: moved {moved}");
        assert!(
            off < 1e-4 && turned < 1e-4,
            "ccd {ccd}, {scale}: {off}, {turned}"
        );
        assert!(warnings.is_empty(), "{warnings:?}");
    }
}

/// A `CcdIk` whose hand takes its target's rotation as far as the hand's
/// limit allows (the limit holds it 2 rad short), its target out of reach
/// (what it says), beside a `TwoBoneIk` that is off on the arm's bones
/// (so the CCD chain is among those measured again): it is not said to be
/// moved by the other chain, which moved nothing. Before, its rotation off
/// its target's was blamed on the other chain (`MovedByChain`, over the
/// out-of-reach warning), as a limit's hold was told only by the
/// `EndRotationHeld` problem the other warning stood in for.
#[test]
fn a_rotation_held_by_a_limit_is_not_blamed_on_another_chain() {
    let _serial = capture_warnings();
    let mut app = headless_app();
    let bones = arm(&mut app);
    let target = app
        .world_mut()
        .spawn(Transform::from_xyz(2.0, 1.0, 0.5).with_rotation(Quat::from_rotation_x(2.0)))
        .id();
    app.world_mut().entity_mut(bones[3]).insert((
        CcdIk {
            target: IkTarget::Entity(target),
            chain_length: 2,
            match_target_rotation: true,
            ..default()
        },
        IkJointLimit::new(JointLimit::cone(Vec3::Y, 0.1, 0.1)),
    ));
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(WRIST_TARGET),
        enabled: false,
        ..default()
    });
    run("a held hand beside a chain that is off", &mut app, 3);
    let state = app.world().get::<IkChainState>(bones[3]).unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::TargetOutOfReach { .. })),
        "{:?}",
        state.problem()
    );
}
