//! Keyframed bone curves for `AnimationClip`s: shared by the mannequin's
//! clips and retarget baking.

use bevy::animation::{
    AnimationClip, AnimationTargetId, animated_field,
    animation_curves::{AnimatableCurve, AnimatableKeyframeCurve, AnimatedField},
};
use bevy::transform::components::Transform;

/// Adds one bone's keyframes (`(time, local transform)`, times strictly
/// increasing) to `clip` as linear curves: its rotation, and its translation
/// when `with_translation` (the hips). Fewer than two keys add nothing.
pub(crate) fn add_bone_keys(
    clip: &mut AnimationClip,
    target: AnimationTargetId,
    keys: impl Iterator<Item = (f32, Transform)> + Clone,
    with_translation: bool,
) {
    let rotations = keys.clone().map(|(t, key)| (t, key.rotation));
    if let Ok(curve) = AnimatableKeyframeCurve::new(rotations) {
        clip.add_curve_to_target(
            target,
            AnimatableCurve::new(animated_field!(Transform::rotation), curve),
        );
    }
    if with_translation {
        let translations = keys.map(|(t, key)| (t, key.translation));
        if let Ok(curve) = AnimatableKeyframeCurve::new(translations) {
            clip.add_curve_to_target(
                target,
                AnimatableCurve::new(animated_field!(Transform::translation), curve),
            );
        }
    }
}
