use bevy::ecs::entity::Entity;
use bevy::ecs::hierarchy::{ChildOf, Children};
use bevy::ecs::name::Name;
use bevy::ecs::query::Has;
use bevy::ecs::system::{Query, Res, ResMut};
use bevy::math::Vec3;
use bevy::platform::collections::HashMap;
use bevy::transform::components::Transform;

use super::model::*;
use crate::chains::{AimIk, CcdIk, IkChainState, IkJointLimit, TwoBoneIk};
use crate::foot_planting::{FootPlanting, FootPlantingState};
use crate::ik_gizmos_hidden::IkGizmosHidden;
use crate::retarget::{Retarget, RetargetState};
use crate::timings::IkTimings;

type ChainRow<'a, C> = (Entity, &'a C, &'a IkChainState, Has<IkGizmosHidden>);

/// Rebuilds the rig list from the components, keeping edits that wait to
/// be applied.
#[allow(clippy::too_many_arguments)]
pub(super) fn refresh_inspector(
    mut inspector: ResMut<IkInspector>,
    timings: Option<Res<IkTimings>>,
    two_bone: Query<ChainRow<TwoBoneIk>>,
    ccd: Query<ChainRow<CcdIk>>,
    aims: Query<ChainRow<AimIk>>,
    feet: Query<(
        Entity,
        &FootPlanting,
        &FootPlantingState,
        Has<IkGizmosHidden>,
    )>,
    retargets: Query<(Entity, &Retarget, &RetargetState, Has<IkGizmosHidden>)>,
    limits: Query<&IkJointLimit>,
    transforms: Query<&Transform>,
    names: Query<&Name>,
    parents: Query<&ChildOf>,
    children: Query<&Children>,
) {
    let label = |entity: Entity| rig_label(entity, &names, &parents, &children);
    let mut rigs = Vec::with_capacity(inspector.rigs.len());

    for (entity, ik, state, hidden) in &two_bone {
        let settings = ChainSettings {
            solver: IkSolverKind::Analytic,
            enabled: ik.enabled,
            weight: ik.weight,
            chain_length: 2,
            iterations: 0,
            tolerance: 0.0,
            warm_start: false,
            soft_reach: ik.soft_reach,
            limits: Vec::new(),
            show_gizmos: !hidden,
        };
        let status = chain_status(state, &transforms, &label);
        rigs.push((entity, IkRigSettings::Chain(settings), status));
    }
    for (entity, ik, state, hidden) in &ccd {
        let limits = state
            .joints()
            .take(ik.chain_length)
            .map(|joint| JointLimitSetting {
                joint,
                label: label(joint),
                limit: limits.get(joint).ok().map(|limit| limit.limit),
            })
            .collect();
        let settings = ChainSettings {
            solver: IkSolverKind::Ccd,
            enabled: ik.enabled,
            weight: ik.weight,
            chain_length: ik.chain_length,
            iterations: ik.iterations,
            tolerance: ik.tolerance,
            warm_start: ik.warm_start,
            soft_reach: 0.0,
            limits,
            show_gizmos: !hidden,
        };
        let mut status = chain_status(state, &transforms, &label);
        status.iterations = Some(state.iterations());
        rigs.push((entity, IkRigSettings::Chain(settings), status));
    }
    for (entity, ik, state, hidden) in &aims {
        let settings = AimRigSettings {
            aim: ik.clone(),
            show_gizmos: !hidden,
        };
        let mut status = chain_status(state, &transforms, &label);
        status.clamped = Some(state.aim_clamped());
        rigs.push((entity, IkRigSettings::Aim(settings), status));
    }
    for (entity, rig, state, hidden) in &feet {
        let settings = FootPlantingSettings {
            rig: rig.clone(),
            show_gizmos: !hidden,
        };
        let status = IkRigStatus {
            error: state.legs().iter().map(|leg| leg.error).reduce(f32::max),
            problem: state.problem().map(|problem| problem.advice_naming(&label)),
            legs: state.legs().to_vec(),
            pelvis_offset: Some(state.pelvis_offset()),
            ..Default::default()
        };
        rigs.push((entity, IkRigSettings::FootPlanting(settings), status));
    }
    for (entity, retarget, state, hidden) in &retargets {
        let settings = RetargetSettings {
            enabled: retarget.enabled,
            compensate: retarget.settings.compensate,
            foot_contact: retarget.settings.foot_contact,
            root_motion_scale: retarget.settings.root_motion_scale,
            show_gizmos: !hidden,
        };
        let problem = match (state.map_error(), state.problem()) {
            (Some(map_error), _) => Some(map_error.to_string()),
            (None, problem) => problem.map(|problem| problem.advice_naming(&label)),
        };
        let status = IkRigStatus {
            problem,
            scale: state.scale(),
            ..Default::default()
        };
        rigs.push((entity, IkRigSettings::Retarget(settings), status));
    }

    // Last frame's rows by rig, to carry edits over (a lookup, not a scan
    // per rig: a crowd has thousands).
    // (A chain's row by its solver too: a bone with a `TwoBoneIk` and a
    // `CcdIk` has a row for each. Else by its kind: a row whose switch of
    // solver was refused reads the other solver now.)
    let mut old = HashMap::with_capacity(inspector.rigs.len());
    for (index, rig) in inspector.rigs.iter().enumerate() {
        let kind = rig.read.kind();
        old.entry((kind, rig.read.solver(), rig.entity))
            .or_insert(index);
        old.entry((kind, None, rig.entity)).or_insert(index);
    }
    let previous_rows = std::mem::take(&mut inspector.rigs);
    inspector.rigs = rigs
        .into_iter()
        .map(|(entity, read, status)| {
            let previous = old
                .get(&(read.kind(), read.solver(), entity))
                .or_else(|| old.get(&(read.kind(), None, entity)))
                .map(|&index| &previous_rows[index]);
            // An edit made since the last apply survives the refresh, with
            // the copy it was made over: the apply writes the fields the
            // edit changed from that, not those the app changed since
            // (which the new copy holds, the edit's row does not).
            let (settings, read, edit_error) = match previous {
                Some(rig) if rig.is_edited() && rig.read.kind() == rig.settings.kind() => (
                    rig.settings.clone(),
                    rig.read.clone(),
                    rig.edit_error.clone(),
                ),
                Some(rig) => (read.clone(), read, rig.edit_error.clone()),
                None => (read.clone(), read, None),
            };
            IkRig {
                entity,
                label: label(entity),
                settings,
                read,
                status,
                edit_error,
            }
        })
        .collect();
    inspector
        .rigs
        .sort_by_key(|rig| (rig.kind(), rig.entity.index_u32()));
    if let Some(timings) = timings {
        inspector.timings = *timings;
    }
}

