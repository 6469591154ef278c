//! Foot planting on height fields with the project's own walking mannequin
//! (issue 3): contact error with IK off and on, no change on flat ground,
//! knees and pelvis, and bad ground.

mod common;

use bevy::animation::AnimationPlayer;
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlantingPlugin, FootPlantingState, GroundHit, GroundQuery, HeightField, HeightFieldGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinBones, MannequinSpec, spawn_mannequin};
use common::*;

/// Moves the character's root along +Z at walking speed, its height
/// snapped to the ground under it (what a character controller does).
#[derive(Component)]
struct Walker {
    speed: f32,
    start_z: f32,
    /// Snap the root's height to the ground (else it stays at 0).
    snap: bool,
}

fn walk(mut walkers: Query<(&mut Transform, &Walker)>, time: Res<Time>, ground: Res<HeightField>) {
    for (mut transform, walker) in &mut walkers {
        let z = walker.start_z + walker.speed * time.elapsed_secs();
        let height = Some(ground.height(0.0, z))
            .filter(|h| h.is_finite() && walker.snap)
            .unwrap_or(0.0);
        transform.translation = Vec3::new(0.0, height, z);
    }
}

struct Walk {
    app: App,
    spec: MannequinSpec,
    bones: MannequinBones,
}

/// A broken ground query: every ray "hits" NaN.
#[derive(SystemParam)]
struct NanGround;

impl GroundQuery for NanGround {
    fn cast_down(_: &mut NanGround, _: Vec3, _: Vec3, _: f32) -> Option<GroundHit> {
        Some(GroundHit::new(Vec3::NAN, Vec3::NAN))
    }
}

/// A ground whose hits report the face's normal as a back face has it
/// (pointing down), as a custom ray cast may: the height field's heights.
#[derive(SystemParam)]
struct BackFaceGround<'w> {
    field: Res<'w, HeightField>,
}

impl GroundQuery for BackFaceGround<'static> {
    fn cast_down(
        ground: &mut BackFaceGround,
        origin: Vec3,
        _up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        let hit = ground.field.cast_down(origin, max_distance)?;
        Some(GroundHit::new(hit.point, -hit.normal))
    }
}

fn walking(ground: HeightField, ik: bool, start_z: f32, moving: bool) -> Walk {
    walking_on::<HeightFieldGround>(ground, ik, start_z, moving)
}

fn walking_on<G: GroundQuery>(ground: HeightField, ik: bool, start_z: f32, moving: bool) -> Walk {
    let spec = MannequinSpec::standard();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<G>::default())
            .insert_resource(ground)
            .add_systems(Update, walk);
    });
    let walk_clip = spec.sample_walk(48);
    let bones = spawn_mannequin(
        app.world_mut(),
        &spec,
        Transform::from_xyz(0.0, 0.0, start_z),
        &[walk_clip],
    );
    let speed = if moving { spec.walk_speed() } else { 0.0 };
    let mut root = app.world_mut().entity_mut(bones.root);
    root.get_mut::<AnimationPlayer>()
        .unwrap()
        .play(bones.clips[0])
        .repeat();
    root.insert(Walker {
        speed,
        start_z,
        snap: true,
    });
    if ik {
        root.insert(spec.foot_planting());
    }
    Walk { app, spec, bones }
}

impl Walk {
    /// Walk phase (0..1) of the clip as last sampled.
    fn phase(&self) -> f32 {
        let player = self
            .app
            .world()
            .get::<AnimationPlayer>(self.bones.root)
            .unwrap();
        let seek = player.animation(self.bones.clips[0]).unwrap().seek_time();
        (seek / self.spec.walk_cycle).rem_euclid(1.0)
    }

    /// Height of each sole above the ground (negative: sunk in), from the
    /// feet's world transforms after propagation.
    fn sole_heights(&self, ground: &HeightField) -> [f32; 2] {
        [true, false].map(|left| {
            let foot = self.bones.get(MannequinSpec::leg(left)[2]);
            let ankle = self
                .app
                .world()
                .get::<GlobalTransform>(foot)
                .unwrap()
                .compute_transform();
            let sole = ankle.translation - ankle.rotation * Vec3::Y * self.spec.ankle_height;
            sole.y - ground.height(sole.x, sole.z)
        })
    }

    fn local_pose(&mut self) -> Vec<Transform> {
        self.bones
            .bones
            .iter()
            .map(|bone| *self.app.world().get::<Transform>(*bone).unwrap())
            .collect()
    }
}

/// Flat, a 20 cm step up, flat, a 20 degree slope up, flat, a 20 cm step
/// down, flat.
fn course() -> HeightField {
    let slope = 20f32.to_radians().tan();
    HeightField::new(move |p: Vec2| {
        let z = p.y;
        let top = 0.2 + slope * 1.2;
        match z {
            z if z < 1.5 => 0.0,
            z if z < 3.0 => 0.2,
            z if z < 4.2 => 0.2 + slope * (z - 3.0),
            z if z < 5.5 => top,
            _ => top - 0.2,
        }
    })
}

#[derive(Default, Debug)]
struct ContactStats {
    frames: usize,
    sum: f32,
    max: f32,
}

impl ContactStats {
    fn add(&mut self, error: f32) {
        self.frames += 1;
        self.sum += error.abs();
        self.max = self.max.max(error.abs());
    }
    fn mean(&self) -> f32 {
        self.sum / self.frames.max(1) as f32
    }
}

fn walk_course(ik: bool) -> (ContactStats, Walk) {
    let ground = course();
    let mut walk = walking(ground.clone(), ik, -0.5, true);
    let mut stats = ContactStats::default();
    let frames = (7.0 / walk.spec.walk_speed() * 60.0) as usize;
    for _ in 0..frames {
        walk.app.update();
        assert_all_transforms_finite(&mut walk.app);
        let phase = walk.phase();
        let heights = walk.sole_heights(&ground);
        for (side, left) in [(0, true), (1, false)] {
            if walk.spec.walk_in_stance(left, phase, 0.02) {
                stats.add(heights[side]);
            }
        }
    }
    (stats, walk)
}

#[test]
fn stance_soles_stay_on_steps_and_slopes() {
    let (off, _) = walk_course(false);
    let (on, walk) = walk_course(true);
    let scale = walk.spec.height() / 1.8;
    println!(
        "step + slope course, {} stance samples: IK off mean {:.4} m max {:.4} m; IK on mean {:.4} m max {:.4} m",
        on.frames,
        off.mean(),
        off.max,
        on.mean(),
        on.max
    );
    assert!(on.frames > 300);
    assert!(
        off.max > 0.1,
        "the course should challenge the plain animation"
    );
    assert!(
        on.max <= 0.01 * scale,
        "a stance sole was {:.4} m off the ground",
        on.max
    );
}

#[test]
fn flat_ground_at_the_animation_floor_changes_nothing() {
    let ground = HeightField::flat(0.0);
    let mut plain = walking(ground.clone(), false, 0.0, true);
    let mut planted = walking(ground, true, 0.0, true);
    // Planting alone: foot locking (on by default) holds a stance foot
    // where it touched down, which the clip's own foot, sliding a little
    // about the root's average speed, is not (1.4e-5 rad at a hip);
    // `tests/foot_locking.rs` holds locking to its bars.
    planted
        .app
        .world_mut()
        .get_mut::<bevy_ik_rig::foot_planting::FootPlanting>(planted.bones.root)
        .unwrap()
        .locking
        .enabled = false;
    for frame in 0..150 {
        plain.app.update();
        planted.app.update();
        for (bone, (a, b)) in plain
            .local_pose()
            .iter()
            .zip(planted.local_pose())
            .enumerate()
        {
            assert!(
                a.translation.abs_diff_eq(b.translation, 1e-5)
                    && bevy_ik_rig::solvers::rotation_angle_between(a.rotation, b.rotation) < 1e-5,
                "frame {frame} bone {:?}: {a:?} vs {b:?}",
                Bone::ALL[bone]
            );
        }
    }
}

/// Along the course, against the same walk without foot planting (in
/// lockstep): the pelvis is never raised (`raise_pelvis` is off), goes down
/// far enough that every ankle reaches its target, and no lower than the
/// lowest ankle was moved down unless a leg needs it to reach (that leg is
/// then at full stretch: with the pelvis any higher it would fall short);
/// it does go down on the course; the knees never bend backward.
#[test]
fn knees_stay_forward_and_the_pelvis_drops_no_more_than_needed() {
    let ground = course();
    let mut plain = walking(ground.clone(), false, -0.5, true);
    let mut walk = walking(ground, true, -0.5, true);
    let rig = walk
        .app
        .world()
        .get::<bevy_ik_rig::foot_planting::FootPlanting>(walk.bones.root)
        .unwrap();
    assert!(!rig.raise_pelvis && rig.up == Vec3::Y);
    let pelvis = walk.bones.get(Bone::Hips);
    let mut lowest_pelvis = 0.0f32;
    let (mut worst_error, mut worst_report) = (0.0f32, 0.0f32);
    let mut stretched_frames = 0;
    for frame in 0..400 {
        plain.app.update();
        walk.app.update();
        let root = global_translation(&walk.app, walk.bones.root);
        assert!(
            root.abs_diff_eq(global_translation(&plain.app, plain.bones.root), 1e-6),
            "frame {frame}: the walks are out of step"
        );
        let drop = (global_translation(&walk.app, pelvis)
            - global_translation(&plain.app, plain.bones.get(Bone::Hips)))
        .y;
        assert!(drop <= 1e-6, "frame {frame}: pelvis raised by {drop}");
        let state = walk
            .app
            .world()
            .get::<FootPlantingState>(walk.bones.root)
            .unwrap();
        worst_report = worst_report.max((state.pelvis_offset() - drop).abs());
        assert!(
            (state.pelvis_offset() - drop).abs() < 1e-5,
            "frame {frame}: the pelvis moved {drop}, reported {}",
            state.pelvis_offset()
        );
        lowest_pelvis = lowest_pelvis.min(drop);
        // How far each ankle went down from its animated place, and how
        // stretched each leg ends up.
        let mut lowest_ankle = 0.0f32;
        let mut most_stretched = 0.0f32;
        for (side, left) in [(0, true), (1, false)] {
            let [hip, knee, ankle, _] = MannequinSpec::leg(left)
                .map(|bone| global_translation(&walk.app, walk.bones.get(bone)));
            let animated_ankle =
                global_translation(&plain.app, plain.bones.get(MannequinSpec::leg(left)[2]));
            let target = state.legs()[side].ankle_target;
            let error = ankle.distance(target);
            worst_error = worst_error.max(error);
            assert!(
                error < 1e-4,
                "frame {frame}: an ankle is {error} m from its target (pelvis {drop})"
            );
            lowest_ankle = lowest_ankle.min((ankle - animated_ankle).y);
            let reach = hip.distance(knee) + knee.distance(ankle);
            most_stretched = most_stretched.max(hip.distance(ankle) / reach);
            // The knee's offset across the hip-to-ankle line points forward.
            let line = (ankle - hip).normalize();
            let bend = knee - hip;
            let across = bend - line * line.dot(bend);
            assert!(
                across.z > -1e-3,
                "frame {frame}: a knee bends backward ({across})"
            );
        }
        if drop < lowest_ankle - 1e-4 {
            stretched_frames += 1;
            assert!(
                most_stretched >= 0.998,
                "frame {frame}: the pelvis went {drop}, the lowest ankle only {lowest_ankle}, and no leg needed it (most stretched {most_stretched})"
            );
        }
    }
    println!(
        "pelvis along the course: lowest {lowest_pelvis:.4} m, reported within {worst_report:e} m; ankles within {worst_error:e} m of their targets; {stretched_frames} of 400 frames lower than the lowest ankle, for a leg at full stretch"
    );
    assert!(
        lowest_pelvis < -0.1,
        "the pelvis never went down ({lowest_pelvis})"
    );
}

