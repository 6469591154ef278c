use crate::problem::IkProblem;
use bevy::ecs::entity::Entity;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::{Res, SystemParam, SystemParamItem};
use bevy::math::{Vec2, Vec3};
use bevy::prelude::ReflectResource;
use std::sync::Arc;

/// `normal` facing `up`: ground is stood on from above, so a back face
/// (a mesh's other side, a custom ray cast's raw normal) counts facing up.
pub(crate) fn facing_up(normal: Vec3, up: Vec3) -> Vec3 {
    if normal.dot(up) < 0.0 {
        -normal
    } else {
        normal
    }
}

/// Where a ground ray hit.
#[derive(Clone, Copy, Debug, PartialEq, bevy::reflect::Reflect)]
pub struct GroundHit {
    /// The hit point, world space.
    pub point: Vec3,
    /// The ground's unit normal there.
    pub normal: Vec3,
    /// The entity hit, when the ground knows it (a mesh, a collider): a
    /// foot held on it ([`FootLocking`](super::FootLocking)) moves and
    /// turns with it (a moving platform, a ship's deck). `None`: the
    /// ground is fixed in the world.
    pub entity: Option<Entity>,
}

impl GroundHit {
    /// A hit on ground fixed in the world (no entity).
    pub fn new(point: Vec3, normal: Vec3) -> Self {
        Self {
            point,
            normal,
            entity: None,
        }
    }

    /// The same hit, on `entity` (whose motion a held foot follows).
    pub fn on(self, entity: Entity) -> Self {
        Self {
            entity: Some(entity),
            ..self
        }
    }
}

/// A way to find the ground below a point: Bevy's mesh ray cast, a physics
/// engine, a height map. A [`SystemParam`], so it can read any resource or
/// query it needs.
///
/// Plugging in a physics engine takes an impl like this (for avian3d 0.7,
/// the feature `avian` has it: `AvianGround`; Rapier's
/// `ReadRapierContext::cast_ray` is alike):
///
/// ```ignore
/// #[derive(SystemParam)]
/// struct PhysicsGround<'w, 's> {
///     spatial: SpatialQuery<'w, 's>,
/// }
///
/// impl GroundQuery for PhysicsGround<'static, 'static> {
///     fn cast_down(ground: &mut PhysicsGround, origin: Vec3, up: Vec3, max_distance: f32) -> Option<GroundHit> {
///         let hit = ground.spatial.cast_ray(origin, Dir3::new(-up).ok()?, max_distance, true, &default())?;
///         Some(GroundHit::new(origin - up * hit.distance, hit.normal).on(hit.entity))
///     }
/// }
///
/// app.add_plugins(FootPlantingPlugin::<PhysicsGround>::default());
/// ```
///
/// A ground that can answer rays through a shared borrow should also say
/// so with [`GroundQuery::shared`] (a [`SharedGround`]): its rays are then
/// cast on every compute thread, not one after another.
pub trait GroundQuery: SystemParam + 'static {
    /// The first ground along the ray from `origin` toward `-up` (unit),
    /// at most `max_distance` away.
    fn cast_down(
        ground: &mut SystemParamItem<'_, '_, Self>,
        origin: Vec3,
        up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit>;

    /// The ground as a [`SharedGround`], when it can answer rays through a
    /// shared borrow from several threads at once: then each rig's rays are
    /// cast by the thread that plans the rig, in one parallel pass over the
    /// rigs. `None`, the default, when a ray needs `&mut` (Bevy's mesh ray
    /// cast keeps buffers): the rays are then cast one after another,
    /// between two parallel passes.
    fn shared<'a>(_ground: &'a SystemParamItem<'_, '_, Self>) -> Option<&'a dyn SharedGround> {
        None
    }

    /// Why no ray can hit this ground this frame, if that is known (e.g.
    /// [`IkProblem::NoGroundEntity`]: nothing is marked [`Ground`]); a rig
    /// none of whose rays hit reports it. `None`, the default, when the
    /// ground is fine as far as it knows.
    fn problem(_ground: &SystemParamItem<'_, '_, Self>) -> Option<IkProblem> {
        None
    }
}

/// A ground that answers rays from several threads at once (see
/// [`GroundQuery::shared`]).
pub trait SharedGround: Sync {
    /// As [`GroundQuery::cast_down`].
    fn cast_down(&self, origin: Vec3, up: Vec3, max_distance: f32) -> Option<GroundHit>;
}

/// Ground given as a height function `y = h(x, z)`: procedural terrain,
/// height maps, and tests. Insert it as a resource and use
/// [`HeightFieldGround`].
#[derive(Resource, Clone, bevy::reflect::Reflect)]
#[reflect(opaque, Resource)]
pub struct HeightField {
    height: Arc<dyn Fn(Vec2) -> f32 + Send + Sync>,
    /// Step for the finite-difference normal, world units.
    pub normal_step: f32,
}

