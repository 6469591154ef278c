//! The foot planting system (see the module docs for the steps): the
//! ECS side. Reading the animated legs, casting the rays and writing the
//! bones are here; where the feet and the pelvis go is
//! [`plan`](super::plan)'s, and the bones' pre-IK pose and writes are the
//! [pose ledger](crate::pose_ledger)'s.

use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::entity::Entity;
use bevy::ecs::system::{Local, Query, Res, ResMut, StaticSystemParam};
use bevy::log::info;
use bevy::math::{Affine3A, Mat3A, Quat, Vec3};
use bevy::platform::time::Instant;
use bevy::time::Time;
use bevy::transform::components::Transform;

use super::component::{
    AnimatedLeg, BoneRef, FootControl, FootPlanting, FootPlantingState, LegReport, RigPass,
    SettingsCheck,
};
use super::ground::{GroundHit, GroundQuery, facing_up};
use super::plan::{
    FootLock, LegPose, LegSmoothing, RigFrameInput, RootTrack, leg_problem, pelvis_offset,
    plan_leg, tilt_sole,
};
use crate::batches::{CacheLine, drain_in_order, frames_for, reuse_vec, solve_in_batches};
use crate::hierarchy::{
    ForwardKinematics, HierarchyReader, MAX_DEPTH, UniformPose, WorldPose, carried_local,
    uniform_scale,
};
use crate::pose_ledger::{
    BoneEntry, BoneWrite, Channels, LocalPose, PoseLedger, PoseWriter, blend_rotation,
    queue_together,
};
use crate::problem::{IkProblem, ProblemChange, ProblemChanges};

/// How long no leg of a rig may miss the ground before it says so
/// ([`IkProblem::NoGroundHit`]): longer than any jump.
const NO_GROUND_WARNING_SECONDS: f32 = 1.0;
use crate::scaled::{ScaledStart, scaled_ancestor};
use crate::solvers::{
    JointPose, TwoBoneChain, chain_reach, direction, end_with_locals, solve_keeping_bend_ratio,
    solve_two_bone, solve_two_bone_many, straighten_locked_knee, straighten_nearly_straight_leg,
};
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
pub(crate) fn plant_feet<G: GroundQuery>(
    time: Res<Time>,
    mut rigs: Query<(Entity, Ref<FootPlanting>, &mut FootPlantingState)>,
    mut ground: StaticSystemParam<G>,
    mut writer: PoseWriter,
    mut scratch: Local<RigScratch>,
    mut changes: ResMut<ProblemChanges>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let dt = time.delta_secs();
    let ground_problem = G::problem(&ground);
    let ground_problem = ground_problem.as_ref();
    let RigScratch {
        items,
        frames,
        tasks,
        writes,
    } = &mut *scratch;
    let mut list: Vec<RigItem<'_>> = reuse_vec(core::mem::take(items));
    let frames = frames_for(frames, rigs.iter().len());
    list.extend(
        rigs.iter_mut()
            .zip(frames)
            .map(|((root, rig, state), frame)| RigItem {
                root,
                rig,
                state: state.into_inner(),
                frame,
            }),
    );
    let reader = writer.hierarchy.reader();
    if let Some(shared) = G::shared(&ground) {
        solve_in_batches(&mut list, writes, tasks, |rigs, writes, task| {
            plant_batch(rigs, writes, task, dt, &reader, |item| {
                read_rig_pass(item, dt, &reader);
                cast_rays(item, ground_problem, |origin, up, distance| {
                    shared.cast_down(origin, up, distance)
                });
            });
        });
    } else {
        // The read pass queues no writes.
        solve_in_batches(&mut list, writes, tasks, |rigs, _, _| {
            for item in rigs {
                read_rig_pass(item, dt, &reader);
            }
        });
        for item in &mut list {
            cast_rays(item, ground_problem, |origin, up, distance| {
                G::cast_down(&mut ground, origin, up, distance)
            });
        }
        solve_in_batches(&mut list, writes, tasks, |rigs, writes, task| {
            plant_batch(rigs, writes, task, dt, &reader, |_| {});
        });
    }
    *items = reuse_vec(list);
    writer.write(drain_in_order(writes));
    for task in tasks.iter_mut() {
        changes.pending.append(&mut task.0.changes);
    }
    record_ik_time(timings, IkPhase::FootPlanting, started);
}

/// A rig as [`plant_feet`] hands it around: its root, its settings, its
/// state and its frame's scratch.
pub(crate) struct RigItem<'a> {
    root: Entity,
    rig: Ref<'a, FootPlanting>,
    state: &'a mut FootPlantingState,
    frame: &'a mut RigFrame,
}

/// What a rig's passes hand each other within one frame.
#[derive(Default)]
pub(crate) struct RigFrame {
    outcome: RigPass,
    /// What reading the rig found questionable (its legs still solve).
    read_warning: Option<IkProblem>,
    /// The animation's floor (the root's height along up).
    floor: f32,
    teleported: bool,
    /// See [`RigFrameInput::root_moving`].
    root_moving: bool,
    /// The world pose of the pelvis' parent.
    pelvis_parent: WorldPose,
    /// How far along up the legs are solved with the pelvis moved: all
    /// the way, whatever the weight (their turns are blended by it).
    solved_pelvis_offset: f32,
    /// The character's forward, world space: where straight legs bend.
    forward: Vec3,
    /// Each bone's local transform in its pre-IK pose (aligned with the
    /// state's ledger).
    pre_ik_locals: Vec<Transform>,
    animated_legs: Vec<AnimatedLeg>,
    /// Per leg: ray origin, up, length.
    rays: Vec<(Vec3, Vec3, f32)>,
    /// The planned pelvis translation, written once the legs are solved.
    pelvis_translation: Vec3,
    /// Each leg solved, its sole turned to the ground.
    solved_legs: Vec<[JointPose; 3]>,
    /// Each leg's ankle (world position and rotation) as written: blended
    /// by `weight`, and measured with the full transforms under a scale.
    /// What carries its foot control bone.
    written_ankles: Vec<(Vec3, Quat)>,
    /// Each foot control bone (aligned with the state's `feet`) as found.
    pre_ik_feet: Vec<FootFrame>,
    /// Each foot control bone's pose to write.
    solved_feet: Vec<LocalPose>,
    /// Each hock (aligned with the state's `hocks`): its local transform
    /// before IK, then its solved world pose.
    pre_ik_hocks: Vec<Transform>,
    solved_hocks: Vec<JointPose>,
    /// The entity whose non-uniform or mirroring scale is on or above the
    /// rig's bones, if one is: each leg's result is then measured, and
    /// corrected, with the full transforms (in `scaled_leg`, one leg after
    /// another).
    scaled: Option<Entity>,
    scaled_leg: ScaledStart,
}

/// A foot control bone ([`FootControl`]) as found this frame.
#[derive(Clone, Copy, Default)]
struct FootFrame {
    /// Its local transform before IK.
    local: Transform,
    /// The world pose of its parent.
    parent: WorldPose,
    /// The pelvis is among its ancestors (moving it moves the bone).
    below_pelvis: bool,
    /// Its parent's frame is [flattened](WorldPose::flattened): it is left
    /// as it is.
    flattened: bool,
}

/// [`plant_feet`]'s buffers, kept across frames so a frame allocates
/// nothing: the frame's rigs (empty between frames), each rig's frame
/// scratch, each task's scratch and each batch's queued writes.
#[derive(Default)]
pub(crate) struct RigScratch {
    items: Vec<RigItem<'static>>,
    frames: Vec<RigFrame>,
    tasks: Vec<CacheLine<RigTask>>,
    writes: Vec<CacheLine<Vec<BoneWrite>>>,
}