#[test]
fn no_ground_nan_ground_and_teleports_are_survived() {
    // No hit: the ground is far below every ray.
    let mut plain = walking(HeightField::flat(-50.0), false, 0.0, false);
    let mut planted = walking(HeightField::flat(-50.0), true, 0.0, false);
    for _ in 0..60 {
        plain.app.update();
        planted.app.update();
    }
    for (a, b) in plain.local_pose().iter().zip(planted.local_pose()) {
        assert!(bevy_ik_rig::solvers::rotation_angle_between(a.rotation, b.rotation) < 1e-5);
        assert!(a.translation.abs_diff_eq(b.translation, 1e-5));
    }

    // A ground query that answers NaN.
    let mut walk = walking_on::<NanGround>(HeightField::flat(0.0), true, 0.0, true);
    for _ in 0..60 {
        walk.app.update();
        assert_all_transforms_finite(&mut walk.app);
    }
    let state = walk
        .app
        .world()
        .get::<FootPlantingState>(walk.bones.root)
        .unwrap();
    assert!(state.problem().is_some(), "NaN ground is reported");

    // A 100 m teleport in one frame onto a 30 cm step.
    let ground = HeightField::new(|p: Vec2| if p.y > 90.0 { 0.3 } else { 0.0 });
    let mut walk = walking(ground.clone(), true, 0.0, false);
    for _ in 0..30 {
        walk.app.update();
    }
    // The root stays at height 0: the feet must go up 30 cm at once.
    let mut walker = walk
        .app
        .world_mut()
        .get_mut::<Walker>(walk.bones.root)
        .unwrap();
    walker.start_z = 100.0;
    walker.snap = false;
    let mut worst = 0.0f32;
    let mut stance_samples = 0;
    for _ in 0..60 {
        walk.app.update();
        assert_all_transforms_finite(&mut walk.app);
        // The correction starts afresh: no slow slide from the old ground.
        let phase = walk.phase();
        for (side, height) in walk.sole_heights(&ground).into_iter().enumerate() {
            if walk.spec.walk_in_stance(side == 0, phase, 0.02) {
                worst = worst.max(height.abs());
                stance_samples += 1;
            }
        }
    }
    assert!(stance_samples > 30);
    let root = walk
        .app
        .world()
        .get::<GlobalTransform>(walk.bones.root)
        .unwrap()
        .translation();
    assert!(root.z > 99.0);
    assert!(
        worst < 0.01,
        "after a teleport a stance foot was {worst} m off the ground"
    );
}

/// Rigs planted together (in batches shared by two compute threads, each
/// batch reading, casting and solving its rigs) come out exactly as each
/// rig planted alone: their reports and every bone's local transform, to
/// the bit (a rig's pose written onto another's bones would show in the
/// bones, not in the reports, which are made before the writes).
#[test]
fn rigs_planted_together_match_each_planted_alone() {
    assert!(
        two_compute_threads() >= 2,
        "the parallel path is not tested"
    );
    let hills = || HeightField::new(|p: Vec2| 0.15 * (0.7 * p.x).sin() * (0.6 * p.y).cos());
    let spec = MannequinSpec::standard();
    let at = |rig: usize| Vec3::new((rig % 10) as f32 * 1.3, 0.0, (rig / 10) as f32 * 1.7);
    let planted = |rigs: &[usize]| {
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(hills());
        });
        let characters: Vec<MannequinBones> = rigs
            .iter()
            .map(|&rig| {
                let mannequin = walking_mannequin(&mut app, &spec, at(rig));
                app.world_mut()
                    .entity_mut(mannequin.root)
                    .insert(spec.foot_planting());
                mannequin
            })
            .collect();
        for _ in 0..30 {
            app.update();
        }
        characters
            .iter()
            .map(|mannequin| {
                let state = app
                    .world()
                    .get::<FootPlantingState>(mannequin.root)
                    .unwrap();
                assert_eq!(state.problem(), None);
                let bones: Vec<String> = mannequin
                    .bones
                    .iter()
                    .map(|&bone| format!("{:?}", app.world().get::<Transform>(bone).unwrap()))
                    .collect();
                (state.legs().to_vec(), state.pelvis_offset(), bones)
            })
            .collect::<Vec<_>>()
    };
    let all: Vec<usize> = (0..100).collect();
    let together = planted(&all);
    for (rig, (legs, _, _)) in together.iter().enumerate() {
        assert_eq!(legs.len(), 2, "rig {rig}: not planted");
        for leg in legs {
            assert!(leg.hit.is_some(), "rig {rig}: no ground");
            assert!(leg.error < 1e-4, "rig {rig}: ankle {} m off", leg.error);
        }
    }
    for rig in [0, 37, 99] {
        assert_eq!(planted(&[rig])[0], together[rig], "rig {rig}");
    }
}

/// A still rig whose thighs hang from a socket bone below the pelvis (so
/// foot planting rebuilds each hip's parent by walking up through the
/// pelvis) plants its feet exactly as the same rig with the thighs right
/// under the pelvis, frame after frame, and reports the same animated
/// ankles and targets: the walk takes the pelvis at its pre-IK pose, not
/// at what IK wrote last frame.
#[test]
fn thighs_below_a_socket_bone_plant_like_thighs_under_the_pelvis() {
    use bevy_ik_rig::foot_planting::{BoneRef, FootPlanting, FootPlantingLeg};

    // Under each rig (at x = -10 and 10), the left foot is over a 6 cm
    // step, the right one over a 4 cm dip.
    let ground = HeightField::new(|p: Vec2| {
        if p.x - (p.x / 10.0).round() * 10.0 > 0.0 {
            0.06
        } else {
            -0.04
        }
    });
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(ground);
    });
    let world = app.world_mut();
    // Returns the rig's root and ankles.
    let mut spawn_rig = |x: f32, sockets: bool| {
        let root = world.spawn(Transform::from_xyz(x, 0.0, 0.0)).id();
        let pelvis = world
            .spawn((
                Transform::from_xyz(0.0, 0.96, 0.0).with_rotation(Quat::from_rotation_y(0.2)),
                ChildOf(root),
            ))
            .id();
        let mut legs = Vec::new();
        let mut ankles = Vec::new();
        for side in [1.0, -1.0] {
            let hip_offset = Vec3::new(0.1 * side, -0.02, 0.0);
            let (hip_parent, hip_at) = if sockets {
                let socket = world
                    .spawn((
                        Transform::from_translation(0.5 * hip_offset)
                            .with_rotation(Quat::from_rotation_x(0.1)),
                        ChildOf(pelvis),
                    ))
                    .id();
                let at = Quat::from_rotation_x(-0.1) * (0.5 * hip_offset);
                (
                    socket,
                    Transform::from_translation(at).with_rotation(Quat::from_rotation_x(-0.1)),
                )
            } else {
                (pelvis, Transform::from_translation(hip_offset))
            };
            let hip = world.spawn((hip_at, ChildOf(hip_parent))).id();
            let knee = world
                .spawn((Transform::from_xyz(0.0, -0.44, 0.03), ChildOf(hip)))
                .id();
            let ankle = world
                .spawn((Transform::from_xyz(0.0, -0.42, -0.03), ChildOf(knee)))
                .id();
            legs.push(FootPlantingLeg {
                hip: BoneRef::Entity(hip),
                knee: BoneRef::Entity(knee),
                ankle: BoneRef::Entity(ankle),
                ..default()
            });
            ankles.push(ankle);
        }
        world.entity_mut(root).insert(FootPlanting {
            pelvis: BoneRef::Entity(pelvis),
            legs,
            foot_height: 0.08,
            ..FootPlanting::scaled(0.86)
        });
        (root, ankles)
    };
    let direct = spawn_rig(-10.0, false);
    let socketed = spawn_rig(10.0, true);
    let pose = |app: &App, (root, ankles): &(Entity, Vec<Entity>)| {
        let state = app.world().get::<FootPlantingState>(*root).unwrap();
        assert_eq!(state.problem(), None);
        let root_x = global_translation(app, *root).x;
        let ankles: Vec<Vec3> = ankles
            .iter()
            .map(|&ankle| global_translation(app, ankle) - Vec3::X * root_x)
            .collect();
        (state.pelvis_offset(), ankles, state.legs().to_vec())
    };
    let mut first = None;
    for frame in 0..40 {
        app.update();
        let (direct_offset, direct_ankles, direct_legs) = pose(&app, &direct);
        let (offset, ankles, legs) = pose(&app, &socketed);
        assert!(
            (offset - direct_offset).abs() < 1e-5,
            "frame {frame}: {offset} against {direct_offset}"
        );
        for (a, b) in ankles.iter().zip(&direct_ankles) {
            assert!(a.abs_diff_eq(*b, 1e-5), "frame {frame}: {a} against {b}");
        }
        // The reports too (what the gizmos draw): the animated ankle is read
        // with the pelvis at its pre-IK pose.
        for (leg, direct_leg) in legs.iter().zip(&direct_legs) {
            let shift = Vec3::X * 20.0;
            assert!(
                leg.error < 1e-4 && direct_leg.error < 1e-4,
                "frame {frame}: {leg:?}"
            );
            assert!(
                (leg.animated_ankle - shift).abs_diff_eq(direct_leg.animated_ankle, 1e-5)
                    && (leg.ankle_target - shift).abs_diff_eq(direct_leg.ankle_target, 1e-5),
                "frame {frame}: {leg:?} against {direct_leg:?}"
            );
        }
        if frame == 20 {
            first = Some((offset, ankles));
        } else if frame > 20 {
            // Settled, and no build-up from frame to frame.
            let (settled_offset, settled_ankles) = first.as_ref().unwrap();
            assert!((offset - settled_offset).abs() < 1e-5, "frame {frame}");
            for (a, b) in ankles.iter().zip(settled_ankles) {
                assert!(a.abs_diff_eq(*b, 1e-5), "frame {frame}");
            }
        }
    }
    // The dip is reached by lowering the pelvis.
    let (offset, _, _) = pose(&app, &socketed);
    assert!(offset < -0.03, "pelvis offset {offset}");
}

/// Walking in place, the root held at the animation's floor, on ground
/// 5 cm above it (both feet on higher ground), with `raise_pelvis` as
/// given: per frame, how far the pelvis went up against the same walk
/// without foot planting, and how far each ankle is from its target.
fn pelvis_on_higher_ground(raise_pelvis: bool) -> Vec<(f32, [f32; 2])> {
    let ground = HeightField::flat(0.05);
    let mut plain = walking(ground.clone(), false, 0.0, false);
    let mut walk = walking(ground, true, 0.0, false);
    for walk in [&mut plain, &mut walk] {
        let root = walk.bones.root;
        walk.app.world_mut().get_mut::<Walker>(root).unwrap().snap = false;
    }
    walk.app
        .world_mut()
        .get_mut::<bevy_ik_rig::foot_planting::FootPlanting>(walk.bones.root)
        .unwrap()
        .raise_pelvis = raise_pelvis;
    (0..120)
        .map(|_| {
            plain.app.update();
            walk.app.update();
            let rise = (global_translation(&walk.app, walk.bones.get(Bone::Hips))
                - global_translation(&plain.app, plain.bones.get(Bone::Hips)))
            .y;
            let state = walk
                .app
                .world()
                .get::<FootPlantingState>(walk.bones.root)
                .unwrap();
            let errors = [true, false].map(|left| {
                let ankle = walk.bones.get(MannequinSpec::leg(left)[2]);
                let target = state.legs()[usize::from(!left)].ankle_target;
                global_translation(&walk.app, ankle).distance(target)
            });
            (rise, errors)
        })
        .collect()
}

/// Both feet on higher ground, `raise_pelvis` off: the pelvis stays where
/// the animation put it, and the legs bend so the ankles still reach.
#[test]
fn the_pelvis_stays_down_on_higher_ground_without_raise_pelvis() {
    for (frame, (rise, errors)) in pelvis_on_higher_ground(false).into_iter().enumerate() {
        assert!(rise.abs() < 1e-6, "frame {frame}: pelvis moved {rise}");
        for error in errors {
            assert!(error < 1e-4, "frame {frame}: an ankle {error} m off");
        }
    }
}

/// Both feet on higher ground, `raise_pelvis` on: once settled the pelvis
/// rises with the feet, by about their 5 cm and never more, and the ankles
/// reach.
///
/// It failed until each foot's `pelvis_need` stopped being capped at zero
/// (the lower of its ground offset and `root_drop_to_reach`, never above
/// zero), which made `raise_pelvis` change nothing.
#[test]
fn the_pelvis_rises_with_the_feet_with_raise_pelvis() {
    for (frame, (rise, errors)) in pelvis_on_higher_ground(true).into_iter().enumerate() {
        assert!(
            rise <= 0.05 + 1e-5,
            "frame {frame}: pelvis up {rise}, more than the ground"
        );
        if frame >= 60 {
            assert!(rise > 0.04, "frame {frame}: pelvis up only {rise}");
        }
        for error in errors {
            assert!(error < 1e-4, "frame {frame}: an ankle {error} m off");
        }
    }
}

