//! The schedule sets every IK feature runs in: the lowest room, so that
//! each feature's plugin can place its systems without knowing the others.

use bevy::app::{AnimationSystems, App, PostUpdate};
use bevy::ecs::schedule::{IntoScheduleConfigs, SystemSet};
use bevy::transform::TransformSystems;

/// The IK systems, in `PostUpdate`, after animation sampling
/// ([`AnimationSystems`]) and before transform propagation
/// ([`TransformSystems::Propagate`]): IK corrects the pose the animation
/// produced this frame, and propagation then carries it to
/// `GlobalTransform`. Order your own systems against these sets: one
/// ordered `.after(AnimationSystems).before(IkSystems::Retarget)` edits
/// the pose IK starts from (a procedural touch to the animation), one
/// ordered `.after(IkSystems::Solve)` edits IK's result (kept as the
/// bone's new pose). An edit made between the sets, of a bone IK has
/// written (while its chain is on, and after: the bone keeps its
/// [`PreIkPose`](crate::PreIkPose) record), counts as IK's and is undone
/// the next frame.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IkSystems {
    /// Retargets ([`Retarget`](crate::retarget::Retarget)): a source pose
    /// played on another skeleton, before anything corrects it.
    Retarget,
    /// Foot planting rigs ([`FootPlantingPlugin`](crate::foot_planting::FootPlantingPlugin)):
    /// pelvis and legs, before the chains so arms solve against the
    /// lowered body.
    FootPlanting,
    /// Aims [`AimIk`](crate::chains::AimIk) chains (heads, spines,
    /// weapons): after the feet are planted, before the other chains, so
    /// arms reach from the turned body.
    Aim,
    /// Solves [`CcdIk`](crate::chains::CcdIk) chains, then
    /// [`TwoBoneIk`](crate::chains::TwoBoneIk) chains (so a limb whose root
    /// hangs from a CCD spine solves against the spine's new pose).
    Solve,
}

/// Orders the [`IkSystems`] sets in `PostUpdate`, between animation and
/// transform propagation. Configuring them twice is harmless.
pub(crate) fn configure_ik_sets(app: &mut App) {
    app.configure_sets(
        PostUpdate,
        (
            IkSystems::Retarget,
            IkSystems::FootPlanting,
            IkSystems::Aim,
            IkSystems::Solve,
        )
            .chain()
            .after(AnimationSystems)
            .before(TransformSystems::Propagate),
    );
}
