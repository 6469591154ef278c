use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::system::{Commands, Query, ResMut, SystemParam};
use bevy::reflect::PartialReflect;
use bevy::reflect::structs::Struct;

use super::model::*;
use crate::chains::{AimIk, CcdIk, IkJointLimit, TwoBoneIk};
use crate::foot_planting::FootPlanting;
use crate::ik_gizmos_hidden::IkGizmosHidden;
use crate::retarget::Retarget;
use crate::solvers::JointLimit;

/// The settings of the solver a chain was switched away from, so that
/// switching back restores its pole, hinge axis, iterations and so on.
#[derive(Component, Clone, Debug, Default)]
pub(super) struct SolverStash {
    two_bone: Option<TwoBoneIk>,
    ccd: Option<CcdIk>,
}

/// Writes each edited rig's settings to its components.
pub(super) fn apply_inspector_edits(
    mut inspector: ResMut<IkInspector>,
    mut chains: ChainWriter,
    mut aims: Query<&mut AimIk>,
    mut feet: Query<&mut FootPlanting>,
    mut retargets: Query<&mut Retarget>,
) {
    for rig in &mut inspector.rigs {
        if !rig.is_edited() {
            continue;
        }
        let entity = rig.entity;
        let (applied, show_gizmos) = match &rig.settings {
            IkRigSettings::Chain(settings) => {
                let read = match &rig.read {
                    IkRigSettings::Chain(read) => Some(read),
                    _ => None,
                };
                (chains.apply(entity, settings, read), settings.show_gizmos)
            }
            IkRigSettings::Aim(settings) => (
                match (aims.get_mut(entity), &rig.read) {
                    (Ok(mut aim), IkRigSettings::Aim(read)) => {
                        apply_edited_fields(&mut *aim, &settings.aim, &read.aim)
                    }
                    _ => Err(gone("AimIk")),
                },
                settings.show_gizmos,
            ),
            IkRigSettings::FootPlanting(settings) => (
                match (feet.get_mut(entity), &rig.read) {
                    (Ok(mut feet), IkRigSettings::FootPlanting(read)) => {
                        apply_foot_planting(&mut feet, &settings.rig, &read.rig)
                    }
                    _ => Err(gone("FootPlanting")),
                },
                settings.show_gizmos,
            ),
            IkRigSettings::Retarget(settings) => (
                match (retargets.get_mut(entity), &rig.read) {
                    (Ok(mut retarget), IkRigSettings::Retarget(read)) => {
                        // The fields the panel changed only, as for the
                        // other rigs (an `enabled` the app set stays).
                        if !same_values(&read.enabled, &settings.enabled) {
                            retarget.enabled = settings.enabled;
                        }
                        if !same_values(&read.compensate, &settings.compensate) {
                            retarget.settings.compensate = settings.compensate;
                        }
                        if !same_values(&read.foot_contact, &settings.foot_contact) {
                            retarget.settings.foot_contact = settings.foot_contact;
                        }
                        if !same_values(&read.root_motion_scale, &settings.root_motion_scale) {
                            retarget.settings.root_motion_scale = settings.root_motion_scale;
                        }
                        Ok(())
                    }
                    _ => Err(gone("Retarget")),
                },
                settings.show_gizmos,
            ),
        };
        if applied.is_ok()
            && let Ok(mut entity_commands) = chains.commands.get_entity(entity)
        {
            if show_gizmos {
                entity_commands.remove::<IkGizmosHidden>();
            } else {
                entity_commands.insert(IkGizmosHidden);
            }
        }
        rig.edit_error = applied.err();
        rig.read = rig.settings.clone();
    }
}

