use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::world::DeferredWorld;
use bevy::math::Vec3;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;

use super::ground::GroundHit;
use super::plan::{LegSmoothing, RootTrack};
use crate::hierarchy::WorldPose;
use crate::pose_ledger::PoseLedger;
use crate::problem::{IkProblem, ProblemLog};
use crate::solvers::JointPose;

/// A bone given by entity, or by name under the character root (found once
/// the character's scene has spawned).
#[derive(Clone, Debug, PartialEq, Eq, Reflect)]
pub enum BoneRef {
    /// This entity.
    Entity(Entity),
    /// The descendant of the character root with this `Name` (of several,
    /// the one that is a skinned mesh's joint; where that does not tell,
    /// [`IkProblem::BoneNameTwice`](crate::IkProblem::BoneNameTwice)).
    Name(String),
}

impl Default for BoneRef {
    fn default() -> Self {
        Self::Name(String::new())
    }
}

impl From<Entity> for BoneRef {
    fn from(entity: Entity) -> Self {
        Self::Entity(entity)
    }
}

impl From<&str> for BoneRef {
    fn from(name: &str) -> Self {
        Self::Name(name.into())
    }
}

/// One leg: hip (thigh root), knee, ankle; the ankle's parent must be the
/// knee (or the [`hock`](Self::hock)) and the knee's parent the hip.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct FootPlantingLeg {
    /// The thigh's root joint.
    pub hip: BoneRef,
    /// The knee joint.
    pub knee: BoneRef,
    /// The ankle joint (the foot bone, or the shin's end).
    pub ankle: BoneRef,
    /// A third segment's joint, between the knee and the ankle, for legs of
    /// three segments (digitigrade: a dog's hind leg, `BackLeg`,
    /// `BackUpperLeg`, `BackLowerLeg`; a bird's or a mech's). Such a leg
    /// keeps the animation's shape: both bends scale together
    /// ([`solve_keeping_bend_ratio`](crate::solvers::solve_keeping_bend_ratio)),
    /// so neither flips.
    pub hock: Option<BoneRef>,
    /// This leg's ankle height above its sole, when it differs from
    /// [`FootPlanting::foot_height`] (a quadruped's front and hind paws).
    pub foot_height: Option<f32>,
    /// The bone that carries the visible foot when it is not below the
    /// ankle: Blender rigs with IK control bones (Quaternius' `Foot.L`
    /// under the armature, `IKFrontLeg.L` carrying a hoof) animate the foot
    /// on its own, where the animation's IK put the shin's end.
    pub foot_control: FootControl,
}

/// How a leg finds the bone that carries its foot when that bone is not
/// below the ankle ([`FootPlantingLeg::foot_control`]). Such a bone keeps
/// the offset from the ankle the animation gave it this frame, in position
/// and rotation, and follows the leg's IK (and the sole's tilt) rigidly.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub enum FootControl {
    /// When the ankle is a leaf bone (`LowerLeg.L_end`, `FootBack.L`), the
    /// character's bone that sits where the animation puts the ankle
    /// (within 5 % of the leg's length) and is neither above nor below the
    /// leg, nor carried by the pelvis, and is a skin's joint where the leg
    /// is (not a prop lying there); found once, logged at info level and
    /// named in
    /// [`LegReport::foot_control`]. None found (the usual rig, whose foot
    /// is the ankle): nothing follows.
    #[default]
    Auto,
    /// No bone follows the ankle.
    Off,
    /// This bone follows the ankle.
    Bone(BoneRef),
}

impl FootPlantingLeg {
    /// A leg from three bone names.
    pub fn named(hip: &str, knee: &str, ankle: &str) -> Self {
        Self {
            hip: hip.into(),
            knee: knee.into(),
            ankle: ankle.into(),
            hock: None,
            foot_height: None,
            foot_control: FootControl::Auto,
        }
    }

    /// A leg of three segments from four bone names, hip to ankle.
    pub fn named_digitigrade(hip: &str, knee: &str, hock: &str, ankle: &str) -> Self {
        Self {
            hock: Some(hock.into()),
            ..Self::named(hip, knee, ankle)
        }
    }
}