/// A leg whose ankle is a leaf and whose foot is a control bone under the
/// root (as Blender's IK rigs export): spawns root, pelvis, and per leg
/// hip > knee > ankle plus a foot bone at the ankle, turned and a little
/// off it. Returns the root, the ankles, the feet and the knees.
fn rig_with_foot_controls(
    app: &mut App,
    foot_control: impl Fn(Entity) -> bevy_ik_rig::foot_planting::FootControl,
) -> (Entity, Vec<Entity>, Vec<Entity>, Vec<Entity>) {
    use bevy_ik_rig::foot_planting::{BoneRef, FootPlanting, FootPlantingLeg};
    let world = app.world_mut();
    let root = world.spawn(Transform::default()).id();
    let pelvis = world
        .spawn((Transform::from_xyz(0.0, 0.96, 0.0), ChildOf(root)))
        .id();
    let (mut ankles, mut feet, mut knees, mut legs) = (vec![], vec![], vec![], vec![]);
    for side in [1.0, -1.0] {
        let hip = world
            .spawn((Transform::from_xyz(0.1 * side, -0.02, 0.0), ChildOf(pelvis)))
            .id();
        let knee = world
            .spawn((Transform::from_xyz(0.0, -0.44, 0.03), ChildOf(hip)))
            .id();
        let ankle = world
            .spawn((Transform::from_xyz(0.0, -0.42, -0.03), ChildOf(knee)))
            .id();
        // The ankle's world position: (0.1 side, 0.08, 0).
        let foot = world
            .spawn((
                Transform::from_xyz(0.1 * side, 0.085, 0.004)
                    .with_rotation(Quat::from_rotation_x(0.3)),
                ChildOf(root),
            ))
            .id();
        legs.push(FootPlantingLeg {
            hip: BoneRef::Entity(hip),
            knee: BoneRef::Entity(knee),
            ankle: BoneRef::Entity(ankle),
            foot_control: foot_control(knee),
            ..default()
        });
        ankles.push(ankle);
        feet.push(foot);
        knees.push(knee);
    }
    world.entity_mut(root).insert(FootPlanting {
        pelvis: BoneRef::Entity(pelvis),
        legs,
        foot_height: 0.08,
        ..FootPlanting::scaled(0.86)
    });
    (root, ankles, feet, knees)
}

/// The world transform of `entity` after the frame.
fn world_transform(app: &App, entity: Entity) -> Transform {
    app.world()
        .get::<GlobalTransform>(entity)
        .unwrap()
        .compute_transform()
}

/// A headless app with foot planting on a height field with a step of
/// `height` where x > 0.
fn app_on_a_step(height: f32) -> App {
    let ground = HeightField::new(move |p: Vec2| if p.x > 0.0 { height } else { 0.0 });
    headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(ground);
    })
}

/// Flat ground at `height` that misses every ray while `missing` is set (a
/// seam between tiles, a collider rebuilt for a frame).
fn ground_that_can_miss(
    height: f32,
) -> (HeightField, std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let missing = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = missing.clone();
    let ground = HeightField::new(move |_| {
        if flag.load(std::sync::atomic::Ordering::Relaxed) {
            1e3
        } else {
            height
        }
    });
    (ground, missing)
}

/// The idle mannequin on ground 10 cm above its root, locking off: one
/// frame with no hit under either foot does not drop the stance soles.
/// (Before, 90 % of the step was let go in that frame, at the stance
/// smoothing's rate: the soles 9.9 cm into the step, 1.7 cm the frame
/// after.)
#[test]
fn a_ground_that_misses_for_a_frame_keeps_the_stance_feet_on_it() {
    let (ground, missing) = ground_that_can_miss(0.1);
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(ground);
    });
    let spec = MannequinSpec::standard();
    let mannequin = mannequin_playing(&mut app, &spec, Transform::default(), spec.sample_idle(48));
    let mut rig = spec.foot_planting();
    rig.locking = bevy_ik_rig::foot_planting::FootLocking::off(spec.leg_length());
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    for _ in 0..60 {
        next_rig_frame(&mut app, mannequin.root);
    }
    let mut worst = 0.0f32;
    for frame in 0..4 {
        missing.store(frame == 0, std::sync::atomic::Ordering::Relaxed);
        let legs = next_rig_frame(&mut app, mannequin.root).legs().to_vec();
        assert_eq!(
            legs[0].hit.is_none(),
            frame == 0,
            "the report says what the ray found"
        );
        for (leg, foot) in legs.iter().zip(feet) {
            if leg.stance > 0.99 {
                let sole = global_translation(&app, foot).y - spec.ankle_height;
                worst = worst.max((sole - 0.1).abs());
            }
        }
    }
    println!("a frame with no ground hit: stance soles at most {worst:.4} m off the ground");
    assert!(worst < 0.01, "{worst} m");
}

/// A foot control bone outside the leg (found by itself: the ankle is a
/// leaf and the bone sits where the ankle is) follows the leg onto a 6 cm
/// step, keeping its offset from the ankle; the report names it.
#[test]
fn a_foot_control_bone_follows_its_leg_onto_a_step() {
    use bevy_ik_rig::foot_planting::FootControl;
    let mut app = app_on_a_step(0.06);
    let (root, ankles, feet, _) = rig_with_foot_controls(&mut app, |_| FootControl::Auto);
    let offsets = |app: &App| foot_offsets(app, &ankles, &feet);
    // As spawned: the ankle unturned at (0.1 side, 0.08, 0).
    let before = [(Vec3::new(0.0, 0.005, 0.004), Quat::from_rotation_x(0.3)); 2];
    for _ in 0..60 {
        app.update();
    }
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.problem(), None);
    let reported: Vec<Option<Entity>> = state.legs().iter().map(|leg| leg.foot_control).collect();
    assert_eq!(reported, vec![Some(feet[0]), Some(feet[1])]);
    let lifted = global_translation(&app, ankles[0]).y;
    assert!(
        lifted > 0.13,
        "the left ankle did not climb the step ({lifted})"
    );
    for ((position, rotation), (was_position, was_rotation)) in offsets(&app).iter().zip(&before) {
        let turn = bevy_ik_rig::solvers::rotation_angle_between(*rotation, *was_rotation);
        println!(
            "foot offset moved {:e}, turned {turn:e}",
            position.distance(*was_position)
        );
        assert!(position.distance(*was_position) < 1e-4 && turn < 1e-4);
    }
    // The foot went up the step with the ankle.
    assert!((global_translation(&app, feet[0]).y - 0.085 - 0.06).abs() < 0.005);
}

/// Each foot control bone's pose in its ankle's frame (world offset and
/// turn), after the frame.
fn foot_offsets(app: &App, ankles: &[Entity], feet: &[Entity]) -> Vec<(Vec3, Quat)> {
    ankles
        .iter()
        .zip(feet)
        .map(|(&ankle, &foot)| {
            let (a, f) = (world_transform(app, ankle), world_transform(app, foot));
            (
                a.rotation.inverse() * (f.translation - a.translation),
                a.rotation.inverse() * f.rotation,
            )
        })
        .collect()
}

/// The foot control bones go with the ankles as written: at half weight
/// onto a 20 cm step (the ankle lands between the animation and the
/// solve), and under a non-uniform scale of the character (where the full
/// transforms, not the solver's model, put the ankle). (Before, each was
/// carried to the solver's full-weight ankle and then blended, or to the
/// solver's aim under the scale: off the shin's end by centimetres, with
/// `problem()` None.)
#[test]
fn a_foot_control_bone_follows_its_ankle_as_written() {
    use bevy_ik_rig::foot_planting::FootControl;
    for (weight, scale) in [(0.5, Vec3::ONE), (1.0, Vec3::new(1.0, 1.15, 1.0))] {
        let mut app = app_on_a_step(0.2);
        let (root, ankles, feet, _) = rig_with_foot_controls(&mut app, |_| FootControl::Auto);
        app.world_mut().get_mut::<Transform>(root).unwrap().scale = scale;
        app.world_mut()
            .get_mut::<bevy_ik_rig::foot_planting::FootPlanting>(root)
            .unwrap()
            .weight = weight;
        for _ in 0..60 {
            app.update();
        }
        let lifted = global_translation(&app, ankles[0]).y - 0.08 * scale.y;
        assert!(
            lifted > 0.03,
            "weight {weight}: the ankle stayed ({lifted})"
        );
        // As spawned, in the world (the scale stretches the offset).
        let was = (
            scale * Vec3::new(0.0, 0.005, 0.004),
            Quat::from_rotation_x(0.3),
        );
        for (position, rotation) in foot_offsets(&app, &ankles, &feet) {
            let turn = bevy_ik_rig::solvers::rotation_angle_between(rotation, was.1);
            let moved = if scale == Vec3::ONE {
                position.distance(was.0)
            } else {
                // (The scale's world rotations are not the matrices'.)
                (position.length() - was.0.length()).abs()
            };
            assert!(
                moved < 1e-4 && (scale != Vec3::ONE || turn < 1e-4),
                "weight {weight}, scale {scale}: the foot's offset moved {moved:e}, turned {turn:e}"
            );
        }
    }
}

/// Knees locked a little behind the hip-ankle line (0.6 % of the leg),
/// one foot on a 10 cm step: both knees bend forward, and neither leg is
/// turned half a turn about its line. (Before, the legs kept the backward
/// bend and were turned round to the forward pole: `error()` about 0, the
/// thighs and shins twisted.)
#[test]
fn locked_knees_bend_forward_without_a_half_turn() {
    use bevy_ik_rig::foot_planting::FootControl;
    let mut app = app_on_a_step(0.1);
    let (root, ankles, _, knees) = rig_with_foot_controls(&mut app, |_| FootControl::Off);
    for (&knee, &ankle) in knees.iter().zip(&ankles) {
        app.world_mut()
            .get_mut::<Transform>(knee)
            .unwrap()
            .translation = Vec3::new(0.0, -0.44, -0.005);
        app.world_mut()
            .get_mut::<Transform>(ankle)
            .unwrap()
            .translation = Vec3::new(0.0, -0.42, 0.005);
    }
    for _ in 0..30 {
        app.update();
    }
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.problem(), None);
    for (leg, (&knee, &ankle)) in knees.iter().zip(&ankles).enumerate() {
        assert!(state.legs()[leg].error < 1e-4, "{:?}", state.legs()[leg]);
        let hip = app.world().get::<ChildOf>(knee).unwrap().parent();
        let [hip_at, knee_at, ankle_at] =
            [hip, knee, ankle].map(|bone| global_translation(&app, bone));
        let line = (ankle_at - hip_at).normalize();
        let across = (knee_at - hip_at).reject_from(line);
        assert!(
            across.z > 0.0,
            "leg {leg}: the knee bends backward ({across})"
        );
        for bone in [hip, knee] {
            let turned = app.world().get::<Transform>(bone).unwrap().rotation;
            let angle = turned.angle_between(Quat::IDENTITY);
            assert!(angle < 1.0, "leg {leg}: a bone turned {angle} rad");
        }
    }
}

/// Knees whose animation puts them about 2 % of the leg behind the
/// hip-ankle line, 1.8 % and 2.2 % on alternate frames: once bent
/// backward they stay so, not changing sides frame after frame (before,
/// the knee bent forward on every 1.8 % frame and backward on every 2.2 %
/// one: 29 changes in 30 frames).
#[test]
fn a_knee_about_two_percent_behind_keeps_its_side() {
    use bevy_ik_rig::foot_planting::FootControl;
    let mut app = app_on_a_step(0.1);
    let (_, ankles, _, knees) = rig_with_foot_controls(&mut app, |_| FootControl::Off);
    let leg = 0.86;
    let mut sides = Vec::new();
    for frame in 0..30 {
        let behind = if frame % 2 == 0 { 0.022 } else { 0.018 } * leg;
        for (&knee, &ankle) in knees.iter().zip(&ankles) {
            app.world_mut()
                .get_mut::<Transform>(knee)
                .unwrap()
                .translation = Vec3::new(0.0, -0.44, -behind);
            app.world_mut()
                .get_mut::<Transform>(ankle)
                .unwrap()
                .translation = Vec3::new(0.0, -0.42, behind);
        }
        app.update();
        let knee = knees[0];
        let hip = app.world().get::<ChildOf>(knee).unwrap().parent();
        let [hip_at, knee_at, ankle_at] =
            [hip, knee, ankles[0]].map(|bone| global_translation(&app, bone));
        let across = (knee_at - hip_at).reject_from((ankle_at - hip_at).normalize());
        sides.push(across.z < 0.0);
    }
    let changes = sides.windows(2).filter(|pair| pair[0] != pair[1]).count();
    assert!(
        sides.iter().all(|&back| back),
        "{sides:?}: {changes} changes"
    );
}

/// A foot control given by hand that is part of the leg (its knee): a
/// warning naming the bone, and the animated pose kept.
#[test]
fn a_foot_control_inside_the_leg_is_refused() {
    use bevy_ik_rig::IkProblem;
    let _serial = common::warnings::capture_warnings();
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl};
    let mut app = app_on_a_step(0.06);
    let (root, ankles, _, knees) =
        rig_with_foot_controls(&mut app, |knee| FootControl::Bone(BoneRef::Entity(knee)));
    for _ in 0..5 {
        app.update();
    }
    assert_all_transforms_finite(&mut app);
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::FollowerInChain(knees[0])));
    let ankle = global_translation(&app, ankles[0]);
    assert!((ankle.y - 0.08).abs() < 1e-5, "the leg moved: {ankle}");
}

