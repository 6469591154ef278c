//! `AimIk` in the app: a walking mannequin's head and chest following a
//! target in the same frame, clamped, shared, speed-limited, blended; bad
//! input warned about with the animated pose kept.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::PreIkPose;
use bevy_ik_rig::mannequin::{Bone, MannequinBones, MannequinSpec};
use bevy_ik_rig::prelude::*;
use common::warnings::{capture_warnings, run};
use common::*;

/// The eye: a little up and forward of the head joint.
const EYE: Vec3 = Vec3::new(0.0, 0.09, 0.1);

/// A walking mannequin and a target entity; the head's local forward
/// axis (the character faces +Z in its rest pose).
fn walking_with_target(app: &mut App, target: Vec3) -> (MannequinBones, Entity, Vec3) {
    let spec = MannequinSpec::standard();
    let mannequin = walking_mannequin(app, &spec, Vec3::ZERO);
    let target = app
        .world_mut()
        .spawn(Transform::from_translation(target))
        .id();
    app.update();
    let head = app
        .world()
        .get::<GlobalTransform>(mannequin.get(Bone::Head))
        .unwrap()
        .rotation();
    (mannequin, target, head.inverse() * Vec3::Z)
}

fn aim_at(target: Entity, forward: Vec3, chain_length: usize) -> AimIk {
    AimIk {
        target: IkTarget::Entity(target),
        chain_length,
        axis: AimAxis {
            forward,
            up: Vec3::Y,
            offset: EYE,
        },
        ..default()
    }
}

/// The angle between two directions, accurate for tiny angles (an `acos`
/// of the dot product is not: it cannot tell apart angles below 5e-4).
fn angle(a: Vec3, b: Vec3) -> f32 {
    a.cross(b).length().atan2(a.dot(b))
}

/// The head's eye and aim direction, as propagated.
fn head_ray(app: &App, head: Entity, forward: Vec3) -> (Vec3, Vec3) {
    let pose = app.world().get::<GlobalTransform>(head).unwrap();
    let rotation = pose.rotation();
    (pose.translation() + rotation * EYE, rotation * forward)
}

/// A walking mannequin whose head (and its `chain_length - 1` parents)
/// looks at a target near (1, 1.8, 2): the app, the head, the target and
/// the head's local forward axis.
fn looking_head(chain_length: usize) -> (App, Entity, Entity, Vec3) {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(1.0, 1.8, 2.0));
    let head = mannequin.get(Bone::Head);
    app.world_mut()
        .entity_mut(head)
        .insert(aim_at(target, forward, chain_length));
    (app, head, target, forward)
}

/// Where a target flying to and fro in front of the character, rising
/// and falling by `rise`, is at `frame` (60 a second).
fn flying(frame: u32, rise: f32) -> Vec3 {
    let t = frame as f32 / 60.0;
    Vec3::new(1.5 * (1.3 * t).sin(), 1.6 + rise * (2.1 * t).sin(), 2.0)
}

/// Puts the target at `at`.
fn move_target(app: &mut App, target: Entity, at: Vec3) {
    app.world_mut()
        .get_mut::<Transform>(target)
        .unwrap()
        .translation = at;
}

/// How far `at` is from the ray along `forward` (local) from `entity`'s
/// origin, as propagated, and how far from that origin.
fn ray_miss(app: &App, entity: Entity, forward: Vec3, at: Vec3) -> (f32, f32) {
    let pose = app.world().get::<GlobalTransform>(entity).unwrap();
    let (origin, ray) = (pose.translation(), pose.rotation() * forward);
    let offset = at - origin;
    let miss = (offset - ray * offset.dot(ray).max(0.0)).length();
    (miss, offset.length())
}

/// Asserts `eye`'s ray (its local `forward`) passes within 1e-4 x
/// distance of `at`, and that its `error()` says how far, as propagated.
fn assert_eye_on(app: &App, eye: Entity, forward: Vec3, at: Vec3, when: &str) {
    let (miss, distance) = ray_miss(app, eye, forward, at);
    let state = app.world().get::<IkChainState>(eye).unwrap();
    assert!(
        miss < 1e-4 * distance && (state.error() - miss).abs() < 1e-5,
        "{when}: error() {}, miss {miss}",
        state.error()
    );
}

/// The head's world rotation in the animated pose of this frame: the
/// chain root's parent as propagated, then the pre-IK local rotations.
fn animated_head_rotation(app: &App, mannequin: &MannequinBones) -> Quat {
    let chest = mannequin.get(Bone::Chest);
    let parent = app.world().get::<ChildOf>(chest).unwrap().parent();
    let mut rotation = app
        .world()
        .get::<GlobalTransform>(parent)
        .unwrap()
        .rotation();
    for bone in [Bone::Chest, Bone::Neck, Bone::Head] {
        let entity = mannequin.get(bone);
        rotation *= match app.world().get::<PreIkPose>(entity) {
            Some(pose) => pose.rotation(),
            None => app.world().get::<Transform>(entity).unwrap().rotation,
        };
    }
    rotation
}

#[test]
fn the_head_looks_at_a_flying_target_in_the_same_frame() {
    let (mut app, head, target, forward) = looking_head(3);
    let mut worst_angle = 0.0f32;
    let mut worst_miss = 0.0f32;
    for frame in 0..120 {
        // Around the front of the character, up and down.
        let at = flying(frame, 0.5);
        move_target(&mut app, target, at);
        app.update();
        assert_all_transforms_finite(&mut app);
        let (eye, aim) = head_ray(&app, head, forward);
        let angle = angle(aim, at - eye);
        let state = app.world().get::<IkChainState>(head).unwrap();
        assert_eq!(state.problem(), None);
        assert!(!state.aim_clamped());
        let offset = at - eye;
        let miss = (offset - aim * offset.dot(aim)).length();
        worst_angle = worst_angle.max(angle);
        worst_miss = worst_miss.max(miss / offset.length());
        // error() is where the ray went, as written.
        assert!(
            (state.error() - miss).abs() < 1e-5,
            "{} vs {miss}",
            state.error()
        );
    }
    println!(
        "head aim over 120 walking frames: worst angle {worst_angle:.2e} rad, worst miss {worst_miss:.2e} x distance"
    );
    assert!(worst_angle < 1e-4, "{worst_angle}");
    assert!(worst_miss < 1e-4, "{worst_miss}");
}

