//! `AvianGround` (feature `avian`): foot planting on avian3d 0.7 colliders
//! in a real, headless avian world (`PhysicsPlugins`). The same walks on the
//! same ground as `HeightFieldGround` and `MeshGround` must land the feet
//! where those do; a held foot rides a kinematic platform.
//!
//! `cargo test --features avian --test avian_ground`
#![cfg(feature = "avian")]

mod common;

use avian3d::prelude::*;
use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    AvianGround, AvianGroundFilter, FootPlantingPlugin, FootPlantingState, Ground, GroundQuery,
    HeightField, HeightFieldGround, LockState, MeshGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinSpec};
use common::*;

/// Rolling hills (as `tests/foot_locking.rs` walks on).
fn hills(p: Vec2) -> f32 {
    0.15 * (0.7 * p.x).sin() * (0.6 * p.y).cos() + 0.05 * (2.3 * p.x + 1.1 * p.y).sin()
}

/// Where the walks on the hills start.
const HILLS_START: Vec3 = Vec3::new(0.4, 0.0, -2.0);

/// `hills` as an avian heightfield collider, `size` metres square centred
/// on the origin, `cells` cells a side.
fn hills_collider(size: f32, cells: usize) -> Collider {
    let heights = HeightField::new(hills).grid(size, cells);
    Collider::heightfield(heights, Vec3::new(size, 1.0, size))
}

/// A headless app with avian's physics, foot planting on `G`.
fn physics_app<G: GroundQuery>(extend: impl FnOnce(&mut App)) -> App {
    headless_app_with(|app| {
        app.add_plugins((
            PhysicsPlugins::default(),
            FootPlantingPlugin::<G>::default(),
        ));
        extend(app);
    })
}

/// The mannequin walking at its clip's speed along +Z from `start` for
/// `frames` frames on the ground `app` has, its root at `height`, planted;
/// each frame's ankle positions and stances, and the share of the legs'
/// rays that hit.
fn walk(
    mut app: App,
    frames: usize,
    start: Vec3,
    height: impl Fn(Vec2) -> f32,
) -> (Vec<[(Vec3, f32); 2]>, f32) {
    let spec = MannequinSpec::standard();
    let speed = spec.walk_speed();
    let mannequin = mannequin_playing(
        &mut app,
        &spec,
        Transform::from_translation(start),
        spec.sample_walk(48),
    );
    app.world_mut()
        .entity_mut(mannequin.root)
        .insert(spec.foot_planting());
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    let (mut ankles, mut hits) = (Vec::new(), 0usize);
    for frame in 0..frames {
        let mut at = start + Vec3::Z * speed * frame as f32 * FRAME.as_secs_f32();
        at.y = height(Vec2::new(at.x, at.z));
        app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap()
            .translation = at;
        let state = next_rig_frame(&mut app, mannequin.root);
        assert_eq!(state.problem(), None);
        hits += state.legs().iter().filter(|leg| leg.hit.is_some()).count();
        let stance = [0, 1].map(|leg| state.legs()[leg].stance);
        ankles.push([0, 1].map(|leg| (global_translation(&app, feet[leg]), stance[leg])));
    }
    (ankles, hits as f32 / (2 * frames) as f32)
}

/// The largest distance between two runs' ankles, frame by frame.
fn largest_difference(a: &[[(Vec3, f32); 2]], b: &[[(Vec3, f32); 2]]) -> f32 {
    a.iter()
        .zip(b)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(a, b)| a.0.distance(b.0)))
        .fold(0.0, f32::max)
}

/// The worst height of a stance sole (its ankle less the mannequin's
/// ankle height) above or below `ground` under it.
fn worst_contact(run: &[[(Vec3, f32); 2]], mut ground: impl FnMut(Vec3) -> f32) -> f32 {
    let ankle_height = MannequinSpec::standard().ankle_height;
    run.iter()
        .flatten()
        .filter(|(_, stance)| *stance > 0.99)
        .map(|(ankle, _)| (ankle.y - ankle_height - ground(*ankle)).abs())
        .fold(0.0, f32::max)
}

