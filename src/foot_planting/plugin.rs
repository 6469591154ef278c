use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::schedule::IntoScheduleConfigs;
use core::marker::PhantomData;

use super::component::{FootPlanting, FootPlantingState};
use super::ground::{GroundQuery, HeightField, HeightFieldGround};
use super::system::plant_feet;
use crate::pose_ledger::add_pose_ledger;
use crate::schedule::IkSystems;

/// Runs [`FootPlanting`] rigs against the ground `G`, in
/// [`IkSystems::FootPlanting`]. Add [`IkPlugin`](crate::IkPlugin) too.
pub struct FootPlantingPlugin<G: GroundQuery = HeightFieldGround<'static>>(PhantomData<fn() -> G>);

impl<G: GroundQuery> Default for FootPlantingPlugin<G> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<G: GroundQuery> Plugin for FootPlantingPlugin<G> {
    fn build(&self, app: &mut App) {
        add_pose_ledger(app);
        #[cfg(feature = "mesh_ground")]
        app.register_type::<super::ground::Ground>();
        app.register_type::<FootPlanting>()
            .register_type::<FootPlantingState>()
            .register_type::<HeightField>()
            .add_systems(PostUpdate, plant_feet::<G>.in_set(IkSystems::FootPlanting));
    }
}
