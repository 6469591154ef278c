//! Property tests of the solvers (issue 7), over random chains and targets
//! decoded from random bytes (see `common/solver_check.rs` for what is
//! generated and what is checked). 256 cases per property by default;
//! `PROPTEST_CASES=100000 cargo test --release --test properties` for the
//! large run.

mod common;

use common::solver_check::{TargetKind, check, decode};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Any chain, any target: finite, normalised, bones kept, CCD never
    /// worse and within its limits, both solvers deterministic.
    #[test]
    fn solvers_keep_their_properties(bytes in prop::collection::vec(any::<u8>(), 0..1200)) {
        check(&decode(&bytes));
    }

    /// The same with the target forced reachable and nothing poisoned: the
    /// analytic solve lands within 1e-4 x reach (checked in `check`).
    #[test]
    fn two_bone_reaches_every_reachable_target(mut bytes in prop::collection::vec(any::<u8>(), 600..1200)) {
        let mut found = None;
        for _ in 0..bytes.len() {
            let problem = decode(&bytes);
            if problem.target_kind == TargetKind::Reachable && !problem.poisoned && problem.joints.len() >= 3 {
                found = Some(problem);
                break;
            }
            bytes.rotate_left(1);
        }
        prop_assume!(found.is_some());
        check(&found.unwrap());
    }
}

mod in_the_app {
    //! The same promises in the app, where the solvers meet scaled
    //! hierarchies and chains of both kinds on shared joints (issue 21):
    //! random arms under parents scaled non-uniformly or mirrored, joints
    //! with their own squash and stretch, and a random mix of `CcdIk` and
    //! `TwoBoneIk` chains over overlapping spans of one arm.
    use super::common::{
        Rng, global_translation, headless_app, largest_angle, local_rotations, spawn_bones,
    };
    use bevy::prelude::*;
    use bevy_ik_rig::prelude::*;
    use proptest::prelude::*;

    /// A random scale: uniform, non-uniform, or mirrored in one axis.
    fn random_scale(rng: &mut Rng) -> Vec3 {
        match rng.next_u64() % 4 {
            0 => Vec3::ONE,
            1 => Vec3::splat(rng.range(0.5, 2.0)),
            2 => Vec3::new(
                rng.range(0.5, 2.0),
                rng.range(0.5, 2.0),
                rng.range(0.5, 2.0),
            ),
            _ => Vec3::new(-1.0, 1.0, 1.0) * rng.range(0.7, 1.3),
        }
    }

