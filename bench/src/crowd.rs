//! The crowd: N of the project's mannequins, each walking in place with an
//! `AnimationPlayer`, both feet planted on hilly height-field ground and a
//! CCD arm reaching for a moving target (and, in [`crowd_run_with`] with
//! `heads`, chest, neck and head looking at a target flying over the
//! crowd). Measures, per frame, the time in the IK systems against the
//! time Bevy spends sampling the animation of the same characters, and
//! heap allocations inside the IK systems. [`CrowdOptions`] also let the
//! roots walk with their feet held ([`FootLocking`]) and stand the feet on
//! meshes or avian3d colliders of the same hills instead of the height
//! function.

use avian3d::prelude::{Collider, PhysicsPlugins, RigidBody};
use bevy::animation::{AnimationPlayer, graph::AnimationGraph, graph::AnimationGraphHandle};
use bevy::app::{
    AnimationSystems, TaskPoolOptions, TaskPoolPlugin, TaskPoolThreadAssignmentPolicy,
};
use bevy::asset::RenderAssetUsages;
use bevy::camera::primitives::MeshAabb;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy::transform::TransformSystems;
use bevy_ik_rig::IkTimings;
use bevy_ik_rig::foot_planting::{
    AvianGround, FootLocking, FootPlantingPlugin, Ground, HeightField, HeightFieldGround,
    LockState, MeshGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
use bevy_ik_rig::prelude::*;
use std::time::{Duration, Instant};

use crate::Rng;
use crate::alloc::allocations;

/// What a crowd run measured, per frame (means over the measured frames).
#[derive(Clone, Copy, Debug, Default)]
pub struct CrowdFigures {
    pub characters: usize,
    pub threads: usize,
    /// Span of Bevy's `AnimationSystems`, ms.
    pub animation_ms: f64,
    /// Time in the IK systems (`IkTimings::total`), ms.
    pub ik_ms: f64,
    /// Of which foot planting (`IkTimings::foot_planting`) and the arms'
    /// chains (`IkTimings::solve`), ms.
    pub foot_planting_ms: f64,
    pub arm_ms: f64,
    /// Of which the heads' aim chains (`IkTimings::aim`), ms.
    pub aim_ms: f64,
    /// Whole `App::update`, ms.
    pub frame_ms: f64,
    /// Heap allocations between the end of animation and the end of the
    /// IK systems.
    pub ik_allocations: f64,
    /// Heap allocations in the whole frame.
    pub frame_allocations: f64,
    /// Worst planted-ankle and arm errors in the last frame, m.
    pub worst_leg_error: f32,
    pub worst_arm_error: f32,
    /// CCD sweeps the arms used in the last frame, on average.
    pub mean_arm_sweeps: f64,
    /// Heads: the worst aim miss in the last frame of those on target
    /// (not clamped), m, and the share on target.
    pub worst_aim_error: f32,
    pub aims_on_target: f64,
    /// Ground rays cast per frame (one per leg), and the share that hit.
    pub rays: usize,
    pub ray_hits: f64,
    /// Locking: the share of legs held in the last frame.
    pub feet_held: f64,
}

/// What the crowd's characters do besides walking, planting two feet and
/// reaching with one arm, and what they stand on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CrowdOptions {
    /// Chest, neck and head look at a target flying over the crowd.
    pub heads: bool,
    /// With `heads`: the head alone looks (a one-joint `AimIk`, aimed
    /// eight at a time in SIMD lanes), chest and neck stay as animated.
    pub head_only: bool,
    /// The roots walk forward at the clip's speed (not in place) and the
    /// stance feet are held where they touch down ([`FootLocking::on`]).
    pub locking: bool,
    /// What the feet's rays hit.
    pub ground: CrowdGround,
}

/// The ground under the crowd: always the same hills, through one of the
/// ground queries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CrowdGround {
    /// [`HeightFieldGround`]: the hills' function evaluated under each ray.
    #[default]
    HeightFunction,
    /// [`MeshGround`]: the hills as meshes marked [`Ground`], tiles of
    /// [`TILE_SIZE`] with [`CELL_SIZE`] cells, through Bevy's mesh ray cast.
    Mesh,
    /// [`AvianGround`]: one avian3d heightfield collider of the hills (the
    /// same cells).
    AvianHeightfield,
    /// [`AvianGround`]: avian3d trimesh colliders of the same tiles as
    /// [`CrowdGround::Mesh`].
    AvianTrimesh,
}

