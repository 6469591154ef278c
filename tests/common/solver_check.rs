//! Bytes to solver problems, and the properties every solve must keep:
//! shared by the property tests (`tests/properties.rs`), the fuzz target
//! (`fuzz/fuzz_targets/solvers.rs`) and the fuzz regression test.
//!
//! Any byte string decodes to a problem: a chain of 1 to 32 joints (bone
//! lengths 1e-4 to 1e3, one scale per chain), random rest rotations and
//! limits (the start pose inside them), a target that is reachable,
//! unreachable, at the root, on the chain, huge (near 1e7) or raw, and
//! sometimes a NaN or an infinity planted in one input.

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::{
    AimAxis, AimClamp, AimJoint, AimSettings, CcdChain, CcdSettings, CcdSolver, JointConstraint,
    JointLimit, JointPose, TwoBoneChain, TwoBoneSettings, solve_aim, solve_aim_many,
    solve_ccd_many, solve_two_bone, solve_two_bone_many,
};
use core::f32::consts::PI;

/// Reads numbers off the bytes; past the end everything reads as zero.
pub struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    pub fn byte(&mut self) -> u8 {
        match self.0.split_first() {
            Some((first, rest)) => {
                self.0 = rest;
                *first
            }
            None => 0,
        }
    }

    /// Uniform-ish in [0, 1].
    pub fn unit(&mut self) -> f32 {
        u16::from_le_bytes([self.byte(), self.byte()]) as f32 / u16::MAX as f32
    }

    pub fn range(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * self.unit()
    }

    /// Any f32 bit pattern: NaN, infinities, subnormals included.
    pub fn raw(&mut self) -> f32 {
        f32::from_le_bytes([self.byte(), self.byte(), self.byte(), self.byte()])
    }

    pub fn direction(&mut self) -> Vec3 {
        Vec3::new(
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
        )
        .try_normalize()
        .unwrap_or(Vec3::X)
    }

    pub fn rotation(&mut self) -> Quat {
        let q = Quat::from_xyzw(
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
        );
        let length = q.length();
        if length > 1e-3 {
            q / length
        } else {
            Quat::IDENTITY
        }
    }
}

/// What the target is, relative to the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetKind {
    Reachable,
    Unreachable,
    AtRoot,
    OnChain,
    Huge,
    Raw,
}

/// One decoded problem.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The start pose: joints then the effector.
    pub joints: Vec<JointPose>,
    pub constraints: Vec<JointConstraint>,
    /// Offsets between joints (what bone lengths must stay).
    pub lengths: Vec<f32>,
    pub target_kind: TargetKind,
    /// The CCD target, and the two-bone target (for the first two bones).
    pub target: Vec3,
    pub two_bone_target: Vec3,
    pub ccd: CcdSettings,
    pub pole: Option<Vec3>,
    /// A NaN or infinity was planted somewhere.
    pub poisoned: bool,
}

fn forward(base: Vec3, base_rotation: Quat, locals: &[Quat], offsets: &[Vec3]) -> Vec<JointPose> {
    let mut poses = Vec::with_capacity(locals.len() + 1);
    let mut parent = base_rotation;
    let mut position = base;
    for (local, offset) in locals.iter().zip(offsets) {
        let rotation = (parent * *local).normalize();
        poses.push(JointPose::new(position, rotation, parent));
        position += rotation * *offset;
        parent = rotation;
    }
    poses.push(JointPose::new(position, parent, parent));
    poses
}

