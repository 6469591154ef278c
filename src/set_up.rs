//! Set-ups in one call, for characters whose bones do not exist yet (a glTF
//! scene that has not spawned): [`ChainsByName`] puts chains on bones by
//! name, [`PlantHumanoidFeet`] sets up [`FootPlanting`] from a humanoid's
//! bone names and bind pose, [`PlantFeetByAnkles`] from a pelvis and the
//! ankles of any number of legs (a quadruped). Each sits on the character
//! root, waits for its scene, does its work once and goes.

use bevy::app::{AnimationSystems, App, Plugin, PostUpdate};
use bevy::asset::Assets;
use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::component::Component;
use bevy::ecs::entity::{Entity, EntityHashMap};
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::schedule::IntoScheduleConfigs;
use bevy::ecs::system::{Commands, Local, Query, Res, SystemParam};
use bevy::ecs::world::DeferredWorld;
use bevy::log::warn;
use bevy::math::{Affine3A, Vec3};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::ReflectComponent;
use bevy::reflect::Reflect;

use crate::chains::{AimIk, CcdIk, TwoBoneIk};
use crate::foot_planting::{FootPlanting, FootPlantingLeg};
use crate::hierarchy::{
    HierarchyReader, IkHierarchy, WorldPose, add_skin_joints, update_skin_joints,
};
use crate::problem::{IkProblem, add_problem_changes, warn_without_plugin};
use crate::retarget::{HumanoidBone, HumanoidMap};

/// A chain to put on a bone: the component as you would insert it.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub enum BoneChain {
    /// A [`TwoBoneIk`] (on the end joint: hand, foot).
    TwoBone(TwoBoneIk),
    /// A [`CcdIk`] (on the end joint).
    Ccd(CcdIk),
    /// An [`AimIk`] (on the aimed bone: head, muzzle).
    Aim(AimIk),
}

impl From<TwoBoneIk> for BoneChain {
    fn from(ik: TwoBoneIk) -> Self {
        Self::TwoBone(ik)
    }
}

impl From<CcdIk> for BoneChain {
    fn from(ik: CcdIk) -> Self {
        Self::Ccd(ik)
    }
}

impl From<AimIk> for BoneChain {
    fn from(ik: AimIk) -> Self {
        Self::Aim(ik)
    }
}

/// On a character root, with its scene or before it spawns: each chain is
/// inserted on the bone of its name under the root as soon as that bone
/// exists; then this component removes itself. A name that is not there
/// once the scene has spawned is warned about (with the nearest names) and
/// kept in [`ChainsByName::problem`]; it is still looked for every frame.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// # use bevy_ik_rig::set_up::ChainsByName;
/// # fn spawn(mut commands: Commands, assets: Res<AssetServer>, target: Entity) {
/// let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
/// commands.spawn((
///     bevy::world_serialization::WorldAssetRoot(scene),
///     ChainsByName::default().with(
///         "hand.L",
///         TwoBoneIk {
///             target: IkTarget::Entity(target),
///             // Elbow back on this mannequin (`Local` is the shoulder
///             // bone's own axes, which exporters turn differently).
///             pole: Some(IkPole::Local(Vec3::NEG_Z)),
///             ..default()
///         },
///     ),
/// ));
/// # }
/// ```
#[derive(Component, Clone, Debug, Default, Reflect)]
#[component(on_add = warn_without_set_up_plugin::<ChainsByName>)]
#[reflect(Component)]
pub struct ChainsByName {
    /// The chains still to put on their bones, by bone name.
    pub chains: Vec<(String, BoneChain)>,
    problem: Option<IkProblem>,
}

impl ChainsByName {
    /// Adds `chain`, to go on the bone named `bone`.
    pub fn with(mut self, bone: impl Into<String>, chain: impl Into<BoneChain>) -> Self {
        self.chains.push((bone.into(), chain.into()));
        self
    }

    /// Why a chain is still waiting once the scene has spawned: a name not
    /// found ([`IkProblem::BoneNotFound`]).
    pub fn problem(&self) -> Option<IkProblem> {
        self.problem.clone()
    }
}

