//! Foot locking (`FootPlanting::locking`): the project's mannequin walking
//! while its root is moved at other speeds than the clip's, turned, or
//! spun in place; stance feet held where they touched down. Each test
//! prints its figures, with locking off beside them.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootLocking, FootPlanting, FootPlantingPlugin, FootPlantingState, GroundHit, GroundQuery,
    HeightField, HeightFieldGround, LegReport, LockState,
};
use bevy_ik_rig::mannequin::{Bone, MannequinBones, MannequinSpec};
use bevy_ik_rig::prelude::IkProblem;
use common::*;

/// How the root moves, per frame (time in seconds): its translation and
/// yaw.
type RootPath = dyn Fn(f32) -> (Vec3, f32);

/// What a run measured.
#[derive(Debug, Default)]
struct Slide {
    /// Mean speed of a held (or, with locking off, a stance) foot across
    /// the ground, leg lengths per second.
    mean_per_second: f32,
    /// Largest move of such a foot in one frame, leg lengths.
    worst_frame: f32,
    /// Largest frame-to-frame acceleration of a foot while it is let go,
    /// and of the feet in the whole run with locking off, m/s^2.
    release_acceleration: f32,
    /// Share of the frames a foot was held.
    held_share: f32,
    /// Worst sole height above or below the ground in stance, m.
    worst_contact: f32,
    /// Releases seen.
    releases: usize,
    /// Largest turn about up of such a foot in one frame, degrees.
    worst_yaw_frame: f32,
    /// Under a scaled parent: the largest `error()` of a leg, m.
    worst_error: f32,
    /// Largest turn about up of a held foot against the character, from
    /// the animation's (the foot's yaw kept while the character turns),
    /// degrees.
    worst_held_twist: f32,
}

fn hills(p: Vec2) -> f32 {
    0.15 * (0.7 * p.x).sin() * (0.6 * p.y).cos() + 0.05 * (2.3 * p.x + 1.1 * p.y).sin()
}

/// A headless app planting feet on the height field `ground`.
fn app_on(ground: fn(Vec2) -> f32) -> App {
    headless_app_with(|app| {
        app.insert_resource(HeightField::new(ground))
            .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    })
}

/// Walks (or idles) the mannequin for `frames` frames along `path`, with
/// locking `on` or off, on `ground`.
fn run(path: &RootPath, on: bool, ground: fn(Vec2) -> f32, idle: bool, frames: usize) -> Slide {
    run_with(Vec3::ONE, path, on, ground, idle, frames)
}

/// [`run`] with the mannequin under a parent scaled by `parent_scale` (a
/// mirror, say).
fn run_with(
    parent_scale: Vec3,
    path: &RootPath,
    on: bool,
    ground: fn(Vec2) -> f32,
    idle: bool,
    frames: usize,
) -> Slide {
    let spec = MannequinSpec::standard();
    let leg = spec.leg_length();
    let mut app = app_on(ground);
    let clip = if idle {
        spec.sample_idle(48)
    } else {
        spec.sample_walk(48)
    };
    let mannequin = mannequin_playing(&mut app, &spec, Transform::default(), clip);
    if parent_scale != Vec3::ONE {
        let parent = app
            .world_mut()
            .spawn(Transform::from_scale(parent_scale))
            .id();
        app.world_mut()
            .entity_mut(mannequin.root)
            .insert(ChildOf(parent));
    }
    let mut rig = spec.foot_planting();
    rig.locking = if on {
        FootLocking::on(leg)
    } else {
        FootLocking::off(leg)
    };
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    let dt = FRAME.as_secs_f32();
    let mut slide = Slide::default();
    let (mut travelled, mut counted) = (0.0f32, 0usize);
    let mut history: [Vec<(Vec3, LockState, f32)>; 2] = [Vec::new(), Vec::new()];
    let mut yaws: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    let mut root_yaws = Vec::new();
    let mut animation_acceleration = 0.0f32;
    for frame in 0..frames {
        let (at, yaw) = path(frame as f32 * dt);
        root_yaws.push(yaw);
        let at = Vec3::new(at.x, ground(Vec2::new(at.x, at.z)), at.z);
        *app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap() = Transform::from_translation(at).with_rotation(Quat::from_rotation_y(yaw));
        let state = next_rig_frame(&mut app, mannequin.root);
        if parent_scale == Vec3::ONE {
            assert_eq!(state.problem(), None);
        } else {
            // (Measured and corrected under the mirror; said where a leg
            // lands off.)
            let problem = state.problem();
            assert!(
                matches!(problem, None | Some(IkProblem::ScaledJoint(_))),
                "{problem:?}"
            );
            slide.worst_error = state
                .legs()
                .iter()
                .map(|leg| leg.error)
                .fold(slide.worst_error, f32::max);
        }
        let reports: Vec<_> = state.legs().to_vec();
        for side in 0..2 {
            let position = global_translation(&app, feet[side]);
            let report = reports[side];
            if report.stance > 0.99 {
                let ground = ground(Vec2::new(position.x, position.z));
                let sole = position.y - spec.ankle_height;
                slide.worst_contact = slide.worst_contact.max((sole - ground).abs());
            }
            history[side].push((position, report.lock, report.stance));
            // (The foot's axes as they stand: under a mirror they are not
            // its rotation's.)
            let facing = app
                .world()
                .get::<GlobalTransform>(feet[side])
                .unwrap()
                .affine()
                .matrix3
                * Vec3A::Z;
            yaws[side].push(facing.x.atan2(facing.z));
        }
    }
    // Skip the first second: the walk settles.
    let start = 60;
    let wrap = |angle: f32| {
        (angle + core::f32::consts::PI).rem_euclid(core::f32::consts::TAU) - core::f32::consts::PI
    };
    for (side, yaws) in history.iter().zip(&yaws) {
        // The foot's yaw against the root's, as animated before any turn.
        let animated_twist = wrap(yaws[0] - root_yaws[0]);
        for index in start..side.len() {
            let (now, lock, stance) = side[index];
            if lock == LockState::Held {
                let twist = wrap(yaws[index] - root_yaws[index] - animated_twist);
                slide.worst_held_twist = slide.worst_held_twist.max(twist.abs().to_degrees());
            }
            let (before, lock_before, stance_before) = side[index - 1];
            let across = Vec2::new(now.x - before.x, now.z - before.z).length();
            let held = if on {
                lock == LockState::Held && lock_before == LockState::Held
            } else {
                stance > 0.9 && stance_before > 0.9
            };
            if held {
                travelled += across;
                counted += 1;
                slide.worst_frame = slide.worst_frame.max(across / leg);
                let turned = wrap(yaws[index] - yaws[index - 1]);
                slide.worst_yaw_frame = slide.worst_yaw_frame.max(turned.abs().to_degrees());
            }
            if lock == LockState::Held {
                slide.held_share += 1.0;
            }
            if lock == LockState::Releasing && lock_before == LockState::Held {
                slide.releases += 1;
            }
            if index > start {
                let (earlier, _, _) = side[index - 2];
                let acceleration = (now - 2.0 * before + earlier).length() / (dt * dt);
                if lock == LockState::Releasing {
                    slide.release_acceleration = slide.release_acceleration.max(acceleration);
                }
                animation_acceleration = animation_acceleration.max(acceleration);
            }
        }
    }
    slide.held_share /= (2 * (frames - start)) as f32;
    slide.mean_per_second = travelled / (counted.max(1) as f32 * dt) / leg;
    if !on {
        slide.release_acceleration = animation_acceleration;
    }
    slide
}