/// Writes into `component` the fields the panel changed (where `edited`
/// differs from `read`, the copy the panel last read), and leaves the
/// rest as the app has them now: a target, weight or list of legs the app
/// set since the panel read them is not put back to the panel's copy.
fn apply_edited_fields<T: Struct>(component: &mut T, edited: &T, read: &T) -> Result<(), String> {
    for index in 0..edited.field_len() {
        let (Some(new), Some(old)) = (edited.field_at(index), read.field_at(index)) else {
            continue;
        };
        // (A NaN the app set is the same as itself: no edit.)
        if new.reflect_partial_eq(old) == Some(true) || format!("{new:?}") == format!("{old:?}") {
            continue;
        }
        let name = edited.name_at(index).unwrap_or("?").to_string();
        let refused = |why: &str| format!("its field `{name}` could not be set: {why}");
        let value = new
            .reflect_clone()
            .map_err(|error| refused(&error.to_string()))?;
        component
            .field_at_mut(index)
            .and_then(PartialReflect::try_as_reflect_mut)
            .ok_or_else(|| refused("not reflected"))?
            .set(value)
            .map_err(|_| refused("another type"))?;
    }
    Ok(())
}

/// [`apply_edited_fields`] for a foot-planting rig. A `foot_height` edit
/// moves the legs' own heights (`FootPlantingLeg::foot_height`, which the
/// humanoid set-ups give every leg, and which stand in for the rig's) by
/// as much: else the slider would move nothing. It goes down no farther
/// than the lowest leg's height reaches 0.
fn apply_foot_planting(
    rig: &mut FootPlanting,
    edited: &FootPlanting,
    read: &FootPlanting,
) -> Result<(), String> {
    let raised = edited.foot_height - read.foot_height;
    apply_edited_fields(rig, edited, read)?;
    if raised != 0.0 && raised.is_finite() {
        // Down no farther than the lowest leg's height goes: a leg's height
        // clamped at 0 would come back up as high as the others, its own
        // lost.
        let lowest = rig
            .legs
            .iter()
            .filter_map(|leg| leg.foot_height)
            .fold(f32::INFINITY, f32::min);
        let raised = if lowest.is_finite() {
            raised.max(-lowest)
        } else {
            raised
        };
        rig.foot_height = (read.foot_height + raised).max(0.0);
        for height in rig
            .legs
            .iter_mut()
            .filter_map(|leg| leg.foot_height.as_mut())
        {
            *height = (*height + raised).max(0.0);
        }
    }
    Ok(())
}

fn gone(component: &str) -> String {
    format!("its {component} component is gone")
}

/// What applying a chain's settings touches.
#[derive(SystemParam)]
pub(super) struct ChainWriter<'w, 's> {
    commands: Commands<'w, 's>,
    two_bone: Query<'w, 's, &'static mut TwoBoneIk>,
    ccd: Query<'w, 's, &'static mut CcdIk>,
    limits: Query<'w, 's, &'static mut IkJointLimit>,
    stashes: Query<'w, 's, &'static SolverStash>,
}

