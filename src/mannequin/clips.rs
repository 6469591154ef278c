//! Walk and idle keyframes of the mannequin, made with the two-bone solver.

use bevy::math::{Quat, Vec3};
use core::f32::consts::{PI, TAU};

use super::{Bone, MannequinSpec};
use crate::solvers::{JointPose, TwoBoneSettings, solve_two_bone};

/// One bone's local transform at one sample time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneKey {
    /// Local translation.
    pub translation: Vec3,
    /// Local rotation.
    pub rotation: Quat,
}

/// A clip as samples: `keys[bone][sample]` at `times[sample]`, with the
/// last sample equal to the first so the clip loops.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipSamples {
    /// The clip's name (`walk`, `idle`).
    pub name: String,
    /// Sample times, seconds, from 0 to the duration.
    pub times: Vec<f32>,
    /// Per bone (indexed like [`Bone::ALL`]), per sample.
    pub keys: Vec<Vec<BoneKey>>,
}

impl ClipSamples {
    /// Length of the clip, seconds.
    pub fn duration(&self) -> f32 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

/// Fraction of a walk cycle a foot spends on the ground.
pub const STANCE_FRACTION: f32 = 0.6;

impl MannequinSpec {
    /// Walking speed of the walk clip, metres per second: move the
    /// character at this speed and stance feet stay put on the ground.
    pub fn walk_speed(&self) -> f32 {
        self.stride / self.walk_cycle
    }

    /// Leg length, hip joint to ankle.
    pub fn leg_length(&self) -> f32 {
        self.thigh + self.shin
    }

    /// Where the animated ankle of one leg is at walk phase `phase`
    /// (0..1) in character space, and whether the foot is in stance.
    pub fn walk_ankle(&self, left: bool, phase: f32) -> (Vec3, bool) {
        let phase = if left { phase } else { phase + 0.5 }.rem_euclid(1.0);
        let x = if left {
            self.hip_half_width
        } else {
            -self.hip_half_width
        };
        let reach = 0.5 * STANCE_FRACTION * self.stride;
        if phase < STANCE_FRACTION {
            let s = phase / STANCE_FRACTION;
            (
                Vec3::new(x, self.ankle_height, reach * (1.0 - 2.0 * s)),
                true,
            )
        } else {
            let s = (phase - STANCE_FRACTION) / (1.0 - STANCE_FRACTION);
            let smooth = s * s * (3.0 - 2.0 * s);
            let lift = 0.14 * self.leg_length() * (PI * s).sin();
            (
                Vec3::new(x, self.ankle_height + lift, -reach + 2.0 * reach * smooth),
                false,
            )
        }
    }

    /// Walk phase (0..1) at which a foot is in stance, for tests: `true`
    /// when both the phase and a margin around it are stance.
    pub fn walk_in_stance(&self, left: bool, phase: f32, margin: f32) -> bool {
        [phase - margin, phase, phase + margin]
            .iter()
            .all(|p| self.walk_ankle(left, *p).1)
    }

    /// The walk cycle as `samples + 1` keyframes.
    pub fn sample_walk(&self, samples: usize) -> ClipSamples {
        let samples = samples.max(2);
        let leg = self.leg_length();
        self.sample("walk", self.walk_cycle, samples, |spec, t| {
            let phase = t / spec.walk_cycle;
            let angle = TAU * phase;
            let hips = spec.rest_offset(Bone::Hips)
                + Vec3::new(
                    0.02 * leg * angle.sin(),
                    -0.07 * leg + 0.01 * leg * (2.0 * angle).cos(),
                    0.0,
                );
            Pose {
                hips,
                hips_yaw: 0.06 * angle.sin(),
                ankles: [
                    spec.walk_ankle(true, phase).0,
                    spec.walk_ankle(false, phase).0,
                ],
                spine_twist: -0.1 * angle.sin(),
                arm_swing: [0.35 * angle.sin(), -0.35 * angle.sin()],
                elbow_bend: -0.3,
            }
        })
    }