#[test]
fn the_clamp_holds_for_a_target_behind() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(0.6, 1.7, -3.0));
    let head = mannequin.get(Bone::Head);
    let cone = 60f32.to_radians();
    app.world_mut().entity_mut(head).insert(AimIk {
        clamp: AimClamp::cone(cone),
        ..aim_at(target, forward, 3)
    });
    let mut worst = 0.0f32;
    for _ in 0..60 {
        app.update();
        let animated = animated_head_rotation(&app, &mannequin) * forward;
        let (_, aim) = head_ray(&app, head, forward);
        let turned = angle(aim, animated);
        worst = worst.max((turned - cone).abs());
        assert!(app.world().get::<IkChainState>(head).unwrap().aim_clamped());
    }
    println!("clamped at 60 deg: worst distance from the boundary {worst:.2e} rad");
    assert!(worst < 1e-4, "{worst}");
}

/// A clamped head looking at a target ahead, the target then jumping
/// behind it: the head turns to the cone's boundary. Before, the hold
/// behind kept last frame's direction itself: the head went on looking
/// ahead (the animation's way) while the target stayed behind.
#[test]
fn the_clamp_holds_for_a_target_that_jumps_behind() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(0.3, 1.7, 3.0));
    let head = mannequin.get(Bone::Head);
    let cone = 60f32.to_radians();
    app.world_mut().entity_mut(head).insert(AimIk {
        clamp: AimClamp::cone(cone),
        ..aim_at(target, forward, 3)
    });
    for _ in 0..5 {
        app.update();
    }
    app.world_mut()
        .get_mut::<Transform>(target)
        .unwrap()
        .translation = Vec3::new(0.4, 1.7, -3.0);
    let mut worst = 0.0f32;
    for _ in 0..30 {
        app.update();
        let animated = animated_head_rotation(&app, &mannequin) * forward;
        let (_, aim) = head_ray(&app, head, forward);
        worst = worst.max((angle(aim, animated) - cone).abs());
        assert!(app.world().get::<IkChainState>(head).unwrap().aim_clamped());
    }
    println!("jumped behind, clamped at 60 deg: worst distance from the boundary {worst:.2e} rad");
    assert!(worst < 1e-4, "{worst}");
}

/// A clamped aim whose target turns NaN: stopped, it says it holds no
/// clamp, draws no cone (no animated ray) and measures nothing (before,
/// it kept last frame's clamp and ray).
#[test]
fn a_stopped_aim_holds_no_clamp() {
    let _guard = capture_warnings();
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(0.6, 1.7, -3.0));
    let head = mannequin.get(Bone::Head);
    app.world_mut().entity_mut(head).insert(AimIk {
        clamp: AimClamp::cone(60f32.to_radians()),
        ..aim_at(target, forward, 3)
    });
    run("clamped", &mut app, 3);
    let state = |app: &App| app.world().get::<IkChainState>(head).unwrap().clone();
    assert!(state(&app).aim_clamped());
    assert!(state(&app).aim_animated_ray().is_some());
    app.world_mut().get_mut::<AimIk>(head).unwrap().target = IkTarget::Position(Vec3::NAN);
    run("a NaN target", &mut app, 1);
    let stopped = state(&app);
    assert_eq!(stopped.problem(), Some(IkProblem::NonFiniteTarget));
    assert!(!stopped.aim_clamped());
    assert_eq!(stopped.aim_animated_ray(), None);
    assert_eq!(stopped.error(), f32::INFINITY);
}

#[test]
fn each_joint_takes_its_share_of_the_turn() {
    let mut app = headless_app();
    // Far to the left, at eye height: a yaw of about 70 degrees.
    let far =
        Vec3::new(70f32.to_radians().sin(), 0.0, 70f32.to_radians().cos()) * 200.0 + Vec3::Y * 1.6;
    let (mannequin, target, forward) = walking_with_target(&mut app, far);
    let head = mannequin.get(Bone::Head);
    app.world_mut().entity_mut(head).insert(AimIk {
        shares: vec![1.0, 1.0, 2.0],
        ..aim_at(target, forward, 3)
    });
    app.update();
    app.update();
    let turned: Vec<f32> = [Bone::Chest, Bone::Neck, Bone::Head]
        .iter()
        .map(|bone| {
            let entity = mannequin.get(*bone);
            let before = app.world().get::<PreIkPose>(entity).unwrap().rotation();
            let after = app.world().get::<Transform>(entity).unwrap().rotation;
            before.angle_between(after).to_degrees()
        })
        .collect();
    let total: f32 = turned.iter().sum();
    let head_turn = (animated_head_rotation(&app, &mannequin) * forward)
        .angle_between(head_ray(&app, head, forward).1)
        .to_degrees();
    println!("shares 1:1:2 of a {head_turn:.2} deg turn: {turned:?} (sum {total:.2})");
    assert!(
        (total - head_turn).abs() < 0.5,
        "{turned:?} sum to {total}, not {head_turn}"
    );
    for (angle, share) in turned.iter().zip([0.25, 0.25, 0.5]) {
        assert!((angle / total - share).abs() < 0.02, "{turned:?}");
    }
}

#[test]
fn weight_zero_is_the_animation_bit_for_bit() {
    let run = |with_aim: bool| {
        let mut app = headless_app();
        let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(2.0, 1.0, 1.0));
        if with_aim {
            app.world_mut()
                .entity_mut(mannequin.get(Bone::Head))
                .insert(AimIk {
                    weight: 0.0,
                    ..aim_at(target, forward, 3)
                });
        }
        for _ in 0..30 {
            app.update();
        }
        local_rotations(&app, &mannequin.bones)
    };
    assert_eq!(run(true), run(false));
}

#[test]
fn the_speed_limit_holds_frame_by_frame() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(0.0, 1.6, 3.0));
    let head = mannequin.get(Bone::Head);
    let speed = 90f32.to_radians();
    app.world_mut().entity_mut(head).insert(AimIk {
        max_speed: speed,
        ..aim_at(target, forward, 1)
    });
    app.update();
    // The target jumps to the side: the head turns toward it at 90 deg/s.
    app.world_mut()
        .get_mut::<Transform>(target)
        .unwrap()
        .translation = Vec3::new(3.0, 1.6, 0.5);
    let step = speed * FRAME.as_secs_f32();
    let mut last: Option<Vec3> = None;
    let mut worst = 0.0f32;
    for _ in 0..90 {
        app.update();
        // The aim in the animated head's frame: the turn IK added.
        let relative =
            animated_head_rotation(&app, &mannequin).inverse() * head_ray(&app, head, forward).1;
        if let Some(last) = last {
            worst = worst.max(relative.angle_between(last));
        }
        last = Some(relative);
    }
    println!(
        "speed limit {:.2} deg per frame: worst step {:.3} deg",
        step.to_degrees(),
        worst.to_degrees()
    );
    assert!(worst <= step * 1.01 + 1e-4, "{worst} > {step}");
    // And it got there.
    let state = app.world().get::<IkChainState>(head).unwrap();
    assert!(!state.aim_clamped() && state.error() < 1e-4);
}

