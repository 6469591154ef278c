use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::math::{Quat, Vec3};

use crate::solvers::{CcdSettings, JointConstraint, JointPose, TwoBoneSettings};

/// What stopped a chain from being solved this frame, or made its result
/// questionable. Each kind is warned about once per chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IkProblem {
    /// The target entity does not exist or has no `Transform`.
    TargetMissing(Entity),
    /// The pole entity does not exist or has no `Transform`.
    PoleMissing(Entity),
    /// The target (or pole) position is NaN or infinite.
    NonFiniteTarget,
    /// A joint of the chain has no `Transform`, or its pose is not finite.
    BadJoint(Entity),
    /// The entity has fewer ancestors than the chain needs.
    ChainTooLong {
        /// Joints the chain asked for, the end included.
        wanted: usize,
        /// Joints the hierarchy has.
        found: usize,
    },
    /// A bone of the chain has zero length.
    ZeroLengthBone,
    /// The target sits on the chain's root joint: there is no direction to
    /// aim in.
    TargetAtRoot,
    /// The solver produced a non-finite rotation; nothing was written.
    NonFiniteResult,
    /// A field of the component is NaN, infinite or out of range.
    InvalidSetting(&'static str),
    /// The ground query returned a NaN or infinite hit (treated as no hit).
    NonFiniteGround,
    /// A bone named by a rig was not found under its root.
    BoneNotFound,
    /// A leg's knee is not the ankle's parent, or its hip not the knee's.
    LegNotAChain,
    /// A retarget's source or target has no complete humanoid skeleton.
    NotHumanoid,
    /// A retarget's source entity does not exist (despawned).
    SourceMissing(Entity),
}

impl IkProblem {
    fn bit(&self) -> u16 {
        1 << match self {
            Self::TargetMissing(_) => 0,
            Self::PoleMissing(_) => 1,
            Self::NonFiniteTarget => 2,
            Self::BadJoint(_) => 3,
            Self::ChainTooLong { .. } => 4,
            Self::ZeroLengthBone => 5,
            Self::TargetAtRoot => 6,
            Self::NonFiniteResult => 7,
            Self::InvalidSetting(_) => 8,
            Self::NonFiniteGround => 9,
            Self::BoneNotFound => 10,
            Self::LegNotAChain => 11,
            Self::NotHumanoid => 12,
            Self::SourceMissing(_) => 13,
        }
    }

    /// What to tell the user: the cause and what to fix.
    pub fn advice(&self) -> String {
        match self {
            Self::TargetMissing(e) => format!(
                "its target entity {e} does not exist or has no Transform; set `target` to a live entity or an IkTarget::Position"
            ),
            Self::PoleMissing(e) => format!(
                "its pole entity {e} does not exist or has no Transform; set `pole` to a live entity, a position or None"
            ),
            Self::NonFiniteTarget => {
                "its target or pole position is NaN or infinite; the animated pose is kept until it is finite again".into()
            }
            Self::BadJoint(e) => format!(
                "joint {e} is gone, has no Transform or a non-finite one; its bones keep their animated pose"
            ),
            Self::ChainTooLong { wanted, found } => format!(
                "the chain needs {wanted} joints (the end and its ancestors) but the hierarchy has only {found}; shorten the chain or put the component on a deeper joint"
            ),
            Self::ZeroLengthBone => {
                "a bone of the chain has zero length (two joints at the same place); only the aim step runs".into()
            }
            Self::TargetAtRoot => {
                "the target sits on the chain's root joint, so there is no direction to aim in".into()
            }
            Self::NonFiniteResult => {
                "the solver produced a non-finite rotation; nothing was written (please report this)".into()
            }
            Self::InvalidSetting(what) => format!(
                "{what}; the chain keeps its animated pose until it is fixed"
            ),
            Self::NonFiniteGround => {
                "the ground query returned a NaN or infinite hit; it is treated as no ground".into()
            }
            Self::BoneNotFound => {
                "a bone it names (pelvis or a leg joint) is not under the character root; check the names, or wait until the character's scene has spawned".into()
            }
            Self::LegNotAChain => {
                "in a leg, the ankle's parent must be the knee and the knee's parent the hip".into()
            }
            Self::SourceMissing(e) => format!(
                "its source entity {e} does not exist (despawned?); the target keeps its last pose until `source` names a live character root"
            ),
            Self::NotHumanoid => {
                "its source or target is not (yet) a complete humanoid skeleton: has its scene loaded? (RetargetState::map_error says which bones)".into()
            }
        }
    }
}