/// Clamps an animated character's feet to the ground. Put it on the
/// character's root: the entity whose origin is the animation's floor.
///
/// Lengths are world units; [`FootPlanting::scaled`] sets every length for a
/// character of a given leg length.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::foot_planting::{FootPlanting, FootPlantingLeg};
/// let rig = FootPlanting {
///     pelvis: "hips".into(),
///     legs: vec![
///         FootPlantingLeg::named("thigh.L", "shin.L", "foot.L"),
///         FootPlantingLeg::named("thigh.R", "shin.R", "foot.R"),
///     ],
///     foot_height: 0.08,
///     ..FootPlanting::scaled(0.9)
/// };
/// ```
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default)]
#[require(FootPlantingState)]
#[component(
    on_add = super::plugin::warn_without_foot_planting_plugin,
    on_remove = forget_removed_rig
)]
pub struct FootPlanting {
    /// The bone that carries the upper body and the legs (hips, pelvis).
    pub pelvis: BoneRef,
    /// The legs.
    pub legs: Vec<FootPlantingLeg>,
    /// Height of the ankle joint above the sole when the foot is flat.
    pub foot_height: f32,
    /// How far above the floor the ground rays start.
    pub ray_above: f32,
    /// How far below the floor the ground rays reach.
    pub ray_below: f32,
    /// Highest ground a foot is lifted to, above the animation's floor
    /// (ground above `ray_above` is not found at all: the rays start there).
    pub max_step_up: f32,
    /// Lowest ground a foot is lowered to, below the animation's floor
    /// (ground below `ray_below` is not found at all).
    pub max_step_down: f32,
    /// An animated ankle this far above its flat-foot height is fully in
    /// swing: it keeps its animated height above the ground and rotation.
    pub swing_height: f32,
    /// How fast foot offsets follow the ground, 1/s (exponential smoothing,
    /// ten times faster in stance). The ground under a foot also closes at
    /// least `swing_height * smoothing` per second of its gap, so a slope
    /// under a moving foot is followed without lag and only steps are
    /// eased in.
    pub smoothing: f32,
    /// Largest tilt of a sole toward the ground normal, radians, 0 (soles
    /// kept level) to `PI` (a quarter turn or more limits nothing).
    pub max_foot_tilt: f32,
    /// Let the pelvis rise when every foot is on higher ground.
    pub raise_pelvis: bool,
    /// A root moving farther than this in one frame is a teleport: the
    /// smoothing starts afresh (above 0: at 0 every move would be one).
    pub teleport_distance: f32,
    /// World up (against gravity).
    pub up: Vec3,
    /// The character's forward, in the root's frame (`+Z` for glTF
    /// characters): where a straight or nearly straight leg bends its knee,
    /// since it has no bend plane of its own. A leg the animation bends
    /// keeps its own plane. The one-call set-ups (`PlantHumanoidFeet`,
    /// `PlantFeetByAnkles`) measure it: the way the feet point.
    pub forward: Vec3,
    /// Stance feet held where they touched down while the root moves on
    /// (on by default, for a root that moves or turns: see
    /// [`FootLocking`]).
    pub locking: FootLocking,
    /// Blend with the animation: `0` leaves it untouched.
    pub weight: f32,
    /// `false` leaves the animation untouched.
    pub enabled: bool,
}