/// Decodes any bytes into a problem.
pub fn decode(data: &[u8]) -> Problem {
    let mut bytes = Bytes(data);
    let joints = 1 + bytes.byte() as usize % 32;
    let scale = 10f32.powf(bytes.range(-4.0, 3.0));
    let base = Vec3::new(
        bytes.range(-1.0, 1.0),
        bytes.range(-1.0, 1.0),
        bytes.range(-1.0, 1.0),
    ) * scale
        * 4.0;
    let base_rotation = bytes.rotation();
    let mut locals = Vec::new();
    let mut offsets = Vec::new();
    let mut constraints = Vec::new();
    for _ in 0..joints {
        let local = bytes.rotation();
        offsets.push(bytes.direction() * scale * bytes.range(0.5, 2.0));
        let limit = match bytes.byte() % 3 {
            0 => JointLimit::Free,
            1 => JointLimit::hinge(
                bytes.direction(),
                -bytes.range(0.0, PI),
                bytes.range(0.0, PI),
            ),
            _ => JointLimit::SwingTwist {
                twist_axis: bytes.direction(),
                max_swing: bytes.range(0.0, PI),
                min_twist: -bytes.range(0.0, PI),
                max_twist: bytes.range(0.0, PI),
            },
        };
        // Limits are measured from the start pose, so it is legal.
        constraints.push(JointConstraint::new(local, limit));
        locals.push(local);
    }
    let mut start = forward(base, base_rotation, &locals, &offsets);
    let reach: f32 = offsets.iter().map(|o| o.length()).sum();
    let fk_target = |bytes: &mut Bytes, count: usize| {
        let turned: Vec<Quat> = (0..count).map(|_| bytes.rotation()).collect();
        forward(base, base_rotation, &turned, &offsets[..count])[count].position
    };
    let target_kind = match bytes.byte() % 6 {
        0 => TargetKind::Reachable,
        1 => TargetKind::Unreachable,
        2 => TargetKind::AtRoot,
        3 => TargetKind::OnChain,
        4 => TargetKind::Huge,
        _ => TargetKind::Raw,
    };
    let (target, two_bone_target) = match target_kind {
        TargetKind::Reachable => {
            let ccd = fk_target(&mut bytes, joints);
            let two = fk_target(&mut bytes, joints.min(2));
            (ccd, two)
        }
        TargetKind::Unreachable => {
            let far = base + bytes.direction() * reach * bytes.range(1.01, 100.0);
            (far, far)
        }
        TargetKind::AtRoot => (base, base),
        TargetKind::OnChain => {
            let on = start[bytes.byte() as usize % start.len()].position;
            (on, on)
        }
        TargetKind::Huge => {
            let huge = bytes.direction() * 1e7;
            (huge, huge)
        }
        TargetKind::Raw => {
            let raw = Vec3::new(bytes.raw(), bytes.raw(), bytes.raw());
            (raw, raw)
        }
    };
    let ccd = CcdSettings {
        iterations: bytes.byte() as u32 % 65,
        tolerance: if bytes.byte() % 2 == 0 {
            0.0
        } else {
            1e-3 * reach
        },
        max_step_angle: (bytes.byte() % 3 == 0).then(|| bytes.range(0.01, PI)),
        accelerate: bytes.byte() % 2 == 0,
    };
    let pole = (bytes.byte() % 2 == 0).then(|| base + bytes.direction() * reach);
    let mut problem = Problem {
        lengths: offsets.iter().map(|o| o.length()).collect(),
        joints: Vec::new(),
        constraints,
        target_kind,
        target,
        two_bone_target,
        ccd,
        pole,
        poisoned: target_kind == TargetKind::Raw && !target.is_finite(),
    };
    // Sometimes plant a NaN or an infinity in one input.
    let poison = bytes.byte();
    if poison % 8 == 0 {
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][poison as usize / 8 % 3];
        match bytes.byte() % 4 {
            0 => problem.target.x = bad,
            1 => start[0].position.y = bad,
            2 => {
                let index = bytes.byte() as usize % start.len();
                start[index].rotation.z = bad;
            }
            _ => {
                problem.constraints[0] = JointConstraint::new(
                    problem.constraints[0].rest,
                    JointLimit::hinge(Vec3::new(bad, 0.0, 1.0), -1.0, 1.0),
                )
            }
        }
        problem.poisoned = true;
    }
    problem.joints = start;
    problem
}

fn pose_bits(poses: &[JointPose]) -> Vec<u32> {
    poses
        .iter()
        .flat_map(|p| {
            p.position
                .to_array()
                .into_iter()
                .chain(p.rotation.to_array())
                .chain(p.parent_rotation.to_array())
        })
        .map(f32::to_bits)
        .collect()
}

