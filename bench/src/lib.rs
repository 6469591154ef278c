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

/// A circle of targets all of which `chain` reaches: centred toward
/// `toward`, halfway between the nearest and the farthest distances the
/// chain reaches from its base, of radius 0.2 x reach (less where that band
/// is narrower), in a random plane; gone round at one reach per second, at
/// 60 frames per second.
#[derive(Clone, Copy, Debug)]
pub struct TargetCircle {
    center: Vec3,
    /// Two vectors across each other, radius long, spanning the plane.
    u: Vec3,
    v: Vec3,
    /// Radians per frame.
    step: f32,
}

impl TargetCircle {
    pub fn new(chain: &Chain, rng: &mut Rng, toward: Vec3) -> Self {
        let reach = chain.reach();
        let longest = chain.offsets.iter().map(|o| o.length()).fold(0.0, f32::max);
        let nearest = (2.0 * longest - reach).max(0.0);
        let radius = (0.2 * reach).min(0.45 * (reach - nearest));
        let out = (toward - chain.base_position)
            .try_normalize()
            .unwrap_or(Vec3::X);
        let u = rng.direction();
        let v = u
            .cross(rng.direction())
            .try_normalize()
            .unwrap_or(u.any_orthonormal_vector());
        Self {
            center: chain.base_position + out * 0.5 * (nearest + reach),
            u: u * radius,
            v: v * radius,
            step: reach / radius / 60.0,
        }
    }

    /// The target on `frame`, `phase` radians along.
    pub fn at(&self, frame: usize, phase: f32) -> Vec3 {
        let angle = self.step * frame as f32 + phase;
        self.center + self.u * angle.cos() + self.v * angle.sin()
    }
}

/// Median of `samples` (sorted in place).
pub fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}