/// Foot locking ([`FootPlanting::locking`]): when the animation puts a foot
/// down (its [`LegReport::stance`] reaches `lock_stance`), the foot is held
/// where it touched down, along the ground, with the yaw it touched down
/// with, while the root goes on (and turns) (a
/// character controller never moves the root at exactly the clip's speed,
/// and it turns: unheld, stance feet slide). The leg's IK holds it; the
/// pelvis lowers if it must. The foot is let go, blending back to the
/// animated foot over `release_time`, when the animation lifts it (stance
/// below `release_stance`), when holding it would stretch the leg past
/// `max_stretch` of its length, when it is more than `release_radius` from
/// where the animation puts it (a turn in place, a sudden stop), when the
/// character has turned more than `release_turn` since the foot was put
/// down (a held foot keeps its yaw: past that its ankle twists against its
/// knee), or at once on a teleport; a foot let go in stance is held again
/// where it is once the blend is done.
///
/// On by default, where it helps: a foot is put down only while the root
/// moves across the ground or turns (at least `min_root_speed` or
/// `min_root_turn`), so a walk played on a root that stands still (a
/// treadmill, a preview) is left as animated rather than held and let go
/// every stride. A foot held when the root stops stays held for
/// `release_time`, then is let go into the animation's stance (an idle
/// never lifts it: there is nothing to hold it against).
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Default)]
pub struct FootLocking {
    /// Hold stance feet.
    pub enabled: bool,
    /// Stance (above 0, at most 1) at which a foot is held.
    pub lock_stance: f32,
    /// Stance below which a held foot is let go (below `lock_stance`: the
    /// gap keeps a foot near the threshold from flickering).
    pub release_stance: f32,
    /// Seconds a foot let go takes to blend back to the animated foot.
    pub release_time: f32,
    /// Let go when the hip to the held ankle is longer than this share of
    /// the leg (hip to knee to ankle; at most 1), or than the animation
    /// stretches it.
    pub max_stretch: f32,
    /// Let go when the held foot is farther than this from where the
    /// animation puts it (world units, across the ground).
    pub release_radius: f32,
    /// Let go when the character has turned more than this about up since
    /// the foot was put down (radians; a turn in place keeps the feet near
    /// the axis, so their slide alone lets them go late). A turn is
    /// measured the short way round, at most half a turn: at `PI` or more
    /// no turn lets a foot go.
    pub release_turn: f32,
    /// A foot is put down only while the root moves across the ground at
    /// least this fast (world units per second) or turns at least
    /// `min_root_turn`; both 0: whenever a frame has passed. Over the last
    /// frame and over the last 0.1 s or so, so a root that shakes in place
    /// (a character controller's noise) is not moving. On ground that
    /// moves (a deck, a turntable: a `GroundHit` naming its entity) the
    /// root's motion is measured on it, not in the world.
    pub min_root_speed: f32,
    /// Radians per second; see `min_root_speed`.
    pub min_root_turn: f32,
}

impl FootLocking {
    /// Locking on, for a character whose legs are `leg_length` long (the
    /// default, [`scaled`](Self::scaled)).
    pub fn on(leg_length: f32) -> Self {
        Self::scaled(leg_length)
    }

    /// Locking off: every foot as the planner puts it.
    pub fn off(leg_length: f32) -> Self {
        Self {
            enabled: false,
            ..Self::scaled(leg_length)
        }
    }

    /// The settings for legs `leg_length` long, locking on.
    pub fn scaled(leg_length: f32) -> Self {
        Self {
            enabled: true,
            lock_stance: 0.6,
            release_stance: 0.1,
            release_time: 0.2,
            max_stretch: 0.98,
            release_radius: 0.25 * leg_length,
            release_turn: 60f32.to_radians(),
            min_root_speed: 0.05 * leg_length,
            min_root_turn: 5f32.to_radians(),
        }
    }

    /// Why the settings cannot be used, if they cannot.
    pub(crate) fn invalid(&self) -> Option<&'static str> {
        let finite = [
            self.lock_stance,
            self.release_stance,
            self.release_time,
            self.max_stretch,
            self.release_radius,
            self.release_turn,
            self.min_root_speed,
            self.min_root_turn,
        ]
        .iter()
        .all(|value| value.is_finite() && *value >= 0.0);
        if !finite {
            Some("`locking` fields must be finite and >= 0")
        } else if self.release_stance > self.lock_stance {
            Some("`locking.release_stance` must not be above `locking.lock_stance`")
        } else if self.enabled && self.lock_stance > 1.0 {
            // (A stance is at most 1.)
            Some("`locking.lock_stance` is a stance, 0 to 1: above 1 no foot is ever held")
        } else if self.enabled && self.lock_stance == 0.0 {
            // (Every foot's stance is at least 0, a foot in the air's too.)
            Some(
                "`locking.lock_stance` is 0: every foot would be held, in the air too, and never let go by its stance",
            )
        } else if self.enabled && self.release_stance == 0.0 {
            // (A stance is never below 0: a foot in the air's is 0.)
            Some(
                "`locking.release_stance` is 0: no stance is below it, so a held foot would stay held as it lifts, until it slides or stretches away",
            )
        } else if self.enabled && self.release_radius == 0.0 {
            // (A held foot's slide is rounding at best, never below 0.)
            Some(
                "`locking.release_radius` is 0: any slide, rounding too, would let a held foot go the frame after it is held",
            )
        } else if self.enabled && self.max_stretch > 1.0 {
            Some(
                "`locking.max_stretch` is a share of the leg's length, at most 1: above it a held foot stays held after the leg can no longer reach it",
            )
        } else {
            None
        }
    }
}

