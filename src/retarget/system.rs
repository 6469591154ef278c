//! The live retarget system, and reading skeletons from the hierarchy.

use bevy::animation::AnimationTargetId;
use bevy::asset::Assets;
use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::Add;
use bevy::ecs::name::Name;
use bevy::ecs::observer::On;
use bevy::ecs::system::{Local, Query, Res, ResMut, SystemParam};
use bevy::log::{info, warn};
use bevy::math::{Affine3A, Mat4, Vec3};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::platform::time::Instant;
use bevy::time::Time;
use bevy::transform::components::Transform;

use super::bake::{Keyed, RetargetRecorder};
use super::bone_map::{BoneMapError, HumanoidMap};
use super::component::{EARLIER_SOURCES, ReadWith, Retarget, RetargetState, Side, Upstream};
use super::humanoid::HumanoidBone;
use super::transfer::{Skeleton, Transfer};
use crate::hierarchy::{HierarchyReader, IkHierarchy, MAX_DEPTH};
use crate::pose_ledger::{BoneWrite, Channels, LocalPose, PoseLedger, PoseWriter};
use crate::problem::{IkProblem, ProblemChanges};
use crate::solvers::rotation_angle_between;
use crate::timings::{IkPhase, IkTimings, record_ik_time};

/// What reading a skeleton needs from the world.
#[derive(SystemParam)]
pub(crate) struct SkeletonReader<'w, 's> {
    names: Query<'w, 's, &'static Name>,
    skins: Query<'w, 's, (Entity, &'static SkinnedMesh)>,
    bindposes: Option<Res<'w, Assets<SkinnedMeshInverseBindposes>>>,
}

/// Reads the named bones under `root` (parents first) into a skeleton,
/// mapped by `map` or by their names. The rest pose is the skin's bind pose
/// where a skinned mesh under `root` gives one (a file's default pose may
/// differ from it, as the GDQuest mannequin's does), else the bones' current
/// pose.
pub(crate) fn read_side(
    root: Entity,
    map: Option<&HumanoidMap>,
    reader: &SkeletonReader,
    hierarchy: &IkHierarchy,
) -> Result<Side, (IkProblem, String)> {
    let SkeletonReader {
        names,
        skins,
        bindposes,
    } = reader;
    // A root of no size (spawned at a scale of 0, to grow) or no finite
    // pose puts no skin's bind pose in its frame: read once it has one.
    if !hierarchy
        .world_pose(root)
        .is_some_and(|pose| pose.affine.is_finite() && pose.affine.matrix3.determinant() != 0.0)
    {
        return Err((
            IkProblem::NotHumanoid,
            format!(
                "under {root}: its root has no finite pose of some size (a scale of 0?); its skeleton is read once it has one"
            ),
        ));
    }
    let mut entities = Vec::new();
    let mut parents = Vec::new();
    let mut bind_pose: Vec<(Entity, Mat4)> = Vec::new();
    let mut bind_frame = None;
    let below = hierarchy.reader();
    // A mesh scaled to nothing (a prop hidden so) has no frame to read its
    // bind pose in: its skin is passed by, another's binds the joints.
    let seen = |mesh: Entity| {
        below
            .world_pose(mesh)
            .is_some_and(|pose| pose.affine.matrix3.determinant().abs() > 0.0)
    };
    let mut queue = std::collections::VecDeque::from([(root, None)]);
    // The skinned meshes under the root, in the order found.
    let mut meshes = Vec::new();
    while let Some((entity, parent)) = queue.pop_front() {
        if skins.contains(entity) && seen(entity) {
            meshes.push(entity);
        }
        let index =
            if entity != root && names.contains(entity) && hierarchy.transforms.contains(entity) {
                entities.push(entity);
                parents.push(parent);
                Some(entities.len() - 1)
            } else {
                parent
            };
        // (Not round a loop of parents: see `children_below`.)
        queue.extend(below.children_below(root, entity).map(|kid| (kid, index)));
    }
    // The skin the bind pose is read from: of those under the root, the
    // one binding most of the bones read (a modular character's body, not
    // its helmet's, bound to the head alone), the first found of equals;
    // with none below (a source named by its armature node, the skinned
    // meshes beside it, as Blender exports them), of all.
    if let Some(bindposes) = bindposes {
        let bound = |mesh: Entity| {
            let (_, skin) = skins.get(mesh).ok()?;
            let inverse = bindposes.get(&skin.inverse_bindposes)?;
            let bound = skin
                .joints
                .iter()
                .filter(|joint| entities.contains(joint))
                .count();
            (bound > 0).then_some((bound, mesh, skin, inverse))
        };
        let most = |candidates: &mut dyn Iterator<Item = Entity>| {
            candidates
                .enumerate()
                .filter_map(|(order, mesh)| Some((bound(mesh)?, order)))
                .max_by_key(|((bound, ..), order)| (*bound, core::cmp::Reverse(*order)))
                .map(|(found, _)| found)
        };
        let found = most(&mut meshes.iter().copied()).or_else(|| {
            most(
                &mut skins
                    .iter()
                    .map(|(mesh, _)| mesh)
                    .filter(|mesh| seen(*mesh)),
            )
        });
        if let Some((_, mesh, skin, inverse)) = found {
            bind_pose = bind_pose_of(skin, inverse);
            bind_frame = Some(mesh);
        }
    }
    keep_skin_bones(&bind_pose, &mut entities, &mut parents);
    let bone_names: Vec<&str> = entities
        .iter()
        .map(|e| names.get(*e).map(Name::as_str).unwrap_or(""))
        .collect();
    let map = match map {
        Some(map) => map.clone(),
        None => HumanoidMap::match_skeleton(&bone_names, &parents),
    };
    let not_humanoid =
        |error: BoneMapError| (IkProblem::NotHumanoid, format!("under {root}: {error}"));
    map.check().map_err(not_humanoid)?;
    // A map given by hand may name bones this skeleton does not have (one
    // made for another rig's names): refused, not left unmapped.
    // Nor may it name a bone the skeleton has twice (no skin to tell the
    // bone from a prop or socket named like it).
    let (mut unknown, mut twice) = (Vec::new(), Vec::new());
    let humanoid = HumanoidBone::ALL
        .into_iter()
        .map(|bone| {
            let name = map.name(bone)?;
            let mut named = bone_names.iter().enumerate().filter(|(_, n)| **n == name);
            let found = named.next().map(|(index, _)| index);
            if found.is_none() {
                unknown.push(name.to_string());
            } else if named.next().is_some() {
                twice.push(name.to_string());
            }
            found
        })
        .collect();
    if !unknown.is_empty() {
        return Err(not_humanoid(BoneMapError::UnknownBones(unknown)));
    }
    if !twice.is_empty() {
        return Err(not_humanoid(BoneMapError::NameOnSeveralBones(twice)));
    }
    if let Some(mesh) = bind_frame {
        bind_in_root_space(&mut bind_pose, root, mesh, hierarchy);
    }
    // Rest locals: from the bind pose (model space) where there is one,
    // else the current local transform.
    let mut model: Vec<Affine3A> = Vec::with_capacity(entities.len());
    let mut rest = Vec::with_capacity(entities.len());
    let mut read = Vec::with_capacity(entities.len());
    for (index, entity) in entities.iter().enumerate() {
        let current = hierarchy
            .transforms
            .get(*entity)
            .copied()
            .unwrap_or_default();
        read.push(current);
        let parent = parents[index].map_or(Affine3A::IDENTITY, |p: usize| model[p]);
        let bound = bind_pose
            .iter()
            .find(|(joint, _)| joint == entity)
            .map(|(_, matrix)| Affine3A::from_mat4(*matrix));
        let world = bound.unwrap_or_else(|| parent * current.compute_affine());
        let (scale, rotation, translation) =
            (parent.inverse() * world).to_scale_rotation_translation();
        let local = Transform {
            translation,
            rotation,
            scale,
        };
        rest.push(if local.is_finite() { local } else { current });
        model.push(world);
    }
    Ok(Side {
        read,
        entities,
        skeleton: Skeleton {
            parents,
            rest,
            humanoid,
        },
    })
}

/// The first mapped bone of `skeleton`, or bone above one, whose local
/// transform in `locals` is not finite.
fn non_finite_read_bone(skeleton: &Skeleton, locals: &[Transform]) -> Option<usize> {
    skeleton.humanoid.iter().flatten().find_map(|&mapped| {
        let mut bone = Some(mapped);
        // (At most every bone: parents come first.)
        for _ in 0..skeleton.parents.len() {
            let at = bone?;
            if !locals.get(at).is_some_and(Transform::is_finite) {
                return Some(at);
            }
            bone = skeleton.parents[at];
        }
        None
    })
}

/// A skin's joints and their bind poses (the inverse bind matrices,
/// inverted).
fn bind_pose_of(skin: &SkinnedMesh, inverse: &SkinnedMeshInverseBindposes) -> Vec<(Entity, Mat4)> {
    skin.joints
        .iter()
        .copied()
        .zip(inverse.iter().map(Mat4::inverse))
        .collect()
}

/// Gives each bone of `side` that `before` has too, under the same parent,
/// the rest `before` read for it.
fn keep_rest(side: &mut Side, before: &Side) {
    let parent_of = |side: &Side, index: usize| {
        side.skeleton.parents[index].map(|parent| side.entities[parent])
    };
    for index in 0..side.entities.len() {
        let entity = side.entities[index];
        if let Some(old) = before.entities.iter().position(|&found| found == entity)
            && parent_of(before, old) == parent_of(side, index)
        {
            side.skeleton.rest[index] = before.skeleton.rest[old];
            side.read[index] = before.read[old];
        }
    }
}

/// Where the character has a skin, keeps the bones that belong to it: its
/// joints, their ancestors (the armature) and what hangs below a joint
/// (`_end` leaves, props in a hand). Mesh and helper nodes beside the
/// armature (`Cube.000`, a sword on its stand) then neither enter the
/// skeleton nor make a bone name ambiguous. `entities` and `parents` are
/// parents first; a skin none of whose joints is among them changes
/// nothing.
fn keep_skin_bones(
    bind_pose: &[(Entity, Mat4)],
    entities: &mut Vec<Entity>,
    parents: &mut Vec<Option<usize>>,
) {
    let is_joint = |entity: &Entity| bind_pose.iter().any(|(joint, _)| joint == entity);
    if !entities.iter().any(is_joint) {
        return;
    }
    let count = entities.len();
    let mut keep = vec![false; count];
    // A joint, or below one (parents come first, so theirs is known).
    let mut in_skin = vec![false; count];
    for index in 0..count {
        let joint = is_joint(&entities[index]);
        in_skin[index] = joint || parents[index].is_some_and(|parent| in_skin[parent]);
        keep[index] |= in_skin[index];
        if joint {
            let mut ancestor = parents[index];
            while let Some(found) = ancestor {
                keep[found] = true;
                ancestor = parents[found];
            }
        }
    }
    let mut new_index = vec![None; count];
    let (mut kept_entities, mut kept_parents) = (Vec::new(), Vec::new());
    for index in 0..count {
        if keep[index] {
            new_index[index] = Some(kept_entities.len());
            kept_entities.push(entities[index]);
            // The nearest kept ancestor (every ancestor of a kept bone is
            // kept, so it is the parent).
            kept_parents.push(parents[index].and_then(|parent| new_index[parent]));
        }
    }
    *entities = kept_entities;
    *parents = kept_parents;
}

/// Puts a skin's bind pose (each joint's inverse bind matrix, inverted)
/// into the character root's frame. Exporters differ in the frame those
/// matrices are in: the root's (KayKit, whose mesh node is turned 90
/// degrees), the skinned mesh's (as glTF means it), or the armature's
/// (Blender, whose x100 armature node the matrices leave out). Of the
/// three, the one that puts the joints nearest where they stand now is
/// taken: a pose moves joints, it does not scale or turn the whole
/// skeleton.
fn bind_in_root_space(
    bind_pose: &mut [(Entity, Mat4)],
    root: Entity,
    mesh: Entity,
    hierarchy: &IkHierarchy,
) {
    let Some(root_pose) = hierarchy.world_pose(root) else {
        return;
    };
    let from_root = root_pose.affine.inverse();
    let model = |entity: Entity| {
        hierarchy
            .world_pose(entity)
            .map(|pose| Mat4::from(from_root * pose.affine))
    };
    let top_joint = bind_pose.iter().map(|(joint, _)| *joint).find(|joint| {
        hierarchy
            .parent(*joint)
            .is_none_or(|parent| !bind_pose.iter().any(|(other, _)| *other == parent))
    });
    let armature = top_joint
        .and_then(|joint| hierarchy.parent(joint))
        .and_then(model);
    let candidates = [Some(Mat4::IDENTITY), model(mesh), armature];
    let current: Vec<Option<bevy::math::Vec3>> = bind_pose
        .iter()
        .map(|(joint, _)| model(*joint).map(|m| m.w_axis.truncate()))
        .collect();
    let misfit = |frame: &Mat4| -> f32 {
        bind_pose
            .iter()
            .zip(&current)
            .filter_map(|((_, bind), now)| {
                Some((*frame * *bind).w_axis.truncate().distance((*now)?))
            })
            .sum()
    };
    let best = candidates
        .into_iter()
        .flatten()
        .filter(|frame| frame.is_finite())
        .map(|frame| (misfit(&frame), frame))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    if let Some((_, frame)) = best
        && frame != Mat4::IDENTITY
    {
        for (_, bind) in bind_pose.iter_mut() {
            *bind = frame * *bind;
        }
    }
}

/// Captures both rest poses when a [`Retarget`] is added (before the source
/// has moved), if both characters' bones are already there.
pub(crate) fn capture_rest_on_add(
    add: On<Add, Retarget>,
    mut retargets: Query<(&Retarget, &mut RetargetState)>,
    reader: SkeletonReader,
    hierarchy: IkHierarchy,
) {
    if let Ok((retarget, mut state)) = retargets.get_mut(add.entity)
        && let Err((_, error)) =
            resolve(add.entity, retarget, &mut state, None, &reader, &hierarchy)
    {
        state.map_error = Some(error);
    }
}

/// Reads each side that is not resolved (`None`: not yet, or its bones are
/// gone, a character despawned and spawned anew under the same root), and
/// sets up the transfer between the two; a side still resolved is kept
/// (its rest pose was captured when the retarget was added). `stale`: the
/// source as last read, where it is read again because one of its
/// entities is gone; the bones still there keep the rest they were read
/// with (read now, an unskinned source's rest would be its pose of this
/// frame, mid-motion).
fn resolve(
    target_root: Entity,
    retarget: &Retarget,
    state: &mut RetargetState,
    mut stale: Option<Side>,
    reader: &SkeletonReader,
    hierarchy: &IkHierarchy,
) -> Result<(), (IkProblem, String)> {
    // A side read for another source or map is read again (a source read
    // before keeps the rest read for it then).
    if let Some(read) = state.read_with.clone() {
        if read.source != retarget.source || read.source_map != retarget.source_map {
            remember_source(state);
            stale = None;
        }
        if read.target_map != retarget.target_map {
            state.target = None;
        }
    }
    if state.source.is_some() && state.target.is_some() {
        return Ok(());
    }
    if state.source.is_none() && stale.is_none() {
        stale = state
            .earlier_sources
            .iter()
            .rposition(|(source, _)| *source == retarget.source)
            .map(|index| state.earlier_sources.remove(index).1);
    }
    let source = match state.source.take() {
        Some(source) => source,
        None => {
            let mut source = read_side(
                retarget.source,
                retarget.source_map.as_ref(),
                reader,
                hierarchy,
            )?;
            if let Some(stale) = &stale {
                keep_rest(&mut source, stale);
            }
            source
        }
    };
    let (target, target_read) = match state.target.take() {
        Some(target) => (target, false),
        None => match read_side(target_root, retarget.target_map.as_ref(), reader, hierarchy) {
            Ok(target) => (target, true),
            Err(error) => {
                // The source stays as read (its rest taken when it was,
                // before it moved), for the source and map it was read for.
                state.source = Some(source);
                state.read_with = Some(ReadWith::of(retarget));
                return Err(error);
            }
        },
    };
    state.transfer = Transfer::new(&source.skeleton, &target.skeleton);
    if target_read {
        state.target_reads = state.target_reads.wrapping_add(1);
        state.target_bent = bent_bone(&target.entities, &target.skeleton.rest);
        written_bones(&target.skeleton, &state.transfer, &mut state.written);
        let (written, ledger) = (&mut state.written, &mut state.ledger);
        ledger.clear();
        // (Every bone read has a `Transform`; one without stays out of both.)
        written.retain(|&index| {
            let entity = target.entities[index];
            hierarchy
                .transforms
                .get(entity)
                .map(|transform| ledger.push(entity, Channels::Both, transform))
                .is_ok()
        });
        let skeleton = &target.skeleton;
        state.above_all = written
            .iter()
            .map(|&bone| {
                !skeleton.humanoid.contains(&Some(bone))
                    && written
                        .iter()
                        .all(|&other| other == bone || skeleton.is_above(bone, other))
            })
            .collect();
    }
    for &(end, bone) in state.transfer.source_carried_bones() {
        // (Said, as a socket or a marker standing there would be taken
        // for a control, the limb's end then turning as it does.)
        info!(
            "bevy_ik_rig: Retarget on {}: the source's {} is a leaf and {} stands where it ends, so its turn is read from that bone (a foot or hand control); if that bone is not animated, map the end to a bone that is",
            hierarchy.label(target_root),
            hierarchy.label(source.entities[end]),
            hierarchy.label(source.entities[bone]),
        );
    }
    for carried in state.transfer.carried_bones() {
        info!(
            "bevy_ik_rig: Retarget on {}: {} is a leaf and {} stands where it ends, so that bone follows it",
            hierarchy.label(target_root),
            hierarchy.label(target.entities[carried.by]),
            hierarchy.label(target.entities[carried.bone]),
        );
    }
    state.map_error = None;
    state.source = Some(source);
    state.target = Some(target);
    state.read_with = Some(ReadWith::of(retarget));
    Ok(())
}

/// Keeps the source side as read (for the source it was read for) among
/// the retarget's earlier sources, the latest last: named again, it keeps
/// the rest read then.
fn remember_source(state: &mut RetargetState) {
    let (Some(side), Some(read)) = (state.source.take(), state.read_with.as_ref()) else {
        return;
    };
    let earlier = &mut state.earlier_sources;
    earlier.retain(|(source, _)| *source != read.source);
    if earlier.len() == EARLIER_SOURCES {
        earlier.remove(0);
    }
    earlier.push((read.source, side));
}

/// The target bones a retarget writes, by index, parents first: the
/// humanoid bones, the bones carried with a limb's end, and their
/// ancestors in the skeleton (bones between them, whose rest the transfer
/// poses them through). A leaf the map does not name (a prop in a hand, a
/// finger of an unmapped hand) keeps its own pose.
fn written_bones(skeleton: &Skeleton, transfer: &Transfer, written: &mut Vec<usize>) {
    let count = skeleton.parents.len();
    let mut writes = vec![false; count];
    for &index in skeleton.humanoid.iter().flatten() {
        writes[index] = true;
    }
    for carried in transfer.carried_bones() {
        writes[carried.bone] = true;
    }
    // Parents come first: from the last bone up, each written bone's
    // parent is written too.
    for index in (0..count).rev() {
        if writes[index]
            && let Some(parent) = skeleton.parents[index]
        {
            writes[parent] = true;
        }
    }
    written.clear();
    written.extend((0..count).filter(|&index| writes[index]));
}

/// What a retarget writes of the target's bone `index`, for a bake to key:
/// the hips and a bone carried with a limb's end both ways, another
/// humanoid bone its rotation (and its translation where its rest's is
/// not its node's: `moved_off`, as `Character.glb`'s shoulders' bind
/// translations are 1.1 cm from their nodes'); a bone it holds at its
/// rest (an ancestor of a mapped bone) both ways where that is not the
/// pose the bone has without the retarget (`turned_off` or `moved_off`: a
/// file's bind pose may differ from its nodes' own, as Quaternius'
/// `Character.glb`'s `Torso` does by 28 degrees), else nothing.
fn keyed(
    skeleton: &Skeleton,
    transfer: &Transfer,
    index: usize,
    (turned_off, moved_off): (bool, bool),
) -> Keyed {
    let hips = skeleton.bone(HumanoidBone::Hips) == Some(index);
    let carried = transfer
        .carried_bones()
        .iter()
        .any(|carried| carried.bone == index);
    if hips || carried || (skeleton.humanoid.contains(&Some(index)) && moved_off) {
        Keyed::RotationAndTranslation
    } else if skeleton.humanoid.contains(&Some(index)) {
        Keyed::Rotation
    } else if turned_off || moved_off {
        Keyed::RotationAndTranslation
    } else {
        Keyed::Nothing
    }
}

/// What the retarget writes into a node above every bone it writes
/// (`found`, its local transform this frame, before IK; `read`, when the
/// skeleton was read; `rest`, the transfer's pose for it): the rest with
/// what the app, or an animation of the target's own, changed since the
/// read on top (a turn to face where the character walks). Found as read,
/// the rest; read as its rest, as found.
fn with_change_since_read(found: &Transform, read: &Transform, rest: &Transform) -> Transform {
    let found = *found;
    if found.rotation == read.rotation && found.translation == read.translation {
        return *rest;
    }
    if rest.rotation == read.rotation && rest.translation == read.translation {
        return found;
    }
    let changed = found.compute_affine() * read.compute_affine().inverse() * rest.compute_affine();
    let composed = Transform::from_matrix(changed.into());
    if composed.is_finite() {
        composed
    } else {
        *rest
    }
}

/// The retarget writes bone `index` of the target (`written`, in the
/// ledger's order) other than the ledger found it before the retarget:
/// turned off it, moved off it.
fn written_off_found(
    ledger: &PoseLedger,
    written: &[usize],
    locals: &[Transform],
    index: usize,
) -> (bool, bool) {
    written
        .iter()
        .position(|&bone| bone == index)
        .map_or((false, false), |slot| {
            let (found, local) = (&ledger.entries()[slot], &locals[index]);
            let moved = found.base_translation().distance(local.translation);
            (
                rotation_angle_between(found.base_rotation(), local.rotation) > 1e-4,
                moved > 1e-4 * (1.0 + local.translation.length()),
            )
        })
}

/// `source`'s bones' local transforms into `locals`; `false` when it is not
/// resolved or one of its bones is gone.
fn read_locals(
    source: Option<&Side>,
    locals: &mut Vec<Transform>,
    hierarchy: &IkHierarchy,
) -> bool {
    locals.clear();
    let Some(source) = source else {
        return false;
    };
    for entity in &source.entities {
        match hierarchy.transforms.get(*entity) {
            Ok(transform) => locals.push(*transform),
            Err(_) => return false,
        }
    }
    true
}

/// The first of `entities` whose local transform in `locals` is scaled
/// non-uniformly or mirrored, which bends the transfer's model space (see
/// [`IkProblem::ScaledBone`]). Blender's exports key scales 1.4e-5 apart,
/// which bend nothing to see: 1e-3 is let pass.
fn bent_bone(entities: &[Entity], locals: &[Transform]) -> Option<Entity> {
    let bent =
        |scale: Vec3| scale.max_element() - scale.min_element() > 1e-3 * scale.abs().max_element();
    entities
        .iter()
        .zip(locals)
        .find(|(_, local)| bent(local.scale))
        .map(|(entity, _)| *entity)
}

/// [`retarget_poses`]'s buffers, kept across frames: each retarget's
/// source and target local poses in turn, the frame's writes, and the
/// order the retargets are played in.
#[derive(Default)]
pub(crate) struct RetargetScratch {
    source_locals: Vec<Transform>,
    target_locals: Vec<Transform>,
    writes: Vec<BoneWrite>,
    /// Each retarget's wave, its place in the query and its root.
    order: Vec<(usize, usize, Entity)>,
    /// The upstreams found anew this frame, for their retargets' states.
    found: Vec<(Entity, Upstream)>,
    /// How many retargets there were last frame, and a count of the
    /// frames the set of them changed (one added, one gone).
    retargets_last: usize,
    retargets_seen: u64,
}

/// The retargets as [`retarget_poses`] queries them.
type Retargets<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        Ref<'static, Retarget>,
        &'static mut RetargetState,
        Option<&'static mut RetargetRecorder>,
    ),
