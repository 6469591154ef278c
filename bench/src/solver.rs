//! Solver-level figures: nanoseconds per solve and the share of targets
//! reached, for the analytic two-bone solver, CCD and aim.

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::{
    AimAxis, AimClamp, AimJoint, AimSettings, CcdChain, CcdSettings, CcdSolver, JointConstraint,
    JointLimit, JointPose, TwoBoneChain, TwoBoneSettings, solve_aim, solve_aim_many,
    solve_ccd_many, solve_two_bone, solve_two_bone_many,
};
use std::hint::black_box;
use std::time::Instant;

use crate::{Chain, Rng, TargetCircle, median, random_chain, reachable_target};

/// "Reached": the effector ends within this fraction of the chain's reach.
pub const REACHED: f32 = 1e-3;

/// One CCD problem: a start pose, free joints, a reachable target.
#[derive(Clone, Debug)]
pub struct CcdCase {
    pub start: Vec<JointPose>,
    pub constraints: Vec<JointConstraint>,
    pub target: Vec3,
    pub reach: f32,
}

impl CcdCase {
    fn new(chain: &Chain, target: Vec3) -> Self {
        Self {
            start: chain.poses(),
            constraints: chain
                .locals
                .iter()
                .map(|rest| JointConstraint::new(*rest, JointLimit::Free))
                .collect(),
            target,
            reach: chain.reach(),
        }
    }
}

/// `count` problems, each on its own random chain of `joints` joints.
pub fn ccd_cases(joints: usize, count: usize, seed: u64) -> Vec<CcdCase> {
    let mut rng = Rng::new(seed);
    (0..count)
        .map(|_| {
            let chain = random_chain(&mut rng, joints);
            let target = reachable_target(&chain, &mut rng);
            CcdCase::new(&chain, target)
        })
        .collect()
}

/// Problems on one chain toward many targets (what the three.js run gets).
pub fn fixed_chain_cases(chain: &Chain, targets: &[Vec3]) -> Vec<CcdCase> {
    targets
        .iter()
        .map(|target| CcdCase::new(chain, *target))
        .collect()
}

/// Time and accuracy of a solver over a set of problems.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveFigures {
    /// Median over repeats of the mean time per solve.
    pub ns_per_solve: f64,
    /// Share of problems solved within [`REACHED`] x reach.
    pub reached_share: f64,
    pub mean_error: f64,
    pub max_error: f64,
    /// CCD sweeps used, on average.
    pub mean_iterations: f64,
}

/// The settings a CCD benchmark solves with: `iterations` sweeps at most,
/// stopping within [`REACHED`] x reach.
pub fn ccd_settings(iterations: u32, reach: f32) -> CcdSettings {
    CcdSettings {
        iterations,
        tolerance: REACHED * reach,
        ..CcdSettings::default()
    }
}

/// Solves every case once from its start pose.
pub fn solve_ccd_case(
    solver: &mut CcdSolver,
    scratch: &mut Vec<JointPose>,
    case: &CcdCase,
    iterations: u32,
) -> (f32, u32) {
    scratch.clear();
    scratch.extend_from_slice(&case.start);
    let report = solver.solve(
        scratch,
        &case.constraints,
        case.target,
        &ccd_settings(iterations, case.reach),
    );
    (report.error, report.iterations)
}

/// Accuracy in one pass, then `repeats` timed passes over all cases.
pub fn measure_ccd(cases: &[CcdCase], iterations: u32, repeats: usize) -> SolveFigures {
    let mut solver = CcdSolver::default();
    let mut scratch = Vec::new();
    let mut figures = accuracy(cases.iter().map(|case| {
        let (error, sweeps) = solve_ccd_case(&mut solver, &mut scratch, case, iterations);
        (error, case.reach, sweeps)
    }));
    figures.ns_per_solve = median_ns_per_solve(repeats, cases.len(), || {
        for case in cases {
            black_box(solve_ccd_case(
                &mut solver,
                &mut scratch,
                black_box(case),
                iterations,
            ));
        }
    });
    figures
}