fn straight(speed: f32) -> impl Fn(f32) -> (Vec3, f32) {
    move |t| (Vec3::new(0.0, 0.0, speed * t), 0.0)
}

/// A circle of two legs' radius walked at the clip's speed, facing along
/// it (+Z at the start, turning left).
fn circle_of_two_legs() -> impl Fn(f32) -> (Vec3, f32) {
    let spec = MannequinSpec::standard();
    let radius = 2.0 * spec.leg_length();
    let speed = spec.walk_speed();
    move |t: f32| {
        let angle = speed * t / radius;
        (
            Vec3::new(radius * (1.0 - angle.cos()), 0.0, radius * angle.sin()),
            angle,
        )
    }
}

/// The goals of issue 17, for one path.
fn check(name: &str, path: &RootPath, ground: fn(Vec2) -> f32) {
    let off = run(path, false, ground, false, 360);
    let on = run(path, true, ground, false, 360);
    println!("{name}: locking off {off:?}");
    println!("{name}: locking on  {on:?}");
    let leg = MannequinSpec::standard().leg_length();
    // A foot is held from touch-down (stance 0.9) until it lifts, strays
    // or stretches: a quarter to a half of the time.
    assert!(
        on.held_share > 0.2,
        "{name}: feet held {:.0} %",
        100.0 * on.held_share
    );
    assert!(
        on.mean_per_second <= 0.02,
        "{name}: held feet slide {} legs/s",
        on.mean_per_second
    );
    assert!(
        on.worst_frame <= 0.002,
        "{name}: a held foot moved {} legs",
        on.worst_frame
    );
    // 1 cm at 1.8 m scale.
    let contact = 0.01 * leg / (1.8 * 0.53);
    assert!(
        on.worst_contact <= contact,
        "{name}: sole {} off the ground",
        on.worst_contact
    );
    // (Measured over the releases, so there must be some: 360 frames of a
    // walk lift each foot several times.)
    assert!(on.releases >= 4, "{name}: {} releases", on.releases);
    assert!(
        on.release_acceleration <= 2.0 * off.release_acceleration,
        "{name}: releases accelerate the foot at {} m/s^2, the animation at {}",
        on.release_acceleration,
        off.release_acceleration
    );
}

#[test]
fn held_feet_stay_put_at_the_clips_speed() {
    let speed = MannequinSpec::standard().walk_speed();
    check("1.0x, flat", &straight(speed), |_| 0.0);
}

#[test]
fn held_feet_stay_put_when_the_root_is_slower() {
    let speed = MannequinSpec::standard().walk_speed();
    check("0.6x, flat", &straight(0.6 * speed), |_| 0.0);
}

#[test]
fn held_feet_stay_put_when_the_root_is_faster() {
    let speed = MannequinSpec::standard().walk_speed();
    check("1.4x, flat", &straight(1.4 * speed), |_| 0.0);
}

#[test]
fn held_feet_stay_put_on_hills() {
    let speed = MannequinSpec::standard().walk_speed();
    check("1.4x, hills", &straight(1.4 * speed), hills);
    check("0.6x, hills", &straight(0.6 * speed), hills);
}

#[test]
fn held_feet_stay_put_walking_a_circle() {
    let path = circle_of_two_legs();
    check("circle of 2 legs", &path, |_| 0.0);
    // The held feet keep their yaw while the character turns along the
    // circle (unheld, they turn with it).
    let on = run(&path, true, |_| 0.0, false, 360);
    let off = run(&path, false, |_| 0.0, false, 360);
    println!(
        "circle: held feet turn at most {:.4} deg a frame, stance feet unlocked {:.4}",
        on.worst_yaw_frame, off.worst_yaw_frame
    );
    assert!(on.worst_yaw_frame < 0.05, "{}", on.worst_yaw_frame);
}

/// Under a parent mirrored in one axis, a held foot keeps its yaw as the
/// character turns along a circle, as without the mirror (before, the
/// hold's turn was put on the foot's rotation, which the mirror turns the
/// other way: a held foot turned twice the character's turn, 1.06 degrees
/// a frame).
#[test]
fn held_feet_keep_their_yaw_under_a_mirror() {
    let path = circle_of_two_legs();
    let mirror = Vec3::new(-1.0, 1.0, 1.0);
    let on = run_with(mirror, &path, true, |_| 0.0, false, 360);
    let off = run_with(mirror, &path, false, |_| 0.0, false, 360);
    println!(
        "circle, mirrored: held feet turn at most {:.4} deg a frame, stance feet unlocked {:.4}; legs' error() at most {:.2e} m",
        on.worst_yaw_frame, off.worst_yaw_frame, on.worst_error
    );
    assert!(on.held_share > 0.2, "{on:?}");
    assert!(on.worst_yaw_frame < 0.05, "{}", on.worst_yaw_frame);
}

#[test]
fn a_turn_in_place_releases_and_replants_without_a_jump() {
    let path = |t: f32| (Vec3::ZERO, 90f32.to_radians() * t);
    let off = run(&path, false, |_| 0.0, true, 360);
    let on = run(&path, true, |_| 0.0, true, 360);
    println!("turn in place, idle: locking off {off:?}");
    println!("turn in place, idle: locking on  {on:?}");
    let leg = MannequinSpec::standard().leg_length();
    assert!(
        on.releases >= 2,
        "the feet were let go {} times",
        on.releases
    );
    assert!(
        on.held_share > 0.5,
        "feet held {:.0} %",
        100.0 * on.held_share
    );
    // No foot is held twisted past `release_turn` against the character
    // (and its yaw since the last frame; before, held feet twisted 80 to
    // 130 deg as the character turned, their slide too small to let go).
    let locking = FootLocking::on(leg);
    let most = locking.release_turn.to_degrees() + 90.0 * FRAME.as_secs_f32();
    assert!(
        on.worst_held_twist <= most,
        "a held foot twisted {} deg",
        on.worst_held_twist
    );
    // No jump: a foot never moves more in a frame than a release's blend
    // over the release radius allows (1.5 x radius / release time).
    let bound = 1.5 * locking.release_radius / locking.release_time * FRAME.as_secs_f32();
    assert!(
        on.worst_frame * leg <= bound,
        "a held foot moved {} m in a frame",
        on.worst_frame * leg
    );
}