/// The walk on rolling hills: planted through avian's ray cast against a
/// heightfield collider of the hills (5 cm cells) and through
/// `HeightFieldGround` on the hills' function, the ankles agree within
/// what the collider's flat triangles differ from the curved function.
/// The feet walk at x = 0.3 and 0.5, on the collider's grid lines, where
/// parry's heightfield lets a vertical ray through (dimforge/rapier#165;
/// `AvianGround` casts again beside it): every ray hits.
#[test]
fn a_heightfield_collider_plants_feet_as_the_height_field_does() {
    let frames = 180;
    let avian = physics_app::<AvianGround>(|app| {
        app.world_mut()
            .spawn((RigidBody::Static, hills_collider(16.0, 320)));
    });
    let (on_collider, hit_share) = walk(avian, frames, HILLS_START, hills);
    let field = physics_app::<HeightFieldGround>(|app| {
        app.insert_resource(HeightField::new(hills));
    });
    let (on_field, _) = walk(field, frames, HILLS_START, hills);
    let difference = largest_difference(&on_collider, &on_field);
    println!(
        "heightfield collider (5 cm cells) vs the height function: ankles at most {difference:.5} m apart over {frames} frames; {:.1} % of the rays hit",
        100.0 * hit_share
    );
    assert!(
        hit_share > 0.99,
        "only {hit_share} of the rays hit the collider"
    );
    assert!(difference < 1e-3, "the ankles differ by {difference} m");
}

/// `AvianGroundFilter`: feet stand on the colliders of the layers it lets
/// through, not on a box of another layer that covers the ground.
#[test]
fn the_filter_keeps_feet_off_other_layers() {
    let frames = 60;
    let flat = |_: Vec2| 0.0;
    let filtered = physics_app::<AvianGround>(|app| {
        app.insert_resource(AvianGroundFilter(SpatialQueryFilter::from_mask(LayerMask(
            0b01,
        ))));
        app.world_mut().spawn((
            RigidBody::Static,
            Collider::half_space(Vec3::Y),
            CollisionLayers::new(LayerMask(0b01), LayerMask::ALL),
        ));
        // A slab 20 cm up over everything, in layer 2 (a trigger volume,
        // the characters' own capsules).
        app.world_mut().spawn((
            RigidBody::Static,
            Collider::cuboid(20.0, 0.02, 20.0),
            Transform::from_xyz(0.0, 0.2, 0.0),
            CollisionLayers::new(LayerMask(0b10), LayerMask::ALL),
        ));
    });
    let (on_layer, hit_share) = walk(filtered, frames, Vec3::ZERO, flat);
    let field = physics_app::<HeightFieldGround>(|app| {
        app.insert_resource(HeightField::flat(0.0));
    });
    let (on_field, _) = walk(field, frames, Vec3::ZERO, flat);
    let difference = largest_difference(&on_layer, &on_field);
    println!(
        "layer filter: ankles at most {difference:.6} m from flat ground's, the slab 20 cm up ignored; {:.1} % of the rays hit",
        100.0 * hit_share
    );
    assert!(hit_share > 0.99);
    assert!(difference < 1e-4, "the ankles differ by {difference} m");
}

