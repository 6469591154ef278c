//! Foot planting on characters nobody on this project made (issue 3): the
//! KayKit mannequin (clips from separate files, root turned 90 degrees about
//! X) on Bevy's terrain mesh, and the glTF Fox (centimetres, four legs) on a
//! slope. Skipped, with a message, when `../shared/assets` is absent.

mod common;

use bevy::animation::AnimationPlayer;
use bevy::picking::mesh_picking::ray_cast::{MeshRayCast, MeshRayCastSettings, RayCastVisibility};
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    BoneRef, FootLocking, FootPlanting, FootPlantingLeg, FootPlantingPlugin, FootPlantingState,
    Ground, GroundQuery, HeightField, HeightFieldGround, LockState, MeshGround,
};
use bevy_ik_rig::set_up::{ChainsByName, PlantFeetByAnkles, PlantHumanoidFeet};
use bevy_ik_rig::{IkChainState, IkPole, IkProblem, IkTarget, TwoBoneIk};
use common::*;
use std::path::PathBuf;

fn shared_assets() -> Option<PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
    if dir.join("kaykit_mannequin/mannequin.glb").exists() {
        Some(dir.canonicalize().unwrap())
    } else {
        println!("skipping: ../shared/assets (third-party test characters) is not here");
        None
    }
}

/// The character's root moves at `velocity` (the clips walk in place) and
/// follows the ground under it, like a character controller; with a
/// `turn_rate` (radians per second about +Y) it walks a circle of radius
/// `|velocity| / turn_rate`, turning as it goes.
#[derive(Component)]
struct SnapToGround {
    velocity: Vec3,
    turn_rate: f32,
}

impl SnapToGround {
    /// One frame of walking (and turning).
    fn step(&mut self, transform: &mut Transform, seconds: f32) {
        if self.turn_rate != 0.0 {
            let yaw = Quat::from_rotation_y(self.turn_rate * seconds);
            self.velocity = yaw * self.velocity;
            transform.rotation = yaw * transform.rotation;
        }
        transform.translation += self.velocity * seconds;
    }
}

fn snap_to_mesh_ground(
    mut roots: Query<(&mut Transform, &mut SnapToGround)>,
    mut ray_cast: MeshRayCast,
    ground: Query<(), With<Ground>>,
    time: Res<Time>,
) {
    for (mut transform, mut walker) in &mut roots {
        walker.step(&mut transform, time.delta_secs());
        let origin = transform.translation.with_y(50.0);
        let is_ground = |entity| ground.contains(entity);
        let settings = MeshRayCastSettings::default()
            .with_filter(&is_ground)
            .with_visibility(RayCastVisibility::Any);
        if let Some((_, hit)) = ray_cast
            .cast_ray(Ray3d::new(origin, Dir3::NEG_Y), &settings)
            .first()
        {
            transform.translation.y = hit.point.y;
        }
    }
}

fn snap_to_height_field(
    mut roots: Query<(&mut Transform, &mut SnapToGround)>,
    field: Res<HeightField>,
    time: Res<Time>,
) {
    for (mut transform, mut walker) in &mut roots {
        walker.step(&mut transform, time.delta_secs());
        let at = transform.translation;
        transform.translation.y = field.height(at.x, at.z);
    }
}

/// Sole probes, after propagation. The sole of a foot is its ankle moved
/// down by the foot height, turned with the foot:
/// `ankle - (R * R_ref^-1) * (up * foot_height)`, where `R_ref` is the
/// foot's world rotation in a reference run of the same animation (none:
/// the foot's own, so the sole is straight below the ankle). Stores each
/// sole's height above the ground under it.
#[derive(Resource, Default)]
struct Probes {
    joints: Vec<Entity>,
    foot_heights: Vec<f32>,
    reference: Vec<Vec<Quat>>,
    frame: usize,
    soles: Vec<f32>,
    rotations: Vec<Quat>,
}

impl Probes {
    /// The sole points this frame, and the feet's rotations.
    fn soles(&mut self, joints: &Query<&GlobalTransform>) -> Vec<Vec3> {
        self.rotations.clear();
        let mut soles = Vec::new();
        for (leg, joint) in self.joints.iter().enumerate() {
            let transform = joints
                .get(*joint)
                .map(|g| g.compute_transform())
                .unwrap_or_default();
            let reference = self
                .reference
                .get(self.frame)
                .map_or(transform.rotation, |frame| frame[leg]);
            let tilt = transform.rotation * reference.inverse();
            soles.push(
                transform.translation
                    - tilt * (Vec3::Y * self.foot_heights.get(leg).copied().unwrap_or(0.0)),
            );
            self.rotations.push(transform.rotation);
        }
        self.frame += 1;
        soles
    }
}

fn probe_mesh_ground(
    mut probes: ResMut<Probes>,
    joints: Query<&GlobalTransform>,
    mut ray_cast: MeshRayCast,
    ground: Query<(), With<Ground>>,
) {
    let soles = probes.soles(&joints);
    probes.soles = soles
        .iter()
        .map(|sole| {
            let is_ground = |entity| ground.contains(entity);
            let settings = MeshRayCastSettings::default()
                .with_filter(&is_ground)
                .with_visibility(RayCastVisibility::Any);
            ray_cast
                .cast_ray(Ray3d::new(sole.with_y(50.0), Dir3::NEG_Y), &settings)
                .first()
                .map_or(f32::NAN, |(_, hit)| sole.y - hit.point.y)
        })
        .collect();
}

fn probe_height_field(
    mut probes: ResMut<Probes>,
    joints: Query<&GlobalTransform>,
    field: Res<HeightField>,
) {
    let soles = probes.soles(&joints);
    probes.soles = soles
        .iter()
        .map(|sole| sole.y - field.height(sole.x, sole.z))
        .collect();
}