>;

/// How many retargets feed this one's source: 0 for a source that no
/// retarget writes, one more than its upstream's for one that one does (at
/// most `limit`, the number of retargets, should they loop).
fn retarget_wave(upstream: Option<Entity>, retargets: &Retargets, limit: usize) -> usize {
    let mut wave = 0;
    let mut next = upstream;
    while wave < limit
        && let Some(root) = next
        && let Ok((_, _, state, _)) = retargets.get(root)
    {
        wave += 1;
        next = state.upstream.and_then(|upstream| upstream.root);
    }
    wave
}

/// The retarget (other than `own_root`'s) whose target holds `retarget`'s
/// source bones: the first retarget's root at or above the source's hips
/// as read (`source_bone`), which is where the source's bones are
/// whether `retarget.source` names that retarget's root, an entity below
/// it (its armature node) or one above (a parent holding it). Before the
/// source is read, the first at or above `retarget.source`, else the first
/// below it.
fn find_upstream(
    own_root: Entity,
    retarget: &Retarget,
    source_bone: Option<Entity>,
    retargets: &Retargets,
    hierarchy: &HierarchyReader,
) -> Option<Entity> {
    // (A bone read that is gone since, the character respawned: from the
    // source's entity, as before it is read.)
    let source_bone = source_bone.filter(|&bone| hierarchy.transforms.contains(bone));
    let mut current = Some(source_bone.unwrap_or(retarget.source));
    for _ in 0..MAX_DEPTH {
        let Some(at) = current else {
            break;
        };
        if at == own_root {
            // Its source within its own character: nothing upstream.
            return None;
        }
        if retargets.contains(at) {
            return Some(at);
        }
        current = hierarchy.parent(at);
    }
    if source_bone.is_some() {
        return None;
    }
    hierarchy
        .descendants(retarget.source)
        .into_iter()
        .find(|&entity| entity != own_root && retargets.contains(entity))
}

