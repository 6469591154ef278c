//! Analytic two-bone solver on random chains (issue 2, tests 2 and 4).

mod common;

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::{
    JointPose, TwoBoneAngles, TwoBoneChain, TwoBoneReport, TwoBoneSettings, rotation_angle_between,
    solve_two_bone, solve_two_bone_many,
};
use common::Rng;

/// A random bent chain with its hinge axis normal to the bend plane.
fn random_arm(rng: &mut Rng) -> ([JointPose; 3], Vec3) {
    let root = Vec3::new(
        rng.range(-2.0, 2.0),
        rng.range(-2.0, 2.0),
        rng.range(-2.0, 2.0),
    );
    let (l1, l2) = (rng.range(0.2, 2.0), rng.range(0.2, 2.0));
    let upper = rng.direction();
    let lower = loop {
        let d = rng.direction();
        if upper.cross(d).length() > 0.2 {
            break d;
        }
    };
    let hinge = upper.cross(lower).normalize() * if rng.unit() < 0.5 { 1.0 } else { -1.0 };
    let root_rotation = rng.rotation();
    let middle_rotation = rng.rotation();
    let parent = rng.rotation();
    let arm = [
        JointPose::new(root, root_rotation, parent),
        JointPose::new(root + upper * l1, middle_rotation, root_rotation),
        JointPose::new(
            root + upper * l1 + lower * l2,
            rng.rotation(),
            middle_rotation,
        ),
    ];
    (arm, hinge)
}

fn knee_offset_across(arm: &[JointPose; 3], axis: Vec3) -> Vec3 {
    let knee = arm[1].position - arm[0].position;
    knee - axis * axis.dot(knee)
}

#[test]
fn reaches_random_reachable_targets_with_knee_on_pole_side() {
    let mut rng = Rng::new(0x1c0ffee);
    let mut worst_error = 0.0f32;
    let mut worst_length = 0.0f32;
    for case in 0..2000 {
        let (mut arm, hinge) = random_arm(&mut rng);
        let before = arm;
        let l1 = arm[0].position.distance(arm[1].position);
        let l2 = arm[1].position.distance(arm[2].position);
        let reach = l1 + l2;
        let distance = rng.range((l1 - l2).abs(), reach);
        let target = arm[0].position + rng.direction() * distance;
        let pole = arm[0].position + rng.direction() * rng.range(0.5, 3.0);
        let settings = TwoBoneSettings {
            hinge_axis: Some(hinge),
            pole: Some(pole),
            ..Default::default()
        };
        let report = solve_two_bone(&mut arm, target, &settings);

        let error = arm[2].position.distance(target);
        assert!(
            error <= 1e-4 * reach,
            "case {case}: error {error} reach {reach}"
        );
        assert!((report.error - error).abs() < 1e-6);
        let length_1 = (arm[0].position.distance(arm[1].position) - l1).abs() / l1;
        let length_2 = (arm[1].position.distance(arm[2].position) - l2).abs() / l2;
        assert!(
            length_1 <= 1e-5 && length_2 <= 1e-5,
            "case {case}: {length_1} {length_2}"
        );
        worst_error = worst_error.max(error / reach);
        worst_length = worst_length.max(length_1.max(length_2));

        // Knee on the pole's side of the root-to-target line.
        let axis = (target - arm[0].position).normalize();
        let pole_across = (pole - arm[0].position) - axis * axis.dot(pole - arm[0].position);
        let knee_across = knee_offset_across(&arm, axis);
        if knee_across.length() > 1e-3 * l1 && pole_across.length() > 1e-3 {
            assert!(
                knee_across.dot(pole_across) > 0.0,
                "case {case}: knee on the wrong side of the pole"
            );
        }

        // Forward kinematics still holds: each bone kept its offset in its
        // joint's frame, and the root's parent frame did not move.
        for i in 0..2 {
            let offset_before =
                before[i].rotation.inverse() * (before[i + 1].position - before[i].position);
            let offset_after = arm[i].rotation.inverse() * (arm[i + 1].position - arm[i].position);
            assert!(
                offset_before.abs_diff_eq(offset_after, 2e-5 * reach),
                "case {case}"
            );
        }
        assert_eq!(arm[0].parent_rotation, before[0].parent_rotation);
        // The middle joint only turned about its hinge, relative to the root.
        let hinge_local_before = before[0].rotation.inverse() * hinge;
        let hinge_local_after =
            arm[0].rotation.inverse() * (arm[1].rotation * (before[1].rotation.inverse() * hinge));
        assert!(
            hinge_local_before.abs_diff_eq(hinge_local_after, 1e-4),
            "case {case}: hinge moved"
        );
        for joint in &arm {
            assert!(joint.rotation.is_normalized());
        }
    }
    println!(
        "two-bone, 2000 random targets: worst error {worst_error:e} x reach, worst length change {worst_length:e}"
    );
}