#[test]
fn locking_off_or_a_root_standing_still_is_todays_result_bit_for_bit() {
    let spec = MannequinSpec::standard();
    let pose = |locking: Option<FootLocking>, speed: f32| {
        let mut app = app_on(hills);
        let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
        let mut rig: FootPlanting = spec.foot_planting();
        if let Some(locking) = locking {
            rig.locking = locking;
        }
        app.world_mut().entity_mut(mannequin.root).insert(rig);
        for frame in 0..90 {
            app.world_mut()
                .get_mut::<Transform>(mannequin.root)
                .unwrap()
                .translation
                .z = speed * frame as f32 / 60.0;
            app.update();
        }
        local_rotations(&app, &mannequin.bones)
    };
    let walking = 1.4 * spec.walk_speed();
    let off = pose(Some(FootLocking::off(spec.leg_length())), walking);
    let off_otherwise = pose(
        Some(FootLocking {
            enabled: false,
            release_radius: 0.01,
            ..FootLocking::on(1.0)
        }),
        walking,
    );
    assert_eq!(off, off_otherwise);
    // On by default: the walking root's feet are held.
    let default = pose(None, walking);
    assert_eq!(
        default,
        pose(Some(FootLocking::on(spec.leg_length())), walking)
    );
    assert_ne!(default, off);
    // A root that stands still (a treadmill, a preview) puts no foot down:
    // locking on is locking off there, bit for bit.
    assert_eq!(
        pose(None, 0.0),
        pose(Some(FootLocking::off(spec.leg_length())), 0.0)
    );
}

#[test]
fn a_teleport_lets_held_feet_go_at_once() {
    let spec = MannequinSpec::standard();
    let leg = spec.leg_length();
    let speed = spec.walk_speed();
    let path = move |t: f32| {
        let z = speed * t + if t > 2.0 { 5.0 * leg } else { 0.0 };
        (Vec3::new(0.0, 0.0, z), 0.0)
    };
    let on = run(&path, true, |_| 0.0, false, 180);
    println!("teleport: {on:?}");
    // The held feet did not stretch after the root (the run checks every
    // transform stays finite and no problem is reported).
    assert!(
        on.worst_frame <= 0.002,
        "a held foot moved {} legs",
        on.worst_frame
    );

    // Frame by frame: on the frame the root jumps, no foot is held or
    // blended back from where it was held (each ankle's target is within
    // a leg of its hip, and reached), and feet are held again after. (A
    // foot left behind passed the check above: a held foot does not move.)
    let (mut app, mannequin, _) = locked_walker(&spec);
    let dt = FRAME.as_secs_f32();
    let (mut held_before, mut held_after, mut jumps) = (0, 0, 0);
    for frame in 0..180 {
        let t = frame as f32 * dt;
        *app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap() = Transform::from_translation(path(t).0);
        let legs = next_rig_frame(&mut app, mannequin.root).legs().to_vec();
        let held = legs
            .iter()
            .filter(|leg| leg.lock == LockState::Held)
            .count();
        // (Found from the path at this frame's and the last frame's times.)
        let last = (frame as f32 - 1.0) * dt;
        let jumped = path(t).0.distance(path(last).0) > leg;
        jumps += usize::from(jumped);
        if jumped {
            assert_eq!(held, 0, "frame {frame}: a foot is held across the jump");
            assert_no_foot_left_behind(&app, &mannequin, &legs, frame);
        } else if jumps == 0 {
            held_before += held;
        } else {
            held_after += held;
        }
    }
    assert_eq!(jumps, 1);
    assert!(
        held_before > 20 && held_after > 20,
        "held leg-frames: {held_before} before the jump, {held_after} after"
    );
}

/// Puts the character's `root` `z` along +Z (walking it on, frame by
/// frame).
fn walk_root_on(app: &mut App, root: Entity, z: f32) {
    *app.world_mut().get_mut::<Transform>(root).unwrap() =
        Transform::from_translation(Vec3::new(0.0, 0.0, z));
}

