use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::prelude::ReflectComponent;
use bevy::reflect::Reflect;
use bevy::transform::components::Transform;

use super::bone_map::HumanoidMap;
use super::transfer::{Skeleton, Transfer, TransferSettings};
use crate::pose_ledger::PoseLedger;
use crate::problem::{IkProblem, ProblemLog};

/// Plays the pose of the humanoid under `source` on the humanoid under this
/// entity, every frame. Put it on the target character's root.
///
/// The rest poses are the skins' bind poses where a skinned mesh gives
/// one, else the poses the bones have when the component is added (so,
/// for unskinned bones, insert it before the source starts to move, as
/// right after its scene has spawned). A `source` changed to another keeps
/// the rests read for the last few sources it named: switching back is
/// played from the rest read first; an unskinned source named for the
/// first time while it moves takes its pose of that frame as its rest.
/// The source may be retargeted itself: its retarget is played first, and
/// this one plays what it wrote, the same frame.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(RetargetState)]
#[component(on_add = super::plugin::warn_without_retarget_plugin)]
pub struct Retarget {
    /// The source character's root.
    pub source: Entity,
    /// The source's bone map; `None` matches its bone names.
    pub source_map: Option<HumanoidMap>,
    /// This character's bone map; `None` matches its bone names.
    pub target_map: Option<HumanoidMap>,
    /// Compensation and root motion.
    pub settings: TransferSettings,
    /// `false` leaves the target alone.
    pub enabled: bool,
}

impl Retarget {
    /// Retargets from `source`, matching both skeletons' bone names.
    pub fn from(source: Entity) -> Self {
        Self {
            source,
            source_map: None,
            target_map: None,
            settings: TransferSettings::default(),
            enabled: true,
        }
    }

    /// What is wrong with the settings, if anything (reported as
    /// [`IkProblem::InvalidSetting`]; the target keeps its own pose).
    pub fn invalid_setting(&self) -> Option<&'static str> {
        (!self.settings.root_motion_scale.is_finite())
            .then_some("`settings.root_motion_scale` has a NaN or infinite component")
    }
}

/// One side of a retarget: its bone entities (parents first) and skeleton.
#[derive(Clone, Debug, Default, Reflect)]
pub(crate) struct Side {
    pub entities: Vec<Entity>,
    pub skeleton: Skeleton,
    /// Each bone's local transform as it was when read (its rest, where no
    /// skin gives a bind pose).
    pub read: Vec<Transform>,
}

/// Working state of a [`Retarget`]: both skeletons as resolved, the
/// transfer set up between them, the target bones' pre-retarget pose (given
/// back when the retarget is off or goes), and what happened last frame.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
// Not cloned with its entity: it holds the bones it found, which a
// clone of the character does not share; a clone finds its own.
#[component(clone_behavior = Ignore)]
pub struct RetargetState {
    pub(crate) source: Option<Side>,
    pub(crate) target: Option<Side>,
    pub(crate) transfer: Transfer,
    /// The target's bones the retarget writes, and their pose before it
    /// wrote them: its humanoid bones, the bones carried with a limb's end
    /// and the bones between them, not a leaf the map does not name (a
    /// prop in a hand, which the game may move itself).
    pub(crate) ledger: PoseLedger,
    /// Each of `ledger`'s bones' index in `target`'s entities.
    pub(crate) written: Vec<usize>,
    /// Per ledger bone: it is a node above every other bone written, not
    /// one the map names (an armature node, a `Model` child the game turns
    /// to face where it walks): what the app changed of it since it was
    /// read is kept, on top of the rest the transfer poses the rest from.
    pub(crate) above_all: Vec<bool>,
    pub(crate) log: ProblemLog,
    pub(crate) map_error: Option<String>,
    /// The source and maps the sides were read with: a side whose
    /// [`Retarget`] names another is read again.
    pub(crate) read_with: Option<ReadWith>,
    /// How many times the target has been read: a recording follows one
    /// reading's bones.
    pub(crate) target_reads: u32,
    /// The target's bone whose rest scale bends the transfer (found as the
    /// target is read), if one does.
    pub(crate) target_bent: Option<Entity>,
    /// The retarget whose target holds this one's source bones, as last
    /// found: it plays first.
    pub(crate) upstream: Option<Upstream>,
    /// The sources read before the one it plays now, the latest last (at
    /// most [`EARLIER_SOURCES`]): one named again keeps the rest read for
    /// it then (read again, an unskinned source's rest would be its pose
    /// of that frame, mid-motion).
    pub(crate) earlier_sources: Vec<(Entity, Side)>,
}

/// How many sources a [`RetargetState`] remembers the rest of.
pub(crate) const EARLIER_SOURCES: usize = 4;

/// The retarget whose target holds a retarget's source bones (so the
/// source plays what it writes), and what that was found from: kept while
/// none of it changes.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub(crate) struct Upstream {
    /// That retarget's root, if a retarget holds them.
    pub root: Option<Entity>,
    /// The source's hips as read (`None` before it is).
    pub source_bone: Option<Entity>,
    /// The hierarchy's epoch (see `HierarchyReader::epoch`).
    pub epoch: Option<u64>,
    /// The count of changes to the set of retargets it was found among.
    pub retargets_seen: u64,
}

/// What a [`RetargetState`]'s sides were read from.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub(crate) struct ReadWith {
    pub source: Entity,
    pub source_map: Option<HumanoidMap>,
    pub target_map: Option<HumanoidMap>,
}

impl ReadWith {
    pub fn of(retarget: &Retarget) -> Self {
        Self {
            source: retarget.source,
            source_map: retarget.source_map.clone(),
            target_map: retarget.target_map.clone(),
        }
    }
}

impl RetargetState {
    /// The bone entities of the source and the target, parents first, once
    /// resolved.
    pub fn bones(&self) -> Option<(&[Entity], &[Entity])> {
        Some((
            &self.source.as_ref()?.entities,
            &self.target.as_ref()?.entities,
        ))
    }

    /// The target's bones that follow a limb's end, each with the end that
    /// carries it (a Blender IK control bone such as `Foot.L` beside a leg
    /// that ends in a leaf, see [`CarriedBone`](super::CarriedBone)).
    pub fn carried_bones(&self) -> impl Iterator<Item = (Entity, Entity)> + '_ {
        let target = self.target.as_ref();
        self.transfer
            .carried_bones()
            .iter()
            .filter_map(move |carried| {
                let entities = &target?.entities;
                Some((entities[carried.bone], entities[carried.by]))
            })
    }

    /// The skeletons, once resolved.
    pub fn skeletons(&self) -> Option<(&Skeleton, &Skeleton)> {
        Some((
            &self.source.as_ref()?.skeleton,
            &self.target.as_ref()?.skeleton,
        ))
    }

    /// What went wrong last frame, if anything.
    pub fn problem(&self) -> Option<IkProblem> {
        self.log.problem()
    }

    /// Why the skeletons could not be mapped, while they cannot (the
    /// problem is `NotHumanoid`): missing, ambiguous or unknown humanoid
    /// bones, by name.
    pub fn map_error(&self) -> Option<&str> {
        self.map_error.as_deref()
    }

    /// The target's leg length over the source's (hip to knee to ankle in
    /// the rest pose, the longer leg; the hips' height above the ankles
    /// where there are no legs): how root motion and foot positions scale.
    /// `None` until resolved.
    pub fn scale(&self) -> Option<f32> {
        let (source, target) = self.skeletons()?;
        Some(self.transfer.scale(source, target))
    }
}