/// A task's scratch, for one batch after another.
#[derive(Default)]
pub(crate) struct RigTask {
    /// The batch's legs, solved together.
    legs: Vec<TwoBoneChain>,
    /// The rigs whose problem changed, since the system last looked.
    changes: Vec<ProblemChange>,
}

/// Passes 3 and 4 for a batch of rigs, each rig first given to `read` (for
/// passes 1 and 2, when they run in the same batch), the batch's writes
/// queued into `writes`.
fn plant_batch(
    rigs: &mut [RigItem<'_>],
    writes: &mut Vec<BoneWrite>,
    task: &mut RigTask,
    dt: f32,
    hierarchy: &HierarchyReader,
    mut read: impl FnMut(&mut RigItem<'_>),
) {
    task.legs.clear();
    for item in rigs.iter_mut() {
        read(item);
        plan_rig_pass(item, dt, &mut task.legs, hierarchy);
    }
    solve_planned_rigs(rigs, task, writes, hierarchy);
}

/// Pass 1 for one rig: [`read_rig`], its outcome kept for the next passes.
fn read_rig_pass(item: &mut RigItem<'_>, dt: f32, hierarchy: &HierarchyReader) {
    let RigItem {
        root,
        rig,
        state,
        frame,
    } = item;
    // First frame, a bone gone, or other bones named: find them (again).
    let afresh = core::mem::take(&mut state.read_afresh);
    let edited = rig.is_changed() || afresh;
    let stale =
        state.ledger.len() != 1 + 3 * rig.legs.len() || (edited && !state.resolved_from(rig));
    if edited || state.settings_check.is_none() {
        state.settings_check = Some(match invalid_setting(rig) {
            Some(what) => SettingsCheck::Invalid(what),
            None => SettingsCheck::Valid,
        });
    }
    frame.outcome = match read_rig(*root, rig, stale, state, frame, dt, hierarchy) {
        Ok(true) => RigPass::Read(frame.read_warning.take()),
        Ok(false) => RigPass::Idle,
        Err(problem) => RigPass::Failed(problem),
    };
}

/// Pass 2 for one rig: casts its legs' rays with `cast` and keeps the
/// hits (normals made unit and facing up; a non-finite hit is reported
/// and dropped).
/// When no ray hit and the ground has a problem (`ground_problem`: nothing
/// to cast against), that is the rig's warning.
fn cast_rays(
    item: &mut RigItem<'_>,
    ground_problem: Option<&IkProblem>,
    mut cast: impl FnMut(Vec3, Vec3, f32) -> Option<GroundHit>,
) {
    let RigItem {
        rig, state, frame, ..
    } = item;
    if !matches!(frame.outcome, RigPass::Read(_)) {
        return;
    }
    for (leg, ray) in frame.rays.iter().enumerate() {
        state.legs[leg].hit = match cast(ray.0, ray.1, ray.2) {
            Some(hit) if !(hit.point.is_finite() && hit.normal.is_finite()) => {
                // (After a warning of the rig's own, read this frame: what
                // is wrong with its set-up is said first.)
                if let RigPass::Read(warning) = &mut frame.outcome {
                    warning.get_or_insert(IkProblem::NonFiniteGround);
                }
                None
            }
            hit => hit.map(|mut hit| {
                let normal = hit.normal.try_normalize().unwrap_or(rig.up.normalize());
                // (For every ground: a custom one may give a back face's.)
                hit.normal = facing_up(normal, ray.1);
                hit
            }),
        };
    }
    if let (Some(problem), RigPass::Read(warning @ None)) = (ground_problem, &mut frame.outcome)
        && state.legs.iter().all(|leg| leg.hit.is_none())
    {
        *warning = Some(problem.clone());
    }
}

/// Pass 3 for one rig: [`plan_rig`] if its legs were read, its legs
/// queued into `legs` (its batch's legs).
fn plan_rig_pass(
    item: &mut RigItem<'_>,
    dt: f32,
    legs: &mut Vec<TwoBoneChain>,
    hierarchy: &HierarchyReader,
) {
    if let RigPass::Read(warning) = &mut item.frame.outcome {
        let mut warning = warning.take();
        let state = &mut *item.state;
        note_ground(state, dt, hierarchy);
        // A rig that has found no ground for a second says so.
        if state.legs.iter().all(|leg| leg.hit.is_none()) {
            state.unhit_for += dt;
        } else {
            state.unhit_for = 0.0;
        }
        if state.unhit_for >= NO_GROUND_WARNING_SECONDS {
            warning = warning.or(Some(IkProblem::NoGroundHit));
        }
        let first_leg = legs.len();
        item.frame.outcome = match plan_rig(&item.rig, item.state, item.frame, dt, legs) {
            Ok(()) => RigPass::Planned { warning, first_leg },
            Err(problem) => {
                legs.truncate(first_leg);
                RigPass::Failed(problem)
            }
        };
    }
}

/// Each held foot whose ground entity (last frame's hit's) moved since
/// (a platform, a deck) moves and turns with it, and the leg's smoothed
/// ground height rises and falls with it (smoothed in world space, it
/// would lag a lift): before the rays are cast, so a held foot's goes
/// down where the ground has carried it. Returns the motion of the ground
/// the feet stand on (a held foot's first), which carries the root too.
fn carry_on_moving_ground(
    state: &mut FootPlantingState,
    up: Vec3,
    hierarchy: &HierarchyReader,
) -> Option<Affine3A> {
    // The ground that carries the root: a held foot's first, moved or not
    // (a foot on a drifting boat does not move a root standing on a pier),
    // then a moved one's.
    let mut carried: Option<(Affine3A, (bool, bool))> = None;
    let mut carry_by = |motion: Affine3A, rank: (bool, bool)| {
        if carried.is_none_or(|(_, best)| rank > best) {
            carried = Some((motion, rank));
        }
    };
    for (report, smoothing) in state.legs.iter().zip(&mut state.smoothing) {
        let Some((entity, before)) = smoothing.ground else {
            continue;
        };
        let Some(now) = hierarchy.world_pose(entity).map(|pose| pose.affine) else {
            smoothing.ground = None;
            continue;
        };
        let held = smoothing.lock.held.is_some();
        if now == before {
            carry_by(Affine3A::IDENTITY, (held, false));
            continue;
        }
        let motion = now * before.inverse();
        if !motion.is_finite() {
            // (A ground entity posed NaN, or scaled to nothing, for a
            // frame: no motion to carry, and none to lose the foot's
            // ground height to for good.)
            smoothing.ground = None;
            continue;
        }
        carry_by(motion, (held, true));
        smoothing.lock.carry(motion);
        // (The point hit last frame, where the ground has it now.)
        if let (Some(height), Some(hit)) = (&mut smoothing.ground_height, report.hit) {
            *height += (motion.transform_point3(hit.point) - hit.point).dot(up);
        }
        smoothing.ground = Some((entity, now));
    }
    carried
        .map(|(motion, _)| motion)
        .filter(|&motion| motion != Affine3A::IDENTITY)
}

/// Each leg's ground entity (this frame's hit's) and its world transform,
/// noted for the next frame's [`carry_on_moving_ground`] (which has this
/// frame's transform of last frame's entity already: the usual case).
fn note_ground(state: &mut FootPlantingState, dt: f32, hierarchy: &HierarchyReader) {
    for (report, smoothing) in state.legs.iter().zip(&mut state.smoothing) {
        let entity = report.hit.and_then(|hit| hit.entity);
        if entity.is_some() && entity == smoothing.ground.map(|(kept, _)| kept) {
            continue;
        }
        // A ray that misses for a moment keeps the ground it was on (see
        // `GROUND_MISS_GRACE`), and with it the ground's motion.
        if report.hit.is_none() && smoothing.keeps_missed_ground(dt) {
            continue;
        }
        smoothing.ground =
            entity.and_then(|entity| Some((entity, hierarchy.world_pose(entity)?.affine)));
    }
}

/// Pass 4 for a batch: its planned legs solved together, then each rig
/// finished ([`finish_rig`]: its solved pose queued; a rig that did not
/// solve queues nothing and keeps its pre-IK pose) and the frame's
/// outcome reported (each problem warned about once).
fn solve_planned_rigs(
    rigs: &mut [RigItem<'_>],
    task: &mut RigTask,
    writes: &mut Vec<BoneWrite>,
    hierarchy: &HierarchyReader,
) {
    let RigTask { legs, changes } = task;
    solve_two_bone_many(legs);
    for RigItem {
        root,
        rig,
        state,
        frame,
    } in rigs
    {
        let off = matches!(frame.outcome, RigPass::Idle);
        let outcome = match core::mem::take(&mut frame.outcome) {
            RigPass::Planned { warning, first_leg } => {
                let solved = &legs[first_leg..first_leg + rig.legs.len()];
                finish_rig(rig, state, frame, solved, writes).map(|scaled| scaled.or(warning))
            }
            RigPass::Read(warning) => Ok(warning),
            RigPass::Idle => Ok(None),
            RigPass::Failed(problem) => Err(problem),
        };
        if off || outcome.is_err() {
            // Nothing planted or moved: no report says otherwise.
            state.legs.clear();
            state.pelvis_offset = 0.0;
        }
        if outcome.is_err() {
            // Nothing is held through a frame that planted nothing: the
            // rig starts afresh when it works again, as after a teleport
            // (a foot held before an invalid setting was mended was let go
            // metres behind the walking character, and swept after it).
            state.last_root = None;
            forget_ground(state);
        }
        let problem = outcome.unwrap_or_else(Some);
        state.log.record(
            problem,
            "FootPlanting",
            *root,
            &|entity| hierarchy.label(entity),
            None,
            changes,
        );
    }
}

/// Pass 1: resolves the bones, takes the pre-IK pose, rebuilds each
/// animated leg and its ground ray. `Ok(false)`: nothing to solve
/// (disabled).
fn read_rig(
    root: Entity,
    rig: &FootPlanting,
    stale: bool,
    state: &mut FootPlantingState,
    frame: &mut RigFrame,
    dt: f32,
    hierarchy: &HierarchyReader,
) -> Result<bool, IkProblem> {
    frame.read_warning = None;
    if let Some(SettingsCheck::Invalid(what)) = state.settings_check {
        take_pre_ik_pose(state, frame, hierarchy);
        return Err(IkProblem::InvalidSetting(what));
    }
    // (A skeleton swapped for one of the same names, a bone of it
    // despawned, is found again now, not checked as it was.)
    let stale = stale
        || (!hierarchy.unchanged_since(state.hierarchy_epoch) && bone_lost(root, state, hierarchy));
    if stale {
        state.hierarchy_epoch = None;
        resolve_bones(root, rig, state, hierarchy)?;
        state.hierarchy_epoch = hierarchy.epoch();
    } else {
        recheck_legs(state, hierarchy)?;
    }
    // The animated pose (or the pose before IK, where the animation did not
    // rewrite a bone) is what the legs are read from.
    if !take_pre_ik_pose(state, frame, hierarchy) {
        // A bone has gone: the bones are found again next frame (the
        // others, not written, keep their pre-IK pose).
        state.ledger.clear();
        return Err(IkProblem::BadJoint(root));
    }
    let legs = rig.legs.len();
    state.legs.resize(legs, LegReport::default());
    state.smoothing.resize(legs, LegSmoothing::default());
    frame.animated_legs.clear();
    frame.rays.clear();
    let weight = rig.weight.clamp(0.0, 1.0);
    if !rig.enabled || weight == 0.0 {
        state.last_root = None;
        forget_ground(state);
        return Ok(false);
    }
    let up = rig.up.normalize();
    let pelvis = state.ledger.entries()[0].entity;
    let (root_pose, root_uniform) = hierarchy
        .world_pose_and_scale(root)
        .ok_or(IkProblem::BadJoint(root))?;
    let (pelvis_parent, uniform_above) = match hierarchy.parent(pelvis) {
        // The usual rig: the pelvis hangs from the root, whose pose is
        // known; no second walk up the hierarchy.
        Some(parent) if parent == root => (root_pose, root_uniform),
        _ => hierarchy
            .parent_world_pose_and_scale(pelvis)
            .ok_or(IkProblem::BadJoint(pelvis))?,
    };
    frame.pelvis_parent = pelvis_parent;
    for (foot, entry) in frame.pre_ik_feet.iter_mut().zip(state.feet.entries()) {
        (foot.parent, _, foot.below_pelvis) = match hierarchy.parent(entry.entity) {
            Some(parent) => {
                pose_under(hierarchy, parent, pelvis).ok_or(IkProblem::BadJoint(entry.entity))?
            }
            None => (WorldPose::IDENTITY, true, false),
        };
        foot.flattened = foot.parent.flattened();
        if foot.flattened && frame.read_warning.is_none() {
            // A control hidden by a zero scale: the leg is planted without it.
            let flattening = hierarchy.flattening_above(entry.entity);
            frame.read_warning = Some(IkProblem::FollowerScaledToZero(flattening));
        }
    }
    // The bone whose non-uniform scale bends the legs' space, if one does:
    // above the pelvis, or one of the rig's bones or hocks.
    let non_uniform = |ledger: &PoseLedger, locals: &[Transform]| {
        ledger
            .entries()
            .iter()
            .zip(locals)
            .find(|(_, local)| !uniform_scale(local.scale))
            .map(|(entry, _)| entry.entity)
    };
    frame.scaled = if !uniform_above {
        Some(scaled_ancestor(pelvis, hierarchy))
    } else {
        non_uniform(&state.ledger, &frame.pre_ik_locals)
            .or_else(|| non_uniform(&state.hocks, &frame.pre_ik_hocks))
    };
    // The pelvis in its pre-IK pose, once for all the legs hung from it.
    let pelvis_world = frame.pelvis_parent.child(&frame.pre_ik_locals[0]);
    let root_position = root_pose.translation();
    frame.floor = root_position.dot(up);
    // (Under a mirror the root's axes are not its rotation's: the
    // character faces along its linear part's forward.)
    let forward = if root_pose.affine.matrix3.determinant() < 0.0 {
        root_pose.affine.transform_vector3(rig.forward)
    } else {
        root_pose.rotation * rig.forward
    };
    frame.forward = forward.try_normalize().unwrap_or(Vec3::Z);
    if frame.forward.cross(up).length_squared() < 1e-6 {
        // (Within 1e-3 rad of it; `forward` is the root's, `up` the
        // world's: a turned root can put one along the other.)
        return Err(IkProblem::InvalidSetting(
            "`forward`, turned with the root, lies along `up`: the knees would have no forward to bend toward, nor held feet a yaw to keep; give the character's forward (in the root's frame), across up",
        ));
    }
    // Smoothing starts afresh after a teleport.
    frame.teleported = state.last_root.is_none_or(
        |RootTrack {
             last: (last, _), ..
         }| {
            // (A root that was not finite is a teleport when it comes back.)
            let moved = last.distance(root_position);
            moved > rig.teleport_distance || moved.is_nan()
        },
    );
    if frame.teleported {
        forget_ground(state);
    }
    // A root the ground carries (a deck, a turntable) moves over it only
    // as far as it moved on it: last frame's root is carried along.
    if let Some(motion) = carry_on_moving_ground(state, up, hierarchy)
        && let Some(track) = &mut state.last_root
    {
        track.carry(motion);
    }
    let now = (root_position, frame.forward);
    frame.root_moving = !frame.teleported
        && state
            .last_root
            .is_some_and(|track| track.moving(&rig.locking, up, now, dt));
    state.last_root = Some(match state.last_root {
        Some(track) if !frame.teleported => track.after(now, dt),
        _ => RootTrack::new(now),
    });
    for leg in 0..legs {
        let (animated_leg, scaled_above_hip) =
            leg_chain(hierarchy, state, frame, &pelvis_world, leg)?;
        // A non-uniform scale on a hip's way up (a node the thighs hang
        // from) bends that leg's space too.
        frame.scaled = frame.scaled.or(scaled_above_hip);
        // (Before a hidden foot control: the rig's own set-up is wrong.)
        let told = frame.read_warning.as_ref();
        if !animated_leg.below_pelvis
            && told.is_none_or(|told| matches!(told, IkProblem::FollowerScaledToZero(_)))
        {
            frame.read_warning = Some(IkProblem::PelvisNotAboveHip {
                leg,
                hip: state.ledger.entries()[1 + 3 * leg].entity,
            });
        }
        // The ray goes down where the foot will be: where the animation
        // puts it, or where it is held or being let go. A planted ankle
        // stands off its sole's contact along the sole's normal (see
        // `plan_leg`'s target); under an animated foot the ray meets the
        // ground at that contact, so under a held one it is cast there too
        // (last frame's normal and stance), not under the ankle, which on
        // a slope is higher or lower ground. A foot being let go moves
        // with the animation and blends back: the ray goes down where the
        // blend puts it this frame, not where it was put last frame.
        let animated = animated_leg.poses[2].position;
        let lock = &state.smoothing[leg].lock;
        let releasing = lock.release.is_some() && rig.locking.enabled;
        let under = match lock.placed {
            _ if frame.teleported => animated,
            // (Back on the animated foot if the blend ends this frame.)
            _ if releasing => {
                animated
                    + lock
                        .release_offset_after(&rig.locking, dt)
                        .unwrap_or(Vec3::ZERO)
            }
            // (Locking just turned off: the foot goes where the
            // animation puts it this frame.)
            Some(placed) if rig.locking.enabled => {
                let report = &state.legs[leg];
                let standoff =
                    rig.foot_height_of(leg) * report.stance * state.smoothing[leg].contact;
                placed - (report.sole_normal - up) * standoff
            }
            _ => animated,
        };
        let origin = under - up * (under.dot(up) - frame.floor) + up * rig.ray_above;
        frame.animated_legs.push(animated_leg);
        frame.rays.push((origin, up, rig.ray_above + rig.ray_below));
        state.legs[leg].hit = None;
    }
    Ok(true)
}

/// Forgets the ground under every foot (the next hit is taken at once) and
/// lets every held foot go.
fn forget_ground(state: &mut FootPlantingState) {
    for smoothing in &mut state.smoothing {
        smoothing.ground_height = None;
        smoothing.lock = FootLock::FREE;
        smoothing.last_ground = None;
        smoothing.ground = None;
    }
}

/// Pass 3: with the ground hits in, plans each leg and the pelvis
/// ([`plan`](super::plan)) and pushes each leg's two-bone chain onto
/// `batch`, to be solved with the other legs of the batch.
fn plan_rig(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    frame: &mut RigFrame,
    dt: f32,
    batch: &mut Vec<TwoBoneChain>,
) -> Result<(), IkProblem> {
    let up = rig.up.normalize();
    let input = RigFrameInput {
        up,
        floor: frame.floor,
        dt,
        teleported: frame.teleported,
        forward: frame.forward,
        root_moving: frame.root_moving,
    };
    for leg in 0..rig.legs.len() {
        let animated = &frame.animated_legs[leg];
        let pose = match animated.hock {
            Some(hock) => LegPose::with_hock(animated.poses, hock.position),
            None => LegPose::two_segment(animated.poses),
        };
        state.legs[leg] = plan_leg(
            rig,
            input,
            rig.foot_height_of(leg),
            &pose,
            state.legs[leg].hit,
            &mut state.smoothing[leg],
        );
        state.legs[leg].foot_control =
            state.foot_of_leg[leg].map(|foot| state.feet.entries()[foot].entity);
        state.legs[leg].ray_start = frame.rays[leg].0;
    }
    let weight = rig.weight.clamp(0.0, 1.0);
    // The legs are solved from the pelvis moved all the way, and their
    // turns then blended by `weight` as the pelvis's move is: below full
    // weight the character is part of the way to the planted pose, its
    // legs between their animated and planted shapes (solved from the
    // pelvis moved part of the way, then blended again, the feet would go
    // farther than the pelvis: 3/4 of the way at half weight).
    let full_offset = pelvis_offset(
        state.legs.iter().map(|leg| leg.pelvis_need),
        rig.raise_pelvis,
        1.0,
    );
    let pelvis_offset = full_offset * weight;
    state.pelvis_offset = pelvis_offset;
    frame.solved_pelvis_offset = full_offset;
    let shift = frame
        .pelvis_parent
        .affine
        .inverse()
        .transform_vector3(up * pelvis_offset);
    frame.pelvis_translation = state.ledger.entries()[0].base_translation() + shift;
    if !frame.pelvis_translation.is_finite() {
        return Err(IkProblem::NonFiniteResult);
    }
    for ((report, smoothing), animated_leg) in state
        .legs
        .iter()
        .zip(&mut state.smoothing)
        .zip(&frame.animated_legs)
    {
        let (problem, knee_back) = leg_problem(
            &animated_leg.poses,
            animated_leg.below_pelvis,
            up,
            full_offset,
            report.ankle_target,
            (frame.forward, smoothing.knee_back),
        );
        smoothing.knee_back = knee_back;
        batch.push(problem);
    }
    Ok(())
}

/// Pass 4, after the batch's legs were solved (`solved`: this rig's):
/// corrects them for a non-uniform scale if there is one (its warning
/// returned when a leg could not be), turns the soles to the ground,
/// blends by `weight`, and queues the pelvis and legs, all of it or (on a
/// non-finite value) none of it.
fn finish_rig(
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    frame: &mut RigFrame,
    solved: &[TwoBoneChain],
    writes: &mut Vec<BoneWrite>,
) -> Result<Option<IkProblem>, IkProblem> {
    let up = rig.up.normalize();
    let weight = rig.weight.clamp(0.0, 1.0);
    frame.solved_legs.clear();
    frame.written_ankles.clear();
    frame.solved_hocks.clear();
    frame.solved_hocks.resize(
        state.hocks.len(),
        JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY),
    );
    let mut scale_warning = None;
    // A bone of no length: the solve of its leg only aimed it.
    let mut zero_length_bone = false;
    for (leg, chain) in solved.iter().enumerate() {
        let report = &mut state.legs[leg];
        report.error = chain.report.error;
        zero_length_bone |= chain.report.zero_length_bone;
        let mut joints = chain.joints;
        let animated = &frame.animated_legs[leg];
        // (The legs are solved with the pelvis moved all the way; it is
        // written moved by the weight's share.)
        let pelvis_move = up * frame.solved_pelvis_offset;
        let written_pelvis_move = up * state.pelvis_offset;
        if let (Some(hock), Some(slot)) = (animated.hock, state.hock_of_leg[leg]) {
            if let Some(scaled) = frame.scaled {
                // Not corrected for (rare): said, and the animation kept.
                return Err(IkProblem::ScaledJoint(scaled));
            }
            // Three segments: the two-bone solve was of the hip-knee-ankle
            // triangle; the leg keeps its animated shape instead.
            let shift = moved_with_pelvis(animated.below_pelvis, pelvis_move);
            let mut four = [
                animated.poses[0],
                animated.poses[1],
                hock,
                animated.poses[2],
            ];
            for pose in &mut four {
                pose.position += shift;
            }
            straighten_nearly_straight_leg(&mut four, frame.forward);
            let solved = solve_keeping_bend_ratio(&mut four, chain.target, frame.forward);
            report.error = solved.error;
            zero_length_bone |= solved.zero_length_bone;
            joints = [four[0], four[1], four[3]];
            frame.solved_hocks[slot] = four[2];
        } else if let Some(scaled) = frame.scaled {
            let error = correct_scaled_leg(
                &mut frame.scaled_leg,
                &frame.animated_legs[leg],
                &frame.pre_ik_locals[1 + 3 * leg..4 + 3 * leg],
                pelvis_move,
                chain,
                (frame.forward, state.smoothing[leg].knee_back),
                &mut joints,
            );
            report.error = error.measured;
            // (A leg out of reach straightens toward its target, scaled or
            // not: that is no fault of the scale.)
            if error.measured > error.tolerance && !error.out_of_reach {
                scale_warning = Some(IkProblem::ScaledJoint(scaled));
            }
        }
        // A held foot keeps the yaw it was put down with.
        let smoothing = &state.smoothing[leg];
        let tilted = tilt_sole(
            &joints,
            report,
            smoothing.contact,
            up,
            (smoothing.lock.turn, animated.poses[2].rotation),
            frame
                .scaled
                .map(|_| knee_axes(&frame.scaled_leg, animated, &joints)),
        );
        let written = if weight < 1.0 || frame.scaled.is_some() {
            // Below full weight the ankle lands between the animation and
            // the solve; under a scale where the full transforms put it.
            let bases = &state.ledger.entries()[1 + 3 * leg..4 + 3 * leg];
            let hock = animated
                .hock
                .zip(state.hock_of_leg[leg])
                .map(|(pose, slot)| {
                    let base = state.hocks.entries()[slot].base_rotation();
                    (pose, base, frame.solved_hocks[slot])
                });
            let written = written_ankle(
                &animated.poses,
                hock,
                bases,
                &tilted,
                [written_pelvis_move, pelvis_move]
                    .map(|shift| moved_with_pelvis(animated.below_pelvis, shift)),
                weight,
                frame.scaled.map(|_| &frame.scaled_leg),
            );
            if weight < 1.0 {
                // That is what the report measures. (At full weight the
                // scale's correction measured it.)
                report.error = written.0.distance(chain.target);
            }
            written
        } else {
            (tilted[2].position, tilted[2].rotation)
        };
        frame.solved_legs.push(tilted);
        frame.written_ankles.push(written);
    }
    follow_ankles(state, frame, up * state.pelvis_offset);
    let (pelvis, legs) = (frame.pelvis_translation, &frame.solved_legs);
    let (feet, hocks) = (&frame.solved_feet, &frame.solved_hocks);
    // One rig, written whole or not at all (a hock's NaN keeps the legs).
    let ledgers = [&mut state.ledger, &mut state.feet, &mut state.hocks];
    queue_together(
        ledgers,
        writes,
        |[ledger, feet_ledger, hocks_ledger], writes| {
            ledger.queue_with(writes, |index, entry| {
                if index == 0 {
                    return LocalPose::translation(pelvis);
                }
                let solved = legs[(index - 1) / 3][(index - 1) % 3].local_rotation();
                LocalPose::rotation(blend_rotation(entry.base_rotation(), solved, weight))
            })?;
            feet_ledger.queue_with(writes, |index, _| feet[index])?;
            hocks_ledger.queue_with(writes, |index, entry| {
                let solved = hocks[index].local_rotation();
                LocalPose::rotation(blend_rotation(entry.base_rotation(), solved, weight))
            })
        },
    )?;
    Ok(scale_warning.or(zero_length_bone.then_some(IkProblem::ZeroLengthBone)))
}

/// Where a leg's ankle lands as written at `weight`, and how it is turned
/// (world): each joint's pre-IK local rotation (its ledger entry's,
/// `bases`: hip, knee, ankle) blended toward the solved one (`solved`, the
/// sole turned), down the leg's animated pose (`animated`, moved by `shift`
/// with the pelvis as written; `solved_shift` is its move as the leg was
/// solved, all the way); through the hock (its pose, pre-IK local rotation and
/// solved pose) on a leg of three segments, and with the full transforms
/// (`scaled`, the leg's measuring start) under a non-uniform scale. (Out
/// of line: unscaled legs at full weight, nearly all of them, pay nothing
/// for it.)
#[cold]
#[inline(never)]
fn written_ankle(
    animated: &[JointPose; 3],
    hock: Option<(JointPose, Quat, JointPose)>,
    bases: &[BoneEntry],
    solved: &[JointPose; 3],
    [shift, solved_shift]: [Vec3; 2],
    weight: f32,
    scaled: Option<&ScaledStart>,
) -> (Vec3, Quat) {
    let blend = |index: usize| {
        blend_rotation(
            bases[index].base_rotation(),
            solved[index].local_rotation(),
            weight,
        )
    };
    let moved = |pose: JointPose| JointPose {
        position: pose.position + shift,
        ..pose
    };
    if let Some((hock, base, solved_hock)) = hock {
        let four = [animated[0], animated[1], hock, animated[2]].map(moved);
        let hock_local = blend_rotation(base, solved_hock.local_rotation(), weight);
        return end_with_locals(&four, [blend(0), blend(1), hock_local, blend(2)]);
    }
    let locals = [blend(0), blend(1), blend(2)];
    match scaled {
        Some(start) => {
            // (`start` is the leg as solved, its pelvis moved all the way:
            // moved back by the rest, all of the leg alike.)
            let landed = start.landed_pose_with(locals);
            (landed.translation() + shift - solved_shift, landed.rotation)
        }
        None => end_with_locals(&animated.map(moved), locals),
    }
}

/// How far a bone moves when the pelvis moves by `pelvis_move`: with it
/// when it hangs below the pelvis, not at all otherwise.
#[inline]
fn moved_with_pelvis(below_pelvis: bool, pelvis_move: Vec3) -> Vec3 {
    if below_pelvis {
        pelvis_move
    } else {
        Vec3::ZERO
    }
}

/// Moves each foot control bone as its leg's ankle moved from its pre-IK
/// pose to the one written (the pelvis' move, the leg's IK and the sole's
/// tilt, blended by the weight), rigidly: its offset from the ankle stays
/// the animation's. Into `frame.solved_feet`.
fn follow_ankles(state: &FootPlantingState, frame: &mut RigFrame, pelvis_shift: Vec3) {
    frame.solved_feet.clear();
    for (leg, foot) in state.foot_of_leg.iter().enumerate() {
        let Some(foot) = *foot else { continue };
        let animated = frame.animated_legs[leg].poses[2];
        let written = frame.written_ankles[leg];
        let found = frame.pre_ik_feet[foot];
        if found.flattened {
            frame.solved_feet.push(LocalPose::of(&found.local));
            continue;
        }
        // The bone's parent moves with the pelvis when it hangs below it
        // (then so did the ankle: `written` includes the shift).
        let shift = moved_with_pelvis(found.below_pelvis, pelvis_shift);
        let mut parent = found.parent;
        parent.affine.translation += bevy::math::Vec3A::from(shift);
        frame.solved_feet.push(carried_local(
            &found.local,
            &parent,
            (animated.position + shift, animated.rotation),
            written,
            1.0,
        ));
    }
}

/// The knee's world axes over its rotation ([`WorldPose::axes_over`]) in
/// the animated leg and in the solved one (`joints`), by the full
/// transforms of the leg's scaled start: what the sole's tilt is taken
/// through under a scale (see `tilt_sole`).
fn knee_axes(start: &ScaledStart, animated: &AnimatedLeg, joints: &[JointPose; 3]) -> [Mat3A; 2] {
    let axes =
        |[hip, knee]: [Quat; 2], rotation| start.landed_pose_with([hip, knee]).axes_over(rotation);
    let pre_ik = [0, 1].map(|bone| start.locals[bone].rotation);
    let solved = [0, 1].map(|bone| joints[bone].local_rotation());
    [
        axes(pre_ik, animated.poses[2].parent_rotation),
        axes(solved, joints[2].parent_rotation),
    ]
}

/// Where a leg under a non-uniform or mirroring scale really lands, and
/// the bar it is held to.
struct ScaledLegError {
    measured: f32,
    tolerance: f32,
    /// The target lies beyond the leg's reach, or inside its fold,
    /// measured.
    out_of_reach: bool,
}

/// Corrects a leg solved under a non-uniform or mirroring scale (`joints`,
/// the batch's solution of `chain`) with the full transforms: its hip's
/// parent (`animated.parent`, moved with the pelvis by `pelvis_move`) and
/// its bones' pre-IK `locals` (see [`ScaledStart::correct`]); each try
/// solved as the batch solved the leg (a locked knee straightened toward
/// the character's `forward`, unless `kept_back`).
fn correct_scaled_leg(
    start: &mut ScaledStart,
    animated: &AnimatedLeg,
    locals: &[Transform],
    pelvis_move: Vec3,
    chain: &TwoBoneChain,
    (forward, kept_back): (Vec3, bool),
    joints: &mut [JointPose; 3],
) -> ScaledLegError {
    let shift = moved_with_pelvis(animated.below_pelvis, pelvis_move);
    start.parent = animated.parent;
    start.parent.affine.translation += bevy::math::Vec3A::from(shift);
    start.locals.clear();
    start.locals.extend_from_slice(locals);
    start.poses.clear();
    start
        .poses
        .extend(animated.poses.iter().map(|pose| JointPose {
            position: pose.position + shift,
            ..*pose
        }));
    let reach = chain_reach(&start.poses);
    let tolerance = 1e-4 * reach;
    // A mirror flips the side the solve bent the knee to (its rotations
    // turn the mirrored frame the other way): measured as written, and
    // where the knee is across the line from the pole, solved again with
    // the pole across it.
    let measured = start.correct_two_bone(
        joints,
        chain.target,
        tolerance,
        (chain.settings, chain.settings.pole),
        |three, aim, settings| {
            // From the start the batch solved from (see `leg_problem`).
            straighten_locked_knee(three, forward, kept_back);
            solve_two_bone(three, aim, settings);
        },
    );
    let distance = chain.target.distance(start.poses[0].position);
    let (fold, reach) = start.span(joints);
    let out_of_reach = distance - reach > tolerance || fold - distance > tolerance;
    ScaledLegError {
        measured,
        tolerance,
        out_of_reach,
    }
}

pub(crate) fn invalid_setting(rig: &FootPlanting) -> Option<&'static str> {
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
    } else if rig.teleport_distance == 0.0 {
        Some(
            "`teleport_distance` is 0: every move of the root would be a teleport, so nothing is smoothed and no foot held",
        )
    } else if !(rig.smoothing.is_finite() && rig.smoothing > 0.0) {
        Some("`smoothing` must be a positive rate (1/s)")
    } else if !rig.weight.is_finite() {
        Some("`weight` is not finite (use 0 to 1)")
    } else if !(0.0..=core::f32::consts::PI).contains(&rig.max_foot_tilt) {
        // (Negative, no sole would tilt; above half a turn, an angle in
        // degrees: a quarter turn or more limits nothing, the ground
        // facing up.)
        Some(
            "`max_foot_tilt` is an angle in radians, 0 (soles kept level) to PI (no limit): 35 degrees is 0.61",
        )
    } else if direction(rig.up).is_none() {
        // (Also a vector so long its squared length overflows: normalised,
        // it would be zero.)
        Some("`up` must be a finite, non-zero vector")
    } else if direction(rig.forward).is_none() {
        Some("`forward` must be a finite, non-zero vector")
    } else if rig.legs.is_empty() {
        Some("`legs` is empty: name each leg's hip, knee and ankle (FootPlantingLeg::named)")
    } else {
        rig.locking.invalid()
    }
}