/// The accuracy figures of solved cases, each `(error, reach, sweeps)`.
fn accuracy(outcomes: impl Iterator<Item = (f32, f32, u32)>) -> SolveFigures {
    let mut figures = SolveFigures::default();
    let (mut reached, mut count) = (0, 0);
    for (error, reach, sweeps) in outcomes {
        count += 1;
        reached += usize::from(error <= REACHED * reach);
        figures.mean_error += error as f64;
        figures.max_error = figures.max_error.max(error as f64);
        figures.mean_iterations += sweeps as f64;
    }
    let count = count.max(1) as f64;
    figures.reached_share = reached as f64 / count;
    figures.mean_error /= count;
    figures.mean_iterations /= count;
    figures
}

/// Median over `repeats` runs of `pass` of its time divided by `solves`.
fn median_ns_per_solve(repeats: usize, solves: usize, mut pass: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let started = Instant::now();
            pass();
            started.elapsed().as_nanos() as f64 / solves as f64
        })
        .collect();
    median(&mut times)
}

/// Solves `cases` in one [`solve_ccd_many`] call, each from its start pose
/// (copied into `poses` first); returns each case's error and sweeps.
pub fn solve_ccd_cases_batched(
    cases: &[CcdCase],
    poses: &mut [Vec<JointPose>],
    iterations: u32,
    solver: &mut CcdSolver,
    outcomes: &mut Vec<(f32, u32)>,
) {
    let mut chains: Vec<CcdChain> = poses
        .iter_mut()
        .zip(cases)
        .map(|(joints, case)| {
            joints.copy_from_slice(&case.start);
            CcdChain::new(
                joints,
                &case.constraints,
                case.target,
                ccd_settings(iterations, case.reach),
            )
        })
        .collect();
    solve_ccd_many(&mut chains, solver);
    outcomes.clear();
    outcomes.extend(
        chains
            .iter()
            .map(|chain| (chain.report.error, chain.report.iterations)),
    );
}

/// [`measure_ccd`] for the batched solve: every pass one
/// [`solve_ccd_many`] call over all cases (the time per chain includes
/// putting each chain back at its start).
pub fn measure_ccd_batched(cases: &[CcdCase], iterations: u32, repeats: usize) -> SolveFigures {
    let mut solver = CcdSolver::default();
    let mut poses: Vec<Vec<JointPose>> = cases.iter().map(|case| case.start.clone()).collect();
    let mut outcomes = Vec::with_capacity(cases.len());
    solve_ccd_cases_batched(cases, &mut poses, iterations, &mut solver, &mut outcomes);
    let mut figures = accuracy(
        cases
            .iter()
            .zip(&outcomes)
            .map(|(case, &(error, sweeps))| (error, case.reach, sweeps)),
    );
    figures.ns_per_solve = median_ns_per_solve(repeats, cases.len(), || {
        solve_ccd_cases_batched(
            black_box(cases),
            &mut poses,
            iterations,
            &mut solver,
            &mut outcomes,
        );
        black_box(&outcomes);
    });
    figures
}

/// One two-bone problem.
#[derive(Clone, Debug)]
pub struct TwoBoneCase {
    pub start: [JointPose; 3],
    pub target: Vec3,
    pub settings: TwoBoneSettings,
    pub reach: f32,
}

/// `count` problems on random two-bone chains with a random pole.
pub fn two_bone_cases(count: usize, seed: u64) -> Vec<TwoBoneCase> {
    let mut rng = Rng::new(seed);
    (0..count)
        .map(|_| {
            let chain = random_chain(&mut rng, 2);
            let target = reachable_target(&chain, &mut rng);
            let start: [JointPose; 3] = chain.poses().try_into().unwrap();
            let pole = start[0].position
                + crate::Rng::new(rng.next_u64()).rotation() * Vec3::X * chain.reach();
            TwoBoneCase {
                start,
                target,
                settings: TwoBoneSettings {
                    pole: Some(pole),
                    ..TwoBoneSettings::default()
                },
                reach: chain.reach(),
            }
        })
        .collect()
}