/// Side of a ground tile (a mesh or trimesh collider), m.
pub const TILE_SIZE: f32 = 4.0;
/// Side of a ground cell (two triangles), m.
pub const CELL_SIZE: f32 = 0.1;

impl CrowdGround {
    /// Every ground, in the order `compare` shows them.
    pub const ALL: [CrowdGround; 4] = [
        CrowdGround::HeightFunction,
        CrowdGround::Mesh,
        CrowdGround::AvianHeightfield,
        CrowdGround::AvianTrimesh,
    ];

    /// The name on the command line (`ground=NAME`).
    pub fn name(self) -> &'static str {
        match self {
            CrowdGround::HeightFunction => "height-function",
            CrowdGround::Mesh => "mesh",
            CrowdGround::AvianHeightfield => "avian-heightfield",
            CrowdGround::AvianTrimesh => "avian-trimesh",
        }
    }

    /// What the table calls it.
    pub fn description(self) -> &'static str {
        match self {
            CrowdGround::HeightFunction => "`HeightFieldGround` (the hills' function)",
            CrowdGround::Mesh => "`MeshGround` (Bevy's mesh ray cast, 4 m mesh tiles)",
            CrowdGround::AvianHeightfield => "`AvianGround`, one heightfield collider",
            CrowdGround::AvianTrimesh => "`AvianGround`, trimesh colliders of the 4 m tiles",
        }
    }
}

impl CrowdOptions {
    /// The options as a crowd child process's extra arguments.
    pub fn args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if self.heads {
            args.push("heads".to_string());
        }
        if self.head_only {
            args.push("head-only".to_string());
        }
        if self.locking {
            args.push("locking".to_string());
        }
        args.push(format!("ground={}", self.ground.name()));
        args
    }

    /// The options from a crowd child process's extra arguments (unknown
    /// ones are an error).
    pub fn from_args(args: &[String]) -> Result<Self, String> {
        let mut options = CrowdOptions::default();
        for arg in args {
            match arg.as_str() {
                "heads" => options.heads = true,
                "head-only" => options.head_only = true,
                "locking" => options.locking = true,
                _ => {
                    options.ground = arg
                        .strip_prefix("ground=")
                        .and_then(|name| {
                            CrowdGround::ALL
                                .into_iter()
                                .find(|ground| ground.name() == name)
                        })
                        .ok_or_else(|| format!("unknown crowd option {arg:?}"))?;
                }
            }
        }
        Ok(options)
    }
}

/// The target the heads look at: it flies a circle over the crowd.
#[derive(Component)]
struct HeadTarget {
    centre: Vec3,
    radius: f32,
}

#[derive(Resource, Default)]
struct Clocks {
    animation_started: Option<Instant>,
    animation: Duration,
    allocations_after_animation: u64,
    ik_allocations: u64,
}

#[derive(Component)]
struct ArmTarget {
    around: Vec3,
    phase: f32,
}

/// Task pools with exactly `threads` compute threads (Bevy's own split of
/// a thread count gives one each to I/O and async compute first, which on
/// two threads leaves compute, and so every `par_iter`, a single thread).
pub fn compute_threads(threads: usize) -> TaskPoolOptions {
    let one = |policy: TaskPoolThreadAssignmentPolicy| TaskPoolThreadAssignmentPolicy {
        min_threads: 1,
        max_threads: 1,
        ..policy
    };
    let defaults = TaskPoolOptions::default();
    TaskPoolOptions {
        min_total_threads: threads + 2,
        max_total_threads: threads + 2,
        io: one(defaults.io),
        async_compute: one(defaults.async_compute),
        compute: TaskPoolThreadAssignmentPolicy {
            min_threads: threads,
            max_threads: threads,
            ..defaults.compute
        },
    }
}

/// Rolling hills, up to about 20 cm.
fn hills(p: Vec2) -> f32 {
    0.15 * (0.7 * p.x).sin() * (0.6 * p.y).cos() + 0.05 * (2.3 * p.x + 1.1 * p.y).sin()
}

/// Runs `characters` mannequins on `threads` threads.
pub fn crowd_run(characters: usize, threads: usize, warmup: usize, frames: usize) -> CrowdFigures {
    crowd_run_with(characters, threads, warmup, frames, CrowdOptions::default())
}