/// Per frame, per leg: the ankle's height above the root (the animation's
/// floor), its sole's height above the ground, where the ankle is, and the
/// foot's world rotation.
#[derive(Default)]
struct Trace {
    above_floor: Vec<Vec<f32>>,
    sole_above_ground: Vec<Vec<f32>>,
    positions: Vec<Vec<Vec3>>,
    rotations: Vec<Vec<Quat>>,
    /// Per frame, each leg's foot lock (empty without foot planting).
    locks: Vec<Vec<LockState>>,
}

fn record(app: &App, root: Entity, ankles: &[Entity], trace: &mut Trace) {
    let at = |entity: Entity| {
        app.world()
            .get::<GlobalTransform>(entity)
            .unwrap()
            .translation()
    };
    let floor = at(root).y;
    let positions: Vec<Vec3> = ankles.iter().map(|ankle| at(*ankle)).collect();
    let probes = app.world().resource::<Probes>();
    trace
        .above_floor
        .push(positions.iter().map(|p| p.y - floor).collect());
    trace.positions.push(positions);
    trace.sole_above_ground.push(probes.soles.clone());
    trace.rotations.push(probes.rotations.clone());
    trace.locks.push(
        app.world()
            .get::<FootPlantingState>(root)
            .map(|state| state.legs().iter().map(|leg| leg.lock).collect())
            .unwrap_or_default(),
    );
}

/// Contact error of stance frames. A leg is in stance where its animated
/// ankle (the IK-off trace) is within `threshold` of its lowest; its error
/// is how far its sole's height above the ground in `run` is from the
/// height the animation gives the sole above its own floor (so a heel roll
/// is not an error, a foot floating above or sunk into the terrain is).
fn contact(off: &Trace, run: &Trace, foot_heights: &[f32], threshold: f32) -> (usize, f32, f32) {
    let (mut count, mut sum, mut max) = (0, 0.0f32, 0.0f32);
    for (frame, animated) in off.above_floor.iter().enumerate() {
        for (leg, height) in animated.iter().enumerate() {
            if height - foot_heights[leg] < threshold {
                let error =
                    (run.sole_above_ground[frame][leg] - (height - foot_heights[leg])).abs();
                count += 1;
                sum += error;
                max = max.max(error);
            }
        }
    }
    (count, sum / count.max(1) as f32, max)
}

/// The walking speed of an in-place clip: how fast planted feet slide back
/// while the root stands still (as a velocity for the root, so negated).
fn walking_velocity(trace: &Trace, foot_heights: &[f32], threshold: f32) -> Vec3 {
    let (mut sum, mut count) = (Vec3::ZERO, 0);
    for frame in 1..trace.positions.len() {
        for (leg, height) in trace.above_floor[frame].iter().enumerate() {
            if height - foot_heights[leg] < threshold
                && trace.above_floor[frame - 1][leg] - foot_heights[leg] < threshold
            {
                sum += trace.positions[frame][leg] - trace.positions[frame - 1][leg];
                count += 1;
            }
        }
    }
    let per_frame = sum / count.max(1) as f32;
    -(per_frame / FRAME.as_secs_f32()).with_y(0.0)
}

fn lowest(trace: &Trace, legs: usize) -> Vec<f32> {
    (0..legs)
        .map(|leg| {
            trace
                .above_floor
                .iter()
                .map(|f| f[leg])
                .fold(f32::INFINITY, f32::min)
        })
        .collect()
}

struct Character {
    file: &'static str,
    clip_file: &'static str,
    clip: &'static str,
    /// The node the clip animates (the animation root).
    rig: &'static str,
    pelvis: &'static str,
    legs: Vec<[&'static str; 3]>,
    position: Vec3,
}

/// How to run a character for [`run`].
struct RunOptions<'a> {
    /// A height field to stand on; `None`: `terrain.glb`.
    ground: Option<HeightField>,
    /// Per-leg foot heights (for the sole probes and foot planting).
    foot_heights: Option<&'a [f32]>,
    /// Plant the feet.
    plant: bool,
    /// The run whose foot rotations the sole probes compare with.
    reference: Option<&'a Trace>,
    /// How fast the root moves.
    velocity: Vec3,
    /// How fast it turns (radians per second about +Y).
    turn_rate: f32,
    /// Hold stance feet ([`FootLocking`]).
    locking: bool,
    /// Plant with the rig [`PlantHumanoidFeet`] (two legs) or
    /// [`PlantFeetByAnkles`] (more) sets up, foot heights from the rest
    /// pose, not the one named and measured here.
    set_up: bool,
    frames: usize,
}

