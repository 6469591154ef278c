//! This frame's world poses, rebuilt from `Transform` + `ChildOf`.
//!
//! Between animation and transform propagation `GlobalTransform` still holds
//! last frame's values, so the IK systems walk the hierarchy themselves.

use bevy::app::App;
use bevy::ecs::entity::Entity;
use bevy::ecs::entity::EntityHashSet;
use bevy::ecs::hierarchy::{ChildOf, Children};
use bevy::ecs::lifecycle::{Insert, Remove, RemovedComponents};
use bevy::ecs::name::Name;
use bevy::ecs::observer::On;
use bevy::ecs::query::Changed;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::{Query, Res, ResMut, SystemParam};
use bevy::math::{Affine3A, Mat3A, Quat, Vec3, Vec3A};
use bevy::mesh::skinning::SkinnedMesh;
use bevy::transform::components::Transform;

use crate::problem::IkProblem;
use crate::solvers::{JointPose, all_finite};

/// Deepest hierarchy walked; deeper means a cycle or a broken hierarchy.
pub(crate) const MAX_DEPTH: usize = 4096;

/// A world-space pose: the full affine (for positions, so scale and shear
/// of parents are exact) and the product of rotations (what local rotations
/// compose to under uniform scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldPose {
    /// Local-to-world affine transform.
    pub affine: Affine3A,
    /// World rotation.
    pub rotation: Quat,
}

impl Default for WorldPose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl WorldPose {
    /// The world origin.
    pub const IDENTITY: Self = Self {
        affine: Affine3A::IDENTITY,
        rotation: Quat::IDENTITY,
    };

    /// The pose of a root entity with local transform `transform`.
    pub fn from_transform(transform: &Transform) -> Self {
        Self {
            affine: transform.compute_affine(),
            rotation: transform.rotation,
        }
    }

    /// The pose of a child with local transform `local`.
    #[inline]
    pub fn child(&self, local: &Transform) -> Self {
        Self {
            affine: self.affine * local.compute_affine(),
            rotation: (self.rotation * local.rotation).normalize(),
        }
    }

    /// The pose of `child`, given in this pose's frame.
    #[inline]
    fn parent_of(&self, child: &Self) -> Self {
        Self {
            affine: self.affine * child.affine,
            rotation: (self.rotation * child.rotation).normalize(),
        }
    }

    /// This frame's axes as its rotations see them: its linear part `L`
    /// with a rotation `rotation` undone, `C = L rotation^-1`. A joint
    /// below it whose rotations compose to `r` has its axes at `C r` (and
    /// a plane's normal `u` in those rotations' terms at `C^-T u`).
    #[inline]
    pub(crate) fn axes_over(&self, rotation: Quat) -> Mat3A {
        self.affine.matrix3 * Mat3A::from_quat(rotation.inverse())
    }

    /// Its linear part is flattened (a scale of zero along an axis above
    /// it): a child's place in it cannot be undone. (A NaN one is not
    /// flattened but not finite, and said so elsewhere.)
    #[inline]
    pub(crate) fn flattened(&self) -> bool {
        self.affine.matrix3.determinant().abs() < f32::MIN_POSITIVE
    }

    /// World position of the origin.
    #[inline]
    pub fn translation(&self) -> Vec3 {
        self.affine.translation.into()
    }

    /// One step of forward kinematics down a chain: the world pose of a
    /// joint whose local transform under this pose is `local`, and that
    /// joint as the solvers take it. `None` when the result is not finite.
    #[inline]
    pub(crate) fn joint(&self, local: &Transform) -> Option<(WorldPose, JointPose)> {
        let world = self.child(local);
        let matrix = world.affine.matrix3;
        all_finite(
            [
                matrix.x_axis,
                matrix.y_axis,
                matrix.z_axis,
                world.affine.translation,
            ],
            [world.rotation],
        )
        .then(|| {
            (
                world,
                JointPose::new(world.translation(), world.rotation, self.rotation),
            )
        })
    }

    /// [`joint`](Self::joint) for a chain's last joint, whose own world
    /// affine nothing below it needs: its position (the same bits as the
    /// affine product's translation) and rotation only. `None` when they,
    /// or its scale, are not finite.
    #[inline]
    pub(crate) fn end_joint(&self, local: &Transform) -> Option<JointPose> {
        let position = self.affine.transform_point3a(local.translation.into());
        let rotation = (self.rotation * local.rotation).normalize();
        all_finite([position, local.scale.into()], [rotation])
            .then(|| JointPose::new(position.into(), rotation, self.rotation))
    }
}

/// The rotation that axes `C` (see [`WorldPose::axes_over`]) come to,
/// their scales and any mirror taken out (Gram-Schmidt from the x axis, so
/// a rotation times a scale along its axes gives that rotation): a world
/// turn `t` of a joint below them is the turn `m.inverse() * t * m` of its
/// rotations (exactly where the scale is uniform, or a mirror of it).
/// `None` where they are flattened.
pub(crate) fn axes_rotation(axes: Mat3A) -> Option<Quat> {
    let axes = if axes.determinant() < 0.0 {
        -axes
    } else {
        axes
    };
    let x = axes.x_axis.try_normalize()?;
    let z = x.cross(axes.y_axis).try_normalize()?;
    let turn = Quat::from_mat3a(&Mat3A::from_cols(x, z.cross(x), z));
    turn.is_finite().then(|| turn.normalize())
}