/// Every output finite and normalised; every bone its length (to 1e-5
/// relative, plus the rounding of the positions themselves).
fn assert_sound(name: &str, poses: &[JointPose], lengths: &[f32]) {
    for (index, pose) in poses.iter().enumerate() {
        assert!(
            pose.position.is_finite() && pose.rotation.is_finite(),
            "{name}: joint {index} not finite: {pose:?}"
        );
        assert!(
            (pose.rotation.length() - 1.0).abs() < 1e-4,
            "{name}: joint {index} rotation not normalised: {}",
            pose.rotation.length()
        );
    }
    for (index, (pair, length)) in poses.windows(2).zip(lengths).enumerate() {
        let now = pair[0].position.distance(pair[1].position);
        let rounding = 4.0
            * f32::EPSILON
            * pair[0]
                .position
                .abs()
                .max(pair[1].position.abs())
                .max_element();
        assert!(
            (now - length).abs() <= 1e-5 * length + rounding,
            "{name}: bone {index} is {now}, was {length}"
        );
    }
}

/// Solves `problem` with both solvers (twice each, for determinism) and
/// checks every property; panics with what broke.
pub fn check(problem: &Problem) {
    let reach: f32 = problem.lengths.iter().sum();

    // Two-bone, on the first two bones.
    if problem.joints.len() >= 3 {
        let mut joints: [JointPose; 3] = problem.joints[..3].try_into().unwrap();
        let settings = TwoBoneSettings {
            pole: problem.pole,
            ..TwoBoneSettings::default()
        };
        let start = joints;
        let report = solve_two_bone(&mut joints, problem.two_bone_target, &settings);
        let mut again = start;
        solve_two_bone(&mut again, problem.two_bone_target, &settings);
        assert_eq!(
            pose_bits(&joints),
            pose_bits(&again),
            "two-bone is not deterministic"
        );
        let finite_input = problem.two_bone_target.is_finite()
            && problem.pole.is_none_or(Vec3::is_finite)
            && start.iter().all(|j| {
                j.position.is_finite() && j.rotation.is_finite() && j.parent_rotation.is_finite()
            });
        if finite_input {
            assert_sound("two-bone", &joints, &problem.lengths[..2]);
            // Where the end is, measured, not the solver's word for it.
            let two_reach = problem.lengths[0] + problem.lengths[1];
            let landed = measured_distance(joints[2].position, problem.two_bone_target);
            assert!(
                (report.error - landed).abs() <= 1e-5 * two_reach.max(landed),
                "two-bone reported {} but its end is {landed} from the target",
                report.error
            );
            if problem.target_kind == TargetKind::Reachable {
                assert!(
                    landed <= 1e-4 * two_reach,
                    "two-bone missed a reachable target by {landed} (reach {two_reach})"
                );
            }
        } else {
            assert!(
                report.non_finite_input,
                "two-bone did not report non-finite input"
            );
            assert_eq!(
                pose_bits(&joints),
                pose_bits(&start),
                "two-bone changed the pose despite non-finite input"
            );
        }
    }

    if problem.joints.len() >= 3 {
        check_two_bone_many(problem);
    }
    check_ccd_many(problem);
    check_aim(problem);

    // CCD on the whole chain.
    let mut solver = CcdSolver::default();
    let mut joints = problem.joints.clone();
    let before = joints.last().unwrap().position.distance(problem.target);
    let report = solver.solve(
        &mut joints,
        &problem.constraints,
        problem.target,
        &problem.ccd,
    );
    let mut again = problem.joints.clone();
    CcdSolver::default().solve(
        &mut again,
        &problem.constraints,
        problem.target,
        &problem.ccd,
    );
    assert_eq!(
        pose_bits(&joints),
        pose_bits(&again),
        "CCD is not deterministic"
    );
    if problem.poisoned {
        assert!(report.non_finite_input, "CCD did not report poisoned input");
        assert_eq!(
            pose_bits(&joints),
            pose_bits(&problem.joints),
            "CCD changed the pose despite non-finite input"
        );
        return;
    }
    assert_sound("CCD", &joints, &problem.lengths);
    // Never farther than it started (the start is inside the limits), and
    // where its end is, measured, is what it reports.
    let slack = 1e-5 * reach + 8.0 * f32::EPSILON * problem.target.abs().max_element();
    let landed = measured_distance(joints.last().unwrap().position, problem.target);
    assert!(
        (report.error - landed).abs() <= slack,
        "CCD reported {} but its end is {landed} from the target",
        report.error
    );
    assert!(
        landed <= before + slack,
        "CCD ended {landed} from the target, started {before}"
    );
    for (index, (joint, constraint)) in joints.iter().zip(&problem.constraints).enumerate() {
        let local = joint.local_rotation();
        let violation = constraint.violation(local);
        // Within a degree of a half-turn swing the swing-twist split is
        // ill-conditioned (the twist of a near-half-turn is rounding): there
        // the bound is looser, 2e-3 rad.
        let bound = match constraint.limit {
            JointLimit::SwingTwist { twist_axis, .. } => {
                let axis = twist_axis.normalize();
                let swung = (constraint.rest.inverse() * local) * axis;
                if swung.angle_between(axis) > PI - 0.02 {
                    2e-3
                } else {
                    1e-4
                }
            }
            _ => 1e-4,
        };
        assert!(
            violation <= bound,
            "CCD broke joint {index}'s limit by {violation} rad"
        );
    }
}

