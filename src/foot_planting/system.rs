//! The foot planting system (see the module docs for the steps).

use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::Remove;
use bevy::ecs::observer::On;
use bevy::ecs::system::{Local, Query, Res, ResMut, StaticSystemParam};
use bevy::log::warn;
use bevy::math::{Quat, Vec3};
use bevy::platform::time::Instant;
use bevy::time::Time;
use bevy::transform::components::Transform;

use super::component::{AnimatedLeg, RigPass};
use super::{BoneRef, FootPlanting, FootPlantingState, GroundHit, GroundQuery, LegReport};
use crate::batches::{CacheLine, drain_in_order, reuse_vec, solve_in_batches};
use crate::components::{IkProblem, JointRecord, pre_ik_value};
use crate::hierarchy::{HierarchyReader, IkHierarchy, WorldPose};
use crate::solvers::{
    JointPose, TwoBoneChain, TwoBoneSettings, root_drop_to_reach, rotate_joint, solve_two_bone_many,
};
use crate::systems::write_rotation;
use crate::timings::{IkPhase, IkTimings, record_ik_time};

/// Plants the feet of every [`FootPlanting`] rig on the ground `G`: reads
/// each rig's animated legs, casts its ground rays, solves it, then writes
/// the pelvis and leg bones (one rig after another). The rigs are handed
/// out in batches to one task per compute thread, and each batch's legs
/// are solved together in SIMD lanes ([`solve_two_bone_many`]). When the
/// ground is a [`SharedGround`](super::SharedGround), each batch reads,
/// casts and solves its rigs in one pass; otherwise the rays are cast one
/// after another (a ray may need `&mut`), between a parallel read pass and
/// a parallel solve pass.
pub fn plant_feet<G: GroundQuery>(
    time: Res<Time>,
    mut rigs: Query<(Entity, Ref<FootPlanting>, &mut FootPlantingState)>,
    mut ground: StaticSystemParam<G>,
    mut hierarchy: IkHierarchy,
    mut scratch: Local<RigScratch>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let dt = time.delta_secs();
    let scratch = &mut *scratch;
    let mut items: Vec<RigItem<'_>> = reuse_vec(core::mem::take(&mut scratch.items));
    items.extend(
        rigs.iter_mut()
            .map(|(root, rig, state)| (root, rig, state.into_inner())),
    );
    let reader = hierarchy.reader();
    if let Some(shared) = G::shared(&ground) {
        solve_in_batches(
            &mut items,
            &mut scratch.writes,
            &mut scratch.legs,
            |rigs, writes, legs| {
                plant_batch(rigs, writes, legs, dt, &reader, |(root, rig, state)| {
                    read_rig_pass(*root, rig, state, &reader);
                    cast_rays(rig, state, |origin, up, distance| {
                        shared.cast_down(origin, up, distance)
                    });
                });
            },
        );
    } else {
        solve_in_batches(
            &mut items,
            &mut scratch.writes,
            &mut scratch.legs,
            |rigs, _, _| {
                for (root, rig, state) in rigs {
                    read_rig_pass(*root, rig, state, &reader);
                }
            },
        );
        for (_, rig, state) in &mut items {
            cast_rays(rig, state, |origin, up, distance| {
                G::cast_down(&mut ground, origin, up, distance)
            });
        }
        solve_in_batches(
            &mut items,
            &mut scratch.writes,
            &mut scratch.legs,
            |rigs, writes, legs| plant_batch(rigs, writes, legs, dt, &reader, |_| {}),
        );
    }
    write_bones(drain_in_order(&mut scratch.writes), &mut hierarchy);
    scratch.items = reuse_vec(items);
    record_ik_time(timings, IkPhase::FootPlanting, started);
}

/// A rig as [`plant_feet`] hands it around: its root, its settings and its
/// state.
type RigItem<'a> = (Entity, Ref<'a, FootPlanting>, &'a mut FootPlantingState);