/// The leg ozz-animation's `IKTwoBoneJob` was measured on (issue #19): hip
/// (0, 1, 0), knee (0, 0.55, `knee_z`), ankle (0, 0.13, 0), identity
/// rotations, pole +Z from the hip; 1,024 targets from xorshift32 (shifts
/// 13, 17, 5; seed 2463534242; `u = (r >> 8) / 2^24`), x in [-0.3, 0.3],
/// y in [0.2, 0.7], z in [-0.3, 0.3]. `knee_z` 0 is a straight leg (a
/// standing leg, a rest pose), 0.02 slightly bent.
pub fn ozz_leg_cases(knee_z: f32) -> Vec<TwoBoneCase> {
    let mut state: u32 = 2463534242;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        (state >> 8) as f32 / 16_777_216.0
    };
    let joint = |position: Vec3| JointPose::new(position, Quat::IDENTITY, Quat::IDENTITY);
    let start = [
        joint(Vec3::new(0.0, 1.0, 0.0)),
        joint(Vec3::new(0.0, 0.55, knee_z)),
        joint(Vec3::new(0.0, 0.13, 0.0)),
    ];
    let reach = start[0].position.distance(start[1].position)
        + start[1].position.distance(start[2].position);
    (0..1024)
        .map(|_| {
            let x = -0.3 + 0.6 * next();
            let y = 0.2 + 0.5 * next();
            let z = -0.3 + 0.6 * next();
            TwoBoneCase {
                start,
                target: Vec3::new(x, y, z),
                settings: TwoBoneSettings {
                    pole: Some(start[0].position + Vec3::Z),
                    ..TwoBoneSettings::default()
                },
                reach,
            }
        })
        .collect()
}

/// Solves one case from its start pose.
pub fn solve_two_bone_case(case: &TwoBoneCase) -> f32 {
    let mut joints = case.start;
    solve_two_bone(&mut joints, case.target, &case.settings).error
}

/// Accuracy in one pass, then `repeats` timed passes.
pub fn measure_two_bone(cases: &[TwoBoneCase], repeats: usize) -> SolveFigures {
    let mut figures = accuracy(
        cases
            .iter()
            .map(|case| (solve_two_bone_case(case), case.reach, 0)),
    );
    figures.ns_per_solve = median_ns_per_solve(repeats, cases.len(), || {
        for case in cases {
            black_box(solve_two_bone_case(black_box(case)));
        }
    });
    figures
}

/// The cases as chains for [`solve_two_bone_many`], at their start poses.
pub fn two_bone_chains(cases: &[TwoBoneCase]) -> Vec<TwoBoneChain> {
    cases
        .iter()
        .map(|case| TwoBoneChain::new(case.start, case.target, case.settings))
        .collect()
}

/// Solves `chains` (reset to their cases' start poses first) in one
/// batched call.
pub fn solve_two_bone_cases_batched(cases: &[TwoBoneCase], chains: &mut [TwoBoneChain]) {
    for (chain, case) in chains.iter_mut().zip(cases) {
        chain.joints = case.start;
    }
    solve_two_bone_many(chains);
}

/// [`measure_two_bone`] for the batched solve: the same cases, every pass
/// one [`solve_two_bone_many`] call over all of them (the time per chain
/// includes putting each chain back at its start).
pub fn measure_two_bone_batched(cases: &[TwoBoneCase], repeats: usize) -> SolveFigures {
    let mut chains = two_bone_chains(cases);
    solve_two_bone_cases_batched(cases, &mut chains);
    let mut figures = accuracy(
        chains
            .iter()
            .zip(cases)
            .map(|(chain, case)| (chain.report.error, case.reach, 0)),
    );
    figures.ns_per_solve = median_ns_per_solve(repeats, cases.len(), || {
        solve_two_bone_cases_batched(black_box(cases), &mut chains);
        black_box(&chains);
    });
    figures
}

/// One aim problem: a vertical chain (spine to head, or a head alone) at
/// its animated pose, an eye off the last joint, a target around it.
#[derive(Clone, Debug)]
pub struct AimCase {
    pub start: Vec<JointPose>,
    pub target: Vec3,
}