/// A held foot through one frame whose ray finds no ground (a seam, a
/// collider rebuilt for a frame): still held, where it was. (Before, it was
/// let go that frame and blended back into the animation: it slid.)
#[test]
fn a_held_foot_stays_held_through_a_frame_with_no_ground_hit() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let missing = Arc::new(AtomicBool::new(false));
    let flag = missing.clone();
    let mut app = headless_app_with(|app| {
        app.insert_resource(HeightField::new(move |_| {
            if flag.load(Ordering::Relaxed) {
                1e3
            } else {
                0.0
            }
        }))
        .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let spec = MannequinSpec::standard();
    let mannequin = mannequin_playing(&mut app, &spec, Transform::default(), spec.sample_walk(48));
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    let speed = spec.walk_speed();
    let dt = FRAME.as_secs_f32();
    let mut held_for = [0usize; 2];
    let mut checked = 0;
    for frame in 0..400 {
        walk_root_on(&mut app, mannequin.root, speed * frame as f32 * dt);
        let before = feet.map(|foot| global_translation(&app, foot));
        // A foot held for a few frames already: the next frame misses.
        let miss = frame > 60 && held_for.iter().any(|&held| held >= 5);
        missing.store(miss, Ordering::Relaxed);
        let legs = next_rig_frame(&mut app, mannequin.root).legs().to_vec();
        for side in 0..2 {
            if miss && held_for[side] >= 5 {
                assert!(legs[side].hit.is_none());
                assert_eq!(legs[side].lock, LockState::Held, "frame {frame}");
                let after = global_translation(&app, feet[side]);
                let slid = (after - before[side]).with_y(0.0).length();
                assert!(slid < 0.002, "frame {frame}: slid {slid} m");
                checked += 1;
            }
            held_for[side] = if legs[side].lock == LockState::Held {
                held_for[side] + 1
            } else {
                0
            };
        }
        if miss {
            // Then hits again for a while.
            held_for = [0; 2];
        }
    }
    assert!(checked >= 5, "only {checked} misses under a held foot");
}

/// The mannequin walking on flat ground, its feet planted with locking on
/// (moved by the test, ticked by `next_rig_frame`), and its rig.
fn locked_walker(spec: &MannequinSpec) -> (App, MannequinBones, FootPlanting) {
    let mut app = app_on(|_| 0.0);
    let mannequin = mannequin_playing(&mut app, spec, Transform::default(), spec.sample_walk(48));
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(rig.clone());
    (app, mannequin, rig)
}

/// No foot of `legs` (this frame's) is left behind: none is blended back
/// from where it was held, and each ankle's target is within a leg of its
/// hip and reached.
fn assert_no_foot_left_behind(
    app: &App,
    mannequin: &MannequinBones,
    legs: &[LegReport],
    frame: usize,
) {
    let leg = MannequinSpec::standard().leg_length();
    for (report, hip) in legs.iter().zip([Bone::UpperLegL, Bone::UpperLegR]) {
        let hip = global_translation(app, mannequin.get(hip));
        let apart = report.ankle_target.distance(hip);
        assert!(
            report.lock != LockState::Releasing && apart <= leg && report.error < 1e-3,
            "frame {frame}: an ankle's target {apart} m from its hip ({:?}), reached to {} m",
            report.lock,
            report.error
        );
    }
}

/// The deck of a moving platform, a flat plane at its `Transform`'s height.
#[derive(Component)]
struct Platform;

/// Whether the platform's ground says which entity was hit.
#[derive(Resource)]
struct PlatformHitsName(bool);

/// The deck's height this frame (a ground query may not read `Transform`:
/// the IK systems write it).
#[derive(Resource, Default)]
struct DeckHeight(f32);

/// Set while the deck's ground misses every ray (a seam).
#[derive(Resource, Default)]
struct DeckMisses(bool);

#[derive(bevy::ecs::system::SystemParam)]
struct PlatformGround<'w, 's> {
    platforms: Query<'w, 's, Entity, With<Platform>>,
    height: Res<'w, DeckHeight>,
    names_entity: Res<'w, PlatformHitsName>,
    misses: Option<Res<'w, DeckMisses>>,
}

impl GroundQuery for PlatformGround<'static, 'static> {
    fn cast_down(
        ground: &mut PlatformGround,
        origin: Vec3,
        _up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        if ground.misses.as_ref().is_some_and(|misses| misses.0) {
            return None;
        }
        let entity = ground.platforms.single().ok()?;
        let height = ground.height.0;
        let drop = origin.y - height;
        let hit = GroundHit::new(Vec3::new(origin.x, height, origin.z), Vec3::Y);
        (drop >= 0.0 && drop <= max_distance).then_some(if ground.names_entity.0 {
            hit.on(entity)
        } else {
            hit
        })
    }
}

/// [`a_foot_held_when_the_root_stops_goes_back_to_the_idle`] on a deck
/// that drifts (1 m/s) or turns (30 degrees a second): the root stops on
/// the deck, which still carries it. (Before, the deck's motion was taken
/// for the root's: stopped at some frames, a held foot stayed held for
/// good, 0.055 or 0.11 m off the idle's stance, `problem()` None.)
#[test]
fn a_foot_held_when_the_root_stops_on_a_moving_deck_goes_back_to_the_idle() {
    let decks: [(&str, DeckAt); 2] = [
        ("drifting", |t| Transform::from_xyz(t, 0.0, 0.0)),
        ("turning", |t| {
            Transform::from_rotation(Quat::from_rotation_y((30.0 * t).to_radians()))
        }),
    ];
    for (name, deck_at) in decks {
        let worst_held = held_after_stopping_at_each(deck_at, true);
        println!(
            "stopped on a {name} deck: a held foot at most {worst_held:.4} m off the idle's stance"
        );
        assert!(worst_held < 0.02, "{name}: {worst_held} m");
    }
}

/// A deck's pose at a time (seconds).
type DeckAt = fn(f32) -> Transform;

/// The mannequin with its walk and its idle, walking, feet planted with
/// locking on (a teleport is ten legs, for a root a deck carries).
fn locked_walker_that_can_idle(app: &mut App, spec: &MannequinSpec) -> MannequinBones {
    use bevy::animation::AnimationPlayer;
    let clips = [spec.sample_walk(48), spec.sample_idle(48)];
    let mannequin = bevy_ik_rig::mannequin::spawn_mannequin(
        app.world_mut(),
        spec,
        Transform::default(),
        &clips,
    );
    app.world_mut()
        .get_mut::<AnimationPlayer>(mannequin.root)
        .unwrap()
        .play(mannequin.clips[0])
        .repeat();
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    rig.teleport_distance = 10.0 * spec.leg_length();
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    mannequin
}

/// [`locked_walker_that_can_idle`] stops walking: its idle plays.
fn play_the_idle(app: &mut App, mannequin: &MannequinBones) {
    let mut player = app
        .world_mut()
        .get_mut::<bevy::animation::AnimationPlayer>(mannequin.root)
        .unwrap();
    player.stop_all();
    player.play(mannequin.clips[1]).repeat();
}

/// [`a_foot_held_when_the_root_stops_goes_back_to_the_idle`] with a root
/// that shakes by 1 mm each frame (a character controller's noise) on
/// still ground. (Before, each frame's 2 mm was taken for a walk: the held
/// feet stayed held for good, `problem()` None.)
#[test]
fn a_foot_held_when_a_shaking_root_stops_goes_back_to_the_idle() {
    let shaking: DeckAt = |t| {
        let frame = (t / FRAME.as_secs_f32()).round() as i32;
        Transform::from_xyz(if frame % 2 == 0 { 0.001 } else { -0.001 }, 0.0, 0.0)
    };
    let worst_held = held_after_stopping_at_each(shaking, false);
    println!(
        "stopped shaking 1 mm a frame: a held foot at most {worst_held:.4} m off the idle's stance"
    );
    assert!(worst_held < 0.02, "{worst_held} m");
}

/// [`held_after_stopping_on`], the most of six stops (frames 120 to 170, a
/// stride's phases).
fn held_after_stopping_at_each(deck_at: DeckAt, deck_is_ground: bool) -> f32 {
    (120..180)
        .step_by(10)
        .map(|stop| held_after_stopping_on(deck_at, deck_is_ground, stop))
        .fold(0.0f32, f32::max)
}

/// A pier (x < 0) and a boat beside it (x >= 0), both at height 0, each
/// hit naming its entity.
#[derive(Component)]
struct Pier;

#[derive(Component)]
struct Boat;

#[derive(bevy::ecs::system::SystemParam)]
struct PierAndBoat<'w, 's> {
    pier: Query<'w, 's, Entity, With<Pier>>,
    boat: Query<'w, 's, Entity, With<Boat>>,
}

impl GroundQuery for PierAndBoat<'static, 'static> {
    fn cast_down(
        ground: &mut PierAndBoat,
        origin: Vec3,
        _up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        let entity = if origin.x < 0.0 {
            ground.pier.single().ok()?
        } else {
            ground.boat.single().ok()?
        };
        let hit = GroundHit::new(Vec3::new(origin.x, 0.0, origin.z), Vec3::Y).on(entity);
        (origin.y >= 0.0 && origin.y <= max_distance).then_some(hit)
    }
}

/// The mannequin walks along the edge of a still pier, a foot on a boat
/// drifting past (1 m/s), and stops into its idle: a foot held on the pier
/// goes back to the idle's stance. (Before, the boat under the other foot
/// carried the root's last place, as if the root still moved: the foot
/// held on the pier stayed held for good, off the idle's stance.)
#[test]
fn a_foot_held_on_a_pier_goes_back_to_the_idle_beside_a_drifting_boat() {
    let spec = MannequinSpec::standard();
    let mut worst_held = 0.0f32;
    for stop in (120..180).step_by(10) {
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<PierAndBoat>::default());
        });
        app.world_mut().spawn((Pier, Transform::default()));
        let boat = app.world_mut().spawn((Boat, Transform::default())).id();
        let mannequin = locked_walker_that_can_idle(&mut app, &spec);
        let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
        let on_the_pier = |app: &App, leg: usize| global_translation(app, feet[leg]).x < 0.0;
        let held =
            worst_held_after_stopping(&mut app, &mannequin, stop, on_the_pier, |app, t, walked| {
                app.world_mut()
                    .get_mut::<Transform>(boat)
                    .unwrap()
                    .translation
                    .x = t;
                walk_root_on(app, mannequin.root, walked);
            });
        worst_held = worst_held.max(held);
    }
    println!(
        "stopped on a pier beside a boat: a foot held on the pier at most {worst_held:.4} m off the idle's stance"
    );
    assert!(worst_held < 0.02, "{worst_held} m");
}