/// A world pose whose every scale above is uniform: a rotation, one scale
/// and a translation. Its forward kinematics needs no matrices (a rotation
/// product and a rotated offset, about half the instructions of the affine
/// product), so chains whose scales are all uniform, nearly every chain,
/// are set up with it; the others with [`WorldPose`], exact under any
/// scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct UniformPose {
    translation: Vec3A,
    rotation: Quat,
    scale: f32,
}

/// The axes of a frame that directions are given in (`IkPole::Local`):
/// its rotation times one scale, which may be negative, or a full linear
/// part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum FrameAxes {
    Scaled(f32),
    Linear(Mat3A),
}

impl Default for FrameAxes {
    fn default() -> Self {
        Self::Scaled(1.0)
    }
}

impl FrameAxes {
    /// `direction`, given in a frame with these axes and world rotation
    /// `rotation` (the product of its rotations), in world space: through
    /// the frame's linear part, a negative or mirroring scale turning it
    /// as it turns the frame's axes. (Under a non-uniform or one-axis
    /// mirroring scale the solvers' rotations are apart from the world's:
    /// the result is measured and corrected, see `ScaledStart`, a knee
    /// the mirror turned the other way included.)
    /// (Under a non-uniform scale it keeps `direction`'s length: a frame
    /// scaled flat does not shrink a direction to nothing; one along its
    /// flattened axis is taken turned by `rotation` alone.)
    #[inline]
    pub(crate) fn direction(&self, rotation: Quat, direction: Vec3) -> Vec3 {
        match *self {
            Self::Scaled(scale) => rotation * (direction * scale),
            Self::Linear(matrix) => Vec3::from(matrix * Vec3A::from(direction))
                .try_normalize()
                .map_or(rotation * direction, |unit| unit * direction.length()),
        }
    }
}

/// One step of forward kinematics, in either pose form: what the chains'
/// set-up and [`HierarchyReader::pose_along`] are written over.
pub(crate) trait ForwardKinematics: Copy {
    /// `true` for a form that is right only under uniform scale: a
    /// non-uniform one found on the way means starting again with
    /// [`WorldPose`].
    const UNIFORM_ONLY: bool;

    /// The pose of an entity at `local` in the world frame.
    fn from_local(local: &Transform) -> Self;

    /// The frame is mirrored (its linear part's determinant is negative:
    /// an odd number of negative scales above, a uniform one included).
    /// Positions are right under it, but its axes point the other way from
    /// its rotation's.
    fn mirrored(&self) -> bool;

    /// How this frame turns directions given in it (its linear part).
    fn axes(&self) -> FrameAxes;

    /// The pose of `child`, given in this pose's frame.
    fn parent_of(&self, child: &Self) -> Self;

    /// See [`WorldPose::joint`].
    fn joint(&self, local: &Transform) -> Option<(Self, JointPose)>;

    /// See [`WorldPose::end_joint`].
    fn end_joint(&self, local: &Transform) -> Option<JointPose>;
}

impl ForwardKinematics for WorldPose {
    const UNIFORM_ONLY: bool = false;

    #[inline]
    fn from_local(local: &Transform) -> Self {
        Self::from_transform(local)
    }

    #[inline]
    fn mirrored(&self) -> bool {
        self.affine.matrix3.determinant() < 0.0
    }

    #[inline]
    fn axes(&self) -> FrameAxes {
        FrameAxes::Linear(self.affine.matrix3)
    }

    #[inline]
    fn parent_of(&self, child: &Self) -> Self {
        WorldPose::parent_of(self, child)
    }

    #[inline]
    fn joint(&self, local: &Transform) -> Option<(Self, JointPose)> {
        WorldPose::joint(self, local)
    }

    #[inline]
    fn end_joint(&self, local: &Transform) -> Option<JointPose> {
        WorldPose::end_joint(self, local)
    }
}

impl UniformPose {
    /// `pose` in this form, when every scale above it is uniform (its
    /// affine is then its rotation times one scale, which may be
    /// negative).
    #[inline]
    pub(crate) fn from_world(pose: &WorldPose) -> Self {
        Self {
            translation: pose.affine.translation,
            rotation: pose.rotation,
            scale: pose.affine.matrix3.x_axis.dot(pose.rotation * Vec3A::X),
        }
    }

    /// Where a point at `offset` in this pose's frame is in the world.
    #[inline]
    fn place(&self, offset: Vec3A) -> Vec3A {
        self.translation + self.rotation * (offset * self.scale)
    }
}

impl ForwardKinematics for UniformPose {
    const UNIFORM_ONLY: bool = true;

    #[inline]
    fn from_local(local: &Transform) -> Self {
        Self {
            translation: local.translation.into(),
            rotation: local.rotation,
            scale: local.scale.x,
        }
    }

    #[inline]
    fn mirrored(&self) -> bool {
        self.scale < 0.0
    }

    #[inline]
    fn axes(&self) -> FrameAxes {
        FrameAxes::Scaled(self.scale)
    }

    #[inline]
    fn parent_of(&self, child: &Self) -> Self {
        Self {
            translation: self.place(child.translation),
            rotation: (self.rotation * child.rotation).normalize(),
            scale: self.scale * child.scale,
        }
    }

