use bevy::color::palettes::css;
use bevy::color::{Color, Mix};
use bevy::ecs::entity::Entity;
use bevy::ecs::hierarchy::ChildOf;
use bevy::ecs::query::Without;
use bevy::ecs::system::{Query, Res};
use bevy::gizmos::gizmos::Gizmos;
use bevy::math::{Isometry3d, Quat, Vec3};
use bevy::transform::components::{GlobalTransform, Transform};

use super::{IkDebugSettings, IkGizmos};
use crate::chains::{AimIk, CcdIk, IkChainState, IkPole, IkTarget, TwoBoneIk};
use crate::foot_planting::{FootPlanting, FootPlantingState, LockState};
use crate::ik_gizmos_hidden::IkGizmosHidden;
use crate::retarget::{HumanoidBone, Retarget, RetargetState, direction_child};
use crate::solvers::{JointConstraint, JointLimit};

const BONE: Color = Color::srgb(0.95, 0.95, 0.95);
const TARGET: Color = Color::Srgba(css::GOLD);
const POLE: Color = Color::Srgba(css::VIOLET);
const REACHED: Color = Color::Srgba(css::LIME);
const MISSED: Color = Color::Srgba(css::RED);
const LIMIT: Color = Color::Srgba(css::DEEP_SKY_BLUE);
const RAY: Color = Color::srgb(0.6, 0.6, 0.6);
const HIT: Color = Color::Srgba(css::LIGHT_BLUE);
const SWING: Color = Color::Srgba(css::YELLOW);
const STANCE: Color = Color::Srgba(css::LIME);
const PELVIS: Color = Color::Srgba(css::MAGENTA);
const LOCK: Color = Color::Srgba(css::ORANGE_RED);
const SOURCE_LIMB: Color = Color::Srgba(css::ORANGE);
const TARGET_LIMB: Color = Color::Srgba(css::AQUA);

type Chains<'w, 's, C> =
    Query<'w, 's, (&'static C, &'static IkChainState), Without<IkGizmosHidden>>;

/// Bones, joints, targets, poles, error lines and joint limits of every
/// chain.
pub(super) fn draw_chains(
    mut gizmos: Gizmos<IkGizmos>,
    settings: Res<IkDebugSettings>,
    two_bone: Chains<TwoBoneIk>,
    ccd: Chains<CcdIk>,
    globals: Query<&GlobalTransform>,
    locals: Query<&Transform>,
    parents: Query<&ChildOf>,
) {
    let mut positions = Vec::new();
    let chains = two_bone
        .iter()
        .map(|(ik, state)| (ik.target, ik.pole, 1e-3, state))
        .chain(
            ccd.iter()
                .map(|(ik, state)| (ik.target, None, ik.tolerance, state)),
        );
    for (target, pole, tolerance, state) in chains {
        positions.clear();
        positions.extend(
            state
                .joints()
                .filter_map(|joint| Some(globals.get(joint).ok()?.translation())),
        );
        let [.., end] = positions[..] else {
            continue;
        };
        let reach: f32 = positions
            .windows(2)
            .map(|pair| pair[0].distance(pair[1]))
            .sum();
        let joint_radius = (reach * 0.025).max(1e-4);
        if settings.bones {
            gizmos.linestrip(positions.iter().copied(), BONE);
            for &position in &positions {
                gizmos.sphere(Isometry3d::from_translation(position), joint_radius, BONE);
            }
        }
        if settings.targets {
            let target = match target {
                IkTarget::Entity(entity) => globals.get(entity).ok().map(|t| t.translation()),
                IkTarget::Position(position) => Some(position),
            };
            if let Some(target) = target.filter(|target| target.is_finite()) {
                gizmos.sphere(
                    Isometry3d::from_translation(target),
                    joint_radius * 1.6,
                    TARGET,
                );
                let color = if end.distance(target) <= tolerance.max(reach * 1e-3) {
                    REACHED
                } else {
                    MISSED
                };
                gizmos.line(end, target, color);
            }
            let pole = match pole {
                Some(IkPole::Entity(entity)) => globals.get(entity).ok().map(|t| t.translation()),
                Some(IkPole::Position(position)) => Some(position),
                Some(IkPole::Direction(direction)) => {
                    Some(positions[0] + direction.normalize_or_zero() * reach * 0.5)
                }
                Some(IkPole::Local(direction)) => {
                    let frame = state
                        .joints()
                        .next()
                        .and_then(|root| parents.get(root).ok())
                        .and_then(|parent| globals.get(parent.parent()).ok())
                        .map_or(Quat::IDENTITY, |parent| parent.rotation());
                    let direction = frame * direction.normalize_or_zero();
                    Some(positions[0] + direction * reach * 0.5)
                }
                None => None,
            };
            if let (Some(pole), Some(&middle)) = (pole.filter(|p| p.is_finite()), positions.get(1))
            {
                gizmos.line(middle, pole, POLE);
                gizmos.sphere(Isometry3d::from_translation(pole), joint_radius, POLE);
            }
        }
        if settings.limits {
            draw_limits(&mut gizmos, state, &globals, &locals, reach * 0.12);
        }
    }
}

