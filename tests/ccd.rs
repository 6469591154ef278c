//! CCD on random chains (issue 2, test 3).

mod common;

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::{
    CcdChain, CcdReport, CcdSettings, CcdSolver, JointConstraint, JointLimit, JointPose,
    chain_reach, rotation_angle_between, solve_ccd, solve_ccd_many,
};
use common::{FkChain, Rng};
use core::f32::consts::PI;

/// A random chain of `joints` rotating joints; `hinged` gives every joint a
/// hinge limit (random axis across its bone) with its rest pose inside.
fn random_chain(rng: &mut Rng, joints: usize, hinged: bool) -> (FkChain, Vec<JointConstraint>) {
    let mut chain = FkChain {
        base_position: Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ),
        base_rotation: rng.rotation(),
        locals: Vec::new(),
        offsets: Vec::new(),
    };
    let mut constraints = Vec::new();
    for _ in 0..joints {
        let offset = Vec3::X * rng.range(0.3, 1.5);
        let rest = if hinged {
            Quat::IDENTITY
        } else {
            rng.rotation()
        };
        chain.locals.push(rest);
        chain.offsets.push(offset);
        let limit = if hinged {
            let axis = Quat::from_rotation_x(rng.range(-PI, PI)) * Vec3::Z;
            JointLimit::hinge(axis, -rng.range(0.3, 2.5), rng.range(0.3, 2.5))
        } else {
            JointLimit::Free
        };
        constraints.push(JointConstraint::new(rest, limit));
    }
    (chain, constraints)
}

/// A random pose within the constraints, to make a reachable target.
fn random_legal_locals(rng: &mut Rng, constraints: &[JointConstraint]) -> Vec<Quat> {
    constraints
        .iter()
        .map(|c| match c.limit {
            JointLimit::Hinge {
                axis,
                min_angle,
                max_angle,
            } => c.rest * Quat::from_axis_angle(axis.normalize(), rng.range(min_angle, max_angle)),
            _ => rng.rotation(),
        })
        .collect()
}

fn success_share(joints: usize, hinged: bool, seed: u64) -> f32 {
    let mut rng = Rng::new(seed);
    let settings = CcdSettings {
        iterations: 32,
        tolerance: 0.0,
        ..Default::default()
    };
    let trials = 1000;
    let mut reached = 0;
    for trial in 0..trials {
        let (chain, constraints) = random_chain(&mut rng, joints, hinged);
        let target_pose = chain.poses_with(&random_legal_locals(&mut rng, &constraints));
        let target = target_pose.last().unwrap().position;
        let mut poses = chain.poses();
        let reach = chain_reach(&poses);
        let before = poses.last().unwrap().position.distance(target);
        let settings = CcdSettings {
            tolerance: 1e-3 * reach,
            ..settings
        };
        let report = solve_ccd(&mut poses, &constraints, target, &settings);
        assert!(report.iterations <= 32);
        assert!(report.error <= before + 1e-6, "trial {trial}: moved away");
        if report.error <= 1e-3 * reach {
            reached += 1;
        }
        for (index, constraint) in constraints.iter().enumerate() {
            let violation = constraint.violation(poses[index].local_rotation());
            assert!(
                violation <= 1e-4,
                "trial {trial} joint {index}: {violation} rad outside"
            );
        }
        for joint in &poses {
            assert!(joint.position.is_finite() && joint.rotation.is_normalized());
        }
        // Bone lengths kept.
        let lengths: Vec<f32> = poses
            .windows(2)
            .map(|p| p[0].position.distance(p[1].position))
            .collect();
        for (length, offset) in lengths.iter().zip(&chain.offsets) {
            assert!((length - offset.length()).abs() <= 1e-5 * offset.length() * joints as f32);
        }
    }
    reached as f32 / trials as f32
}

#[test]
fn reaches_random_targets_free_joints() {
    for joints in [2, 6, 16] {
        let share = success_share(joints, false, 11 + joints as u64);
        println!(
            "CCD {joints} free joints, 32 iterations: {:.1} % within 1e-3 x reach",
            share * 100.0
        );
        assert!(
            share >= 0.99,
            "{joints} joints: only {:.1} %",
            share * 100.0
        );
    }
}

