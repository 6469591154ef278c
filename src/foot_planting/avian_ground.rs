//! [`AvianGround`]: foot planting on avian3d colliders (feature `avian`).

use avian3d::prelude::{Sensor, SpatialQuery, SpatialQueryFilter};
use bevy::ecs::query::With;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::{Query, Res, SystemParam};
use bevy::math::{Dir3, Vec3};
use bevy::prelude::{ReflectDefault, ReflectResource};
use bevy::reflect::Reflect;

use super::ground::{GroundHit, GroundQuery, SharedGround, facing_up};

/// Which colliders [`AvianGround`] stands feet on: avian's own
/// [`SpatialQueryFilter`] (collision layers, excluded entities). Without
/// this resource, every collider but a [`Sensor`] is ground.
///
/// ```
/// # use avian3d::prelude::{LayerMask, SpatialQueryFilter};
/// # use bevy_ik_rig::foot_planting::AvianGroundFilter;
/// // Feet stand only on colliders in layer 1 (terrain), not on the
/// // characters' own capsules in layer 2.
/// let filter = AvianGroundFilter(SpatialQueryFilter::from_mask(LayerMask(0b01)));
/// # assert_eq!(filter.0.mask, LayerMask(0b01));
/// ```
#[derive(Resource, Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Resource, Default)]
pub struct AvianGroundFilter(pub SpatialQueryFilter);

/// The [`GroundQuery`] over avian3d's [`SpatialQuery`]: the ground is every
/// collider the [`AvianGroundFilter`] lets through (a heightfield, a
/// trimesh of the level, a moving platform's box), hit from above, found
/// through avian's BVH rather than by walking triangles; a [`Sensor`] (a
/// trigger volume, which avian's ray casts hit like any collider) is not. Its rays are cast
/// from every compute thread at once ([`GroundQuery::shared`]). A hit names
/// its collider's entity, so a foot held on a moving platform rides it.
/// Its normal is the collider's face normal: on a trimesh of a smooth
/// shaded mesh, where `MeshGround` interpolates the vertex normals, the
/// soles tilt by the facets.
///
/// The colliders are where avian last put them: in avian's step (in
/// `FixedPostUpdate` by default), before foot planting runs in
/// `PostUpdate`. So a collider moved through its `Transform` in `Update`
/// (a tweened lift) is hit where it was before that move, a frame behind
/// the drawn one (soles 3.3 cm into a deck rising 2 m/s): move kinematic
/// ground by its `LinearVelocity` / `AngularVelocity` (avian then moves
/// collider and `Transform` together), or in `FixedUpdate`.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// use avian3d::prelude::PhysicsPlugins;
/// use bevy_ik_rig::foot_planting::AvianGround;
///
/// App::new().add_plugins((
///     DefaultPlugins,
///     PhysicsPlugins::default(),
///     IkPlugin,
///     FootPlantingPlugin::<AvianGround>::default(),
/// ));
/// ```
#[derive(SystemParam)]
pub struct AvianGround<'w, 's> {
    spatial: SpatialQuery<'w, 's>,
    filter: Option<Res<'w, AvianGroundFilter>>,
    sensors: Query<'w, 's, (), With<Sensor>>,
}

impl SharedGround for AvianGround<'_, '_> {
    fn cast_down(&self, origin: Vec3, up: Vec3, max_distance: f32) -> Option<GroundHit> {
        let down = Dir3::new(-up).ok()?;
        let filter = match &self.filter {
            Some(filter) => &filter.0,
            None => &SpatialQueryFilter::DEFAULT,
        };
        // Solid: a ray that starts inside a collider (the character's own
        // capsule, with no filter to leave it out; a slab overhead) stops
        // at once, which says so; the ray is cast again without that
        // collider, as the ground is below it. (Not solid, the ray would
        // leave the collider through its underside, and that, its normal
        // facing the ray, would count as ground: a foot beside the
        // capsule's axis stood on its bottom.)
        let not_a_sensor = |entity| !self.sensors.contains(entity);
        let cast = |from: Vec3, filter: &SpatialQueryFilter| {
            self.spatial
                .cast_ray_predicate(from, down, max_distance, true, filter, &not_a_sensor)
        };
        // Parry's heightfields let a ray straight down exactly along a grid
        // line through (dimforge/rapier#165: a foot at x = 0.5 on 5 cm
        // cells): a miss is tried once more a tenth of a millimetre aside.
        let cast_or_aside = |filter: &SpatialQueryFilter| {
            cast(origin, filter).or_else(|| {
                let (a, b) = up.any_orthonormal_pair();
                let aside = (a + b) * (1e-4 + 1e-6 * origin.abs().max_element());
                cast(origin + aside, filter)
            })
        };
        let mut hit = cast_or_aside(filter)?;
        if hit.distance <= 0.0 {
            // (Cold: a filter of its own only here.)
            let mut without = filter.clone();
            for _ in 0..4 {
                without.excluded_entities.insert(hit.entity);
                hit = cast_or_aside(&without)?;
                if hit.distance > 0.0 {
                    break;
                }
            }
            if hit.distance <= 0.0 {
                return None;
            }
        }
        let normal = facing_up(hit.normal, up);
        Some(GroundHit::new(origin + *down * hit.distance, normal).on(hit.entity))
    }
}

impl GroundQuery for AvianGround<'static, 'static> {
    fn cast_down(
        ground: &mut AvianGround<'_, '_>,
        origin: Vec3,
        up: Vec3,
        max_distance: f32,
    ) -> Option<GroundHit> {
        SharedGround::cast_down(&*ground, origin, up, max_distance)
    }

    fn shared<'a>(ground: &'a AvianGround<'_, '_>) -> Option<&'a dyn SharedGround> {
        Some(ground)
    }
}
