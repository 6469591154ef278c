//! CCD on many chains at once: [`CcdSolver::solve`]'s sweeps and
//! extrapolation, worked on [`LANES`] chains side by side in SIMD lanes.
//!
//! A CCD step waits on the one before it, so one chain keeps most of the
//! CPU idle; eight chains in the lanes of the same instructions cost little
//! more than one. Each lane stops on its own (tolerance, iteration cap),
//! is written back and takes the next chain, so lanes do not idle while
//! chains are left.
//!
//! The lanes cover free, uncapped joints that are each the direct child of
//! the one before (the usual chain), up to [`MAX_BATCHED_JOINTS`] of them;
//! other chains (limits, a step cap, rigid in-between bones, non-finite
//! input) go to [`CcdSolver::solve`], and so does a lane that meets an
//! exact half turn or a target so far away that squared lengths overflow.

use bevy::math::Vec3;

use super::ccd::{bend_if_singular, is_direct_child};
#[cfg(target_arch = "x86_64")]
use super::lanes::avx2::Avx2Lanes;
use super::lanes::{LANES, LaneFloat, LaneMask, LaneQuat, LaneVec3, Lanes, shortest_arc};
use super::{
    CcdReport, CcdSettings, CcdSolver, JointConstraint, JointLimit, JointPose, LENGTH_EPSILON,
    SMALL_BONE, is_far_target,
};

/// Most joints (not counting the effector) a chain may have to be solved in
/// lanes; longer chains are solved one by one.
pub const MAX_BATCHED_JOINTS: usize = 16;

/// One chain for [`solve_ccd_many`]: its joints (solved in place, root
/// first, effector last), limits, target and settings, and after the solve
/// what it did.
#[derive(Debug)]
pub struct CcdChain<'a> {
    pub joints: &'a mut [JointPose],
    /// As for [`CcdSolver::solve`]: `constraints[i]` limits joint `i`.
    pub constraints: &'a [JointConstraint],
    pub target: Vec3,
    pub settings: CcdSettings,
    /// Written by the solve.
    pub report: CcdReport,
    /// The joints are known to be finite and each the direct child of the
    /// one before (see [`built_by_forward_kinematics`](Self::built_by_forward_kinematics)).
    parent_path: bool,
}

impl<'a> CcdChain<'a> {
    /// A chain to solve toward `target`.
    pub fn new(
        joints: &'a mut [JointPose],
        constraints: &'a [JointConstraint],
        target: Vec3,
        settings: CcdSettings,
    ) -> Self {
        Self {
            joints,
            constraints,
            target,
            settings,
            report: CcdReport::default(),
            parent_path: false,
        }
    }

    /// The chain, its joints known to come from forward kinematics of
    /// finite local transforms, root first: each finite, each joint's
    /// parent rotation the world rotation of the one before, to the bit.
    /// The lanes take such a chain without checking that again.
    pub(crate) fn built_by_forward_kinematics(self) -> Self {
        Self {
            parent_path: true,
            ..self
        }
    }

    /// Whether the lanes can solve this chain as the scalar solver would
    /// (the same steps; bit for bit on x86).
    fn fits_lanes(&self) -> bool {
        let joints = self.joints.len();
        (2..=MAX_BATCHED_JOINTS + 1).contains(&joints)
            && self.settings.max_step_angle.is_none()
            && self
                .constraints
                .iter()
                .all(|c| c.limit == JointLimit::Free && c.rest.is_finite())
            && self.target.is_finite()
            // A far target is moved in by the scalar solve.
            && !is_far_target(self.joints[0].position, self.target)
            && self.settings.tolerance.is_finite()
            && (self.parent_path
                || (self.joints.iter().all(JointPose::is_finite)
                    && self.joints.windows(2).all(is_direct_child)))
            // Small chains are solved at unit size by the scalar solve.
            && self.joints[0].position.distance_squared(self.joints[1].position)
                >= SMALL_BONE * SMALL_BONE
    }
}