/// On a humanoid character's root, with its scene or before it spawns: once
/// its bones exist, finds the hips and legs by their names (the matcher
/// retargeting uses, [`HumanoidMap::match_skeleton`]: Mixamo, Unreal,
/// Rigify, Blender's `.L`/`.R` and `_l`/`_r` names, Quaternius' `Body`),
/// measures in the bind pose (the pose the skin was modelled in, from its
/// inverse bind matrices; a glTF's default pose need not be it) each leg's
/// length and each ankle's height above the root's floor, and inserts the
/// [`FootPlanting`] they give ([`FootPlanting::scaled`] by the leg length,
/// the measured foot heights); then this component removes itself. Bones
/// no skin binds are measured in the pose they have when the scene spawns.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::set_up::PlantHumanoidFeet;
/// # fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
/// let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
/// commands.spawn((
///     bevy::world_serialization::WorldAssetRoot(scene),
///     PlantHumanoidFeet::default(),
/// ));
/// # }
/// ```
#[derive(Component, Clone, Debug, Reflect)]
#[component(on_add = warn_without_set_up_plugin::<PlantHumanoidFeet>)]
#[reflect(Component)]
pub struct PlantHumanoidFeet {
    /// Foot locking ([`FootLocking`](crate::foot_planting::FootLocking)),
    /// on by default.
    pub locking: bool,
}

impl Default for PlantHumanoidFeet {
    fn default() -> Self {
        Self { locking: true }
    }
}

/// On a character root, with its scene or before it spawns: once its bones
/// exist, sets up [`FootPlanting`] with `pelvis` and one leg per ankle name,
/// each leg the ankle, its parent (the knee) and grandparent (the hip),
/// measured in the bind pose like [`PlantHumanoidFeet`]; then this
/// component removes itself. For quadrupeds and other rigs the humanoid
/// matcher does not know.
///
/// ```
/// # use bevy_ik_rig::set_up::PlantFeetByAnkles;
/// // The glTF Fox.
/// let fox = PlantFeetByAnkles::new(
///     "b_Hip_01",
///     ["b_LeftHand_011", "b_RightHand_08", "b_LeftFoot02_018", "b_RightFoot02_022"],
/// );
/// # assert_eq!(fox.ankles.len(), 4);
/// ```
#[derive(Component, Clone, Debug, Reflect)]
#[component(on_add = warn_without_set_up_plugin::<PlantFeetByAnkles>)]
#[reflect(Component)]
pub struct PlantFeetByAnkles {
    /// The bone that carries the legs.
    pub pelvis: String,
    /// Each leg's ankle (the bone at the foot's joint).
    pub ankles: Vec<String>,
    /// Foot locking, on by default.
    pub locking: bool,
}

impl Default for PlantFeetByAnkles {
    fn default() -> Self {
        Self::new("", [])
    }
}

impl PlantFeetByAnkles {
    /// A rig of `pelvis` and a leg ending at each of `ankles`.
    pub fn new<'a>(pelvis: &str, ankles: impl IntoIterator<Item = &'a str>) -> Self {
        Self {
            pelvis: pelvis.to_string(),
            ankles: ankles.into_iter().map(str::to_string).collect(),
            locking: true,
        }
    }
}

/// Adds the one-call set-ups ([`ChainsByName`], [`PlantHumanoidFeet`],
/// [`PlantFeetByAnkles`]): in
/// `PostUpdate` before animation, so a scene that spawned this frame is
/// set up before it is first animated, and its IK runs the same frame. Part of
/// [`IkPlugin`](crate::IkPlugin).
#[derive(Default)]
pub struct SetUpPlugin;

impl Plugin for SetUpPlugin {
    fn build(&self, app: &mut App) {
        // (A name two entities share is told apart by the skins' joints.)
        add_skin_joints(app);
        add_problem_changes(app, |added| added.set_ups = true);
        app.register_type::<ChainsByName>()
            .register_type::<PlantHumanoidFeet>()
            .register_type::<PlantFeetByAnkles>()
            .add_systems(
                PostUpdate,
                (
                    attach_chains_by_name,
                    plant_humanoid_feet,
                    plant_feet_by_ankles,
                )
                    .after(update_skin_joints)
                    .before(AnimationSystems),
            );
    }
}