/// The mannequin walking on a deck posed `deck_at(t)` stops at frame
/// `stop` into the idle: how far a held foot is from the idle's stance at
/// most, from a second after the stop. With `deck_is_ground` the ground's
/// hits name the deck (whose motion carries the feet), else they name
/// nothing (a deck the ground does not know of: a root shaken).
fn held_after_stopping_on(deck_at: DeckAt, deck_is_ground: bool, stop: usize) -> f32 {
    let spec = MannequinSpec::standard();
    let mut app = headless_app_with(|app| {
        app.insert_resource(PlatformHitsName(deck_is_ground))
            .init_resource::<DeckHeight>()
            .add_plugins(FootPlantingPlugin::<PlatformGround>::default());
    });
    let deck = app.world_mut().spawn((Platform, Transform::default())).id();
    let mannequin = locked_walker_that_can_idle(&mut app, &spec);
    let root = mannequin.root;
    worst_held_after_stopping(
        &mut app,
        &mannequin,
        stop,
        |_, _| true,
        |app, t, walked| {
            let deck_now = deck_at(t);
            *app.world_mut().get_mut::<Transform>(deck).unwrap() = deck_now;
            *app.world_mut().get_mut::<Transform>(root).unwrap() =
                deck_now * Transform::from_translation(Vec3::new(0.5, 0.0, walked));
        },
    )
}

/// [`locked_walker_that_can_idle`] walking (`place` puts the world and the
/// root for the time and the distance walked) and stopping at frame
/// `stop` into its idle: how far a held foot of the legs `counted` is
/// from the idle's stance at most, from a second after the stop (no
/// problem said meanwhile).
fn worst_held_after_stopping(
    app: &mut App,
    mannequin: &MannequinBones,
    stop: usize,
    counted: impl Fn(&App, usize) -> bool,
    mut place: impl FnMut(&mut App, f32, f32),
) -> f32 {
    let speed = MannequinSpec::standard().walk_speed();
    let dt = FRAME.as_secs_f32();
    let mut worst_held = 0.0f32;
    for frame in 0..stop + 180 {
        place(app, frame as f32 * dt, speed * frame.min(stop) as f32 * dt);
        if frame == stop {
            play_the_idle(app, mannequin);
        }
        app.update();
        let state = app
            .world()
            .get::<FootPlantingState>(mannequin.root)
            .unwrap();
        assert_eq!(state.problem(), None);
        if frame > stop + 60 {
            for (leg, report) in state.legs().iter().enumerate() {
                if report.lock == LockState::Held && counted(app, leg) {
                    worst_held = worst_held.max(report.slide);
                }
            }
        }
    }
    worst_held
}

/// The mannequin walking (at its clip's speed) along the +Z of a deck
/// posed `deck_at(t)` for 360 frames, held feet locked: how far held feet
/// slide over the deck (in the deck's frame, across it), legs per second,
/// the worst frame in legs, and the held foot-frames counted. The ground
/// names the deck's entity when `names_entity`.
fn walk_on_a_deck(names_entity: bool, deck_at: impl Fn(f32) -> Transform) -> (f32, f32, usize) {
    let walk = walk_on_a_deck_measured(names_entity, deck_at);
    (walk.slid, walk.worst, walk.held_frames)
}

/// [`held_feet_ride_a_moving_platform`] with the deck's ground missing
/// every ray one frame in 20 (a seam): held feet still ride the deck.
/// (Before, a foot that missed lost the deck's entity with the ray, and
/// was left behind by the deck's motion each frame after: 1.7 cm a frame
/// at 1 m/s.)
#[test]
fn held_feet_ride_a_moving_platform_through_rays_that_miss() {
    let deck_at = |t: f32| Transform::from_xyz(1.0 * t, 0.05 * (1.5 * t).sin(), 0.0);
    let walk = walk_on_a_deck_missing(true, deck_at, |frame| frame % 20 == 10);
    let fixed = walk_on_a_deck(false, deck_at).0;
    println!(
        "moving platform, a ray missing one frame in 20: held feet slide over the deck {:.5} legs/s (worst frame {:.5} legs, {} held foot-frames)",
        walk.slid, walk.worst, walk.held_frames
    );
    assert_held_on_the_deck((walk.slid, walk.worst, walk.held_frames), fixed);
}

/// What [`walk_on_a_deck_measured`] measured after the first second.
struct DeckWalk {
    /// [`walk_on_a_deck`]'s figures.
    slid: f32,
    worst: f32,
    held_frames: usize,
    /// The pelvis offset at its lowest, m.
    lowest_pelvis: f32,
    /// How far across a held foot's ground ray started from its ankle as
    /// written, at most, m.
    worst_ray_offset: f32,
}

/// An app with a deck (its ground naming its entity when `names_entity`)
/// and the mannequin walking on it, feet locked: the app, the deck, the
/// mannequin and its feet.
fn mannequin_on_a_deck(
    names_entity: bool,
    spec: &MannequinSpec,
) -> (App, Entity, MannequinBones, [Entity; 2]) {
    let mut app = headless_app_with(|app| {
        app.insert_resource(PlatformHitsName(names_entity))
            .init_resource::<DeckHeight>()
            .add_plugins(FootPlantingPlugin::<PlatformGround>::default());
    });
    let deck = app.world_mut().spawn((Platform, Transform::default())).id();
    let (mannequin, feet) = mannequin_held_on_a_deck(&mut app, spec);
    (app, deck, mannequin, feet)
}

/// [`walk_on_a_deck`], and more.
fn walk_on_a_deck_measured(names_entity: bool, deck_at: impl Fn(f32) -> Transform) -> DeckWalk {
    walk_on_a_deck_missing(names_entity, deck_at, |_| false)
}