/// Every joint stays within its hinge limit (`success_share` asserts it on
/// every trial), and most targets are still reached: the floors sit about
/// two points below the shares measured on this seed (96.8 %, 91.3 % and
/// 98.0 % for 2, 6 and 16 joints).
#[test]
fn hinge_limits_hold() {
    for (joints, floor) in [(2, 0.94), (6, 0.89), (16, 0.96)] {
        let share = success_share(joints, true, 101 + joints as u64);
        println!(
            "CCD {joints} hinged joints, 32 iterations: {:.1} % within 1e-3 x reach",
            share * 100.0
        );
        assert!(
            share >= floor,
            "{joints} hinged joints: only {:.1} % (floor {:.0} %)",
            share * 100.0,
            floor * 100.0
        );
    }
}

#[test]
fn swing_twist_limits_hold_and_damping_caps_steps() {
    let mut rng = Rng::new(5);
    for trial in 0..300 {
        let (chain, _) = random_chain(&mut rng, 6, false);
        let constraints: Vec<JointConstraint> = chain
            .locals
            .iter()
            .map(|rest| {
                JointConstraint::new(
                    *rest,
                    JointLimit::cone(Vec3::X, rng.range(0.1, 1.0), rng.range(0.0, 0.5)),
                )
            })
            .collect();
        let mut poses = chain.poses();
        let target = chain.base_position + rng.direction() * chain.reach() * rng.range(0.2, 1.2);
        let before = poses.clone();
        let max_step = 0.05;
        let settings = CcdSettings {
            iterations: 1,
            tolerance: 0.0,
            max_step_angle: Some(max_step),
            accelerate: true,
        };
        solve_ccd(&mut poses, &constraints, target, &settings);
        for (index, constraint) in constraints.iter().enumerate() {
            let local = poses[index].local_rotation();
            assert!(
                constraint.violation(local) <= 1e-4,
                "trial {trial} joint {index}"
            );
            let turned = rotation_angle_between(before[index].local_rotation(), local);
            assert!(
                turned <= max_step + 1e-4,
                "trial {trial} joint {index}: turned {turned}"
            );
        }
    }
}

#[test]
fn unreachable_target_stretches_toward_it() {
    let mut rng = Rng::new(3);
    for trial in 0..200 {
        let (chain, constraints) = random_chain(&mut rng, 6, false);
        let mut poses = chain.poses();
        let reach = chain.reach();
        let ray = rng.direction();
        let target = chain.base_position + ray * reach * 3.0;
        let settings = CcdSettings {
            iterations: 64,
            tolerance: 0.0,
            ..Default::default()
        };
        solve_ccd(&mut poses, &constraints, target, &settings);
        let end = poses.last().unwrap().position;
        let expected = chain.base_position + ray * reach;
        assert!(
            end.distance(expected) <= 1e-2 * reach,
            "trial {trial}: {}",
            end.distance(expected)
        );
    }
}

#[test]
fn degenerate_input_stays_finite() {
    let mut rng = Rng::new(9);
    let (chain, constraints) = random_chain(&mut rng, 4, true);
    for target in [
        Vec3::NAN,
        Vec3::INFINITY,
        chain.base_position,
        Vec3::splat(1e7),
    ] {
        let mut poses = chain.poses();
        let report = solve_ccd(&mut poses, &constraints, target, &CcdSettings::default());
        assert_eq!(report.non_finite_input, !target.is_finite());
        for joint in &poses {
            assert!(joint.position.is_finite() && joint.rotation.is_finite());
        }
    }
    // Zero-length bones and an empty chain.
    let mut flat =
        vec![bevy_ik_rig::solvers::JointPose::new(Vec3::ZERO, Quat::IDENTITY, Quat::IDENTITY); 4];
    let report = solve_ccd(&mut flat, &[], Vec3::ONE, &CcdSettings::default());
    assert!(report.error.is_finite());
    let report = solve_ccd(&mut [], &[], Vec3::ONE, &CcdSettings::default());
    assert!(!report.error.is_finite() || report.error >= 0.0);
}