    #[inline]
    fn joint(&self, local: &Transform) -> Option<(Self, JointPose)> {
        let world = self.parent_of(&Self::from_local(local));
        all_finite(
            [world.translation, Vec3A::splat(world.scale)],
            [world.rotation],
        )
        .then(|| {
            (
                world,
                JointPose::new(world.translation.into(), world.rotation, self.rotation),
            )
        })
    }

    #[inline]
    fn end_joint(&self, local: &Transform) -> Option<JointPose> {
        let position = self.place(local.translation.into());
        let rotation = (self.rotation * local.rotation).normalize();
        all_finite([position, local.scale.into()], [rotation])
            .then(|| JointPose::new(position.into(), rotation, self.rotation))
    }
}

/// The local pose of a bone outside a chain that a joint of the chain
/// carries rigidly (a foot control bone, a chain's follower): found at
/// `local` under a parent at `parent` (world) while the joint was at
/// `from`, it keeps its offset from the joint now at `to`; blended with
/// `local` by `weight`.
pub(crate) fn carried_local(
    local: &Transform,
    parent: &WorldPose,
    from: (Vec3, Quat),
    to: (Vec3, Quat),
    weight: f32,
) -> crate::pose_ledger::LocalPose {
    let turn = (to.1 * from.1.inverse()).normalize();
    let world = parent.child(local);
    let position = to.0 + turn * (world.translation() - from.0);
    let rotation = turn * world.rotation;
    let translation = parent.affine.inverse().transform_point3(position);
    let local_rotation = (parent.rotation.inverse() * rotation).normalize();
    crate::pose_ledger::LocalPose {
        rotation: crate::pose_ledger::blend_rotation(local.rotation, local_rotation, weight),
        translation: local.translation.lerp(translation, weight),
    }
}

/// [`carried_local`] with the joint's whole transforms (`from`, `to`:
/// world), for a joint whose frame is not its rotation's (under a
/// non-uniform or mirroring scale): the bone keeps its place and axes in
/// the joint's frame. (Its local scale is not written: of a joint's move
/// under a non-uniform scale, what shears the bone is left out.)
pub(crate) fn carried_local_affine(
    local: &Transform,
    parent: &WorldPose,
    from: Affine3A,
    to: Affine3A,
) -> crate::pose_ledger::LocalPose {
    let world = parent.affine * local.compute_affine();
    let moved = parent.affine.inverse() * to * from.inverse() * world;
    let (_, rotation, translation) = moved.to_scale_rotation_translation();
    crate::pose_ledger::LocalPose {
        rotation: rotation.normalize(),
        translation,
    }
}

/// `true` when `scale` mirrors (an odd number of its axes negative).
/// Whether `linear` is a rotation (or a mirror) times a uniform scale: its
/// axes square and of one length, within 1e-5 of it.
pub(crate) fn conformal(linear: Mat3A) -> bool {
    let gram = linear.transpose() * linear;
    let [x, y, z] = [gram.x_axis.x, gram.y_axis.y, gram.z_axis.z];
    let bar = 1e-5 * x.max(y).max(z);
    (x - y).abs() <= bar
        && (y - z).abs() <= bar
        && gram
            .x_axis
            .y
            .abs()
            .max(gram.x_axis.z.abs())
            .max(gram.y_axis.z.abs())
            <= bar
}

#[inline]
pub(crate) fn mirrors(scale: Vec3) -> bool {
    scale.x * scale.y * scale.z < 0.0
}

/// `true` when `scale` is the same along every axis (a negative one too:
/// minus the identity turns with every rotation, unlike a mirror in one
/// axis), within 1e-5 of its size: exported animations carry scale keys
/// like `(1, 0.99999994, 1)` (Quaternius' Blender files), whose skew moves
/// a solved end by about that share of its reach, far inside the solvers'
/// tolerance, and which are not worth the measured, corrected solve.
#[inline]
pub(crate) fn uniform_scale(scale: Vec3) -> bool {
    // The usual case (set scales, to the bit) costs two comparisons.
    if scale.x == scale.y && scale.y == scale.z {
        return true;
    }
    let bar = 1e-5 * scale.abs().max_element();
    (scale.x - scale.y).abs() <= bar && (scale.y - scale.z).abs() <= bar
}

/// Read and write access to the transform hierarchy for the IK systems.
#[derive(SystemParam)]
pub struct IkHierarchy<'w, 's> {
    /// Every `Transform`; the write pass writes through it.
    pub(crate) transforms: Query<'w, 's, &'static mut Transform>,
    links: HierarchyLinks<'w, 's>,
}

/// What a hierarchy view reads besides the `Transform`s.
#[derive(SystemParam)]
struct HierarchyLinks<'w, 's> {
    parents: Query<'w, 's, &'static ChildOf>,
    children: Query<'w, 's, &'static Children>,
    names: Query<'w, 's, &'static Name>,
    skin_joints: Option<Res<'w, SkinJoints>>,
    epoch: Option<Res<'w, HierarchyEpoch>>,
}

impl<'s> HierarchyLinks<'_, 's> {
    /// The read-only view over `transforms` and these.
    fn reader<'a>(
        &'a self,
        transforms: Query<'a, 's, &'static Transform>,
    ) -> HierarchyReader<'a, 's> {
        HierarchyReader {
            transforms,
            parents: self.parents.as_readonly(),
            children: self.children.as_readonly(),
            names: self.names.as_readonly(),
            skin_joints: self.skin_joints.as_deref(),
            epoch: self.epoch.as_deref().map(|epoch| epoch.0),
        }
    }
}