/// [`crowd_run`] with `options`.
pub fn crowd_run_with(
    characters: usize,
    threads: usize,
    warmup: usize,
    frames: usize,
    options: CrowdOptions,
) -> CrowdFigures {
    let CrowdOptions {
        heads,
        head_only,
        locking,
        ground,
    } = options;
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins.set(TaskPoolPlugin {
            task_pool_options: compute_threads(threads),
        }),
        TransformPlugin,
        AssetPlugin::default(),
        bevy::animation::AnimationPlugin,
        IkPlugin,
    ));
    match ground {
        CrowdGround::HeightFunction => {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
        }
        CrowdGround::Mesh => {
            app.add_plugins((
                bevy::mesh::MeshPlugin,
                FootPlantingPlugin::<MeshGround>::default(),
            ));
        }
        CrowdGround::AvianHeightfield | CrowdGround::AvianTrimesh => {
            app.add_plugins((
                PhysicsPlugins::default(),
                FootPlantingPlugin::<AvianGround>::default(),
            ));
        }
    }
    if threads == 1 {
        crate::peer::single_threaded(&mut app);
    }
    app.insert_resource(HeightField::new(hills))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 60.0,
        )))
        .init_resource::<Clocks>()
        .add_systems(Update, (move_arm_targets, move_head_target, walk_roots))
        .add_systems(
            PostUpdate,
            (
                start_animation_clock.before(AnimationSystems),
                stop_animation_clock
                    .after(AnimationSystems)
                    .before(IkSystems::Retarget),
                count_ik_allocations
                    .after(IkSystems::Solve)
                    .before(TransformSystems::Propagate),
            ),
        );

    let spec = MannequinSpec::standard();
    let walk = spec.animation_clip(&spec.sample_walk(48));
    let world = app.world_mut();
    let walk = world.resource_mut::<Assets<AnimationClip>>().add(walk);
    let (graph, node) = AnimationGraph::from_clip(walk);
    let graph = world.resource_mut::<Assets<AnimationGraph>>().add(graph);
    let mut rng = Rng::new(7);
    let columns = (characters as f32).sqrt().ceil() as usize;
    let side = columns as f32 * 1.2;
    // The ground reaches 2 m past the crowd (and past where walking roots
    // get to in a long run).
    let walk_speed = spec.walk_speed();
    let walked = if locking {
        walk_speed * (warmup + frames) as f32 / 60.0
    } else {
        0.0
    };
    spawn_ground(world, ground, side + walked);
    let head_target = heads.then(|| {
        world
            .spawn((
                Transform::from_xyz(0.5 * side, 2.5, 0.5 * side),
                HeadTarget {
                    centre: Vec3::new(0.5 * side, 2.5, 0.5 * side),
                    radius: 0.3 * side + 1.0,
                },
            ))
            .id()
    });
    for index in 0..characters {
        let (x, z) = (
            (index % columns) as f32 * 1.2,
            (index / columns) as f32 * 1.2,
        );
        let at = Transform::from_xyz(x, hills(Vec2::new(x, z)), z);
        let mannequin = spawn_mannequin(world, &spec, at, &[]);
        let root = mannequin.root;
        let mut planting = spec.foot_planting();
        // (On by default; off unless asked, so the rows without it stay
        // what they measured.)
        planting.locking = FootLocking::off(spec.leg_length());
        if locking {
            planting.locking = FootLocking::on(spec.leg_length());
            world.entity_mut(root).insert(Walker {
                start: at.translation,
                speed: walk_speed,
            });
        }
        world
            .entity_mut(root)
            .insert((AnimationGraphHandle(graph.clone()), planting));
        world
            .get_mut::<AnimationPlayer>(root)
            .unwrap()
            .play(node)
            .repeat()
            .seek_to(rng.range(0.0, 1.0));
        let around = Vec3::new(-0.35, 1.25, 0.3);
        let target = world
            .spawn((
                Transform::from_translation(around),
                ArmTarget {
                    around,
                    phase: rng.range(0.0, 6.0),
                },
                ChildOf(root),
            ))
            .id();
        world.entity_mut(mannequin.get(Bone::HandR)).insert(CcdIk {
            target: target.into(),
            chain_length: 3,
            iterations: 10,
            tolerance: 1e-3,
            ..default()
        });
        if let Some(head_target) = head_target {
            world.entity_mut(mannequin.get(Bone::Head)).insert(AimIk {
                target: head_target.into(),
                chain_length: if head_only { 1 } else { 3 },
                axis: AimAxis {
                    forward: Vec3::Z,
                    up: Vec3::Y,
                    offset: Vec3::new(0.0, 0.09, 0.1),
                },
                clamp: AimClamp::cone(80f32.to_radians()),
                world_up: Some(Vec3::Y),
                max_speed: 300f32.to_radians(),
                ..default()
            });
        }
    }
    app.finish();
    app.cleanup();

    let mut figures = CrowdFigures {
        characters,
        threads,
        ..default()
    };
    for frame in 0..warmup + frames {
        let allocations_before = allocations();
        let started = Instant::now();
        app.update();
        let spent = started.elapsed();
        if frame >= warmup {
            figures.frame_ms += spent.as_secs_f64() * 1e3;
            figures.frame_allocations += (allocations() - allocations_before) as f64;
            let world = app.world_mut();
            let ik = *world.resource::<IkTimings>();
            figures.ik_ms += ik.total().as_secs_f64() * 1e3;
            figures.foot_planting_ms += ik.foot_planting.as_secs_f64() * 1e3;
            figures.arm_ms += ik.solve.as_secs_f64() * 1e3;
            figures.aim_ms += ik.aim.as_secs_f64() * 1e3;
            let mut clocks = world.resource_mut::<Clocks>();
            figures.animation_ms += clocks.animation.as_secs_f64() * 1e3;
            figures.ik_allocations += clocks.ik_allocations as f64;
            clocks.animation = Duration::ZERO;
        }
    }
    let frames = frames as f64;
    figures.frame_ms /= frames;
    figures.frame_allocations /= frames;
    figures.ik_ms /= frames;
    figures.foot_planting_ms /= frames;
    figures.arm_ms /= frames;
    figures.aim_ms /= frames;
    figures.animation_ms /= frames;
    figures.ik_allocations /= frames;

    let world = app.world_mut();
    let mut legs = world.query::<&bevy_ik_rig::foot_planting::FootPlantingState>();
    figures.worst_leg_error = legs
        .iter(world)
        .flat_map(|state| state.legs().iter().map(|leg| leg.error))
        .fold(0.0, f32::max);
    let last_legs: Vec<_> = legs
        .iter(world)
        .flat_map(|state| state.legs().iter().map(|leg| (leg.hit.is_some(), leg.lock)))
        .collect();
    figures.rays = last_legs.len();
    let share = |count: usize| count as f64 / last_legs.len().max(1) as f64;
    figures.ray_hits = share(last_legs.iter().filter(|(hit, _)| *hit).count());
    figures.feet_held = share(
        last_legs
            .iter()
            .filter(|(_, lock)| matches!(lock, LockState::Held))
            .count(),
    );
    let mut arms = world.query_filtered::<&IkChainState, With<CcdIk>>();
    figures.worst_arm_error = arms
        .iter(world)
        .map(IkChainState::error)
        .fold(0.0, f32::max);
    figures.mean_arm_sweeps = arms
        .iter(world)
        .map(|arm| arm.iterations() as f64)
        .sum::<f64>()
        / characters.max(1) as f64;
    let mut aims = world.query_filtered::<&IkChainState, With<AimIk>>();
    let on_target: Vec<f32> = aims
        .iter(world)
        .filter(|aim| !aim.aim_clamped())
        .map(IkChainState::error)
        .collect();
    figures.worst_aim_error = on_target.iter().copied().fold(0.0, f32::max);
    figures.aims_on_target = on_target.len() as f64 / characters.max(1) as f64;
    figures
}

