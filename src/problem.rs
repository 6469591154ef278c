//! What went wrong, said once: [`IkProblem`] (the problems every IK
//! feature reports) and [`ProblemLog`] (the frame's problem, and a warning
//! the first time each problem is seen).

use bevy::ecs::entity::Entity;
use bevy::log::warn;
use bevy::reflect::Reflect;

/// What stopped a chain from being solved this frame, or made its result
/// questionable. Each different problem is warned about once per rig.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Reflect)]
pub enum IkProblem {
    /// The target entity does not exist or has no `Transform`.
    TargetMissing(Entity),
    /// The pole entity does not exist or has no `Transform`.
    PoleMissing(Entity),
    /// The target (or pole) position is NaN or infinite.
    NonFiniteTarget,
    /// A joint of the chain has no `Transform`, or its pose is not finite.
    BadJoint(Entity),
    /// An ancestor of the chain's root joint (not a joint itself) has no
    /// `Transform` or a non-finite one, or the hierarchy above the chain
    /// loops or is deeper than 4,096.
    BadAncestor(Entity),
    /// The target entity is one of the chain's joints or hangs below its
    /// end: moving the chain moves the target, which it then chases.
    TargetInChain(Entity),
    /// This entity's non-uniform or mirroring scale (on a joint or above
    /// the chain) bends space so that the chain cannot reach its target
    /// exactly: it lands as close as the corrected solve gets, `error()`
    /// away (measured).
    ScaledJoint(Entity),
    /// Another chain (the entity it is on) writes one of this chain's
    /// joints, or an ancestor of its root or of its target, so the pose
    /// written is not the one this chain solved: its end is `error()`
    /// from the target (measured after every chain was written).
    MovedByChain(Entity),
    /// The entity has fewer ancestors than the chain needs.
    ChainTooLong {
        /// Joints the chain asked for, the end included.
        wanted: usize,
        /// Joints the hierarchy has.
        found: usize,
    },
    /// A bone of the chain is shorter than the solvers can turn (1e-6
    /// world units, or of the reach of a chain under 1 mm): it has no
    /// direction.
    ZeroLengthBone,
    /// The target sits on the chain's root joint (an [`AimIk`]'s: on its
    /// ray's origin): there is no direction to aim in.
    ///
    /// [`AimIk`]: crate::chains::AimIk
    TargetAtRoot,
    /// An [`AimIk`](crate::chains::AimIk)'s target is nearer its joint than
    /// its ray passes (the eye's or muzzle's offset is larger than the
    /// target's distance): the ray is pointed along the direction instead.
    AimTargetTooClose,
    /// The solver produced a non-finite rotation; nothing was written.
    NonFiniteResult,
    /// A field of the component is NaN, infinite or out of range.
    InvalidSetting(&'static str),
    /// A joint's [`IkJointLimit`](crate::chains::IkJointLimit) has a NaN or
    /// infinite field (named): that joint turns freely, the rest of the
    /// chain is solved as usual.
    InvalidJointLimit {
        /// The joint whose limit it is.
        joint: Entity,
        /// The field, e.g. `axis`, `max_angle`, `rest`.
        field: &'static str,
    },
    /// The ground query returned a NaN or infinite hit (treated as no hit).
    NonFiniteGround,
    /// A bone named by a rig was not found under its root.
    BoneNotFound,
    /// A leg's knee is not the ankle's parent, or its hip not the knee's.
    LegNotAChain,
    /// The bone given to follow a chain's end (a chain's `follower`, a leg's
    /// foot control) is one of its joints, or above or below them: it moves
    /// with the chain already.
    FollowerInChain(Entity),
    /// A retarget's source or target has no complete humanoid skeleton.
    NotHumanoid,
    /// A retarget's source entity does not exist (despawned).
    SourceMissing(Entity),
}

impl IkProblem {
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
            Self::BadAncestor(e) => format!(
                "an ancestor of its root joint {e} has no Transform or a non-finite one, or the hierarchy above it loops or is deeper than 4096; the chain keeps its animated pose"
            ),
            Self::TargetInChain(e) => format!(
                "its target entity {e} is one of the chain's joints or a child of its end, so the chain would chase itself; target an entity outside the chain"
            ),
            Self::ScaledJoint(e) => format!(
                "the non-uniform or mirroring scale of {e} bends the chain's space so that it cannot reach its target exactly; it lands as close as it can, error() away (measured); a uniform scale avoids this"
            ),
            Self::MovedByChain(e) => format!(
                "the chain on {e} writes one of its joints, or an ancestor of its root or of its target, after it was solved, so it ends error() away from its target (measured); give the chains separate joints, make them one chain, or put the one that moves the other first (a CcdIk solves before every TwoBoneIk)"
            ),
            Self::ChainTooLong { wanted, found } => format!(
                "the chain needs {wanted} joints (the end and its ancestors) but the hierarchy has only {found}; shorten the chain or put the component on a deeper joint"
            ),
            Self::ZeroLengthBone => {
                "a bone of the chain is of about zero length (two joints at about the same place), so it has no direction to turn: a two-bone chain only aims, a CCD chain turns only its other joints; scale the rig up or give the chain other joints".into()
            }
            Self::TargetAtRoot => {
                "the target sits on the chain's root joint (an AimIk's: on its eye), so there is no direction to aim in; the animated pose is kept".into()
            }
            Self::AimTargetTooClose => {
                "its target is nearer the joint than the aim ray passes (the offset is larger than the target's distance), so no ray from the offset can pass through it; it is aimed along the direction instead: move the target away or shorten `axis.offset`".into()
            }
            Self::NonFiniteResult => {
                "the solver produced a non-finite rotation; nothing was written (please report this)".into()
            }
            Self::InvalidSetting(what) => format!(
                "{what}; the chain keeps its animated pose until it is fixed"
            ),
            Self::InvalidJointLimit { joint, field } => format!(
                "the IkJointLimit on joint {joint} has a NaN or infinite `{field}`; that joint turns freely (the rest of the chain is solved) until the limit is finite"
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
            Self::FollowerInChain(e) => format!(
                "the bone {e} given to follow the chain's end (a chain's follower, a leg's foot_control) is one of its joints, above them or below them, so it moves with the chain already; name a bone outside the chain (Blender's IK control bone), or none; the animated pose is kept"
            ),
            Self::SourceMissing(e) => format!(
                "its source entity {e} does not exist (despawned?); the target is left in its own pose until `source` names a live character root"
            ),
            Self::NotHumanoid => {
                "its source or target is not (yet) a complete humanoid skeleton: has its scene loaded? (RetargetState::map_error says which bones)".into()
            }
        }
    }
}