/// The world pose of `entity`, whether every scale on its way up is
/// uniform, and whether `pelvis` is on that way (it or an ancestor): one
/// walk up. `None` when the walk fails (see [`HierarchyReader::walk_up`]).
fn pose_under(
    hierarchy: &HierarchyReader,
    entity: Entity,
    pelvis: Entity,
) -> Option<(WorldPose, bool, bool)> {
    let below_pelvis = core::cell::Cell::new(false);
    let (pose, uniform) = hierarchy.walk_up(entity, |ancestor, transform| {
        below_pelvis.set(below_pelvis.get() || ancestor == pelvis);
        *transform
    })?;
    Some((pose, uniform, below_pelvis.get()))
}

/// World poses of leg `leg` in its pre-IK pose, rebuilt this frame, and
/// whether the pelvis is among the hip's ancestors; with them the first
/// entity up from the hip whose scale is not uniform, if its walk up met
/// one. `pelvis_world` is the pelvis' own pre-IK world pose.
fn leg_chain(
    hierarchy: &HierarchyReader,
    state: &FootPlantingState,
    frame: &RigFrame,
    pelvis_world: &WorldPose,
    leg: usize,
) -> Result<(AnimatedLeg, Option<Entity>), IkProblem> {
    let entries = state.ledger.entries();
    let pelvis = entries[0].entity;
    let bones = 1 + 3 * leg..4 + 3 * leg;
    let hip = entries[bones.start].entity;
    let (parent, uniform_above, below_pelvis) = match hierarchy.parent(hip) {
        // The usual rig: the thigh hangs from the pelvis, whose pose is
        // already known; no walk up the hierarchy.
        Some(parent) if parent == pelvis => (*pelvis_world, true, true),
        Some(parent) => pose_under(hierarchy, parent, pelvis).ok_or(IkProblem::BadJoint(hip))?,
        None => (WorldPose::IDENTITY, true, false),
    };
    let hock = state.hock_of_leg[leg].map(|slot| {
        (
            state.hocks.entries()[slot].entity,
            &frame.pre_ik_hocks[slot],
        )
    });
    // Without matrices when every scale is uniform (see `UniformPose`;
    // the rig's bones, the hocks, and the pelvis and above are in
    // `frame.scaled`).
    let (poses, hock) = if uniform_above && frame.scaled.is_none() {
        leg_poses(UniformPose::from_world(&parent), state, frame, leg, hock)?
    } else {
        leg_poses(parent, state, frame, leg, hock)?
    };
    let scaled_above = (!uniform_above).then(|| scaled_ancestor(hip, hierarchy));
    let leg = AnimatedLeg {
        poses,
        hock,
        below_pelvis,
        parent,
    };
    Ok((leg, scaled_above))
}

