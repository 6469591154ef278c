//! A golden-output test: a fixed scene with every kind of rig at once (two
//! walking mannequins, one planting its feet on hills with a two-bone and a
//! CCD arm, the other retargeted from it and planting too, and an
//! unanimated CCD tentacle chasing a moving target) run for 100 frames;
//! every bone's local rotation and translation must equal, bit for bit,
//! what `tests/golden/scene.txt` recorded.
//!
//! The file was recorded before the pose bookkeeping was shared by chains,
//! rigs and retargets (issue 15), so it holds that refactor, and any later
//! one, to "behaviour unchanged". A change meant to alter results re-records
//! it: `BLESS_GOLDEN=1 cargo test --test golden`, and says why in its commit.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootPlantingPlugin, FootPlantingState, HeightField, HeightFieldGround,
};
use bevy_ik_rig::mannequin::{Bone, MannequinBones, MannequinSpec};
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::{Retarget, RetargetState};
use common::*;
use std::fmt::Write as _;

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/scene.txt");

/// Marks the targets that move, in a circle of `radius` about `centre`.
#[derive(Component)]
struct Orbit {
    centre: Vec3,
    radius: f32,
}

fn orbit(mut targets: Query<(&Orbit, &mut Transform)>, mut frame: Local<u32>) {
    *frame += 1;
    let angle = *frame as f32 * 0.05;
    for (orbit, mut transform) in &mut targets {
        transform.translation =
            orbit.centre + orbit.radius * Vec3::new(angle.cos(), 0.5 * angle.sin(), angle.sin());
    }
}

fn walker(app: &mut App, spec: &MannequinSpec, at: Vec3) -> MannequinBones {
    let bones = walking_mannequin(app, spec, at);
    app.world_mut()
        .entity_mut(bones.root)
        .insert(spec.foot_planting());
    bones
}

/// Every named entity below `root`, as `prefix/name` with its local
/// transform's rotation and translation as bits.
fn record(app: &App, root: Entity, prefix: &str, out: &mut String) {
    let world = app.world();
    let mut stack = vec![root];
    let mut rows = Vec::new();
    while let Some(entity) = stack.pop() {
        if let (Some(name), Some(transform)) =
            (world.get::<Name>(entity), world.get::<Transform>(entity))
        {
            let r = transform.rotation.to_array().map(f32::to_bits);
            let t = transform.translation.to_array().map(f32::to_bits);
            rows.push(format!(
                "{prefix}/{name} r {:08x} {:08x} {:08x} {:08x} t {:08x} {:08x} {:08x}",
                r[0], r[1], r[2], r[3], t[0], t[1], t[2]
            ));
        }
        if let Some(children) = world.get::<Children>(entity) {
            stack.extend(children.iter());
        }
    }
    rows.sort();
    for row in rows {
        writeln!(out, "{row}").unwrap();
    }
}

#[test]
fn a_scene_of_every_rig_kind_matches_the_recorded_pose_bit_for_bit() {
    let mut app = headless_app_with(|app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
            .insert_resource(HeightField::new(|p| {
                0.08 * (1.7 * p.x).sin() + 0.05 * (1.3 * p.y).cos() + 0.04 * p.y
            }))
            .add_systems(Update, orbit);
    });
    let standard = MannequinSpec::standard();
    let a = walker(&mut app, &standard, Vec3::ZERO);
    let b = walker(&mut app, &MannequinSpec::stocky(), Vec3::new(1.5, 0.0, 0.0));
    app.world_mut()
        .entity_mut(b.root)
        .insert(Retarget::from(a.root));

    let hand_target = app
        .world_mut()
        .spawn((
            Transform::default(),
            Orbit {
                centre: Vec3::new(0.35, 1.0, 0.3),
                radius: 0.15,
            },
        ))
        .id();
    app.world_mut()
        .entity_mut(a.get(Bone::HandL))
        .insert(TwoBoneIk {
            target: IkTarget::Entity(hand_target),
            pole: Some(IkPole::Direction(-Vec3::Z)),
            ..default()
        });
    app.world_mut()
        .entity_mut(a.get(Bone::LowerArmR))
        .insert(IkJointLimit {
            limit: JointLimit::hinge(Vec3::X, -2.5, 0.0),
            rest: None,
        });
    app.world_mut()
        .entity_mut(a.get(Bone::HandR))
        .insert(CcdIk {
            target: IkTarget::Position(Vec3::new(-0.4, 1.1, 0.25)),
            chain_length: 3,
            ..default()
        });

    // An unanimated tentacle: IK must not build up on bones without curves.
    let tentacle_root = app
        .world_mut()
        .spawn((Transform::from_xyz(-1.5, 0.5, 0.0), Name::new("tentacle")))
        .id();
    let tentacle = spawn_bones(
        app.world_mut(),
        Some(tentacle_root),
        &[
            Vec3::ZERO,
            Vec3::Y * 0.2,
            Vec3::Y * 0.2,
            Vec3::Y * 0.2,
            Vec3::Y * 0.2,
            Vec3::Y * 0.2,
        ],
    );
    let tentacle_target = app
        .world_mut()
        .spawn((
            Transform::default(),
            Orbit {
                centre: Vec3::new(-1.3, 1.1, 0.1),
                radius: 0.3,
            },
        ))
        .id();
    app.world_mut().entity_mut(tentacle[5]).insert(CcdIk {
        target: IkTarget::Entity(tentacle_target),
        chain_length: 5,
        ..default()
    });

    for _ in 0..100 {
        app.update();
    }

    let mut pose = String::new();
    record(&app, a.root, "a", &mut pose);
    record(&app, b.root, "b", &mut pose);
    record(&app, tentacle_root, "tentacle", &mut pose);
    // The scene must be doing something: every chain solved, no problem
    // (but for a hand whose target swings a little past its arm's reach,
    // which is said, not a fault).
    for end in [a.get(Bone::HandL), a.get(Bone::HandR), tentacle[5]] {
        let state = app.world().get::<IkChainState>(end).unwrap();
        assert!(
            matches!(
                state.problem(),
                None | Some(IkProblem::TargetOutOfReach { .. })
            ),
            "{:?}",
            state.problem()
        );
        assert!(state.error().is_finite(), "chain at {end} never solved");
    }
    for root in [a.root, b.root] {
        let rig = app.world().get::<FootPlantingState>(root).unwrap();
        assert_eq!(rig.problem(), None);
        assert!(rig.legs().iter().all(|leg| leg.hit.is_some()));
    }
    let retarget = app.world().get::<RetargetState>(b.root).unwrap();
    assert_eq!(retarget.problem(), None);

    if std::env::var_os("BLESS_GOLDEN").is_some() {
        std::fs::write(GOLDEN, &pose).unwrap();
        println!("recorded {} bones into {GOLDEN}", pose.lines().count());
        return;
    }
    let golden = std::fs::read_to_string(GOLDEN).unwrap_or_else(|error| {
        panic!("{GOLDEN}: {error}; record it with BLESS_GOLDEN=1 cargo test --test golden")
    });
    let differing: Vec<_> = golden
        .lines()
        .zip(pose.lines())
        .filter(|(want, got)| want != got)
        .collect();
    println!(
        "{} bones compared, {} differ",
        pose.lines().count(),
        differing.len()
    );
    assert_eq!(
        golden.lines().count(),
        pose.lines().count(),
        "bone count differs"
    );
    assert!(
        differing.is_empty(),
        "differing bones (recorded, now): {differing:#?}"
    );
}
