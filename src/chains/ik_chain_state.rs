use core::any::TypeId;

use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::math::{Quat, Vec3};
use bevy::prelude::ReflectComponent;
use bevy::reflect::Reflect;

use super::systems::LimitsRead;
use crate::pose_ledger::PoseLedger;
use crate::problem::{IkProblem, ProblemLog};
use crate::solvers::JointConstraint;

/// A chain's lasting state, added with [`TwoBoneIk`](super::TwoBoneIk),
/// [`CcdIk`](super::CcdIk) and [`AimIk`](super::AimIk): its joints (their
/// pre-IK pose is on each joint, a [`PreIkPose`](crate::PreIkPose)), each
/// joint's limit, and the last result, for debugging and UIs. What a
/// frame's solve needs besides lives in the solve systems' scratch. One
/// per entity: a bone that carries two chain components has one state for
/// both, and says so ([`IkProblem::SeveralChainsOnOneBone`]).
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
// Not cloned with its entity: it holds the bones it found, which a
// clone of the character does not share; a clone finds its own.
#[component(clone_behavior = Ignore)]
pub struct IkChainState {
    /// The chain's joints, root first, end last.
    pub(crate) ledger: PoseLedger,
    /// Each joint's limit, measured from its rest rotation (set when the
    /// joints are first found).
    pub(crate) constraints: Vec<JointConstraint>,
    /// Each joint's local rotation when its joints were found: what a
    /// limit without a `rest` of its own is measured from.
    pub(crate) found_rotations: Vec<Quat>,
    /// A joint limit that could not be honoured (not finite), if any.
    pub(crate) limit_problem: Option<IkProblem>,
    /// The bone that follows the end joint (the component's `follower`),
    /// its translation and rotation written.
    pub(crate) follower: PoseLedger,
    error: f32,
    iterations: u32,
    /// An [`AimIk`](super::AimIk)'s aim as last solved (speed limit,
    /// hysteresis).
    pub(crate) aim: AimMemory,
    /// The end joint's limit held it from its target's rotation
    /// (`match_target_rotation`) when it was last written: its rotation
    /// is off the target's on purpose.
    pub(crate) end_held: bool,
    /// `CcdIk::warm_start`: each joint's turn over its pre-IK rotation
    /// (local, `pre-IK^-1 * solved`) from the last solve that reached its
    /// target; empty when there is none to start from.
    pub(crate) warm: Vec<Quat>,
    /// An [`AimIk`](super::AimIk)'s wave: how many other aim chains it
    /// hangs below (their joints among its root's ancestors). Each wave
    /// is aimed from the pose the waves before it wrote: eyes after the
    /// head they are in.
    pub(crate) aim_wave: u8,
    /// The `chain_length` the wave was numbered with (0: not numbered).
    pub(crate) aim_numbered_length: usize,
    /// A two-bone chain's knee is kept bent back, away from its pole
    /// (`solvers::knee_kept_back`, last frame's answer).
    pub(crate) knee_kept_back: bool,
    pub(crate) log: ProblemLog,
    /// Where the joints were found, to find them again cheaply.
    #[reflect(ignore)]
    pub(crate) topology: ChainTopology,
    /// The chain component's settings as last checked: the kind that
    /// checked them and why they cannot be used, if they cannot. Checked
    /// again only when the component changes (see `solve_chains_in_batches`).
    #[reflect(ignore)]
    pub(crate) settings_check: Option<(TypeId, Option<&'static str>)>,
}

/// The hierarchy around a chain's joints as last found: while the
/// hierarchy's epoch ([`HierarchyReader::epoch`](crate::hierarchy::HierarchyReader::epoch))
/// is the one noted, the ledger holds the chain's joints and `above` the
/// root's ancestors, and neither needs looking up again.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChainTopology {
    /// The epoch they were found at; `None`: look them up.
    pub epoch: Option<u64>,
    /// The root's parent and its ancestors, nearest first.
    pub above: Vec<Entity>,
    /// The epoch the chain's follower was last found outside the chain at.
    pub follower_epoch: Option<u64>,
    /// How the kind that found the joints reads their limits: a chain
    /// switched to another kind on the same bones (the tuning panel's
    /// solver switch) finds them again, its constraints read its own way.
    pub(super) limits_read: Option<LimitsRead>,
    /// An entity target found to be a root entity (no parent) and not one
    /// of the joints, at `epoch`: while the hierarchy is unchanged it still
    /// is, and its `Transform` is its world pose.
    pub root_target: Option<Entity>,
    /// Last frame's set-up met a non-uniform scale above or in the chain:
    /// this frame's starts with the affine form, not with the matrix-free
    /// one it would likely abandon (see `begin_chain`).
    pub non_uniform: bool,
}