#[test]
fn unreachable_target_straightens_along_the_ray() {
    let mut rng = Rng::new(7);
    for case in 0..500 {
        let (mut arm, hinge) = random_arm(&mut rng);
        let l1 = arm[0].position.distance(arm[1].position);
        let l2 = arm[1].position.distance(arm[2].position);
        let reach = l1 + l2;
        let ray = rng.direction();
        let target = arm[0].position + ray * reach * rng.range(1.01, 5.0);
        let settings = TwoBoneSettings {
            hinge_axis: if case % 2 == 0 { Some(hinge) } else { None },
            pole: Some(arm[0].position + rng.direction()),
            ..Default::default()
        };
        let report = solve_two_bone(&mut arm, target, &settings);
        assert!(report.out_of_reach);
        let expected = arm[0].position + ray * reach;
        let error = arm[2].position.distance(expected);
        assert!(error <= 1e-4 * reach.max(1.0), "case {case}: {error}");
    }
}

#[test]
fn soft_reach_eases_near_full_extension() {
    let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
    let settings = TwoBoneSettings {
        hinge_axis: Some(Vec3::Z),
        soft_reach: 0.1,
        ..Default::default()
    };
    // The knee angle changes smoothly as the target crosses full reach.
    let mut previous: Option<f32> = None;
    let mut largest_jump = 0.0f32;
    for step in 0..=200 {
        let distance = 4.0 + step as f32 * 0.01; // 4 .. 6, reach 5
        let mut arm = [joint(0.0), joint(3.0), joint(5.0)];
        arm[2].position = Vec3::new(3.0, 2.0, 0.0); // start bent
        solve_two_bone(&mut arm, Vec3::new(0.0, distance, 0.0), &settings);
        let bend =
            (arm[1].position - arm[0].position).angle_between(arm[2].position - arm[1].position);
        if let Some(previous) = previous {
            largest_jump = largest_jump.max((bend - previous).abs());
        }
        previous = Some(bend);
        assert!(arm[2].position.length() < 5.0 + 1e-4);
    }
    assert!(
        largest_jump < 0.05,
        "knee popped by {largest_jump} rad in one 1 cm step"
    );
}

/// Degenerate input leaves the chain finite, and the report names what was
/// degenerate: each case's `zero_length_bone` and `target_at_root` flags are
/// set where the case is that case and clear in every other.
#[test]
fn degenerate_input_stays_finite() {
    let joint = |p: Vec3| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY);
    struct Case {
        name: &'static str,
        arm: [JointPose; 3],
        target: Vec3,
        settings: TwoBoneSettings,
        zero_length_bone: bool,
        target_at_root: bool,
    }
    let straight = [joint(Vec3::ZERO), joint(Vec3::X), joint(Vec3::X * 2.0)];
    let cases = [
        Case {
            name: "zero-length upper bone",
            arm: [joint(Vec3::ZERO), joint(Vec3::ZERO), joint(Vec3::X)],
            target: Vec3::Y,
            settings: TwoBoneSettings::default(),
            zero_length_bone: true,
            target_at_root: false,
        },
        Case {
            name: "target on the root",
            arm: straight,
            target: Vec3::ZERO,
            settings: TwoBoneSettings::default(),
            zero_length_bone: false,
            target_at_root: true,
        },
        Case {
            name: "pole on the chain's line",
            arm: straight,
            target: Vec3::new(1.5, 0.0, 0.0),
            settings: TwoBoneSettings {
                pole: Some(Vec3::X * 3.0),
                ..Default::default()
            },
            zero_length_bone: false,
            target_at_root: false,
        },
        Case {
            name: "hinge along the bone",
            arm: straight,
            target: Vec3::Y,
            settings: TwoBoneSettings {
                hinge_axis: Some(Vec3::X),
                ..Default::default()
            },
            zero_length_bone: false,
            target_at_root: false,
        },
        // NaN and infinite targets, zero hinge axis: nothing is solved, so
        // nothing is found degenerate either.
        Case {
            name: "NaN target",
            arm: straight,
            target: Vec3::NAN,
            settings: TwoBoneSettings::default(),
            zero_length_bone: false,
            target_at_root: false,
        },
        Case {
            name: "infinite target",
            arm: straight,
            target: Vec3::INFINITY,
            settings: TwoBoneSettings::default(),
            zero_length_bone: false,
            target_at_root: false,
        },
        Case {
            name: "zero hinge axis, NaN pole",
            arm: straight,
            target: Vec3::Y,
            settings: TwoBoneSettings {
                hinge_axis: Some(Vec3::ZERO),
                pole: Some(Vec3::NAN),
                ..Default::default()
            },
            zero_length_bone: false,
            target_at_root: false,
        },
    ];
    for (index, case) in cases.into_iter().enumerate() {
        let Case {
            name,
            mut arm,
            target,
            settings,
            zero_length_bone,
            target_at_root,
        } = case;
        let report = solve_two_bone(&mut arm, target, &settings);
        for joint in &arm {
            assert!(joint.position.is_finite(), "case {index} ({name})");
            assert!(
                joint.rotation.is_finite() && joint.rotation.is_normalized(),
                "case {index} ({name})"
            );
        }
        if !target.is_finite() || settings.pole.is_some_and(|p| !p.is_finite()) {
            assert!(report.non_finite_input, "case {index} ({name})");
        }
        assert_eq!(
            (report.zero_length_bone, report.target_at_root),
            (zero_length_bone, target_at_root),
            "case {index} ({name}): (zero_length_bone, target_at_root) in {report:?}"
        );
    }
}