/// The `on_add` hook of the one-call set-ups: one added to an app without
/// [`SetUpPlugin`] (nor [`IkPlugin`](crate::IkPlugin)) says so, once, and
/// a [`ChainsByName`]'s `problem()` is `PluginMissing`.
fn warn_without_set_up_plugin<C: Component>(mut world: DeferredWorld, context: HookContext) {
    let component = core::any::type_name::<C>()
        .rsplit("::")
        .next()
        .unwrap_or("set-up");
    let entity = context.entity;
    if let Some(problem) = warn_without_plugin(&mut world, entity, component, "IkPlugin", |added| {
        added.set_ups
    }) && let Some(mut chains) = world.get_mut::<ChainsByName>(entity)
    {
        chains.problem = Some(problem);
    }
}

/// Puts each waiting chain of a [`ChainsByName`] on its bone.
fn attach_chains_by_name(
    mut roots: Query<(Entity, &mut ChainsByName)>,
    hierarchy: IkHierarchy,
    mut commands: Commands,
) {
    let reader = hierarchy.reader();
    for (root, mut waiting) in &mut roots {
        if !has_spawned(&reader, root) {
            continue;
        }
        let mut missing = None;
        let chains = core::mem::take(&mut waiting.chains);
        // The bones given a chain, and its kind: a second of a kind would
        // replace the first.
        let mut placed: Vec<(Entity, core::mem::Discriminant<BoneChain>)> = Vec::new();
        for (name, chain) in chains {
            match reader.find_bone(root, &name) {
                Ok(bone) => {
                    let kind = (bone, core::mem::discriminant(&chain));
                    if placed.contains(&kind) {
                        warn!(
                            "bevy_ik_rig: ChainsByName on {}: {name} is given two chains of one kind; a bone holds one of each, so the later is put on it",
                            reader.label(root)
                        );
                    }
                    placed.push(kind);
                    let mut bone = commands.entity(bone);
                    match chain {
                        BoneChain::TwoBone(ik) => bone.insert(ik),
                        BoneChain::Ccd(ik) => bone.insert(ik),
                        BoneChain::Aim(ik) => bone.insert(ik),
                    };
                }
                Err(problem) => {
                    missing = missing.or(Some(problem));
                    waiting.chains.push((name, chain));
                }
            }
        }
        if waiting.chains.is_empty() {
            commands.entity(root).remove::<ChainsByName>();
        } else if missing != waiting.problem {
            if let Some(problem) = &missing {
                warn!(
                    "bevy_ik_rig: ChainsByName on {}: {}; the chain waits for it",
                    reader.label(root),
                    problem.advice_naming(&|entity| reader.label(entity))
                );
            }
            waiting.problem = missing;
        }
    }
}

/// Sets up the [`FootPlanting`] of each [`PlantHumanoidFeet`] whose scene
/// has spawned.
fn plant_humanoid_feet(
    roots: Query<(Entity, Ref<PlantHumanoidFeet>)>,
    hierarchy: IkHierarchy,
    skins: Skins,
    mut waiting: Local<WaitingRigs>,
    mut commands: Commands,
) {
    let reader = hierarchy.reader();
    waiting.forget_gone(|root| roots.contains(root));
    for (root, request) in &roots {
        waiting.try_set_up::<PlantHumanoidFeet>(
            &mut commands,
            &reader,
            root,
            request.is_changed(),
            "PlantHumanoidFeet",
            request.locking,
            || humanoid_foot_planting(root, &reader, &skins.bind_pose(root, &reader)),
        );
    }
}

/// The roots whose rig a set-up could not measure yet: the hierarchy's
/// epoch it last tried at, and why it failed.
#[derive(Default)]
struct WaitingRigs(EntityHashMap<(Option<u64>, Unmeasured)>);

/// Why a rig could not be measured yet.
struct Unmeasured {
    why: String,
    /// The cause passes by itself (a pose of no size or not finite: a
    /// character spawned at a scale of 0 and grown, a bone posed NaN for a
    /// frame): measured again every frame, not only when the hierarchy
    /// changes.
    each_frame: bool,
}

impl From<String> for Unmeasured {
    fn from(why: String) -> Self {
        Self {
            why,
            each_frame: false,
        }
    }
}

/// [`Unmeasured`], measured again each frame.
fn until_it_has_a_pose(why: String) -> Unmeasured {
    Unmeasured {
        why,
        each_frame: true,
    }
}

impl WaitingRigs {
    /// Forgets the roots that no longer wait (`waits`: still has its
    /// set-up component).
    fn forget_gone(&mut self, waits: impl Fn(Entity) -> bool) {
        if !self.0.is_empty() {
            self.0.retain(|&root, _| waits(root));
        }
    }