fn chain_status(
    state: &IkChainState,
    transforms: &Query<&Transform>,
    label: &impl Fn(Entity) -> String,
) -> IkRigStatus {
    let joints = state
        .joints()
        .filter_map(|joint| {
            let (axis, angle) = transforms.get(joint).ok()?.rotation.to_axis_angle();
            // glam gives angles in [0, 2 pi]; the same turn the short way.
            let (axis, angle) = if angle > core::f32::consts::PI {
                (-axis, core::f32::consts::TAU - angle)
            } else {
                (axis, angle)
            };
            let axis = if axis.is_finite() && angle > 1e-7 {
                axis
            } else {
                Vec3::X
            };
            Some(JointReadout {
                label: label(joint),
                angle_degrees: angle.to_degrees(),
                axis,
            })
        })
        .collect();
    IkRigStatus {
        error: state.error().is_finite().then_some(state.error()),
        problem: state.problem().map(|problem| problem.advice_naming(&label)),
        joints,
        ..Default::default()
    }
}

/// A rig's label: its name; an unnamed one (a glTF scene's root) by the
/// nearest named ancestor (`12v0 in "Fox"`), or else its first named
/// descendant (`12v0 above "Armature"`), its id only when neither is.
fn rig_label(
    entity: Entity,
    names: &Query<&Name>,
    parents: &Query<&ChildOf>,
    children: &Query<&Children>,
) -> String {
    if let Ok(name) = names.get(entity) {
        return name.to_string();
    }
    let mut ancestor = entity;
    for _ in 0..64 {
        let Ok(parent) = parents.get(ancestor) else {
            break;
        };
        ancestor = parent.parent();
        if let Ok(name) = names.get(ancestor) {
            return format!("{entity} in \"{name}\"");
        }
    }
    let mut level = vec![entity];
    for _ in 0..16 {
        let next: Vec<Entity> = level
            .iter()
            .filter_map(|entity| children.get(*entity).ok())
            .flat_map(|children| children.iter().copied())
            .collect();
        if let Some(name) = next.iter().find_map(|child| names.get(*child).ok()) {
            return format!("{entity} above \"{name}\"");
        }
        if next.is_empty() {
            break;
        }
        level = next;
    }
    entity.to_string()
}