/// A foot control that is another leg's bone (its ankle), or one both
/// legs name: refused, a warning naming the bone, and the animated pose
/// kept. Before, the other leg's ankle was written where this leg carried
/// it, after that leg's solve: its turn lost, its `error` about 0 and
/// `problem()` None.
#[test]
fn a_foot_control_of_another_leg_or_shared_is_refused() {
    use bevy_ik_rig::IkProblem;
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl, FootPlanting};
    // (It warns: other tests that count warnings must not hear it.)
    let _serial = common::warnings::capture_warnings();
    for shared in [false, true] {
        let mut app = app_on_a_step(0.06);
        let (root, ankles, feet, _) = rig_with_foot_controls(&mut app, |_| FootControl::Off);
        let control = if shared { feet[0] } else { ankles[0] };
        {
            let mut rig = app.world_mut().get_mut::<FootPlanting>(root).unwrap();
            rig.legs[1].foot_control = FootControl::Bone(BoneRef::Entity(control));
            if shared {
                rig.legs[0].foot_control = FootControl::Bone(BoneRef::Entity(control));
            }
        }
        for _ in 0..5 {
            app.update();
        }
        assert_all_transforms_finite(&mut app);
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        assert_eq!(
            state.problem(),
            Some(IkProblem::FollowerInChain(control)),
            "shared {shared}"
        );
        let ankle = global_translation(&app, ankles[0]);
        assert!((ankle.y - 0.08).abs() < 1e-5, "the leg moved: {ankle}");
    }
}

/// A rig whose first leg finds its foot control by itself and whose second
/// leg's control is refused: the found control is told of once, not every
/// frame the rig is tried again. (Before, the INFO line came each frame.)
#[test]
fn a_found_foot_control_is_told_of_once_while_another_leg_is_refused() {
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl, FootPlanting};
    let _serial = common::warnings::capture_warnings();
    let mut app = app_on_a_step(0.06);
    let (root, ankles, _, _) = rig_with_foot_controls(&mut app, |_| FootControl::Auto);
    app.world_mut().get_mut::<FootPlanting>(root).unwrap().legs[1].foot_control =
        FootControl::Bone(BoneRef::Entity(ankles[0]));
    for _ in 0..10 {
        app.update();
    }
    let told = common::warnings::take_infos()
        .into_iter()
        .filter(|info| info.contains("so that bone follows the leg"))
        .count();
    assert!(told <= 1, "told {told} times in 10 frames");
}

/// `rig` with one leg, `leg` with its bones, spawned under a new root:
/// `offsets` are the pelvis's from the root, then the hip's, the knee's,
/// (a hock's,) the ankle's, each from the bone before. The root and the
/// bones.
fn one_leg_rig(
    app: &mut App,
    offsets: &[Vec3],
    leg: bevy_ik_rig::foot_planting::FootPlantingLeg,
    rig: bevy_ik_rig::foot_planting::FootPlanting,
) -> (Entity, Vec<Entity>) {
    use bevy_ik_rig::foot_planting::{BoneRef, FootPlanting, FootPlantingLeg};
    let world = app.world_mut();
    let root = world.spawn(Transform::default()).id();
    let bones = spawn_bones(world, Some(root), offsets);
    let bone = |index: usize| BoneRef::Entity(bones[index]);
    let last = bones.len() - 1;
    world.entity_mut(root).insert(FootPlanting {
        pelvis: bone(0),
        legs: vec![FootPlantingLeg {
            hip: bone(1),
            knee: bone(2),
            hock: (last == 4).then(|| bone(3)),
            ankle: bone(last),
            ..leg
        }],
        ..rig
    });
    (root, bones)
}

/// A leg of three segments whose ankle is a leaf finds its foot control
/// within 5 % of the leg's length as the leg runs, through its hock (here
/// 4.7 cm off, the leg 0.956 long). (Before, the length was taken across
/// the hock, 0.925: the control 4.7 cm off was not found.)
#[test]
fn a_leg_of_three_segments_finds_its_foot_control_within_its_whole_length() {
    use bevy_ik_rig::foot_planting::{FootControl, FootLocking, FootPlanting, FootPlantingLeg};
    let mut app = app_on_a_step(0.0);
    let (root, _) = one_leg_rig(
        &mut app,
        &[
            Vec3::new(0.0, 0.9, 0.0),
            Vec3::new(0.1, 0.0, 0.0),
            Vec3::new(0.0, -0.3, 0.1),
            Vec3::new(0.0, -0.3, -0.15),
            Vec3::new(0.0, -0.3, 0.05),
        ],
        FootPlantingLeg {
            foot_control: FootControl::Auto,
            ..default()
        },
        FootPlanting {
            foot_height: 0.0,
            locking: FootLocking::off(0.96),
            ..FootPlanting::scaled(0.96)
        },
    );
    // The ankle is at (0.1, 0, 0); the control 4.7 cm above it.
    let control = app
        .world_mut()
        .spawn((Transform::from_xyz(0.1, 0.047, 0.0), ChildOf(root)))
        .id();
    for _ in 0..3 {
        app.update();
    }
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.foot_controls().collect::<Vec<_>>(), [control]);
}

/// A rig whose foot controls were found, then given a bone it cannot find:
/// it lists no foot control (nor bones) while it is refused. (Before, its
/// `foot_controls()` still listed the old ones, `bones()` empty.)
#[test]
fn a_rig_refused_after_a_rename_lists_no_old_foot_controls() {
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl, FootPlanting};
    let _serial = common::warnings::capture_warnings();
    let mut app = app_on_a_step(0.06);
    let (root, _, feet, _) = rig_with_foot_controls(&mut app, |_| FootControl::Auto);
    for _ in 0..3 {
        app.update();
    }
    let state = |app: &App| app.world().get::<FootPlantingState>(root).unwrap().clone();
    assert_eq!(state(&app).foot_controls().collect::<Vec<_>>(), feet);
    app.world_mut().get_mut::<FootPlanting>(root).unwrap().legs[1].ankle =
        BoneRef::Name("no such bone".into());
    for _ in 0..3 {
        app.update();
    }
    let refused = state(&app);
    assert!(refused.problem().is_some());
    assert_eq!(refused.foot_controls().count(), 0);
    assert_eq!(refused.bones().count(), 0);
}

/// A foot control under a node scaled to zero (hidden that way) has no
/// place to be carried to: the leg is planted without it, the control
/// left as it is, and the problem names the node. (Before, nothing of the
/// rig was written, and `NonFiniteResult`'s advice named a solver fault.)
#[test]
fn a_foot_control_under_a_zero_scale_leaves_the_leg_planted() {
    use bevy_ik_rig::IkProblem;
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl, FootPlanting};
    let _serial = common::warnings::capture_warnings();
    let mut app = app_on_a_step(0.06);
    let (root, ankles, feet, _) = rig_with_foot_controls(&mut app, |_| FootControl::Off);
    let holder = app
        .world_mut()
        .spawn((Transform::from_scale(Vec3::ZERO), ChildOf(root)))
        .id();
    app.world_mut().entity_mut(feet[0]).insert(ChildOf(holder));
    app.world_mut().get_mut::<FootPlanting>(root).unwrap().legs[0].foot_control =
        FootControl::Bone(BoneRef::Entity(feet[0]));
    let found = *app.world().get::<Transform>(feet[0]).unwrap();
    for _ in 0..20 {
        app.update();
    }
    assert_all_transforms_finite(&mut app);
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(
        state.problem(),
        Some(IkProblem::FollowerScaledToZero(holder))
    );
    // The leg on the step stands on it.
    let ankle = global_translation(&app, ankles[0]);
    assert!((ankle.y - 0.14).abs() < 1e-3, "the ankle at {ankle}");
    assert_eq!(*app.world().get::<Transform>(feet[0]).unwrap(), found);
}

/// A setting made invalid mid-walk is reported, and the legs keep the
/// animated pose; mended, the feet are planted again. The settings are
/// checked when the component changes, so both edits must be seen.
#[test]
fn an_invalid_setting_is_reported_and_mending_it_plants_again() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::{IkProblem, PreIkPose};
    // (It warns: other tests that count warnings must not hear it.)
    let _serial = common::warnings::capture_warnings();
    // On the course's slope, where IK moves the legs.
    let mut walk = walking(course(), true, 3.1, true);
    let root = walk.bones.root;
    let thigh = walk.bones.get(MannequinSpec::leg(true)[0]);
    let problem = |walk: &Walk| {
        let state = walk.app.world().get::<FootPlantingState>(root).unwrap();
        state.problem()
    };
    // The thigh as IK left it, and as the animation had it.
    let thigh_pose = |walk: &Walk| {
        let world = walk.app.world();
        let written = world.get::<Transform>(thigh).unwrap().rotation;
        let animated = world.get::<PreIkPose>(thigh).unwrap().rotation();
        bevy_ik_rig::solvers::rotation_angle_between(written, animated)
    };
    for _ in 0..40 {
        walk.app.update();
    }
    assert_eq!(problem(&walk), None);
    assert!(thigh_pose(&walk) > 1e-4, "IK did not move the thigh");
    let state = walk.app.world().get::<FootPlantingState>(root).unwrap();
    assert!(state.pelvis_offset() < -1e-4, "the pelvis was not lowered");
    let set_smoothing = |walk: &mut Walk, smoothing: f32| {
        let mut rig = walk.app.world_mut().get_mut::<FootPlanting>(root).unwrap();
        rig.smoothing = smoothing;
    };
    let smoothing = walk
        .app
        .world()
        .get::<FootPlanting>(root)
        .unwrap()
        .smoothing;

    set_smoothing(&mut walk, -1.0);
    for _ in 0..3 {
        walk.app.update();
        assert!(
            matches!(problem(&walk), Some(IkProblem::InvalidSetting(what)) if what.contains("smoothing")),
            "{:?}",
            problem(&walk)
        );
        let world = walk.app.world();
        assert_eq!(
            world.get::<Transform>(thigh).unwrap().rotation,
            world.get::<PreIkPose>(thigh).unwrap().rotation(),
            "IK wrote with an invalid setting"
        );
        let state = world.get::<FootPlantingState>(root).unwrap();
        assert!(state.legs().is_empty(), "no leg was planted");
        assert_eq!(state.pelvis_offset(), 0.0, "the pelvis was not moved");
    }
    assert_all_transforms_finite(&mut walk.app);

    set_smoothing(&mut walk, smoothing);
    for _ in 0..10 {
        walk.app.update();
    }
    assert_eq!(problem(&walk), None);
    assert!(thigh_pose(&walk) > 1e-4, "the feet were not planted again");
    let state = walk.app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.legs().len(), 2);
}

/// The standard mannequin walking on flat ground at `height`, its feet
/// planted (`MannequinSpec::foot_planting` on its root).
fn planted_walker(height: f32) -> (App, MannequinBones) {
    let spec = MannequinSpec::standard();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(height));
    });
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(spec.foot_planting());
    (app, mannequin)
}

/// A walk on ground 10 cm below the animation's at half weight: the whole
/// character, ankles and pelvis, half of the way down (5 cm), the legs in
/// their animated shape, as at full weight they are all the way down.
/// Before, the legs were solved from the half-lowered pelvis to the full
/// targets and then blended by the weight again: the ankles went 3/4 of
/// the way (7.5 cm), the knees opening.
#[test]
fn half_weight_lowers_the_feet_half_way() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    let walkers = [0.0, 0.5].map(|weight| {
        let (mut app, mannequin) = planted_walker(-0.1);
        app.world_mut()
            .get_mut::<FootPlanting>(mannequin.root)
            .unwrap()
            .weight = weight;
        (app, mannequin)
    });
    let [(mut animated, animated_bones), (mut half, half_bones)] = walkers;
    let mut worst = 0.0f32;
    for frame in 0..120 {
        animated.update();
        half.update();
        if frame < 60 {
            // (The ground's smoothing settles first.)
            continue;
        }
        for bone in [Bone::FootL, Bone::FootR, Bone::Hips] {
            let drop = global_translation(&half, half_bones.get(bone))
                - global_translation(&animated, animated_bones.get(bone));
            worst = worst.max(drop.distance(Vec3::NEG_Y * 0.05));
        }
    }
    println!("half weight, 10 cm lower ground: worst {worst:.4} m from half way down");
    assert!(worst < 3e-3, "{worst}");
}