/// The batched solve gives every chain the pose one call per chain gives
/// it (to rounding), in batches that mix settings lane by lane and have a
/// part-filled last batch (a sixth of them straight), and hands the cases
/// its lanes do not cover (a target on the root, NaN) to the single solve.
#[test]
fn batched_solve_matches_one_call_per_chain() {
    let mut rng = Rng::new(0xba7c4);
    let mut chains = Vec::new();
    for case in 0..2003 {
        let (mut arm, hinge) = random_arm(&mut rng);
        let root = arm[0].position;
        let reach =
            arm[0].position.distance(arm[1].position) + arm[1].position.distance(arm[2].position);
        let mut target = root + rng.direction() * rng.range(0.0, 1.3 * reach);
        let pole = root + rng.direction() * rng.range(0.5, 3.0);
        let settings = TwoBoneSettings {
            hinge_axis: (case % 3 == 0).then_some(hinge),
            pole: (case % 2 == 0).then_some(pole),
            soft_reach: if case % 5 == 0 { 0.05 } else { 0.0 },
            ..Default::default()
        };
        match case % 97 {
            2 => target = root,
            3 => target.x = f32::NAN,
            _ if case % 6 == 1 => {
                // Straight (a standing leg, a rest pose): solved in the
                // lanes too.
                let along = (arm[1].position - root).normalize();
                arm[2].position = arm[1].position + along * rng.range(0.2, 2.0);
            }
            _ => {}
        }
        chains.push(TwoBoneChain::new(arm, target, settings));
    }
    let mut batched = chains.clone();
    solve_two_bone_many(&mut batched);
    let (mut worst_position, mut worst_rotation) = (0.0f32, 0.0f32);
    let mut identical = 0;
    for (case, (single, batched)) in chains.iter_mut().zip(&batched).enumerate() {
        let report = solve_two_bone(&mut single.joints, single.target, &single.settings);
        // The lanes sum in glam's SSE2 order: on x86 every chain comes out
        // bit for bit as from the single solve (Debug text: NaN != NaN).
        let same = format!("{:?}", (report, single.joints))
            == format!("{:?}", (batched.report, batched.joints));
        assert!(same || !cfg!(target_arch = "x86_64"), "case {case}");
        identical += usize::from(same);
        assert_eq!(
            (
                report.non_finite_input,
                report.target_at_root,
                report.out_of_reach
            ),
            (
                batched.report.non_finite_input,
                batched.report.target_at_root,
                batched.report.out_of_reach
            ),
            "case {case}"
        );
        if report.non_finite_input {
            assert_eq!(single.joints, batched.joints, "case {case}");
            continue;
        }
        assert!(
            (report.error - batched.report.error).abs() < 1e-5,
            "case {case}"
        );
        // A nearly straight chain's roll about the root-to-target line (the
        // pole twist) is as uncertain as the knee's small offset from it.
        let root = single.joints[0].position;
        let upper = root.distance(single.joints[1].position);
        let knee_across =
            knee_offset_across(&single.joints, (single.target - root).normalize()).length();
        let roll_slack = 1e-6 * upper / knee_across.max(1e-9);
        for (a, b) in single.joints.iter().zip(&batched.joints) {
            let position = a.position.distance(b.position);
            let rotation = rotation_angle_between(a.rotation, b.rotation)
                .max(rotation_angle_between(a.parent_rotation, b.parent_rotation));
            worst_position = worst_position.max(position);
            if knee_across > 0.1 * upper {
                worst_rotation = worst_rotation.max(rotation);
            }
            assert!(
                position < 1e-5 && rotation < 1e-5 + roll_slack,
                "case {case}: {position} m, {rotation} rad"
            );
        }
    }
    println!(
        "batched two-bone against single solves: {identical} of {} bit for bit the same; positions within {worst_position:e} m, rotations within {worst_rotation:e} rad where the knee is off the line by a tenth of the upper bone or more",
        chains.len()
    );
}