/// A chain whose joints are not direct children of each other: a rigid
/// twist bone sits between every two joints, so each joint's parent frame
/// is the joint above turned by a fixed link. The solver must keep those
/// links (and the bones) as they are while it reaches the target.
#[test]
fn rigid_in_between_bones_stay_rigid() {
    let mut rng = Rng::new(91);
    let mut worst_error = 0.0f32;
    for _ in 0..200 {
        let joints = 2 + (rng.range(0.0, 5.0) as usize);
        let links: Vec<Quat> = (0..joints).map(|_| rng.rotation()).collect();
        let offsets: Vec<Vec3> = (0..joints)
            .map(|_| rng.direction() * rng.range(0.3, 1.5))
            .collect();
        let base = rng.rotation();
        // Forward kinematics with the links: joint `i + 1`'s parent frame is
        // joint `i`'s rotation times `links[i]`.
        let pose = |locals: &[Quat]| {
            let mut poses = Vec::new();
            let (mut parent, mut position) = (base, Vec3::ZERO);
            for index in 0..=joints {
                let local = locals.get(index).copied().unwrap_or(Quat::IDENTITY);
                let rotation = (parent * local).normalize();
                poses.push(JointPose::new(position, rotation, parent));
                if index < joints {
                    position += rotation * offsets[index];
                    parent = (rotation * links[index]).normalize();
                }
            }
            poses
        };
        let rest: Vec<Quat> = (0..joints).map(|_| rng.rotation()).collect();
        let turned: Vec<Quat> = (0..joints).map(|_| rng.rotation()).collect();
        let target = pose(&turned)[joints].position;
        let mut chain = pose(&rest);
        let reach = chain_reach(&chain);
        let report = solve_ccd(
            &mut chain,
            &[],
            target,
            &CcdSettings {
                iterations: 64,
                tolerance: 1e-4 * reach,
                ..CcdSettings::default()
            },
        );
        assert!(report.error.is_finite());
        assert!((chain[joints].position.distance(target) - report.error).abs() < 1e-5 * reach);
        worst_error = worst_error.max(report.error / reach);
        for index in 0..joints {
            let (joint, next) = (&chain[index], &chain[index + 1]);
            let link = joint.rotation.inverse() * next.parent_rotation;
            assert!(
                rotation_angle_between(link, links[index]) < 1e-4,
                "link {index} of {joints} changed by {} rad",
                rotation_angle_between(link, links[index])
            );
            let offset = joint.rotation.inverse() * (next.position - joint.position);
            assert!(
                offset.distance(offsets[index]) < 1e-5 * reach,
                "bone {index} of {joints} changed by {}",
                offset.distance(offsets[index])
            );
        }
    }
    println!("rigid in-between bones: worst error {worst_error:e} x reach");
    // The targets are reachable (forward kinematics of random rotations).
    assert!(
        worst_error <= 1e-4,
        "a reachable target missed by {worst_error:e} x reach"
    );
}