/// Forward kinematics down leg `leg` from its hip's parent at `parent`:
/// hip, knee and ankle, and the hock between knee and ankle when the leg
/// has one (`hock`: its entity and local transform).
fn leg_poses<P: ForwardKinematics>(
    parent: P,
    state: &FootPlantingState,
    frame: &RigFrame,
    leg: usize,
    hock: Option<(Entity, &Transform)>,
) -> Result<([JointPose; 3], Option<JointPose>), IkProblem> {
    let bones = 1 + 3 * leg..4 + 3 * leg;
    let mut poses = [JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY); 3];
    let mut hock_pose = None;
    let mut current = parent;
    for (index, (pose, entry)) in poses
        .iter_mut()
        .zip(&state.ledger.entries()[bones.clone()])
        .enumerate()
    {
        if index == 2
            && let Some((hock, local)) = hock
        {
            // A leg of three segments: the hock is the ankle's parent.
            let (world, joint) = current.joint(local).ok_or(IkProblem::BadJoint(hock))?;
            hock_pose = Some(joint);
            current = world;
        }
        let (world, joint) = current
            .joint(&frame.pre_ik_locals[bones.start + index])
            .ok_or(IkProblem::BadJoint(entry.entity))?;
        *pose = joint;
        current = world;
    }
    Ok((poses, hock_pose))
}