/// The batched two-bone solve against one call per chain, on the problem's
/// chain in every lane of a batch, each lane with other settings (none, a
/// hinge, soft reach, the target halfway, the pole dropped): every lane's
/// report says what the single solve's says, and its pose is as sound and
/// lands where the single solve lands.
fn check_two_bone_many(problem: &Problem) {
    let start: [JointPose; 3] = problem.joints[..3].try_into().unwrap();
    let two_reach = problem.lengths[0] + problem.lengths[1];
    let base = TwoBoneSettings {
        pole: problem.pole,
        ..TwoBoneSettings::default()
    };
    let root = start[0].position;
    let target = problem.two_bone_target;
    let variants = [
        (target, base),
        (
            target,
            TwoBoneSettings {
                hinge_axis: Some(start[1].rotation * Vec3::Z),
                ..base
            },
        ),
        (
            target,
            TwoBoneSettings {
                soft_reach: 0.1,
                ..base
            },
        ),
        (root + (target - root) * 0.5, base),
        (target, TwoBoneSettings { pole: None, ..base }),
    ];
    let mut chains: Vec<TwoBoneChain> = variants
        .iter()
        .map(|&(target, settings)| TwoBoneChain::new(start, target, settings))
        .collect();
    solve_two_bone_many(&mut chains);
    for (lane, chain) in chains.iter().enumerate() {
        let mut single = start;
        let report = solve_two_bone(&mut single, chain.target, &chain.settings);
        let name = format!("two-bone batch, lane {lane}");
        // On x86 the lanes round exactly as the single solve (glam's SSE2
        // order); elsewhere the checks below bound the difference.
        assert!(
            !cfg!(target_arch = "x86_64")
                || format!("{:?}", (report, single))
                    == format!("{:?}", (chain.report, chain.joints)),
            "{name}: not the single solve's result\n{:?}\n{:?}",
            (report, single),
            (chain.report, chain.joints)
        );
        let flags = |r: &bevy_ik_rig::solvers::TwoBoneReport| {
            (
                r.non_finite_input,
                r.zero_length_bone,
                r.target_at_root,
                r.out_of_reach,
            )
        };
        assert_eq!(
            flags(&chain.report),
            flags(&report),
            "{name}: report differs"
        );
        if report.non_finite_input {
            assert_eq!(
                pose_bits(&chain.joints),
                pose_bits(&start),
                "{name}: pose changed"
            );
            continue;
        }
        assert_sound(&name, &chain.joints, &problem.lengths[..2]);
        let end = chain.joints[2].position;
        let single_end = single[2].position;
        let rounding = 8.0 * f32::EPSILON * (single_end.abs().max_element() + two_reach);
        assert!(
            end.distance(single_end) <= 1e-4 * two_reach + rounding,
            "{name}: the end is {} from the single solve's (reach {two_reach})",
            end.distance(single_end)
        );
        assert!(
            (chain.report.error - report.error).abs() <= 1e-4 * two_reach + rounding,
            "{name}: error {} against {}",
            chain.report.error,
            report.error
        );
    }
}