/// The batched solve against one `CcdSolver::solve` per chain: chains of
/// mixed lengths (1 to 20 joints, so some are too long for the lanes), some
/// with hinge limits or a step cap (solved one by one), some poisoned with
/// NaN, reachable and unreachable targets, in one call. Every chain takes
/// the sweeps the single solve takes and ends where it ends (to rounding),
/// bar a few whose path a rounding-level tie turned; those must still be
/// as good.
#[test]
fn batched_solve_matches_one_solve_per_chain() {
    let mut rng = Rng::new(0xcc0ba7);
    let mut problems = Vec::new();
    for case in 0..1200 {
        let joints = match case % 10 {
            0 => 1 + (case / 10) % 20,
            1..=6 => 6,
            _ => 3,
        };
        let hinged = case % 23 == 0;
        let (chain, constraints) = random_chain(&mut rng, joints, hinged);
        let mut poses = chain.poses();
        let reach = chain_reach(&poses);
        let target_pose = chain.poses_with(&random_legal_locals(&mut rng, &constraints));
        let mut target = target_pose.last().unwrap().position;
        if case % 7 == 0 {
            target = poses[0].position + rng.direction() * 1.5 * reach;
        }
        if case % 101 == 0 {
            poses[joints / 2].rotation.x = f32::NAN;
        }
        let settings = CcdSettings {
            iterations: if case % 3 == 0 { 32 } else { 10 },
            tolerance: 1e-3 * reach,
            max_step_angle: (case % 29 == 0).then_some(0.3),
            ..Default::default()
        };
        problems.push((poses, constraints, target, settings, reach));
    }
    let mut batched: Vec<Vec<JointPose>> = problems.iter().map(|p| p.0.clone()).collect();
    let mut chains: Vec<CcdChain> = batched
        .iter_mut()
        .zip(&problems)
        .map(|(joints, p)| CcdChain::new(joints, &p.1, p.2, p.3))
        .collect();
    solve_ccd_many(&mut chains, &mut CcdSolver::default());
    let reports: Vec<CcdReport> = chains.iter().map(|chain| chain.report).collect();
    drop(chains);

    let (mut same, mut worst) = (0, 0.0f32);
    for (case, ((start, constraints, target, settings, reach), (solved, report))) in problems
        .iter()
        .zip(batched.iter().zip(&reports))
        .enumerate()
    {
        let mut single = start.clone();
        let expected = solve_ccd(&mut single, constraints, *target, settings);
        assert_eq!(
            report.non_finite_input, expected.non_finite_input,
            "case {case}"
        );
        // (Debug text, as NaN is not equal to itself.)
        if expected.non_finite_input {
            assert_eq!(
                format!("{solved:?}"),
                format!("{start:?}"),
                "case {case}: changed despite NaN"
            );
            same += 1;
            continue;
        }
        // The lanes sum in glam's SSE2 order: on x86 every chain is solved
        // bit for bit as by the single solve.
        let identical = report == &expected && format!("{solved:?}") == format!("{single:?}");
        assert!(
            identical || !cfg!(target_arch = "x86_64"),
            "case {case}: {report:?} against {expected:?}"
        );
        let before = start.last().unwrap().position.distance(*target);
        assert!(
            report.error <= before + 1e-6 * reach,
            "case {case}: moved away"
        );
        assert!(
            (report.error - solved.last().unwrap().position.distance(*target)).abs()
                <= 1e-6 * reach,
            "case {case}: the report's error is not the pose's"
        );
        for (joint, pose) in solved.iter().enumerate() {
            assert!(
                pose.position.is_finite() && pose.rotation.is_normalized(),
                "case {case} joint {joint}"
            );
        }
        for (pair, expected_pair) in solved.windows(2).zip(single.windows(2)) {
            let length = pair[0].position.distance(pair[1].position);
            let expected = expected_pair[0]
                .position
                .distance(expected_pair[1].position);
            assert!(
                (length - expected).abs() <= 1e-5 * reach,
                "case {case}: bone stretched"
            );
        }
        let ends_apart = solved
            .iter()
            .zip(&single)
            .map(|(a, b)| a.position.distance(b.position))
            .fold(0.0, f32::max);
        if report.iterations == expected.iterations && ends_apart <= 1e-4 * reach {
            same += 1;
            worst = worst.max(ends_apart / reach);
        } else {
            // Another path: it must still have stopped for the same kind
            // of reason, no worse.
            let reached = |error: f32| error <= settings.tolerance;
            assert!(
                reached(report.error) >= reached(expected.error)
                    || report.error <= expected.error + 1e-4 * reach,
                "case {case}: {report:?} against {expected:?}"
            );
        }
    }
    let share = same as f32 / problems.len() as f32;
    println!(
        "batched CCD against single solves: {same} of {} chains the same (worst joint {worst:e} x reach apart)",
        problems.len()
    );
    assert!(share >= 0.95, "only {share} of chains solved the same");
}