/// Runs `frames` frames of `character` on the ground, with foot planting
/// when `plant`.
fn run<G: GroundQuery>(
    dir: &std::path::Path,
    character: &Character,
    options: RunOptions,
) -> (Trace, f32) {
    let RunOptions {
        ground,
        foot_heights,
        plant,
        reference,
        velocity,
        turn_rate,
        locking,
        set_up,
        frames,
    } = options;
    let mesh_ground = ground.is_none();
    let mut app = gltf_app(dir, |app| {
        app.add_plugins(FootPlantingPlugin::<G>::default())
            .init_resource::<Probes>();
        if let Some(field) = ground {
            app.insert_resource(field)
                .add_systems(Update, snap_to_height_field)
                .add_systems(
                    PostUpdate,
                    probe_height_field.after(TransformSystems::Propagate),
                );
        } else {
            app.add_systems(Update, snap_to_mesh_ground).add_systems(
                PostUpdate,
                probe_mesh_ground.after(TransformSystems::Propagate),
            );
        }
    });
    if mesh_ground {
        let (terrain, _) = spawn_gltf_scene(&mut app, "terrain/terrain.glb");
        let mut meshes = app.world_mut().query_filtered::<Entity, With<Mesh3d>>();
        let ground_meshes: Vec<Entity> = meshes.iter(app.world()).collect();
        assert!(!ground_meshes.is_empty(), "terrain.glb has a mesh");
        for mesh in ground_meshes {
            app.world_mut().entity_mut(mesh).insert(Ground);
        }
        let _ = terrain;
    }
    let (root, _) = spawn_gltf_scene(&mut app, character.file);
    // The clip's file loads first (frames go by while it does, as many as
    // the machine takes): the root starts walking, and the clip playing,
    // on the same frame, every run.
    let clip = named_clip(&mut app, character.clip_file, character.clip);
    app.world_mut()
        .get_mut::<Transform>(root)
        .unwrap()
        .translation = character.position;
    // On a height field the root only walks when told to (the Fox stands
    // where it was put on its slope).
    if mesh_ground || velocity != Vec3::ZERO {
        app.world_mut().entity_mut(root).insert(SnapToGround {
            velocity,
            turn_rate,
        });
    }
    let rig = find_named(&mut app, root, character.rig).expect("the animation root");
    if app.world().get::<AnimationPlayer>(rig).is_none() || character.clip_file != character.file {
        play_on_unanimated_rig(&mut app, rig, clip);
    } else {
        play_on_player(&mut app, rig, clip);
    }
    let ankles: Vec<Entity> = character
        .legs
        .iter()
        .map(|[_, _, ankle]| find_named(&mut app, root, ankle).expect("ankle"))
        .collect();
    let leg_length = {
        let [hip, knee, ankle] = character.legs[0].map(|n| find_named(&mut app, root, n).unwrap());
        app.update();
        let at = |e| app.world().get::<GlobalTransform>(e).unwrap().translation();
        at(hip).distance(at(knee)) + at(knee).distance(at(ankle))
    };
    {
        let mut probes = app.world_mut().resource_mut::<Probes>();
        probes.joints = ankles.clone();
        probes.foot_heights = foot_heights.map(<[f32]>::to_vec).unwrap_or_default();
        probes.reference = reference
            .map(|trace| trace.rotations.clone())
            .unwrap_or_default();
        probes.frame = 0;
    }
    if plant && set_up && character.legs.len() == 2 {
        app.world_mut()
            .entity_mut(root)
            .insert(PlantHumanoidFeet { locking });
    } else if plant && set_up {
        let ankles = character.legs.iter().map(|[_, _, ankle]| *ankle);
        app.world_mut().entity_mut(root).insert(PlantFeetByAnkles {
            locking,
            ..PlantFeetByAnkles::new(character.pelvis, ankles)
        });
    } else if let Some(heights) = foot_heights.filter(|_| plant) {
        app.world_mut().entity_mut(root).insert(FootPlanting {
            pelvis: character.pelvis.into(),
            legs: character
                .legs
                .iter()
                .zip(heights)
                .map(|([hip, knee, ankle], height)| FootPlantingLeg {
                    foot_height: Some(*height),
                    ..FootPlantingLeg::named(hip, knee, ankle)
                })
                .collect(),
            locking: FootLocking {
                enabled: locking,
                ..FootLocking::scaled(leg_length)
            },
            ..FootPlanting::scaled(leg_length)
        });
    }
    let mut trace = Trace::default();
    for _ in 0..frames {
        app.update();
        assert_all_transforms_finite(&mut app);
        record(&app, root, &ankles, &mut trace);
    }
    (trace, leg_length)
}

/// Runs `character` in place, then moving at its walk's speed with IK off
/// and on, and checks the planted feet's contact (`ground`: a height field,
/// or `None` for `terrain.glb`).
fn check(dir: &std::path::Path, name: &str, character: &Character, ground: Option<HeightField>) {
    check_planted(dir, name, character, ground, false);
}

/// [`check`], planting with the rig [`PlantHumanoidFeet`] sets up when
/// `set_up`.
fn check_planted(
    dir: &std::path::Path,
    name: &str,
    character: &Character,
    ground: Option<HeightField>,
    set_up: bool,
) {
    let frames = 240;
    let runner =
        |foot_heights: Option<&[f32]>, plant: bool, reference: Option<&Trace>, velocity: Vec3| {
            let options = RunOptions {
                ground: ground.clone(),
                foot_heights,
                plant,
                reference,
                velocity,
                turn_rate: 0.0,
                locking: false,
                set_up,
                frames,
            };
            if ground.is_some() {
                run::<HeightFieldGround>(dir, character, options)
            } else {
                run::<MeshGround>(dir, character, options)
            }
        };
    // A foot is planted while the animation holds it within 4 % of the leg
    // length of its lowest; contact is good within 1 cm for a 1.8 m human,
    // scaled by leg length (0.9 m).
    let (in_place, leg_length) = runner(None, false, None, Vec3::ZERO);
    let threshold = 0.04 * leg_length;
    let foot_heights = lowest(&in_place, character.legs.len());
    // Walk at the clip's own speed, so planted feet stay put on the ground.
    let velocity = if ground.is_some() {
        Vec3::ZERO
    } else {
        walking_velocity(&in_place, &foot_heights, threshold)
    };
    let (off, _) = runner(Some(&foot_heights), false, None, velocity);
    let (on, _) = runner(Some(&foot_heights), true, Some(&off), velocity);
    let tolerance = 0.01 * leg_length / 0.9;
    let (samples, mean_off, max_off) = contact(&off, &off, &foot_heights, threshold);
    let (_, mean_on, max_on) = contact(&off, &on, &foot_heights, threshold);
    println!(
        "{name}: {samples} stance samples, leg {leg_length:.3}, moving at {:.3}/s: IK off mean {mean_off:.4} max {max_off:.4}; IK on mean {mean_on:.4} max {max_on:.4} (tolerance {tolerance:.4}, world units)",
        velocity.length()
    );
    assert!(samples > 100, "{name}: too few stance samples");
    assert!(
        max_on <= tolerance,
        "{name}: a stance foot was {max_on} off the ground"
    );
}

