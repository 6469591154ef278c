//! Foot planting: the feet of an animated character clamp to uneven
//! ground, the pelvis lowers so a foot on a lower step can reach, and soles
//! follow the slope.
//!
//! Put a [`FootPlanting`] on the character's root (the entity that stands on
//! the animation's floor), name its pelvis and legs, add
//! [`FootPlantingPlugin`] with a [`GroundQuery`]: `MeshGround` (Bevy's mesh
//! ray cast against meshes marked `Ground`, feature `mesh_ground`, on by
//! default), `AvianGround` (avian3d colliders, feature `avian`) and
//! [`HeightFieldGround`] (a height function) ship; another physics
//! engine's ray cast is a few lines, see [`GroundQuery`]. Each
//! frame, after animation and before transform propagation:
//!
//! 1. a ray is cast down through each animated ankle;
//! 2. the ground height under it, relative to the animation's floor (the
//!    root's height), is the foot's offset, clamped to the step limits and
//!    smoothed over time; with no hit it eases back to zero;
//! 3. the pelvis is lowered by the largest downward offset any foot needs
//!    (never raised, unless [`FootPlanting::raise_pelvis`]);
//! 4. each leg is solved with the analytic two-bone solver toward the
//!    animated ankle moved by its offset, the knee's pole taken from the
//!    animated knee (no knee flips);
//! 5. a foot in stance turns its sole to the ground normal, within
//!    [`FootPlanting::max_foot_tilt`]; a foot in swing (animated well above
//!    the floor) keeps its animated height above the ground and its rotation.

#[cfg(feature = "avian")]
mod avian_ground;
mod component;
mod ground;
mod plan;
mod plugin;
mod system;

#[cfg(feature = "avian")]
pub use avian_ground::{AvianGround, AvianGroundFilter};
pub use component::{
    BoneRef, FootControl, FootLocking, FootPlanting, FootPlantingLeg, FootPlantingState, LegReport,
    LockState,
};
#[cfg(feature = "mesh_ground")]
pub use ground::{Ground, MeshGround};
pub use ground::{GroundHit, GroundQuery, HeightField, HeightFieldGround, SharedGround};
pub use plugin::FootPlantingPlugin;
/// (For the panel's check that its ranges hold only valid settings.)
#[cfg(all(test, feature = "egui"))]
pub(crate) use system::invalid_setting;