impl<'w, 's> IkHierarchy<'w, 's> {
    /// A read-only view, which many threads may use at once (the solve
    /// passes of the IK systems run in parallel over rigs).
    pub fn reader(&self) -> HierarchyReader<'_, 's> {
        self.links.reader(self.transforms.as_readonly())
    }

    /// The parent of `entity`, if it has one.
    pub fn parent(&self, entity: Entity) -> Option<Entity> {
        self.links.parents.get(entity).ok().map(ChildOf::parent)
    }

    /// See [`HierarchyReader::world_pose`].
    pub fn world_pose(&self, entity: Entity) -> Option<WorldPose> {
        self.reader().world_pose(entity)
    }

    /// See [`HierarchyReader::parent_world_pose`].
    pub fn parent_world_pose(&self, entity: Entity) -> Option<WorldPose> {
        self.reader().parent_world_pose(entity)
    }

    /// See [`HierarchyReader::find_named_descendant`].
    pub fn find_named_descendant(&self, root: Entity, name: &str) -> Option<Entity> {
        self.reader().find_named_descendant(root, name)
    }

    /// See [`HierarchyReader::label`].
    pub fn label(&self, entity: Entity) -> String {
        self.reader().label(entity)
    }
}

/// Read-only access to the transform hierarchy as a system parameter, for
/// a system of one's own that also queries `Transform` (which
/// [`IkHierarchy`]'s `&mut Transform` would conflict with: Bevy's error
/// B0001): find bones by name, rebuild world poses this frame.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::hierarchy::IkHierarchyRead;
/// fn hand_height(hierarchy: IkHierarchyRead, players: Query<(Entity, &Transform)>) {
///     let reader = hierarchy.reader();
///     for (player, _) in &players {
///         if let Some(hand) = reader.find_named_descendant(player, "hand.L") {
///             let _height = reader.world_pose(hand).map(|pose| pose.translation().y);
///         }
///     }
/// }
/// // (Beside a `Transform` query, no conflict: the app runs.)
/// App::new().add_systems(Update, hand_height).update();
/// ```
#[derive(SystemParam)]
pub struct IkHierarchyRead<'w, 's> {
    transforms: Query<'w, 's, &'static Transform>,
    links: HierarchyLinks<'w, 's>,
}

impl<'w, 's> IkHierarchyRead<'w, 's> {
    /// The view the methods are on ([`HierarchyReader`]).
    pub fn reader(&self) -> HierarchyReader<'_, 's> {
        self.links.reader(self.transforms.as_readonly())
    }
}

/// Read-only access to the transform hierarchy (`Sync`: shared by the
/// threads of a parallel solve).
pub struct HierarchyReader<'w, 's> {
    /// Every `Transform`.
    pub(crate) transforms: Query<'w, 's, &'static Transform>,
    parents: Query<'w, 's, &'static ChildOf>,
    children: Query<'w, 's, &'static Children>,
    names: Query<'w, 's, &'static Name>,
    skin_joints: Option<&'w SkinJoints>,
    epoch: Option<u64>,
}

impl HierarchyReader<'_, '_> {
    /// The first of `joints` (a chain's, root first, end last) that is not
    /// a joint of a skin when the end is one: a chain that climbed out of
    /// the skeleton (into an armature node, the scene root). `None` when
    /// every joint is a bone, or the end is no skin's joint (a rig without
    /// skinned meshes: nothing to check against).
    pub(crate) fn first_non_bone(&self, joints: &[Entity]) -> Option<Entity> {
        let skin = &self.skin_joints?.joints;
        let end = joints.last()?;
        if !skin.contains(end) {
            return None;
        }
        joints.iter().copied().find(|joint| !skin.contains(joint))
    }

    /// The parent of `entity`, if it has one.
    pub fn parent(&self, entity: Entity) -> Option<Entity> {
        self.parents.get(entity).ok().map(ChildOf::parent)
    }

    /// `entity` is a joint of a skinned mesh (`false` without skins).
    pub(crate) fn is_skin_joint(&self, entity: Entity) -> bool {
        self.skin_joints
            .is_some_and(|skin| skin.joints.contains(&entity))
    }

    /// The first of `entity` and its ancestors, nearest first, whose own
    /// `Transform` is `wanted` (a scale to name in a problem, say).
    pub(crate) fn nearest_up(
        &self,
        entity: Entity,
        wanted: impl Fn(&Transform) -> bool,
    ) -> Option<Entity> {
        let mut current = Some(entity);
        for _ in 0..MAX_DEPTH {
            let at = current?;
            if self.transforms.get(at).is_ok_and(&wanted) {
                return Some(at);
            }
            current = self.parent(at);
        }
        None
    }

    /// For `follower`, whose parent's frame is
    /// [flattened](WorldPose::flattened), the entity to name in
    /// [`IkProblem::FollowerScaledToZero`]: the nearest of its ancestors
    /// scaled to zero along an axis (its parent where none is: small
    /// scales' product underflowed).
    #[cold]
    pub(crate) fn flattening_above(&self, follower: Entity) -> Entity {
        let parent = self.parent(follower).unwrap_or(follower);
        self.nearest_up(parent, |transform| {
            let scale = transform.scale;
            scale.x * scale.y * scale.z == 0.0
        })
        .unwrap_or(parent)
    }