#[test]
fn kaykit_mannequin_stands_and_walks_on_the_terrain_mesh() {
    let Some(dir) = shared_assets() else { return };
    let legs = vec![
        ["upperleg.l", "lowerleg.l", "foot.l"],
        ["upperleg.r", "lowerleg.r", "foot.r"],
    ];
    for (clip_file, clip, position) in [
        // Spots where terrain.glb has ground (it has holes) and some slope.
        (
            "kaykit_mannequin/Med_General.glb",
            "Rig_Medium|Idle_A",
            Vec3::new(1.25, 0.0, 2.0),
        ),
        // A 3.5 m strip along +Z (the walk's direction) with ground all along.
        (
            "kaykit_mannequin/Med_MovementBasic.glb",
            "Rig_Medium|Walking_A",
            Vec3::new(-1.75, 0.0, -1.25),
        ),
    ] {
        let character = Character {
            file: "kaykit_mannequin/mannequin.glb",
            clip_file,
            clip,
            rig: "Rig_Medium",
            pelvis: "hips",
            legs: legs.clone(),
            position,
        };
        check(
            &dir,
            &format!("KayKit {clip} on terrain.glb"),
            &character,
            None,
        );
    }
}

/// The glTF Fox's Survey, its four legs named, and its 15 degree slope
/// (rising along +Z and a little along +X).
fn fox_on_a_slope() -> (Character, HeightField) {
    let character = Character {
        file: "fox/Fox.glb",
        clip_file: "fox/Fox.glb",
        clip: "Survey",
        rig: "root",
        pelvis: "b_Hip_01",
        legs: vec![
            ["b_LeftUpperArm_09", "b_LeftForeArm_010", "b_LeftHand_011"],
            ["b_RightUpperArm_06", "b_RightForeArm_07", "b_RightHand_08"],
            ["b_LeftLeg02_016", "b_LeftFoot01_017", "b_LeftFoot02_018"],
            ["b_RightLeg02_020", "b_RightFoot01_021", "b_RightFoot02_022"],
        ],
        position: Vec3::ZERO,
    };
    let slope = HeightField::new(|p: Vec2| 15f32.to_radians().tan() * p.y + 0.05 * p.x);
    (character, slope)
}

#[test]
fn fox_stands_on_a_slope_with_four_planted_feet() {
    let Some(dir) = shared_assets() else { return };
    let (character, slope) = fox_on_a_slope();
    check(
        &dir,
        "Fox Survey on a 15 degree slope",
        &character,
        Some(slope),
    );
}

/// How far feet slide across the ground while held (locking on: frames a
/// leg's lock is `Held` twice running) or in stance (locking off: its
/// animated ankle within `threshold` of its lowest twice running): the mean
/// speed in leg lengths per second and the largest move in one frame in
/// leg lengths, from frame `start` on.
fn slide(
    trace: &Trace,
    leg_length: f32,
    locked: bool,
    foot_heights: &[f32],
    threshold: f32,
    start: usize,
) -> (f32, f32, usize) {
    let (mut travelled, mut frames, mut worst) = (0.0f32, 0usize, 0.0f32);
    for frame in start.max(1)..trace.positions.len() {
        for (leg, foot_height) in foot_heights.iter().enumerate() {
            let counted = match locked {
                true => {
                    trace.locks[frame][leg] == LockState::Held
                        && trace.locks[frame - 1][leg] == LockState::Held
                }
                false => {
                    trace.above_floor[frame][leg] - foot_height < threshold
                        && trace.above_floor[frame - 1][leg] - foot_height < threshold
                }
            };
            if counted {
                let moved = (trace.positions[frame][leg] - trace.positions[frame - 1][leg])
                    .with_y(0.0)
                    .length();
                travelled += moved;
                frames += 1;
                worst = worst.max(moved / leg_length);
            }
        }
    }
    let per_second = travelled / (frames.max(1) as f32 * FRAME.as_secs_f32()) / leg_length;
    (per_second, worst, frames)
}

/// The KayKit mannequin's `Walking_A` on a 3.5 m strip of `terrain.glb`
/// with ground all along.
fn kaykit_walk_on_terrain() -> Character {
    Character {
        file: "kaykit_mannequin/mannequin.glb",
        clip_file: "kaykit_mannequin/Med_MovementBasic.glb",
        clip: "Rig_Medium|Walking_A",
        rig: "Rig_Medium",
        pelvis: "hips",
        legs: vec![
            ["upperleg.l", "lowerleg.l", "foot.l"],
            ["upperleg.r", "lowerleg.r", "foot.r"],
        ],
        position: Vec3::new(-1.75, 0.0, -1.25),
    }
}

/// Where the root walks in [`feet_held`]: over `terrain.glb` or a height
/// field, straight on or around a circle, at some multiples of the clip's
/// walking speed.
struct Walk {
    /// `None`: `terrain.glb`.
    ground: Option<HeightField>,
    /// The radius of the circle walked (turning left), in leg lengths;
    /// `None`: straight on.
    circle: Option<f32>,
    /// The root's speeds, as multiples of the clip's.
    factors: &'static [f32],
}

impl Walk {
    /// Straight over `terrain.glb` at 0.6x, 1.0x and 1.4x.
    fn terrain() -> Self {
        Self {
            ground: None,
            circle: None,
            factors: &[0.6, 1.0, 1.4],
        }
    }