/// What an aim chain remembers from one frame to the next.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct AimMemory {
    /// The direction aimed in, in the end bone's animated frame.
    pub direction: Option<Vec3>,
    /// The forward axis (unit, local) `direction` is the aim of.
    pub forward: Vec3,
    /// The end bone's turn as solved, in its animated frame: where it put
    /// a forward axis edited since (the speed limit starts from there).
    pub turn: Quat,
    /// The clamp or the speed limit held the aim back.
    pub clamped: bool,
    /// The ray's origin and forward axis in the animated pose (world): what
    /// the clamp is measured from.
    pub animated_ray: Option<(Vec3, Vec3)>,
}

impl AimMemory {
    /// Last frame's aim of the forward axis `forward` (unit, local):
    /// `direction`, or where last frame's turn put `forward` when the axis
    /// is not the one aimed then (edited since).
    pub(crate) fn previous(&self, forward: Option<Vec3>) -> Option<Vec3> {
        let direction = self.direction?;
        Some(match forward {
            Some(forward) if forward != self.forward => self.turn * forward,
            _ => direction,
        })
    }
}

impl Default for IkChainState {
    fn default() -> Self {
        Self {
            ledger: PoseLedger::default(),
            constraints: Vec::new(),
            found_rotations: Vec::new(),
            limit_problem: None,
            follower: PoseLedger::default(),
            error: f32::INFINITY,
            iterations: 0,
            aim: AimMemory::default(),
            end_held: false,
            warm: Vec::new(),
            aim_wave: 0,
            aim_numbered_length: 0,
            knee_kept_back: false,
            log: ProblemLog::default(),
            topology: ChainTopology::default(),
            settings_check: None,
        }
    }
}

impl IkChainState {
    /// Reads the chain's limits and settings afresh next frame, from no
    /// warm start (its entity was disabled: their edits went unseen).
    pub(crate) fn read_afresh(&mut self) {
        self.warm.clear();
        self.settings_check = None;
        self.topology.limits_read = None;
    }

    /// Forgets the last result and what the next solve would start from
    /// (the chain's component was taken off).
    pub(crate) fn forget_result(&mut self) {
        self.error = f32::INFINITY;
        self.iterations = 0;
        self.warm.clear();
        self.aim = AimMemory::default();
        self.knee_kept_back = false;
        // (The limits' edits are not followed while the chain is off its
        // bone: read in full when it is back.)
        self.topology.limits_read = None;
    }

    /// Distance from the end joint to the target as the chain was written
    /// last frame (world units): below full `weight`, where the blend of
    /// the animation and the solve puts the end, not where the solve alone
    /// would; while the chain is off (disabled, or `weight` 0), where its
    /// pre-IK pose puts it. For an [`AimIk`](super::AimIk), the target's
    /// distance from its aim ray as written. Infinite before the first
    /// frame, while a [`problem`](Self::problem) stops the solve (nothing
    /// is written), or while the chain is off and its target cannot be
    /// found.
    pub fn error(&self) -> f32 {
        self.error
    }

    /// CCD sweeps used by the last solve (0 for two-bone chains).
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// An [`AimIk`](super::AimIk) was held back by its clamp or its speed
    /// limit last frame, or held on the side it turned to for a target
    /// about behind it (a chain of several joints, or a clamp narrower than
    /// 160 degrees, keeps its side within 20 degrees of straight behind
    /// rather than swing over): so `error()` is not 0 by design.
    pub fn aim_clamped(&self) -> bool {
        self.aim.clamped
    }

    /// An [`AimIk`](super::AimIk)'s ray as the animation posed it last
    /// frame (origin and direction, world space): what its clamp is
    /// measured from (drawn as the clamp's cone by the debug gizmos).
    pub fn aim_animated_ray(&self) -> Option<(Vec3, Vec3)> {
        self.aim.animated_ray
    }

    /// What went wrong in the last frame, if anything.
    pub fn problem(&self) -> Option<IkProblem> {
        self.log.problem()
    }

    /// The joint entities of the chain, root first, end last, as last solved.
    pub fn joints(&self) -> impl ExactSizeIterator<Item = Entity> + Clone + '_ {
        self.ledger.entities()
    }

    /// Every bone the chain writes: its joints, then its follower.
    pub(crate) fn written(&self) -> impl Iterator<Item = Entity> + '_ {
        self.ledger.entities().chain(self.follower.entities())
    }

    /// Each joint's limit as the solver applies it (root first, aligned
    /// with [`joints`](Self::joints)); the end joint's is used only by a
    /// `CcdIk` that takes its target's rotation (`match_target_rotation`).
    pub fn constraints(&self) -> &[JointConstraint] {
        &self.constraints
    }

    /// Records a solve's outcome.
    pub(crate) fn set_result(&mut self, error: f32, iterations: u32) {
        self.error = error;
        self.iterations = iterations;
    }
}