/// A turret with a clamp of 120 degrees (a cone, or a yaw box) and a
/// speed limit of 4 degrees a frame, held at the clamp's edge on one side
/// (its target at yaw +150), its target then moved to yaw -150: it goes
/// round to the other edge within the clamp and the speed limit every
/// frame (round the cone's axis, or through straight ahead in the box).
/// Before, the step took the great circle between the two edges, through
/// straight behind: up to 60 degrees outside the clamp for about 15
/// frames.
#[test]
fn a_speed_limited_turn_keeps_within_a_wide_clamp() {
    let wide = 120f32.to_radians();
    let clamps = [
        AimClamp::cone(wide),
        AimClamp {
            yaw: wide,
            ..AimClamp::NONE
        },
    ];
    for clamp in clamps {
        speed_limited_turn_within(clamp, wide);
    }
}

/// In a wide clamp with a speed limit, a target straight ahead but 40
/// degrees up (no yaw to go round by) is reached at the speed limit: the
/// step round a wide clamp is taken only where the great circle leaves it
/// (a first try took it for any step of no yaw, and the aim stood still).
#[test]
fn a_speed_limited_pitch_in_a_wide_clamp_gets_there() {
    let wide = 120f32.to_radians();
    let up = 40f32.to_radians();
    for clamp in [
        AimClamp::cone(wide),
        AimClamp {
            yaw: wide,
            ..AimClamp::NONE
        },
    ] {
        let mut app = headless_app();
        let target = 2.0 * Vec3::new(0.0, up.sin(), up.cos());
        let turret = speed_limited_turret(&mut app, clamp, target, 4f32.to_radians());
        for _ in 0..20 {
            app.update();
        }
        let forward = app.world().get::<Transform>(turret).unwrap().rotation * Vec3::Z;
        let pitch = forward.y.asin();
        assert!((pitch - up).abs() < 1e-3, "{clamp:?}: pitch {pitch}");
        // Held at the clamp's edge (yaw 120, its target at 150), then the
        // target put 40 degrees up at the edge's yaw.
        let at = |yaw: f32, pitch: f32| {
            2.0 * Vec3::new(
                yaw.sin() * pitch.cos(),
                pitch.sin(),
                yaw.cos() * pitch.cos(),
            )
        };
        app.world_mut().get_mut::<AimIk>(turret).unwrap().target =
            IkTarget::Position(at(150f32.to_radians(), 0.0));
        for _ in 0..60 {
            app.update();
        }
        app.world_mut().get_mut::<AimIk>(turret).unwrap().target = IkTarget::Position(at(wide, up));
        for _ in 0..20 {
            app.update();
        }
        let forward = app.world().get::<Transform>(turret).unwrap().rotation * Vec3::Z;
        let wanted = at(wide, up).normalize();
        assert!(
            angle(forward, wanted) < 1e-3,
            "{clamp:?}: from the edge, {forward} against {wanted}"
        );
    }
}

/// A speed-limited turn in a clamp with a yaw/pitch box whose great
/// circle leaves it: a pitch limit's band (from 30 degrees up ahead to 30
/// degrees up behind, over the top), and a wide cone with a wide yaw box
/// (edge to edge), stays within the clamp and within the speed limit each
/// frame, and gets there. (Before, the band's great-circle step went over
/// the top, 60 degrees out of it, and 3.7 degrees out going round behind;
/// the wide cone's step round its axis went 75.7 degrees out of the box.)
#[test]
fn a_speed_limited_turn_keeps_within_a_yaw_and_pitch_box() {
    let at = |yaw: f32, pitch: f32| {
        let (yaw, pitch) = (yaw.to_radians(), pitch.to_radians());
        Vec3::new(
            yaw.sin() * pitch.cos(),
            pitch.sin(),
            yaw.cos() * pitch.cos(),
        )
    };
    let band = AimClamp {
        pitch: 30f32.to_radians(),
        ..AimClamp::NONE
    };
    let cone_and_box = AimClamp {
        cone: 120f32.to_radians(),
        yaw: 100f32.to_radians(),
        ..AimClamp::NONE
    };
    for (clamp, from, to) in [
        (band, at(0.0, 30.0), at(180.0, 30.0)),
        (band, at(-150.0, 30.0), at(150.0, 30.0)),
        (cone_and_box, at(100.0, 0.0), at(-100.0, 0.0)),
    ] {
        let outside = |aim: Vec3| {
            let cone = aim.angle_between(Vec3::Z) - clamp.cone;
            let yaw = aim.x.atan2(aim.z).abs() - clamp.yaw;
            let pitch = aim.y.clamp(-1.0, 1.0).asin().abs() - clamp.pitch;
            cone.max(yaw).max(pitch).max(0.0)
        };
        let step = 4f32.to_radians();
        let mut app = headless_app();
        let turret = speed_limited_turret(&mut app, clamp, 2.0 * from, step);
        let forward = |app: &App| app.world().get::<Transform>(turret).unwrap().rotation * Vec3::Z;
        for _ in 0..60 {
            app.update();
        }
        let mut last = forward(&app);
        assert!(angle(last, from) < 1e-3, "{clamp:?}: at {last}, not {from}");
        app.world_mut().get_mut::<AimIk>(turret).unwrap().target = IkTarget::Position(2.0 * to);
        let (mut widest, mut longest) = (0f32, 0f32);
        for _ in 0..120 {
            app.update();
            let now = forward(&app);
            widest = widest.max(outside(now));
            longest = longest.max(angle(now, last));
            last = now;
        }
        println!(
            "{clamp:?} from {from} to {to}: {:.4} deg outside at most, longest step {:.4} deg (limit 4)",
            widest.to_degrees(),
            longest.to_degrees()
        );
        assert!(
            widest <= 1e-4,
            "{clamp:?}: {} deg outside",
            widest.to_degrees()
        );
        assert!(
            longest <= step * 1.01 + 1e-4,
            "{clamp:?}: a step of {longest} rad"
        );
        assert!(
            angle(last, to) < 1e-3,
            "{clamp:?}: ended at {last}, not {to}"
        );
    }
}

