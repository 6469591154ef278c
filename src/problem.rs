//! What went wrong, said once: [`IkProblem`] (the problems every IK
//! feature reports), [`IkProblemChanged`] (triggered on the rig when its
//! problem changes, for observers, tests and editors) and [`ProblemLog`]
//! (the frame's problem, and a warning the first time each problem is
//! seen).

use bevy::app::{App, PostUpdate};
use bevy::ecs::entity::Entity;
use bevy::ecs::event::EntityEvent;
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::IntoScheduleConfigs;
use bevy::ecs::system::{Commands, Local, ResMut};
use bevy::ecs::world::{DeferredWorld, WorldId};
use bevy::log::warn;
use bevy::platform::collections::HashMap;
use bevy::reflect::Reflect;
use bevy::transform::TransformSystems;
use std::sync::Mutex;

use crate::schedule::IkSystems;

/// What stopped a chain from being solved this frame, or made its result
/// questionable. Each different problem is warned about once per rig, and
/// each change of a rig's problem is triggered on it as an
/// [`IkProblemChanged`].
#[derive(Clone, Debug, PartialEq, Reflect)]
pub enum IkProblem {
    /// The target entity does not exist or has no `Transform`.
    TargetMissing(Entity),
    /// The pole entity does not exist or has no `Transform`.
    PoleMissing(Entity),
    /// The target (or pole) position is NaN or infinite, or the target's
    /// rotation, which the chain takes (`match_target_rotation`), is not a
    /// rotation (NaN, infinite or zero).
    NonFiniteTarget,
    /// A joint of the chain has no `Transform`, or its pose is not finite.
    BadJoint(Entity),
    /// An ancestor of the chain's root joint (not a joint itself) has no
    /// `Transform` or a non-finite one, or the hierarchy above the chain
    /// loops or is deeper than 4,096.
    BadAncestor(Entity),
    /// The target entity is one of the chain's joints or its follower, or
    /// hangs below them: moving the chain moves the target, which it then
    /// chases.
    TargetInChain(Entity),
    /// This entity's non-uniform or mirroring scale (on a joint or above
    /// the chain) bends space so that the chain cannot reach its target
    /// exactly: it lands as close as the corrected solve gets, `error()`
    /// away (measured). Or, for a chain that takes its target's rotation
    /// (`match_target_rotation`), this entity's scale sets the end's frame
    /// apart from the target's: a negative one mirrors one of the two and
    /// not the other, or a non-uniform one skews one of them (no rotation
    /// turns such a frame onto the other: an axis points the other way,
    /// or the axes are not square); the chain is solved, its end turned by
    /// the target's rotation. An `AimIk` under
    /// such a scale is not aimed (its shown axes are not its rotation's):
    /// it keeps its animated pose, `error()` infinite.
    ScaledJoint(Entity),
    /// Another chain (the entity it is on) writes one of this chain's
    /// joints, or an ancestor of its root or of its target, so the pose
    /// written is not the one this chain solved: its end is `error()`
    /// from the target (measured after every chain was written), or, for
    /// a chain that takes its target's rotation (`match_target_rotation`,
    /// at full weight), turned more than 1e-3 rad off it.
    MovedByChain(Entity),
    /// A chain (the entity it is on) writes one of leg `leg`'s bones, or
    /// an ancestor of its hip, after the feet were planted (every chain
    /// solves after foot planting): the ankle ends its
    /// [`LegReport::error`](crate::foot_planting::LegReport::error) from
    /// its target (measured after every chain was written).
    LegMovedByChain {
        /// The leg's index in `FootPlanting::legs`.
        leg: usize,
        /// The entity the chain is on.
        chain: Entity,
    },
    /// Another foot-planting rig (its root) writes one of leg `leg`'s
    /// bones, or an ancestor of its hip (its pelvis, a leg of its own):
    /// both planted from the same pose and the one written last moved
    /// this leg, whose ankle ends its
    /// [`LegReport::error`](crate::foot_planting::LegReport::error) from
    /// its target (measured after every chain was written).
    LegMovedByRig {
        /// The leg's index in `FootPlanting::legs`.
        leg: usize,
        /// The root of the other rig (the entity its `FootPlanting` is on).
        rig: Entity,
    },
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
    /// The solver produced a non-finite rotation (or the chain's bones are
    /// so long, about 1e19 world units, that their squares overflow);
    /// nothing was written.
    NonFiniteResult,
    /// A field of the component is NaN, infinite or out of range.
    InvalidSetting(&'static str),
    /// A joint's [`IkJointLimit`](crate::chains::IkJointLimit) has a NaN or
    /// infinite field (named), or an axis of no length: that joint turns
    /// freely, the rest of the chain is solved as usual.
    InvalidJointLimit {
        /// The joint whose limit it is.
        joint: Entity,
        /// The field, e.g. `axis`, `max_angle`, `rest`.
        field: &'static str,
    },
    /// A joint this chain (or rig) turns carries an
    /// [`IkJointLimit`](crate::chains::IkJointLimit), which its solver does
    /// not read (only `CcdIk` keeps joints within limits): the joint may
    /// turn past it. The chain (or rig) is solved as usual.
    JointLimitIgnored(Entity),
    /// The ground query returned a NaN or infinite hit (treated as no hit).
    NonFiniteGround,
    /// A bone named by a rig was not found under its root.
    BoneNotFound {
        /// The name looked for.
        name: String,
        /// The names under the root nearest to it (the same but for case
        /// first, then by edit distance), at most three.
        nearest: Vec<String>,
    },
    /// Two entities under the root are named as the bone looked for, and
    /// neither (or both) is a skinned mesh's joint, so which one is meant
    /// cannot be told (a prop or socket named like a bone, a second copy
    /// of the skeleton): nothing is put on either.
    BoneNameTwice {
        /// The name looked for.
        name: String,
        /// The first two entities so named (breadth first).
        entities: [Entity; 2],
    },
    /// In leg `leg` (0 is the first of `FootPlanting::legs`), `bone`'s
    /// parent is `parent` where the leg says `expected`: the ankle must
    /// hang from the knee (or the hock) and the knee from the hip.
    LegNotAChain {
        /// The leg's index in `FootPlanting::legs`.
        leg: usize,
        /// The bone whose parent is not the one the leg names.
        bone: Entity,
        /// Its parent in the hierarchy (`None`: it has none).
        parent: Option<Entity>,
        /// The bone the leg names above it.
        expected: Entity,
    },
    /// The pelvis is not an ancestor of leg `leg`'s hip: lowering the
    /// pelvis does not carry the leg, which solves from its hip where the
    /// animation put it (the rig still solves). Usual cause: a `Hips` bone
    /// that is a sibling of the thighs, not their parent.
    PelvisNotAboveHip {
        /// The leg's index in `FootPlanting::legs`.
        leg: usize,
        /// The leg's hip.
        hip: Entity,
    },
    /// No leg of the rig has hit the ground for a second or more.
    NoGroundHit,
    /// The ground ([`MeshGround`](crate::foot_planting::MeshGround)) has
    /// nothing to cast against: no entity is marked
    /// [`Ground`](crate::foot_planting::Ground).
    NoGroundEntity,
    /// The ground's query cannot run: the resource named (`HeightField`
    /// for [`HeightFieldGround`](crate::foot_planting::HeightFieldGround),
    /// `Assets<Mesh>` for
    /// [`MeshGround`](crate::foot_planting::MeshGround)) is not in the
    /// app, so no ray can hit anything.
    GroundResourceMissing(&'static str),
    /// The component's plugin was not added to the app (named), so no
    /// system solves it.
    PluginMissing(&'static str),
    /// A joint of the chain is not one of the skin's joints where the end
    /// is (a scene root, an armature or a mesh node): the chain climbed out
    /// of the skeleton, and turning it would turn the whole character. The
    /// chain keeps its animated pose.
    NotABone(Entity),
    /// The target is `distance` from the chain's root joint (`root`),
    /// farther than the chain's bones reach (`reach`, their lengths added
    /// up): the end stops `distance - reach` short, straight toward it.
    TargetOutOfReach {
        /// The chain's root joint.
        root: Entity,
        /// From the root joint to the target, world units.
        distance: f32,
        /// The chain's bone lengths added up, world units.
        reach: f32,
    },
    /// The target is `distance` from the chain's root joint (`root`),
    /// nearer than the chain's end can come folded (`nearest`: its longest
    /// bone less the others): the end stops `nearest - distance` away,
    /// folded toward it.
    TargetTooNear {
        /// The chain's root joint.
        root: Entity,
        /// From the root joint to the target, world units.
        distance: f32,
        /// The nearest the folded chain's end gets to its root joint, world
        /// units.
        nearest: f32,
    },
    /// A [`CcdIk`](crate::chains::CcdIk) chain ended `error()` from its
    /// target, farther than its `tolerance` (and 1e-5 of its reach),
    /// though the target is within its bones' reach: its joint limits
    /// hold it there (`limited`: a joint of it has an `IkJointLimit`), or
    /// its `iterations` (it ran `sweeps`) ran out first.
    TargetNotReached {
        /// Sweeps the solve ran.
        sweeps: u32,
        /// A joint of the chain has a joint limit.
        limited: bool,
    },
    /// A chain's end joint (this entity) takes its target's rotation
    /// (`match_target_rotation`), and its
    /// [`IkJointLimit`](crate::chains::IkJointLimit) holds it from that
    /// rotation: it is turned as near as the limit allows.
    EndRotationHeld(Entity),
    /// The chain bends about its `hinge_axis`, and about that axis its end
    /// reaches only from `nearest` to `farthest` from the root joint: the
    /// target, `distance` from it, is out of that range (the hinge tilted
    /// off the plane of the bones, or along a bone).
    HingeCannotReach {
        /// From the root joint to the target, world units.
        distance: f32,
        /// The nearest the end gets to the root joint about the hinge.
        nearest: f32,
        /// The farthest the end gets from the root joint about the hinge.
        farthest: f32,
    },
    /// The bone given to follow a chain's end (a chain's `follower`, a leg's
    /// foot control) is one of its joints, or above or below them: it moves
    /// with the chain already. (A foot control: of any leg of the rig, or
    /// another leg's control too.)
    FollowerInChain(Entity),
    /// The bone given to follow a chain's end (a chain's `follower`, a
    /// leg's foot control) hangs below this entity, scaled to zero along
    /// an axis (a prop hidden that way): it has no place to be carried to,
    /// so it is left as it is; the chain (or leg) is solved and written.
    FollowerScaledToZero(Entity),
    /// The chain's end bone carries more than one of `TwoBoneIk`,
    /// `CcdIk` and `AimIk`. They share its one
    /// [`IkChainState`](crate::chains::IkChainState), so its `error()`
    /// would tell of one of them only, and each solve moves what the one
    /// before it wrote (an aim first, then a reach that turns the bone
    /// with its parent). Each still solves, in the schedule's order; this
    /// is reported instead of any other problem until one is removed.
    SeveralChainsOnOneBone(Entity),
    /// A retarget's source or target has no complete humanoid skeleton.
    NotHumanoid,
    /// A retarget's source entity does not exist (despawned).
    SourceMissing(Entity),
    /// A bone of a retarget's source or target (its armature, say) is
    /// scaled non-uniformly or mirrored: the transfer's model space holds
    /// a rotation and one scale per bone, so the limb directions it plays
    /// are off. It still plays.
    ScaledBone(Entity),
}

impl IkProblem {
    /// What to tell the user: the cause and what to fix (entities by id;
    /// the warnings name them, see [`Self::advice_naming`]).
    pub fn advice(&self) -> String {
        self.advice_naming(&|entity| entity.to_string())
    }

    /// [`Self::advice`], each entity written by `name`.
    pub fn advice_naming(&self, name: &dyn Fn(Entity) -> String) -> String {
        match self {
            Self::TargetMissing(e) => format!(
                "its target entity {} does not exist or has no Transform; set `target` to a live entity or an IkTarget::Position",
                name(*e)
            ),
            Self::PoleMissing(e) => format!(
                "its pole entity {} does not exist or has no Transform; set `pole` to a live entity, a position or None",
                name(*e)
            ),
            Self::NonFiniteTarget => {
                "its target or pole position is NaN or infinite, or the target's rotation, which it takes (match_target_rotation), is not a rotation (NaN, infinite or zero); the animated pose is kept until it is finite again".into()
            }
            Self::BadJoint(e) => format!(
                "joint {} is gone, has no Transform or a non-finite one; its bones keep their animated pose",
                name(*e)
            ),
            Self::BadAncestor(e) => format!(
                "an ancestor of its root joint {} has no Transform or a non-finite one, or the hierarchy above it loops or is deeper than 4096; the chain keeps its animated pose",
                name(*e)
            ),
            Self::TargetInChain(e) => format!(
                "its target entity {} is one of the chain's joints or its follower, or below them, so the chain would chase itself; target an entity outside the chain",
                name(*e)
            ),
            Self::ScaledJoint(e) => format!(
                "the non-uniform or mirroring scale of {} bends the chain's space so that it cannot reach its target exactly; it lands as close as it can, error() away (measured) (an AimIk is not aimed at all: its shown axes are not its rotation's, so it keeps its animated pose); a uniform scale avoids this",
                name(*e)
            ),
            Self::MovedByChain(e) => format!(
                "the chain on {} writes one of its joints, or an ancestor of its root or of its target, after it was solved, so it ends error() away from its target (measured); give the chains separate joints, make them one chain, or put the one that moves the other first (a CcdIk solves before every TwoBoneIk; aims solve before both, each after the aims holding its root's ancestors)",
                name(*e)
            ),
            Self::LegMovedByChain { leg, chain } => format!(
                "the chain on {} writes a bone of leg {leg}, or an ancestor of its hip, after the feet were planted (chains solve after foot planting), so its ankle ends error() from where it was planted (measured); take the chain off the leg, or turn the rig's weight down while the chain works (a kick)",
                name(*chain)
            ),
            Self::LegMovedByRig { leg, rig } => format!(
                "the FootPlanting on {} also writes a bone of leg {leg}, or an ancestor of its hip, so the two rigs plant these legs over each other and its ankle ends error() from where this rig planted it (measured); keep one FootPlanting per pair of legs (remove one, or name other bones)",
                name(*rig)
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
                "the solver produced a non-finite rotation, or the chain's bones are so long (about 1e19 world units) that their squares overflow; nothing was written (unless the bones are that long, please report this)".into()
            }
            Self::InvalidSetting(what) => format!(
                "{what}; the chain (or rig) keeps its animated pose until it is fixed"
            ),
            Self::InvalidJointLimit { joint, field } => format!(
                "the IkJointLimit on joint {} has a NaN or infinite `{field}`, or an axis of no length; that joint turns freely (the rest of the chain is solved) until the limit is mended",
                name(*joint)
            ),
            Self::JointLimitIgnored(joint) => format!(
                "joint {} carries an IkJointLimit, which only a CcdIk chain keeps to: this solver turns the joint past it (a TwoBoneIk bends about its hinge_axis toward its pole, an AimIk turns within its clamp, foot planting bends the knee toward the character's forward); make the chain a CcdIk, or take the limit off",
                name(*joint)
            ),
            Self::NonFiniteGround => {
                "the ground query returned a NaN or infinite hit; it is treated as no ground".into()
            }
            Self::BoneNotFound { name, nearest } => {
                let nearest = match nearest.as_slice() {
                    [] => "no name under it is near (and if nothing is under it yet: has the character's scene spawned?)".to_string(),
                    names => format!(
                        "the nearest names are {}",
                        names
                            .iter()
                            .map(|name| format!("\"{name}\""))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                };
                format!(
                    "no bone named \"{name}\" is under the character root (names are matched exactly, case included): {nearest}"
                )
            }
            Self::BoneNameTwice { name: bone, entities } => format!(
                "two entities under the character root are named \"{bone}\" ({} and {}) and the skin does not tell which is the bone, so neither is used: rename the other one (a prop or socket), or give the bone by entity (a rig's BoneRef::Entity; for ChainsByName, insert the chain on the bone entity itself)",
                name(entities[0]),
                name(entities[1])
            ),
            Self::LegNotAChain {
                leg,
                bone,
                parent,
                expected,
            } => format!(
                "in leg {leg}, the parent of {} is {} but the leg names {} above it: a leg is hip, knee, ankle, each the parent of the next (with a hock between knee and ankle if it has one); name the bones that are",
                name(*bone),
                parent.map_or("nothing".to_string(), name),
                name(*expected)
            ),
            Self::PelvisNotAboveHip { leg, hip } => format!(
                "the pelvis is not an ancestor of leg {leg}'s hip {}, so lowering it does not carry the leg, which solves from its hip where the animation put it; `pelvis` should name the bone the thighs hang from (often the one above the bone called Hips)",
                name(*hip)
            ),
            Self::NoGroundHit => {
                "no leg's ray has hit the ground for a second: the feet keep their animated height; check that the ground is under the character (within `ray_above` and `ray_below` of its root) and, for MeshGround, that its mesh is marked `Ground`".into()
            }
            Self::NoGroundEntity => {
                "MeshGround finds no entity marked `Ground`, so no ray can hit anything: add the `Ground` component to the terrain's mesh entities (a glTF scene's meshes are its children)".into()
            }
            Self::GroundResourceMissing("HeightField") => {
                "HeightFieldGround finds no `HeightField` resource, so no ray can hit anything: `app.insert_resource(HeightField::new(..))` (or `HeightField::flat(0.0)`), or plant on meshes with `MeshGround`".into()
            }
            Self::GroundResourceMissing(resource) => format!(
                "the ground has no `{resource}` resource, so no ray can hit anything: MeshGround casts with Bevy's mesh ray cast, which needs `AssetPlugin` and `bevy::mesh::MeshPlugin` (both in `DefaultPlugins`)"
            ),
            Self::PluginMissing(plugin) => format!(
                "no system solves it: add `{plugin}` to the app"
            ),
            Self::NotABone(joint) => format!(
                "its joint {} is not one of the skin's joints where its end is (a scene root, armature or mesh node): the chain climbed out of the skeleton, and turning it would turn the whole character; put the chain on a deeper bone or shorten it; the animated pose is kept",
                name(*joint)
            ),
            Self::TargetOutOfReach {
                root,
                distance,
                reach,
            } => format!(
                "its target is {distance:.4} from the chain's root joint {}, {:.4} beyond what its bones reach ({reach:.4}), so the end stops short; if it should get there, check where the chain starts: with a bone between (a wrist, a twist or roll bone), a TwoBoneIk on the hand starts at the forearm, so put it on the bone before the hand (the wrist) or use a CcdIk over the whole limb (a CcdIk: a longer chain_length)",
                name(*root),
                distance - reach
            ),
            Self::TargetTooNear {
                root,
                distance,
                nearest,
            } => format!(
                "its target is {distance:.4} from the chain's root joint {}, nearer than the end comes with the chain folded ({nearest:.4}: its longest bone less the others), so the end stops {:.4} away; move the target out from the root, or start the chain at another joint",
                name(*root),
                nearest - distance
            ),
            Self::TargetNotReached { sweeps, limited } => {
                let held = if *limited {
                    "its joint limits may hold it there (loosen them, or put the target where they let the chain reach), or "
                } else {
                    ""
                };
                format!(
                    "its end stops error() from its target, farther than its tolerance, though the target is within its bones' reach: {held}its {sweeps} sweeps ran out first (raise `iterations`; or remove `max_step_angle`, which turns `accelerate` off, or raise it; or turn `accelerate` on if it is off)"
                )
            }
            Self::EndRotationHeld(end) => format!(
                "its end joint {} takes the target's rotation (match_target_rotation), but its IkJointLimit holds it from that rotation: it is turned as near as the limit allows; widen the limit, or turn the target within it",
                name(*end)
            ),
            Self::HingeCannotReach {
                distance,
                nearest,
                farthest,
            } => format!(
                "bending about its hinge_axis, the end gets only {nearest:.4} to {farthest:.4} from the chain's root joint, and the target is {distance:.4} from it, so the end stops as near the target as the hinge lets it; a hinge_axis is in the middle joint's local frame and should lie across both bones (the knee's or elbow's bending axis: often X for a Blender limb, whose bones point along +Y), or be None to bend in the plane the bones make"
            ),
            Self::FollowerInChain(e) => format!(
                "the bone {} given to follow the chain's end (a chain's follower, a leg's foot_control) is one of its joints, above them or below them (a foot control: of any leg of the rig, or another leg's control), so it moves with the chain already (or with another leg); name a bone outside the rig's chains (Blender's IK control bone), or none; the animated pose is kept",
                name(*e)
            ),
            Self::FollowerScaledToZero(e) => format!(
                "the bone given to follow the chain's end (a chain's follower, a leg's foot_control) hangs below {}, whose scale is zero along an axis, so it has no place to be carried to and is left where it is; the chain is solved and written without it (hide a prop with Visibility rather than a zero scale, or take it off as the follower while it is hidden)",
                name(*e)
            ),
            Self::SeveralChainsOnOneBone(e) => format!(
                "the bone {} carries more than one of TwoBoneIk, CcdIk and AimIk: they share one IkChainState, so its error() and problem() would tell of one of them only, and each moves what the one before it wrote (an AimIk runs first; a TwoBoneIk or CcdIk then turns the bone with its parent); keep one chain per bone: to turn a hand that a TwoBoneIk places, give the TwoBoneIk a target entity turned as the hand should be, with match_target_rotation (an AimIk runs before the reaching chains, so one on the hand or below it is moved by them)",
                name(*e)
            ),
            Self::SourceMissing(e) => format!(
                "its source entity {} does not exist (despawned?); the target is left in its own pose until `source` names a live character root",
                name(*e)
            ),
            Self::ScaledBone(e) => format!(
                "the non-uniform or mirroring scale of {} bends the retarget's model space (it holds a rotation and one scale per bone), so the limb directions it plays are off; it still plays; a uniform scale avoids this (apply the scale in Blender before exporting)",
                name(*e)
            ),
            Self::NotHumanoid => {
                "its source or target is not (yet) a complete humanoid skeleton: has its scene loaded? (RetargetState::map_error says which bones)".into()
            }
        }
    }

    /// The same problem, but for measurements that change from frame to
    /// frame (a distance out of reach): what a warning and a change event
    /// are told apart by.
    fn same_kind(&self, other: &IkProblem) -> bool {
        match (self, other) {
            (Self::TargetOutOfReach { .. }, Self::TargetOutOfReach { .. }) => true,
            (Self::TargetTooNear { .. }, Self::TargetTooNear { .. }) => true,
            (Self::TargetNotReached { .. }, Self::TargetNotReached { .. }) => true,
            (Self::HingeCannotReach { .. }, Self::HingeCannotReach { .. }) => true,
            (a, b) => a == b,
        }
    }
}

/// Triggered on a rig (the entity of the chain's end joint, the
/// foot-planting rig's or the retarget's root) when its problem changes:
/// a new problem, another one, or `None` once it is fixed. Observers,
/// tests and editors learn of problems this way without reading the log
/// (an app without `LogPlugin` shows no warning) or polling `problem()`.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// # let mut app = App::new();
/// app.add_observer(|changed: On<IkProblemChanged>| {
///     if let Some(problem) = &changed.problem {
///         eprintln!("{} on {}: {}", changed.component, changed.entity, problem.advice());
///     }
/// });
/// ```
#[derive(EntityEvent, Clone, Debug, PartialEq)]
pub struct IkProblemChanged {
    /// The rig whose problem changed.
    pub entity: Entity,
    /// Its component's name: `TwoBoneIk`, `CcdIk`, `AimIk`, `FootPlanting`
    /// or `Retarget`.
    pub component: &'static str,
    /// Its problem from now on (`None`: it has none).
    pub problem: Option<IkProblem>,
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
        self.problem.clone()
    }

    /// Sets the problem outside a system's frame (already warned about and
    /// announced), e.g. a plugin missing.
    pub fn note(&mut self, problem: IkProblem) {
        self.problem = Some(problem);
    }

    /// Records the frame's outcome for `component` on `entity`: when the
    /// problem changed, the change is pushed onto `changes` (for
    /// [`announce_problem_changes`] to trigger); the first time a problem is seen, logs
    /// `bevy_ik_rig: {component} on {entity}: {advice}` (and `detail`, in
    /// brackets), entities written by `name`.
    pub fn record(
        &mut self,
        problem: Option<IkProblem>,
        component: &'static str,
        entity: Entity,
        name: &dyn Fn(Entity) -> String,
        detail: Option<&str>,
        changes: &mut Vec<ProblemChange>,
    ) {
        if problem.is_none() && self.problem.is_none() {
            // Nothing wrong, as before: the usual frame (what follows would
            // change nothing).
            return;
        }
        if !same_kind(&self.problem, &problem) {
            changes.push(ProblemChange {
                previous: self.problem.take(),
                now: IkProblemChanged {
                    entity,
                    component,
                    problem: problem.clone(),
                },
            });
        }
        self.problem = problem;
        let Some(problem) = &self.problem else {
            return;
        };
        if self.warned.iter().any(|warned| warned.same_kind(problem)) {
            return;
        }
        if self.warned.len() == REMEMBERED {
            self.warned.remove(0);
        }
        self.warned.push(problem.clone());
        let detail = detail.map(|d| format!(" ({d})")).unwrap_or_default();
        warn!(
            "bevy_ik_rig: {component} on {}: {}{detail}",
            name(entity),
            problem.advice_naming(name)
        );
    }
}

/// Both no problem, or the same kind of problem.
fn same_kind(a: &Option<IkProblem>, b: &Option<IkProblem>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.same_kind(b),
        _ => false,
    }
}

/// A rig's problem changed: from `previous` to `now`.
#[derive(Debug)]
pub(crate) struct ProblemChange {
    previous: Option<IkProblem>,
    now: IkProblemChanged,
}

/// The frame's problem changes, as the IK systems recorded them; triggered
/// at the end of the IK sets by [`announce_problem_changes`].
#[derive(Resource, Default)]
pub(crate) struct ProblemChanges {
    pub(crate) pending: Vec<ProblemChange>,
}

/// The IK plugins added to the app, for the components to say when theirs
/// is missing (see [`warn_without_plugin`]).
#[derive(Resource, Default)]
pub(crate) struct AddedPlugins {
    pub(crate) chains: bool,
    pub(crate) foot_planting: bool,
    pub(crate) retarget: bool,
    /// The check of planted legs that a chain or another rig moves, which
    /// `IkPlugin` adds.
    pub(crate) moved_legs: bool,
    /// The one-call set-ups (`SetUpPlugin`, which `IkPlugin` adds).
    pub(crate) set_ups: bool,
}

/// Triggers the frame's problem changes, once per rig: a rig whose problem
/// changed twice in the frame and came back (a chain another chain moves:
/// cleared by its solve, found again by the audit) announces nothing.
pub(crate) fn announce_problem_changes(
    mut changes: ResMut<ProblemChanges>,
    mut commands: Commands,
    mut firsts: Local<HashMap<(Entity, &'static str), usize>>,
) {
    if changes.pending.is_empty() {
        return;
    }
    firsts.clear();
    let pending = &mut changes.pending;
    let mut announced = Vec::with_capacity(pending.len());
    for change in pending.drain(..) {
        let key = (change.now.entity, change.now.component);
        match firsts.get(&key) {
            Some(&first) => {
                let first: &mut ProblemChange = &mut announced[first];
                first.now = change.now;
            }
            None => {
                firsts.insert(key, announced.len());
                announced.push(change);
            }
        }
    }
    for change in announced {
        if !same_kind(&change.previous, &change.now.problem) {
            commands.trigger(change.now);
        }
    }
}

/// Adds the problem bookkeeping every IK plugin shares (once), and marks
/// the calling plugin as added with `mark`.
pub(crate) fn add_problem_changes(app: &mut App, mark: impl FnOnce(&mut AddedPlugins)) {
    if !app.world().contains_resource::<ProblemChanges>() {
        app.init_resource::<ProblemChanges>()
            .init_resource::<AddedPlugins>()
            .add_systems(
                PostUpdate,
                announce_problem_changes
                    .after(IkSystems::Solve)
                    .before(TransformSystems::Propagate),
            );
    }
    mark(&mut app.world_mut().resource_mut::<AddedPlugins>());
}

/// Each app (world) and component already warned of a missing plugin.
static WARNED_MISSING_PLUGIN: Mutex<Vec<(WorldId, &str)>> = Mutex::new(Vec::new());

/// For a component hook (`on_add`): when the component's plugin (`plugin`,
/// checked by `added`) is not in the app, says so once per app and
/// component type, triggers the [`IkProblemChanged`] on the entity and
/// returns the problem (for the hook to put in the component's state).
pub(crate) fn warn_without_plugin(
    world: &mut DeferredWorld,
    entity: Entity,
    component: &'static str,
    plugin: &'static str,
    added: fn(&AddedPlugins) -> bool,
) -> Option<IkProblem> {
    if world.get_resource::<AddedPlugins>().is_some_and(added) {
        return None;
    }
    let problem = IkProblem::PluginMissing(plugin);
    let first = {
        // (A poisoned lock only means another thread panicked while warning.)
        let mut warned = WARNED_MISSING_PLUGIN
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let key = (world.id(), component);
        let first = !warned.contains(&key);
        if first {
            warned.push(key);
        }
        first
    };
    if first {
        warn!("bevy_ik_rig: {component} on {entity}: {}", problem.advice());
    }
    world.commands().trigger(IkProblemChanged {
        entity,
        component,
        problem: Some(problem.clone()),
    });
    Some(problem)
}