/// [`walk_on_a_deck_measured`], the deck's ground missing every ray on
/// the frames `misses` picks.
fn walk_on_a_deck_missing(
    names_entity: bool,
    deck_at: impl Fn(f32) -> Transform,
    misses: fn(usize) -> bool,
) -> DeckWalk {
    let spec = MannequinSpec::standard();
    let leg = spec.leg_length();
    let speed = spec.walk_speed();
    let (mut app, deck, mannequin, feet) = mannequin_on_a_deck(names_entity, &spec);
    let dt = FRAME.as_secs_f32();
    let mut last: [Option<(Vec3, LockState)>; 2] = [None, None];
    let (mut slid, mut held_frames, mut worst) = (0.0f32, 0usize, 0.0f32);
    let (mut lowest_pelvis, mut worst_ray_offset) = (f32::INFINITY, 0.0f32);
    for frame in 0..360 {
        let t = frame as f32 * dt;
        let deck_now = deck_at(t);
        app.world_mut().resource_mut::<DeckHeight>().0 = deck_now.translation.y;
        app.world_mut().insert_resource(DeckMisses(misses(frame)));
        *app.world_mut().get_mut::<Transform>(deck).unwrap() = deck_now;
        *app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap() = deck_now * Transform::from_translation(Vec3::Z * speed * t);
        app.update();
        let state = app
            .world()
            .get::<FootPlantingState>(mannequin.root)
            .unwrap();
        assert_eq!(state.problem(), None);
        if frame >= 60 {
            lowest_pelvis = lowest_pelvis.min(state.pelvis_offset());
            for (leg, foot) in state.legs().iter().zip(feet) {
                if leg.lock == LockState::Held {
                    let ankle = global_translation(&app, foot);
                    let across = (leg.ray_start - ankle).with_y(0.0).length();
                    worst_ray_offset = worst_ray_offset.max(across);
                }
            }
        }
        let locks: Vec<LockState> = state.legs().iter().map(|leg| leg.lock).collect();
        let to_deck = deck_now.compute_affine().inverse();
        for side in 0..2 {
            // Where the foot is on the deck, in the deck's frame.
            let on_deck = to_deck.transform_point3(global_translation(&app, feet[side]));
            if frame >= 60
                && let Some((before, lock_before)) = last[side]
                && lock_before == LockState::Held
                && locks[side] == LockState::Held
            {
                let across = (on_deck - before).with_y(0.0).length();
                slid += across;
                held_frames += 1;
                worst = worst.max(across / leg);
            }
            last[side] = Some((on_deck, locks[side]));
        }
    }
    let seconds = held_frames as f32 * dt;
    DeckWalk {
        slid: slid / leg / seconds.max(dt),
        worst,
        held_frames,
        lowest_pelvis,
        worst_ray_offset,
    }
}

/// A deck whose `Transform` is NaN for one frame (its ground, which reads
/// a height of its own, still hit): the feet on it are planted again the
/// frames after, their errors finite and small. Before, the deck's motion
/// that frame (NaN) went into each foot's smoothed ground height, which
/// stayed NaN: the legs were left unsolved for good (`error` infinite,
/// `problem()` None).
#[test]
fn a_deck_posed_nan_for_a_frame_does_not_unplant_the_feet() {
    let (mut app, deck, mannequin, _) = mannequin_on_a_deck(true, &MannequinSpec::standard());
    for frame in 0..90 {
        let deck_pose = if frame == 30 {
            Transform::from_translation(Vec3::NAN)
        } else {
            Transform::default()
        };
        *app.world_mut().get_mut::<Transform>(deck).unwrap() = deck_pose;
        app.update();
        if frame > 40 {
            let state = app
                .world()
                .get::<FootPlantingState>(mannequin.root)
                .unwrap();
            for (leg, report) in state.legs().iter().enumerate() {
                assert!(
                    report.ankle_target.is_finite() && report.error < 1e-3,
                    "frame {frame}, leg {leg}: {report:?} ({:?})",
                    state.problem()
                );
            }
        }
    }
}

/// On a lift rising at 1 or 2 m/s, whose ground names its entity, the
/// pelvis stays up as on a deck at rest: the ground height under each
/// foot, smoothed over frames, rides with the deck (before, it lagged the
/// rise, a swing foot's by 6 cm within a stride at 1 m/s, and the pelvis
/// dropped to let that foot down into the deck, with no problem said).
#[test]
fn the_pelvis_stays_up_on_a_rising_lift() {
    let at_rest = walk_on_a_deck_measured(true, |_| Transform::default()).lowest_pelvis;
    for speed in [1.0, 2.0] {
        let rising =
            walk_on_a_deck_measured(true, move |t| Transform::from_xyz(0.0, speed * t, 0.0))
                .lowest_pelvis;
        println!(
            "lift rising {speed} m/s: the pelvis offset at its lowest {rising:.4} m (deck at rest {at_rest:.4})"
        );
        assert!(
            rising > at_rest - 0.005,
            "{speed} m/s: the pelvis drops to {rising} m ({at_rest} at rest)"
        );
    }
}

/// Held feet on the deck's entity (`riding`: [`walk_on_a_deck`]'s figures)
/// stay put on the deck, and far better than feet held in the world
/// (`fixed`, legs per second).
fn assert_held_on_the_deck((riding, riding_worst, riding_frames): (f32, f32, usize), fixed: f32) {
    assert!(
        riding_frames > 100,
        "feet held on the deck only {riding_frames} frames"
    );
    assert!(
        riding <= 0.02,
        "held feet slide over the deck {riding} legs/s"
    );
    assert!(
        riding_worst <= 0.002,
        "a held foot moved {riding_worst} legs"
    );
    assert!(fixed > 10.0 * riding.max(1e-3), "{fixed} against {riding}");
}

/// The mannequin walks (at its clip's speed) across a platform that drifts
/// sideways at 1 m/s and bobs: a held foot on the platform's entity moves
/// with the deck (how far it slides over the deck, legs per second), one
/// on ground that names no entity is held in the world and slides over the
/// deck until it is let go.
#[test]
fn held_feet_ride_a_moving_platform() {
    let deck_at = |t: f32| Transform::from_xyz(1.0 * t, 0.05 * (1.5 * t).sin(), 0.0);
    let (riding, riding_worst, riding_frames) = walk_on_a_deck(true, deck_at);
    let (fixed, fixed_worst, fixed_frames) = walk_on_a_deck(false, deck_at);
    println!(
        "moving platform (1 m/s sideways, bobbing 5 cm): held feet slide over the deck {riding:.5} legs/s (worst frame {riding_worst:.5} legs, {riding_frames} held foot-frames) on the platform's entity; {fixed:.3} legs/s (worst {fixed_worst:.4}, {fixed_frames} held foot-frames) held in the world"
    );
    assert_held_on_the_deck((riding, riding_worst, riding_frames), fixed);
}