/// [`plant_feet`]'s buffers, kept across frames so a frame allocates
/// nothing: the frame's rigs (empty between frames), each task's legs and
/// each batch's queued writes.
#[derive(Default)]
pub struct RigScratch {
    items: Vec<RigItem<'static>>,
    legs: Vec<CacheLine<Vec<TwoBoneChain>>>,
    writes: Vec<CacheLine<Vec<BoneWrite>>>,
}

/// What the write pass puts into a bone's `Transform`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum BoneWrite {
    Rotation(Entity, Quat),
    Translation(Entity, Vec3),
}

/// Passes 3 and 4 for a batch of rigs, each rig first given to `read` (for
/// passes 1 and 2, when they run in the same batch), then the batch's
/// writes queued into `writes`.
fn plant_batch(
    rigs: &mut [RigItem<'_>],
    writes: &mut Vec<BoneWrite>,
    legs: &mut Vec<TwoBoneChain>,
    dt: f32,
    hierarchy: &HierarchyReader,
    mut read: impl FnMut(&mut RigItem<'_>),
) {
    legs.clear();
    for item in rigs.iter_mut() {
        read(item);
        let (_, rig, state) = item;
        plan_rig_pass(rig, state, dt, legs);
    }
    solve_planned_rigs(rigs, legs, hierarchy);
    queue_pending_poses(rigs, writes);
}

/// Pass 1 for one rig: [`read_rig`], its outcome kept for the next passes.
fn read_rig_pass(
    root: Entity,
    rig: &Ref<FootPlanting>,
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) {
    // First frame, a bone gone, or other bones named: find them (again).
    let stale = state.bones.len() != 1 + 3 * rig.legs.len()
        || (rig.is_changed() && !state.resolved_from(rig));
    state.outcome = match read_rig(root, rig, stale, state, hierarchy) {
        Ok(true) => RigPass::Read(None),
        Ok(false) => RigPass::Idle,
        Err(problem) => RigPass::Failed(problem),
    };
}

/// Pass 2 for one rig: casts its legs' rays with `cast` and keeps the
/// hits (normals made unit; a non-finite hit is reported and dropped).
fn cast_rays(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    mut cast: impl FnMut(Vec3, Vec3, f32) -> Option<GroundHit>,
) {
    if !matches!(state.outcome, RigPass::Read(_)) {
        return;
    }
    for (leg, ray) in state.rays.iter().enumerate() {
        state.legs[leg].hit = match cast(ray.0, ray.1, ray.2) {
            Some(hit) if !(hit.point.is_finite() && hit.normal.is_finite()) => {
                state.outcome = RigPass::Read(Some(IkProblem::NonFiniteGround));
                None
            }
            hit => hit.map(|mut hit| {
                hit.normal = hit.normal.try_normalize().unwrap_or(rig.up.normalize());
                hit
            }),
        };
    }
}

/// Pass 3 for one rig: [`plan_rig`] if its legs were read, its legs
/// queued into `legs` (its batch's legs).
fn plan_rig_pass(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    dt: f32,
    legs: &mut Vec<TwoBoneChain>,
) {
    if let RigPass::Read(warning) = state.outcome {
        let first_leg = legs.len();
        state.outcome = match plan_rig(rig, state, dt, legs) {
            Ok(()) => RigPass::Planned { warning, first_leg },
            Err(problem) => {
                legs.truncate(first_leg);
                RigPass::Failed(problem)
            }
        };
    }
}

/// Pass 4 for a batch: its planned legs solved together, then each rig
/// finished ([`finish_rig`]) and the frame's outcome reported (each kind
/// of problem warned about once).
fn solve_planned_rigs(
    rigs: &mut [RigItem<'_>],
    legs: &mut [TwoBoneChain],
    hierarchy: &HierarchyReader,
) {
    solve_two_bone_many(legs);
    for (root, rig, state) in rigs {
        let outcome = match state.outcome {
            RigPass::Planned { warning, first_leg } => {
                let solved = &legs[first_leg..first_leg + rig.legs.len()];
                finish_rig(rig, state, solved).map(|()| warning)
            }
            RigPass::Read(warning) => Ok(warning),
            RigPass::Idle => Ok(None),
            RigPass::Failed(problem) => Err(problem),
        };
        match outcome {
            Ok(None) => state.problem = None,
            Ok(Some(problem)) | Err(problem) => {
                if state.report(problem) {
                    warn!(
                        "bevy_ik_rig: FootPlanting on {}: {}",
                        hierarchy.label(*root),
                        problem.advice()
                    );
                }
            }
        }
    }
}

/// Pass 1: resolves the bones, takes the pre-IK pose (queued to be written
/// back unless the solve replaces it), rebuilds each animated leg and its
/// ground ray. `Ok(false)`: nothing to solve (disabled).
fn read_rig(
    root: Entity,
    rig: &FootPlanting,
    stale: bool,
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) -> Result<bool, IkProblem> {
    if let Some(what) = invalid_setting(rig) {
        queue_pre_ik_pose(state, hierarchy);
        return Err(IkProblem::InvalidSetting(what));
    }
    if stale {
        resolve_bones(root, rig, state, hierarchy)?;
    }
    // The animated pose (or the pose before IK, where the animation did not
    // rewrite a bone) is what the legs are read from.
    if !queue_pre_ik_pose(state, hierarchy) {
        state.bones.clear();
        return Err(IkProblem::BadJoint(root));
    }
    let legs = rig.legs.len();
    state.legs.resize(legs, LegReport::default());
    state.ground_heights.resize(legs, None);
    state.contact.resize(legs, 0.0);
    state.animated_legs.clear();
    state.rays.clear();
    let weight = rig.weight.clamp(0.0, 1.0);
    if !rig.enabled || weight == 0.0 {
        state.last_root = None;
        state.ground_heights.fill(None);
        state.pelvis_offset = 0.0;
        return Ok(false);
    }
    let up = rig.up.normalize();
    let pelvis = state.bones[0];
    let root_pose = hierarchy
        .world_pose(root)
        .ok_or(IkProblem::BadJoint(root))?;
    state.pelvis_parent = match hierarchy.parent(pelvis) {
        // The usual rig: the pelvis hangs from the root, whose pose is
        // known; no second walk up the hierarchy.
        Some(parent) if parent == root => root_pose,
        _ => hierarchy
            .parent_world_pose(pelvis)
            .ok_or(IkProblem::BadJoint(pelvis))?,
    };
    // The pelvis in its pre-IK pose, once for all the legs hung from it.
    let pelvis_world = state.pelvis_parent.child(&state.pre_ik_locals[0]);
    let root_position = root_pose.translation();
    state.floor = root_position.dot(up);
    // Smoothing starts afresh after a teleport.
    state.teleported = state
        .last_root
        .is_none_or(|last| last.distance(root_position) > rig.teleport_distance);
    if state.teleported {
        state.ground_heights.fill(None);
    }
    state.last_root = Some(root_position);
    for leg in 0..legs {
        let animated_leg = leg_chain(hierarchy, state, &pelvis_world, leg)?;
        let animated = animated_leg.poses[2].position;
        let origin = animated - up * (animated.dot(up) - state.floor) + up * rig.ray_above;
        state.animated_legs.push(animated_leg);
        state.rays.push((origin, up, rig.ray_above + rig.ray_below));
        state.legs[leg].hit = None;
    }
    Ok(true)
}

/// Pass 3: with the ground hits in, smooths the offsets, lowers the pelvis
/// and pushes each leg's two-bone chain onto `batch`, to be solved with the
/// other legs of the batch.
fn plan_rig(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    dt: f32,
    batch: &mut Vec<TwoBoneChain>,
) -> Result<(), IkProblem> {
    let up = rig.up.normalize();
    let floor = state.floor;
    let weight = rig.weight.clamp(0.0, 1.0);
    let teleported = state.teleported;
    let follow = |rate: f32| {
        if teleported {
            1.0
        } else {
            1.0 - (-rate * dt).exp()
        }
    };

    let legs = rig.legs.len();
    let mut lowest = f32::INFINITY;
    for leg in 0..legs {
        let animated_leg = &state.animated_legs[leg].poses;
        let animated = animated_leg[2].position;
        let foot_height = rig.legs[leg].foot_height.unwrap_or(rig.foot_height);
        let lift = animated.dot(up) - floor - foot_height;
        let stance = 1.0 - smoothstep(rig.swing_height, lift);
        let hit = state.legs[leg].hit;
        // The ground height is smoothed in world space, so a stance foot
        // (whose ground does not move) has no lag however the root moves;
        // a planted foot follows ten times faster than one in swing.
        let (goal, contact_goal) = match hit {
            Some(hit) => (
                hit.point
                    .dot(up)
                    .clamp(floor - rig.max_step_down, floor + rig.max_step_up),
                1.0,
            ),
            None => (floor, 0.0),
        };
        let follow = follow(rig.smoothing * (1.0 + 9.0 * stance));
        let ground_height = state.ground_heights[leg].unwrap_or(goal);
        let ground_height = ground_height + (goal - ground_height) * follow;
        state.ground_heights[leg] = Some(ground_height);
        state.contact[leg] += (contact_goal - state.contact[leg]) * follow;
        let contact = state.contact[leg];
        let offset = (ground_height - floor).clamp(-rig.max_step_down, rig.max_step_up);

        // Stance feet go onto the ground along its normal; swing feet keep
        // their animated height above it.
        let normal = hit.map_or(up, |hit| limit_tilt(up, hit.normal, rig.max_foot_tilt));
        let target =
            animated + up * (offset * contact) + (normal - up) * (foot_height * stance * contact);
        let pelvis_need = (offset * contact).min(root_drop_to_reach(animated_leg, target, up));
        state.legs[leg] = LegReport {
            hit,
            animated_ankle: animated,
            ankle_target: target,
            sole_normal: normal,
            offset,
            stance,
            pelvis_need,
            error: 0.0,
        };
        lowest = lowest.min(pelvis_need);
    }

    // Lower the pelvis as far as the most demanding foot needs (never raise
    // it by default).
    let pelvis_offset = if legs == 0 {
        0.0
    } else if rig.raise_pelvis {
        lowest
    } else {
        lowest.min(0.0)
    } * weight;
    state.pelvis_offset = pelvis_offset;
    let shift = state
        .pelvis_parent
        .affine
        .inverse()
        .transform_vector3(up * pelvis_offset);
    let pelvis_translation = state.pelvis_base + shift;
    if !pelvis_translation.is_finite() {
        return Err(IkProblem::NonFiniteResult);
    }

    for (report, animated_leg) in state.legs.iter().zip(&state.animated_legs) {
        // Moving the pelvis moves every leg below it the same way.
        let mut chain = animated_leg.poses;
        if animated_leg.below_pelvis {
            for pose in &mut chain {
                pose.position += up * pelvis_offset;
            }
        }
        let bend = chain[1].position - 0.5 * (chain[0].position + chain[2].position);
        let settings = TwoBoneSettings {
            pole: Some(chain[1].position + bend),
            ..Default::default()
        };
        batch.push(TwoBoneChain::new(chain, report.ankle_target, settings));
    }
    state.solved_pelvis = pelvis_translation;
    Ok(())
}

/// Pass 4, after the batch's legs were solved (`solved`: this rig's): turns
/// the soles to the ground, blends by `weight`, and replaces the queued
/// pre-IK pose with the result, all of it or (on a non-finite rotation)
/// none of it.
fn finish_rig(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    solved: &[TwoBoneChain],
) -> Result<(), IkProblem> {
    let up = rig.up.normalize();
    let weight = rig.weight.clamp(0.0, 1.0);
    for (leg, solved) in solved.iter().enumerate() {
        let report = &mut state.legs[leg];
        report.error = solved.report.error;
        let mut chain = solved.joints;
        // Sole to the ground, in stance only.
        let tilt = Quat::from_rotation_arc(up, report.sole_normal);
        let tilt = Quat::IDENTITY.slerp(tilt, report.stance * state.contact[leg]);
        let animated_foot_rotation = state.animated_legs[leg].poses[2].rotation;
        let foot_turn = tilt * animated_foot_rotation * chain[2].rotation.inverse();
        rotate_joint(&mut chain, 2, foot_turn);

        for (index, pose) in chain.iter().enumerate() {
            let record = &state.records[3 * leg + index];
            let solved = pose.local_rotation();
            let rotation = if weight >= 1.0 {
                solved
            } else {
                record.base.slerp(solved, weight).normalize()
            };
            if !rotation.is_finite() {
                // The queued pre-IK pose stays, for every bone.
                for (pending, record) in state.pending_rotations.iter_mut().zip(&state.records) {
                    *pending = record.base;
                }
                return Err(IkProblem::NonFiniteResult);
            }
            state.pending_rotations[3 * leg + index] = rotation;
        }
    }
    state.pending_pelvis = state.solved_pelvis;
    Ok(())
}

fn invalid_setting(rig: &FootPlanting) -> Option<&'static str> {
    let lengths = [
        rig.foot_height,
        rig.ray_above,
        rig.ray_below,
        rig.max_step_up,
        rig.max_step_down,
        rig.swing_height,
        rig.teleport_distance,
    ];
    let leg_heights = rig.legs.iter().filter_map(|leg| leg.foot_height);
    if !lengths
        .iter()
        .copied()
        .chain(leg_heights)
        .all(|l| l.is_finite() && l >= 0.0)
    {
        Some(
            "a length (foot_height, ray_above, ray_below, max_step_up/down, swing_height, teleport_distance) is negative or not finite",
        )
    } else if !(rig.smoothing.is_finite() && rig.smoothing > 0.0) {
        Some("`smoothing` must be a positive rate (1/s)")
    } else if !rig.weight.is_finite() {
        Some("`weight` is not finite (use 0 to 1)")
    } else if !rig.max_foot_tilt.is_finite() {
        Some("`max_foot_tilt` is not finite")
    } else if !rig.up.is_finite() || rig.up.length_squared() < 1e-12 {
        Some("`up` must be a finite, non-zero vector")
    } else {
        None
    }
}

/// `0` at and below 0, `1` at and above `edge`, smooth in between.
fn smoothstep(edge: f32, x: f32) -> f32 {
    if edge <= 0.0 {
        return if x > 0.0 { 1.0 } else { 0.0 };
    }
    let t = (x / edge).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `normal`, turned back toward `up` so it leans at most `max_tilt`.
fn limit_tilt(up: Vec3, normal: Vec3, max_tilt: f32) -> Vec3 {
    let angle = up.angle_between(normal);
    if angle <= max_tilt || angle < 1e-6 {
        return normal;
    }
    let axis = up.cross(normal).try_normalize().unwrap_or(Vec3::X);
    Quat::from_axis_angle(axis, max_tilt.max(0.0)) * up
}

/// World poses of leg `leg` in its pre-IK pose, rebuilt this frame, and
/// whether the pelvis is among the hip's ancestors. `pelvis_world` is the
/// pelvis' own pre-IK world pose.
fn leg_chain(
    hierarchy: &HierarchyReader,
    state: &FootPlantingState,
    pelvis_world: &WorldPose,
    leg: usize,
) -> Result<AnimatedLeg, IkProblem> {
    let pelvis = state.bones[0];
    let bones = 1 + 3 * leg..4 + 3 * leg;
    let hip = state.bones[bones.start];
    let mut below_pelvis = false;
    // A rig bone's local transform is its pre-IK one, read this frame.
    let pre_ik = |entity: Entity, transform: &Transform| {
        state
            .bones
            .iter()
            .position(|&bone| bone == entity)
            .map_or(*transform, |index| state.pre_ik_locals[index])
    };
    let parent = match hierarchy.parent(hip) {
        // The usual rig: the thigh hangs from the pelvis, whose pose is
        // already known; no walk up the hierarchy.
        Some(parent) if parent == pelvis => {
            below_pelvis = true;
            *pelvis_world
        }
        Some(parent) => {
            let mut ancestor = Some(parent);
            for _ in 0..64 {
                match ancestor {
                    Some(entity) if entity == pelvis => {
                        below_pelvis = true;
                        break;
                    }
                    Some(entity) => ancestor = hierarchy.parent(entity),
                    None => break,
                }
            }
            hierarchy
                .world_pose_with(parent, pre_ik)
                .ok_or(IkProblem::BadJoint(hip))?
        }
        None => WorldPose::IDENTITY,
    };
    let mut poses = [JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY); 3];
    let mut current = parent;
    for ((pose, &entity), local) in poses
        .iter_mut()
        .zip(&state.bones[bones.clone()])
        .zip(&state.pre_ik_locals[bones])
    {
        let world = current.child(local);
        if !(world.affine.is_finite() && world.rotation.is_finite()) {
            return Err(IkProblem::BadJoint(entity));
        }
        *pose = JointPose::new(world.translation(), world.rotation, current.rotation);
        current = world;
    }
    Ok(AnimatedLeg {
        poses,
        below_pelvis,
    })
}

/// Finds the rig's bones and checks each leg is a parent path.
fn resolve_bones(
    root: Entity,
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    // The bones resolved before go back to their pre-IK pose.
    queue_pre_ik_pose(state, hierarchy);
    state.released_pelvis = state
        .bones
        .first()
        .map(|&pelvis| (pelvis, state.pending_pelvis));
    state.released.clear();
    state.released.extend(
        state
            .records
            .iter()
            .zip(&state.pending_rotations)
            .map(|(record, rotation)| (record.entity, *rotation)),
    );
    state.bones.clear();
    state.records.clear();
    let find = |bone: &BoneRef| -> Result<Entity, IkProblem> {
        match bone {
            BoneRef::Entity(entity) => Ok(*entity),
            BoneRef::Name(name) => hierarchy
                .find_named_descendant(root, name)
                .ok_or(IkProblem::BoneNotFound),
        }
    };
    let mut bones = vec![find(&rig.pelvis)?];
    for leg in &rig.legs {
        let [hip, knee, ankle] = [find(&leg.hip)?, find(&leg.knee)?, find(&leg.ankle)?];
        if hierarchy.parent(ankle) != Some(knee) || hierarchy.parent(knee) != Some(hip) {
            return Err(IkProblem::LegNotAChain);
        }
        bones.extend([hip, knee, ankle]);
    }
    for &bone in &bones {
        let transform = hierarchy
            .transforms
            .get(bone)
            .map_err(|_| IkProblem::BadJoint(bone))?;
        if bone == bones[0] {
            state.pelvis_base = transform.translation;
            state.pelvis_written = transform.translation;
        } else {
            state.records.push(JointRecord {
                entity: bone,
                base: transform.rotation,
                written: transform.rotation,
            });
        }
    }
    state.bones = bones;
    state.bone_refs = rig.bones().cloned().collect();
    state.ground_heights.clear();
    state.contact.clear();
    state.last_root = None;
    Ok(())
}

/// Takes in whatever the animation wrote since IK did, keeps each bone's
/// pre-IK local transform (`pre_ik_locals`: the legs are rebuilt from
/// them), and queues the pre-IK pose as what the write pass puts back (the
/// solve replaces it). `false` when a bone has gone.
fn queue_pre_ik_pose(state: &mut FootPlantingState, hierarchy: &HierarchyReader) -> bool {
    let mut all_there = true;
    state.pre_ik_locals.clear();
    if let Some(&pelvis) = state.bones.first() {
        match hierarchy.transforms.get(pelvis) {
            Ok(transform) => {
                let base = pre_ik_value(
                    transform.translation,
                    &mut state.pelvis_base,
                    state.pelvis_written,
                );
                state.pending_pelvis = base;
                state.pre_ik_locals.push(transform.with_translation(base));
            }
            Err(_) => {
                all_there = false;
                state.pre_ik_locals.push(Transform::IDENTITY);
            }
        }
    }
    state.pending_rotations.clear();
    for record in &mut state.records {
        let (rotation, local) = match hierarchy.transforms.get(record.entity) {
            Ok(transform) => {
                let rotation = record.pre_ik(transform.rotation);
                (rotation, transform.with_rotation(rotation))
            }
            Err(_) => {
                all_there = false;
                (record.base, Transform::IDENTITY)
            }
        };
        state.pending_rotations.push(rotation);
        state.pre_ik_locals.push(local);
    }
    all_there
}

/// Queues each rig's pending pose (the solved pose, or the pre-IK one)
/// into `writes`, its batch's buffer, while the rigs' states are in the
/// cache: the write pass then reads the buffers, not every state again.
fn queue_pending_poses(rigs: &mut [RigItem<'_>], writes: &mut Vec<BoneWrite>) {
    for (_, _, state) in rigs {
        queue_pending_pose(state, writes);
    }
}

/// The pelvis translation and leg rotations pending for this rig, and the
/// pose given back to the bones of its previous resolution.
fn queue_pending_pose(state: &mut FootPlantingState, writes: &mut Vec<BoneWrite>) {
    if let Some((pelvis, translation)) = state.released_pelvis.take() {
        writes.push(BoneWrite::Translation(pelvis, translation));
    }
    writes.extend(
        state
            .released
            .drain(..)
            .map(|(entity, rotation)| BoneWrite::Rotation(entity, rotation)),
    );
    if let Some(&pelvis) = state.bones.first() {
        writes.push(BoneWrite::Translation(pelvis, state.pending_pelvis));
        state.pelvis_written = state.pending_pelvis;
    }
    for (record, &rotation) in state.records.iter_mut().zip(&state.pending_rotations) {
        writes.push(BoneWrite::Rotation(record.entity, rotation));
        record.written = rotation;
    }
}

/// The write pass, in rig order; change detection is touched only where a
/// value changes.
fn write_bones(writes: impl Iterator<Item = BoneWrite>, hierarchy: &mut IkHierarchy) {
    for write in writes {
        match write {
            BoneWrite::Rotation(entity, rotation) => write_rotation(hierarchy, entity, rotation),
            BoneWrite::Translation(entity, translation) => {
                if let Ok(mut transform) = hierarchy.transforms.get_mut(entity)
                    && transform.translation != translation
                {
                    transform.translation = translation;
                }
            }
        }
    }
}

/// When a [`FootPlanting`] goes, its character gets its animated pose back.
pub(crate) fn release_removed_rig(
    remove: On<Remove, FootPlanting>,
    mut states: Query<&mut FootPlantingState>,
    mut hierarchy: IkHierarchy,
) {
    if let Ok(mut state) = states.get_mut(remove.entity) {
        queue_pre_ik_pose(&mut state, &hierarchy.reader());
        let mut writes = Vec::new();
        queue_pending_pose(&mut state, &mut writes);
        write_bones(writes.into_iter(), &mut hierarchy);
        state.bones.clear();
        state.records.clear();
    }
}