impl HeightField {
    /// Ground at height `height(Vec2::new(x, z))`.
    pub fn new(height: impl Fn(Vec2) -> f32 + Send + Sync + 'static) -> Self {
        Self {
            height: Arc::new(height),
            normal_step: 0.01,
        }
    }

    /// Flat ground at height `y`.
    pub fn flat(y: f32) -> Self {
        Self::new(move |_| y)
    }

    /// The ground height at `(x, z)`.
    pub fn height(&self, x: f32, z: f32) -> f32 {
        (self.height)(Vec2::new(x, z))
    }

    /// The heights on a square grid `size` wide about the origin, `cells`
    /// cells a side: `heights[i][j]` at `x = -size / 2 + size * i / cells`,
    /// `z` likewise by `j`. Rows run along X, as a physics engine's
    /// heightfield takes them (avian3d's
    /// `Collider::heightfield(heights, Vec3::new(size, 1.0, size))`).
    ///
    /// ```
    /// # use bevy_ik_rig::foot_planting::HeightField;
    /// let slope = HeightField::new(|p| 0.1 * p.x);
    /// let heights = slope.grid(2.0, 4);
    /// assert_eq!((heights.len(), heights[0].len()), (5, 5));
    /// assert_eq!(heights[4][0], 0.1);
    /// ```
    pub fn grid(&self, size: f32, cells: usize) -> Vec<Vec<f32>> {
        let at = |index: usize| -0.5 * size + size * index as f32 / cells.max(1) as f32;
        (0..=cells)
            .map(|row| {
                (0..=cells)
                    .map(|column| self.height(at(row), at(column)))
                    .collect()
            })
            .collect()
    }

    /// The ground's unit normal at `(x, z)`, by central differences (over
    /// `normal_step`, either sign); `Y` where the height is not finite.
    pub fn normal(&self, x: f32, z: f32) -> Vec3 {
        let e = self.normal_step.abs();
        let dx = self.height(x + e, z) - self.height(x - e, z);
        let dz = self.height(x, z + e) - self.height(x, z - e);
        Vec3::new(-dx, 2.0 * e, -dz)
            .try_normalize()
            .unwrap_or(Vec3::Y)
    }

    /// A vertical ray from `origin` down at most `max_distance` (the field
    /// is over world XZ, so `up` is taken to be +Y). A NaN or infinite
    /// height comes back as a hit at that height, so that foot planting
    /// reports it (and treats it as no ground) rather than missing it.
    pub fn cast_down(&self, origin: Vec3, max_distance: f32) -> Option<GroundHit> {
        let height = self.height(origin.x, origin.z);
        if !height.is_finite() {
            return Some(GroundHit::new(
                Vec3::new(origin.x, height, origin.z),
                Vec3::Y,
            ));
        }
        let drop = origin.y - height;
        (drop >= 0.0 && drop <= max_distance).then(|| {
            GroundHit::new(
                Vec3::new(origin.x, height, origin.z),
                self.normal(origin.x, origin.z),
            )
        })
    }
}

/// The [`GroundQuery`] over the [`HeightField`] resource (no resource: no
/// ground). The field is heights along +Y over world XZ: its rays go
/// straight down -Y whatever the rig's `up` (a rig with another `up`,
/// on a wall or a planet, needs a ground that casts along it, as
/// `MeshGround` and `AvianGround` do).
#[derive(SystemParam)]
pub struct HeightFieldGround<'w> {
    field: Option<Res<'w, HeightField>>,
}

impl GroundQuery for HeightFieldGround<'static> {
    fn cast_down(
        ground: &mut HeightFieldGround<'_>,
        origin: Vec3,
        _up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        ground.field.as_ref()?.cast_down(origin, max_distance)
    }

    fn problem(ground: &HeightFieldGround<'_>) -> Option<IkProblem> {
        ground
            .field
            .is_none()
            .then_some(IkProblem::GroundResourceMissing("HeightField"))
    }

    fn shared<'a>(ground: &'a HeightFieldGround<'_>) -> Option<&'a dyn SharedGround> {
        ground
            .field
            .as_deref()
            .map(|field| field as &dyn SharedGround)
    }
}

impl SharedGround for HeightField {
    fn cast_down(&self, origin: Vec3, _up: Vec3, max_distance: f32) -> Option<GroundHit> {
        HeightField::cast_down(self, origin, max_distance)
    }
}

/// Marks a mesh entity as ground for [`MeshGround`]. Requires `Visibility`
/// because the mesh ray cast only sees meshes with visibility components
/// (which headless apps, and glTF primitives without a renderer, lack).
#[cfg(feature = "mesh_ground")]
#[derive(bevy::ecs::component::Component, Clone, Copy, Debug, Default, bevy::reflect::Reflect)]
#[reflect(Component, Default)]
#[require(bevy::camera::visibility::Visibility)]
pub struct Ground;