    /// The world pose of `entity` this frame, from its and its ancestors'
    /// `Transform`s. `None` when it (or an ancestor) has no `Transform`, or
    /// the hierarchy loops.
    pub fn world_pose(&self, entity: Entity) -> Option<WorldPose> {
        self.world_pose_with(entity, |_, transform| *transform)
    }

    /// [`world_pose`](Self::world_pose), with each entity's local transform
    /// passed through `local` first (an entity's pose as a feature sees it).
    pub fn world_pose_with(
        &self,
        entity: Entity,
        local: impl Fn(Entity, &Transform) -> Transform,
    ) -> Option<WorldPose> {
        self.walk_up(entity, local).map(|(pose, _)| pose)
    }

    /// The world pose of `entity`, and whether every scale on the way up is
    /// the same along every axis (then the world transform is a rotation, a
    /// uniform scale and a translation, and rotations compose as the
    /// solvers assume).
    pub(crate) fn walk_up(
        &self,
        entity: Entity,
        local: impl Fn(Entity, &Transform) -> Transform,
    ) -> Option<(WorldPose, bool)> {
        self.compose_up(entity, |current| self.parent(current), local)
    }

    /// The world pose of `first` from its local pose and those of the
    /// ancestors `next_parent` gives in turn (each called with the entity
    /// last composed; `None`: the top), and whether every scale on the way
    /// is uniform. `None` when an entity has no `Transform` or the
    /// ancestors go on past [`MAX_DEPTH`] (a loop).
    fn compose_up<P: ForwardKinematics>(
        &self,
        first: Entity,
        mut next_parent: impl FnMut(Entity) -> Option<Entity>,
        local: impl Fn(Entity, &Transform) -> Transform,
    ) -> Option<(P, bool)> {
        let mut uniform = true;
        let mut pose = self.local_pose(first, &local, &mut uniform)?;
        let mut current = first;
        for _ in 0..MAX_DEPTH {
            let Some(parent) = next_parent(current) else {
                return Some((pose, uniform));
            };
            pose = self
                .local_pose::<P>(parent, &local, &mut uniform)?
                .parent_of(&pose);
            current = parent;
        }
        None
    }

    /// An entity's local transform (through `local`) as a pose, noting in
    /// `uniform` whether its scale is uniform.
    #[inline]
    fn local_pose<P: ForwardKinematics>(
        &self,
        entity: Entity,
        local: &impl Fn(Entity, &Transform) -> Transform,
        uniform: &mut bool,
    ) -> Option<P> {
        let transform = self.transforms.get(entity).ok()?;
        *uniform &= uniform_scale(transform.scale);
        Some(P::from_local(&local(entity, transform)))
    }

    /// `entity` and its ancestors, nearest first, into `path` (emptied
    /// first; left empty for `None`, the world origin): what
    /// [`pose_along`](Self::pose_along) takes. `false` when the hierarchy
    /// loops.
    pub(crate) fn path_up(&self, entity: Option<Entity>, path: &mut Vec<Entity>) -> bool {
        path.clear();
        let Some(mut current) = entity else {
            return true;
        };
        for _ in 0..MAX_DEPTH {
            path.push(current);
            match self.parent(current) {
                Some(parent) => current = parent,
                None => return true,
            }
        }
        path.clear();
        false
    }

    /// [`frame_pose_and_scale`](Self::frame_pose_and_scale) of the first
    /// entity of `path` (a [`path_up`](Self::path_up), still the
    /// hierarchy's path while [`epoch`](Self::epoch) is the same), in the
    /// form `P`, without looking up a parent (as a [`WorldPose`], the same
    /// products in the same order). With a [`UniformPose`], the pose is
    /// right only when the flag says every scale was uniform.
    pub(crate) fn pose_along<P: ForwardKinematics>(&self, path: &[Entity]) -> Option<(P, bool)> {
        let Some((&first, above)) = path.split_first() else {
            return Some((P::from_local(&Transform::IDENTITY), true));
        };
        let mut above = above.iter().copied();
        self.compose_up(first, |_| above.next(), |_, transform| *transform)
    }

    /// A count of the hierarchy's changes (a `ChildOf` inserted or
    /// removed, so also a despawn): while it is the same, every entity has
    /// the parent it had. `None` without [`HierarchyEpoch`].
    #[inline]
    pub(crate) fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// Nothing was re-parented since the [`epoch`](Self::epoch) `seen`
    /// (what a check made then noted): it need not be made again. `false`
    /// when nothing was noted, or without [`HierarchyEpoch`].
    #[inline]
    pub(crate) fn unchanged_since(&self, seen: Option<u64>) -> bool {
        self.epoch.is_some() && self.epoch == seen
    }

    /// [`world_pose`](Self::world_pose), and whether every scale on the
    /// way up is uniform (see [`uniform_scale`]).
    pub(crate) fn world_pose_and_scale(&self, entity: Entity) -> Option<(WorldPose, bool)> {
        self.walk_up(entity, |_, transform| *transform)
    }