/// A turret at the origin (its forward +Z) aiming at `target` within
/// `clamp`, turning at most `step` radians a frame (at 60 frames a
/// second).
fn speed_limited_turret(app: &mut App, clamp: AimClamp, target: Vec3, step: f32) -> Entity {
    let turret = app.world_mut().spawn(Transform::default()).id();
    app.world_mut().entity_mut(turret).insert(AimIk {
        target: IkTarget::Position(target),
        clamp,
        max_speed: step * 60.0,
        ..default()
    });
    turret
}

/// [`a_speed_limited_turn_keeps_within_a_wide_clamp`] for one clamp that
/// lets the aim `wide` from straight ahead at yaw 150.
fn speed_limited_turn_within(clamp: AimClamp, wide: f32) {
    let mut app = headless_app();
    let step = 4f32.to_radians();
    let at_yaw = |degrees: f32| {
        let yaw = degrees.to_radians();
        2.0 * Vec3::new(yaw.sin(), 0.0, yaw.cos())
    };
    let turret = speed_limited_turret(&mut app, clamp, at_yaw(150.0), step);
    let forward = |app: &App| app.world().get::<Transform>(turret).unwrap().rotation * Vec3::Z;
    for _ in 0..40 {
        app.update();
    }
    let mut last = forward(&app);
    assert!(
        (angle(last, Vec3::Z) - wide).abs() < 1e-3,
        "{clamp:?}: {last}"
    );
    app.world_mut().get_mut::<AimIk>(turret).unwrap().target = IkTarget::Position(at_yaw(-150.0));
    let (mut widest, mut longest) = (0f32, 0f32);
    for _ in 0..90 {
        app.update();
        let now = forward(&app);
        widest = widest.max(angle(now, Vec3::Z));
        longest = longest.max(angle(now, last));
        last = now;
    }
    println!(
        "{clamp:?}: widest {:.3} deg (clamp {:.1}), longest step {:.4} deg (limit {:.1})",
        widest.to_degrees(),
        wide.to_degrees(),
        longest.to_degrees(),
        step.to_degrees()
    );
    assert!(
        widest <= wide + 1e-4,
        "{clamp:?}: {} deg outside",
        (widest - wide).to_degrees()
    );
    assert!(
        longest <= step * 1.01 + 1e-4,
        "{clamp:?}: {longest} > {step}"
    );
    // And it got to the other edge.
    let wanted = Vec3::new(-wide.sin(), 0.0, wide.cos());
    assert!(angle(last, wanted) < 1e-3, "{clamp:?}: {last}");
}

#[test]
fn arms_solve_against_the_turned_body() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(2.0, 1.4, 1.0));
    let hand_target = app
        .world_mut()
        .spawn(Transform::from_xyz(0.35, 1.1, 0.35))
        .id();
    app.world_mut()
        .entity_mut(mannequin.get(Bone::Head))
        .insert(AimIk {
            world_up: Some(Vec3::Y),
            ..aim_at(target, forward, 3)
        });
    let hand = mannequin.get(Bone::HandL);
    app.world_mut().entity_mut(hand).insert(TwoBoneIk {
        target: IkTarget::Entity(hand_target),
        ..default()
    });
    for _ in 0..30 {
        app.update();
        let at = global_translation(&app, hand);
        let state = app.world().get::<IkChainState>(hand).unwrap();
        let wanted = global_translation(&app, hand_target);
        assert!(at.distance(wanted) < 1e-4, "hand {}", at.distance(wanted));
        assert!((state.error() - at.distance(wanted)).abs() < 1e-4);
    }
}

/// One bad-input case: `aim` on the head for 10 frames; the warnings, the
/// problem, and whether every bone kept the animated pose.
fn bad_aim(aim: impl FnOnce(Entity, Vec3) -> AimIk) -> (Vec<String>, Option<IkProblem>, bool) {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(1.0, 1.6, 2.0));
    let mut animated = headless_app();
    let (plain, _, _) = walking_with_target(&mut animated, Vec3::new(1.0, 1.6, 2.0));
    let head = mannequin.get(Bone::Head);
    let component = aim(target, forward);
    app.world_mut().entity_mut(head).insert(component);
    let warnings = run("bad aim", &mut app, 10);
    for _ in 0..10 {
        animated.update();
    }
    let kept = local_rotations(&app, &mannequin.bones) == local_rotations(&animated, &plain.bones);
    let problem = app.world().get::<IkChainState>(head).unwrap().problem();
    (warnings, problem, kept)
}

#[test]
fn a_nan_target_is_warned_about_and_the_pose_kept() {
    let _guard = capture_warnings();
    let (warnings, problem, kept) = bad_aim(|_, forward| AimIk {
        target: IkTarget::Position(Vec3::NAN),
        ..aim_at(Entity::PLACEHOLDER, forward, 3)
    });
    assert_eq!(problem, Some(IkProblem::NonFiniteTarget));
    assert!(kept);
    assert!(
        warnings.iter().any(|w| w.contains("NaN or infinite")),
        "{warnings:?}"
    );
}

#[test]
fn a_target_at_the_eye_keeps_the_animated_pose() {
    let _guard = capture_warnings();
    let mut app = headless_app();
    let (mannequin, _, forward) = walking_with_target(&mut app, Vec3::ZERO);
    let head = mannequin.get(Bone::Head);
    // A target riding on the head, exactly at the eye.
    let eye = app
        .world_mut()
        .spawn((Transform::from_translation(EYE), ChildOf(head)))
        .id();
    app.world_mut()
        .entity_mut(head)
        .insert(aim_at(eye, forward, 1));
    let warnings = run("target at the eye", &mut app, 10);
    let state = app.world().get::<IkChainState>(head).unwrap();
    // The target hangs below the aiming bone: it would chase itself.
    assert_eq!(state.problem(), Some(IkProblem::TargetInChain(eye)));
    assert!(
        warnings.iter().any(|w| w.contains("chase itself")),
        "{warnings:?}"
    );

    // A fixed target where the animated eye is: no direction to aim in.
    // The walk is paused, so the eye stands still.
    for mut player in app
        .world_mut()
        .query::<&mut AnimationPlayer>()
        .iter_mut(app.world_mut())
    {
        player.pause_all();
    }
    app.update();
    // (Still the target in the chain: the animated pose.)
    let animated = app.world().get::<Transform>(head).unwrap().rotation;
    let head_at = global_translation(&app, head);
    let eye_at = head_at + animated_head_rotation(&app, &mannequin) * EYE;
    app.world_mut().get_mut::<AimIk>(head).unwrap().target = IkTarget::Position(eye_at);
    app.update();
    let state = app.world().get::<IkChainState>(head).unwrap();
    let now = app.world().get::<Transform>(head).unwrap().rotation;
    assert_eq!(state.problem(), Some(IkProblem::TargetAtRoot));
    assert_eq!(now, animated);
}