    /// Straight over rolling hills ([`small_hills`]) at the same speeds.
    fn hills() -> Self {
        Self {
            ground: Some(small_hills()),
            ..Self::terrain()
        }
    }

    /// Around a circle of radius 2 leg lengths on `terrain.glb`, at the
    /// clip's speed.
    fn circle() -> Self {
        Self {
            circle: Some(2.0),
            factors: &[1.0],
            ..Self::terrain()
        }
    }

    fn describe(&self) -> String {
        let ground = match self.ground {
            Some(_) => "a height field",
            None => "terrain.glb",
        };
        match self.circle {
            Some(radius) => format!("a circle of radius {radius} legs on {ground}"),
            None => format!("{ground}, straight"),
        }
    }
}

/// Rolling hills for characters about a metre tall: 6 cm high, slopes up
/// to about 7 degrees.
fn small_hills() -> HeightField {
    HeightField::new(|p: Vec2| {
        0.06 * (1.7 * p.x).sin() * (1.4 * p.y).cos() + 0.02 * (3.1 * p.x + 1.3 * p.y).sin()
    })
}

/// Issue 17's harness: `character` walking for `frames` frames as `walk`
/// says, the root moved at each of `walk.factors` times the clip's walking
/// speed (measured from its stance feet in place). Held feet (locking on)
/// must not slide: at most 0.02 leg lengths per second on average and 0.002
/// in any frame, and be held for at least `min_held` frames; the soles must
/// stay within 1 cm at 1.8 m scale of the ground.
fn feet_held(
    dir: &std::path::Path,
    name: &str,
    character: &Character,
    walk: &Walk,
    frames: usize,
    min_held: usize,
) {
    let runner = |foot_heights: Option<&[f32]>,
                  plant: bool,
                  reference: Option<&Trace>,
                  (velocity, turn_rate): (Vec3, f32),
                  locking: bool| {
        let options = RunOptions {
            ground: walk.ground.clone(),
            foot_heights,
            plant,
            reference,
            velocity,
            turn_rate,
            locking,
            set_up: false,
            frames,
        };
        match walk.ground {
            Some(_) => run::<HeightFieldGround>(dir, character, options),
            None => run::<MeshGround>(dir, character, options),
        }
    };
    let (in_place, leg_length) = runner(None, false, None, (Vec3::ZERO, 0.0), false);
    let threshold = 0.04 * leg_length;
    let foot_heights = lowest(&in_place, character.legs.len());
    let walking = walking_velocity(&in_place, &foot_heights, threshold);
    let tolerance = 0.01 * leg_length / 0.9;
    let path = walk.describe();
    for &factor in walk.factors {
        let velocity = walking * factor;
        let turn_rate = walk
            .circle
            .map_or(0.0, |radius| velocity.length() / (radius * leg_length));
        let motion = (velocity, turn_rate);
        let (animated, _) = runner(Some(&foot_heights), false, None, motion, false);
        let (off, _) = runner(Some(&foot_heights), true, Some(&animated), motion, false);
        let (on, _) = runner(Some(&foot_heights), true, Some(&animated), motion, true);
        let (off_speed, off_worst, _) =
            slide(&off, leg_length, false, &foot_heights, threshold, 30);
        let (on_speed, on_worst, held) = slide(&on, leg_length, true, &foot_heights, threshold, 30);
        let (_, _, max_contact_off) = contact(&animated, &off, &foot_heights, threshold);
        let (_, _, max_contact) = contact(&animated, &on, &foot_heights, threshold);
        println!(
            "{name} at {factor}x ({:.3}/s, turning {:.1} deg/s) on {path}: stance feet slide {off_speed:.3} legs/s (worst frame {off_worst:.4}) with locking off; held feet {on_speed:.5} legs/s (worst frame {on_worst:.5}) over {held} held frames, sole within {max_contact:.5} (off: {max_contact_off:.5}; tolerance {tolerance:.5}, leg {leg_length:.3})",
            velocity.length(),
            turn_rate.to_degrees(),
        );
        assert!(
            held >= min_held,
            "{name} {factor}x on {path}: only {held} held frames"
        );
        assert!(
            on_speed <= 0.02,
            "{name} {factor}x on {path}: held feet slide {on_speed} legs/s"
        );
        assert!(
            on_worst <= 0.002,
            "{name} {factor}x on {path}: a held foot moved {on_worst} legs in a frame"
        );
        assert!(
            max_contact <= tolerance,
            "{name} {factor}x on {path}: a sole was {max_contact} off the ground ({max_contact_off} unlocked)"
        );
    }
}

/// The KayKit walk on `terrain.glb` at 0.6x, 1.0x and 1.4x the clip's
/// walking speed: held feet do not slide; the soles stay within 1 cm (at
/// 1.8 m scale) of the ground.
#[test]
fn kaykit_feet_are_held_on_the_terrain_at_other_speeds() {
    let Some(dir) = shared_assets() else { return };
    // Held from touch-down until the heel lifts: KayKit's heel-to-toe roll
    // leaves a short stance by height.
    // Before the held foot's ray was cast at its sole's contact (not under
    // the ankle), its sole sank up to 9.4 mm into the slope at 1.4x and
    // 4.9 at 1.0x (2.9 and 1.3 unlocked; the bar 4.2 for this 0.38 leg).
    // Then 4.20 at 1.4x while a foot was let go (its ray went down where
    // it was put last frame, a frame behind the blend); now 2.89, as
    // unlocked.
    kaykit_feet_held(&dir, &Walk::terrain());
}