    /// The world pose of `entity`'s parent frame (the world origin for a
    /// root entity).
    pub fn parent_world_pose(&self, entity: Entity) -> Option<WorldPose> {
        self.parent_world_pose_and_scale(entity)
            .map(|(pose, _)| pose)
    }

    /// Where the last entity of `path` is, and the path's bone lengths
    /// added up, from the `Transform`s as they are now: one walk up from
    /// the first entity's parent, then each entity's local transform in
    /// turn (each must be the child of the one before). `None` for an
    /// empty path, a walk up that fails or an entity without `Transform`.
    pub(crate) fn end_and_reach(
        &self,
        path: impl IntoIterator<Item = Entity>,
    ) -> Option<(Vec3, f32)> {
        let mut path = path.into_iter().peekable();
        let mut pose = self.parent_world_pose(*path.peek()?)?;
        let mut previous: Option<Vec3> = None;
        let mut reach = 0.0;
        for entity in path {
            pose = pose.child(self.transforms.get(entity).ok()?);
            let position = pose.translation();
            if let Some(previous) = previous {
                reach += position.distance(previous);
            }
            previous = Some(position);
        }
        Some((previous?, reach))
    }

    /// [`parent_world_pose`](Self::parent_world_pose), and whether every
    /// scale above `entity` is uniform (see [`uniform_scale`]).
    pub(crate) fn parent_world_pose_and_scale(&self, entity: Entity) -> Option<(WorldPose, bool)> {
        self.frame_pose_and_scale(self.parent(entity))
    }

    /// [`parent_world_pose_and_scale`](Self::parent_world_pose_and_scale)
    /// of an entity whose parent, `parent`, is known.
    pub(crate) fn frame_pose_and_scale(&self, parent: Option<Entity>) -> Option<(WorldPose, bool)> {
        match parent {
            Some(parent) => self.walk_up(parent, |_, transform| *transform),
            None => Some((WorldPose::IDENTITY, true)),
        }
    }

    /// The first descendant of `root` (breadth first) named `name`.
    pub fn find_named_descendant(&self, root: Entity, name: &str) -> Option<Entity> {
        let mut queue = std::collections::VecDeque::from([root]);
        while let Some(entity) = queue.pop_front() {
            if entity != root && self.names.get(entity).is_ok_and(|n| n.as_str() == name) {
                return Some(entity);
            }
            queue.extend(self.children_below(root, entity));
        }
        None
    }

    /// The descendant of `root` named `name`: where several are, the one
    /// that is a skinned mesh's joint (a mesh node or prop named like a bone
    /// is not the bone), or [`IkProblem::BoneNameTwice`] where that does not
    /// tell; [`IkProblem::BoneNotFound`] with the names under `root` nearest
    /// to it (see [`nearest_names`]) where none is.
    pub(crate) fn find_bone(&self, root: Entity, name: &str) -> Result<Entity, IkProblem> {
        let mut named = Vec::new();
        let mut queue = std::collections::VecDeque::from([root]);
        while let Some(entity) = queue.pop_front() {
            if entity != root && self.names.get(entity).is_ok_and(|n| n.as_str() == name) {
                named.push(entity);
            }
            queue.extend(self.children_below(root, entity));
        }
        if let [first, second, ..] = named[..] {
            let is_joint = |entity: &&Entity| self.is_skin_joint(**entity);
            let mut joints = named.iter().filter(is_joint);
            return match (joints.next(), joints.next()) {
                // The skin's joint, where the others are props, sockets or
                // meshes named like the bone; not where one is another
                // skeleton's bone (a rider's, taken for its unskinned
                // carrier's).
                (Some(&bone), None)
                    if !named.iter().any(|&other| self.parallel_bone(bone, other)) =>
                {
                    Ok(bone)
                }
                _ => Err(IkProblem::BoneNameTwice {
                    name: name.to_string(),
                    entities: [first, second],
                }),
            };
        }
        named
            .first()
            .copied()
            .ok_or_else(|| IkProblem::BoneNotFound {
                name: name.to_string(),
                nearest: nearest_names(
                    name,
                    self.descendants(root)
                        .into_iter()
                        .filter_map(|entity| self.names.get(entity).ok())
                        .map(Name::as_str),
                ),
            })
    }

    /// `other`, named as `joint` is, is a bone of another skeleton of the
    /// same names (its parent named as `joint`'s parent is: a rider's,
    /// where `joint` is its carrier's, or the other way round), not a prop
    /// or socket named like a bone.
    fn parallel_bone(&self, joint: Entity, other: Entity) -> bool {
        let parent_name = |entity| self.parent(entity).and_then(|parent| self.name(parent));
        other != joint && parent_name(other).is_some_and(|name| Some(name) == parent_name(joint))
    }

    /// The `Name` of `entity`, if it has one.
    pub(crate) fn name(&self, entity: Entity) -> Option<&str> {
        self.names.get(entity).ok().map(Name::as_str)
    }