/// A leg whose thigh has no length (its knee on its hip: a twist bone
/// named for the knee) says so, as a chain does (before, the solve's
/// flag was dropped: the leg was left unsolved, the pelvis still lowered
/// for it, and the rig said no problem).
#[test]
fn a_leg_with_a_bone_of_no_length_says_so() {
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let knee = mannequin.get(Bone::LowerLegL);
    app.world_mut()
        .get_mut::<Transform>(knee)
        .unwrap()
        .translation = Vec3::ZERO;
    let warnings = run("a thigh of no length", &mut app, 3);
    let state = next_rig_frame(&mut app, mannequin.root);
    assert_eq!(
        state.problem(),
        Some(IkProblem::ZeroLengthBone),
        "{warnings:?}"
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// The problems triggered on `rig` from now on, as an observer sees them.
fn problems_on(
    app: &mut App,
    rig: Entity,
) -> std::sync::Arc<std::sync::Mutex<Vec<Option<bevy_ik_rig::IkProblem>>>> {
    use bevy_ik_rig::prelude::IkProblemChanged;
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = seen.clone();
    app.add_observer(move |changed: On<IkProblemChanged>| {
        if changed.event().entity == rig {
            sink.lock().unwrap().push(changed.event().problem.clone());
        }
    });
    seen
}

/// A `TwoBoneIk` on a planted foot (a kick) moves the ankle after foot
/// planting put it: the rig said no problem and the leg's error 1.5e-8
/// with the ankle 0.41 m from its target. Now the leg's error is where the
/// ankle is, the rig names the chain (one warning), and without the chain
/// the rig is back to no problem; the other leg is not blamed.
#[test]
fn a_chain_on_a_planted_foot_is_reported_on_the_rig() {
    use bevy_ik_rig::prelude::{IkProblem, IkTarget, TwoBoneIk};
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.0);
    let foot = mannequin.get(Bone::FootL);
    let root = mannequin.root;
    let seen = problems_on(&mut app, root);
    let rig_state = |app: &App| app.world().get::<FootPlantingState>(root).unwrap().clone();
    let warnings = run("walking, planted", &mut app, 5);
    let state = rig_state(&app);
    assert_eq!(state.problem(), None);
    assert!(warnings.is_empty(), "{warnings:?}");
    // The kick comes later, onto a rig already planting.
    app.world_mut().entity_mut(foot).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.1, 0.4, 0.4)),
        ..default()
    });
    let warnings = run("a kick on the left foot", &mut app, 10);
    let state = rig_state(&app);
    assert_eq!(
        state.problem(),
        Some(IkProblem::LegMovedByChain {
            leg: 0,
            chain: foot
        })
    );
    let left = state.legs()[0];
    let ankle = global_translation(&app, foot);
    let off = ankle.distance(left.ankle_target);
    assert!(off > 0.1, "{off}");
    assert!(
        (left.error - off).abs() < 1e-5,
        "{} against {off}",
        left.error
    );
    let right = state.legs()[1];
    let right_off =
        global_translation(&app, mannequin.get(Bone::FootR)).distance(right.ankle_target);
    assert!(
        right.error < 1e-4 && right_off < 1e-4,
        "{} {right_off}",
        right.error
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("leg 0"), "{}", warnings[0]);

    app.world_mut().entity_mut(foot).remove::<TwoBoneIk>();
    let warnings = run("no kick", &mut app, 3);
    let state = rig_state(&app);
    assert_eq!(state.problem(), None);
    assert_eq!(
        *seen.lock().unwrap(),
        vec![
            Some(IkProblem::LegMovedByChain {
                leg: 0,
                chain: foot
            }),
            None
        ],
        "one event as the kick starts, one as it ends"
    );
    assert!(state.legs()[0].error < 1e-4, "{}", state.legs()[0].error);
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// As above, the rig then finding its bones again (its knee's
/// `Transform` gone for a frame, so the rig stopped and let go of them):
/// the kick is reported again once the rig plants again. Before, the legs
/// other chains move were looked for on the frame the rig held no bones,
/// and not again when it found them: the leg's error said 0 with the
/// ankle 0.4 m from its target, and no problem.
#[test]
fn a_chain_on_a_planted_foot_is_reported_after_the_rig_finds_its_bones_again() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::prelude::{IkProblem, IkTarget, TwoBoneIk};
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.0);
    let foot = mannequin.get(Bone::FootL);
    let knee = mannequin.get(Bone::LowerLegL);
    let root = mannequin.root;
    let rig_state = |app: &App| app.world().get::<FootPlantingState>(root).unwrap().clone();
    app.world_mut().entity_mut(foot).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.1, 0.4, 0.4)),
        ..default()
    });
    run("a kick on the left foot", &mut app, 10);
    let kicked = Some(IkProblem::LegMovedByChain {
        leg: 0,
        chain: foot,
    });
    assert_eq!(rig_state(&app).problem(), kicked);

    let transform = *app.world().get::<Transform>(knee).unwrap();
    app.world_mut().entity_mut(knee).remove::<Transform>();
    app.world_mut()
        .get_mut::<FootPlanting>(root)
        .unwrap()
        .set_changed();
    run("the knee without a Transform", &mut app, 1);
    assert_ne!(rig_state(&app).problem(), kicked);
    app.world_mut().entity_mut(knee).insert(transform);
    run("the knee back", &mut app, 5);
    let state = rig_state(&app);
    let left = state.legs()[0];
    let off = global_translation(&app, foot).distance(left.ankle_target);
    assert!(off > 0.1, "{off}");
    assert!(
        (left.error - off).abs() < 1e-5,
        "{} against {off}",
        left.error
    );
    assert_eq!(state.problem(), kicked);
}

#[test]
fn two_rigs_on_one_pair_of_legs_are_reported() {
    use bevy_ik_rig::foot_planting::{BoneRef, FootPlanting};
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let spec = MannequinSpec::standard();
    let root = mannequin.root;
    // A second rig on the hips naming the same bones, its soles 10 cm
    // higher: it plants the same ankles elsewhere.
    let hips = mannequin.get(Bone::Hips);
    let mut second = spec.foot_planting();
    second.pelvis = BoneRef::Entity(hips);
    for (leg, left) in second.legs.iter_mut().zip([true, false]) {
        let [hip, knee, ankle, _] = MannequinSpec::leg(left);
        leg.hip = BoneRef::Entity(mannequin.get(hip));
        leg.knee = BoneRef::Entity(mannequin.get(knee));
        leg.ankle = BoneRef::Entity(mannequin.get(ankle));
    }
    second.foot_height += 0.1;
    app.world_mut().entity_mut(hips).insert(second);
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    // Each leg's reported error against its propagated ankle.
    let reports = |app: &App, rig: Entity| {
        let state = app.world().get::<FootPlantingState>(rig).unwrap().clone();
        let legs = state.legs().iter().zip(feet).map(|(leg, foot)| {
            let off = global_translation(app, foot).distance(leg.ankle_target);
            assert!(
                (leg.error - off).abs() < 1e-5,
                "{} against {off}",
                leg.error
            );
            off
        });
        (state.problem(), legs.collect::<Vec<_>>())
    };
    let warnings = run("two rigs", &mut app, 10);
    // The hips' rig is written last: its feet are where it planted them,
    // the root's are not, and the root's rig says which rig moved them.
    let (problem, offs) = reports(&app, root);
    assert_eq!(
        problem,
        Some(IkProblem::LegMovedByRig { leg: 0, rig: hips })
    );
    assert!(offs.iter().all(|&off| off > 0.01), "{offs:?}");
    let (problem, offs) = reports(&app, hips);
    assert_eq!(problem, None);
    assert!(offs.iter().all(|&off| off < 1e-4), "{offs:?}");
    // One warning from the root's rig; one from the hips' too where the
    // rigs were written the other way round on the first frame (rigs are
    // written in query order, which the bones' new records may change).
    assert!((1..=2).contains(&warnings.len()), "{warnings:?}");
    for warning in &warnings {
        assert!(
            warning.contains("FootPlanting on") && warning.contains("leg 0"),
            "{warning}"
        );
    }

    app.world_mut().entity_mut(hips).remove::<FootPlanting>();
    let warnings = run("one rig", &mut app, 3);
    let (problem, offs) = reports(&app, root);
    assert_eq!(problem, None);
    assert!(offs.iter().all(|&off| off < 1e-4), "{offs:?}");
    assert!(warnings.is_empty(), "{warnings:?}");
}

#[test]
fn a_joint_limit_on_a_planted_knee_says_it_is_ignored() {
    use bevy_ik_rig::prelude::{IkJointLimit, IkProblem};
    use bevy_ik_rig::solvers::JointLimit;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let root = mannequin.root;
    let seen = problems_on(&mut app, root);
    let knee = mannequin.get(Bone::LowerLegR);
    let limit = IkJointLimit::new(JointLimit::hinge(Vec3::X, 0.0, 0.01));
    app.world_mut().entity_mut(knee).insert(limit);
    let warnings = run("a limit on the right knee", &mut app, 10);
    let state = app.world().get::<FootPlantingState>(root).unwrap().clone();
    assert_eq!(state.problem(), Some(IkProblem::JointLimitIgnored(knee)));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("FootPlanting on") && warnings[0].contains("IkJointLimit"),
        "{}",
        warnings[0]
    );
    // Planted as usual.
    for (leg, foot) in state.legs().iter().zip([Bone::FootL, Bone::FootR]) {
        let off = global_translation(&app, mannequin.get(foot)).distance(leg.ankle_target);
        assert!(off < 1e-4 && leg.error < 1e-4, "{off} {}", leg.error);
    }

    app.world_mut().entity_mut(knee).remove::<IkJointLimit>();
    let warnings = run("no limit", &mut app, 3);
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(state.problem(), None);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(
        *seen.lock().unwrap(),
        vec![Some(IkProblem::JointLimitIgnored(knee)), None],
        "one event as it appears, one as it goes"
    );
}

/// A rig turned off reports no leg (before, its legs kept saying where
/// they were last planted, ankle targets and errors of a pose no longer
/// written), and reports them again once it is on.
#[test]
fn a_rig_turned_off_reports_no_leg() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    let (mut app, mannequin) = planted_walker(0.05);
    let spec = MannequinSpec::standard();
    let root = mannequin.root;
    let legs = |app: &App| {
        app.world()
            .get::<FootPlantingState>(root)
            .unwrap()
            .legs()
            .len()
    };
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(legs(&app), 2);
    for off in [
        |rig: &mut FootPlanting| rig.enabled = false,
        |rig: &mut FootPlanting| rig.weight = 0.0,
    ] {
        off(&mut app.world_mut().get_mut::<FootPlanting>(root).unwrap());
        app.update();
        assert_eq!(legs(&app), 0);
        *app.world_mut().get_mut::<FootPlanting>(root).unwrap() = spec.foot_planting();
        app.update();
        assert_eq!(legs(&app), 2);
    }
}

/// A rig with no legs named (`FootPlanting::scaled` names none) says so,
/// rather than planting nothing in silence.
#[test]
fn a_rig_without_legs_says_so() {
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let spec = MannequinSpec::standard();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(0.05));
    });
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    let rig = bevy_ik_rig::foot_planting::FootPlanting::scaled(spec.leg_length());
    assert!(rig.legs.is_empty());
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let warnings = run("no legs", &mut app, 3);
    let state = app
        .world()
        .get::<FootPlantingState>(mannequin.root)
        .unwrap();
    assert!(
        matches!(state.problem(), Some(IkProblem::InvalidSetting(what)) if what.contains("`legs` is empty")),
        "{:?}",
        state.problem()
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

#[test]
fn foot_planting_without_ik_plugin_says_so_at_start_up() {
    use common::warnings::{capture_warnings, take_warnings};
    let _serial = capture_warnings();
    let started = |ik_plugin: Option<bool>| {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, TransformPlugin, AssetPlugin::default()));
        if ik_plugin == Some(true) {
            app.add_plugins(bevy_ik_rig::IkPlugin);
        }
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
        if ik_plugin == Some(false) {
            app.add_plugins(bevy_ik_rig::IkPlugin);
        }
        app.insert_resource(HeightField::flat(0.0));
        app.finish();
        app.cleanup();
        app.update();
        take_warnings()
            .into_iter()
            .filter(|w| w.contains("bevy_ik_rig"))
            .collect::<Vec<_>>()
    };
    let warnings = started(None);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("without IkPlugin") && warnings[0].contains("Add IkPlugin"),
        "{}",
        warnings[0]
    );
    // IkPlugin before or after: no warning.
    for before in [true, false] {
        let warnings = started(Some(before));
        assert!(warnings.is_empty(), "IkPlugin first {before}: {warnings:?}");
    }
}