#[cfg(feature = "mesh_ground")]
use bevy::prelude::{ReflectComponent, ReflectDefault};

/// The [`GroundQuery`] over Bevy's mesh ray cast: the ground is every mesh
/// (with its entity marked [`Ground`]), hit from above. Works without a
/// camera (ray casts ignore visibility). Needs each ground mesh in the main
/// world (`RenderAssetUsages::MAIN_WORLD`, the default) and its `Aabb`
/// (computed by Bevy's visibility systems, inserted by the glTF loader).
#[cfg(feature = "mesh_ground")]
#[derive(SystemParam)]
pub struct MeshGround<'w, 's> {
    // (Optional: an app without `Assets<Mesh>` is told so, not panicked.)
    ray_cast: Option<bevy::picking::mesh_picking::ray_cast::MeshRayCast<'w, 's>>,
    ground: bevy::ecs::system::Query<
        'w,
        's,
        &'static bevy::transform::components::GlobalTransform,
        bevy::ecs::query::With<Ground>,
    >,
}

/// Brings each [`Ground`] mesh's `GlobalTransform` to this frame's, from
/// the `Transform`s, before the feet are planted: Bevy's mesh ray cast
/// reads it, and transform propagation runs after the IK, so a platform
/// moved this frame would be hit where it was last frame (3.3 cm low on a
/// lift rising 2 m/s at 60 frames a second). A ground that did not move
/// is left as it is.
#[cfg(feature = "mesh_ground")]
pub(crate) fn bring_ground_transforms_up_to_date(
    mut grounds: bevy::ecs::system::Query<
        (Entity, &mut bevy::transform::components::GlobalTransform),
        bevy::ecs::query::With<Ground>,
    >,
    hierarchy: crate::hierarchy::IkHierarchy,
) {
    for (entity, mut global) in &mut grounds {
        let Some(pose) = hierarchy.world_pose(entity) else {
            continue;
        };
        let now = bevy::transform::components::GlobalTransform::from(pose.affine);
        if *global != now {
            *global = now;
        }
    }
}

/// The world normal of a mesh's surface from the one Bevy's mesh ray cast
/// gives (its local normal carried to the world like a vector: right under
/// a uniform scale, tilted under another, a hill scaled `(1, 2, 1)`
/// reading 10 degrees where it is 36): carried back, then out by the
/// inverse transpose, as normals go.
#[cfg(feature = "mesh_ground")]
fn normal_in_world(global: &bevy::transform::components::GlobalTransform, carried: Vec3) -> Vec3 {
    let linear = global.affine().matrix3;
    let lengths = Vec3::new(
        linear.x_axis.length_squared(),
        linear.y_axis.length_squared(),
        linear.z_axis.length_squared(),
    );
    if lengths.max_element() - lengths.min_element() <= 1e-5 * lengths.max_element() {
        return carried;
    }
    let inverse = linear.inverse();
    let normal = Vec3::from(inverse.transpose() * (inverse * bevy::math::Vec3A::from(carried)));
    normal.try_normalize().unwrap_or(carried)
}

#[cfg(feature = "mesh_ground")]
impl GroundQuery for MeshGround<'static, 'static> {
    fn cast_down(
        ground: &mut MeshGround<'_, '_>,
        origin: Vec3,
        up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        use bevy::math::{Dir3, Ray3d};
        use bevy::picking::mesh_picking::ray_cast::{MeshRayCastSettings, RayCastVisibility};
        let MeshGround { ray_cast, ground } = ground;
        let ray = Ray3d::new(origin, Dir3::new(-up).ok()?);
        let is_ground = |entity| ground.contains(entity);
        let settings = MeshRayCastSettings::default()
            .with_filter(&is_ground)
            .with_visibility(RayCastVisibility::Any)
            .always_early_exit();
        let (entity, hit) = ray_cast.as_mut()?.cast_ray(ray, &settings).first()?;
        let normal = match ground.get(*entity) {
            Ok(global) => normal_in_world(global, hit.normal),
            Err(_) => hit.normal,
        };
        (hit.distance <= max_distance).then(|| GroundHit {
            point: hit.point,
            normal: facing_up(normal, up),
            entity: Some(*entity),
        })
    }

    fn problem(ground: &MeshGround<'_, '_>) -> Option<IkProblem> {
        if ground.ray_cast.is_none() {
            return Some(IkProblem::GroundResourceMissing("Assets<Mesh>"));
        }
        ground
            .ground
            .is_empty()
            .then_some(IkProblem::NoGroundEntity)
    }
}