    /// The children of `entity` (none for a leaf).
    pub(crate) fn children(&self, entity: Entity) -> impl Iterator<Item = Entity> + '_ {
        self.children
            .get(entity)
            .into_iter()
            .flat_map(|children| children.iter().copied())
    }

    /// Every descendant of `root`, breadth first (`root` not included).
    pub(crate) fn descendants(&self, root: Entity) -> Vec<Entity> {
        let mut found = vec![root];
        let mut next = 0;
        while next < found.len() {
            let entity = found[next];
            next += 1;
            found.extend(self.children_below(root, entity));
        }
        found.remove(0);
        found
    }

    /// The children of `entity`, a descendant of `root` (or `root`), but
    /// `root`: where parents loop (`ChildOf` allows it, and Bevy's
    /// propagation merely skips such entities), `root` is in the loop (every
    /// entity has one parent, and a descendant's lead up to `root`), so a
    /// walk down from it that leaves `root` out visits each entity once
    /// instead of going round for ever.
    pub(crate) fn children_below(
        &self,
        root: Entity,
        entity: Entity,
    ) -> impl Iterator<Item = Entity> + '_ {
        self.children(entity).filter(move |&child| child != root)
    }

    /// `ancestor` is `entity` or one of its ancestors.
    pub(crate) fn is_self_or_ancestor(&self, ancestor: Entity, entity: Entity) -> bool {
        let mut current = Some(entity);
        for _ in 0..MAX_DEPTH {
            match current {
                Some(found) if found == ancestor => return true,
                Some(found) => current = self.parent(found),
                None => return false,
            }
        }
        false
    }

    /// `12v1 ("LeftFoot")`, for messages.
    pub fn label(&self, entity: Entity) -> String {
        match self.names.get(entity) {
            Ok(name) => format!("{entity} (\"{name}\")"),
            Err(_) => format!("{entity}"),
        }
    }
}

/// How many times a `ChildOf` was inserted or removed (re-parenting,
/// spawning under a parent, despawning): what lets a chain keep the joints
/// and ancestors it found, and skip looking up each one's parent, while
/// the count is the same ([`HierarchyReader::epoch`]).
#[derive(Resource, Default)]
pub(crate) struct HierarchyEpoch(u64);

/// Adds [`HierarchyEpoch`] and the observers that count into it, unless
/// they are there: each IK feature's plugin that keeps bones it found adds
/// it, so any of them works alone.
/// Adds [`SkinJoints`] and the system that keeps it, once (chains and the
/// set-ups both read it), early in `PostUpdate`: before the set-ups look
/// bones up by name and before animation, so a scene spawned this frame
/// has its skins' joints known.
pub(crate) fn add_skin_joints(app: &mut App) {
    use bevy::ecs::schedule::IntoScheduleConfigs;
    if !app.world().contains_resource::<SkinJoints>() {
        app.init_resource::<SkinJoints>().add_systems(
            bevy::app::PostUpdate,
            update_skin_joints.before(bevy::app::AnimationSystems),
        );
    }
}

pub(crate) fn add_hierarchy_epoch(app: &mut App) {
    if !app.world().contains_resource::<HierarchyEpoch>() {
        app.init_resource::<HierarchyEpoch>()
            .add_observer(count_parent_inserted)
            .add_observer(count_parent_removed);
    }
}

/// Counts a `ChildOf` inserted (or replaced) into [`HierarchyEpoch`].
fn count_parent_inserted(_: On<Insert, ChildOf>, mut epoch: ResMut<HierarchyEpoch>) {
    epoch.0 += 1;
}

/// Counts a `ChildOf` removed (or despawned) into [`HierarchyEpoch`].
fn count_parent_removed(_: On<Remove, ChildOf>, mut epoch: ResMut<HierarchyEpoch>) {
    epoch.0 += 1;
}

/// Every entity that is a joint of a skinned mesh (a bone), kept up to
/// date when skins are added, changed or removed: what tells a chain's
/// bones from the scene's other nodes.
#[derive(Resource, Default)]
pub(crate) struct SkinJoints {
    joints: EntityHashSet,
}

/// Rebuilds [`SkinJoints`] when a skin was added, changed or removed (a
/// scene spawning, not every frame).
pub(crate) fn update_skin_joints(
    mut skin_joints: ResMut<SkinJoints>,
    skins: Query<&SkinnedMesh>,
    changed: Query<(), Changed<SkinnedMesh>>,
    mut removed: RemovedComponents<SkinnedMesh>,
) {
    if changed.is_empty() && removed.read().count() == 0 {
        return;
    }
    skin_joints.joints.clear();
    for skin in &skins {
        skin_joints.joints.extend(skin.joints.iter().copied());
    }
}

/// Of `names`, the (at most three) nearest to `wanted`: those equal but for
/// case first, then those that are it with an exporter's prefix or suffix
/// (or it is they with one: see [`with_affix`]), then by edit distance (at
/// most a third of the name's length, and at least 2), nearest first; what
/// a misspelt bone name is most likely meant to be.
pub(crate) fn nearest_names<'a>(wanted: &str, names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let lower = wanted.to_lowercase();
    let most = (wanted.chars().count() / 3).max(2);
    let mut scored: Vec<(usize, &str)> = names
        .filter(|name| *name != wanted)
        .filter_map(|name| {
            let name_lower = name.to_lowercase();
            let distance = if name_lower == lower {
                0
            } else if with_affix(&name_lower, &lower) || with_affix(&lower, &name_lower) {
                1
            } else {
                2 + edit_distance(&lower, &name_lower)
            };
            (distance <= most + 2).then_some((distance, name))
        })
        .collect();
    scored.sort_by_key(|&(distance, name)| (distance, name));
    scored.dedup_by_key(|(_, name)| *name);
    scored
        .into_iter()
        .take(3)
        .map(|(_, name)| name.to_string())
        .collect()
}