/// Finds the rig's bones and checks each leg is a parent path (the bones
/// resolved before, no longer written, keep their pre-IK pose).
fn resolve_bones(
    root: Entity,
    rig: &FootPlanting,
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    // (All of it found afresh: a rig refused lists none of the old bones.)
    state.ledger.clear();
    state.feet.clear();
    state.foot_of_leg.clear();
    state.hocks.clear();
    state.hock_of_leg.clear();
    let find = |bone: &BoneRef| -> Result<Entity, IkProblem> {
        match bone {
            BoneRef::Entity(entity) => Ok(*entity),
            BoneRef::Name(name) => hierarchy.find_bone(root, name),
        }
    };
    let mut bones = vec![find(&rig.pelvis)?];
    let mut hocks = Vec::with_capacity(rig.legs.len());
    for (index, leg) in rig.legs.iter().enumerate() {
        let [hip, knee, ankle] = [find(&leg.hip)?, find(&leg.knee)?, find(&leg.ankle)?];
        let hock = leg.hock.as_ref().map(find).transpose()?;
        check_leg_links(index, [hip, knee, ankle], hock, hierarchy)?;
        bones.extend([hip, knee, ankle]);
        hocks.push(hock);
    }
    // Each leg turns its own bones: one that two legs (or a leg and the
    // pelvis) name would be written twice, the first leg's turn lost.
    let named: Vec<Entity> = bones
        .iter()
        .chain(hocks.iter().flatten())
        .copied()
        .collect();
    if named
        .iter()
        .enumerate()
        .any(|(index, bone)| named[..index].contains(bone))
    {
        return Err(IkProblem::InvalidSetting(
            "two `legs` share a bone, or a leg's bone is the `pelvis`: each leg turns its own bones, so the first leg's turn of a shared one would be lost",
        ));
    }
    for (index, &bone) in bones.iter().enumerate() {
        let transform = hierarchy.transforms.get(bone).map_err(|_| {
            state.ledger.clear();
            IkProblem::BadJoint(bone)
        })?;
        let channels = if index == 0 {
            Channels::Translation
        } else {
            Channels::Rotation
        };
        state.ledger.push(bone, channels, transform);
    }
    state.hocks.clear();
    state.hock_of_leg.clear();
    for hock in hocks {
        let slot = hock
            .map(|hock| push_extra(&mut state.hocks, hock, Channels::Rotation, hierarchy))
            .transpose()
            .inspect_err(|_| state.ledger.clear())?;
        state.hock_of_leg.push(slot);
    }
    state.hock_refs = rig.legs.iter().map(|leg| leg.hock.clone()).collect();
    // (Any failure leaves the ledger empty, so the rig is found again
    // next frame rather than planted with some legs' feet missing.)
    resolve_foot_controls(root, rig, &bones, state, hierarchy)
        .inspect_err(|_| state.ledger.clear())?;
    state.bone_refs = rig.bones().cloned().collect();
    state.bones_found = state.bones_found.wrapping_add(1);
    state.smoothing.clear();
    state.last_root = None;
    Ok(())
}