/// A foot control named by a name no bone has is reported, frame after
/// frame, and planting starts once the name is mended (before, the first
/// frame said `BoneNotFound` and the second indexed a leg's foot that was
/// never found: a panic).
#[test]
fn a_foot_control_named_wrong_is_reported_until_mended() {
    use bevy_ik_rig::foot_planting::{BoneRef, FootControl, FootPlanting};
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let name = |name: &str| FootControl::Bone(BoneRef::Name(name.into()));
    let mut rig = app
        .world()
        .get::<FootPlanting>(mannequin.root)
        .unwrap()
        .clone();
    rig.legs[1].foot_control = name("NoSuchBone");
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(rig.clone());
    let warnings = run("misnamed foot control", &mut app, 4);
    let state = next_rig_frame(&mut app, mannequin.root);
    assert!(
        matches!(state.problem(), Some(IkProblem::BoneNotFound { ref name, .. }) if name == "NoSuchBone"),
        "{:?}",
        state.problem()
    );
    assert!(state.legs().is_empty(), "{:?}", state.legs());
    assert_eq!(warnings.len(), 1, "{warnings:?}");

    rig.legs[1].foot_control = FootControl::Off;
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    run("mended", &mut app, 2);
    let state = next_rig_frame(&mut app, mannequin.root);
    assert_eq!(state.problem(), None);
    assert_eq!(state.legs().len(), 2);
    assert!(
        state.legs().iter().all(|leg| leg.error < 1e-4),
        "{:?}",
        state.legs()
    );
}

/// A ground that reports a back face's normal (pointing down) plants the
/// feet as the same ground facing up does (before, the sole tilted by the
/// whole `max_foot_tilt` about the world's X axis and the ankle moved 4.6
/// cm, with an error of about 0 and no problem).
#[test]
fn a_back_face_normal_counts_as_facing_up() {
    let slope = || HeightField::new(|p| 0.05 + 0.2 * p.x);
    let poses: Vec<_> = [false, true]
        .map(|back_face| {
            let mut walk = if back_face {
                walking_on::<BackFaceGround>(slope(), true, 0.0, false)
            } else {
                walking(slope(), true, 0.0, false)
            };
            for _ in 0..20 {
                walk.app.update();
            }
            let state = walk
                .app
                .world()
                .get::<FootPlantingState>(walk.bones.root)
                .unwrap()
                .clone();
            (walk.local_pose(), state)
        })
        .into();
    let (facing_up, back_face) = (&poses[0], &poses[1]);
    for (up, back) in facing_up.1.legs().iter().zip(back_face.1.legs()) {
        assert!(up.sole_normal.y > 0.9, "{:?}", up.sole_normal);
        assert!(
            back.sole_normal.distance(up.sole_normal) < 1e-6,
            "{:?} against {:?}",
            back.sole_normal,
            up.sole_normal
        );
        assert!(back.ankle_target.distance(up.ankle_target) < 1e-6);
    }
    assert_eq!(facing_up.0, back_face.0);
}

/// A chain whose `follower` is a planted foot (the foot carried along
/// with another chain's end) moves the ankle after foot planting put it:
/// the rig names the chain and the leg's error is where the ankle is
/// (before, a follower's writes were not counted as the chain's, and the
/// leg said it was planted).
#[test]
fn a_chain_carrying_a_planted_foot_as_its_follower_is_reported_on_the_rig() {
    use bevy_ik_rig::prelude::{IkProblem, IkTarget, TwoBoneIk};
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.0);
    let foot = mannequin.get(Bone::FootL);
    let root = mannequin.root;
    let arm = spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 0.4, 0.02),
            Vec3::new(0.0, 0.35, -0.02),
        ],
    );
    app.world_mut().entity_mut(arm[2]).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(1.3, 0.4, 0.3)),
        follower: Some(foot),
        ..default()
    });
    let warnings = run("a foot carried by an arm", &mut app, 10);
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    assert_eq!(
        state.problem(),
        Some(IkProblem::LegMovedByChain {
            leg: 0,
            chain: arm[2]
        })
    );
    let left = state.legs()[0];
    let off = global_translation(&app, foot).distance(left.ankle_target);
    assert!(off > 0.05, "{off}");
    assert!(
        (left.error - off).abs() < 1e-5,
        "{} against {off}",
        left.error
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// `PlantHumanoidFeet` on a root that has another child before its
/// character arrives (a nameplate, a collider) warns once and waits: when
/// the character is put under the root, its rig is set up (before, the
/// first child made it measure, fail and take itself off for good).
#[test]
fn plant_humanoid_feet_waits_for_a_character_that_arrives_late() {
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    set_up_waits_for_a_character_that_arrives_late(PlantHumanoidFeet::default());
}

/// [`PlantFeetByAnkles`](bevy_ik_rig::set_up::PlantFeetByAnkles) waits for
/// its bones the same way (the humanoid test's story, named by ankles).
#[test]
fn plant_feet_by_ankles_waits_for_a_character_that_arrives_late() {
    use bevy_ik_rig::set_up::PlantFeetByAnkles;
    set_up_waits_for_a_character_that_arrives_late(PlantFeetByAnkles::new(
        "hips",
        ["foot.L", "foot.R"],
    ));
}

/// A `PlantFeetByAnkles` naming a bone that is not there (`foot.l` for
/// `foot.L`) is warned about and waits; mended on the component, it sets
/// up the rig the next frame. Before, it was tried again only when the
/// hierarchy changed, so the mended request waited for good.
#[test]
fn a_set_up_mended_on_its_component_is_measured_again() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::set_up::PlantFeetByAnkles;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let spec = MannequinSpec::standard();
    let root = walking_mannequin(&mut app, &spec, Vec3::ZERO).root;
    app.world_mut()
        .entity_mut(root)
        .insert(PlantFeetByAnkles::new("hips", ["foot.l", "foot.R"]));
    let warnings = run("a misspelt ankle", &mut app, 3);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(app.world().get::<FootPlanting>(root).is_none());
    app.world_mut()
        .get_mut::<PlantFeetByAnkles>(root)
        .unwrap()
        .ankles[0] = "foot.L".into();
    let warnings = run("the ankle mended", &mut app, 2);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(
        app.world()
            .get::<FootPlanting>(root)
            .expect("a rig")
            .legs
            .len(),
        2
    );
    assert!(app.world().get::<PlantFeetByAnkles>(root).is_none());
}

/// A headless app planting feet on flat ground at height 0.
fn planting_on_flat_ground() -> App {
    headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::flat(0.0));
    })
}

/// Inserts `set_up` on a root with only a nameplate under it (warned once,
/// kept, waiting), then puts a walking mannequin under the root: the rig
/// is set up, with no warning, and `set_up` removes itself.
fn set_up_waits_for_a_character_that_arrives_late<C: Component>(set_up: C) {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let root = app.world_mut().spawn(Transform::default()).id();
    app.world_mut()
        .spawn((Name::new("Nameplate"), Transform::default(), ChildOf(root)));
    app.world_mut().entity_mut(root).insert(set_up);
    let warnings = run("a nameplate only", &mut app, 3);
    assert!(app.world().get::<FootPlanting>(root).is_none());
    assert!(app.world().get::<C>(root).is_some());
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("measured again"), "{}", warnings[0]);

    let spec = MannequinSpec::standard();
    let character = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(character.root)
        .insert(ChildOf(root));
    let warnings = run("the character under the root", &mut app, 3);
    assert!(warnings.is_empty(), "{warnings:?}");
    let rig = app.world().get::<FootPlanting>(root).expect("a rig");
    assert_eq!(rig.legs.len(), 2);
    assert!(app.world().get::<C>(root).is_none());
}

/// The planted walker's rig with locking on and `edit` made to it: an
/// invalid setting naming `what`, warned once.
fn assert_refused(edit: impl FnOnce(&mut bevy_ik_rig::foot_planting::FootPlanting), what: &str) {
    use bevy_ik_rig::foot_planting::{FootLocking, FootPlanting};
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let spec = MannequinSpec::standard();
    let mut rig = app
        .world()
        .get::<FootPlanting>(mannequin.root)
        .unwrap()
        .clone();
    rig.locking = FootLocking::on(spec.leg_length());
    edit(&mut rig);
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let warnings = run(what, &mut app, 3);
    let state = next_rig_frame(&mut app, mannequin.root);
    assert!(
        matches!(state.problem(), Some(IkProblem::InvalidSetting(said)) if said.contains(what)),
        "{:?}",
        state.problem()
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// `raise_pelvis` on ground 6.8 cm up that slopes 20 degrees, a straight
/// leg leaning forward downhill: the pelvis rises only as far as the leg
/// still reaches. (Before, it rose the ground's whole 6.8 cm: the sole's
/// standoff along the slope's normal put the target 1.6 cm beyond the
/// raised leg's reach, `error` 0.016.)
#[test]
fn a_raised_pelvis_rises_no_farther_than_its_legs_reach() {
    use bevy_ik_rig::foot_planting::{FootLocking, FootPlanting};
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::new(|p: Vec2| {
                0.2 - 20f32.to_radians().tan() * p.y
            }));
    });
    let lean = Vec3::new(0.0, -25f32.to_radians().cos(), 25f32.to_radians().sin());
    let (root, _) = one_leg_rig(
        &mut app,
        &[
            Vec3::new(0.0, 0.8594, 0.0),
            Vec3::new(0.1, 0.0, 0.0),
            lean * 0.44,
            lean * 0.42,
        ],
        default(),
        FootPlanting {
            foot_height: 0.08,
            raise_pelvis: true,
            locking: FootLocking::off(0.86),
            ..FootPlanting::scaled(0.86)
        },
    );
    for _ in 0..30 {
        next_rig_frame(&mut app, root);
    }
    let state = app.world().get::<FootPlantingState>(root).unwrap();
    let leg = &state.legs()[0];
    println!(
        "raised on a slope: pelvis {:.4}, the leg {:.5} from its target",
        state.pelvis_offset(),
        leg.error
    );
    assert!(leg.error < 1e-3, "{leg:?}");
    assert!(state.pelvis_offset() < 0.06, "{}", state.pelvis_offset());
}

/// A straight leg of three segments (hip, knee, hock, ankle) whose knee
/// is turned 2e-4 rad backward (a rest pose's rounding) bends its knee
/// forward, as the straight one and the one turned 2e-4 rad forward do.
/// (Before, the solve kept the noise's bend, folded backward: the knee
/// 0.2 m behind the hip-ankle line, no problem.)
#[test]
fn a_straight_leg_of_three_segments_bends_forward_whatever_its_rounding() {
    use bevy_ik_rig::foot_planting::{FootLocking, FootPlanting};
    for turn in [-2e-4f32, 0.0, 2e-4] {
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::flat(0.1));
        });
        let (root, bones) = one_leg_rig(
            &mut app,
            &[
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.1, 0.0, 0.0),
                Vec3::new(0.0, -0.4, 0.0),
                Vec3::new(0.0, -0.3, 0.0),
                Vec3::new(0.0, -0.2, 0.0),
            ],
            default(),
            FootPlanting {
                foot_height: 0.1,
                locking: FootLocking::off(0.9),
                ..FootPlanting::scaled(0.9)
            },
        );
        let knee = bones[2];
        app.world_mut().get_mut::<Transform>(knee).unwrap().rotation = Quat::from_rotation_x(turn);
        for _ in 0..30 {
            next_rig_frame(&mut app, root);
        }
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        assert!(
            state.legs()[0].error < 1e-3,
            "turn {turn}: {:?}",
            state.legs()[0]
        );
        let knee_at = global_translation(&app, knee);
        assert!(knee_at.z > 0.05, "turn {turn}: the knee at {knee_at}");
    }
}

/// A rig mended while its root is disabled (Bevy's `Disabled`: left out
/// of every query): taken when it is enabled again. (Before, the change
/// went unseen, the rig kept saying `InvalidSetting` and planted nothing.)
#[test]
fn a_rig_mended_while_disabled_plants_when_enabled() {
    use bevy::ecs::entity_disabling::Disabled;
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::prelude::IkProblem;
    let _serial = common::warnings::capture_warnings();
    let (mut app, mannequin) = planted_walker(0.05);
    let root = mannequin.root;
    app.world_mut()
        .get_mut::<FootPlanting>(root)
        .unwrap()
        .smoothing = f32::NAN;
    common::warnings::run("a NaN smoothing", &mut app, 3);
    let problem = |app: &App| {
        app.world()
            .get::<FootPlantingState>(root)
            .unwrap()
            .problem()
    };
    assert!(matches!(problem(&app), Some(IkProblem::InvalidSetting(_))));
    app.world_mut().entity_mut(root).insert(Disabled);
    common::warnings::run("disabled", &mut app, 1);
    app.world_mut()
        .get_mut::<FootPlanting>(root)
        .unwrap()
        .smoothing = 14.0;
    common::warnings::run("mended", &mut app, 1);
    app.world_mut().entity_mut(root).remove::<Disabled>();
    common::warnings::run("enabled", &mut app, 5);
    assert_eq!(problem(&app), None);
    let legs = app
        .world()
        .get::<FootPlantingState>(root)
        .unwrap()
        .legs()
        .to_vec();
    assert!(legs.iter().any(|leg| leg.offset > 0.04), "{legs:?}");
}