#[test]
fn an_up_axis_along_the_aim_is_refused() {
    let _guard = capture_warnings();
    let (warnings, problem, kept) = bad_aim(|target, forward| AimIk {
        axis: AimAxis {
            forward,
            up: forward * 2.0,
            offset: EYE,
        },
        ..aim_at(target, forward, 3)
    });
    assert!(matches!(problem, Some(IkProblem::InvalidSetting(what)) if what.contains("parallel")));
    assert!(kept);
    assert!(
        warnings.iter().any(|w| w.contains("not parallel")),
        "{warnings:?}"
    );
}

/// A `world_up` the aim could not use is refused, not dropped in silence
/// (before, one so long its squared length overflows passed the check and
/// the roll was left as animated).
#[test]
fn a_world_up_too_long_to_use_is_refused() {
    let _guard = capture_warnings();
    let (warnings, problem, kept) = bad_aim(|target, forward| AimIk {
        world_up: Some(Vec3::Y * 1e20),
        ..aim_at(target, forward, 3)
    });
    assert!(matches!(problem, Some(IkProblem::InvalidSetting(what)) if what.contains("world_up")));
    assert!(kept);
    assert!(
        warnings.iter().any(|w| w.contains("`world_up`")),
        "{warnings:?}"
    );
}

/// A chain length of 0 (before, aimed as 1 without a word).
#[test]
fn a_chain_length_of_zero_is_refused() {
    let _guard = capture_warnings();
    let (warnings, problem, kept) = bad_aim(|target, forward| aim_at(target, forward, 0));
    assert!(
        matches!(problem, Some(IkProblem::InvalidSetting(what)) if what.contains("chain_length"))
    );
    assert!(kept);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

#[test]
fn shares_of_the_wrong_length_are_refused() {
    let _guard = capture_warnings();
    let (warnings, problem, kept) = bad_aim(|target, forward| AimIk {
        shares: vec![1.0, 2.0],
        ..aim_at(target, forward, 3)
    });
    assert!(matches!(problem, Some(IkProblem::InvalidSetting(what)) if what.contains("shares")));
    assert!(kept);
    assert!(
        warnings.iter().any(|w| w.contains("one share per joint")),
        "{warnings:?}"
    );
}

/// A turret whose muzzle is 0.5 ahead of its pivot, its target nearer the
/// pivot than that: 0.3 straight ahead (between the pivot and the muzzle)
/// or 0.28 away at 45 degrees. No ray from the muzzle passes through it,
/// so the turret points at it from the pivot, within its clamp, and says
/// `AimTargetTooClose`. Before, it pointed from the muzzle: half a turn
/// away from the target ahead, and a clamp, which then held it at its
/// edge, dropped the problem (`problem()` None, `aim_clamped()` true).
#[test]
fn a_target_nearer_than_the_muzzle_is_pointed_at_from_the_pivot() {
    let _guard = capture_warnings();
    let ahead = Vec3::new(0.0, 0.0, 0.3);
    let aside = Vec3::new(0.2, 0.0, 0.2);
    let cases = [
        (AimClamp::NONE, ahead, 0.0),
        (AimClamp::cone(60f32.to_radians()), ahead, 0.0),
        (AimClamp::NONE, aside, 45.0),
        (AimClamp::cone(30f32.to_radians()), aside, 30.0),
    ];
    for (clamp, at, degrees) in cases {
        let mut app = headless_app();
        let turret = app.world_mut().spawn(Transform::default()).id();
        app.world_mut().entity_mut(turret).insert(AimIk {
            target: IkTarget::Position(at),
            axis: AimAxis {
                forward: Vec3::Z,
                up: Vec3::Y,
                offset: Vec3::new(0.0, 0.0, 0.5),
            },
            clamp,
            ..default()
        });
        run("a near target", &mut app, 5);
        let forward = app.world().get::<Transform>(turret).unwrap().rotation * Vec3::Z;
        let toward = at.with_y(0.0).normalize();
        // Turned toward the target, by the angle its clamp allows.
        assert!(
            (angle(forward, Vec3::Z).to_degrees() - degrees).abs() < 1e-3
                && forward.dot(toward) >= Vec3::Z.dot(toward) - 1e-6,
            "{clamp:?} {at}: forward {forward}"
        );
        let state = app.world().get::<IkChainState>(turret).unwrap();
        assert_eq!(
            state.problem(),
            Some(IkProblem::AimTargetTooClose),
            "{clamp:?} {at}"
        );
    }
}

#[test]
fn a_zero_offset_aims_from_the_joint() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(-1.0, 2.2, 1.5));
    let head = mannequin.get(Bone::Head);
    app.world_mut().entity_mut(head).insert(AimIk {
        axis: AimAxis {
            forward,
            up: Vec3::Y,
            offset: Vec3::ZERO,
        },
        ..aim_at(target, forward, 1)
    });
    for _ in 0..10 {
        app.update();
    }
    let pose = app.world().get::<GlobalTransform>(head).unwrap();
    let aim = pose.rotation() * forward;
    let to_target = global_translation(&app, target) - pose.translation();
    assert!(angle(aim, to_target) < 1e-4);
    let state = app.world().get::<IkChainState>(head).unwrap();
    assert_eq!(state.problem(), None);
}