/// [`feet_held`] for the KayKit walk (200 frames, 31 held at least).
fn kaykit_feet_held(dir: &std::path::Path, walk: &Walk) {
    let character = kaykit_walk_on_terrain();
    feet_held(dir, "KayKit walk", &character, walk, 200, 31);
}

/// [`feet_held`] for the GDQuest walk (160 frames, 31 held at least).
fn gdquest_feet_held(dir: &std::path::Path, walk: &Walk) {
    let character = gdquest_walk_on_terrain();
    feet_held(dir, "GDQuest walk", &character, walk, 160, 31);
}

/// The GDQuest walk, as the KayKit one above.
#[test]
fn gdquest_feet_are_held_on_the_terrain_at_other_speeds() {
    let Some(dir) = shared_assets() else { return };
    gdquest_feet_held(&dir, &Walk::terrain());
}

/// `quaternius/Character.glb`'s walk (legs ending at the shins' `_end`
/// bones, the detached foot bones carried), as the KayKit one above.
#[test]
fn quaternius_feet_are_held_on_the_terrain_at_other_speeds() {
    let Some(dir) = shared_assets() else { return };
    let character = Character {
        file: "quaternius/Character.glb",
        clip_file: "quaternius/Character.glb",
        clip: "CharacterArmature|Walk",
        // The glTF loader puts the player on the file's `RootNode`.
        rig: "RootNode",
        pelvis: "Body",
        legs: vec![
            ["UpperLeg.L", "LowerLeg.L", "LowerLeg.L_end"],
            ["UpperLeg.R", "LowerLeg.R", "LowerLeg.R_end"],
        ],
        position: Vec3::new(-1.75, 0.0, -2.25),
    };
    feet_held(
        &dir,
        "Quaternius Character walk",
        &character,
        &Walk::terrain(),
        160,
        31,
    );
}

/// The KayKit walk on a height field of rolling hills (the root following
/// them, as a controller would), at 0.6x, 1.0x and 1.4x the clip's speed.
#[test]
fn kaykit_feet_are_held_on_a_height_field() {
    let Some(dir) = shared_assets() else { return };
    kaykit_feet_held(&dir, &Walk::hills());
}

/// The GDQuest walk on the same hills.
#[test]
fn gdquest_feet_are_held_on_a_height_field() {
    let Some(dir) = shared_assets() else { return };
    gdquest_feet_held(&dir, &Walk::hills());
}

/// The KayKit walk around a circle of radius 2 leg lengths on
/// `terrain.glb`, the root turning as it goes, at the clip's speed.
#[test]
fn kaykit_feet_are_held_walking_a_circle() {
    let Some(dir) = shared_assets() else { return };
    kaykit_feet_held(&dir, &Walk::circle());
}

/// The GDQuest walk around the same circle.
#[test]
fn gdquest_feet_are_held_walking_a_circle() {
    let Some(dir) = shared_assets() else { return };
    gdquest_feet_held(&dir, &Walk::circle());
}

/// `PlantHumanoidFeet` on each shared humanoid: the bones the tests name by
/// hand, found by their names; the leg length and each ankle's height above
/// the floor measured in the rest pose.
#[test]
fn humanoid_feet_are_set_up_in_one_call() {
    let Some(dir) = shared_assets() else { return };
    for (file, pelvis, legs) in [
        (
            "kaykit_mannequin/mannequin.glb",
            "hips",
            [
                ["upperleg.l", "lowerleg.l", "foot.l"],
                ["upperleg.r", "lowerleg.r", "foot.r"],
            ],
        ),
        (
            // (Its default pose is not its bind pose: there its ankles stand
            // 0.131 and 0.151 high; in the bind pose both 0.110.)
            "gdquest_mannequin/mannequiny.glb",
            "pelvis",
            [
                ["thigh.l", "calf.l", "foot.l"],
                ["thigh.r", "calf.r", "foot.r"],
            ],
        ),
        (
            "quaternius/Character.glb",
            "Body",
            [
                ["UpperLeg.L", "LowerLeg.L", "LowerLeg.L_end"],
                ["UpperLeg.R", "LowerLeg.R", "LowerLeg.R_end"],
            ],
        ),
    ] {
        let mut app = gltf_app(&dir, |app| {
            app.insert_resource(HeightField::flat(0.0))
                .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
        });
        let (root, _) = spawn_gltf_scene(&mut app, file);
        app.world_mut()
            .entity_mut(root)
            .insert(PlantHumanoidFeet::default());
        app.update();
        assert!(app.world().get::<PlantHumanoidFeet>(root).is_none());
        let rig = app
            .world()
            .get::<FootPlanting>(root)
            .unwrap_or_else(|| panic!("{file}: no FootPlanting set up"))
            .clone();
        let name = |bone: &BoneRef| match bone {
            BoneRef::Name(name) => name.clone(),
            other => panic!("{other:?}"),
        };
        let named: Vec<[String; 3]> = rig
            .legs
            .iter()
            .map(|leg| [name(&leg.hip), name(&leg.knee), name(&leg.ankle)])
            .collect();
        println!(
            "{file}: pelvis {:?}, legs {named:?}, foot heights {:?}, ray below {:.3} (0.6 leg)",
            rig.pelvis,
            rig.legs
                .iter()
                .map(|leg| leg.foot_height)
                .collect::<Vec<_>>(),
            rig.ray_below
        );
        assert_eq!(name(&rig.pelvis), pelvis, "{file}");
        assert_eq!(named, legs.map(|leg| leg.map(String::from)), "{file}");
        // Each rig stands level in its bind pose: both ankles as high.
        let [left, right] = [0, 1].map(|leg| rig.legs[leg].foot_height.unwrap());
        assert!(
            (left - right).abs() < 1e-4,
            "{file}: ankles {left} and {right} high"
        );
        app.update();
        let state = app.world().get::<FootPlantingState>(root).unwrap();
        assert_eq!(state.problem(), None, "{file}");
    }
}