    /// An idle cycle (breathing, a slight sway) as `samples + 1` keyframes.
    pub fn sample_idle(&self, samples: usize) -> ClipSamples {
        let samples = samples.max(2);
        let leg = self.leg_length();
        self.sample("idle", 2.0, samples, |spec, t| {
            let angle = TAU * t / 2.0;
            Pose {
                hips: spec.rest_offset(Bone::Hips)
                    + Vec3::new(
                        0.01 * leg * angle.sin(),
                        -0.04 * leg + 0.006 * leg * angle.cos(),
                        0.0,
                    ),
                hips_yaw: 0.0,
                ankles: [
                    Vec3::new(spec.hip_half_width + 0.02, spec.ankle_height, 0.0),
                    Vec3::new(-spec.hip_half_width - 0.02, spec.ankle_height, 0.0),
                ],
                spine_twist: 0.0,
                arm_swing: [0.05 * angle.sin(), 0.05 * angle.sin()],
                elbow_bend: -0.15,
            }
        })
    }

    fn sample(
        &self,
        name: &str,
        duration: f32,
        samples: usize,
        pose_at: impl Fn(&Self, f32) -> Pose,
    ) -> ClipSamples {
        let mut keys = vec![Vec::with_capacity(samples + 1); Bone::ALL.len()];
        let mut times = Vec::with_capacity(samples + 1);
        for sample in 0..=samples {
            // The last sample repeats the first exactly, so the loop is seamless.
            let t = duration * (sample % samples) as f32 / samples as f32;
            times.push(duration * sample as f32 / samples as f32);
            let locals = self.pose_locals(&pose_at(self, t));
            for (bone, key) in keys.iter_mut().zip(locals) {
                bone.push(key);
            }
        }
        ClipSamples {
            name: name.into(),
            times,
            keys,
        }
    }

    /// Local transforms of every bone for a pose.
    fn pose_locals(&self, pose: &Pose) -> Vec<BoneKey> {
        let mut keys: Vec<BoneKey> = Bone::ALL
            .iter()
            .map(|bone| BoneKey {
                translation: self.rest_offset(*bone),
                rotation: Quat::IDENTITY,
            })
            .collect();
        let hips_rotation = Quat::from_rotation_y(pose.hips_yaw);
        keys[Bone::Hips.index()] = BoneKey {
            translation: pose.hips,
            rotation: hips_rotation,
        };
        keys[Bone::Spine.index()].rotation = Quat::from_rotation_y(pose.spine_twist * 0.5);
        keys[Bone::Chest.index()].rotation = Quat::from_rotation_y(pose.spine_twist * 0.5);
        // The head keeps looking ahead.
        keys[Bone::Neck.index()].rotation =
            Quat::from_rotation_y(-pose.spine_twist - pose.hips_yaw);
        for (side, left) in [(0, true), (1, false)] {
            let [upper, lower, foot, _] = Self::leg(left);
            let hip = pose.hips + hips_rotation * self.rest_offset(upper);
            let knee = hip + hips_rotation * self.rest_offset(lower);
            let ankle = knee + hips_rotation * self.rest_offset(foot);
            let mut chain = [
                JointPose::new(hip, hips_rotation, hips_rotation),
                JointPose::new(knee, hips_rotation, hips_rotation),
                JointPose::new(ankle, hips_rotation, hips_rotation),
            ];
            let settings = TwoBoneSettings {
                hinge_axis: Some(hips_rotation * Vec3::X),
                pole: Some(hip + hips_rotation * Vec3::new(0.0, -0.4, 1.0)),
                ..Default::default()
            };
            solve_two_bone(&mut chain, pose.ankles[side], &settings);
            keys[upper.index()].rotation = chain[0].local_rotation();
            keys[lower.index()].rotation = chain[1].local_rotation();
            // Feet stay flat on the floor (world rotation: none).
            keys[foot.index()].rotation = chain[1].rotation.inverse().normalize();
            let (upper_arm, lower_arm) = if left {
                (Bone::UpperArmL, Bone::LowerArmL)
            } else {
                (Bone::UpperArmR, Bone::LowerArmR)
            };
            keys[upper_arm.index()].rotation = Quat::from_rotation_x(-pose.arm_swing[side])
                * Quat::from_rotation_z(if left { 0.08 } else { -0.08 });
            keys[lower_arm.index()].rotation = Quat::from_rotation_x(pose.elbow_bend);
        }
        keys
    }
}

/// What the clip generators decide per sample; the rest is derived.
struct Pose {
    hips: Vec3,
    hips_yaw: f32,
    ankles: [Vec3; 2],
    spine_twist: f32,
    arm_swing: [f32; 2],
    elbow_bend: f32,
}