    /// Once `root` has children, measures its rig with `measure` and
    /// inserts it (locking on if asked, as by default), taking the set-up
    /// component off. A rig that cannot be measured yet (the root had
    /// another child before its scene spawned, the scene is not all there,
    /// a bone is named wrong) is tried again when the hierarchy changes or
    /// the set-up component does (`edited`), and warned about when its
    /// reason changes.
    #[allow(clippy::too_many_arguments)]
    fn try_set_up<C: Component>(
        &mut self,
        commands: &mut Commands,
        reader: &HierarchyReader,
        root: Entity,
        edited: bool,
        set_up: &str,
        locking: bool,
        measure: impl FnOnce() -> Result<FootPlanting, Unmeasured>,
    ) {
        let tried = self.0.get(&root);
        let tried_at_this_hierarchy = tried
            .is_some_and(|(epoch, why)| !why.each_frame && *epoch == reader.epoch())
            && !edited;
        if !has_spawned(reader, root) || tried_at_this_hierarchy {
            return;
        }
        match measure() {
            Ok(mut rig) => {
                rig.locking.enabled = locking;
                commands.entity(root).insert(rig).remove::<C>();
                self.0.remove(&root);
            }
            Err(unmeasured) => {
                if tried.is_none_or(|(_, before)| before.why != unmeasured.why) {
                    let when = if unmeasured.each_frame {
                        "it is measured again each frame until it has a finite pose of some size"
                    } else {
                        "it is measured again when the hierarchy under it or the set-up changes"
                    };
                    warn!(
                        "bevy_ik_rig: {set_up} on {}: {}; no FootPlanting yet: {when} (or give one by hand, naming the bones)",
                        reader.label(root),
                        unmeasured.why
                    );
                }
                self.0.insert(root, (reader.epoch(), unmeasured));
            }
        }
    }
}

/// The root's scene has spawned: it has children (a glTF scene spawns
/// all its nodes at once).
fn has_spawned(reader: &HierarchyReader, root: Entity) -> bool {
    reader.children(root).next().is_some()
}

/// The skinned meshes, to measure a character in its bind pose.
#[derive(SystemParam)]
struct Skins<'w, 's> {
    skins: Query<'w, 's, &'static SkinnedMesh>,
    inverse_bindposes: Option<Res<'w, Assets<SkinnedMeshInverseBindposes>>>,
}

impl Skins<'_, '_> {
    /// The bind pose of the bones the skins under `root` bind.
    ///
    /// A skin's inverse bind matrices give its joints' bind poses up to one
    /// transform, and exporters differ in which: Blender's (the Quaternius
    /// files: an x100, turned armature) are in the skinned mesh node's
    /// frame, KayKit's in the scene's. Of the two, the one that puts the
    /// joints nearer where the scene spawned them is taken: the other is
    /// off by the whole armature's turn or scale, far more than any pose.
    fn bind_pose(&self, root: Entity, reader: &HierarchyReader) -> BindPose {
        let mut bind_pose = BindPose::default();
        let (Some(inverse_bindposes), Some(root_pose)) =
            (&self.inverse_bindposes, reader.world_pose(root))
        else {
            return bind_pose;
        };
        for mesh in reader.descendants(root) {
            let Ok(skin) = self.skins.get(mesh) else {
                continue;
            };
            let (Some(matrices), Some(mesh_pose)) = (
                inverse_bindposes.get(&skin.inverse_bindposes),
                reader.world_pose(mesh),
            ) else {
                continue;
            };
            let joints: Vec<(Entity, Affine3A, Vec3)> = skin
                .joints
                .iter()
                .zip(matrices.iter())
                .filter_map(|(joint, inverse_bind)| {
                    let now = reader.world_pose(*joint)?.translation();
                    let bind = Affine3A::from_mat4(inverse_bind.inverse());
                    // (A matrix that does not invert tells nothing of the
                    // frame: left out, not let spoil every joint's fit.)
                    bind.is_finite().then_some((*joint, bind, now))
                })
                .collect();
            let distance = |frame: Affine3A| -> f32 {
                joints
                    .iter()
                    .map(|(_, bind, now)| {
                        (frame * *bind).translation.distance_squared((*now).into())
                    })
                    .sum()
            };
            // A mesh scaled to nothing (a prop hidden so) has no frame to
            // tell: its skin is passed by, another's binds the joints.
            let det = mesh_pose.affine.matrix3.determinant();
            if !(det.is_finite() && det.abs() > 1e-9 * root_pose.affine.matrix3.determinant().abs())
            {
                continue;
            }
            let frame = [mesh_pose.affine, root_pose.affine]
                .into_iter()
                .map(|frame| (frame, distance(frame)))
                .filter(|(_, distance)| distance.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(frame, _)| frame);
            let Some(frame) = frame else {
                continue;
            };
            for (joint, bind, _) in &joints {
                bind_pose.poses.entry(*joint).or_insert(frame * *bind);
            }
        }
        bind_pose
    }
}