/// The `CcdIk` system solves its chains together (lanes, in batches shared
/// by the compute threads; limited or capped chains one by one on the
/// way). Each chain must come out exactly as when it is the only one
/// solved that frame, and reach its target.
#[test]
fn chains_solved_together_in_the_app_match_each_solved_alone() {
    use bevy::prelude::{App, ChildOf, Entity, Transform};
    use bevy_ik_rig::{CcdIk, IkChainState, IkJointLimit};

    // Two compute threads, so the batches are shared by two tasks.
    assert!(
        common::two_compute_threads() >= 2,
        "the parallel path is not tested"
    );

    let mut app = common::headless_app();
    let mut rng = Rng::new(0xecc5);
    // (end, joints root first, target, reach)
    let mut chains: Vec<(Entity, Vec<Entity>, Vec3, f32)> = Vec::new();
    for case in 0..300 {
        let joints = match case % 10 {
            0 => 1 + (case / 10) % 20,
            1..=5 => 3,
            _ => 6,
        };
        let (chain, constraints) = random_chain(&mut rng, joints, case % 17 == 0);
        let target = chain
            .poses_with(&random_legal_locals(&mut rng, &constraints))
            .last()
            .unwrap()
            .position;
        let world = app.world_mut();
        let mut parent = world
            .spawn(
                Transform::from_translation(chain.base_position).with_rotation(chain.base_rotation),
            )
            .id();
        let mut bones = Vec::new();
        for (joint, (local, constraint)) in chain.locals.iter().zip(&constraints).enumerate() {
            let offset = if joint == 0 {
                Vec3::ZERO
            } else {
                chain.offsets[joint - 1]
            };
            let mut bone = world.spawn((
                Transform::from_translation(offset).with_rotation(*local),
                ChildOf(parent),
            ));
            if constraint.limit != JointLimit::Free {
                bone.insert(IkJointLimit::new(constraint.limit));
            }
            parent = bone.id();
            bones.push(parent);
        }
        let end = world
            .spawn((
                Transform::from_translation(chain.offsets[joints - 1]),
                ChildOf(parent),
            ))
            .id();
        let target_entity = world
            .spawn(Transform::from_translation(target).with_rotation(rng.rotation()))
            .id();
        world.entity_mut(end).insert(CcdIk {
            target: target_entity.into(),
            chain_length: joints,
            iterations: 32,
            tolerance: 1e-4 * chain.reach(),
            max_step_angle: (case % 13 == 0).then_some(0.4),
            match_target_rotation: case % 5 == 0,
            ..Default::default()
        });
        chains.push((end, bones, target, chain.reach()));
    }
    let rotations = |app: &App, bones: &[Entity]| -> Vec<Quat> {
        bones
            .iter()
            .map(|&bone| app.world().get::<Transform>(bone).unwrap().rotation)
            .collect()
    };
    let report = |app: &App, end: Entity| {
        let state = app.world().get::<IkChainState>(end).unwrap();
        (state.error(), state.iterations(), state.problem())
    };

    app.update();
    let together: Vec<_> = chains
        .iter()
        .map(|(end, bones, ..)| (rotations(&app, bones), report(&app, *end)))
        .collect();
    let mut reached = 0;
    for (end, _, target, reach) in &chains {
        let effector = common::global_translation(&app, *end);
        reached += usize::from(effector.distance(*target) <= 1e-3 * reach);
    }
    // (Transforms are propagated after IK: the effector's world position is
    // this frame's solve.)
    assert!(
        reached * 100 >= chains.len() * 95,
        "{reached} of {} reached",
        chains.len()
    );

    // Then each chain alone: every other chain off for that frame.
    for (alone, (end, bones, ..)) in chains.iter().enumerate() {
        for (other, (other_end, ..)) in chains.iter().enumerate() {
            app.world_mut()
                .get_mut::<CcdIk>(*other_end)
                .unwrap()
                .enabled = other == alone;
        }
        app.update();
        let solved = (rotations(&app, bones), report(&app, *end));
        assert_eq!(solved, together[alone], "chain {alone} ({end})");
    }
}