/// Each [`AimIk`]: its bones, its ray from the eye to the target's
/// distance (green when it passes through the target, red when it does
/// not: the clamp or speed limit holds it back, the weight is below 1, or
/// the chain is off), the target, and the clamp's cone about the animated
/// ray.
pub(super) fn draw_aims(
    mut gizmos: Gizmos<IkGizmos>,
    settings: Res<IkDebugSettings>,
    aims: Chains<AimIk>,
    globals: Query<&GlobalTransform>,
) {
    for (ik, state) in &aims {
        let Some(end) = state.joints().last().and_then(|end| globals.get(end).ok()) else {
            continue;
        };
        let Some((forward, _, _)) = ik.axis.frame() else {
            continue;
        };
        if settings.bones {
            let positions = state
                .joints()
                .filter_map(|joint| Some(globals.get(joint).ok()?.translation()));
            gizmos.linestrip(positions, BONE);
        }
        let rotation = end.rotation();
        let eye = end.translation() + rotation * ik.axis.offset;
        let target = match ik.target {
            IkTarget::Entity(entity) => globals.get(entity).ok().map(|t| t.translation()),
            IkTarget::Position(position) => Some(position),
        }
        .filter(|target| target.is_finite());
        let length = target.map_or(1.0, |target| target.distance(eye).max(1e-3));
        if settings.targets {
            // Green where the ray as written passes through the target.
            let passes = state.error() <= (length * 1e-3).max(1e-4);
            let color = if passes { REACHED } else { MISSED };
            gizmos.line(eye, eye + rotation * forward * length, color);
            if let Some(target) = target {
                gizmos.sphere(Isometry3d::from_translation(target), length * 0.02, TARGET);
            }
        }
        let cone = ik.clamp.cone;
        if settings.limits
            && cone < core::f32::consts::FRAC_PI_2 * 0.99
            && let Some((origin, animated)) = state.aim_animated_ray()
        {
            // The cone's rim a third of the way to the target, at most
            // 35 cm out (a head's cone, not a lampshade round the scene).
            let reach = (length / 3.0).min(0.35);
            let centre = origin + animated * reach * cone.cos();
            let radius = reach * cone.sin();
            let across = animated.any_orthonormal_vector();
            let rim = Quat::from_rotation_arc(Vec3::Z, animated);
            gizmos.circle(Isometry3d::new(centre, rim), radius, LIMIT);
            for turn in 0..4 {
                let spoke =
                    Quat::from_axis_angle(animated, turn as f32 * core::f32::consts::FRAC_PI_2)
                        * across;
                gizmos.line(origin, centre + spoke * radius, LIMIT);
            }
        }
    }
}

/// Hinge arcs and swing cones of a chain's limited joints, drawn about the
/// rest pose (in the joint's parent frame as it is now).
fn draw_limits(
    gizmos: &mut Gizmos<IkGizmos>,
    state: &IkChainState,
    globals: &Query<&GlobalTransform>,
    locals: &Query<&Transform>,
    radius: f32,
) {
    let joints = state.joints();
    for ((constraint, joint), child) in state
        .constraints()
        .iter()
        .zip(joints.clone())
        .zip(joints.skip(1))
    {
        if matches!(constraint.limit, JointLimit::Free) {
            continue;
        }
        let (Ok(global), Ok(local), Ok(child_local)) =
            (globals.get(joint), locals.get(joint), locals.get(child))
        else {
            continue;
        };
        let Some(bone) = child_local.translation.try_normalize() else {
            continue;
        };
        // The parent's world rotation: the joint's, less its local rotation.
        let parent_rotation = global.rotation() * local.rotation.inverse();
        let rest = parent_rotation * constraint.rest;
        draw_limit(gizmos, constraint, global.translation(), rest, bone, radius);
    }
}

fn draw_limit(
    gizmos: &mut Gizmos<IkGizmos>,
    constraint: &JointConstraint,
    origin: Vec3,
    rest: Quat,
    bone: Vec3,
    radius: f32,
) {
    const STEPS: usize = 24;
    match constraint.limit {
        JointLimit::Free => {}
        JointLimit::Hinge {
            axis,
            min_angle,
            max_angle,
        } => {
            let Some(axis) = axis.try_normalize() else {
                return;
            };
            let Some(spoke) = (bone - axis * bone.dot(axis)).try_normalize() else {
                return;
            };
            let point =
                |angle: f32| origin + rest * (Quat::from_axis_angle(axis, angle) * spoke) * radius;
            let arc = (0..=STEPS).map(|step| {
                point(min_angle + (max_angle - min_angle) * step as f32 / STEPS as f32)
            });
            gizmos.linestrip(arc, LIMIT);
            gizmos.line(origin, point(min_angle), LIMIT);
            gizmos.line(origin, point(max_angle), LIMIT);
        }
        JointLimit::SwingTwist {
            twist_axis,
            max_swing,
            ..
        } => {
            let Some(twist_axis) = twist_axis.try_normalize() else {
                return;
            };
            let side = twist_axis.any_orthonormal_vector();
            let edge =
                Quat::from_axis_angle(side, max_swing.min(core::f32::consts::PI)) * twist_axis;
            let point = |turn: f32| {
                origin + rest * (Quat::from_axis_angle(twist_axis, turn) * edge) * radius
            };
            let ring =
                (0..=STEPS).map(|step| point(core::f32::consts::TAU * step as f32 / STEPS as f32));
            gizmos.linestrip(ring, LIMIT);
            for quarter in 0..4 {
                gizmos.line(
                    origin,
                    point(core::f32::consts::FRAC_PI_2 * quarter as f32),
                    LIMIT,
                );
            }
        }
    }
}