/// Plays every [`Retarget`]'s source pose on its target (and records it
/// where there is a [`RetargetRecorder`]); a retarget that is off gives
/// its target the pose it had before. A retarget whose source is itself a
/// retarget's target plays what that retarget wrote this frame: the
/// retargets are played in waves, sources first, each wave written before
/// the next reads it.
#[allow(clippy::too_many_arguments)] // a system: its queries and resources
pub(crate) fn retarget_poses(
    mut retargets: Retargets,
    reader: SkeletonReader,
    target_ids: Query<&AnimationTargetId>,
    time: Res<Time>,
    mut writer: PoseWriter,
    mut scratch: Local<RetargetScratch>,
    mut changes: ResMut<ProblemChanges>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let RetargetScratch {
        source_locals,
        target_locals,
        writes,
        order,
        found,
        retargets_last,
        retargets_seen,
    } = &mut *scratch;
    let count = retargets.iter().len();
    if count != *retargets_last
        || retargets
            .iter()
            .any(|(_, retarget, _, _)| retarget.is_added())
    {
        *retargets_seen += 1;
        *retargets_last = count;
    }
    // Each retarget's upstream, found again where what it was found from
    // changed.
    let tree = writer.hierarchy.reader();
    found.clear();
    for (root, retarget, state, _) in &retargets {
        let source_bone = state
            .read_with
            .as_ref()
            .filter(|read| read.source == retarget.source)
            .and(state.source.as_ref())
            .and_then(|source| {
                // The hips (not the first bone read: a camera beside the
                // character, under a parent holding it, is read first).
                let hips = source.skeleton.bone(HumanoidBone::Hips).unwrap_or(0);
                source.entities.get(hips).copied()
            });
        let kept = state.upstream.is_some_and(|upstream| {
            upstream.source_bone == source_bone
                && upstream.retargets_seen == *retargets_seen
                && tree.unchanged_since(upstream.epoch)
        });
        if !kept || retarget.is_changed() {
            let upstream = Upstream {
                root: find_upstream(root, &retarget, source_bone, &retargets, &tree),
                source_bone,
                epoch: tree.epoch(),
                retargets_seen: *retargets_seen,
            };
            found.push((root, upstream));
        }
    }
    for &(root, upstream) in found.iter() {
        if let Ok((_, _, mut state, _)) = retargets.get_mut(root) {
            state.upstream = Some(upstream);
        }
    }
    order.clear();
    order.extend(
        retargets
            .iter()
            .enumerate()
            .map(|(place, (root, _, state, _))| {
                let upstream = state.upstream.and_then(|upstream| upstream.root);
                (retarget_wave(upstream, &retargets, count), place, root)
            }),
    );
    if order.iter().any(|&(wave, _, _)| wave > 0) {
        order.sort_unstable();
    }
    let mut wave_written = 0;
    for &(wave, _, root) in order.iter() {
        if wave != wave_written {
            // The sources of this wave, as the waves before wrote them.
            writer.write(writes.drain(..));
            wave_written = wave;
        }
        let Ok((target_root, retarget, mut state, recorder)) = retargets.get_mut(root) else {
            continue;
        };
        let hierarchy = &writer.hierarchy;
        let state = &mut *state;
        let mut recorder = recorder;
        let mut recorded = false;
        let outcome = (|| {
            if !retarget.enabled {
                // Nothing to write: the target is in its pre-IK pose, and
                // nothing is wrong (as with a chain that is off).
                return Ok(());
            }
            if let Some(what) = retarget.invalid_setting() {
                return Err(IkProblem::InvalidSetting(what));
            }
            if wave >= count {
                // (Its wave is the limit only where the upstreams loop.)
                return Err(IkProblem::InvalidSetting(
                    "the retargets feeding this one's source loop back (one character retargeted from another that is retargeted from it), so each would play the other's output: break the loop",
                ));
            }
            if hierarchy.transforms.get(retarget.source).is_err() {
                return Err(IkProblem::SourceMissing(retarget.source));
            }
            // This frame's poses of both sides; a side with a bone gone
            // (its character respawned under the same root) is read again.
            let target_gone = state.target.is_some()
                && state
                    .ledger
                    .entities()
                    .any(|entity| !hierarchy.transforms.contains(entity));
            if target_gone {
                state.target = None;
            }
            // (A source with an entity gone, a prop in its hand
            // despawned, say, is read again; see `resolve`.)
            let stale = if read_locals(state.source.as_ref(), source_locals, hierarchy) {
                None
            } else {
                state.source.take()
            };
            if state.source.is_none() || state.target.is_none() || retarget.is_changed() {
                resolve(target_root, &retarget, state, stale, &reader, hierarchy).map_err(
                    |(problem, error)| {
                        state.map_error = Some(error);
                        problem
                    },
                )?;
                // A side just read has every bone (`read_side` takes only
                // bones with a `Transform`).
                read_locals(state.source.as_ref(), source_locals, hierarchy);
            }
            let (Some(source), Some(target)) = (&state.source, &state.target) else {
                return Err(IkProblem::NotHumanoid);
            };
            // A source bone the transfer reads (a mapped one, or above
            // one) posed NaN or infinite (a bad key, a ragdoll gone wrong)
            // is named, and nothing is transferred: the transfer would
            // drop its move, or fail on its turn. (A prop in a hand is
            // not read.)
            if let Some(bad) = non_finite_read_bone(&source.skeleton, source_locals) {
                return Err(IkProblem::BadJoint(source.entities[bad]));
            }
            state.transfer.transfer_pose(
                &source.skeleton,
                source_locals,
                &target.skeleton,
                &retarget.settings,
                target_locals,
            );
            let (locals, written, above_all) = (&*target_locals, &state.written, &state.above_all);
            state.ledger.queue_with(writes, |slot, entry| {
                let index = written[slot];
                let found = (above_all.get(slot) == Some(&true))
                    .then(|| hierarchy.transforms.get(entry.entity).ok())
                    .flatten();
                let local = match found {
                    Some(found) => {
                        with_change_since_read(found, &target.read[index], &locals[index])
                    }
                    None => locals[index],
                };
                LocalPose {
                    rotation: local.rotation,
                    translation: local.translation,
                }
            })?;
            // (A recorder of no length records nothing: see its bake.)
            if let Some(recorder) = recorder
                .as_mut()
                .filter(|recorder| !recorder.has_bad_length())
            {
                let reading = state.target_reads;
                let going_on = !recorder.is_empty() && !recorder.is_finished();
                if going_on && !recorder.follows(reading) {
                    warn!(
                        "bevy_ik_rig: RetargetRecorder on {}: the target's bones were read anew (a bone despawned, the character respawned or its map changed), so the recording starts again with them",
                        hierarchy.label(target_root)
                    );
                    recorder.clear();
                } else if going_on
                    && (recorder.interrupted
                        || recorder.missed_a_frame(time.elapsed_secs(), time.delta_secs()))
                {
                    warn!(
                        "bevy_ik_rig: RetargetRecorder on {}: the retarget wrote nothing for a frame or more (it was off, taken off, or stopped by a problem), so the recording starts again (a clip would slide across the gap)",
                        hierarchy.label(target_root)
                    );
                    recorder.clear();
                }
                if recorder.is_empty() {
                    let targets = target
                        .entities
                        .iter()
                        .enumerate()
                        .map(|(index, entity)| {
                            let off =
                                written_off_found(&state.ledger, written, target_locals, index);
                            let keyed = keyed(&target.skeleton, &state.transfer, index, off);
                            (target_ids.get(*entity).ok().copied(), keyed)
                        })
                        .collect();
                    recorder.set_targets(targets, reading);
                }
                recorder.record(time.elapsed_secs(), target_locals);
                recorded = true;
            }
            // (Played all the same, but not as it should be.)
            match bent_bone(&source.entities, source_locals).or(state.target_bent) {
                Some(entity) => Err(IkProblem::ScaledBone(entity)),
                None => Ok(()),
            }
        })();
        if let Some(recorder) = recorder.as_mut()
            && !recorded
            && !recorder.is_empty()
            && !recorder.is_finished()
            && !recorder.interrupted
        {
            recorder.interrupted = true;
        }
        let problem = outcome.err();
        if matches!(problem, Some(IkProblem::SourceMissing(_))) {
            // Read the source again once `source` names a live character
            // (the one read so far kept, if it is named again).
            remember_source(state);
        }
        if problem != Some(IkProblem::NotHumanoid) {
            // The map's error tells of that problem only: not kept past it.
            state.map_error = None;
        }
        state.log.record(
            problem,
            "Retarget",
            target_root,
            &|entity| hierarchy.label(entity),
            state.map_error.as_deref(),
            &mut changes.pending,
        );
    }
    writer.write(writes.drain(..));
    record_ik_time(timings, IkPhase::Retarget, started);
}
