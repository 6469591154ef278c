//! Criterion benchmarks of the pure solvers: analytic two-bone, and CCD on
//! 2-, 6- and 16-joint chains at 10 and 32 iterations, on seeded random
//! reachable targets. Each prints the share of targets it reaches within
//! 1e-3 x reach.
//!
//! `cargo bench -p bevy_ik_rig_bench`

use bevy_ik_rig::solvers::CcdSolver;
use bevy_ik_rig_bench::solver::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn two_bone(c: &mut Criterion) {
    let cases = two_bone_cases(4096, 1);
    let figures = measure_two_bone(&cases, 1);
    println!(
        "two-bone: {:.2} % of {} targets reached within 1e-3 x reach",
        100.0 * figures.reached_share,
        cases.len()
    );
    let mut next = 0;
    c.bench_function("two_bone", |b| {
        b.iter(|| {
            next = (next + 1) % cases.len();
            black_box(solve_two_bone_case(black_box(&cases[next])))
        })
    });
    // The same cases, 64 chains per batched call: time per call / 64 is
    // the time per chain.
    let mut chains = two_bone_chains(&cases);
    let mut group = c.benchmark_group("two_bone_many");
    group.throughput(Throughput::Elements(64));
    group.bench_function("64_chains", |b| {
        let mut start = 0;
        b.iter(|| {
            start = (start + 64) % cases.len();
            let range = start..start + 64;
            solve_two_bone_cases_batched(black_box(&cases[range.clone()]), &mut chains[range]);
            black_box(&chains);
        })
    });
    group.finish();
}

fn ccd(c: &mut Criterion) {
    for joints in [2, 6, 16] {
        let cases = ccd_cases(joints, 1000, 2 + joints as u64);
        for iterations in [10, 32] {
            let figures = measure_ccd(&cases, iterations, 1);
            println!(
                "CCD {joints} joints, {iterations} iterations: {:.1} % of {} targets reached within 1e-3 x reach, {:.2} sweeps on average",
                100.0 * figures.reached_share,
                cases.len(),
                figures.mean_iterations
            );
            let mut solver = CcdSolver::default();
            let mut scratch = Vec::new();
            let mut next = 0;
            let batched = measure_ccd_batched(&cases, iterations, 1);
            println!(
                "CCD {joints} joints, {iterations} iterations, batched: {:.1} % reached, {:.2} sweeps on average",
                100.0 * batched.reached_share,
                batched.mean_iterations
            );
            c.bench_function(
                &format!("ccd_{joints}_joints_{iterations}_iterations"),
                |b| {
                    b.iter(|| {
                        next = (next + 1) % cases.len();
                        black_box(solve_ccd_case(
                            &mut solver,
                            &mut scratch,
                            black_box(&cases[next]),
                            iterations,
                        ))
                    })
                },
            );
        }
    }
}

/// The 6-joint, 10-iteration CCD cases, 64 chains per batched call.
fn ccd_many(c: &mut Criterion) {
    let cases = ccd_cases(6, 1024, 8);
    let mut poses: Vec<_> = cases.iter().map(|case| case.start.clone()).collect();
    let mut solver = CcdSolver::default();
    let mut outcomes = Vec::new();
    let mut group = c.benchmark_group("ccd_many");
    group.throughput(Throughput::Elements(64));
    group.bench_function("6_joints_10_iterations_64_chains", |b| {
        let mut start = 0;
        b.iter(|| {
            start = (start + 64) % cases.len();
            let range = start..start + 64;
            solve_ccd_cases_batched(
                black_box(&cases[range.clone()]),
                &mut poses[range],
                10,
                &mut solver,
                &mut outcomes,
            );
            black_box(&outcomes);
        })
    });
    group.finish();
}

criterion_group!(benches, two_bone, ccd, ccd_many);
criterion_main!(benches);