/// The batched CCD solve against one solve per chain: the problem's chain
/// in several lanes of a batch, toward its target, the two-bone target, the
/// root and a point past its reach, as given and with its limits dropped
/// (so the lanes, not the one-by-one path, solve it): each lane's report
/// and pose are the single solve's (bit for bit on x86).
fn check_ccd_many(problem: &Problem) {
    let root = problem.joints[0].position;
    let reach: f32 = problem.lengths.iter().sum();
    let targets = [
        problem.target,
        problem.two_bone_target,
        root,
        root + (problem.target - root).normalize_or(Vec3::X) * 2.0 * reach,
    ];
    let free: Vec<JointConstraint> = problem
        .constraints
        .iter()
        .map(|c| JointConstraint::new(c.rest, JointLimit::Free))
        .collect();
    let mut cases = Vec::new();
    for target in targets {
        for constraints in [&problem.constraints, &free] {
            cases.push((problem.joints.clone(), constraints, target));
        }
    }
    let mut chains: Vec<CcdChain> = cases
        .iter_mut()
        .map(|(joints, constraints, target)| {
            CcdChain::new(joints, constraints, *target, problem.ccd)
        })
        .collect();
    solve_ccd_many(&mut chains, &mut CcdSolver::default());
    let reports: Vec<_> = chains.iter().map(|chain| chain.report).collect();
    drop(chains);
    for (lane, ((solved, constraints, target), report)) in cases.iter().zip(reports).enumerate() {
        let mut single = problem.joints.clone();
        let expected = CcdSolver::default().solve(&mut single, constraints, *target, &problem.ccd);
        let name = format!("CCD batch, lane {lane}");
        assert_eq!(report.non_finite_input, expected.non_finite_input, "{name}");
        if cfg!(target_arch = "x86_64") {
            assert_eq!(
                format!("{:?}", (report, solved)),
                format!("{:?}", (expected, &single)),
                "{name}: not the single solve's result"
            );
        } else if !expected.non_finite_input {
            assert_sound(&name, solved, &problem.lengths);
        }
    }
}