/// One joint the chain wrote to: what the pose was before IK and what IK
/// wrote, so the next frame can tell an animation update from its own write.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JointRecord {
    pub entity: Entity,
    /// The joint's local rotation before IK (the animated pose).
    pub base: Quat,
    /// The local rotation IK wrote last frame.
    pub written: Quat,
}

impl JointRecord {
    /// The joint's pre-IK rotation, given its rotation now: see
    /// [`pre_ik_value`].
    pub fn pre_ik(&mut self, current: Quat) -> Quat {
        pre_ik_value(current, &mut self.base, self.written)
    }
}

/// The pre-IK value of a property IK writes every frame (a rotation, the
/// pelvis translation): `current` when something else (the animation, the
/// user) wrote it since IK did, which then becomes the new `base`; else
/// `base`, the value before IK's last write. Solving from this every frame
/// is what keeps IK from building up on bones without animation curves.
pub(crate) fn pre_ik_value<T: PartialEq + Copy>(current: T, base: &mut T, written: T) -> T {
    if current != written {
        *base = current;
    }
    *base
}

/// A chain's problem between the pass that sets it up and the one that
/// applies its solution, for the batched solves (`S`: the solver's
/// settings).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PendingSolve<S> {
    /// The solve's input besides the pose (which is in `poses`).
    pub target: Vec3,
    pub settings: S,
    /// The end joint's world rotation to take (the target's), if any.
    pub end_rotation: Option<Quat>,
    /// Where the chain sits in the frame's batch.
    pub slot: usize,
}

/// Per-chain working state, added with [`TwoBoneIk`](crate::TwoBoneIk) and
/// [`CcdIk`](crate::CcdIk): the pre-IK pose (to solve from it every frame,
/// so nothing builds up), reusable buffers (so a solve allocates nothing),
/// and the last result for debugging and UIs.
#[derive(Component, Clone, Debug)]
pub struct IkChainState {
    /// The chain's joints, root first, end last.
    pub(crate) records: Vec<JointRecord>,
    /// Scratch: the joints found this frame.
    pub(crate) entities: Vec<Entity>,
    /// Scratch: world poses, solved in place.
    pub(crate) poses: Vec<JointPose>,
    /// Each joint's limit, measured from its rest rotation (set when the
    /// joints are first found).
    pub(crate) constraints: Vec<JointConstraint>,
    /// A two-bone problem set up this frame, waiting for the batched solve.
    pub(crate) two_bone: Option<PendingSolve<TwoBoneSettings>>,
    /// A CCD problem set up this frame, waiting for the batched solve.
    pub(crate) ccd_batched: Option<PendingSolve<CcdSettings>>,
    /// Rotations queued this frame (solved, or a pre-IK pose given back);
    /// moved into their batch's write buffer when the batch is done.
    pub(crate) writes: Vec<(Entity, Quat)>,
    pub(crate) error: f32,
    pub(crate) iterations: u32,
    pub(crate) problem: Option<IkProblem>,
    warned: u16,
}

impl Default for IkChainState {
    fn default() -> Self {
        Self {
            records: Vec::new(),
            entities: Vec::new(),
            poses: Vec::new(),
            constraints: Vec::new(),
            two_bone: None,
            ccd_batched: None,
            writes: Vec::new(),
            error: f32::INFINITY,
            iterations: 0,
            problem: None,
            warned: 0,
        }
    }
}

impl IkChainState {
    /// Distance from the end joint to the target after the last solve
    /// (at full weight; world units). Infinite before the first solve.
    pub fn error(&self) -> f32 {
        self.error
    }

    /// CCD sweeps used by the last solve (0 for two-bone chains).
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// What went wrong in the last frame, if anything.
    pub fn problem(&self) -> Option<IkProblem> {
        self.problem
    }

    /// The joint entities of the chain, root first, end last, as last solved.
    pub fn joints(&self) -> impl Iterator<Item = Entity> + '_ {
        self.records.iter().map(|record| record.entity)
    }

    /// Records `problem`; returns `true` the first time this kind of problem
    /// is seen for the chain (the caller then warns).
    pub(crate) fn report(&mut self, problem: IkProblem) -> bool {
        self.problem = Some(problem);
        let first = self.warned & problem.bit() == 0;
        self.warned |= problem.bit();
        first
    }
}