/// The eye of [`aim_cases`]' heads, in the head's axes.
pub const AIM_EYE: Vec3 = Vec3::new(0.0, 0.09, 0.1);

/// `count` aim problems on chains of `joints` joints (stacked 0.15 apart
/// from 1.2 m up, each turned a little from the one below, as a walking
/// spine is), targets 1 to 5 m away in every direction.
pub fn aim_cases(joints: usize, count: usize, seed: u64) -> Vec<AimCase> {
    let mut rng = Rng::new(seed);
    (0..count)
        .map(|_| {
            let mut start = Vec::with_capacity(joints);
            let mut position = Vec3::Y * 1.2;
            let mut parent = Quat::from_rotation_y(rng.range(-0.3, 0.3));
            for _ in 0..joints {
                let local = Quat::from_euler(
                    bevy::math::EulerRot::YXZ,
                    rng.range(-0.1, 0.1),
                    rng.range(-0.1, 0.1),
                    rng.range(-0.05, 0.05),
                );
                let rotation = (parent * local).normalize();
                start.push(JointPose::new(position, rotation, parent));
                position += rotation * Vec3::Y * 0.15;
                parent = rotation;
            }
            let target = Vec3::Y * 1.6 + rng.direction() * rng.range(1.0, 5.0);
            AimCase { start, target }
        })
        .collect()
}

/// Aims one case from its start pose, with `clamp`; its miss, whether it
/// was clamped.
pub fn solve_aim_case(case: &AimCase, poses: &mut Vec<JointPose>, clamp: AimClamp) -> (f32, bool) {
    poses.clear();
    poses.extend_from_slice(&case.start);
    let (axis, settings) = aim_case_settings(clamp);
    let report = solve_aim(poses, &axis, case.target, &[], &settings, None);
    (report.miss, report.clamped)
}

/// The settings [`solve_aim_case`] aims with.
fn aim_case_settings(clamp: AimClamp) -> (AimAxis, AimSettings) {
    let axis = AimAxis {
        forward: Vec3::Z,
        up: Vec3::Y,
        offset: AIM_EYE,
    };
    let settings = AimSettings {
        clamp,
        up: Some(Vec3::Y),
        ..AimSettings::default()
    };
    (axis, settings)
}

/// What [`measure_aim`] found.
#[derive(Clone, Copy, Debug, Default)]
pub struct AimFigures {
    pub ns_per_solve: f64,
    /// Of the solves the clamp left alone, the share within 1e-4 x
    /// distance of the target, and the worst miss over distance.
    pub on_target_share: f64,
    pub worst_relative_miss: f64,
    /// The share the clamp held back.
    pub clamped_share: f64,
}

/// Accuracy in one pass, then `repeats` timed passes.
pub fn measure_aim(cases: &[AimCase], clamp: AimClamp, repeats: usize) -> AimFigures {
    let mut poses = Vec::new();
    let mut figures = AimFigures::default();
    let (mut free, mut on_target) = (0usize, 0usize);
    for case in cases {
        let (miss, clamped) = solve_aim_case(case, &mut poses, clamp);
        if clamped {
            figures.clamped_share += 1.0;
            continue;
        }
        free += 1;
        let distance = case
            .target
            .distance(case.start[case.start.len() - 1].position);
        let relative = (miss / distance) as f64;
        on_target += usize::from(relative <= 1e-4);
        figures.worst_relative_miss = figures.worst_relative_miss.max(relative);
    }
    figures.clamped_share /= cases.len().max(1) as f64;
    figures.on_target_share = on_target as f64 / free.max(1) as f64;
    figures.ns_per_solve = median_ns_per_solve(repeats, cases.len(), || {
        for case in cases {
            black_box(solve_aim_case(black_box(case), &mut poses, clamp));
        }
    });
    figures
}

