//! A seeded generator and a forward-kinematics chain: shared by the tests
//! and, through `#[path]`, by the benchmarks (`bench/src/lib.rs`).

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::JointPose;

/// A small seeded generator (SplitMix64): tests must be reproducible and
/// need nothing more.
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

    /// Uniform on the unit sphere.
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let length = v.length();
            if length > 0.1 && length <= 1.0 {
                return v / length;
            }
        }
    }

    /// A uniformly random rotation.
    pub fn rotation(&mut self) -> Quat {
        let (u1, u2, u3) = (self.unit(), self.range(0.0, 1.0), self.unit());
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

/// A chain in forward kinematics terms: each joint's local rotation and the
/// offset to the next joint in that joint's frame.
#[derive(Clone, Debug)]
pub struct FkChain {
    pub base_position: Vec3,
    pub base_rotation: Quat,
    pub locals: Vec<Quat>,
    pub offsets: Vec<Vec3>,
}

impl FkChain {
    /// World poses of every joint plus the effector (`locals.len() + 1`).
    pub fn poses(&self) -> Vec<JointPose> {
        self.poses_with(&self.locals)
    }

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

    pub fn reach(&self) -> f32 {
        self.offsets.iter().map(|o| o.length()).sum()
    }
}