fn start_animation_clock(mut clocks: ResMut<Clocks>) {
    clocks.animation_started = Some(Instant::now());
}

fn stop_animation_clock(mut clocks: ResMut<Clocks>) {
    if let Some(started) = clocks.animation_started.take() {
        clocks.animation += started.elapsed();
    }
    clocks.allocations_after_animation = allocations();
}

fn count_ik_allocations(mut clocks: ResMut<Clocks>) {
    clocks.ik_allocations = allocations() - clocks.allocations_after_animation;
}

/// A root that walks along +Z at its clip's speed, over the hills.
#[derive(Component)]
struct Walker {
    start: Vec3,
    speed: f32,
}

fn walk_roots(time: Res<Time>, mut roots: Query<(&mut Transform, &Walker)>) {
    let t = time.elapsed_secs();
    for (mut transform, walker) in &mut roots {
        let at = walker.start + Vec3::Z * walker.speed * t;
        transform.translation = at.with_y(hills(at.xz()));
    }
}

/// The hills under the crowd, from `-2` to `extent + 2` m in X and Z, as
/// `ground` needs them (the height function is a resource already).
fn spawn_ground(world: &mut World, ground: CrowdGround, extent: f32) {
    let tiles = ((extent + 4.0) / TILE_SIZE).ceil() as usize;
    let cells = (TILE_SIZE / CELL_SIZE).round() as usize;
    let corner = |tile: usize| -2.0 + tile as f32 * TILE_SIZE;
    match ground {
        CrowdGround::HeightFunction => {}
        CrowdGround::AvianHeightfield => {
            // One collider over the whole square, centred on its middle.
            let size = tiles as f32 * TILE_SIZE;
            let middle = corner(0) + 0.5 * size;
            let heights = (0..=tiles * cells)
                .map(|row| {
                    (0..=tiles * cells)
                        .map(|column| {
                            hills(Vec2::new(
                                corner(0) + row as f32 * CELL_SIZE,
                                corner(0) + column as f32 * CELL_SIZE,
                            ))
                        })
                        .collect()
                })
                .collect();
            world.spawn((
                RigidBody::Static,
                Collider::heightfield(heights, Vec3::new(size, 1.0, size)),
                Transform::from_xyz(middle, 0.0, middle),
            ));
        }
        CrowdGround::Mesh | CrowdGround::AvianTrimesh => {
            let field = HeightField::new(hills);
            for (i, j) in (0..tiles).flat_map(|i| (0..tiles).map(move |j| (i, j))) {
                let (positions, triangles) = hills_tile(Vec2::new(corner(i), corner(j)), cells);
                if ground == CrowdGround::AvianTrimesh {
                    world.spawn((RigidBody::Static, Collider::trimesh(positions, triangles)));
                    continue;
                }
                let normals: Vec<Vec3> = positions.iter().map(|p| field.normal(p.x, p.z)).collect();
                let mesh = Mesh::new(
                    PrimitiveTopology::TriangleList,
                    RenderAssetUsages::MAIN_WORLD,
                )
                .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
                .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
                .with_inserted_indices(Indices::U32(triangles.concat()));
                let aabb = mesh.compute_aabb().expect("the tile has positions");
                let mesh = world.resource_mut::<Assets<Mesh>>().add(mesh);
                world.spawn((Mesh3d(mesh), aabb, Transform::IDENTITY, Ground));
            }
        }
    }
}