/// The KayKit walk on `terrain.glb` planted with the rig `PlantHumanoidFeet`
/// sets up (foot heights from the rest pose, not measured from the walk):
/// within the same contact bar as the rig written by hand.
#[test]
fn kaykit_planted_with_the_one_call_rig() {
    let Some(dir) = shared_assets() else { return };
    let character = kaykit_walk_on_terrain();
    check_planted(
        &dir,
        "KayKit Rig_Medium|Walking_A, one-call rig",
        &character,
        None,
        true,
    );
}

/// The GDQuest walk on `terrain.glb`, planted with the rig
/// `PlantHumanoidFeet` sets up (the foot heights from its bind pose, which
/// is not the pose its scene spawns in). It walks faster than the KayKit
/// mannequin (1.06 against 0.83 m/s), so it starts a metre further back to
/// cross the same ground in its 240 frames. (From the KayKit walk's start
/// it climbs a 20 degree rise at the end, where a heel strike lands 19 mm
/// low: not held here.)
#[test]
fn gdquest_planted_with_the_one_call_rig() {
    let Some(dir) = shared_assets() else { return };
    let character = gdquest_walk_on_terrain();
    check_planted(&dir, "GDQuest walk, one-call rig", &character, None, true);
}

/// The GDQuest mannequin's walk, from a metre behind the KayKit walk's
/// start on `terrain.glb`.
fn gdquest_walk_on_terrain() -> Character {
    Character {
        file: "gdquest_mannequin/mannequiny.glb",
        clip_file: "gdquest_mannequin/mannequiny.glb",
        clip: "walk",
        rig: "root",
        pelvis: "pelvis",
        legs: vec![
            ["thigh.l", "calf.l", "foot.l"],
            ["thigh.r", "calf.r", "foot.r"],
        ],
        position: Vec3::new(-1.75, 0.0, -2.25),
    }
}

/// The Fox on a 15 degree slope, planted with the rig `PlantFeetByAnkles`
/// sets up from its pelvis and four ankle names (each leg the ankle's
/// parent and grandparent, foot heights from the rest pose).
#[test]
fn fox_planted_with_the_one_call_rig() {
    let Some(dir) = shared_assets() else { return };
    let (character, slope) = fox_on_a_slope();
    check_planted(
        &dir,
        "Fox Survey on a 15 degree slope, one-call rig",
        &character,
        Some(slope),
        true,
    );
}

/// `ChainsByName` on the GDQuest mannequin's scene root: the chain goes on
/// `hand.r` once the scene spawns, and the hand reaches a door handle; a
/// misspelt name waits, with the nearest names.
#[test]
fn gdquest_hand_reaches_with_a_chain_given_by_name() {
    let Some(dir) = shared_assets() else { return };
    let mut app = gltf_app(&dir, |_| {});
    let handle = Vec3::new(-0.35, 1.0, 0.3);
    let (root, _) = spawn_gltf_scene(&mut app, "gdquest_mannequin/mannequiny.glb");
    app.world_mut().entity_mut(root).insert(
        ChainsByName::default()
            .with(
                "hand.r",
                TwoBoneIk {
                    target: IkTarget::Position(handle),
                    pole: Some(IkPole::Local(Vec3::NEG_Z)),
                    ..default()
                },
            )
            .with(
                "Hand.L",
                TwoBoneIk {
                    target: IkTarget::Position(handle),
                    ..default()
                },
            ),
    );
    for _ in 0..3 {
        app.update();
    }
    let hand = find_named(&mut app, root, "hand.r").unwrap();
    let state = app
        .world()
        .get::<IkChainState>(hand)
        .expect("the chain is on hand.r");
    let reached = global_translation(&app, hand).distance(handle);
    let waiting = app.world().get::<ChainsByName>(root).unwrap();
    println!(
        "GDQuest hand.r by name: {:.2} mm from the handle (error() {:.2} mm); still waiting: {:?}",
        reached * 1e3,
        state.error() * 1e3,
        waiting.problem()
    );
    assert!(reached < 1e-3, "{reached}");
    assert_eq!(
        waiting.problem(),
        Some(IkProblem::BoneNotFound {
            name: "Hand.L".into(),
            nearest: vec!["hand.l".into(), "hand.r".into()],
        })
    );
}

/// `ChainsByName` on the KayKit mannequin (the chain on `wrist.r`, the end
/// of the arm's two long bones: its `hand.r` hangs below a wrist bone) and
/// on Quaternius' `Character.glb` (`Hand.R`, under an x100 armature): each
/// hand reaches a point at 80 % of its arm's reach, down and forward.
#[test]
fn kaykit_and_quaternius_hands_reach_with_chains_given_by_name() {
    let Some(dir) = shared_assets() else { return };
    for (file, end, upper) in [
        ("kaykit_mannequin/mannequin.glb", "wrist.r", "upperarm.r"),
        ("quaternius/Character.glb", "Hand.R", "UpperArm.R"),
    ] {
        let mut app = gltf_app(&dir, |_| {});
        let (root, _) = spawn_gltf_scene(&mut app, file);
        app.update();
        let [end_bone, shoulder] =
            [end, upper].map(|name| find_named(&mut app, root, name).unwrap());
        let elbow = app.world().get::<ChildOf>(end_bone).unwrap().parent();
        let at = |app: &App, entity| global_translation(app, entity);
        let reach = at(&app, shoulder).distance(at(&app, elbow))
            + at(&app, elbow).distance(at(&app, end_bone));
        let target = at(&app, shoulder) + Vec3::new(-0.3, -0.8, 0.5).normalize() * 0.8 * reach;
        app.world_mut()
            .entity_mut(root)
            .insert(ChainsByName::default().with(
                end,
                TwoBoneIk {
                    target: IkTarget::Position(target),
                    pole: Some(IkPole::Local(Vec3::NEG_Z)),
                    ..default()
                },
            ));
        for _ in 0..3 {
            app.update();
        }
        let state = app
            .world()
            .get::<IkChainState>(end_bone)
            .expect("the chain is on");
        let reached = at(&app, end_bone).distance(target);
        println!(
            "{file}: {end} by name reaches within {:.3} mm (arm reach {reach:.3}; error() {:.3} mm)",
            reached * 1e3,
            state.error() * 1e3
        );
        assert_eq!(state.problem(), None, "{file}");
        assert!(reached < 1e-3, "{file}: {reached}");
    }
}