impl ChainWriter<'_, '_> {
    /// Writes the fields of `settings` that differ from `read` (as the
    /// panel read them: what the app set since stays), all of them without
    /// `read`; a solver switch takes the whole edit.
    fn apply(
        &mut self,
        entity: Entity,
        settings: &ChainSettings,
        read: Option<&ChainSettings>,
    ) -> Result<(), String> {
        /// Writes `$field` where the panel edited it.
        macro_rules! write_edited {
            ($ik:ident, $($field:ident),+) => {
                $(if read.is_none_or(|read| !same_values(&read.$field, &settings.$field)) {
                    $ik.$field = settings.$field;
                })+
            };
        }
        let mut stash = self.stashes.get(entity).cloned().unwrap_or_default();
        // The component the row was read from (a bone may have both, see
        // `IkProblem::SeveralChainsOnOneBone`); one gone since is not
        // taken for the other (the app swapped them: its swap stays).
        let for_two_bone = match read {
            Some(read) => read.solver == IkSolverKind::Analytic,
            None => self.two_bone.contains(entity),
        };
        let switching = read.is_some_and(|read| read.solver != settings.solver);
        if switching && self.two_bone.contains(entity) && self.ccd.contains(entity) {
            return Err(
                "this bone has both a TwoBoneIk and a CcdIk (one chain per bone): remove one before switching the solver"
                    .to_string(),
            );
        }
        if for_two_bone {
            let Ok(mut ik) = self.two_bone.get_mut(entity) else {
                return Err(gone("TwoBoneIk"));
            };
            match settings.solver {
                IkSolverKind::Analytic => {
                    write_edited!(ik, enabled, weight, soft_reach);
                }
                IkSolverKind::Ccd => {
                    let old = ik.clone();
                    let mut new = stash.ccd.take().unwrap_or_default();
                    (new.target, new.match_target_rotation, new.follower) =
                        (old.target, old.match_target_rotation, old.follower);
                    // The rest of the edit comes along (a chain length of
                    // 3 stays 3); the CCD fields a two-bone chain shows as
                    // 0 keep their stashed or default values unless set.
                    (new.enabled, new.weight) = (settings.enabled, settings.weight);
                    new.chain_length = settings.chain_length.max(1);
                    if settings.iterations > 0 {
                        new.iterations = settings.iterations;
                    }
                    if settings.tolerance > 0.0 {
                        new.tolerance = settings.tolerance;
                    }
                    new.warm_start |= settings.warm_start;
                    stash.two_bone = Some(old);
                    self.switch::<TwoBoneIk, _>(entity, new, stash);
                }
            }
            return Ok(());
        }
        let Ok(mut ik) = self.ccd.get_mut(entity) else {
            return Err(gone("CcdIk"));
        };
        match settings.solver {
            IkSolverKind::Ccd => {
                write_edited!(ik, enabled, weight, iterations, tolerance, warm_start);
                if read.is_none_or(|read| read.chain_length != settings.chain_length) {
                    ik.chain_length = settings.chain_length.max(1);
                }
                for (index, joint) in settings.limits.iter().enumerate() {
                    if read.is_none_or(|read| {
                        !read
                            .limits
                            .get(index)
                            .is_some_and(|old| same_values(old, joint))
                    }) {
                        self.apply_limit(joint);
                    }
                }
                Ok(())
            }
            IkSolverKind::Analytic if ik.chain_length != 2 => Err(format!(
                "the analytic solver needs a chain of exactly 2 bones; this CcdIk has chain_length {}",
                ik.chain_length
            )),
            IkSolverKind::Analytic => {
                let old = ik.clone();
                let mut new = stash.two_bone.take().unwrap_or_default();
                (new.target, new.match_target_rotation, new.follower) =
                    (old.target, old.match_target_rotation, old.follower);
                (new.enabled, new.weight) = (settings.enabled, settings.weight);
                stash.ccd = Some(old);
                self.switch::<CcdIk, _>(entity, new, stash);
                Ok(())
            }
        }
    }

    /// Replaces the chain's `Old` solver component with `new`, keeping the
    /// old one's settings in `stash` for a switch back.
    fn switch<Old: Component, New: Component>(
        &mut self,
        entity: Entity,
        new: New,
        stash: SolverStash,
    ) {
        self.commands
            .entity(entity)
            .remove::<Old>()
            .insert((new, stash));
    }

    fn apply_limit(&mut self, joint: &JointLimitSetting) {
        match (self.limits.get_mut(joint.joint), joint.limit) {
            (Ok(mut limit), new) => {
                // Cleared limits become `Free`: edited in place, limiting
                // nothing (and not reported as ignored by a chain kind that
                // does not read limits).
                let new = new.unwrap_or(JointLimit::Free);
                if limit.limit != new {
                    limit.limit = new;
                }
            }
            (Err(_), Some(new)) => {
                if let Ok(mut entity) = self.commands.get_entity(joint.joint) {
                    entity.insert(IkJointLimit::new(new));
                }
            }
            (Err(_), None) => {}
        }
    }
}