/// How many different problems a [`ProblemLog`] remembers having warned
/// about: enough for every cause a rig can have at once, few enough that a
/// rig whose target is replaced by a new despawned entity every frame does
/// not grow without end (the oldest is forgotten, and warned about again
/// if it comes back).
const REMEMBERED: usize = 16;

/// A rig's (chain's, foot-planting rig's, retarget's) problem this frame,
/// and the problems it has warned about: each different problem warns once,
/// not once per frame.
#[derive(Clone, Debug, Default, Reflect)]
pub(crate) struct ProblemLog {
    problem: Option<IkProblem>,
    warned: Vec<IkProblem>,
}

impl ProblemLog {
    /// The problem of the last frame, if any.
    pub fn problem(&self) -> Option<IkProblem> {
        self.problem
    }

    /// Records the frame's outcome; the first time a problem is seen, logs
    /// `bevy_ik_rig: {component} on {label}: {advice}` (and `detail`, in
    /// brackets). `label` is only called when a warning is logged.
    pub fn record(
        &mut self,
        problem: Option<IkProblem>,
        component: &str,
        label: impl FnOnce() -> String,
        detail: Option<&str>,
    ) {
        self.problem = problem;
        let Some(problem) = problem else {
            return;
        };
        if self.warned.contains(&problem) {
            return;
        }
        if self.warned.len() == REMEMBERED {
            self.warned.remove(0);
        }
        self.warned.push(problem);
        let detail = detail.map(|d| format!(" ({d})")).unwrap_or_default();
        warn!(
            "bevy_ik_rig: {component} on {}: {}{detail}",
            label(),
            problem.advice()
        );
    }
}