impl Default for FootLocking {
    fn default() -> Self {
        Self::scaled(0.9)
    }
}

/// Where a leg's foot lock stands ([`LegReport::lock`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
pub enum LockState {
    /// Not held: where the animation (and the ground) puts it.
    #[default]
    Free,
    /// Held where it touched down.
    Held,
    /// Let go, blending back to the animated foot.
    Releasing,
}

impl FootPlanting {
    /// Settings for a character whose legs (hip to ankle) are `leg_length`
    /// long; bones still to be named.
    pub fn scaled(leg_length: f32) -> Self {
        Self {
            pelvis: BoneRef::default(),
            legs: Vec::new(),
            foot_height: 0.09 * leg_length,
            ray_above: 0.6 * leg_length,
            ray_below: 0.6 * leg_length,
            max_step_up: 0.45 * leg_length,
            max_step_down: 0.45 * leg_length,
            swing_height: 0.06 * leg_length,
            smoothing: 14.0,
            max_foot_tilt: 35f32.to_radians(),
            raise_pelvis: false,
            teleport_distance: 2.0 * leg_length,
            up: Vec3::Y,
            forward: Vec3::Z,
            locking: FootLocking::scaled(leg_length),
            weight: 1.0,
            enabled: true,
        }
    }
}

impl FootPlanting {
    /// The ankle's height above the sole of leg `leg`: its own, or the
    /// rig's.
    pub(crate) fn foot_height_of(&self, leg: usize) -> f32 {
        // (`get`: a state's legs may outnumber the component's for a
        // frame, the legs edited after the rig was planted and before its
        // gizmos are drawn.)
        self.legs
            .get(leg)
            .and_then(|leg| leg.foot_height)
            .unwrap_or(self.foot_height)
    }

    /// The bones it names: the pelvis, then `[hip, knee, ankle]` per leg
    /// (the order of [`FootPlantingState`]'s bones).
    pub(crate) fn bones(&self) -> impl Iterator<Item = &BoneRef> {
        core::iter::once(&self.pelvis).chain(
            self.legs
                .iter()
                .flat_map(|leg| [&leg.hip, &leg.knee, &leg.ankle]),
        )
    }
}

impl Default for FootPlanting {
    fn default() -> Self {
        Self::scaled(0.9)
    }
}