/// Ground rays and hits, ankle targets and the pelvis offset of every
/// foot-planting rig.
pub(super) fn draw_foot_planting(
    mut gizmos: Gizmos<IkGizmos>,
    rigs: Query<(&FootPlanting, &FootPlantingState), Without<IkGizmosHidden>>,
    globals: Query<&GlobalTransform>,
) {
    for (rig, state) in &rigs {
        let Some(up) = rig.up.try_normalize().filter(|_| rig.enabled) else {
            continue;
        };
        let size = rig.foot_height.abs().max(1e-3);
        for (index, leg) in state.legs().iter().enumerate() {
            let animated = leg.animated_ankle;
            let start = leg.ray_start;
            let end = leg
                .hit
                .map_or(start - up * (rig.ray_above + rig.ray_below), |hit| {
                    hit.point
                });
            gizmos.line(start, end, RAY);
            if let Some(hit) = leg.hit {
                let facing = Quat::from_rotation_arc(Vec3::Z, hit.normal);
                gizmos.circle(Isometry3d::new(hit.point, facing), size, HIT);
                gizmos.arrow(hit.point, hit.point + hit.normal * size * 2.5, HIT);
            }
            // Yellow in swing, green in stance.
            let color = SWING.mix(&STANCE, leg.stance);
            gizmos.line(animated, leg.ankle_target, color);
            gizmos.cross(Isometry3d::from_translation(leg.ankle_target), size, color);
            // A held foot: where it is held, and how far from the animated
            // foot it may be before it is let go.
            if leg.lock == LockState::Held {
                let on_floor = leg.ankle_target - up * rig.foot_height_of(index);
                let facing = Quat::from_rotation_arc(Vec3::Z, up);
                gizmos.circle(
                    Isometry3d::new(on_floor, facing),
                    rig.locking.release_radius,
                    LOCK,
                );
                gizmos.sphere(
                    Isometry3d::from_translation(leg.ankle_target),
                    size * 0.5,
                    LOCK,
                );
            }
        }
        if let Some(pelvis) = state.pelvis().and_then(|e| globals.get(e).ok()) {
            let now = pelvis.translation();
            let animated = now - up * state.pelvis_offset();
            gizmos.sphere(Isometry3d::from_translation(animated), size * 0.6, PELVIS);
            gizmos.arrow(animated, now, PELVIS);
        }
    }
}

/// Each retarget's source and target limbs, and the source limb's direction
/// drawn from the target limb's start, turned from the source character's
/// frame into the target's as the transfer turns it (it should lie along
/// the target limb). Retargets that are off are not drawn.
pub(super) fn draw_retargets(
    mut gizmos: Gizmos<IkGizmos>,
    retargets: Query<(Entity, &Retarget, &RetargetState), Without<IkGizmosHidden>>,
    globals: Query<&GlobalTransform>,
) {
    let position = |entities: &[Entity], index: Option<usize>| {
        Some(globals.get(*entities.get(index?)?).ok()?.translation())
    };
    for (root, retarget, state) in &retargets {
        let (Some((source_bones, target_bones)), Some((source, target))) =
            (state.bones(), state.skeletons())
        else {
            continue;
        };
        let (Ok(source_root), Ok(target_root)) = (globals.get(retarget.source), globals.get(root))
        else {
            continue;
        };
        if !retarget.enabled {
            continue;
        }
        // Limb directions match in each character's own frame.
        let source_to_target = target_root.rotation() * source_root.rotation().inverse();
        for bone in HumanoidBone::ALL {
            let Some(child) = direction_child(bone) else {
                continue;
            };
            let source_limb = position(source_bones, source.bone(bone))
                .zip(position(source_bones, source.bone(child)));
            let target_limb = position(target_bones, target.bone(bone))
                .zip(position(target_bones, target.bone(child)));
            if let Some((start, end)) = source_limb {
                gizmos.line(start, end, SOURCE_LIMB);
            }
            if let Some((start, end)) = target_limb {
                gizmos.line(start, end, TARGET_LIMB);
                if let Some((source_start, source_end)) = source_limb {
                    let direction =
                        (source_to_target * (source_end - source_start)).normalize_or_zero();
                    gizmos.line(start, start + direction * start.distance(end) * 1.15, BONE);
                }
            }
        }
    }
}