    /// One random scene, checked: every `Transform` finite; the same pose
    /// frame after frame (no build-up); every chain, at full weight or
    /// blended with the pose, reports as its error how far its end really
    /// landed, and an aim how far its ray passes from its target; removing
    /// every chain gives the arm its pose back.
    fn check_scene(seed: u64) {
        let mut rng = Rng::new(seed);
        let mut app = headless_app();
        let parent_scale = random_scale(&mut rng);
        let holder = app
            .world_mut()
            .spawn(Transform::from_rotation(rng.rotation()).with_scale(parent_scale))
            .id();
        let joints = 4 + (rng.next_u64() % 3) as usize;
        let offsets: Vec<Vec3> = (0..joints)
            .map(|index| {
                if index == 0 {
                    Vec3::ZERO
                } else {
                    (Vec3::Y + 0.2 * rng.direction()) * rng.range(0.2, 0.4)
                }
            })
            .collect();
        let bones = spawn_bones(app.world_mut(), Some(holder), &offsets);
        for bone in &bones {
            if rng.next_u64().is_multiple_of(4) {
                let scale = random_scale(&mut rng);
                app.world_mut().get_mut::<Transform>(*bone).unwrap().scale = scale;
            }
        }
        let rest = local_rotations(&app, &bones);
        // A mix of chains on overlapping spans: (end, first joint).
        let mut spans: Vec<(usize, usize)> = Vec::new();
        let mut weights = Rng::new(seed ^ 0x05ee_d0fb_1e4d);
        for _ in 0..1 + rng.next_u64() % 3 {
            let end = 2 + (rng.next_u64() as usize) % (joints - 2);
            let target = Vec3::new(
                rng.range(-0.6, 0.6),
                rng.range(0.0, 0.9),
                rng.range(-0.6, 0.6),
            );
            let entity = bones[end];
            // Mostly full weight; else a blend, whose end lands between.
            // (From a stream of its own: each seed's scene is as before.)
            let weight = if weights.next_u64().is_multiple_of(3) {
                weights.range(0.2, 1.0)
            } else {
                1.0
            };
            if rng.next_u64().is_multiple_of(2) && app.world().get::<TwoBoneIk>(entity).is_none() {
                app.world_mut().entity_mut(entity).insert(TwoBoneIk {
                    target: IkTarget::Position(target),
                    weight,
                    ..default()
                });
                spans.push((end, end - 2));
            } else if app.world().get::<CcdIk>(entity).is_none() {
                let chain_length = 2 + (rng.next_u64() as usize) % (end - 1);
                app.world_mut().entity_mut(entity).insert(CcdIk {
                    target: IkTarget::Position(target),
                    chain_length,
                    iterations: 24,
                    weight,
                    ..default()
                });
                spans.push((end, end - chain_length));
            }
        }
        // Sometimes an `AimIk` too, on a joint no other chain ends on (from
        // a stream of its own: each seed's chains are as before).
        let mut aims = Rng::new(seed ^ 0x0a11_75e0);
        let aim = aims.next_u64().is_multiple_of(2).then(|| {
            let free: Vec<usize> = (0..joints)
                .filter(|j| spans.iter().all(|s| s.0 != *j))
                .collect();
            let joint = free[(aims.next_u64() as usize) % free.len()];
            let forward = aims.direction();
            let up = forward.any_orthonormal_vector();
            let target = Vec3::new(
                aims.range(-1.0, 1.0),
                aims.range(0.0, 1.5),
                aims.range(-1.0, 1.0),
            );
            let clamp = if aims.next_u64().is_multiple_of(2) {
                AimClamp::cone(aims.range(0.2, 2.5))
            } else {
                AimClamp::NONE
            };
            let ik = AimIk {
                target: IkTarget::Position(target),
                chain_length: 1 + (aims.next_u64() as usize) % (joint + 1).min(3),
                axis: AimAxis {
                    forward,
                    up,
                    offset: aims.direction() * aims.range(0.0, 0.1),
                },
                clamp,
                weight: if aims.next_u64().is_multiple_of(3) {
                    aims.range(0.2, 1.0)
                } else {
                    1.0
                },
                ..default()
            };
            app.world_mut().entity_mut(bones[joint]).insert(ik.clone());
            (joint, ik, target)
        });
        for _ in 0..3 {
            app.update();
        }
        let settled = local_rotations(&app, &bones);
        for _ in 0..20 {
            app.update();
        }
        let mut query = app.world_mut().query::<&Transform>();
        assert!(
            query.iter(app.world()).all(|t| t.is_finite()),
            "seed {seed}: a non-finite Transform"
        );
        let drift = largest_angle(&settled, &local_rotations(&app, &bones));
        assert!(drift < 1e-5, "seed {seed}: the pose drifted {drift} rad");
        // Every chain's error is where its end landed, also a chain that
        // another one moves after its solve (it says so in `problem()`).
        for &(end, _) in &spans {
            let entity = bones[end];
            let state = app.world().get::<IkChainState>(entity).unwrap();
            let target = match (
                app.world().get::<TwoBoneIk>(entity),
                app.world().get::<CcdIk>(entity),
            ) {
                (Some(ik), _) => ik.target,
                (_, Some(ik)) => ik.target,
                _ => unreachable!(),
            };
            let IkTarget::Position(target) = target else {
                unreachable!()
            };
            let landed = global_translation(&app, entity).distance(target);
            assert!(
                (state.error() - landed).abs() <= 1e-4,
                "seed {seed}: chain on joint {end} says error {} but landed {landed} off ({:?})",
                state.error(),
                state.problem()
            );
        }
        // An aim's error is the target's distance from its ray as written
        // (a non-uniform scale above or in it: not aimed, and said so).
        if let Some((joint, ik, target)) = aim {
            let state = app.world().get::<IkChainState>(bones[joint]).unwrap();
            if !matches!(state.problem(), Some(IkProblem::ScaledJoint(_))) {
                let pose = app.world().get::<GlobalTransform>(bones[joint]).unwrap();
                let rotation = pose.rotation();
                let eye = pose.translation() + rotation * ik.axis.offset;
                let ray = (rotation * ik.axis.forward).normalize();
                let offset = target - eye;
                let miss = (offset - ray * offset.dot(ray).max(0.0)).length();
                assert!(
                    (state.error() - miss).abs() <= 1e-4,
                    "seed {seed}: aim on joint {joint} says error {} but misses by {miss} ({:?})",
                    state.error(),
                    state.problem()
                );
            }
        }
        for &bone in &bones {
            app.world_mut()
                .entity_mut(bone)
                .remove::<(TwoBoneIk, CcdIk, AimIk)>();
        }
        app.update();
        let left = largest_angle(&rest, &local_rotations(&app, &bones));
        assert!(
            left < 1e-6,
            "seed {seed}: the arm was left bent by {left} rad"
        );
    }

