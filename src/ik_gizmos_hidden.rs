use bevy::ecs::component::Component;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;

/// Leaves the rigs on one entity out of the debug gizmos (feature
/// `debug`): put it on a chain's end joint, a
/// [`FootPlanting`](crate::foot_planting::FootPlanting) root or a
/// [`Retarget`](crate::retarget::Retarget) target. The tuning panel's
/// per-rig "gizmos" box adds and removes it, so on a root that carries
/// both a retarget and a foot-planting rig (or an end joint that ends
/// two chains) the box hides or shows both of them.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default)]
pub struct IkGizmosHidden;