/// Where each bone of a character is in its bind pose, the pose its mesh
/// was modelled and skinned in. A glTF's default pose (the one its scene
/// spawns in) need not be it: the GDQuest mannequin spawns with its ankles
/// 2 cm apart in height, and stands level in its bind pose.
#[derive(Default)]
struct BindPose {
    poses: bevy::ecs::entity::EntityHashMap<Affine3A>,
}

impl BindPose {
    /// `bone`'s bind-pose world position. A bone no skin binds (a leaf
    /// `_end` bone) keeps its spawned offset from the nearest ancestor a
    /// skin binds; without one, its spawned position.
    fn position(&self, reader: &HierarchyReader, bone: Entity) -> Result<Vec3, Unmeasured> {
        let now = reader
            .world_pose(bone)
            .ok_or_else(|| {
                until_it_has_a_pose(format!("{} has no finite pose", reader.label(bone)))
            })?
            .affine;
        let mut ancestor = Some(bone);
        while let Some(joint) = ancestor {
            if let Some(bind) = self.poses.get(&joint) {
                let joint_now = reader.world_pose(joint).map_or(now, |pose| pose.affine);
                let position = (*bind * joint_now.inverse() * now).translation;
                return Ok(position.into());
            }
            ancestor = reader.parent(joint);
        }
        Ok(now.translation.into())
    }
}

/// [`PlantHumanoidFeet`]'s rig for the humanoid under `root`, measured in
/// its bind pose.
fn humanoid_foot_planting(
    root: Entity,
    reader: &HierarchyReader,
    bind_pose: &BindPose,
) -> Result<FootPlanting, Unmeasured> {
    let bones: Vec<Entity> = reader
        .descendants(root)
        .into_iter()
        .filter(|bone| reader.name(*bone).is_some())
        .collect();
    let bone_names: Vec<&str> = bones
        .iter()
        .map(|bone| reader.name(*bone).unwrap_or(""))
        .collect();
    let parents: Vec<Option<usize>> = bones
        .iter()
        .map(|bone| {
            let parent = reader.parent(*bone)?;
            bones.iter().position(|other| *other == parent)
        })
        .collect();
    let map = HumanoidMap::match_skeleton(&bone_names, &parents);
    let find = |bone: HumanoidBone| -> Result<(String, Entity, Vec3), Unmeasured> {
        let name = map.name(bone).ok_or_else(|| {
            let key = format!("{bone:?}");
            match map.ambiguous.iter().find(|(ambiguous, _)| *ambiguous == key) {
                Some((_, candidates)) => format!(
                    "several bones look like the humanoid's {bone:?} ({}), so none is guessed: name the legs in a FootPlanting (FootPlantingLeg::named) or use PlantFeetByAnkles",
                    candidates.join(", ")
                ),
                None => format!("no bone name looks like the humanoid's {bone:?}"),
            }
        })?;
        // The bone foot planting will drive (a skin's joint before a prop
        // or mesh named like it), not the first entity so named.
        let entity = reader
            .find_bone(root, name)
            .map_err(|problem| problem.advice())?;
        Ok((
            name.to_string(),
            entity,
            bind_pose.position(reader, entity)?,
        ))
    };
    let (hips, _, _) = find(HumanoidBone::Hips)?;
    let legs = [
        [
            HumanoidBone::UpperLegL,
            HumanoidBone::LowerLegL,
            HumanoidBone::FootL,
        ],
        [
            HumanoidBone::UpperLegR,
            HumanoidBone::LowerLegR,
            HumanoidBone::FootR,
        ],
    ]
    .iter()
    .map(|leg| {
        let [
            (hip, _, at_hip),
            (knee, _, at_knee),
            (ankle, foot, at_ankle),
        ] = [find(leg[0])?, find(leg[1])?, find(leg[2])?];
        Ok(MeasuredLeg {
            names: [hip, knee, ankle],
            positions: [at_hip, at_knee, at_ankle],
            toe: toe_of(foot, reader, bind_pose),
        })
    })
    .collect::<Result<Vec<_>, Unmeasured>>()?;
    measured_rig(root, reader, &hips, &legs, LegSides::LeftRight)
}