/// The walk on `terrain.glb`: its mesh as an avian trimesh collider, and
/// the same mesh marked `Ground` for Bevy's mesh ray cast. Ray by ray over
/// the terrain the two hit the same point; planted through either, the
/// ankles agree. Skipped without `../shared/assets`.
#[test]
fn a_trimesh_collider_plants_feet_as_the_mesh_ray_cast_does() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
    if !dir.join("terrain/terrain.glb").exists() {
        println!("skipping: ../shared/assets (third-party test assets) is not here");
        return;
    }
    let dir = dir.canonicalize().unwrap();
    // Both grounds in one app: the terrain's meshes, marked `Ground`, each
    // with a trimesh collider of the same triangles.
    let terrain_app = |plant_on_avian: bool| {
        let mut app = gltf_app(&dir, |app| {
            app.add_plugins(PhysicsPlugins::default());
            if plant_on_avian {
                app.add_plugins(FootPlantingPlugin::<AvianGround>::default());
            } else {
                app.add_plugins(FootPlantingPlugin::<MeshGround>::default());
            }
        });
        spawn_gltf_scene(&mut app, "terrain/terrain.glb");
        let mut meshes = app
            .world_mut()
            .query::<(Entity, &Mesh3d, &GlobalTransform)>();
        let found: Vec<(Entity, Handle<Mesh>, GlobalTransform)> = meshes
            .iter(app.world())
            .map(|(entity, mesh, at)| (entity, mesh.0.clone(), *at))
            .collect();
        assert!(!found.is_empty(), "terrain.glb has a mesh");
        for (entity, mesh, at) in found {
            let mesh = app.world().resource::<Assets<Mesh>>().get(&mesh).unwrap();
            let collider = trimesh_of(mesh);
            // The collider lives at the mesh's world pose (the scene root
            // and the mesh node at the origin here, so unscaled).
            assert!(at.compute_transform().scale.abs_diff_eq(Vec3::ONE, 1e-6));
            app.world_mut()
                .entity_mut(entity)
                .insert((Ground, RigidBody::Static, collider));
        }
        app.update();
        app
    };
    // Ray by ray: 2,000 rays down over the terrain's square.
    let mut app = terrain_app(true);
    let mut rng = Rng::new(7);
    let (mut compared, mut worst_point, mut worst_normal, mut disagree) = (0, 0.0f32, 0.0f32, 0);
    let mut grounds: bevy::ecs::system::SystemState<(AvianGround, MeshGround)> =
        bevy::ecs::system::SystemState::new(app.world_mut());
    for _ in 0..2000 {
        let origin = Vec3::new(rng.range(-4.9, 4.9), 3.0, rng.range(-4.9, 4.9));
        let (mut avian, mut mesh) = grounds.get_mut(app.world_mut()).unwrap();
        let by_avian = <AvianGround as GroundQuery>::cast_down(&mut avian, origin, Vec3::Y, 10.0);
        let by_mesh = <MeshGround as GroundQuery>::cast_down(&mut mesh, origin, Vec3::Y, 10.0);
        match (by_avian, by_mesh) {
            (Some(a), Some(m)) => {
                compared += 1;
                worst_point = worst_point.max(a.point.distance(m.point));
                worst_normal = worst_normal.max(a.normal.angle_between(m.normal));
                assert_eq!(a.entity, m.entity, "a ray hit another entity");
            }
            (None, None) => {}
            _ => disagree += 1,
        }
    }
    println!(
        "terrain.glb, 2000 rays: {compared} hit both, {disagree} hit only one; hit points at most {worst_point:.2e} m apart, normals {worst_normal:.2e} rad"
    );
    assert!(compared > 500, "only {compared} rays hit the terrain");
    assert!(
        disagree <= 2,
        "{disagree} rays hit one ground and not the other"
    );
    // (The normals differ: the collider's are the faces', the mesh ray
    // cast's interpolated from the vertices'.)
    assert!(worst_point < 1e-4, "hit points {worst_point} m apart");
    // Planted: the walk over the terrain through either ground (the root
    // kept at y = 0: the feet find the terrain's heights by themselves).
    let start = Vec3::new(-1.75, 0.0, -1.25);
    let level = |_: Vec2| 0.0;
    let (on_avian, avian_hits) = walk(terrain_app(true), 180, start, level);
    let (on_mesh, mesh_hits) = walk(terrain_app(false), 180, start, level);
    let mut mesh_height = |at: Vec3| {
        let (_, mut mesh) = grounds.get_mut(app.world_mut()).unwrap();
        let origin = at.with_y(3.0);
        <MeshGround as GroundQuery>::cast_down(&mut mesh, origin, Vec3::Y, 10.0)
            .map_or(f32::NAN, |hit| hit.point.y)
    };
    let contact_avian = worst_contact(&on_avian, &mut mesh_height);
    let contact_mesh = worst_contact(&on_mesh, &mut mesh_height);
    let difference = largest_difference(&on_avian, &on_mesh);
    let tolerance = 0.01 * MannequinSpec::standard().leg_length() / 0.9;
    println!(
        "terrain.glb walk, 180 frames: stance soles at worst {contact_avian:.4} m off the terrain planted through avian, {contact_mesh:.4} through the mesh ray cast (tolerance {tolerance:.4}); ankles at most {difference:.4} m apart (the soles tilt to face normals on avian, to smoothed normals on the mesh); rays hit {:.1} % / {:.1} %",
        100.0 * avian_hits,
        100.0 * mesh_hits
    );
    assert_eq!(avian_hits, mesh_hits);
    assert!(contact_avian <= tolerance && contact_mesh <= tolerance);
}