    /// A seed the property found: a `TwoBoneIk` and a `CcdIk` on one
    /// entity, the CCD chain's joints over another chain's (whose root is
    /// scaled non-uniformly). The entity's one ledger held the two-bone
    /// chain's joints only, so the chain the CCD chain moved was not found
    /// moved and kept its solve's error (0.089) while its end landed 0.385
    /// off.
    #[test]
    fn a_chain_moved_by_a_ccd_chain_sharing_an_entity_says_so() {
        check_scene(11_275_698_592_365_721_701);
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            // Each case is a headless app run for 24 frames.
            cases: 24,
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn scaled_arms_and_mixed_chains_keep_their_promises(seed in any::<u64>()) {
            check_scene(seed);
        }
    }
}

mod planted_rigs {
    //! Foot planting's promises over random scenes: a walking mannequin,
    //! uniformly, non-uniformly or not scaled, on random ground (slopes,
    //! steps, bumps), at full or partial weight, with or without foot
    //! locking and a raised pelvis.
    use super::common::{
        Rng, global_translation, headless_app_with, next_rig_frame, walking_mannequin,
    };
    use bevy::prelude::*;
    use bevy_ik_rig::foot_planting::{
        FootLocking, FootPlantingPlugin, HeightField, HeightFieldGround,
    };
    use bevy_ik_rig::mannequin::{Bone, MannequinSpec};
    use bevy_ik_rig::prelude::*;
    use proptest::prelude::*;

    /// Random ground: a slope, a step and bumps, each at random.
    fn random_ground(rng: &mut Rng) -> HeightField {
        let (slope_x, slope_z) = (rng.range(-0.3, 0.3), rng.range(-0.3, 0.3));
        let (step_at, step) = (rng.range(-0.4, 0.4), rng.range(-0.15, 0.15));
        let (bump, wave) = (rng.range(0.0, 0.08), rng.range(2.0, 9.0));
        let base = rng.range(-0.1, 0.1);
        HeightField::new(move |p: Vec2| {
            let step_height = if p.x > step_at { step } else { 0.0 };
            base + slope_x * p.x
                + slope_z * p.y
                + step_height
                + bump * (wave * p.x).sin() * (wave * p.y).cos()
        })
    }