/// `solve_two_bone` and `solve_two_bone_many` give `case`'s chain the same
/// bits, and both a finite result; the single solve's report.
fn solved_alike(
    name: &str,
    arm: [JointPose; 3],
    target: Vec3,
    settings: TwoBoneSettings,
) -> TwoBoneReport {
    let mut single = arm;
    let report = solve_two_bone(&mut single, target, &settings);
    let mut batched = vec![TwoBoneChain::new(arm, target, settings); 9];
    solve_two_bone_many(&mut batched);
    for chain in &batched {
        assert_eq!(
            format!("{:?}", (report, single)),
            format!("{:?}", (chain.report, chain.joints)),
            "{name}: the lanes and the single solve differ"
        );
    }
    for joint in &single {
        assert!(
            joint.position.is_finite() && joint.rotation.is_finite(),
            "{name}: {single:?}"
        );
    }
    report
}

/// A small chain (bones under a millimetre, solved at unit size) reports
/// the lengths its hinge can make in its own units, not the unit chain's
/// (it said 1 for a 1 mm chain).
#[test]
fn a_small_chain_reports_its_hinge_reach_in_its_own_units() {
    let joint = |y: f32| JointPose::new(Vec3::new(0.0, y, 0.0), Quat::IDENTITY, Quat::IDENTITY);
    let arm = [joint(0.0), joint(-0.0005), joint(-0.001)];
    let settings = TwoBoneSettings {
        hinge_axis: Some(Vec3::Y),
        ..Default::default()
    };
    let report = solved_alike("1 mm arm", arm, Vec3::new(0.0005, -0.0005, 0.0), settings);
    let (nearest, farthest) = report
        .hinge_reach
        .expect("a hinge along the bones cannot reach");
    assert!(
        (nearest - 0.001).abs() < 1e-8 && (farthest - 0.001).abs() < 1e-8,
        "{report:?}"
    );
}

/// A bone whose squared length rounds just under the small-bone threshold
/// while its length rounds to it: the lanes and the single solve take the
/// same path (the lanes compared the square root, and solved it at its
/// own scale where the single solve scaled it to unit size).
#[test]
fn a_bone_at_the_small_bone_threshold_is_solved_alike_in_the_lanes() {
    let joint = |p: Vec3| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY);
    let upper = Vec3::new(0.000_237_363_16, 0.000_971_420_96, 0.0);
    assert!(
        upper.length_squared() < 1e-3 * 1e-3 && upper.length() >= 1e-3,
        "{:e} {:e}",
        upper.length_squared(),
        upper.length()
    );
    let arm = [
        joint(Vec3::ZERO),
        joint(upper),
        joint(upper + Vec3::new(0.0, -0.0008, 0.0)),
    ];
    for hinge_axis in [None, Some(Vec3::Z), Some(upper)] {
        let settings = TwoBoneSettings {
            hinge_axis,
            ..Default::default()
        };
        solved_alike(
            "threshold",
            arm,
            Vec3::new(0.0009, 0.0002, 0.0001),
            settings,
        );
    }
}

/// Finite positions whose squares overflow f32 (bones of 2e19) are said
/// to be input the solver cannot take and left as they are: the single
/// solve panicked in a `clamp` of NaN bounds.
#[test]
fn bones_whose_squares_overflow_are_not_solved() {
    let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
    let arm = [joint(0.0), joint(2e19), joint(4e19)];
    let report = solved_alike("2e19 bones", arm, Vec3::X, TwoBoneSettings::default());
    assert!(report.non_finite_input, "{report:?}");
    assert!(TwoBoneAngles::solve(f32::INFINITY, f32::INFINITY, Vec3::X).is_none());
    assert!(TwoBoneAngles::solve(1e20, 1e20, Vec3::X).is_none());
}