/// Heads of the third-party characters, walking: the KayKit mannequin
/// (about 1 m tall) and Quaternius'
/// `Character.glb` (x100 armature, bones 0.01 long). The aim is exact in
/// the frame it is solved, under the scaled armature too. Skipped, with a
/// message, without `../shared/assets`.
#[test]
fn heads_of_real_characters_look_at_the_target() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
    if !dir.join("quaternius/Character.glb").exists() || !dir.join("kaykit_mannequin").exists() {
        println!("skipping: ../shared/assets (third-party test characters) is not here");
        return;
    }
    let dir = dir.canonicalize().unwrap();
    for (file, clip_file, clip, head_name) in [
        (
            "kaykit_mannequin/mannequin.glb",
            "kaykit_mannequin/Med_MovementBasic.glb",
            "Rig_Medium|Walking_A",
            "head",
        ),
        (
            "quaternius/Character.glb",
            "quaternius/Character.glb",
            "CharacterArmature|Walk",
            "Head",
        ),
    ] {
        let mut app = gltf_app(&dir, |_| {});
        let (root, _) = spawn_gltf_scene(&mut app, file);
        let clip = named_clip(&mut app, clip_file, clip);
        let mut players = app
            .world_mut()
            .query_filtered::<Entity, With<AnimationPlayer>>();
        let player = players.iter(app.world()).next();
        match player {
            Some(player) => play_on_player(&mut app, player, clip),
            None => {
                let rig = find_named(&mut app, root, "Rig_Medium").unwrap();
                play_on_unanimated_rig(&mut app, rig, clip);
            }
        }
        app.update();
        let head = find_named(&mut app, root, head_name).unwrap();
        let head_pose = app.world().get::<GlobalTransform>(head).unwrap();
        let (_, rotation, at) = head_pose.to_scale_rotation_translation();
        // Whatever the rig's axes: the head's local axis that points to
        // world +Z now, a target ahead and to the side, an eye 5 cm up.
        let forward = rotation.inverse() * Vec3::Z;
        let up = rotation.inverse() * Vec3::Y;
        let offset = rotation.inverse() * Vec3::new(0.0, 0.05, 0.05);
        let target = app
            .world_mut()
            .spawn(Transform::from_translation(at + Vec3::new(0.6, 0.2, 1.5)))
            .id();
        app.world_mut().entity_mut(head).insert(AimIk {
            target: IkTarget::Entity(target),
            chain_length: 3,
            axis: AimAxis {
                forward,
                up,
                offset,
            },
            world_up: Some(Vec3::Y),
            ..default()
        });
        let mut worst = 0.0f32;
        for _ in 0..60 {
            app.update();
            assert_all_transforms_finite(&mut app);
            let pose = app.world().get::<GlobalTransform>(head).unwrap();
            let (_, rotation, position) = pose.to_scale_rotation_translation();
            let eye = position + rotation * offset;
            let aimed = angle(rotation * forward, global_translation(&app, target) - eye);
            worst = worst.max(aimed);
            let state = app.world().get::<IkChainState>(head).unwrap();
            assert_eq!(state.problem(), None, "{file}");
        }
        println!("{file}: head aimed within {worst:.2e} rad over 60 walking frames");
        assert!(worst < 1e-4, "{file}: {worst}");
    }
}

#[test]
fn heads_aimed_in_lanes_look_at_their_own_targets() {
    // Twelve walking mannequins, each head alone (a one-joint chain, the
    // ones the system aims eight at a time) looking at its own target, half
    // of them kept level: every ray passes through its target as written.
    let mut app = headless_app();
    let spec = MannequinSpec::standard();
    let heads: Vec<(Entity, Entity, Vec3)> = (0..12)
        .map(|index| {
            let at = Vec3::new(index as f32 * 1.5, 0.0, 0.0);
            let mannequin = walking_mannequin(&mut app, &spec, at);
            let target = app
                .world_mut()
                .spawn(Transform::from_translation(at + Vec3::new(1.0, 1.8, 2.0)))
                .id();
            (mannequin.get(Bone::Head), target, at)
        })
        .collect();
    app.update();
    for (index, &(head, target, _)) in heads.iter().enumerate() {
        let rotation = app.world().get::<GlobalTransform>(head).unwrap().rotation();
        let forward = rotation.inverse() * Vec3::Z;
        app.world_mut().entity_mut(head).insert(AimIk {
            world_up: (index % 2 == 0).then_some(Vec3::Y),
            ..aim_at(target, forward, 1)
        });
    }
    let mut worst = 0.0f32;
    for frame in 0..30 {
        let t = frame as f32 / 60.0;
        for (index, &(_, target, at)) in heads.iter().enumerate() {
            let phase = t * 1.7 + index as f32;
            app.world_mut()
                .get_mut::<Transform>(target)
                .unwrap()
                .translation = at + Vec3::new(2.0 * phase.sin(), 1.6 + 0.4 * phase.cos(), 2.0);
        }
        app.update();
        assert_all_transforms_finite(&mut app);
        for &(head, target, _) in &heads {
            let forward = app.world().get::<AimIk>(head).unwrap().axis.forward;
            let (eye, aim) = head_ray(&app, head, forward);
            let at = app.world().get::<Transform>(target).unwrap().translation;
            let state = app.world().get::<IkChainState>(head).unwrap();
            assert_eq!(state.problem(), None);
            let offset = at - eye;
            let miss = (offset - aim * offset.dot(aim)).length();
            assert!(
                (state.error() - miss).abs() < 1e-5,
                "{} vs {miss}",
                state.error()
            );
            worst = worst.max(angle(aim, offset));
        }
    }
    println!("12 heads over 30 walking frames: worst angle {worst:.2e} rad");
    assert!(worst < 1e-4, "{worst}");
}

/// An eye as a child of the head, at the eye's offset, looking along the
/// head's forward axis (an eyeball mesh would hang from it).
fn eye_under(app: &mut App, head: Entity, side: f32, forward: Vec3) -> Entity {
    let at = EYE + Vec3::new(side, 0.0, 0.0);
    app.world_mut()
        .spawn((
            Transform::from_translation(at).looking_to(forward, Vec3::Y),
            ChildOf(head),
        ))
        .id()
}

/// An eye's aim at `target`: its -Z (see [`eye_under`]) on it.
fn eye_aim(target: Entity) -> AimIk {
    AimIk {
        target: IkTarget::Entity(target),
        axis: AimAxis {
            forward: Vec3::NEG_Z,
            up: Vec3::Y,
            offset: Vec3::ZERO,
        },
        ..default()
    }
}

#[test]
fn eyes_aim_from_the_turned_head_in_the_same_frame() {
    let (mut app, head, target, forward) = looking_head(2);
    // An eye's `looking_to` turns its -Z onto `forward`.
    let eyes = [-0.03, 0.03].map(|side| eye_under(&mut app, head, side, forward));
    for eye in eyes {
        app.world_mut().entity_mut(eye).insert(AimIk {
            clamp: AimClamp::cone(0.6),
            ..eye_aim(target)
        });
    }
    let mut worst = 0.0f32;
    for frame in 0..90 {
        let at = flying(frame, 0.4);
        move_target(&mut app, target, at);
        app.update();
        for eye in eyes {
            let (miss, distance) = ray_miss(&app, eye, Vec3::NEG_Z, at);
            let state = app.world().get::<IkChainState>(eye).unwrap();
            assert_eq!(state.problem(), None, "frame {frame}");
            // What the eye reports is where it looks, as written and
            // propagated: after the head turned.
            assert!(
                (state.error() - miss).abs() < 1e-5,
                "frame {frame}: error() {} but the eye misses by {miss}",
                state.error()
            );
            worst = worst.max(miss / distance);
        }
    }
    println!("eyes under the aimed head: worst miss {worst:.2e} x distance");
    assert!(worst < 1e-4, "{worst}");
}