/// Straight chains with the target on their own line, within reach (issue
/// 21, item 6): CCD's singularity, where every step is a zero turn or a
/// half turn that folds a bone back onto the line. On main at 32144e1 a
/// 5-bone chain stalled 0.10 off at 0.5, 0.7 and -0.5 of reach, and a
/// 2-bone chain with the target on its middle joint did not move. Now
/// the chain is bent out of it first, the same way in one solve and in
/// many (bit for bit on x86), and converges. A target behind the root at
/// or beyond the reach: the root turns half a turn (before, the chain
/// folded its end onto its root and stalled there, 1x to 2.6x the reach
/// off a target it could reach or nearly).
#[test]
fn straight_chains_on_their_targets_line_converge() {
    let mut rng = Rng::new(0x5106);
    let mut problems = Vec::new();
    for joints in 3..=8 {
        // (Behind the root at or beyond the reach too: a half turn of the
        // root is the answer, which CCD's steps cannot find.)
        for fraction in [-1.6f32, -1.0, -0.5, 0.2, 0.5, 0.7, 0.95] {
            let axis = rng.direction();
            let frame = rng.rotation();
            let lengths: Vec<f32> = (1..joints).map(|_| rng.range(0.2, 0.3)).collect();
            let root = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.0);
            let mut position = root;
            let mut poses = vec![JointPose::new(root, frame, frame)];
            for length in &lengths {
                position += axis * *length;
                poses.push(JointPose::new(position, frame, frame));
            }
            let reach: f32 = lengths.iter().sum();
            // Nearer the root than this no pose reaches.
            let longest = lengths.iter().copied().fold(0.0, f32::max);
            let nearest = (2.0 * longest - reach).max(0.0) + 0.05 * reach;
            if fraction.abs() * reach < nearest {
                continue;
            }
            let mut targets = vec![root + axis * (fraction * reach)];
            if fraction == 0.5 {
                // On a middle joint.
                targets.push(poses[joints / 2].position);
            }
            for target in targets {
                problems.push((poses.clone(), target, reach));
            }
        }
    }
    let settings_for = |reach: f32| CcdSettings {
        iterations: 16,
        tolerance: 1e-4 * reach,
        ..Default::default()
    };
    let mut batched: Vec<Vec<JointPose>> = problems.iter().map(|p| p.0.clone()).collect();
    let mut chains: Vec<CcdChain> = batched
        .iter_mut()
        .zip(&problems)
        .map(|(joints, p)| CcdChain::new(joints, &[], p.1, settings_for(p.2)))
        .collect();
    solve_ccd_many(&mut chains, &mut CcdSolver::default());
    let reports: Vec<CcdReport> = chains.iter().map(|chain| chain.report).collect();
    drop(chains);
    let mut worst = 0.0f32;
    for (case, ((start, target, reach), (solved, report))) in problems
        .iter()
        .zip(batched.iter().zip(&reports))
        .enumerate()
    {
        let mut single = start.clone();
        let expected = solve_ccd(&mut single, &[], *target, &settings_for(*reach));
        // Out of reach: the end as near as the straight chain gets.
        let beyond = ((*target - start[0].position).length() - reach).max(0.0);
        assert!(
            expected.error <= beyond + 1e-4 * reach,
            "case {case} ({} joints, target {:.2} x reach along): stalled {:.4} x reach off",
            start.len(),
            (*target - start[0].position).length() / reach,
            expected.error / reach
        );
        let identical = report == &expected && format!("{solved:?}") == format!("{single:?}");
        assert!(
            identical || !cfg!(target_arch = "x86_64"),
            "case {case}: {report:?} against {expected:?}"
        );
        for pair in single.windows(3) {
            let (a, b) = (
                pair[1].position - pair[0].position,
                pair[2].position - pair[1].position,
            );
            assert!(
                a.angle_between(b) < 3.1,
                "case {case}: a bone folded back onto the one before"
            );
        }
        worst = worst.max((expected.error - beyond) / reach);
    }
    println!(
        "{} straight chains on their target's line: worst error {worst:e} x reach (beyond the reach's)",
        problems.len()
    );
}