/// A pole far away but finite (1.5e19) twists the knee toward it as a
/// near one in the same direction does: its squared offsets overflowed
/// and the chain came out NaN, with no flag set.
#[test]
fn a_far_pole_twists_as_a_near_one_in_its_direction() {
    let joint = |p: Vec3| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY);
    let arm = [
        joint(Vec3::ZERO),
        joint(Vec3::new(3.0, 0.0, 0.0)),
        joint(Vec3::new(3.0, 2.0, 0.0)),
    ];
    let target = Vec3::new(-3.0, 7f32.sqrt(), 0.0);
    let with_pole = |pole: Vec3| TwoBoneSettings {
        pole: Some(pole),
        ..Default::default()
    };
    let near = solved_alike("near pole", arm, target, with_pole(Vec3::Z * 1.5));
    for far in [1.5e19, 3e30] {
        let mut far_arm = arm;
        let report = solved_alike("far pole", far_arm, target, with_pole(Vec3::Z * far));
        solve_two_bone(&mut far_arm, target, &with_pole(Vec3::Z * far));
        let mut near_arm = arm;
        solve_two_bone(&mut near_arm, target, &with_pole(Vec3::Z * 1.5));
        assert!(report.error < 1e-5 && near.error < 1e-5, "{report:?}");
        assert!(
            far_arm[1].position.distance(near_arm[1].position) < 1e-5,
            "pole at {far}: knee at {} against {}",
            far_arm[1].position,
            near_arm[1].position
        );
    }
}

/// The same for a chain under a millimetre, which is solved scaled up to a
/// reach of 1: a pole far enough to overflow once scaled (1e36 m from a
/// 0.9 mm arm) twists it as a near pole does. (Before, the scaled pole
/// was infinite and the arm came out NaN, with no flag raised.)
#[test]
fn a_far_pole_twists_a_small_arm_as_a_near_one() {
    let joint = |p: Vec3| JointPose::new(p, Quat::IDENTITY, Quat::IDENTITY);
    let arm = [
        joint(Vec3::ZERO),
        joint(Vec3::new(5e-4, 0.0, 0.0)),
        joint(Vec3::new(5e-4, 4e-4, 0.0)),
    ];
    let target = Vec3::new(3e-4, 3e-4, 1e-4);
    let with_pole = |pole: Vec3| TwoBoneSettings {
        pole: Some(pole),
        ..Default::default()
    };
    let near = solved_alike("near pole", arm, target, with_pole(Vec3::Z * 1e-3));
    let mut near_arm = arm;
    solve_two_bone(&mut near_arm, target, &with_pole(Vec3::Z * 1e-3));
    for far in [1e30, 1e36, f32::MAX] {
        let report = solved_alike("far pole", arm, target, with_pole(Vec3::Z * far));
        let mut far_arm = arm;
        solve_two_bone(&mut far_arm, target, &with_pole(Vec3::Z * far));
        assert!(report.error < 1e-8 && near.error < 1e-8, "{report:?}");
        assert!(
            far_arm[1].position.distance(near_arm[1].position) < 1e-8,
            "pole at {far}: knee at {} against {}",
            far_arm[1].position,
            near_arm[1].position
        );
    }
}

/// A target so far that its squared distance overflows (1e20 m) is
/// reported that far off, not as far as the point the solver aimed at
/// instead (twice the reach: it said 5 m for a 5 m arm).
#[test]
fn a_far_target_is_reported_as_far_as_it_is() {
    let joint = |x: f32| JointPose::new(Vec3::new(x, 0.0, 0.0), Quat::IDENTITY, Quat::IDENTITY);
    let target = Vec3::new(1e20, 1e19, 0.0);
    let arm = [joint(0.0), joint(3.0), joint(5.0)];
    let report = solved_alike("far target", arm, target, TwoBoneSettings::default());
    // (In f64: the f32 square of 1e20 overflows.)
    let distance = (1e20f64.powi(2) + 1e19f64.powi(2)).sqrt();
    let off = |error: f32, from_root: f64| (f64::from(error) / (distance - from_root) - 1.0).abs();
    assert!(
        report.out_of_reach && off(report.error, 5.0) < 1e-5,
        "{report:?}"
    );
    // A small arm, solved at unit size.
    let small = [joint(0.0), joint(0.0005), joint(0.001)];
    let report = solved_alike(
        "far target, small arm",
        small,
        target,
        TwoBoneSettings::default(),
    );
    assert!(off(report.error, 0.001) < 1e-5, "{report:?}");
    // Far only at the unit size the small arm is solved at (1e17 m x 1000:
    // found by the property test, which said 2e-4 m).
    let near_enough = Vec3::new(1e17, 0.0, 0.0);
    let report = solved_alike(
        "far at unit size",
        small,
        near_enough,
        TwoBoneSettings::default(),
    );
    assert!((report.error / 1e17 - 1.0).abs() < 1e-5, "{report:?}");
}