/// An eye under the aimed head is still aimed after it once its
/// `chain_length` was too long for a frame and then mended, and once the
/// head's aim was taken off and put back. (Before, the waves were
/// numbered again only when a chain's length differed from its joints as
/// last found: the mended eye, and the eye under the head put back, were
/// aimed before the head turned, with `error()` about 0 and the ray off.)
#[test]
fn an_eye_stays_after_the_head_through_a_bad_length_and_a_head_put_back() {
    type Edit = fn(&mut App, Entity, Entity);
    let edits: [(&str, Edit); 2] = [
        ("the eye's chain_length 50, then 1", |app, _, eye| {
            app.world_mut().get_mut::<AimIk>(eye).unwrap().chain_length = 50;
            app.update();
            app.world_mut().get_mut::<AimIk>(eye).unwrap().chain_length = 1;
        }),
        ("the head's AimIk taken off and put back", |app, head, _| {
            let aim = app.world_mut().entity_mut(head).take::<AimIk>().unwrap();
            app.update();
            app.world_mut().entity_mut(head).insert(aim);
        }),
    ];
    for (how, edit) in edits {
        let (mut app, head, target, forward) = looking_head(2);
        let eye = eye_under(&mut app, head, 0.03, forward);
        app.world_mut().entity_mut(eye).insert(eye_aim(target));
        for _ in 0..3 {
            app.update();
        }
        edit(&mut app, head, eye);
        for frame in 0..20 {
            let at = flying(frame, 0.4);
            move_target(&mut app, target, at);
            app.update();
            assert_eye_on(&app, eye, Vec3::NEG_Z, at, &format!("{how}, frame {frame}"));
        }
    }
}

#[test]
fn an_eye_moved_under_the_aimed_head_is_aimed_after_it() {
    let (mut app, head, target, forward) = looking_head(2);
    // First on its own (a root entity), then put in the head.
    let eye = app
        .world_mut()
        .spawn((
            Transform::from_xyz(0.5, 1.5, 0.0),
            AimIk {
                target: IkTarget::Entity(target),
                axis: AimAxis {
                    forward: Vec3::Z,
                    up: Vec3::Y,
                    offset: Vec3::ZERO,
                },
                ..default()
            },
        ))
        .id();
    app.update();
    app.world_mut().entity_mut(eye).insert((
        ChildOf(head),
        Transform::from_translation(EYE).looking_to(-forward, Vec3::Y),
    ));
    for frame in 0..20 {
        let at = Vec3::new(0.8 - 0.05 * frame as f32, 1.7, 2.0);
        move_target(&mut app, target, at);
        app.update();
        assert_eye_on(&app, eye, Vec3::Z, at, &format!("frame {frame}"));
    }
}

/// A torso aim (spine, chest) and a head aim (chest, neck, head) share the
/// chest; a gun arm hangs from the chest. The gun is aimed after both,
/// whichever was added first. (Before, with the head's added first the
/// chest was taken for the torso's alone, the gun was aimed in the head's
/// wave and the head's turn of the chest then moved it: `MovedByChain`.)
#[test]
fn an_aim_below_a_joint_two_aims_share_is_aimed_after_both() {
    for head_first in [true, false] {
        let mut app = headless_app();
        let world = app.world_mut();
        let body = spawn_bones(
            world,
            None,
            &[
                Vec3::Y,
                Vec3::Y * 0.2,
                Vec3::Y * 0.2,
                Vec3::Y * 0.2,
                Vec3::Y * 0.2,
            ],
        );
        let arm = spawn_bones(
            world,
            Some(body[2]),
            &[Vec3::X * 0.2, Vec3::X * 0.3, Vec3::X * 0.3],
        );
        let head = AimIk {
            target: IkTarget::Position(Vec3::new(1.0, 2.0, 2.0)),
            chain_length: 3,
            ..default()
        };
        let torso = AimIk {
            target: IkTarget::Position(Vec3::new(-1.5, 1.2, 2.0)),
            chain_length: 2,
            ..default()
        };
        let chains = [(body[4], head), (body[2], torso)];
        let order = if head_first { [0, 1] } else { [1, 0] };
        for index in order {
            let (bone, aim) = &chains[index];
            world.entity_mut(*bone).insert(aim.clone());
        }
        let at = Vec3::new(2.0, 0.6, 1.5);
        world.entity_mut(arm[2]).insert(AimIk {
            target: IkTarget::Position(at),
            chain_length: 3,
            axis: AimAxis {
                forward: Vec3::X,
                up: Vec3::Y,
                offset: Vec3::ZERO,
            },
            ..default()
        });
        for _ in 0..3 {
            app.update();
        }
        let state = app.world().get::<IkChainState>(arm[2]).unwrap();
        assert_eq!(state.problem(), None, "head first: {head_first}");
        assert_eye_on(
            &app,
            arm[2],
            Vec3::X,
            at,
            &format!("head first: {head_first}"),
        );
    }
}

/// A gun (an entity in the right hand, aiming along its -Y) and the
/// arm's two-bone chain, which is solved after every aim and moves the
/// hand toward a grip.
fn gun_in_a_reaching_hand(app: &mut App, mannequin: &MannequinBones) -> (Entity, Entity) {
    let hand = mannequin.get(Bone::HandR);
    let gun = app
        .world_mut()
        .spawn((Transform::from_xyz(0.0, -0.1, 0.05), ChildOf(hand)))
        .id();
    let grip = app
        .world_mut()
        .spawn(Transform::from_xyz(-0.6, 1.2, 0.5))
        .id();
    app.world_mut().entity_mut(hand).insert(TwoBoneIk {
        target: IkTarget::Entity(grip),
        ..default()
    });
    (hand, gun)
}

/// The gun's aim (one joint) at `target`.
fn gun_aim(target: IkTarget) -> AimIk {
    AimIk {
        target,
        axis: AimAxis {
            forward: Vec3::NEG_Y,
            up: Vec3::Z,
            offset: Vec3::ZERO,
        },
        ..default()
    }
}