/// Leg `leg`'s bones are a parent path: hip, knee, (hock,) ankle.
fn check_leg_links(
    leg: usize,
    [hip, knee, ankle]: [Entity; 3],
    hock: Option<Entity>,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    let links = [(ankle, hock.unwrap_or(knee)), (knee, hip)];
    let hock_link = hock.map(|hock| (hock, knee));
    for (bone, expected) in links.into_iter().chain(hock_link) {
        let parent = hierarchy.parent(bone);
        if parent != Some(expected) {
            return Err(IkProblem::LegNotAChain {
                leg,
                bone,
                parent,
                expected,
            });
        }
    }
    Ok(())
}

/// The rig's legs, as found, checked again to be parent paths (see
/// [`check_leg_links`]) and their foot controls to be outside them (see
/// [`check_foot_control`]) when the hierarchy changed since they were last
/// checked ([`HierarchyReader::epoch`]): a bone re-parented is noticed the
/// same frame. On a broken leg the ledger is emptied (the bones, no longer
/// written, keep their pre-IK pose), so they are found again next frame.
fn recheck_legs(
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    if hierarchy.unchanged_since(state.hierarchy_epoch) {
        return Ok(());
    }
    let (entries, hocks, feet) = (
        state.ledger.entries(),
        state.hocks.entries(),
        state.feet.entries(),
    );
    // The pelvis, then hip, knee and ankle per leg.
    let broken = (0..entries.len().saturating_sub(1) / 3).try_for_each(|leg| {
        let [hip, knee, ankle] = [1, 2, 3].map(|bone| entries[3 * leg + bone].entity);
        let hock = state.hock_of_leg.get(leg).copied().flatten();
        let hock = hock
            .and_then(|slot| hocks.get(slot))
            .map(|entry| entry.entity);
        check_leg_links(leg, [hip, knee, ankle], hock, hierarchy)?;
        // Every control outside this leg (its own, and the other legs').
        feet.iter()
            .try_for_each(|control| check_foot_control(control.entity, hip, ankle, hierarchy))
    });
    if let Err(problem) = broken {
        state.ledger.clear();
        return Err(problem);
    }
    state.hierarchy_epoch = hierarchy.epoch();
    Ok(())
}

