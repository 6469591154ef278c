//! Benchmarks of bevy_ik_rig, shared by the `compare` binary (which prints
//! the whole comparison table) and the criterion benches.

pub mod alloc;
pub mod crowd;
pub mod peer;
pub mod solver;

use bevy::math::{Quat, Vec3};

#[path = "../../tests/common/chain.rs"]
mod chain;

/// The tests' seeded generator and forward-kinematics chain.
pub use chain::{FkChain as Chain, Rng};

/// A random chain of `joints` joints: bones 0.3 to 1.5 long, random rest
/// pose (`Chain::locals`), base near the origin.
pub fn random_chain(rng: &mut Rng, joints: usize) -> Chain {
    Chain {
        base_position: Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ),
        base_rotation: rng.rotation(),
        locals: (0..joints).map(|_| rng.rotation()).collect(),
        offsets: (0..joints).map(|_| Vec3::X * rng.range(0.3, 1.5)).collect(),
    }
}

/// A target `chain` reaches exactly: its effector for random joint
/// rotations.
pub fn reachable_target(chain: &Chain, rng: &mut Rng) -> Vec3 {
    let locals: Vec<Quat> = chain.locals.iter().map(|_| rng.rotation()).collect();
    chain.poses_with(&locals).last().unwrap().position
}

/// Median of `samples` (sorted in place).
pub fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}