/// A turntable: the deck turns 30 degrees a second about its centre (and
/// bobs) while the mannequin walks out from the centre along the deck's
/// +Z, turning with it. A held foot on the deck's entity turns and moves
/// with the deck, however fast the deck under it sweeps through the world
/// (2 m/s at the edge of this walk).
#[test]
fn held_feet_ride_a_turning_platform() {
    let deck_at = |t: f32| {
        Transform::from_xyz(0.0, 0.05 * (1.5 * t).sin(), 0.0)
            .with_rotation(Quat::from_rotation_y(30f32.to_radians() * t))
    };
    // A held foot's ground ray goes down under it as the deck has carried
    // it this frame (before, where it was held last frame: 3 cm off at
    // the walk's end, another height on a sloped deck, or off the deck).
    let ray_offset = walk_on_a_deck_measured(true, deck_at).worst_ray_offset;
    println!(
        "turning platform: a held foot's ray starts at most {ray_offset:.5} m across from its ankle"
    );
    assert!(ray_offset < 1e-3, "{ray_offset} m");
    let (riding, riding_worst, riding_frames) = walk_on_a_deck(true, deck_at);
    let (fixed, fixed_worst, fixed_frames) = walk_on_a_deck(false, deck_at);
    println!(
        "turning platform (30 deg/s, bobbing 5 cm): held feet slide over the deck {riding:.5} legs/s (worst frame {riding_worst:.5} legs, {riding_frames} held foot-frames) on the platform's entity; {fixed:.3} legs/s (worst {fixed_worst:.4}, {fixed_frames} held foot-frames) held in the world"
    );
    assert_held_on_the_deck((riding, riding_worst, riding_frames), fixed);
}

/// The mannequin walking at 1.4x its clip's speed on the hills, locking on
/// (the default); `at_frame(app, root, frame)` runs before each update.
/// Per frame: each leg's lock, and whether every bone's `Transform` is
/// finite; and the rig's problem at the end.
fn walk_with(
    frames: usize,
    mut at_frame: impl FnMut(&mut App, Entity, usize),
) -> (Vec<[LockState; 2]>, bool, Option<bevy_ik_rig::IkProblem>) {
    let spec = MannequinSpec::standard();
    let speed = 1.4 * spec.walk_speed();
    let mut app = app_on(hills);
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let root = mannequin.root;
    app.world_mut()
        .entity_mut(root)
        .insert(spec.foot_planting());
    let (mut locks, mut finite) = (Vec::new(), true);
    for frame in 0..frames {
        let z = speed * frame as f32 * FRAME.as_secs_f32();
        app.world_mut()
            .get_mut::<Transform>(root)
            .unwrap()
            .translation = Vec3::new(0.0, hills(Vec2::new(0.0, z)), z);
        at_frame(&mut app, root, frame);
        app.update();
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        // (A frame the rig stopped on a problem reports no leg.)
        let lock = |leg: usize| {
            state
                .legs()
                .get(leg)
                .map_or(LockState::Free, |leg| leg.lock)
        };
        locks.push([lock(0), lock(1)]);
        finite &= mannequin
            .bones
            .iter()
            .all(|bone| app.world().get::<Transform>(*bone).unwrap().is_finite());
    }
    let problem = app
        .world()
        .get::<FootPlantingState>(root)
        .unwrap()
        .problem();
    (locks, finite, problem)
}

#[test]
fn held_feet_are_let_go_when_the_ground_goes() {
    // At 2 s the ground drops 50 m, far below every ray: no foot is held
    // on nothing; after a second the rig says it finds no ground.
    let gone = 120;
    let (locks, finite, problem) = walk_with(240, |app, _, frame| {
        if frame == gone {
            app.insert_resource(HeightField::new(|_| -50.0));
        }
    });
    let held = |frames: &[[LockState; 2]]| {
        frames
            .iter()
            .flatten()
            .filter(|lock| **lock == LockState::Held)
            .count()
    };
    let before = held(&locks[..gone]);
    // Held through rays that miss for 0.1 s (6 frames: a seam, not an
    // edge), then let go; the blend back takes `release_time` (0.2 s, 12
    // frames).
    let after = held(&locks[gone + 7..]);
    let releasing = locks[gone + 20..]
        .iter()
        .flatten()
        .filter(|lock| **lock != LockState::Free)
        .count();
    println!(
        "ground gone: held leg-frames before {before}, after the grace {after}, not free 20 frames on {releasing}; problem {problem:?}"
    );
    assert!(before > 60, "only {before} held leg-frames before");
    assert_eq!(after, 0, "a foot was held on no ground");
    assert_eq!(releasing, 0, "a foot was still being let go");
    assert!(finite, "a non-finite Transform");
    assert_eq!(problem, Some(bevy_ik_rig::IkProblem::NoGroundHit));
}

#[test]
fn a_non_finite_root_is_reported_and_writes_no_nan() {
    // One frame the controller moves the root to NaN (then back): the rig
    // says so, no bone gets a NaN, and feet are held again afterwards.
    let bad = 100;
    let mut problem_then = None;
    let (locks, finite, problem) = walk_with(200, |app, root, frame| {
        if frame == bad {
            app.world_mut()
                .get_mut::<Transform>(root)
                .unwrap()
                .translation
                .x = f32::NAN;
        }
        if frame == bad + 1 {
            problem_then = app
                .world()
                .get::<FootPlantingState>(root)
                .unwrap()
                .problem();
        }
    });
    let held_after = locks[bad + 20..]
        .iter()
        .flatten()
        .filter(|lock| **lock == LockState::Held)
        .count();
    println!(
        "NaN root: problem that frame {problem_then:?}, at the end {problem:?}; held leg-frames after {held_after}"
    );
    assert!(problem_then.is_some(), "the NaN root was not reported");
    assert!(finite, "a bone's Transform was written non-finite");
    assert!(held_after > 30, "feet were not held again ({held_after})");
    assert_eq!(problem, None);
}

/// A rig removed for a while (half a second while the character walks
/// on) reports nothing planted meanwhile, and holds nothing from before
/// when it is added back. Before, its state kept the last frame's reports
/// (feet held, errors of 0) through the removal, and its old locks came
/// back with it: the held feet were let go 0.7 m behind.
#[test]
fn a_rig_removed_for_a_while_holds_nothing_from_before() {
    let spec = MannequinSpec::standard();
    let speed = 1.4 * spec.walk_speed();
    let (mut app, mannequin, rig) = locked_walker(&spec);
    let dt = FRAME.as_secs_f32();
    let mut held_before = 0;
    for frame in 0..180 {
        walk_root_on(&mut app, mannequin.root, speed * frame as f32 * dt);
        if frame == 90 {
            app.world_mut()
                .entity_mut(mannequin.root)
                .remove::<FootPlanting>();
        }
        if frame == 120 {
            app.world_mut()
                .entity_mut(mannequin.root)
                .insert(rig.clone());
        }
        let state = next_rig_frame(&mut app, mannequin.root);
        let legs = state.legs().to_vec();
        if frame < 90 {
            held_before += legs
                .iter()
                .filter(|leg| leg.lock == LockState::Held)
                .count();
        } else if frame < 120 {
            assert!(legs.is_empty(), "frame {frame}: {legs:?}");
            assert_eq!(state.pelvis_offset(), 0.0, "frame {frame}");
        } else if frame == 120 {
            assert_no_foot_left_behind(&app, &mannequin, &legs, frame);
        }
    }
    assert!(held_before > 20, "{held_before} held leg-frames before");
}