/// A bone the rig found (a leg's, the pelvis, a hock, a foot control) has
/// gone, or one it found by name is no longer under the root (its
/// skeleton moved away, for a crossfade or to a pool: one of the same
/// names may be there now).
fn bone_lost(root: Entity, state: &FootPlantingState, hierarchy: &HierarchyReader) -> bool {
    let gone = [&state.ledger, &state.hocks, &state.feet]
        .into_iter()
        .flat_map(PoseLedger::entities)
        .any(|bone| !hierarchy.transforms.contains(bone));
    gone || state
        .ledger
        .entities()
        .zip(&state.bone_refs)
        .any(|(bone, by)| {
            matches!(by, BoneRef::Name(_)) && !hierarchy.is_self_or_ancestor(root, bone)
        })
}

/// Finds each leg's foot control bone ([`FootControl`]) into the state's
/// `feet`; `bones` are the rig's, as [`resolve_bones`] found them. A bone
/// given by hand that is part of the leg, or above or below it, is refused.
fn resolve_foot_controls(
    root: Entity,
    rig: &FootPlanting,
    bones: &[Entity],
    state: &mut FootPlantingState,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    state.feet.clear();
    state.foot_of_leg.clear();
    state.foot_refs = rig
        .legs
        .iter()
        .map(|leg| leg.foot_control.clone())
        .collect();
    let mut controls = Vec::with_capacity(rig.legs.len());
    // Told of once every leg's control is resolved (a rig refused is tried
    // again each frame: told then, it would be told each frame).
    let mut found_by_itself = Vec::new();
    for (index, leg) in rig.legs.iter().enumerate() {
        let [hip, knee, ankle] = [
            bones[1 + 3 * index],
            bones[2 + 3 * index],
            bones[3 + 3 * index],
        ];
        let control = match &leg.foot_control {
            FootControl::Off => None,
            FootControl::Bone(bone) => {
                let control = match bone {
                    BoneRef::Entity(entity) => *entity,
                    BoneRef::Name(name) => hierarchy.find_bone(root, name)?,
                };
                // (Its own leg among them.)
                check_control_in_rig(control, bones, &controls, hierarchy)?;
                Some(control)
            }
            FootControl::Auto => {
                let found =
                    find_foot_control(root, bones[0], [hip, knee, ankle], hierarchy, |found| {
                        check_control_in_rig(found, bones, &controls, hierarchy).is_ok()
                    });
                if let Some(control) = found {
                    found_by_itself.push((ankle, control));
                }
                found
            }
        };
        controls.extend(control);
        let foot = control
            .map(|control| push_extra(&mut state.feet, control, Channels::Both, hierarchy))
            .transpose()?;
        state.foot_of_leg.push(foot);
    }
    for (ankle, control) in found_by_itself {
        info!(
            "bevy_ik_rig: FootPlanting on {}: the ankle {} is a leaf and {} sits where the animation puts it, so that bone follows the leg (FootControl::Off to stop it)",
            hierarchy.label(root),
            hierarchy.label(ankle),
            hierarchy.label(control)
        );
    }
    Ok(())
}