/// A leg's bone names and rest positions, hip to ankle, and where its
/// foot's toe is (see [`toe_of`]).
struct MeasuredLeg {
    names: [String; 3],
    positions: [Vec3; 3],
    toe: Option<Vec3>,
}

/// The bind-pose position of the child of `ankle` farthest from it (the
/// toe or the ball of the foot, ahead of the ankle), if it has one.
fn toe_of(ankle: Entity, reader: &HierarchyReader, bind_pose: &BindPose) -> Option<Vec3> {
    let at = bind_pose.position(reader, ankle).ok()?;
    reader
        .children(ankle)
        .filter_map(|child| bind_pose.position(reader, child).ok())
        .max_by(|a, b| a.distance_squared(at).total_cmp(&b.distance_squared(at)))
}

/// The way the feet point (each foot's toe from its ankle, along the
/// ground), in the frame of the root (`root` its world pose, read back as
/// foot planting reads `forward`: through its linear part where it is
/// mirrored): the character's forward. `None` where no foot has a toe,
/// or they point no way together.
fn forward_of_feet(measured: &[MeasuredLeg], up: Vec3, root: &WorldPose) -> Option<Vec3> {
    let toes = measured.iter().filter_map(|leg| {
        let along = leg.toe.filter(|toe| toe.is_finite())? - leg.positions[2];
        (along - up * along.dot(up)).try_normalize()
    });
    in_root_frame(toes.sum::<Vec3>().try_normalize()?, root)
}

/// Which leg is which, as a set-up knows it.
#[derive(Clone, Copy, PartialEq)]
enum LegSides {
    /// The left leg, then the right one (a humanoid's, by their names).
    LeftRight,
    /// Not known (legs named by their ankles).
    Unknown,
}

/// The way a humanoid faces, from its hips' sides (the left hip joint
/// from the right one, `legs` being left then right): ahead is across
/// them and up (a character facing +Z has its left at +X). For legs
/// whose feet have no toe (ending at a leaf, a foot control bone beside
/// them), in the frame of the root as [`forward_of_feet`].
fn forward_of_hips(measured: &[MeasuredLeg], root: &WorldPose) -> Option<Vec3> {
    let [left, right] = measured else {
        return None;
    };
    // Across, then ahead, in the root's frame, whose up is +Y (measured
    // along it): through a mirror the world's left is the model's right.
    let across = in_root_frame(left.positions[0] - right.positions[0], root)?;
    across.cross(Vec3::Y).try_normalize()
}

/// A world direction in the frame of the root (`root` its world pose),
/// read back as foot planting reads `forward`: through its linear part
/// where it is mirrored.
fn in_root_frame(forward: Vec3, root: &WorldPose) -> Option<Vec3> {
    let in_root = if root.affine.matrix3.determinant() < 0.0 {
        root.affine.matrix3.inverse() * bevy::math::Vec3A::from(forward)
    } else {
        (root.rotation.inverse() * forward).into()
    };
    Vec3::from(in_root).try_normalize()
}