/// A rig that fails for a while (an invalid setting, a second while the
/// character walks on) holds nothing through it: when it works again, no
/// foot is held or blended back from where it was held before (each
/// ankle's target is within a leg of its hip and reached). Before, the
/// locks and the last root were kept, so the held feet were let go a
/// metre and more behind and swept after the character.
#[test]
fn a_rig_that_failed_for_a_while_holds_nothing_from_before() {
    let spec = MannequinSpec::standard();
    let speed = 1.4 * spec.walk_speed();
    let (mut app, mannequin, rig) = locked_walker(&spec);
    let dt = FRAME.as_secs_f32();
    let mut held_before = 0;
    for frame in 0..240 {
        walk_root_on(&mut app, mannequin.root, speed * frame as f32 * dt);
        // Frames 90 to 149: smoothing 0, an invalid setting.
        if frame == 90 || frame == 150 {
            let mut edited = rig.clone();
            if frame == 90 {
                edited.smoothing = 0.0;
            }
            app.world_mut().entity_mut(mannequin.root).insert(edited);
        }
        let legs = next_rig_frame(&mut app, mannequin.root).legs().to_vec();
        if frame < 90 {
            held_before += legs
                .iter()
                .filter(|leg| leg.lock == LockState::Held)
                .count();
        }
        if frame == 150 {
            assert_no_foot_left_behind(&app, &mannequin, &legs, frame);
        }
    }
    assert!(held_before > 20, "{held_before} held leg-frames before");
}

/// Feet let go while fully in stance within three frames of being put
/// down, walking at `speed_share` of the clip's speed over `ground` (the
/// root on it), and the frames any foot was held.
fn early_releases(ground: fn(Vec2) -> f32, speed_share: f32) -> (usize, usize) {
    let spec = MannequinSpec::standard();
    let mut app = app_on(ground);
    let mannequin = mannequin_playing(&mut app, &spec, Transform::default(), spec.sample_walk(48));
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let speed = speed_share * spec.walk_speed();
    let (mut held_for, mut early, mut held) = ([0usize; 2], 0, 0);
    for frame in 0..360 {
        let z = speed * frame as f32 * FRAME.as_secs_f32();
        *app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap() = Transform::from_xyz(0.0, ground(Vec2::new(0.0, z)), z);
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), None);
        for (side, report) in state.legs().iter().enumerate() {
            if report.lock == LockState::Releasing
                && (1..=3).contains(&held_for[side])
                && report.stance > 0.99
            {
                early += 1;
            }
            held_for[side] = if report.lock == LockState::Held {
                held += 1;
                held_for[side] + 1
            } else {
                0
            };
        }
    }
    (early, held)
}

/// A foot put down on ground lower than the root stands on (a step down,
/// a slope down) is held as on flat ground: its leg reaches it from the
/// pelvis lowered for it. (Before, the stretch was measured from the hip
/// as animated, before the pelvis went down: on a 5 % slope down at the
/// clip's speed 12 feet were let go just after they were put down against
/// 1 on flat ground, and at 1.4x the held leg-frames fell from 313 to
/// 236.)
#[test]
fn a_foot_put_down_on_lower_ground_stays_held() {
    type Ground = fn(Vec2) -> f32;
    let grounds: [(&str, Ground); 3] = [
        ("flat", |_| 0.0),
        ("a 10 cm step down", |p| if p.y > 1.0 { -0.10 } else { 0.0 }),
        ("a 5 % slope down", |p| -0.05 * p.y),
    ];
    for speed_share in [0.6, 1.0, 1.4] {
        // (On flat ground a slow root lets a foot go at heel strike: the
        // leg, straight there, cannot reach where it was put down.)
        let (flat_early, flat_held) = early_releases(grounds[0].1, speed_share);
        for (name, ground) in grounds {
            let (early, held) = early_releases(ground, speed_share);
            println!(
                "{name}, {speed_share}x: {early} feet let go just after they were put down ({flat_early} on flat ground); {held} held leg-frames ({flat_held})"
            );
            assert!(
                early <= flat_early,
                "{name}, {speed_share}x: {early} let go"
            );
            assert!(
                held as f32 >= 0.95 * flat_held as f32,
                "{name}, {speed_share}x: held {held} leg-frames"
            );
        }
    }
}

/// The root stops mid-stride and the idle plays (it never lifts a foot):
/// the held foot goes back to the idle's stance a moment later, blended.
/// (Before, it stayed held where the walk had put it down, 0.11 m off the
/// idle's stance a second later, until the character walked or turned
/// again, `problem()` None.)
#[test]
fn a_foot_held_when_the_root_stops_goes_back_to_the_idle() {
    let spec = MannequinSpec::standard();
    let speed = spec.walk_speed();
    let (mut worst_held, mut worst_jump) = (0.0f32, 0.0f32);
    for stop in (120..180).step_by(10) {
        let mut app = app_on(|_| 0.0);
        let mannequin = locked_walker_that_can_idle(&mut app, &spec);
        let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
        let mut last: Option<[Vec3; 2]> = None;
        for frame in 0..stop + 300 {
            walk_root_on(
                &mut app,
                mannequin.root,
                speed * frame.min(stop) as f32 / 60.0,
            );
            if frame == stop {
                play_the_idle(&mut app, &mannequin);
            }
            let state = next_rig_frame(&mut app, mannequin.root);
            assert_eq!(state.problem(), None);
            if frame > stop + 60 {
                for report in state.legs() {
                    if report.lock == LockState::Held {
                        worst_held = worst_held.max(report.slide);
                    }
                }
            }
            let now = feet.map(|foot| global_translation(&app, foot));
            // (The clip's own switch from walk to idle is a jump: only
            // the frames after it count.)
            if let Some(before) = last.filter(|_| frame > stop + 1) {
                for (now, before) in now.iter().zip(before) {
                    worst_jump = worst_jump.max(now.distance(before));
                }
            }
            last = Some(now);
        }
    }
    println!(
        "stopped into an idle: a held foot at most {worst_held:.4} m off the idle's stance a second on; the feet moved at most {worst_jump:.4} m a frame"
    );
    assert!(worst_held < 0.02, "{worst_held} m");
    // (The clip's switch itself can put the foot past `release_radius` of
    // where it is held: that release's blend moves it most, 3.4 cm a
    // frame, with or without this test's fix; no pop beyond it.)
    assert!(worst_jump < 0.05, "{worst_jump} m a frame");
}