/// What foot planting did to one leg in the last frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub struct LegReport {
    /// Where the ground ray started (it goes down along `up` from there:
    /// under the held or released foot, not the animated one, while the
    /// foot is locked).
    pub ray_start: Vec3,
    /// Where the ray hit the ground, if it did.
    pub hit: Option<GroundHit>,
    /// The ankle as the animation placed it.
    pub animated_ankle: Vec3,
    /// The ankle's target.
    pub ankle_target: Vec3,
    /// The up the sole is turned to in stance: the ground's normal, tilted
    /// at most `max_foot_tilt` from `up` (`up` without ground: no hit, nor
    /// one within the last 0.1 s, whose ground a ray that misses keeps).
    pub sole_normal: Vec3,
    /// The smoothed offset from the animation's floor to the ground under
    /// the foot.
    pub offset: f32,
    /// The ground hit is higher than `max_step_up` above the animation's
    /// floor, or lower than `max_step_down` below it: the foot goes only
    /// that far (into a ledge too high to step on, or above a drop), as
    /// placed.
    pub beyond_step: bool,
    /// How much the foot counts as planted, 0 (swing) to 1 (stance).
    pub stance: f32,
    /// How far (along up) this foot needs the pelvis to go: its ground
    /// offset (up on higher ground, which only
    /// [`FootPlanting::raise_pelvis`] follows), or farther down when its
    /// leg could not reach.
    pub pelvis_need: f32,
    /// Distance from the ankle as written to its target; measured again
    /// after the chains where one of them, or another rig, writes the leg
    /// ([`IkProblem::LegMovedByChain`](crate::IkProblem::LegMovedByChain),
    /// [`IkProblem::LegMovedByRig`](crate::IkProblem::LegMovedByRig)).
    pub error: f32,
    /// The bone that follows the ankle ([`FootPlantingLeg::foot_control`]),
    /// if the leg has one.
    pub foot_control: Option<Entity>,
    /// The foot's lock ([`FootPlanting::locking`]).
    pub lock: LockState,
    /// Held: how far (across the ground) the held ankle is from where the
    /// planner would put it this frame (the animated ankle on the ground:
    /// on a slope that includes the sole's standoff along its normal, a
    /// centimetre or so on 20 degrees), the slide the lock takes out; at a
    /// `weight` below 1 the written ankle is between the two (see
    /// `error`).
    pub slide: f32,
}

/// Working state of a [`FootPlanting`]: its bones (the pelvis first, then
/// `[hip, knee, ankle]` per leg), each leg's smoothing, and what happened
/// last frame (for gizmos and UIs). What a frame's passes hand each other
/// lives in the system's scratch.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
// Not cloned with its entity: it holds the bones it found, which a
// clone of the character does not share; a clone finds its own.
#[component(clone_behavior = Ignore)]
pub struct FootPlantingState {
    /// The pelvis (its translation), then `[hip, knee, ankle]` per leg
    /// (their rotations).
    pub(crate) ledger: PoseLedger,
    /// What the ledger's bones were resolved from, in the same order.
    pub(crate) bone_refs: Vec<BoneRef>,
    /// How many times the rig has found its bones: what else moves its
    /// legs is looked for again when this changes.
    pub(crate) bones_found: u32,
    /// The legs' foot control bones (their translation and rotation), in
    /// leg order, for the legs that have one.
    pub(crate) feet: PoseLedger,
    /// Per leg, its foot control bone's index in `feet`, if any.
    pub(crate) foot_of_leg: Vec<Option<usize>>,
    /// What the foot controls were resolved from, per leg.
    pub(crate) foot_refs: Vec<FootControl>,
    /// The hocks of the legs of three segments (their rotations), in leg
    /// order.
    pub(crate) hocks: PoseLedger,
    /// Per leg, its hock's index in `hocks`, if it has one.
    pub(crate) hock_of_leg: Vec<Option<usize>>,
    /// What the hocks were resolved from, per leg.
    pub(crate) hock_refs: Vec<Option<BoneRef>>,
    /// Per leg: the smoothed ground height and contact.
    pub(crate) smoothing: Vec<LegSmoothing>,
    /// The root's position and the character's forward last frame, and
    /// earlier ([`RootTrack`]).
    pub(crate) last_root: Option<RootTrack>,
    pub(crate) legs: Vec<LegReport>,
    pub(crate) pelvis_offset: f32,
    /// Seconds since a leg last hit the ground.
    pub(crate) unhit_for: f32,
    pub(crate) log: ProblemLog,
    /// The settings as last checked (`None`: not checked yet): checked
    /// again only when the [`FootPlanting`] changed, not every frame.
    #[reflect(ignore)]
    pub(crate) settings_check: Option<SettingsCheck>,
    /// The rig's root was enabled again (Bevy's `Disabled` taken off):
    /// its settings and bones are read afresh, their edits meanwhile
    /// unseen by change detection.
    pub(crate) read_afresh: bool,
    /// The hierarchy's epoch when the legs were last found or checked to
    /// be parent paths (`None`: check them).
    pub(crate) hierarchy_epoch: Option<u64>,
}