/// A target so far that its squared distance overflows (1e20 m) is
/// reported that far off, by the single solve and the lanes alike (it
/// said 2 m for a 2 m chain: the distance to the point aimed at instead,
/// and the lanes, which do not move it in, solved it otherwise).
#[test]
fn a_far_target_is_reported_as_far_as_it_is() {
    let chain: Vec<JointPose> = (0..3)
        .map(|i| {
            JointPose::new(
                Vec3::new(i as f32, 0.0, 0.0),
                Quat::IDENTITY,
                Quat::IDENTITY,
            )
        })
        .collect();
    let target = Vec3::new(0.0, 1e20, 1e19);
    let distance = (1e20f64.powi(2) + 1e19f64.powi(2)).sqrt();
    let settings = CcdSettings::default();
    let mut single = chain.clone();
    let report = CcdSolver::default().solve(&mut single, &[], target, &settings);
    let off = (f64::from(report.error) / (distance - 2.0) - 1.0).abs();
    assert!(off < 1e-5, "{report:?}");
    let mut batched = vec![chain.clone(); 9];
    let mut chains: Vec<CcdChain> = batched
        .iter_mut()
        .map(|joints| CcdChain::new(joints, &[], target, settings))
        .collect();
    solve_ccd_many(&mut chains, &mut CcdSolver::default());
    for solved in &chains {
        assert_eq!(
            format!("{:?}", (report, &single)),
            format!("{:?}", (solved.report, &*solved.joints))
        );
    }
    // A small chain (0.5 mm bones, solved at unit size), whose target is far
    // only at that size.
    let mut small: Vec<JointPose> = chain
        .iter()
        .map(|joint| JointPose::new(joint.position * 0.0005, Quat::IDENTITY, Quat::IDENTITY))
        .collect();
    let report = CcdSolver::default().solve(&mut small, &[], Vec3::X * 1e17, &settings);
    assert!((report.error / 1e17 - 1.0).abs() < 1e-5, "{report:?}");
}

/// A straight chain, its target on its line: the first bend that CCD needs
/// there goes the way the knee's hinge limit allows (it always bent the
/// positive way, which the limit then undid: the chain stalled straight,
/// 0.5 m short of a target it reaches).
#[test]
fn a_straight_chain_bends_the_way_its_hinge_allows() {
    for (min_angle, max_angle) in [(-2.5, 0.0), (0.0, 2.5)] {
        let mut chain = straight_chain(3);
        let hinge = JointConstraint::new(
            Quat::IDENTITY,
            JointLimit::hinge(Vec3::Z, min_angle, max_angle),
        );
        let constraints = [JointConstraint::default(), hinge];
        let settings = CcdSettings::default();
        let report = CcdSolver::default().solve(
            &mut chain,
            &constraints,
            Vec3::new(1.5, 0.0, 0.0),
            &settings,
        );
        assert!(
            report.error <= settings.tolerance,
            "{min_angle}..{max_angle}: {report:?}"
        );
        assert!(hinge.violation(chain[1].local_rotation()) < 1e-5);
    }
}

/// With a `max_step_angle`, that first bend of a straight chain turns no
/// joint further than one step does (it bent the knee 2.09 rad and turned
/// the root 1.05 rad at once, under a cap of 0.05).
#[test]
fn a_straight_chains_first_bend_keeps_to_the_step_cap() {
    let start = straight_chain(3);
    let cap = 0.05;
    let settings = CcdSettings {
        iterations: 1,
        max_step_angle: Some(cap),
        ..Default::default()
    };
    let mut chain = start.clone();
    CcdSolver::default().solve(&mut chain, &[], Vec3::new(1.0, 0.0, 0.0), &settings);
    for (index, (before, after)) in start.iter().zip(&chain).enumerate().take(2) {
        let turned = rotation_angle_between(before.local_rotation(), after.local_rotation());
        // The bend, then one sweep.
        assert!(
            turned <= 2.0 * cap + 1e-5,
            "joint {index} turned {turned} rad"
        );
    }
}

/// Joints at 0, 1, 2, ... along +X, unrotated.
fn straight_chain(joints: usize) -> Vec<JointPose> {
    (0..joints)
        .map(|i| {
            JointPose::new(
                Vec3::new(i as f32, 0.0, 0.0),
                Quat::IDENTITY,
                Quat::IDENTITY,
            )
        })
        .collect()
}