/// A square tile of the hills with its corner at `corner` (X, Z), `cells`
/// cells of [`CELL_SIZE`] a side: its vertices and its triangles, wound
/// counter-clockwise seen from above.
fn hills_tile(corner: Vec2, cells: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let row = cells + 1;
    let positions = (0..row)
        .flat_map(|i| (0..row).map(move |j| (i, j)))
        .map(|(i, j)| {
            let p = corner + CELL_SIZE * Vec2::new(i as f32, j as f32);
            Vec3::new(p.x, hills(p), p.y)
        })
        .collect();
    let index = |i: usize, j: usize| (i * row + j) as u32;
    let triangles = (0..cells)
        .flat_map(|i| (0..cells).map(move |j| (i, j)))
        .flat_map(|(i, j)| {
            [
                [index(i, j), index(i, j + 1), index(i + 1, j)],
                [index(i + 1, j), index(i, j + 1), index(i + 1, j + 1)],
            ]
        })
        .collect();
    (positions, triangles)
}

/// The arm targets circle in front of each character's chest.
fn move_arm_targets(time: Res<Time>, mut targets: Query<(&mut Transform, &ArmTarget)>) {
    let t = time.elapsed_secs();
    for (mut transform, target) in &mut targets {
        let angle = t * 1.7 + target.phase;
        transform.translation =
            target.around + Vec3::new(0.12 * angle.cos(), 0.1 * angle.sin(), 0.08 * angle.sin());
    }
}

/// The heads' target flies a circle over the crowd, bobbing.
fn move_head_target(time: Res<Time>, mut targets: Query<(&mut Transform, &HeadTarget)>) {
    let t = time.elapsed_secs() * 0.5;
    for (mut transform, target) in &mut targets {
        transform.translation = target.centre
            + Vec3::new(
                target.radius * t.cos(),
                0.8 * (1.3 * t).sin(),
                target.radius * t.sin(),
            );
    }
}