    /// One random scene, 60 frames, checked: every `Transform` finite;
    /// every leg's reported error is where its ankle really is; no problem
    /// but the scale's own, named, where the armature is not uniform, and
    /// in a third of the scenes, which put a chain on a foot (a kick),
    /// the kick's.
    fn check_rig(seed: u64) {
        let mut rng = Rng::new(seed);
        let armature_scale = match rng.next_u64() % 4 {
            0 => Vec3::ONE,
            1 => Vec3::splat(rng.range(0.5, 2.0)),
            2 => Vec3::new(
                rng.range(0.8, 1.25),
                rng.range(0.8, 1.25),
                rng.range(0.8, 1.25),
            ),
            _ => Vec3::new(-1.0, 1.0, 1.0),
        };
        let ground = random_ground(&mut rng);
        let mut app = headless_app_with(|app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(ground);
        });
        let spec = MannequinSpec {
            armature: Transform::from_scale(armature_scale),
            ..MannequinSpec::standard()
        };
        let at = Vec3::new(rng.range(-0.5, 0.5), 0.0, rng.range(-0.5, 0.5));
        let mannequin = walking_mannequin(&mut app, &spec, at);
        // (The mannequin under its armature is as tall as without.)
        let mut rig = spec.foot_planting();
        if rng.next_u64().is_multiple_of(2) {
            rig.weight = rng.range(0.1, 1.0);
        }
        rig.raise_pelvis = rng.next_u64().is_multiple_of(2);
        if rng.next_u64().is_multiple_of(2) {
            rig.locking = FootLocking::on(spec.leg_length());
        }
        app.world_mut().entity_mut(mannequin.root).insert(rig);
        // Sometimes a chain on a leg as well (a kick), which moves it after
        // it was planted: its own random numbers, so every seed's scene is
        // otherwise as before.
        let mut kick_rng = Rng::new(seed ^ 0x6b69_636b);
        let kicked = kick_rng.next_u64().is_multiple_of(3);
        if kicked {
            let foot = if kick_rng.next_u64().is_multiple_of(2) {
                Bone::FootL
            } else {
                Bone::FootR
            };
            let target = at
                + Vec3::new(
                    kick_rng.range(-0.3, 0.3),
                    kick_rng.range(0.1, 0.6),
                    kick_rng.range(0.1, 0.5),
                );
            let weight = kick_rng.range(0.2, 1.0);
            let target = IkTarget::Position(target);
            let mut entity = app.world_mut().entity_mut(mannequin.get(foot));
            if kick_rng.next_u64().is_multiple_of(2) {
                entity.insert(TwoBoneIk {
                    target,
                    weight,
                    ..default()
                });
            } else {
                entity.insert(CcdIk {
                    target,
                    chain_length: 2,
                    weight,
                    ..default()
                });
            }
        }
        let (mut worst_report, mut on_ground) = (0.0f32, 0);
        for frame in 0..60 {
            // The character turns and walks a little, as a game moves it.
            let mut root = app
                .world_mut()
                .get_mut::<Transform>(mannequin.root)
                .unwrap();
            root.translation.z += 0.01;
            root.rotate_y(0.01);
            let state = next_rig_frame(&mut app, mannequin.root);
            let problem = state.problem();
            assert!(
                matches!(problem, None | Some(IkProblem::ScaledJoint(_)))
                    || (kicked && matches!(problem, Some(IkProblem::LegMovedByChain { .. }))),
                "seed {seed}, frame {frame}: {problem:?}"
            );
            let ankles: Vec<Entity> = state.bones().skip(3).step_by(3).collect();
            let legs = state.legs().to_vec();
            for (leg, &ankle) in legs.iter().zip(&ankles) {
                let landed = global_translation(&app, ankle).distance(leg.ankle_target);
                let off = (landed - leg.error).abs();
                worst_report = worst_report.max(off);
                on_ground += usize::from(leg.hit.is_some() && leg.stance > 0.5);
                assert!(
                    off < 1e-4,
                    "seed {seed}, frame {frame}: a leg says {} but its ankle is {landed} from its target (scale {armature_scale}, {problem:?})",
                    leg.error
                );
            }
        }
        // (The scene is one where feet meet the ground; under a stretched
        // armature the walk itself may lift them, so not there.)
        let uniform = armature_scale.abs().max_element() == armature_scale.abs().min_element();
        assert!(
            !uniform || on_ground > 20,
            "seed {seed}: {on_ground} leg-frames stood on the ground"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            // Each case is a headless app run for 60 frames.
            cases: 8,
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn random_rigs_on_random_ground_report_where_their_feet_land(seed in any::<u64>()) {
            check_rig(seed);
        }
    }
}