/// After a few frames: the gun's ray misses `at` by more than a
/// centimetre (the arm moved it), its `error()` says by how much, and its
/// problem names the arm.
fn assert_the_gun_says_the_arm_moved_it(app: &mut App, hand: Entity, gun: Entity, at: Vec3) {
    for _ in 0..3 {
        app.update();
    }
    let (miss, _) = ray_miss(app, gun, Vec3::NEG_Y, at);
    let state = app.world().get::<IkChainState>(gun).unwrap();
    assert!(
        miss > 0.01,
        "the arm's chain should move the gun off ({miss})"
    );
    assert!(
        (state.error() - miss).abs() < 1e-4,
        "error() {} but the gun misses by {miss}",
        state.error()
    );
    assert_eq!(state.problem(), Some(IkProblem::MovedByChain(hand)));
}

/// The same for an aim taken off and put back, and for the arm's chain
/// taken off and put back at a fixed grip: no target entity changes, no
/// joint is found anew. (Before, the moved-chain list was not made again:
/// the gun said `error()` about 0 with its ray off.)
#[test]
fn an_aim_or_its_mover_put_back_is_found_moved_again() {
    for put_back_the_arm in [false, true] {
        let mut app = headless_app();
        let (mannequin, _, _) = walking_with_target(&mut app, Vec3::new(1.0, 1.5, 2.0));
        let (hand, gun) = gun_in_a_reaching_hand(&mut app, &mannequin);
        let at = Vec3::new(1.0, 1.5, 2.0);
        app.world_mut()
            .entity_mut(gun)
            .insert(gun_aim(IkTarget::Position(at)));
        for _ in 0..3 {
            app.update();
        }
        if put_back_the_arm {
            let mut arm = app
                .world_mut()
                .entity_mut(hand)
                .take::<TwoBoneIk>()
                .unwrap();
            app.update();
            if let IkTarget::Entity(grip) = arm.target {
                let grip = app
                    .world()
                    .get::<GlobalTransform>(grip)
                    .unwrap()
                    .translation();
                arm.target = IkTarget::Position(grip);
            }
            app.world_mut().entity_mut(hand).insert(arm);
        } else {
            let aim = app.world_mut().entity_mut(gun).take::<AimIk>().unwrap();
            app.update();
            app.world_mut().entity_mut(gun).insert(aim);
        }
        assert_the_gun_says_the_arm_moved_it(&mut app, hand, gun, at);
    }
}

#[test]
fn an_aim_that_a_later_chain_moves_says_so() {
    let mut app = headless_app();
    let (mannequin, target, _) = walking_with_target(&mut app, Vec3::new(1.0, 1.5, 2.0));
    let (hand, gun) = gun_in_a_reaching_hand(&mut app, &mannequin);
    app.world_mut()
        .entity_mut(gun)
        .insert(gun_aim(IkTarget::Entity(target)));
    let at = Vec3::new(1.0, 1.5, 2.0);
    assert_the_gun_says_the_arm_moved_it(&mut app, hand, gun, at);
}

#[test]
fn an_aim_added_later_at_a_position_is_found_moved_too() {
    // The arm and the gun settle first; the aim, at a fixed point (no
    // target entity to notice), comes later.
    let mut app = headless_app();
    let (mannequin, _, _) = walking_with_target(&mut app, Vec3::new(1.0, 1.5, 2.0));
    let (hand, gun) = gun_in_a_reaching_hand(&mut app, &mannequin);
    for _ in 0..3 {
        app.update();
    }
    let at = Vec3::new(1.0, 1.5, 2.0);
    app.world_mut()
        .entity_mut(gun)
        .insert(gun_aim(IkTarget::Position(at)));
    assert_the_gun_says_the_arm_moved_it(&mut app, hand, gun, at);
}

/// A speed-limited turret aimed along +Z, its forward axis then changed
/// to -Z: the new axis turns onto the target at the speed limit (it
/// pointed away from it), not in one frame. Before, the memory (where the
/// old axis pointed) was laid on the new axis: a half turn in a frame,
/// `aim_clamped` false, `error()` 0.
#[test]
fn a_forward_axis_edited_turns_at_the_speed_limit() {
    let mut app = headless_app();
    let step = 4f32.to_radians();
    let turret = speed_limited_turret(&mut app, AimClamp::NONE, Vec3::new(0.0, 0.0, 5.0), step);
    for _ in 0..5 {
        app.update();
    }
    let backward = |app: &App| app.world().get::<Transform>(turret).unwrap().rotation * Vec3::NEG_Z;
    let mut last = backward(&app);
    assert!(angle(last, Vec3::NEG_Z) < 1e-4, "{last}");
    app.world_mut()
        .get_mut::<AimIk>(turret)
        .unwrap()
        .axis
        .forward = Vec3::NEG_Z;
    let mut longest = 0f32;
    for _ in 0..60 {
        app.update();
        let now = backward(&app);
        longest = longest.max(angle(now, last));
        last = now;
    }
    assert!(
        longest <= step * 1.01 + 1e-4,
        "{} deg in a frame",
        longest.to_degrees()
    );
    // And it got there.
    let state = app.world().get::<IkChainState>(turret).unwrap();
    assert!(
        angle(last, Vec3::Z) < 1e-3 && !state.aim_clamped(),
        "{last}"
    );
}

/// A speed-limited head aimed at a target to its side, its chain then
/// lengthened to the chest: the head goes on looking where it looked (the
/// same bone, the same aim), the speed limit held. Before, the aim
/// started again from the animation: the head snapped back ahead in one
/// frame and turned round again for a second.
#[test]
fn a_chain_lengthened_keeps_its_aim_under_the_speed_limit() {
    let mut app = headless_app();
    let (mannequin, target, forward) = walking_with_target(&mut app, Vec3::new(3.0, 1.6, 1.5));
    let head = mannequin.get(Bone::Head);
    let speed = 90f32.to_radians();
    app.world_mut().entity_mut(head).insert(AimIk {
        max_speed: speed,
        ..aim_at(target, forward, 1)
    });
    for _ in 0..90 {
        app.update();
    }
    let aimed = |app: &App| {
        animated_head_rotation(app, &mannequin).inverse() * head_ray(app, head, forward).1
    };
    let mut last = aimed(&app);
    app.world_mut().get_mut::<AimIk>(head).unwrap().chain_length = 3;
    let step = speed * FRAME.as_secs_f32();
    let mut worst = 0f32;
    for _ in 0..30 {
        app.update();
        let now = aimed(&app);
        worst = worst.max(now.angle_between(last));
        last = now;
    }
    assert!(
        worst <= step * 1.01 + 1e-4,
        "{} deg in a frame",
        worst.to_degrees()
    );
}