/// A leg's foot control bone is outside the leg: not one of its bones,
/// above them (`ankle`'s ancestor) or below them (`hip`'s descendant).
fn check_foot_control(
    control: Entity,
    hip: Entity,
    ankle: Entity,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    if hierarchy.is_self_or_ancestor(control, ankle) || hierarchy.is_self_or_ancestor(hip, control)
    {
        Err(IkProblem::FollowerInChain(control))
    } else {
        Ok(())
    }
}

/// A leg's foot control is outside the rig's other legs too (`bones`: the
/// pelvis, then hip, knee and ankle per leg; see [`check_foot_control`]),
/// and no other leg's control (`controls`, found before it): each leg
/// writes its own, after the legs, so another leg's bone (its ankle, say)
/// would be written where this leg carries it, that leg's turn and its
/// report lost.
fn check_control_in_rig(
    control: Entity,
    bones: &[Entity],
    controls: &[Entity],
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    if controls.contains(&control) {
        return Err(IkProblem::FollowerInChain(control));
    }
    bones[1..]
        .chunks_exact(3)
        .try_for_each(|leg| check_foot_control(control, leg[0], leg[2], hierarchy))
}

/// Adds a leg's extra bone (a hock, a foot control) to its ledger; its
/// index there.
fn push_extra(
    ledger: &mut PoseLedger,
    bone: Entity,
    channels: Channels,
    hierarchy: &HierarchyReader,
) -> Result<usize, IkProblem> {
    let transform = hierarchy
        .transforms
        .get(bone)
        .map_err(|_| IkProblem::BadJoint(bone))?;
    ledger.push(bone, channels, transform);
    Ok(ledger.len() - 1)
}

/// For a leg whose ankle is a leaf bone: the character's bone, neither the
/// leg's nor above or below it, that sits where the animation puts the
/// ankle (within 5 % of the leg's length: the animation's own IK may leave
/// the shin's end short of its control), the nearest if several do, of
/// those `allowed` (not another leg's, see [`check_control_in_rig`]). Not
/// one the pelvis carries (a hand resting there: a control stays where
/// the legs put it), and, where the leg is a skin's, one of the skin's
/// joints (not a prop or a mesh lying there).
fn find_foot_control(
    root: Entity,
    pelvis: Entity,
    [hip, _, ankle]: [Entity; 3],
    hierarchy: &HierarchyReader,
    allowed: impl Fn(Entity) -> bool,
) -> Option<Entity> {
    if hierarchy.children(ankle).next().is_some() {
        return None;
    }
    let at = |bone| hierarchy.world_pose(bone).map(|pose| pose.translation());
    let ankle_at = at(ankle)?;
    // The leg's length as it runs, hip to ankle (through a hock too).
    let mut reach = 0.0;
    let (mut bone, mut bone_at) = (ankle, ankle_at);
    for _ in 0..MAX_DEPTH {
        if bone == hip {
            break;
        }
        let parent = hierarchy.parent(bone)?;
        let parent_at = at(parent)?;
        reach += parent_at.distance(bone_at);
        (bone, bone_at) = (parent, parent_at);
    }
    let skinned = hierarchy.is_skin_joint(hip);
    hierarchy
        .descendants(root)
        .into_iter()
        .filter(|&bone| {
            !hierarchy.is_self_or_ancestor(bone, ankle)
                && !hierarchy.is_self_or_ancestor(hip, bone)
                && !hierarchy.is_self_or_ancestor(pelvis, bone)
                && (!skinned || hierarchy.is_skin_joint(bone))
        })
        .filter_map(|bone| Some((bone, at(bone)?.distance(ankle_at))))
        .filter(|&(bone, distance)| distance <= 0.05 * reach && allowed(bone))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(bone, _)| bone)
}

/// Keeps each bone's local transform as found (its pre-IK pose, or the
/// retarget's): the legs are rebuilt from them. `false` when a bone has
/// gone.
fn take_pre_ik_pose(
    state: &mut FootPlantingState,
    frame: &mut RigFrame,
    hierarchy: &HierarchyReader,
) -> bool {
    let mut all_there = true;
    let mut take = |ledger: &mut PoseLedger, keep: &mut dyn FnMut(Transform)| {
        for entry in ledger.entries_mut() {
            match hierarchy.transforms.get(entry.entity) {
                Ok(transform) => keep(entry.take(transform)),
                Err(_) => {
                    all_there = false;
                    keep(Transform::IDENTITY);
                }
            }
        }
    };
    let RigFrame {
        pre_ik_locals,
        pre_ik_hocks,
        pre_ik_feet,
        ..
    } = frame;
    pre_ik_locals.clear();
    pre_ik_hocks.clear();
    pre_ik_feet.clear();
    take(&mut state.ledger, &mut |local| pre_ik_locals.push(local));
    take(&mut state.hocks, &mut |local| pre_ik_hocks.push(local));
    take(&mut state.feet, &mut |local| {
        pre_ik_feet.push(FootFrame {
            local,
            ..FootFrame::default()
        })
    });
    all_there
}
