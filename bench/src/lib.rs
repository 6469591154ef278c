//! Benchmarks of bevy_ik_rig, shared by the `compare` binary (which prints
//! the whole comparison table) and the criterion benches.

pub mod alloc;
pub mod crowd;
pub mod peer;
pub mod solver;

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::JointPose;

/// A small seeded generator (SplitMix64), the one the tests use.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    pub fn range(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * self.unit()
    }

    /// A uniformly random rotation.
    pub fn rotation(&mut self) -> Quat {
        let (u1, u2, u3) = (self.unit(), self.unit(), self.unit());
        let (s1, s2) = ((1.0 - u1).sqrt(), u1.sqrt());
        let tau = core::f32::consts::TAU;
        Quat::from_xyzw(
            s1 * (tau * u2).sin(),
            s1 * (tau * u2).cos(),
            s2 * (tau * u3).sin(),
            s2 * (tau * u3).cos(),
        )
        .normalize()
    }
}

/// A chain in forward-kinematics terms (the convention of
/// `bench/threejs/ccd_bench.mjs`): joint 0 sits at `base_position` in the
/// frame `base_rotation`; joint `i`'s local rotation is `rest[i]`, and
/// `offsets[i]` leads from joint `i` to the next joint (the last: to the
/// effector) in joint `i`'s frame.
#[derive(Clone, Debug)]
pub struct Chain {
    pub base_position: Vec3,
    pub base_rotation: Quat,
    pub rest: Vec<Quat>,
    pub offsets: Vec<Vec3>,
}

impl Chain {
    /// `joints` rotating joints, bones 0.3 to 1.5 long, random rest pose.
    pub fn random(rng: &mut Rng, joints: usize) -> Self {
        Self {
            base_position: Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ),
            base_rotation: rng.rotation(),
            rest: (0..joints).map(|_| rng.rotation()).collect(),
            offsets: (0..joints).map(|_| Vec3::X * rng.range(0.3, 1.5)).collect(),
        }
    }

    /// World poses of every joint and the effector for local rotations
    /// `locals`.
    pub fn poses_with(&self, locals: &[Quat]) -> Vec<JointPose> {
        let mut poses = Vec::with_capacity(locals.len() + 1);
        let mut parent = self.base_rotation;
        let mut position = self.base_position;
        for (local, offset) in locals.iter().zip(&self.offsets) {
            let rotation = parent * *local;
            poses.push(JointPose::new(position, rotation, parent));
            position += rotation * *offset;
            parent = rotation;
        }
        poses.push(JointPose::new(position, parent, parent));
        poses
    }

    /// The rest pose.
    pub fn rest_poses(&self) -> Vec<JointPose> {
        self.poses_with(&self.rest)
    }

    /// A target the chain reaches exactly: the effector for random joint
    /// rotations.
    pub fn reachable_target(&self, rng: &mut Rng) -> Vec3 {
        let locals: Vec<Quat> = self.rest.iter().map(|_| rng.rotation()).collect();
        self.poses_with(&locals).last().unwrap().position
    }

    /// Sum of bone lengths.
    pub fn reach(&self) -> f32 {
        self.offsets.iter().map(|offset| offset.length()).sum()
    }
}

/// Median of `samples` (sorted in place).
pub fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}
