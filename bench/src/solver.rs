//! Solver-level figures: nanoseconds per solve and the share of targets
//! reached, for the analytic two-bone solver and CCD.

use bevy::math::Vec3;
use bevy_ik_rig::solvers::{
    CcdChain, CcdSettings, CcdSolver, JointConstraint, JointLimit, JointPose, TwoBoneChain,
    TwoBoneSettings, solve_ccd_many, solve_two_bone, solve_two_bone_many,
};
use std::hint::black_box;
use std::time::Instant;

use crate::{Chain, Rng, median, random_chain, reachable_target};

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
    let mut figures = SolveFigures::default();
    let mut reached = 0;
    for case in cases {
        let (error, sweeps) = solve_ccd_case(&mut solver, &mut scratch, case, iterations);
        reached += usize::from(error <= REACHED * case.reach);
        figures.mean_error += error as f64;
        figures.max_error = figures.max_error.max(error as f64);
        figures.mean_iterations += sweeps as f64;
    }
    let count = cases.len() as f64;
    figures.reached_share = reached as f64 / count;
    figures.mean_error /= count;
    figures.mean_iterations /= count;
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let started = Instant::now();
            for case in cases {
                black_box(solve_ccd_case(
                    &mut solver,
                    &mut scratch,
                    black_box(case),
                    iterations,
                ));
            }
            started.elapsed().as_nanos() as f64 / count
        })
        .collect();
    figures.ns_per_solve = median(&mut times);
    figures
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
    let mut figures = SolveFigures::default();
    let mut reached = 0;
    for (case, &(error, sweeps)) in cases.iter().zip(&outcomes) {
        reached += usize::from(error <= REACHED * case.reach);
        figures.mean_error += error as f64;
        figures.max_error = figures.max_error.max(error as f64);
        figures.mean_iterations += sweeps as f64;
    }
    let count = cases.len() as f64;
    figures.reached_share = reached as f64 / count;
    figures.mean_error /= count;
    figures.mean_iterations /= count;
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let started = Instant::now();
            solve_ccd_cases_batched(
                black_box(cases),
                &mut poses,
                iterations,
                &mut solver,
                &mut outcomes,
            );
            black_box(&outcomes);
            started.elapsed().as_nanos() as f64 / count
        })
        .collect();
    figures.ns_per_solve = median(&mut times);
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

/// Solves one case from its start pose.
pub fn solve_two_bone_case(case: &TwoBoneCase) -> f32 {
    let mut joints = case.start;
    solve_two_bone(&mut joints, case.target, &case.settings).error
}

/// Accuracy in one pass, then `repeats` timed passes.
pub fn measure_two_bone(cases: &[TwoBoneCase], repeats: usize) -> SolveFigures {
    let mut figures = SolveFigures::default();
    let mut reached = 0;
    for case in cases {
        let error = solve_two_bone_case(case);
        reached += usize::from(error <= REACHED * case.reach);
        figures.mean_error += error as f64;
        figures.max_error = figures.max_error.max(error as f64);
    }
    let count = cases.len() as f64;
    figures.reached_share = reached as f64 / count;
    figures.mean_error /= count;
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let started = Instant::now();
            for case in cases {
                black_box(solve_two_bone_case(black_box(case)));
            }
            started.elapsed().as_nanos() as f64 / count
        })
        .collect();
    figures.ns_per_solve = median(&mut times);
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
    let mut figures = SolveFigures::default();
    let mut reached = 0;
    for (chain, case) in chains.iter().zip(cases) {
        let error = chain.report.error;
        reached += usize::from(error <= REACHED * case.reach);
        figures.mean_error += error as f64;
        figures.max_error = figures.max_error.max(error as f64);
    }
    let count = cases.len() as f64;
    figures.reached_share = reached as f64 / count;
    figures.mean_error /= count;
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let started = Instant::now();
            solve_two_bone_cases_batched(black_box(cases), &mut chains);
            black_box(&chains);
            started.elapsed().as_nanos() as f64 / count
        })
        .collect();
    figures.ns_per_solve = median(&mut times);
    figures
}