/// A mesh's triangles as a trimesh collider.
fn trimesh_of(mesh: &Mesh) -> Collider {
    let positions: Vec<Vec3> = mesh
        .attribute(Mesh::ATTRIBUTE_POSITION)
        .and_then(|positions| positions.as_float3())
        .expect("the mesh has positions")
        .iter()
        .map(|p| Vec3::from(*p))
        .collect();
    let indices: Vec<u32> = match mesh.indices() {
        Some(indices) => indices.iter().map(|i| i as u32).collect(),
        None => (0..positions.len() as u32).collect(),
    };
    let triangles = indices
        .chunks_exact(3)
        .map(|triangle| [triangle[0], triangle[1], triangle[2]])
        .collect();
    Collider::trimesh(positions, triangles)
}

/// A kinematic avian platform drifting sideways at 1 m/s under the walking
/// mannequin: the hits name the platform's collider, so held feet ride it
/// (they move with the deck, not over it).
#[test]
fn held_feet_ride_a_kinematic_platform() {
    let spec = MannequinSpec::standard();
    let leg = spec.leg_length();
    let speed = spec.walk_speed();
    let drift = Vec3::X;
    let mut app = physics_app::<AvianGround>(|_| {});
    let deck = app
        .world_mut()
        .spawn((
            RigidBody::Kinematic,
            Collider::cuboid(40.0, 0.2, 40.0),
            Transform::from_xyz(0.0, -0.1, 0.0),
            LinearVelocity(drift),
        ))
        .id();
    let (mannequin, feet) = mannequin_held_on_a_deck(&mut app, &spec);
    let dt = FRAME.as_secs_f32();
    let mut last: [Option<(Vec3, LockState)>; 2] = [None, None];
    let (mut slid, mut held_frames, mut on_deck_hits) = (0.0f32, 0usize, 0usize);
    for frame in 0..300 {
        app.update();
        // The character walks with the deck (as a controller standing on
        // it would carry it): where the deck is now, plus the walk.
        let deck_now = app.world().get::<Transform>(deck).unwrap().translation;
        app.world_mut()
            .get_mut::<Transform>(mannequin.root)
            .unwrap()
            .translation = deck_now.with_y(0.0) + Vec3::Z * speed * frame as f32 * dt;
        let state = app
            .world()
            .get::<FootPlantingState>(mannequin.root)
            .unwrap();
        assert_eq!(state.problem(), None);
        on_deck_hits += state
            .legs()
            .iter()
            .filter(|leg| leg.hit.and_then(|hit| hit.entity) == Some(deck))
            .count();
        let locks: Vec<LockState> = state.legs().iter().map(|leg| leg.lock).collect();
        for side in 0..2 {
            let on_deck = global_translation(&app, feet[side]) - deck_now;
            if frame >= 60
                && let Some((before, lock_before)) = last[side]
                && lock_before == LockState::Held
                && locks[side] == LockState::Held
            {
                slid += Vec2::new(on_deck.x - before.x, on_deck.z - before.z).length();
                held_frames += 1;
            }
            last[side] = Some((on_deck, locks[side]));
        }
    }
    let deck_moved = app.world().get::<Transform>(deck).unwrap().translation.x;
    let per_second = slid / leg / (held_frames.max(1) as f32 * dt);
    println!(
        "kinematic platform (avian, 1 m/s, moved {deck_moved:.2} m): held feet slide over the deck {per_second:.5} legs/s over {held_frames} held foot-frames; {on_deck_hits} hits named the deck"
    );
    assert!(deck_moved > 3.0, "the platform did not move: {deck_moved}");
    assert!(held_frames > 100, "feet held only {held_frames} frames");
    assert!(on_deck_hits > 500);
    assert!(
        per_second < 0.02,
        "held feet slid {per_second} legs/s over the deck"
    );
}