/// One-joint cases ([`aim_cases`] with `joints` 1) aimed in one
/// [`solve_aim_many`] call, each from its start pose, `repeats` timed
/// passes: the median ns per solve, and whether every joint got the
/// rotation and report [`solve_aim_case`] gives it, bit for bit.
pub fn measure_aim_batched(cases: &[AimCase], clamp: AimClamp, repeats: usize) -> (f64, bool) {
    let (axis, settings) = aim_case_settings(clamp);
    let start = |case: &AimCase| AimJoint::new(case.start[0], axis, case.target, settings);
    let mut joints: Vec<AimJoint> = cases.iter().map(start).collect();
    solve_aim_many(&mut joints);
    let mut poses = Vec::new();
    let same = cases.iter().zip(&joints).all(|(case, joint)| {
        let (miss, _) = solve_aim_case(case, &mut poses, clamp);
        poses[0].rotation.to_array().map(f32::to_bits)
            == joint.joint.rotation.to_array().map(f32::to_bits)
            && miss.to_bits() == joint.report.miss.to_bits()
    });
    let ns = median_ns_per_solve(repeats, cases.len(), || {
        for (joint, case) in joints.iter_mut().zip(cases) {
            *joint = start(black_box(case));
        }
        solve_aim_many(black_box(&mut joints));
        black_box(&joints);
    });
    (ns, same)
}

/// What [`measure_ccd_warm_start`] found, from rest each frame (`cold`)
/// and from last frame's solution (`warm`).
#[derive(Clone, Copy, Debug, Default)]
pub struct WarmStartFigures {
    pub cold: SolveFigures,
    pub warm: SolveFigures,
    /// Largest distance between where the two runs put the effector, in
    /// reaches.
    pub worst_effector_apart: f64,
    /// Mean distance between where the two runs put the chain's joints, in
    /// reaches (how far the warm chain's shape drifts from the cold one's).
    pub mean_joint_apart: f64,
}

/// `chains` random chains of `joints` joints, each chasing a target that
/// goes round a circle ([`TargetCircle`]) for `frames` frames;
/// each frame solved by [`CcdSolver`] from the rest pose and, separately,
/// from the previous frame's solution.
pub fn measure_ccd_warm_start(
    joints: usize,
    chains: usize,
    frames: usize,
    iterations: u32,
) -> WarmStartFigures {
    let mut rng = Rng::new(23);
    let mut solver = CcdSolver::default();
    let mut outcomes = [Vec::new(), Vec::new()];
    let mut nanos = [0u128; 2];
    let (mut worst_apart, mut joint_apart, mut joint_count) = (0.0f64, 0.0f64, 0usize);
    for _ in 0..chains {
        let chain = random_chain(&mut rng, joints);
        let case = CcdCase::new(&chain, reachable_target(&chain, &mut rng));
        let circle = TargetCircle::new(&chain, &mut rng, case.target);
        let settings = ccd_settings(iterations, case.reach);
        let mut warm = case.start.clone();
        let mut cold = case.start.clone();
        for frame in 0..frames {
            let target = circle.at(frame, 0.0);
            cold.copy_from_slice(&case.start);
            for (index, joints) in [&mut cold, &mut warm].into_iter().enumerate() {
                let started = Instant::now();
                let report = solver.solve(joints, &case.constraints, black_box(target), &settings);
                nanos[index] += started.elapsed().as_nanos();
                outcomes[index].push((report.error, case.reach, report.iterations));
            }
            let apart = |a: &JointPose, b: &JointPose| a.position.distance(b.position) as f64;
            for (a, b) in cold.iter().zip(&warm) {
                joint_apart += apart(a, b) / case.reach as f64;
                joint_count += 1;
            }
            // The last pose is the effector's.
            let end = |joints: &[JointPose]| joints[joints.len() - 1].position;
            worst_apart = worst_apart.max((end(&cold).distance(end(&warm)) / case.reach) as f64);
        }
    }
    let solves = (chains * frames).max(1) as f64;
    let [cold, warm] = outcomes.map(|outcomes| accuracy(outcomes.into_iter()));
    WarmStartFigures {
        cold: SolveFigures {
            ns_per_solve: nanos[0] as f64 / solves,
            ..cold
        },
        warm: SolveFigures {
            ns_per_solve: nanos[1] as f64 / solves,
            ..warm
        },
        worst_effector_apart: worst_apart,
        mean_joint_apart: joint_apart / joint_count.max(1) as f64,
    }
}