/// Solves every chain as [`CcdSolver::solve`] would (the same sweeps and
/// stops; on x86 the same bits, elsewhere the same to rounding), eight
/// chains of one length at a time in SIMD lanes (chains are grouped by
/// length, in their order, wherever they sit in `chains`). `solver` takes
/// the chains the lanes do not cover.
///
/// ```
/// # use bevy::math::{Quat, Vec3};
/// # use bevy_ik_rig::solvers::{CcdChain, CcdSettings, CcdSolver, JointPose, solve_ccd_many};
/// let tentacle: Vec<JointPose> = (0..5)
///     .map(|i| JointPose::new(Vec3::new(i as f32, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY))
///     .collect();
/// let mut poses: Vec<Vec<JointPose>> = vec![tentacle; 20];
/// let settings = CcdSettings { iterations: 32, tolerance: 1e-3, ..Default::default() };
/// let mut chains: Vec<CcdChain> = poses
///     .iter_mut()
///     .enumerate()
///     .map(|(i, joints)| CcdChain::new(joints, &[], Vec3::new(1.0, 2.0, 0.1 * i as f32), settings))
///     .collect();
/// solve_ccd_many(&mut chains, &mut CcdSolver::default());
/// for chain in &chains {
///     assert!(chain.report.error < 1e-3);
///     assert!(chain.joints[4].position.distance(chain.target) < 1e-3);
/// }
/// ```
pub fn solve_ccd_many(chains: &mut [CcdChain<'_>], solver: &mut CcdSolver) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, just checked.
        unsafe { solve_batches_avx2(chains, solver) };
        return;
    }
    solve_batches::<Lanes>(chains, solver);
}

/// [`solve_batches`] compiled for AVX2, on lanes held in AVX registers:
/// each lane operation is one instruction on all eight lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_batches_avx2(chains: &mut [CcdChain<'_>], solver: &mut CcdSolver) {
    solve_batches::<Avx2Lanes>(chains, solver);
}