/// The [`FootPlanting`] for `legs` under `pelvis`: scaled by the longest
/// leg, each foot's height its ankle's above the root's floor.
fn measured_rig(
    root: Entity,
    reader: &HierarchyReader,
    pelvis: &str,
    measured: &[MeasuredLeg],
    sides: LegSides,
) -> Result<FootPlanting, Unmeasured> {
    let root_pose = reader
        .world_pose(root)
        .filter(|pose| pose.affine.is_finite())
        .ok_or_else(|| until_it_has_a_pose("the root has no finite pose".into()))?;
    // Measured in the character's frame: along its root's up (the
    // world's, for a root standing upright).
    let up = root_pose.rotation * Vec3::Y;
    let floor = root_pose.translation().dot(up);
    let mut legs = Vec::new();
    let mut leg_length = 0.0f32;
    for leg in measured {
        let [hip, knee, ankle] = leg.positions;
        // (`max` would take a NaN for nothing: the leg measured 0 high.)
        if !leg.positions.iter().all(|at| at.is_finite()) {
            return Err(until_it_has_a_pose(format!(
                "the leg of {} is not where a finite pose puts it (a bone of it scaled to zero, or a NaN in its Transform)",
                leg.names[2]
            )));
        }
        leg_length = leg_length.max(hip.distance(knee) + knee.distance(ankle));
        let [hip_name, knee_name, ankle_name] = &leg.names;
        let mut planted = FootPlantingLeg::named(hip_name, knee_name, ankle_name);
        planted.foot_height = Some((ankle.dot(up) - floor).max(0.0));
        legs.push(planted);
    }
    if !(leg_length.is_finite() && leg_length > 0.0) || legs.is_empty() {
        return Err(until_it_has_a_pose(format!(
            "its legs measure {leg_length}"
        )));
    }
    let foot_height =
        legs.iter().filter_map(|leg| leg.foot_height).sum::<f32>() / legs.len() as f32;
    // Where the feet point: a model turned under its root (to face -Z, as
    // Bevy's cameras do) bends straight knees its own way.
    // (Without toes, a humanoid's hips tell it.)
    let forward = forward_of_feet(measured, up, &root_pose)
        .or_else(|| {
            (sides == LegSides::LeftRight)
                .then(|| forward_of_hips(measured, &root_pose))
                .flatten()
        })
        .unwrap_or(Vec3::Z);
    Ok(FootPlanting {
        pelvis: pelvis.into(),
        legs,
        foot_height,
        forward,
        ..FootPlanting::scaled(leg_length)
    })
}

/// Sets up the [`FootPlanting`] of each [`PlantFeetByAnkles`] whose scene
/// has spawned.
fn plant_feet_by_ankles(
    roots: Query<(Entity, Ref<PlantFeetByAnkles>)>,
    hierarchy: IkHierarchy,
    skins: Skins,
    mut waiting: Local<WaitingRigs>,
    mut commands: Commands,
) {
    let reader = hierarchy.reader();
    waiting.forget_gone(|root| roots.contains(root));
    for (root, request) in &roots {
        waiting.try_set_up::<PlantFeetByAnkles>(
            &mut commands,
            &reader,
            root,
            request.is_changed(),
            "PlantFeetByAnkles",
            request.locking,
            || feet_by_ankles(root, &request, &reader, &skins.bind_pose(root, &reader)),
        );
    }
}

/// [`PlantFeetByAnkles`]'s rig, measured in the bind pose.
fn feet_by_ankles(
    root: Entity,
    request: &PlantFeetByAnkles,
    reader: &HierarchyReader,
    bind_pose: &BindPose,
) -> Result<FootPlanting, Unmeasured> {
    let named = |entity: Entity| reader.name(entity).map(str::to_string);
    let position = |entity: Entity| bind_pose.position(reader, entity);
    reader
        .find_bone(root, &request.pelvis)
        .map_err(|problem| problem.advice())?;
    let legs = request
        .ankles
        .iter()
        .map(|ankle_name| -> Result<MeasuredLeg, Unmeasured> {
            let ankle = reader
                .find_bone(root, ankle_name)
                .map_err(|problem| problem.advice())?;
            let knee = reader.parent(ankle);
            let hip = knee.and_then(|knee| reader.parent(knee));
            let (Some(knee), Some(hip)) = (knee, hip) else {
                return Err(format!("{ankle_name} has no parent and grandparent").into());
            };
            let (Some(knee_name), Some(hip_name)) = (named(knee), named(hip)) else {
                return Err(
                    format!("the parent or grandparent of {ankle_name} has no Name").into(),
                );
            };
            Ok(MeasuredLeg {
                names: [hip_name, knee_name, ankle_name.clone()],
                positions: [position(hip)?, position(knee)?, position(ankle)?],
                toe: toe_of(ankle, reader, bind_pose),
            })
        })
        .collect::<Result<Vec<_>, Unmeasured>>()?;
    measured_rig(root, reader, &request.pelvis, &legs, LegSides::Unknown)
}