/// A `max_foot_tilt` that is not an angle in radians (in degrees, 35;
/// negative; NaN) is an invalid setting. (Before, 35 limited nothing and
/// -0.1 tilted no sole, without a word.)
#[test]
fn a_foot_tilt_not_in_radians_is_invalid() {
    assert_refused(|rig| rig.max_foot_tilt = 35.0, "`max_foot_tilt`");
    assert_refused(|rig| rig.max_foot_tilt = -0.1, "`max_foot_tilt`");
    assert_refused(|rig| rig.max_foot_tilt = f32::NAN, "`max_foot_tilt`");
}

/// An `up` or a `forward` so long that its squared length overflows is an
/// invalid setting (before, accepted: normalised to zero, the feet kept
/// their animated height over a step with `problem()` None).
#[test]
fn an_up_or_forward_too_long_to_normalise_is_invalid() {
    assert_refused(|rig| rig.up = Vec3::Y * 1e20, "`up`");
    assert_refused(|rig| rig.forward = Vec3::Z * 1e20, "`forward`");
}

/// A `forward` along `up` is an invalid setting (before, accepted: a
/// straight leg stepping up bent its knee sideways, and held feet kept no
/// yaw, with no problem). `forward` is in the root's frame, `up` in the
/// world's: under a root turned a quarter turn about X, a forward of +Y
/// is across up (not refused), and one of +Z along it (refused).
#[test]
fn a_forward_along_up_is_invalid() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::prelude::IkProblem;
    assert_refused(|rig| rig.forward = rig.up * 2.0, "along `up`");
    assert_refused(|rig| rig.forward = -rig.up, "along `up`");
    let _serial = common::warnings::capture_warnings();
    for (forward, refused) in [(Vec3::Y, false), (Vec3::Z, true)] {
        let (mut app, mannequin) = planted_walker(0.05);
        let turned = Quat::from_rotation_x(core::f32::consts::FRAC_PI_2);
        app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap()
            .rotation = turned;
        app.world_mut()
            .get_mut::<FootPlanting>(mannequin.root)
            .unwrap()
            .forward = forward;
        let state = next_rig_frame(&mut app, mannequin.root);
        let said = matches!(
            state.problem(),
            Some(IkProblem::InvalidSetting(said)) if said.contains("along `up`")
        );
        assert_eq!(said, refused, "forward {forward}: {:?}", state.problem());
    }
}

/// Foot locking that would hold no foot (a `lock_stance` above 1, which
/// no stance reaches) is an invalid setting, warned once (before, the
/// feet slid as without locking, every leg's lock `Free`, with no
/// problem).
#[test]
fn a_lock_stance_no_foot_reaches_is_invalid() {
    assert_refused(|rig| rig.locking.lock_stance = 1.5, "lock_stance");
}

/// A `lock_stance` of 0 (every foot held, swinging ones too, and never
/// let go by its stance) is an invalid setting (before, accepted: feet
/// held in the air).
#[test]
fn a_lock_stance_of_zero_is_invalid() {
    assert_refused(
        |rig| {
            rig.locking.lock_stance = 0.0;
            rig.locking.release_stance = 0.0;
        },
        "lock_stance` is 0",
    );
}

/// A `release_stance` of 0 (no stance is below it: a lifted foot stays
/// held in the air until it slides or stretches away, then snaps) is an
/// invalid setting (before, accepted, the lock reported `Held`).
#[test]
fn a_release_stance_of_zero_is_invalid() {
    assert_refused(
        |rig| rig.locking.release_stance = 0.0,
        "release_stance` is 0",
    );
}

/// A `release_radius` of 0 (a held foot let go by any slide, rounding
/// too: held one frame, released the next, over and over) is an invalid
/// setting (before, accepted).
#[test]
fn a_release_radius_of_zero_is_invalid() {
    assert_refused(
        |rig| rig.locking.release_radius = 0.0,
        "release_radius` is 0",
    );
}

/// Two legs that name the same bones (a leg copied and not renamed) are
/// an invalid setting (before, the second leg's turns overwrote the
/// first's, whose error still said it was planted).
#[test]
fn legs_sharing_a_bone_are_invalid() {
    assert_refused(|rig| rig.legs[1] = rig.legs[0].clone(), "share a bone");
}

/// A `max_stretch` above 1 (a held foot kept after the leg can no longer
/// reach it) is an invalid setting (before, accepted).
#[test]
fn a_max_stretch_past_the_leg_is_invalid() {
    assert_refused(|rig| rig.locking.max_stretch = 1.5, "max_stretch");
}

/// A `teleport_distance` of 0 (every move a teleport: nothing smoothed,
/// no foot held) is an invalid setting (before, accepted: the feet slid
/// with no problem reported).
#[test]
fn a_teleport_distance_of_zero_is_invalid() {
    assert_refused(|rig| rig.teleport_distance = 0.0, "teleport_distance` is 0");
}

/// The frame foot locking is turned off, each leg's ray goes down under
/// its animated foot, where the foot now goes, not under the spot a held
/// foot was held at (before, that frame's ground came from the old held
/// spot: on uneven ground, a height from the wrong place).
#[test]
fn turning_locking_off_casts_under_the_animated_feet() {
    use bevy_ik_rig::foot_planting::{FootLocking, FootPlanting, LockState};
    let Walk {
        mut app,
        spec,
        bones,
    } = walking(HeightField::flat(0.0), true, 0.0, true);
    let root = bones.root;
    let mut rig = app.world().get::<FootPlanting>(root).unwrap().clone();
    rig.locking = FootLocking::on(spec.leg_length());
    app.world_mut().entity_mut(root).insert(rig);
    // Until a held foot is a millimetre from its animated place (a ray
    // goes down within a few hundredths of a millimetre of its foot).
    let across = |v: Vec3| Vec2::new(v.x, v.z);
    let mut held_off = 0.0f32;
    for _ in 0..240 {
        let state = next_rig_frame(&mut app, root);
        held_off = state
            .legs()
            .iter()
            .filter(|leg| leg.lock == LockState::Held)
            .filter_map(|leg| Some(across(leg.hit?.point).distance(across(leg.animated_ankle))))
            .fold(0.0, f32::max);
        if held_off > 1e-3 {
            break;
        }
    }
    assert!(
        held_off > 1e-3,
        "a held foot is off its animation: {held_off}"
    );
    app.world_mut()
        .get_mut::<FootPlanting>(root)
        .unwrap()
        .locking
        .enabled = false;
    let state = next_rig_frame(&mut app, root);
    for (index, leg) in state.legs().iter().enumerate() {
        let hit = leg.hit.expect("flat ground under every foot");
        let off = across(hit.point).distance(across(leg.animated_ankle));
        assert!(
            off < 1e-4,
            "leg {index}: the ray went down {off} from the foot"
        );
    }
}

/// A character cloned with its bones (Bevy's entity cloner, linked
/// cloning) plants its own feet: its rig finds its own bones (before, the
/// clone's state was copied with the original's bones in it, so the clone
/// planted the original's legs over the original's own rig and left its
/// own feet unplanted).
#[test]
fn a_cloned_character_plants_its_own_feet() {
    use bevy_ik_rig::prelude::IkProblem;
    let (mut app, mannequin) = planted_walker(0.05);
    for _ in 0..5 {
        app.update();
    }
    let clone = app
        .world_mut()
        .entity_mut(mannequin.root)
        .clone_and_spawn_with_opt_out(|builder| {
            builder.linked_cloning(true);
        });
    app.world_mut()
        .get_mut::<Transform>(clone)
        .unwrap()
        .translation
        .x = 1.0;
    for _ in 0..5 {
        app.update();
    }
    for root in [mannequin.root, clone] {
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        assert_eq!(state.problem(), None::<IkProblem>, "{root}");
        assert_eq!(state.legs().len(), 2);
        for leg in state.legs() {
            assert!(leg.error < 1e-4, "{root}: {}", leg.error);
            // The clone stands a metre to the side: its targets too.
            let side = app.world().get::<Transform>(root).unwrap().translation.x;
            assert!((leg.ankle_target.x - side).abs() < 0.3, "{root}: {leg:?}");
        }
    }
}

/// A headless app planting on [`MeshGround`](bevy_ik_rig::foot_planting::MeshGround),
/// and a mesh of two triangles over the four `corners` (counter-clockwise
/// seen from above), each with the normal `normal`, added to its assets.
fn mesh_ground_app(corners: [[f32; 3]; 4], normal: Vec3) -> (App, Handle<Mesh>) {
    mesh_ground_app_on::<bevy_ik_rig::foot_planting::MeshGround>(corners, normal)
}

/// [`mesh_ground_app`] with the ground `G` (one that casts with `MeshGround`).
fn mesh_ground_app_on<G: bevy_ik_rig::foot_planting::GroundQuery>(
    corners: [[f32; 3]; 4],
    normal: Vec3,
) -> (App, Handle<Mesh>) {
    use bevy::asset::RenderAssetUsages;
    use bevy::mesh::{Indices, PrimitiveTopology};
    let mut app = headless_app_with(|app| {
        app.add_plugins((bevy::mesh::MeshPlugin, FootPlantingPlugin::<G>::default()));
    });
    let mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, corners.to_vec())
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![normal.to_array(); 4])
    .with_inserted_indices(Indices::U32(vec![0, 2, 1, 0, 3, 2]));
    let handle = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    (app, handle)
}

/// A mesh marked `Ground` under a non-uniform scale: a plane sloping 20
/// degrees in the mesh's own space, its entity scaled `(1, 2, 1)`, slopes
/// atan(2 tan 20 deg) = 36.1 degrees in the world, and that is the normal
/// the ground gives. Bevy's mesh ray cast carries the mesh's normal to the
/// world like a vector, which read 10.3 degrees: soles tilted a quarter of
/// the slope.
#[test]
fn mesh_ground_gives_the_world_normal_under_a_non_uniform_scale() {
    use bevy::camera::primitives::Aabb;
    use bevy_ik_rig::foot_planting::{Ground, GroundQuery, MeshGround};
    let slope = 20f32.to_radians();
    let height = |x: f32| x * slope.tan();
    let corners = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]
        .map(|[x, z]: [f32; 2]| [x, height(x), z]);
    let local_normal = Vec3::new(-slope.sin(), slope.cos(), 0.0);
    let (mut app, handle) = mesh_ground_app(corners, local_normal);
    let ground = app
        .world_mut()
        .spawn((
            Mesh3d(handle),
            Ground,
            Aabb::from_min_max(Vec3::new(-2.0, -1.0, -2.0), Vec3::new(2.0, 1.0, 2.0)),
            Transform::from_scale(Vec3::new(1.0, 2.0, 1.0)),
        ))
        .id();
    app.update();
    app.update();
    let mut grounds: bevy::ecs::system::SystemState<MeshGround> =
        bevy::ecs::system::SystemState::new(app.world_mut());
    let mut mesh_ground = grounds.get_mut(app.world_mut()).unwrap();
    let hit = <MeshGround as GroundQuery>::cast_down(
        &mut mesh_ground,
        Vec3::new(0.5, 5.0, 0.3),
        Vec3::Y,
        10.0,
    )
    .expect("the ray hits the sloping mesh");
    assert_eq!(hit.entity, Some(ground));
    assert!((hit.point.y - 2.0 * height(0.5)).abs() < 1e-4, "{hit:?}");
    let world_slope = (2.0 * slope.tan()).atan();
    let tilt = hit.normal.angle_between(Vec3::Y);
    assert!(
        (tilt - world_slope).abs() < 1e-3,
        "the normal is {} degrees from up, the slope {}",
        tilt.to_degrees(),
        world_slope.to_degrees()
    );
}

/// A mesh marked `Ground` moved this frame (a lift rising 2 m/s, moved
/// before the IK runs) is hit where it is now: the idle mannequin riding
/// it stands on the deck (before, Bevy's mesh ray cast read the mesh's
/// `GlobalTransform`, last frame's until transform propagation, after
/// the IK: the soles sank 3.3 cm into the rising deck, with no problem
/// said).
#[test]
fn mesh_ground_moved_this_frame_is_hit_where_it_is() {
    soles_on_a_rising_mesh::<bevy_ik_rig::foot_planting::MeshGround>();
}

/// A ground of the user's own that casts with `MeshGround` (as the second
/// plugin's warning advises, to answer several grounds from one).
#[derive(SystemParam)]
struct WrappedMeshGround<'w, 's> {
    mesh: bevy_ik_rig::foot_planting::MeshGround<'w, 's>,
}

impl bevy_ik_rig::foot_planting::GroundQuery for WrappedMeshGround<'static, 'static> {
    fn cast_down(
        ground: &mut WrappedMeshGround<'_, '_>,
        origin: Vec3,
        up: Vec3,
        max_distance: f32,
    ) -> Option<bevy_ik_rig::foot_planting::GroundHit> {
        use bevy_ik_rig::foot_planting::{GroundQuery, MeshGround};
        <MeshGround as GroundQuery>::cast_down(&mut ground.mesh, origin, up, max_distance)
    }
}