/// The mistakes of the first hour on the KayKit mannequin: a `TwoBoneIk` on
/// the hips climbs out of the skeleton and is refused (it would turn the
/// whole character); one on `hand.r`, whose wrist sits between it and the
/// forearm, says how far short of its target it ends.
#[test]
fn kaykit_chain_mistakes_are_named() {
    let Some(dir) = shared_assets() else { return };
    let mut app = gltf_app(&dir, |_| {});
    let (root, _) = spawn_gltf_scene(&mut app, "kaykit_mannequin/mannequin.glb");
    let hips = find_named(&mut app, root, "hips").unwrap();
    let hand = find_named(&mut app, root, "hand.r").unwrap();
    let shoulder = find_named(&mut app, root, "upperarm.r").unwrap();
    app.update();
    let at = |app: &App, entity| global_translation(app, entity);
    // Below the shoulder at 0.9 of the arm's length: within the whole
    // arm's reach, beyond the forearm-to-hand chain's.
    let arm = at(&app, shoulder).distance(at(&app, hand));
    let target = at(&app, shoulder) - Vec3::Y * 0.9 * arm;
    app.world_mut().entity_mut(hips).insert(TwoBoneIk {
        target: IkTarget::Position(Vec3::new(0.5, 0.5, 0.5)),
        ..default()
    });
    app.world_mut().entity_mut(hand).insert(TwoBoneIk {
        target: IkTarget::Position(target),
        ..default()
    });
    let before = *app.world().get::<Transform>(root).unwrap();
    for _ in 0..3 {
        app.update();
    }
    let hips_problem = app.world().get::<IkChainState>(hips).unwrap().problem();
    let Some(IkProblem::NotABone(node)) = hips_problem else {
        panic!("{hips_problem:?}");
    };
    let hand_state = app.world().get::<IkChainState>(hand).unwrap();
    let Some(IkProblem::TargetOutOfReach {
        root: chain_root,
        distance,
        reach,
    }) = hand_state.problem()
    else {
        panic!("{:?}", hand_state.problem());
    };
    let chain_root_name = app.world().get::<Name>(chain_root).unwrap().to_string();
    let short = at(&app, hand).distance(target);
    println!(
        "KayKit: TwoBoneIk on hips refused at {:?}; on hand.r the chain starts at {chain_root_name:?}, target {distance:.4} away, reach {reach:.4}, ends {:.1} mm short (error() {:.1} mm)",
        app.world().get::<Name>(node).map(Name::as_str),
        short * 1e3,
        hand_state.error() * 1e3
    );
    assert_eq!(*app.world().get::<Transform>(root).unwrap(), before);
    assert_ne!(
        chain_root, shoulder,
        "the hand's chain starts below the shoulder"
    );
    assert!(
        (short - (distance - reach)).abs() < 1e-4,
        "{short} vs {}",
        distance - reach
    );
}

/// `PlantHumanoidFeet` on the GDQuest mannequin whose skin has one inverse
/// bind matrix that does not invert (zero): the rig is measured in the
/// bind pose all the same, its ankles level at 0.110. (Before, the one bad
/// matrix spoilt the fit of every frame the bind pose could be in, so the
/// skin was dropped and the rig measured in the default pose: ankles
/// 0.131 and 0.151 high.)
#[test]
fn a_skin_with_one_bad_bind_matrix_is_measured_in_its_bind_pose() {
    use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
    let Some(dir) = shared_assets() else { return };
    let mut app = gltf_app(&dir, |app| {
        app.insert_resource(HeightField::flat(0.0))
            .add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let (root, _) = spawn_gltf_scene(&mut app, "gdquest_mannequin/mannequiny.glb");
    // The skins' matrices, the last joint's of each made zero.
    let handles: Vec<_> = app
        .world_mut()
        .query::<&SkinnedMesh>()
        .iter(app.world())
        .map(|skin| skin.inverse_bindposes.clone())
        .collect();
    assert!(!handles.is_empty(), "GDQuest's skin");
    let mut assets = app
        .world_mut()
        .resource_mut::<Assets<SkinnedMeshInverseBindposes>>();
    for handle in handles {
        let mut matrices = assets.get(&handle).unwrap().to_vec();
        *matrices.last_mut().unwrap() = Mat4::ZERO;
        assets.insert(&handle, matrices.into()).unwrap();
    }
    app.world_mut()
        .entity_mut(root)
        .insert(PlantHumanoidFeet::default());
    app.update();
    let rig = app
        .world()
        .get::<FootPlanting>(root)
        .expect("a FootPlanting set up");
    let [left, right] = [0, 1].map(|leg| rig.legs[leg].foot_height.unwrap());
    println!("one bad bind matrix: ankles {left:.4} and {right:.4} high");
    assert!(
        (left - right).abs() < 1e-4,
        "ankles {left} and {right} high"
    );
    assert!((left - 0.110).abs() < 2e-3, "ankles {left} high");
}