/// The `on_remove` hook of [`FootPlanting`]: its state starts afresh but
/// for its problem log (what was said stays said, and a problem mended
/// when the rig comes back is announced). It reports nothing planted
/// while the rig is gone (nothing writes the bones, which go back to their
/// pose before IK), and holds nothing from before if the rig comes back,
/// whose bones it finds again.
fn forget_removed_rig(mut world: DeferredWorld, context: HookContext) {
    if let Some(mut state) = world.get_mut::<FootPlantingState>(context.entity) {
        let log = core::mem::take(&mut state.log);
        *state = FootPlantingState {
            log,
            ..FootPlantingState::default()
        };
    }
}

/// The outcome of checking a [`FootPlanting`]'s settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SettingsCheck {
    Valid,
    /// What is wrong, for [`IkProblem::InvalidSetting`].
    Invalid(&'static str),
}

/// Where a rig is between the passes of `plant_feet`.
#[derive(Clone, Debug, Default)]
pub(crate) enum RigPass {
    /// Nothing to solve this frame (disabled, zero weight).
    #[default]
    Idle,
    /// Read, with this warning so far; its rays to be cast and its legs
    /// planned.
    Read(Option<IkProblem>),
    /// Its legs are in its batch's two-bone chains from `first_leg` on, to
    /// be solved with the batch's other legs.
    Planned {
        warning: Option<IkProblem>,
        first_leg: usize,
    },
    /// Stopped by this problem.
    Failed(IkProblem),
}

/// One leg's pre-IK world poses, hip, knee, ankle.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AnimatedLeg {
    pub poses: [JointPose; 3],
    /// The hock's, between knee and ankle, in a leg of three segments.
    pub hock: Option<JointPose>,
    /// The pelvis is one of the hip's ancestors (moving it moves the leg).
    pub below_pelvis: bool,
    /// The world pose of the hip's parent.
    pub parent: WorldPose,
}

impl FootPlantingState {
    /// Per leg, what happened last frame; empty while the rig is off
    /// (disabled, or `weight` 0), while a [`problem`](Self::problem) stops
    /// it (nothing is written), and before its bones are found.
    pub fn legs(&self) -> &[LegReport] {
        &self.legs
    }

    /// How far the pelvis was moved along up last frame (negative: down;
    /// 0 while the rig is off or stopped by a problem).
    pub fn pelvis_offset(&self) -> f32 {
        self.pelvis_offset
    }

    /// What went wrong last frame, if anything.
    pub fn problem(&self) -> Option<IkProblem> {
        self.log.problem()
    }

    /// The pelvis bone, once resolved.
    pub fn pelvis(&self) -> Option<Entity> {
        self.ledger.entities().next()
    }

    /// The bones, once resolved: the pelvis, then `[hip, knee, ankle]` per
    /// leg.
    pub fn bones(&self) -> impl ExactSizeIterator<Item = Entity> + Clone + '_ {
        self.ledger.entities()
    }

    /// The hocks of the legs of three segments, once resolved, in leg order.
    pub(crate) fn hocks(&self) -> impl ExactSizeIterator<Item = Entity> + Clone + '_ {
        self.hocks.entities()
    }

    /// The legs' foot control bones, once resolved, in leg order (see
    /// [`LegReport::foot_control`] for which leg has which).
    pub fn foot_controls(&self) -> impl ExactSizeIterator<Item = Entity> + Clone + '_ {
        self.feet.entities()
    }

    /// `true` when `rig` names the bones this state was resolved from.
    pub(crate) fn resolved_from(&self, rig: &FootPlanting) -> bool {
        self.bone_refs.len() == 1 + 3 * rig.legs.len()
            && rig.bones().eq(self.bone_refs.iter())
            && rig
                .legs
                .iter()
                .map(|leg| &leg.foot_control)
                .eq(self.foot_refs.iter())
            && rig
                .legs
                .iter()
                .map(|leg| leg.hock.as_ref())
                .eq(self.hock_refs.iter().map(Option::as_ref))
    }
}