/// [`mesh_ground_moved_this_frame_is_hit_where_it_is`] through a ground of
/// the user's own. (Before, only `MeshGround` itself had the meshes'
/// `GlobalTransform` brought up to date: 3.3 cm into the deck.)
#[test]
fn a_mesh_ground_wrapped_in_a_ground_of_ones_own_is_hit_where_it_is() {
    soles_on_a_rising_mesh::<WrappedMeshGround>();
}

/// The idle mannequin riding a `Ground` mesh that rises 2 m/s, moved
/// before the IK runs, planted on ground `G`: its stance soles stay on the
/// deck.
fn soles_on_a_rising_mesh<G: bevy_ik_rig::foot_planting::GroundQuery>() {
    use bevy::camera::primitives::Aabb;
    use bevy_ik_rig::foot_planting::Ground;
    let corners = [
        [-3.0, 0.0, -3.0],
        [3.0, 0.0, -3.0],
        [3.0, 0.0, 3.0],
        [-3.0, 0.0, 3.0],
    ];
    let (mut app, handle) = mesh_ground_app_on::<G>(corners, Vec3::Y);
    let deck = app
        .world_mut()
        .spawn((
            Mesh3d(handle),
            Ground,
            Aabb::from_min_max(Vec3::new(-3.0, -0.01, -3.0), Vec3::new(3.0, 0.01, 3.0)),
            Transform::default(),
        ))
        .id();
    let spec = MannequinSpec::standard();
    let mannequin = mannequin_playing(&mut app, &spec, Transform::default(), spec.sample_idle(48));
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(spec.foot_planting());
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    let (dt, speed) = (1.0 / 60.0, 2.0);
    let mut worst = 0.0f32;
    for frame in 0..120 {
        let height = speed * frame as f32 * dt;
        app.world_mut()
            .get_mut::<Transform>(deck)
            .unwrap()
            .translation
            .y = height;
        app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap()
            .translation
            .y = height;
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), None);
        let legs = state.legs().to_vec();
        if frame >= 30 {
            for (leg, foot) in legs.iter().zip(feet) {
                if leg.stance > 0.99 {
                    let sole = global_translation(&app, foot).y - spec.ankle_height;
                    worst = worst.max((sole - height).abs());
                }
            }
        }
    }
    println!("a Ground mesh rising {speed} m/s: stance soles {worst:.5} m from the deck");
    assert!(worst < 0.002, "{worst} m");
}

/// A `PlantHumanoidFeet` on a skeleton where two bones look like one leg
/// bone (`thigh.L` and `ORG-thigh.L`, as Rigify exports carry) says which
/// bones and why none was taken. It said no bone looked like the thigh.
#[test]
fn plant_humanoid_feet_names_the_bones_it_could_not_choose_between() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::set_up::PlantHumanoidFeet;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = planting_on_flat_ground();
    let spec = MannequinSpec::standard();
    let mannequin = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut().spawn((
        Name::new("ORG-thigh.L"),
        Transform::default(),
        ChildOf(mannequin.get(Bone::Hips)),
    ));
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(PlantHumanoidFeet::default());
    let warnings = run("two left thighs", &mut app, 3);
    assert!(app.world().get::<FootPlanting>(mannequin.root).is_none());
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    for words in ["several bones", "UpperLegL", "thigh.L", "ORG-thigh.L"] {
        assert!(
            warnings[0].contains(words),
            "no {words:?} in {}",
            warnings[0]
        );
    }
}

/// The one-call rigs under a controller whose model is turned half a turn
/// (to face -Z, as Bevy's cameras look): the rig's `forward` is the way
/// the feet point, in the root's frame, so the straight legs of the rest
/// pose, put on ground 10 cm above their floor, bend their knees toward
/// the model's front. (Before, `forward` was +Z in the root's frame
/// whatever the model faced: the knees bent 0.20 m toward its back.)
#[test]
fn a_one_call_rig_under_a_turned_model_bends_its_knees_forward() {
    use bevy_ik_rig::foot_planting::FootPlanting;
    use bevy_ik_rig::mannequin::spawn_mannequin;
    use bevy_ik_rig::set_up::{PlantFeetByAnkles, PlantHumanoidFeet};
    use core::f32::consts::{FRAC_PI_2, PI};
    // The model's turn under the controller, and the controller's scale (a
    // mirror: there the rig's forward is read through it, and the solve's
    // bend is turned the other way).
    for (turn, scale) in [(PI, Vec3::ONE), (FRAC_PI_2, Vec3::new(-1.0, 1.0, 1.0))] {
        for by_ankles in [false, true] {
            let mut app = headless_app_with(|app| {
                app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                    .insert_resource(HeightField::flat(0.10));
            });
            let spec = MannequinSpec::standard();
            let turned = Transform::from_rotation(Quat::from_rotation_y(turn));
            let model = spawn_mannequin(app.world_mut(), &spec, turned, &[]);
            let controller = app.world_mut().spawn(Transform::from_scale(scale)).id();
            app.world_mut()
                .entity_mut(model.root)
                .insert(ChildOf(controller));
            if by_ankles {
                app.world_mut()
                    .entity_mut(controller)
                    .insert(PlantFeetByAnkles::new("hips", ["foot.L", "foot.R"]));
            } else {
                app.world_mut()
                    .entity_mut(controller)
                    .insert(PlantHumanoidFeet::default());
            }
            for _ in 0..20 {
                app.update();
            }
            let name = format!("turned {turn}, scaled {scale}, by ankles {by_ankles}");
            let rig = app.world().get::<FootPlanting>(controller).unwrap();
            if scale == Vec3::ONE {
                assert!(
                    rig.forward.abs_diff_eq(Vec3::NEG_Z, 1e-4),
                    "{name}: forward {}",
                    rig.forward
                );
            }
            let at = |bone| global_translation(&app, model.get(bone));
            let (hip, knee, ankle) = (at(Bone::UpperLegL), at(Bone::LowerLegL), at(Bone::FootL));
            let front = ((at(Bone::ToeL) - ankle) * Vec3::new(1.0, 0.0, 1.0)).normalize();
            let line = (ankle - hip).normalize();
            let off = (knee - hip) - line * (knee - hip).dot(line);
            assert!(
                off.dot(front) > 0.01,
                "{name}: the knee {off} is not toward the model's front {front}"
            );
        }
    }
}

/// [`rig_with_foot_controls`] skinned (its bones a skin's joints), with a
/// sword lying under the root and a hand bone hanging from the pelvis
/// (a crouch) both right at the left ankle, nearer it than its foot
/// control: the foot control is still the one found (a prop is no bone
/// of the skin; a bone that the pelvis carries is no control the legs
/// leave behind). Before, the nearest took it: the sword, then carried
/// with the leg every frame, no problem.
#[test]
fn a_foot_control_is_not_a_prop_or_a_hand_at_the_ankle() {
    use bevy_ik_rig::foot_planting::FootControl;
    // (It warns, alone: the warnings' guard, so no other test sees them.)
    let _serial = common::warnings::capture_warnings();
    // (`alone`: foot planting without `IkPlugin`, which added the skins'
    // joints it reads: alone, it found no skin and took the sword.)
    for (prop_is_hand, alone) in [(false, false), (true, false), (false, true)] {
        let mut app = if alone {
            let mut app = App::new();
            app.add_plugins((MinimalPlugins, TransformPlugin, AssetPlugin::default()))
                .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::flat(0.0));
            app.finish();
            app.cleanup();
            app
        } else {
            app_on_a_step(0.0)
        };
        let (root, ankles, feet, knees) = rig_with_foot_controls(&mut app, |_| FootControl::Auto);
        let parent = |app: &App, entity| app.world().get::<ChildOf>(entity).unwrap().parent();
        let hips: Vec<Entity> = knees.iter().map(|&knee| parent(&app, knee)).collect();
        let pelvis = parent(&app, hips[0]);
        let mut joints = vec![pelvis];
        joints.extend(hips.iter().chain(&knees).chain(&ankles).chain(&feet));
        let (at, holder) = if prop_is_hand {
            // The pelvis is at (0, 0.96, 0).
            (Vec3::new(0.1, 0.08 - 0.96, 0.0), pelvis)
        } else {
            (Vec3::new(0.1, 0.08, 0.0), root)
        };
        let prop = app
            .world_mut()
            .spawn((Transform::from_translation(at), ChildOf(holder)))
            .id();
        if prop_is_hand {
            joints.push(prop);
        }
        app.world_mut().spawn((
            bevy::mesh::skinning::SkinnedMesh {
                inverse_bindposes: Default::default(),
                joints,
            },
            ChildOf(root),
        ));
        for _ in 0..3 {
            app.update();
        }
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        let found: Vec<Option<Entity>> = state.legs().iter().map(|leg| leg.foot_control).collect();
        assert_eq!(
            found,
            vec![Some(feet[0]), Some(feet[1])],
            "the {} at the ankle (foot planting alone: {alone})",
            if prop_is_hand { "hand" } else { "sword" }
        );
    }
}

/// A planted walker whose skeleton is swapped for a new one of the same
/// names under its root (a model respawned, a hot reload): the rig finds
/// the new bones the frame they are there and plants them, with no
/// problem on the way. Before, the frame of the swap checked the old legs'
/// links on despawned bones (`LegNotAChain`, or `BadJoint` on the root),
/// warned, and found the new bones only the frame after.
#[test]
fn a_skeleton_swapped_under_a_planted_root_is_planted_without_a_problem() {
    a_skeleton_swapped_under_a_planted_root(true);
}

/// [`a_skeleton_swapped_under_a_planted_root_is_planted_without_a_problem`],
/// the old skeleton moved away (to a pool, for a crossfade) rather than
/// despawned: the rig plants the new one under its root. Before, it went
/// on planting the old one (its bones were there), the new one left as
/// animated, no problem.
#[test]
fn a_skeleton_moved_away_from_a_planted_root_is_left_for_the_new_one() {
    a_skeleton_swapped_under_a_planted_root(false);
}

fn a_skeleton_swapped_under_a_planted_root(despawn: bool) {
    let _serial = common::warnings::capture_warnings();
    let (mut app, walker) = planted_walker(0.05);
    common::warnings::run("before the swap", &mut app, 10);
    let spec = MannequinSpec::standard();
    let fresh = spawn_mannequin(app.world_mut(), &spec, Transform::default(), &[]);
    let old_hips = walker.get(Bone::Hips);
    let top = app.world().get::<ChildOf>(old_hips).unwrap().parent();
    app.world_mut()
        .entity_mut(fresh.get(Bone::Hips))
        .insert(ChildOf(top));
    if despawn {
        app.world_mut().entity_mut(old_hips).despawn();
    } else {
        let pool = app
            .world_mut()
            .spawn(Transform::from_xyz(5.0, 0.0, 0.0))
            .id();
        app.world_mut().entity_mut(old_hips).insert(ChildOf(pool));
    }
    app.world_mut().entity_mut(fresh.root).despawn();
    let warnings = common::warnings::run("the swap", &mut app, 5);
    let state = app.world().get::<FootPlantingState>(walker.root).unwrap();
    assert_eq!(state.problem(), None);
    assert!(warnings.is_empty(), "{warnings:?}");
    // The new ankles are on the ground 5 cm up.
    let ankle = global_translation(&app, fresh.get(Bone::FootL));
    assert!(ankle.y > 0.1, "{ankle}");
}

/// A second `FootPlantingPlugin`, with another ground: one ground plants
/// every rig (a rig cannot pick one), so the second is not added, and
/// says so. Before, both planted every rig, each from the pose the other
/// wrote: the feet moved by the ground twice, the second ground's problems
/// reported over the first's.
#[cfg(feature = "mesh_ground")]
#[test]
fn a_second_foot_planting_plugin_is_refused() {
    use bevy_ik_rig::foot_planting::MeshGround;
    let _serial = common::warnings::capture_warnings();
    let spec = MannequinSpec::standard();
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .add_plugins(FootPlantingPlugin::<MeshGround>::default())
            .insert_resource(HeightField::flat(-0.1));
    });
    let built = common::warnings::take_warnings();
    assert!(
        built
            .iter()
            .any(|w| w.contains("FootPlantingPlugin") && w.contains("second") && !w.contains("  ")),
        "{built:?}"
    );
    let walker = walking_mannequin(&mut app, &spec, Vec3::ZERO);
    app.world_mut()
        .entity_mut(walker.root)
        .insert(spec.foot_planting());
    common::warnings::run("two plugins", &mut app, 30);
    let state = app.world().get::<FootPlantingState>(walker.root).unwrap();
    assert_eq!(state.problem(), None);
    assert!(
        (state.pelvis_offset() + 0.1).abs() < 0.02,
        "{}",
        state.pelvis_offset()
    );
}