/// `long` is `short` with a prefix or suffix set off by a separator
/// (`mixamorig:LeftHand` for `LeftHand`, `DEF-hand.L` for `hand.L`,
/// `Hips_01` for `Hips`).
fn with_affix(long: &str, short: &str) -> bool {
    let separator = |c: char| matches!(c, ':' | '_' | '-' | '.' | ' ' | '|' | '/');
    !short.is_empty()
        && long.len() > short.len()
        && (long
            .strip_suffix(short)
            .is_some_and(|head| head.ends_with(separator))
            || long
                .strip_prefix(short)
                .is_some_and(|tail| tail.starts_with(separator)))
}

/// Levenshtein distance between `a` and `b`, by characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (diagonal + usize::from(ca != cb))
                .min(above + 1)
                .min(row[j] + 1);
            diagonal = above;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A name with an exporter's prefix or suffix is the nearest after the
    /// same name in another case (`mixamorig:LeftHand` is 10 edits from
    /// `LeftHand`, beyond the edit distance allowed: nothing was
    /// suggested).
    #[test]
    fn a_prefixed_name_is_near() {
        let names = [
            "mixamorig:LeftHand",
            "mixamorig:RightHand",
            "mixamorig:LeftHandIndex1",
        ];
        assert_eq!(
            nearest_names("LeftHand", names.into_iter()),
            ["mixamorig:LeftHand"]
        );
        let names = ["DEF-hand.R", "DEF-hand.L", "hand.R"];
        assert_eq!(
            nearest_names("hand.L", names.into_iter()),
            ["DEF-hand.L", "hand.R"]
        );
        assert_eq!(
            nearest_names("mixamorig:Hips", ["Hips", "Spine"].into_iter()),
            ["Hips"]
        );
    }

    /// A chain of transforms with uniform scales (a negative one among
    /// them), and a few rotations of every size.
    fn uniform_chain() -> Vec<Transform> {
        (0..8)
            .map(|index| {
                let turn = index as f32 * 0.7 - 2.0;
                let scale = [1.0, 0.5, 2.0, -1.0, 1.0, 1.3, 0.01, 1.0][index];
                Transform {
                    translation: Vec3::new(0.1 * turn, 0.3 + 0.05 * index as f32, -0.2 * turn),
                    rotation: Quat::from_euler(bevy::math::EulerRot::YXZ, turn, 0.4 * turn, -turn),
                    scale: Vec3::splat(scale),
                }
            })
            .collect()
    }

    /// Under uniform scale the matrix-free form places every joint where
    /// the affine form does, to float precision, with the same rotations.
    #[test]
    fn uniform_pose_matches_the_affine_form_under_uniform_scale() {
        let chain = uniform_chain();
        let mut affine = WorldPose::from_local(&chain[0]);
        let mut uniform = UniformPose::from_local(&chain[0]);
        for local in &chain[1..] {
            let (next_affine, want) = ForwardKinematics::joint(&affine, local).unwrap();
            let (next_uniform, got) = uniform.joint(local).unwrap();
            let size = want.position.length().max(1.0);
            assert!(
                want.position.distance(got.position) <= 1e-6 * size,
                "{want:?} against {got:?}"
            );
            // The rotations are the same products in both forms.
            assert_eq!(want.rotation, got.rotation);
            assert_eq!(want.parent_rotation, got.parent_rotation);
            let end_want = ForwardKinematics::end_joint(&affine, local).unwrap();
            let end_got = uniform.end_joint(local).unwrap();
            assert!(end_want.position.distance(end_got.position) <= 1e-6 * size);
            // The affine form's pose taken over (foot planting's legs).
            let taken = UniformPose::from_world(&next_affine);
            assert!((taken.scale - next_uniform.scale).abs() <= 1e-6 * next_uniform.scale.abs());
            assert_eq!(taken.rotation, next_uniform.rotation);
            (affine, uniform) = (next_affine, next_uniform);
        }
        // Composed upwards, as a chain's ancestors are.
        let up_affine = chain
            .iter()
            .rev()
            .map(WorldPose::from_local)
            .reduce(|child, parent| WorldPose::parent_of(&parent, &child))
            .unwrap();
        let up_uniform = chain
            .iter()
            .rev()
            .map(UniformPose::from_local)
            .reduce(|child, parent| parent.parent_of(&child))
            .unwrap();
        let want = up_affine.translation();
        assert!(want.distance(up_uniform.translation.into()) <= 1e-6 * want.length().max(1.0));
    }

    /// A NaN or an infinity anywhere in a local transform is no pose.
    #[test]
    fn uniform_pose_refuses_what_is_not_finite() {
        let parent = UniformPose::from_local(&Transform::from_xyz(0.0, 1.0, 0.0));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let broken = [
                Transform::from_xyz(bad, 0.0, 0.0),
                Transform::from_rotation(Quat::from_xyzw(0.0, bad, 0.0, 1.0)),
                Transform::from_scale(Vec3::splat(bad)),
            ];
            for local in broken {
                assert!(parent.end_joint(&local).is_none(), "{local:?}");
                assert!(parent.joint(&local).is_none(), "{local:?}");
            }
        }
    }
}