/// The chains the lanes do not cover are solved one by one first; the
/// others go through the lanes in runs of one length each (in their
/// order, wherever they sit in `chains`), so interleaved lengths still
/// fill the lanes.
#[inline(always)]
fn solve_batches<L: LaneFloat>(chains: &mut [CcdChain<'_>], solver: &mut CcdSolver) {
    let mut pending = core::mem::take(&mut solver.lane_pending);
    pending.clear();
    for chain in chains.iter_mut() {
        let fits = chain.fits_lanes();
        if !fits {
            solve_one(chain, solver);
        } else {
            // What the scalar solver does first (then finds nothing to do).
            bend_if_singular(
                chain.joints,
                chain.constraints,
                chain.target,
                &chain.settings,
            );
        }
        pending.push(fits);
    }
    let mut state = BatchState::<L>::new();
    let mut first = 0;
    while let Some(start) = (first..chains.len()).find(|&index| pending[index]) {
        pending[start] = false;
        solve_run(&mut state, chains, start, &mut pending, solver);
        first = start + 1;
    }
    solver.lane_pending = pending;
}

/// The next chain after `*next` still pending with `joints` joints, taken
/// (no longer pending); `None` when there is none left.
fn next_for_lanes(
    chains: &[CcdChain<'_>],
    pending: &mut [bool],
    next: &mut usize,
    joints: usize,
) -> Option<usize> {
    while *next < chains.len() {
        let index = *next;
        *next += 1;
        if pending[index] && chains[index].joints.len() - 1 == joints {
            pending[index] = false;
            return Some(index);
        }
    }
    None
}

fn solve_one(chain: &mut CcdChain<'_>, solver: &mut CcdSolver) {
    chain.report = solver.solve(
        chain.joints,
        chain.constraints,
        chain.target,
        &chain.settings,
    );
}

/// What forward kinematics needs besides the local rotations.
struct Bones<L> {
    joints: usize,
    root_position: LaneVec3<L>,
    root_parent: LaneQuat<L>,
    /// Offset from each joint to the next, in the joint's frame.
    offsets: [LaneVec3<L>; MAX_BATCHED_JOINTS],
}

/// The lanes' solve state: the root's pose, the bones, the local rotations.
struct BatchState<L> {
    bones: Bones<L>,
    /// Local rotations before the last sweep (for the extrapolation).
    previous: [LaneQuat<L>; MAX_BATCHED_JOINTS],
    /// Local rotations now.
    current: [LaneQuat<L>; MAX_BATCHED_JOINTS],
    target: LaneVec3<L>,
    // Scratch, kept here so a batch does not clear fresh arrays:
    /// Each joint's world pose at the start of the sweep.
    world: [LaneJoint<L>; MAX_BATCHED_JOINTS],
    /// The extrapolation's per-joint change, its trial and its best.
    steps: [LaneQuat<L>; MAX_BATCHED_JOINTS],
    candidate: [LaneQuat<L>; MAX_BATCHED_JOINTS],
    best: [LaneQuat<L>; MAX_BATCHED_JOINTS],
}

impl<L: LaneFloat> BatchState<L> {
    fn new() -> Self {
        Self {
            bones: Bones {
                joints: 0,
                root_position: LaneVec3::ZERO,
                root_parent: LaneQuat::IDENTITY,
                offsets: [LaneVec3::ZERO; MAX_BATCHED_JOINTS],
            },
            previous: [LaneQuat::IDENTITY; MAX_BATCHED_JOINTS],
            current: [LaneQuat::IDENTITY; MAX_BATCHED_JOINTS],
            target: LaneVec3::ZERO,
            world: [LaneJoint::NONE; MAX_BATCHED_JOINTS],
            steps: [LaneQuat::IDENTITY; MAX_BATCHED_JOINTS],
            candidate: [LaneQuat::IDENTITY; MAX_BATCHED_JOINTS],
            best: [LaneQuat::IDENTITY; MAX_BATCHED_JOINTS],
        }
    }
}

/// A joint's world pose within a sweep.
#[derive(Clone, Copy)]
struct LaneJoint<L> {
    parent_rotation: LaneQuat<L>,
    rotation: LaneQuat<L>,
    position: LaneVec3<L>,
}

// The batch functions are inlined into the AVX2 entry point so they are
// compiled for it (and `Avx2Lanes`' intrinsics inlined into them); not in
// debug builds, where one function holding all of them would need a stack
// frame bigger than a thread has (there each intrinsic is a call).

impl<L: LaneFloat> LaneJoint<L> {
    const NONE: Self = LaneJoint {
        parent_rotation: LaneQuat::IDENTITY,
        rotation: LaneQuat::IDENTITY,
        position: LaneVec3::ZERO,
    };
}

/// Most doublings tried by one extrapolation (as the scalar solver).
const MAX_DOUBLINGS: u32 = 4;

/// Per lane: which chain it holds and how far that chain's solve is.
struct Slots<L: LaneFloat> {
    chain: [Option<usize>; LANES],
    iterations: [u32; LANES],
    iteration_cap: [u32; LANES],
    accelerate: L::Mask,
    tolerance_squared: L,
    error_squared: L,
    /// Lanes to be solved one by one instead (see the module docs).
    redo: L::Mask,
}

impl<L: LaneFloat> Slots<L> {
    /// Lanes whose chain goes on to another sweep.
    #[inline(always)]
    fn running(&self) -> L::Mask {
        let mut running = self.error_squared.gt(self.tolerance_squared) & !self.redo;
        for lane in 0..LANES {
            if self.iterations[lane] >= self.iteration_cap[lane] {
                running.clear(lane);
            }
        }
        running
    }

    #[inline(always)]
    fn occupied(&self) -> L::Mask {
        let mut occupied = L::Mask::NONE;
        for lane in 0..LANES {
            if self.chain[lane].is_some() {
                occupied.set(lane);
            }
        }
        occupied
    }
}

/// Solves a run of chains of one length, starting with `first` and taking
/// more with [`next_for_lanes`]: a lane whose chain is done is written back
/// and takes the next chain, so no lane idles while chains are left.
#[cfg_attr(not(debug_assertions), inline(always))]
fn solve_run<L: LaneFloat>(
    state: &mut BatchState<L>,
    chains: &mut [CcdChain<'_>],
    first: usize,
    pending: &mut [bool],
    solver: &mut CcdSolver,
) {
    let joints = chains[first].joints.len() - 1;
    let mut next = first + 1;
    state.bones.joints = joints;
    let mut slots = Slots {
        chain: [None; LANES],
        iterations: [0; LANES],
        iteration_cap: [0; LANES],
        accelerate: L::Mask::NONE,
        tolerance_squared: L::ZERO,
        error_squared: L::ZERO,
        redo: L::Mask::NONE,
    };
    load_lane(state, &mut slots, 0, first, &chains[first]);
    let mut more = true;
    for lane in 1..LANES {
        match next_for_lanes(chains, pending, &mut next, joints) {
            Some(index) => load_lane(state, &mut slots, lane, index, &chains[index]),
            None => {
                more = false;
                break;
            }
        }
    }
    loop {
        let mut running = slots.running();
        let done = slots.occupied() & !running;
        if done.any() && (more || !running.any()) {
            write_back(state, &mut slots, done, chains, solver);
            for lane in 0..LANES {
                if !(more && done.lane(lane)) {
                    continue;
                }
                match next_for_lanes(chains, pending, &mut next, joints) {
                    Some(index) => load_lane(state, &mut slots, lane, index, &chains[index]),
                    None => more = false,
                }
            }
            running = slots.running();
        }
        if !running.any() {
            break;
        }
        for (lane, count) in slots.iterations.iter_mut().enumerate() {
            *count += u32::from(running.lane(lane));
        }
        let (swept, stuck) = sweep(state, running, slots.tolerance_squared);
        slots.redo = slots.redo | stuck;
        let mut error_squared = running.select(swept, slots.error_squared);
        let extrapolating = running & slots.accelerate & error_squared.gt(slots.tolerance_squared);
        if extrapolating.any() {
            let extrapolated = extrapolate(state, extrapolating, error_squared);
            error_squared = extrapolating.select(extrapolated, error_squared);
        }
        slots.error_squared = error_squared;
    }
}

/// Puts chain `index` into `lane`, at its start pose.
#[inline(always)]
fn load_lane<L: LaneFloat>(
    state: &mut BatchState<L>,
    slots: &mut Slots<L>,
    lane: usize,
    index: usize,
    chain: &CcdChain<'_>,
) {
    let poses = &*chain.joints;
    let joints = state.bones.joints;
    state.bones.root_position.set(lane, poses[0].position);
    state.bones.root_parent.set(lane, poses[0].parent_rotation);
    for joint in 0..joints {
        let pair = &poses[joint..joint + 2];
        let offset = pair[0].rotation.inverse() * (pair[1].position - pair[0].position);
        state.bones.offsets[joint].set(lane, offset);
        let local = pair[0].local_rotation();
        state.current[joint].set(lane, local);
        state.previous[joint].set(lane, local);
    }
    state.target.set(lane, chain.target);
    let tolerance = chain.settings.tolerance.max(0.0);
    slots
        .tolerance_squared
        .set_lane(lane, tolerance * tolerance);
    let error_squared = poses[joints].position.distance_squared(chain.target);
    slots.error_squared.set_lane(lane, error_squared);
    slots.chain[lane] = Some(index);
    slots.iterations[lane] = 0;
    slots.iteration_cap[lane] = chain.settings.iterations;
    if chain.settings.accelerate {
        slots.accelerate.set(lane);
    } else {
        slots.accelerate.clear(lane);
    }
    // Targets whose squared distance overflows are moved by the scalar
    // solve (`tame_far_target`).
    let overflows = !(error_squared < f32::INFINITY
        && poses[0].position.distance_squared(chain.target) < f32::INFINITY);
    if overflows {
        slots.redo.set(lane);
    } else {
        slots.redo.clear(lane);
    }
}

/// Writes the chains of the `done` lanes back (positions from the final
/// rotations and the bones' offsets, as the scalar solve writes them) and
/// empties those lanes.
#[inline(always)]
fn write_back<L: LaneFloat>(
    state: &mut BatchState<L>,
    slots: &mut Slots<L>,
    done: L::Mask,
    chains: &mut [CcdChain<'_>],
    solver: &mut CcdSolver,
) {
    let joints = state.bones.joints;
    let poses = &mut state.world;
    let (end, end_parent) = forward_kinematics(&state.bones, &state.current, |index, joint| {
        poses[index] = joint;
    });
    let error = (end - state.target).length();
    for lane in 0..LANES {
        let Some(index) = slots.chain[lane].filter(|_| done.lane(lane)) else {
            continue;
        };
        slots.chain[lane] = None;
        slots.iteration_cap[lane] = 0;
        let chain = &mut chains[index];
        if slots.redo.lane(lane) {
            solve_one(chain, solver);
            continue;
        }
        let effector_local = chain.joints[joints].local_rotation();
        for (joint, pose) in chain.joints[..joints].iter_mut().enumerate() {
            *pose = JointPose::new(
                poses[joint].position.lane(lane),
                poses[joint].rotation.lane(lane),
                poses[joint].parent_rotation.lane(lane),
            );
        }
        let parent_rotation = end_parent.lane(lane);
        chain.joints[joints] = JointPose::new(
            end.lane(lane),
            (parent_rotation * effector_local).normalize(),
            parent_rotation,
        );
        chain.report = CcdReport {
            error: error.lane(lane),
            iterations: slots.iterations[lane],
            non_finite_input: false,
        };
    }
}

/// `q` scaled back to unit length, for a `q` within rounding of it
/// ([`super::renormalize`] per lane).
#[inline(always)]
fn renormalize<L: LaneFloat>(q: LaneQuat<L>) -> LaneQuat<L> {
    q.scale(L::splat(1.5) - q.length_squared() * 0.5)
}

/// Forward kinematics of `locals` (direct children): calls `visit` with
/// each joint's world pose; returns the effector's position and its parent
/// frame's rotation. The same arithmetic as the scalar solver's.
#[cfg_attr(not(debug_assertions), inline(always))]
fn forward_kinematics<L: LaneFloat>(
    bones: &Bones<L>,
    locals: &[LaneQuat<L>; MAX_BATCHED_JOINTS],
    mut visit: impl FnMut(usize, LaneJoint<L>),
) -> (LaneVec3<L>, LaneQuat<L>) {
    let mut product = bones.root_parent;
    let mut parent_rotation = bones.root_parent;
    let mut position = bones.root_position;
    for (index, (local, offset)) in locals
        .iter()
        .zip(&bones.offsets)
        .take(bones.joints)
        .enumerate()
    {
        product = product * *local;
        let rotation = renormalize(product);
        visit(
            index,
            LaneJoint {
                parent_rotation,
                rotation,
                position,
            },
        );
        position = position + rotation.rotate(*offset);
        parent_rotation = rotation;
    }
    (position, parent_rotation)
}

/// One sweep from the effector's parent back to the root, in the `running`
/// lanes. Returns the new squared errors and the lanes that met a case the
/// lanes do not handle (to be solved one by one).
#[cfg_attr(not(debug_assertions), inline(always))]
fn sweep<L: LaneFloat>(
    state: &mut BatchState<L>,
    running: L::Mask,
    tolerance_squared: L,
) -> (L, L::Mask) {
    let world = &mut state.world;
    let (mut effector, _) = forward_kinematics(&state.bones, &state.current, |index, joint| {
        world[index] = joint
    });
    let target = state.target;
    let mut error_squared = (effector - target).length_squared();
    let mut live = running;
    let mut stuck = L::Mask::NONE;
    let shortest_squared = L::splat(LENGTH_EPSILON * LENGTH_EPSILON);
    for index in (0..state.bones.joints).rev() {
        let joint = state.world[index];
        let to_effector = effector - joint.position;
        let to_target = target - joint.position;
        // `shortest_arc_between`, per lane.
        let from_squared = to_effector.length_squared();
        let to_squared = to_target.length_squared();
        let lengths_squared = from_squared * to_squared;
        let has_turn = from_squared.gt(shortest_squared) & to_squared.gt(shortest_squared);
        stuck = stuck | (live & has_turn & !lengths_squared.le(L::splat(1e36)));
        let lengths = lengths_squared.sqrt();
        let dot = to_effector.dot(to_target);
        let obtuse = dot.lt(lengths * -0.5);
        let mut turn = LaneQuat::normalized(to_effector.cross(to_target), lengths + dot);
        let (from_length, to_length) = (from_squared.sqrt(), to_squared.sqrt());
        if (live & obtuse).any() {
            let (unit_turn, no_axis) =
                shortest_arc(to_effector.divide(from_length), to_target.divide(to_length));
            stuck = stuck | (live & has_turn & obtuse & no_axis);
            turn = obtuse.select_quat(unit_turn, turn);
        }
        let local = (joint.parent_rotation.conjugate() * turn * joint.rotation).normalize();
        let ratio = from_length * (L::ONE / to_length);
        let moved = joint.position + to_target.scale(ratio);
        let moved_error_squared = (moved - target).length_squared();
        // A step that does not lower the error is not taken.
        let take = live & has_turn & moved_error_squared.lt(error_squared);
        state.current[index] = take.select_quat(local, state.current[index]);
        effector = take.select_vec(moved, effector);
        error_squared = take.select(moved_error_squared, error_squared);
        live = live & !(take & error_squared.le(tolerance_squared));
        if !live.any() {
            break;
        }
    }
    // Lanes that reached the tolerance stop on where forward kinematics
    // puts the effector, not on the stepped one.
    let reached = running & error_squared.le(tolerance_squared);
    if reached.any() {
        let (end, _) = forward_kinematics(&state.bones, &state.current, |_, _| {});
        error_squared = reached.select((end - target).length_squared(), error_squared);
    }
    (error_squared, stuck)
}

/// The scalar solver's extrapolation in the `lanes` given: tries the last
/// sweep's change 1, 2, 4 ... times over and keeps the best pose if it
/// beats `error_squared`. Returns the new squared errors.
#[cfg_attr(not(debug_assertions), inline(always))]
fn extrapolate<L: LaneFloat>(state: &mut BatchState<L>, lanes: L::Mask, error_squared: L) -> L {
    let joints = state.bones.joints;
    let BatchState {
        bones,
        previous,
        current,
        target,
        steps,
        candidate,
        best,
        ..
    } = state;
    for index in 0..joints {
        steps[index] = (previous[index].conjugate() * current[index]).normalize();
        best[index] = current[index];
    }
    let mut best_error_squared = error_squared;
    let mut trying = lanes;
    for attempt in 0..MAX_DOUBLINGS {
        for index in 0..joints {
            if attempt > 0 {
                steps[index] = (steps[index] * steps[index]).normalize();
            }
            candidate[index] = (current[index] * steps[index]).normalize();
        }
        let (end, _) = forward_kinematics(bones, candidate, |_, _| {});
        let tried = (end - *target).length_squared();
        let better = trying & tried.lt(best_error_squared);
        best_error_squared = better.select(tried, best_error_squared);
        for index in 0..joints {
            best[index] = better.select_quat(candidate[index], best[index]);
        }
        trying = better;
        if !trying.any() {
            break;
        }
    }
    // The next extrapolation continues from this sweep's result.
    for index in 0..joints {
        previous[index] = lanes.select_quat(current[index], previous[index]);
        current[index] = lanes.select_quat(best[index], current[index]);
    }
    best_error_squared
}

#[cfg(test)]
mod tests {
    use bevy::math::Quat;

    use super::*;

    /// Random free chains of 1 to 16 joints (bones along each joint's X,
    /// random local rotations), with reachable and unreachable targets,
    /// tolerances and extrapolation on and off, in mixed order.
    fn random_chains() -> Vec<(Vec<JointPose>, Vec3, CcdSettings)> {
        let mut random = crate::solvers::test_random(0x2545_f491);
        (0..300)
            .map(|index| {
                let joints = 2 + index % 16;
                let mut rotation = Quat::from_xyzw(random(), random(), random(), 1.0).normalize();
                let mut parent_rotation = Quat::IDENTITY;
                let mut position = Vec3::new(random(), random(), random());
                let mut poses = Vec::new();
                for _ in 0..joints {
                    poses.push(JointPose::new(position, rotation, parent_rotation));
                    position += rotation * Vec3::X * (0.6 + random() * 0.5);
                    parent_rotation = rotation;
                    let local = Quat::from_xyzw(random(), random(), random(), 2.0).normalize();
                    rotation = (rotation * local).normalize();
                }
                let reach = (joints - 1) as f32 * 1.1;
                let target = poses[0].position
                    + Vec3::new(random(), random(), random()) * reach * (0.4 + (index % 3) as f32);
                let settings = CcdSettings {
                    iterations: 4 + (index % 13) as u32,
                    tolerance: [1e-3, 1e-2, 0.0][index % 3],
                    accelerate: index % 5 != 0,
                    ..Default::default()
                };
                (poses, target, settings)
            })
            .collect()
    }

    /// Solves every chain with `solve` (the lanes) and one by one with
    /// [`CcdSolver::solve`], and requires the same bits.
    fn lanes_match_one_by_one(solve: impl Fn(&mut [CcdChain<'_>], &mut CcdSolver)) {
        let problems = random_chains();
        let mut in_lanes: Vec<Vec<JointPose>> = problems.iter().map(|p| p.0.clone()).collect();
        let mut chains: Vec<CcdChain> = in_lanes
            .iter_mut()
            .zip(&problems)
            .map(|(joints, (_, target, settings))| CcdChain::new(joints, &[], *target, *settings))
            .collect();
        solve(&mut chains, &mut CcdSolver::default());
        let reports: Vec<CcdReport> = chains.iter().map(|chain| chain.report).collect();
        let mut solver = CcdSolver::default();
        for ((start, target, settings), (batched, report)) in
            problems.iter().zip(in_lanes.iter().zip(&reports))
        {
            let mut one = start.clone();
            let single = solver.solve(&mut one, &[], *target, settings);
            assert_eq!(single.error.to_bits(), report.error.to_bits());
            assert_eq!(single.iterations, report.iterations);
            for (a, b) in one.iter().zip(batched) {
                let bits = |pose: &JointPose| {
                    (
                        pose.position.to_array().map(f32::to_bits),
                        pose.rotation.to_array().map(f32::to_bits),
                        pose.parent_rotation.to_array().map(f32::to_bits),
                    )
                };
                assert_eq!(bits(a), bits(b));
            }
        }
    }

    /// The portable lanes (what a CPU without AVX2 runs), bit for bit the
    /// scalar solve on x86.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn portable_lanes_match_the_scalar_solve() {
        lanes_match_one_by_one(solve_batches::<Lanes>);
    }

    /// The AVX2 lanes, bit for bit the scalar solve.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_lanes_match_the_scalar_solve() {
        if !std::is_x86_feature_detected!("avx2") {
            println!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        // SAFETY: the CPU has AVX2, just checked.
        lanes_match_one_by_one(|chains, solver| unsafe { solve_batches_avx2(chains, solver) });
    }
}
