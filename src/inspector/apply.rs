use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::system::{Commands, Query, ResMut, SystemParam};

use super::model::*;
use crate::chains::{CcdIk, IkJointLimit, TwoBoneIk};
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
                (chains.apply(entity, settings), settings.show_gizmos)
            }
            IkRigSettings::FootPlanting(settings) => (
                feet.get_mut(entity)
                    .map(|mut rig| {
                        rig.enabled = settings.enabled;
                        rig.weight = settings.weight;
                        rig.foot_height = settings.foot_height;
                        rig.max_step_up = settings.max_step_up;
                        rig.max_step_down = settings.max_step_down;
                        rig.swing_height = settings.swing_height;
                        rig.smoothing = settings.smoothing;
                        rig.max_foot_tilt = settings.max_foot_tilt;
                        rig.raise_pelvis = settings.raise_pelvis;
                    })
                    .map_err(|_| gone("FootPlanting")),
                settings.show_gizmos,
            ),
            IkRigSettings::Retarget(settings) => (
                retargets
                    .get_mut(entity)
                    .map(|mut retarget| {
                        retarget.enabled = settings.enabled;
                        retarget.settings.compensate = settings.compensate;
                        retarget.settings.foot_contact = settings.foot_contact;
                        retarget.settings.root_motion_scale = settings.root_motion_scale;
                    })
                    .map_err(|_| gone("Retarget")),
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
    fn apply(&mut self, entity: Entity, settings: &ChainSettings) -> Result<(), String> {
        let mut stash = self.stashes.get(entity).cloned().unwrap_or_default();
        if let Ok(mut ik) = self.two_bone.get_mut(entity) {
            match settings.solver {
                IkSolverKind::Analytic => {
                    ik.enabled = settings.enabled;
                    ik.weight = settings.weight;
                    ik.soft_reach = settings.soft_reach;
                }
                IkSolverKind::Ccd => {
                    let old = ik.clone();
                    let mut new = stash.ccd.take().unwrap_or_default();
                    new.target = old.target;
                    new.chain_length = 2;
                    new.enabled = settings.enabled;
                    new.weight = settings.weight;
                    new.match_target_rotation = old.match_target_rotation;
                    stash.two_bone = Some(old);
                    self.commands
                        .entity(entity)
                        .remove::<TwoBoneIk>()
                        .insert((new, stash));
                }
            }
            return Ok(());
        }
        let Ok(mut ik) = self.ccd.get_mut(entity) else {
            return Err(gone("TwoBoneIk or CcdIk"));
        };
        match settings.solver {
            IkSolverKind::Ccd => {
                ik.enabled = settings.enabled;
                ik.weight = settings.weight;
                ik.chain_length = settings.chain_length.max(1);
                ik.iterations = settings.iterations;
                ik.tolerance = settings.tolerance;
                for joint in &settings.limits {
                    self.apply_limit(joint);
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
                new.target = old.target;
                new.enabled = settings.enabled;
                new.weight = settings.weight;
                new.match_target_rotation = old.match_target_rotation;
                stash.ccd = Some(old);
                self.commands
                    .entity(entity)
                    .remove::<CcdIk>()
                    .insert((new, stash));
                Ok(())
            }
        }
    }

    fn apply_limit(&mut self, joint: &JointLimitSetting) {
        match (self.limits.get_mut(joint.joint), joint.limit) {
            (Ok(mut limit), new) => {
                // Cleared limits become `Free` (a removal would not reach a
                // chain that is already running).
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