/// The aim solver on the whole chain (the effector aims), free and
/// clamped, with an eye off the joint: deterministic, finite, bones kept,
/// the clamp held, and on target when free; non-finite input leaves the
/// pose alone. The end joint alone aims the same, bit for bit, batched
/// ([`solve_aim_many`]) and one at a time.
fn check_aim(problem: &Problem) {
    let scale = problem.lengths.iter().copied().fold(0.0f32, f32::max);
    let axis = AimAxis {
        forward: Vec3::Z,
        up: Vec3::Y,
        offset: Vec3::new(0.03, 0.05, 0.02) * scale,
    };
    let finite_input = problem.target.is_finite()
        && problem.joints.iter().all(|j| {
            j.position.is_finite() && j.rotation.is_finite() && j.parent_rotation.is_finite()
        });
    for (clamp, max_step, up) in [
        (AimClamp::NONE, f32::INFINITY, None),
        (AimClamp::cone(1.0), f32::INFINITY, None),
        (AimClamp::NONE, 0.05, None),
        (AimClamp::NONE, f32::INFINITY, Some(Vec3::Y)),
        (AimClamp::cone(1.0), f32::INFINITY, Some(Vec3::Y)),
    ] {
        let settings = AimSettings {
            clamp,
            max_step,
            up,
        };
        check_aim_batched(problem, &axis, &settings);
        let mut joints = problem.joints.clone();
        let report = solve_aim(&mut joints, &axis, problem.target, &[], &settings, None);
        let mut again = problem.joints.clone();
        let report_again = solve_aim(&mut again, &axis, problem.target, &[], &settings, None);
        assert_eq!(
            pose_bits(&joints),
            pose_bits(&again),
            "aim is not deterministic"
        );
        assert_eq!(report.miss.to_bits(), report_again.miss.to_bits());
        if !finite_input {
            assert!(
                report.non_finite_input,
                "aim did not report non-finite input"
            );
            assert_eq!(
                pose_bits(&joints),
                pose_bits(&problem.joints),
                "aim changed the pose despite non-finite input"
            );
            continue;
        }
        assert_sound("aim", &joints, &problem.lengths);
        let end = problem.joints.len() - 1;
        let animated = problem.joints[end].rotation * Vec3::Z;
        let aimed = joints[end].rotation * Vec3::Z;
        let turned = animated.cross(aimed).length().atan2(animated.dot(aimed));
        if report.direction.is_some() {
            assert!(
                turned <= clamp.cone + 1e-3,
                "aim turned {turned} past the cone {}",
                clamp.cone
            );
            assert!(
                turned <= max_step + 1e-3,
                "aim turned {turned} past the step {max_step}"
            );
        }
        // The target's distance from the ray as posed, measured, not the
        // solver's word for it.
        let distance = problem.target.distance(joints[end].position);
        let missed = ray_miss(&joints[end], &axis, problem.target);
        if !report.target_at_eye && missed.is_finite() {
            assert!(
                (report.miss - missed).abs() <= 1e-4 * distance + 1e-5 * scale,
                "aim reported a miss of {} but its ray passes {missed} from the target",
                report.miss
            );
        }
        let free = clamp == AimClamp::NONE && max_step.is_infinite();
        if free && !report.clamped && !report.unreachable && !report.target_at_eye {
            assert!(
                missed <= 1e-4 * distance + 1e-5 * scale,
                "aim missed by {missed} at {distance} ({:?})",
                problem.target_kind
            );
        }
    }
}

/// The end joint of `problem` aimed alone, by [`solve_aim_many`] (in a
/// batch of itself and its copies) and by [`solve_aim`]: the same bits.
fn check_aim_batched(problem: &Problem, axis: &AimAxis, settings: &AimSettings) {
    let Some(&end) = problem.joints.last() else {
        return;
    };
    let mut one = [end];
    let report = solve_aim(&mut one, axis, problem.target, &[], settings, None);
    let mut many = [AimJoint::new(end, *axis, problem.target, *settings); 3];
    solve_aim_many(&mut many);
    for joint in &many {
        assert_eq!(
            pose_bits(&one),
            pose_bits(&[joint.joint]),
            "batched aim is not the one-joint aim"
        );
        assert_eq!(report.miss.to_bits(), joint.report.miss.to_bits());
        assert_eq!(
            report.direction.map(|d| d.to_array().map(f32::to_bits)),
            joint
                .report
                .direction
                .map(|d| d.to_array().map(f32::to_bits))
        );
        assert_eq!(
            (
                report.clamped,
                report.held,
                report.unreachable,
                report.target_at_eye
            ),
            (
                joint.report.clamped,
                joint.report.held,
                joint.report.unreachable,
                joint.report.target_at_eye
            )
        );
    }
}

/// The distance from `a` to `b`, also where its square overflows f32.
fn measured_distance(a: Vec3, b: Vec3) -> f32 {
    let offset = a - b;
    let largest = offset.abs().max_element();
    if largest == 0.0 || !largest.is_finite() {
        return largest;
    }
    largest * (offset / largest).length()
}

/// How far `target` is from the ray of `end` posed as it is: from its eye
/// (the joint plus the offset) along its forward axis (the eye itself for
/// a target behind it).
fn ray_miss(end: &JointPose, axis: &AimAxis, target: Vec3) -> f32 {
    let eye = end.position + end.rotation * axis.offset;
    let forward = (end.rotation * axis.forward).normalize();
    let to_target = target - eye;
    let along = to_target.dot(forward).max(0.0);
    (to_target - forward * along).length()
}
