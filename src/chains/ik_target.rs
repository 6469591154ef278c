use bevy::ecs::entity::Entity;
use bevy::math::Vec3;
use bevy::reflect::Reflect;

/// Where a chain's end effector should go.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub enum IkTarget {
    /// The world position of this entity in the current frame, worked out
    /// from `Transform` + `ChildOf`, so a target parented under something
    /// that moved this frame is followed without a frame of lag.
    Entity(Entity),
    /// A fixed world-space point.
    Position(Vec3),
}

impl IkTarget {
    /// Why a chain that takes its target's rotation
    /// (`match_target_rotation`) cannot, if it cannot: a position has no
    /// rotation (the chain would ignore it).
    pub(crate) fn rotation_missing(self, match_target_rotation: bool) -> Option<&'static str> {
        (match_target_rotation && matches!(self, Self::Position(_))).then_some(
            "`match_target_rotation` needs an `IkTarget::Entity` whose rotation to take: an `IkTarget::Position` has none",
        )
    }
}

impl Default for IkTarget {
    fn default() -> Self {
        Self::Position(Vec3::ZERO)
    }
}

impl From<Entity> for IkTarget {
    fn from(entity: Entity) -> Self {
        Self::Entity(entity)
    }
}

impl From<Vec3> for IkTarget {
    fn from(position: Vec3) -> Self {
        Self::Position(position)
    }
}

/// Which way the middle joint (knee, elbow) of a two-bone chain points.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub enum IkPole {
    /// Toward this entity's current-frame world position.
    Entity(Entity),
    /// Toward a fixed world-space point.
    Position(Vec3),
    /// Along a **world-space** direction, measured from the chain's root:
    /// it does not turn with the character (an NPC that turns round bends
    /// its elbows the old way); see [`IkPole::Local`] for one that does.
    Direction(Vec3),
    /// Along a direction in the frame of the chain root's parent (the hips
    /// for a leg, the shoulder or chest for an arm), measured from the
    /// chain's root: it turns with the character. What a knee or elbow
    /// usually wants: `IkPole::Local(Vec3::Z)` is "knee forward" on a rig
    /// whose hips face +Z. The axes are that bone's own, which exporters
    /// turn differently (a Blender export's shoulder bone has its -Z
    /// forward and up, where the project's mannequin's points back): check
    /// the side with the gizmos on each new character. Under a negative
    /// scale the direction is the parent's axis as scaled (a character
    /// flipped by a scale of -1 bends its knee toward its own front, world
    /// -Z here).
    Local(Vec3),
}

impl From<Entity> for IkPole {
    fn from(entity: Entity) -> Self {
        Self::Entity(entity)
    }
}