/// A ray that starts inside a collider (the character's own capsule, with
/// no filter to leave it out; a slab overhead) leaves it through its
/// underside: that is not ground, and the ray goes on to the floor below,
/// as `MeshGround`'s does. Before, the underside counted as ground facing
/// up: a foot beside the capsule's axis stood on its bottom, tilted, and
/// a held foot rode the character.
#[test]
fn the_underside_of_a_collider_the_ray_starts_in_is_not_ground() {
    let (mut app, floor) = on_a_floor();
    app.world_mut().spawn((
        RigidBody::Static,
        Collider::capsule(0.35, 1.0),
        Transform::from_xyz(0.0, 0.9, 0.0),
    ));
    app.world_mut().spawn((
        RigidBody::Static,
        Collider::cuboid(2.0, 0.2, 2.0),
        Transform::from_xyz(5.0, 0.5, 0.0),
    ));
    for origin in [Vec3::new(0.2, 0.54, 0.0), Vec3::new(5.0, 0.5, 0.0)] {
        let hit = ground_under(&mut app, origin);
        assert_eq!(hit.entity, Some(floor), "from {origin}: {hit:?}");
        assert!(hit.point.y.abs() < 1e-4, "from {origin}: {hit:?}");
        assert!(
            hit.normal.abs_diff_eq(Vec3::Y, 1e-5),
            "from {origin}: {hit:?}"
        );
    }
}

/// An app with foot planting on avian colliders, and a floor (its top at
/// 0, 10 m square).
fn on_a_floor() -> (App, Entity) {
    let mut app = physics_app::<AvianGround>(|_| {});
    let floor = app
        .world_mut()
        .spawn((
            RigidBody::Static,
            Collider::cuboid(10.0, 1.0, 10.0),
            Transform::from_xyz(0.0, -0.5, 0.0),
        ))
        .id();
    (app, floor)
}

/// What `AvianGround` finds straight down from `origin` (2 m at most),
/// once avian has put the colliders `app` spawned in its trees.
fn ground_under(app: &mut App, origin: Vec3) -> bevy_ik_rig::foot_planting::GroundHit {
    app.update();
    app.update();
    let mut ground: bevy::ecs::system::SystemState<AvianGround> =
        bevy::ecs::system::SystemState::new(app.world_mut());
    let mut avian = ground.get_mut(app.world_mut()).unwrap();
    <AvianGround as GroundQuery>::cast_down(&mut avian, origin, Vec3::Y, 2.0)
        .unwrap_or_else(|| panic!("no ground under {origin}"))
}

/// A sensor (a trigger volume: shallow water, a pick-up's radius) over
/// the floor is not ground: the ray passes through it. Before, avian's
/// ray cast hit sensors as any collider, and the feet stood on the
/// water's surface, with no problem said.
#[test]
fn a_sensor_is_not_ground() {
    let (mut app, floor) = on_a_floor();
    app.world_mut().spawn((
        RigidBody::Static,
        Collider::cuboid(4.0, 0.3, 4.0),
        Transform::from_xyz(0.0, 0.15, 0.0),
        Sensor,
    ));
    let hit = ground_under(&mut app, Vec3::new(0.2, 0.54, 0.0));
    assert_eq!(hit.entity, Some(floor), "{hit:?}");
    assert!(hit.point.y.abs() < 1e-4, "{hit:?}");
}
