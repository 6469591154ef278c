//! Retargeting (issue 4): the project's own pair, and the KayKit mannequin's
//! walk on the GDQuest mannequin when `../shared/assets` is there.

mod common;

use bevy::animation::{AnimationClip, AnimationPlayer, graph::AnimationGraph};
use bevy::prelude::*;
use bevy_ik_rig::mannequin::{MannequinBones, MannequinSpec, spawn_mannequin};
use bevy_ik_rig::retarget::{
    BakeError, HumanoidBone, HumanoidMap, RecordLength, Retarget, RetargetRecorder, RetargetState,
    direction_child,
};
use common::*;

/// The limb segments checked: each bone to its limb child.
const LIMBS: [HumanoidBone; 8] = [
    HumanoidBone::UpperLegL,
    HumanoidBone::LowerLegL,
    HumanoidBone::UpperLegR,
    HumanoidBone::LowerLegR,
    HumanoidBone::UpperArmL,
    HumanoidBone::LowerArmL,
    HumanoidBone::UpperArmR,
    HumanoidBone::LowerArmR,
];

/// The worst angle (degrees) between the source's and the target's limb
/// directions, each in its own character's model space.
fn worst_limb_angle(app: &App, source_root: Entity, target_root: Entity) -> f32 {
    let state = app
        .world()
        .get::<RetargetState>(target_root)
        .expect("a retarget");
    let (source_bones, target_bones) = state.bones().expect("resolved");
    let (source, target) = state.skeletons().unwrap();
    let direction =
        |root: Entity, bones: &[Entity], skeleton: &bevy_ik_rig::retarget::Skeleton, bone| {
            let root = app
                .world()
                .get::<GlobalTransform>(root)
                .unwrap()
                .compute_transform()
                .rotation;
            let at = |b: HumanoidBone| {
                app.world()
                    .get::<GlobalTransform>(bones[skeleton.bone(b).unwrap()])
                    .unwrap()
                    .translation()
            };
            (root.inverse() * (at(direction_child(bone).unwrap()) - at(bone))).normalize()
        };
    LIMBS
        .iter()
        .map(|bone| {
            direction(source_root, source_bones, source, *bone)
                .angle_between(direction(target_root, target_bones, target, *bone))
                .to_degrees()
        })
        .fold(0.0, f32::max)
}

/// How far apart two mannequins' humanoid bones are, the worst of them:
/// the angle between their local rotations (radians; not `angle_between`,
/// whose `acos` cannot tell angles below about 1e-3 apart) or the distance
/// between their local translations (metres).
fn bones_apart(app: &App, a: &MannequinBones, b: &MannequinBones) -> f32 {
    let bones = HumanoidBone::ALL.map(|bone| [a, b].map(|mannequin| mannequin.get(bone)));
    transforms_apart(app, &bones)
}

/// [`bones_apart`] for pairs of bones given as entities.
fn transforms_apart(app: &App, pairs: &[[Entity; 2]]) -> f32 {
    pairs
        .iter()
        .map(|pair| {
            let [a, b] = pair.map(|bone| *app.world().get::<Transform>(bone).unwrap());
            bevy_ik_rig::solvers::rotation_angle_between(a.rotation, b.rotation)
                .max(a.translation.distance(b.translation))
        })
        .fold(0.0f32, f32::max)
}

/// A stocky mannequin 1.5 m along +X, retargeted from `source`.
fn stocky_following(app: &mut App, source: Entity) -> MannequinBones {
    let target = spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::stocky(),
        Transform::from_xyz(1.5, 0.0, 0.0),
        &[],
    );
    app.world_mut()
        .entity_mut(target.root)
        .insert(Retarget::from(source));
    target
}

/// The project's own pair in `app`: the standard mannequin as the source at
/// the origin (walking when `walk`), the stocky one at `target_at` following
/// it through a [`Retarget`] shaped by `configure`.
fn own_pair(
    app: &mut App,
    target_at: Transform,
    walk: bool,
    configure: impl FnOnce(&mut Retarget),
) -> (MannequinBones, MannequinBones) {
    own_pair_with(app, target_at, walk, configure, |_, _, _| {})
}

/// [`own_pair`], with `furnish` run on the source and the target before
/// the retarget is added (a prop put in a hand, as in a character's file).
fn own_pair_with(
    app: &mut App,
    target_at: Transform,
    walk: bool,
    configure: impl FnOnce(&mut Retarget),
    furnish: impl FnOnce(&mut App, &MannequinBones, &MannequinBones),
) -> (MannequinBones, MannequinBones) {
    let (standard, stocky) = (MannequinSpec::standard(), MannequinSpec::stocky());
    let clips = if walk {
        vec![standard.sample_walk(48)]
    } else {
        Vec::new()
    };
    let source = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &clips);
    let target = spawn_mannequin(app.world_mut(), &stocky, target_at, &[]);
    furnish(app, &source, &target);
    let mut retarget = Retarget::from(source.root);
    configure(&mut retarget);
    // The rest poses are taken as the retarget is added, before the walk starts.
    app.world_mut().entity_mut(target.root).insert(retarget);
    if walk {
        app.world_mut()
            .get_mut::<AnimationPlayer>(source.root)
            .unwrap()
            .play(source.clips[0])
            .repeat();
    }
    (source, target)
}

/// [`own_pair`] walking, the target 1 m along +X with a prop (`prop`, at
/// the hand's origin) in its right hand before the retarget reads it, as
/// in a character's file; returns the prop too.
fn own_pair_with_a_prop(
    app: &mut App,
    prop: impl Bundle,
) -> (MannequinBones, MannequinBones, Entity) {
    let mut spawned = Entity::PLACEHOLDER;
    let (source, target) = own_pair_with(
        app,
        Transform::from_xyz(1.0, 0.0, 0.0),
        true,
        |_| {},
        |app, _, target| {
            let hand = target.get(HumanoidBone::HandR);
            spawned = app
                .world_mut()
                .spawn((prop, Transform::default(), ChildOf(hand)))
                .id();
        },
    );
    (source, target, spawned)
}

/// [`own_pair`] with a prop named `Sword` in the source's right hand
/// before the retarget reads it; returns the sword too.
fn own_pair_with_a_source_sword(
    app: &mut App,
    walk: bool,
) -> (MannequinBones, MannequinBones, Entity) {
    let mut sword = Entity::PLACEHOLDER;
    let (source, target) = own_pair_with(
        app,
        Transform::from_xyz(1.0, 0.0, 0.0),
        walk,
        |_| {},
        |app, source, _| {
            let hand = source.get(HumanoidBone::HandR);
            sword = app
                .world_mut()
                .spawn((Name::new("Sword"), Transform::default(), ChildOf(hand)))
                .id();
        },
    );
    (source, target, sword)
}

#[test]
fn own_pair_walk_transfers_limb_directions() {
    let mut app = headless_app();
    let (source, target) = own_pair(
        &mut app,
        Transform::from_xyz(1.0, 0.0, 0.0).with_rotation(Quat::from_rotation_y(0.7)),
        true,
        |_| {},
    );
    let mut worst = 0.0f32;
    for _ in 0..120 {
        app.update();
        assert_all_transforms_finite(&mut app);
        worst = worst.max(worst_limb_angle(&app, source.root, target.root));
    }
    println!(
        "own pair (standard -> stocky), 120 walk frames: worst limb direction error {worst:.4} deg"
    );
    assert!(worst < 2.0, "limb directions differ by {worst} deg");
    // The target did move.
    let thigh = target.get(HumanoidBone::UpperLegL);
    assert_ne!(
        app.world().get::<Transform>(thigh).unwrap().rotation,
        Quat::IDENTITY
    );
}

/// Adds `third`'s retarget from `third_source` and then `second`'s from
/// `first` (the last in line first, so that query order alone would play
/// it first), and starts `first`'s walk.
fn retarget_in_a_line(
    app: &mut App,
    [first, second, third]: [&MannequinBones; 3],
    third_source: Entity,
) {
    app.world_mut()
        .entity_mut(third.root)
        .insert(Retarget::from(third_source));
    app.world_mut()
        .entity_mut(second.root)
        .insert(Retarget::from(first.root));
    app.world_mut()
        .get_mut::<AnimationPlayer>(first.root)
        .unwrap()
        .play(first.clips[0])
        .repeat();
}

/// A character retargeted from one that is itself retargeted plays what
/// that retarget wrote in the same frame (before, it played its source's
/// pose from before the retarget: the rest pose, with no problem said),
/// whatever order the retargets were added in.
#[test]
fn a_retargeted_character_can_be_a_source() {
    let mut app = headless_app();
    let (standard, stocky) = (MannequinSpec::standard(), MannequinSpec::stocky());
    let walk = [standard.sample_walk(48)];
    let first = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &walk);
    let at = |x: f32| Transform::from_xyz(x, 0.0, 0.0);
    let second = spawn_mannequin(app.world_mut(), &stocky, at(1.0), &[]);
    let third = spawn_mannequin(app.world_mut(), &standard, at(2.0), &[]);
    retarget_in_a_line(&mut app, [&first, &second, &third], second.root);
    let (mut worst, mut swing) = (0.0f32, 0.0f32);
    let thigh = third.get(HumanoidBone::UpperLegL);
    for _ in 0..60 {
        app.update();
        worst = worst.max(worst_limb_angle(&app, second.root, third.root));
        let rotation = app.world().get::<Transform>(thigh).unwrap().rotation;
        swing = swing.max(rotation.angle_between(Quat::IDENTITY));
    }
    println!("retarget of a retarget, 60 walk frames: worst limb direction error {worst:.4} deg");
    assert!(worst < 2.0, "limb directions differ by {worst} deg");
    assert!(swing > 0.2, "the third walks: its thigh swings {swing} rad");
}

/// A retarget whose source is a retargeted character named by another of
/// its entities than the one holding its `Retarget` (its armature node
/// below, or a parent holding it above) plays what that retarget wrote the
/// same frame, the frame it is named included. (Before, the two were
/// ordered by that exact entity only: the later one could play first and
/// copy the rest pose, with no problem said. Then by the first bone read,
/// which under a parent holding a camera beside the character was the
/// camera.)
#[test]
fn a_retarget_of_a_retarget_named_by_another_entity_plays_after_it() {
    // (How it is named: 0 a parent holding it, 1 its armature node, 2 a
    // named parent holding it and, before it, a named node: a camera.)
    let cases = [
        ("a parent holding it", 0),
        ("its armature node", 1),
        ("a named parent holding it beside a camera", 2),
    ];
    for (how, by) in cases {
        let mut app = headless_app();
        let standard = MannequinSpec::standard();
        let stocky = MannequinSpec {
            // (An armature node that turns nothing: the limbs are compared
            // in the roots' frames.)
            armature: Transform::from_xyz(0.0, 0.01, 0.0),
            ..MannequinSpec::stocky()
        };
        let walk = [standard.sample_walk(48)];
        let first = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &walk);
        let at = |x: f32| Transform::from_xyz(x, 0.0, 0.0);
        let second = spawn_mannequin(app.world_mut(), &stocky, at(1.0), &[]);
        let third = spawn_mannequin(app.world_mut(), &standard, at(2.0), &[]);
        let named = if by == 1 {
            app.world()
                .get::<ChildOf>(second.get(HumanoidBone::Hips))
                .unwrap()
                .parent()
        } else {
            let holder = app.world_mut().spawn(Transform::default()).id();
            if by == 2 {
                app.world_mut()
                    .entity_mut(holder)
                    .insert(Name::new("Party"));
                app.world_mut()
                    .spawn((Name::new("Camera"), Transform::default(), ChildOf(holder)));
            }
            app.world_mut()
                .entity_mut(second.root)
                .insert(ChildOf(holder));
            holder
        };
        assert_ne!(named, second.root);
        // The third plays the walker itself at first.
        retarget_in_a_line(&mut app, [&first, &second, &third], first.root);
        for _ in 0..10 {
            app.update();
        }
        // Then the retargeted character, from the frame it is named (the
        // new source not read yet) on.
        app.world_mut()
            .get_mut::<Retarget>(third.root)
            .unwrap()
            .source = named;
        let mut worst = 0.0f32;
        for _ in 0..40 {
            app.update();
            let state = app.world().get::<RetargetState>(third.root).unwrap();
            assert_eq!(state.problem(), None, "{how}");
            worst = worst.max(worst_limb_angle(&app, second.root, third.root));
        }
        println!("source named by {how}: worst limb direction error {worst:.4} deg");
        assert!(worst < 2.0, "{how}: limb directions differ by {worst} deg");
    }
}

/// A retarget given another source (its `source` edited, or a new
/// `Retarget` inserted over the old) plays the new source the same frame
/// (before, it kept playing the character it first read, with no
/// problem: the resolved sides were kept whatever the component said).
#[test]
fn a_retarget_given_another_source_plays_it() {
    let mut app = headless_app();
    let standard = MannequinSpec::standard();
    let walker = walking_mannequin(&mut app, &standard, Vec3::ZERO);
    let at = |x: f32| Transform::from_xyz(x, 0.0, 0.0);
    let standing = spawn_mannequin(app.world_mut(), &standard, at(1.0), &[]);
    let target = spawn_mannequin(app.world_mut(), &standard, at(2.0), &[]);
    // A twin that follows the walker throughout.
    let twin = spawn_mannequin(app.world_mut(), &standard, at(3.0), &[]);
    for retarget in [target.root, twin.root] {
        app.world_mut()
            .entity_mut(retarget)
            .insert(Retarget::from(walker.root));
    }
    // How far the target's bones are from the twin's (radians or metres).
    let off_twin = |app: &App| bones_apart(app, &target, &twin);
    // The target's worst limb rotation away from the standing source's.
    let off_standing = |app: &App| {
        LIMBS
            .iter()
            .map(|&bone| {
                let local = |mannequin: &bevy_ik_rig::mannequin::MannequinBones| {
                    app.world()
                        .get::<Transform>(mannequin.get(bone))
                        .unwrap()
                        .rotation
                };
                local(&target).angle_between(local(&standing))
            })
            .fold(0.0f32, f32::max)
    };
    for _ in 0..20 {
        app.update();
    }
    assert!(off_standing(&app) > 0.2, "the target walks");
    type Switch = fn(&mut App, Entity, Entity);
    let switches: [(&str, Switch); 2] = [
        ("source edited", |app, target, source| {
            app.world_mut().get_mut::<Retarget>(target).unwrap().source = source;
        }),
        ("a new Retarget inserted", |app, target, source| {
            app.world_mut()
                .entity_mut(target)
                .insert(Retarget::from(source));
        }),
    ];
    for (how, switch) in switches {
        switch(&mut app, target.root, standing.root);
        app.update();
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(state.problem(), None, "{how}");
        assert!(off_standing(&app) < 1e-3, "{how}: {}", off_standing(&app));
        // And back to the walker.
        switch(&mut app, target.root, walker.root);
        for _ in 0..5 {
            app.update();
        }
        assert!(off_standing(&app) > 0.2, "{how}: the target walks again");
        // As the twin does: the walker's rest is the one read first, not
        // its pose when it was read again, mid-stride (before: a bone
        // 0.59 rad off the twin's, no problem).
        assert!(
            off_twin(&app) < 1e-4,
            "{how}: {} off the twin",
            off_twin(&app)
        );
    }
}

/// A source map that does not fit the source's skeleton says so: one
/// that names a bone the skeleton does not have (a map made for another
/// rig's names), and one with no bones at all (before, the first left
/// that humanoid bone unmapped with no problem, and the second panicked
/// indexing its empty list).
#[test]
fn a_map_that_does_not_fit_the_skeleton_is_reported() {
    use bevy_ik_rig::prelude::IkProblem;
    use bevy_ik_rig::retarget::HumanoidMap;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = headless_app();
    let standard = MannequinSpec::standard();
    let names: Vec<String> = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &[])
        .bones
        .iter()
        .map(|bone| app.world().get::<Name>(*bone).unwrap().to_string())
        .collect();
    let mut misnamed = HumanoidMap::match_names(names.iter().map(String::as_str));
    assert_eq!(misnamed.check(), Ok(()));
    misnamed.bones[HumanoidBone::UpperLegL.index()] = Some("NoSuchThigh".into());
    for (what, map, says) in [
        ("a bone it does not have", misnamed, "NoSuchThigh"),
        ("no bones", HumanoidMap::default(), "no bone found for"),
    ] {
        let mut app = headless_app();
        let (_, target) = own_pair(
            &mut app,
            Transform::from_xyz(1.0, 0.0, 0.0),
            true,
            |retarget| {
                retarget.source_map = Some(map);
            },
        );
        let warnings = run(what, &mut app, 3);
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(state.problem(), Some(IkProblem::NotHumanoid), "{what}");
        let error = state.map_error().unwrap_or_default();
        assert!(error.contains(says), "{what}: {error}");
        assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");

        // Its source gone: the map's error goes with the problem it told
        // of (before, it stayed beside `SourceMissing`, and the panel
        // showed it first).
        let source = app.world().get::<Retarget>(target.root).unwrap().source;
        app.world_mut().despawn(source);
        run(what, &mut app, 2);
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(
            state.problem(),
            Some(IkProblem::SourceMissing(source)),
            "{what}"
        );
        assert_eq!(state.map_error(), None, "{what}");
        // Turned off, nothing is wrong (as with a chain that is off).
        app.world_mut()
            .get_mut::<Retarget>(target.root)
            .unwrap()
            .enabled = false;
        run(what, &mut app, 2);
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(state.problem(), None, "{what}");
    }
}

/// A prop in the target's hand that the game moves itself (a sword it
/// swings) keeps the game's pose: a retarget writes the humanoid bones,
/// the bones carried with a limb's end and the bones between them, not a
/// leaf the map does not name (before, it wrote every node under the
/// target back to its rest each frame, and the swing was lost).
#[test]
fn a_prop_the_game_moves_in_a_retargeted_hand_keeps_its_pose() {
    #[derive(Component)]
    struct Swung;
    let swing = Quat::from_rotation_x(1.0);
    let mut app = headless_app_with(|app| {
        app.add_systems(
            Update,
            move |mut swords: Query<&mut Transform, With<Swung>>| {
                for mut sword in &mut swords {
                    sword.rotation = swing;
                }
            },
        );
    });
    // The prop is in the hand before the retarget reads the skeleton, as
    // in a character's file.
    let (source, target, sword) = own_pair_with_a_prop(&mut app, (Name::new("Sword"), Swung));
    for _ in 0..10 {
        app.update();
    }
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), None);
    let rotation = app.world().get::<Transform>(sword).unwrap().rotation;
    assert!(rotation.angle_between(swing) < 1e-6, "{rotation:?}");
    // The limbs are still retargeted.
    assert!(worst_limb_angle(&app, source.root, target.root) < 2.0);
}

/// Worst difference between the target's and the scaled source's foot
/// heights, each measured above the lowest its foot gets in the run (so
/// each rig's own ankle height drops out). `heights[frame][side]` holds
/// `(source, target)` model-space heights.
fn worst_foot_height(heights: &[[(f32, f32); 2]], scale: f32) -> f32 {
    let lowest = |side: usize, pick: fn(&(f32, f32)) -> f32| {
        heights
            .iter()
            .map(|frame| pick(&frame[side]))
            .fold(f32::INFINITY, f32::min)
    };
    let mut worst = 0.0f32;
    for frame in heights {
        for (side, (source, target)) in frame.iter().enumerate() {
            let source = source - lowest(side, |h| h.0);
            let target = target - lowest(side, |h| h.1);
            worst = worst.max((target - source * scale).abs());
        }
    }
    worst
}

/// Height of `bone` in `root`'s frame.
fn model_height(app: &App, root: Entity, bone: Entity) -> f32 {
    let root = app.world().get::<GlobalTransform>(root).unwrap().affine();
    let at = app
        .world()
        .get::<GlobalTransform>(bone)
        .unwrap()
        .translation();
    root.inverse().transform_point3(at).y
}

/// The worst foot height off the scaled source's over a walk of the own
/// pair, with the contact pass on or off; `twist`: the target with a bone
/// between each shin and its foot (a twist segment, as Rigify's and many
/// exporters' legs have, turned about the shin: the foot's parent's turn
/// is not the shin's).
fn foot_contact_worst(contact: bool, twist: bool) -> (f32, Vec<[Quat; 2]>) {
    let (heights, _, feet) = foot_contact_run(contact, twist, Vec3::ONE);
    (heights, feet)
}

/// [`foot_contact_worst`] with the hips' motion scaled by `root_motion`
/// (`TransferSettings::root_motion_scale`); also the worst difference
/// between the target's and the scaled source's stride (the feet's
/// distance apart along the walk, model space).
fn foot_contact_run(contact: bool, twist: bool, root_motion: Vec3) -> (f32, f32, Vec<[Quat; 2]>) {
    let mut app = headless_app();
    let (source, target) = own_pair_with(
        &mut app,
        Transform::from_xyz(1.0, 0.0, 0.0),
        true,
        |retarget| {
            retarget.settings.foot_contact = contact;
            retarget.settings.root_motion_scale = root_motion;
        },
        |app, _, target| {
            if !twist {
                return;
            }
            let legs = [
                (HumanoidBone::LowerLegL, HumanoidBone::FootL, "Twist.L"),
                (HumanoidBone::LowerLegR, HumanoidBone::FootR, "Twist.R"),
            ];
            for (shin, foot, name) in legs {
                // Turned about the shin, the foot turned back under it:
                // the rest pose is the same.
                let turn = Transform::from_rotation(Quat::from_rotation_y(0.7));
                let twist = app
                    .world_mut()
                    .spawn((Name::new(name), turn, ChildOf(target.get(shin))))
                    .id();
                let mut foot = app.world_mut().entity_mut(target.get(foot));
                let local = *foot.get::<Transform>().unwrap();
                let under = Transform::from_matrix(turn.to_matrix().inverse() * local.to_matrix());
                foot.insert((under, ChildOf(twist)));
            }
        },
    );
    let (mut heights, mut feet, mut strides) = (Vec::new(), Vec::new(), Vec::new());
    let stride = |app: &App, mannequin: &MannequinBones| {
        let root = app
            .world()
            .get::<GlobalTransform>(mannequin.root)
            .unwrap()
            .affine();
        let [left, right] = [HumanoidBone::FootL, HumanoidBone::FootR].map(|foot| {
            let at = app
                .world()
                .get::<GlobalTransform>(mannequin.get(foot))
                .unwrap()
                .translation();
            root.inverse().transform_point3(at).z
        });
        left - right
    };
    for _ in 0..120 {
        app.update();
        assert_all_transforms_finite(&mut app);
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(state.problem(), None, "{:?}", state.map_error());
        feet.push([HumanoidBone::FootL, HumanoidBone::FootR].map(|foot| {
            let world = app
                .world()
                .get::<GlobalTransform>(target.get(foot))
                .unwrap();
            world.compute_transform().rotation
        }));
        heights.push([HumanoidBone::FootL, HumanoidBone::FootR].map(|foot| {
            (
                model_height(&app, source.root, source.get(foot)),
                model_height(&app, target.root, target.get(foot)),
            )
        }));
        strides.push((stride(&app, &source), stride(&app, &target)));
    }
    let scale = retarget_scale(&app, target.root);
    let stride_off = strides
        .iter()
        .map(|(source, target)| (target - source * scale).abs())
        .fold(0.0f32, f32::max);
    (worst_foot_height(&heights, scale), stride_off, feet)
}

/// The contact pass with the hips' motion scaled (no bob: `(1, 0, 1)`; in
/// place: `(0, 1, 0)`): the feet still lift and stride as the scaled
/// source's, the hips alone moving otherwise. Before, the feet's offsets
/// were scaled alike: without the bob the feet never lifted (the heights
/// 4 cm off), in place they stood under the thighs (no stride), no
/// problem said.
#[test]
fn contact_pass_keeps_the_steps_with_the_hips_motion_scaled() {
    let tolerance = 0.01 * MannequinSpec::stocky().height() / 1.8;
    for root_motion in [Vec3::new(1.0, 0.0, 1.0), Vec3::new(0.0, 1.0, 0.0)] {
        let (heights, stride, _) = foot_contact_run(true, false, root_motion);
        println!(
            "root motion {root_motion}: feet heights {heights:.5} m off, stride {stride:.5} m off"
        );
        assert!(
            heights < tolerance && stride < tolerance,
            "{root_motion}: {heights}, {stride}"
        );
    }
}

#[test]
fn contact_pass_puts_feet_at_the_scaled_source_feet() {
    let stocky = MannequinSpec::stocky();
    let ((with, _), (without, _)) = (
        foot_contact_worst(true, false),
        foot_contact_worst(false, false),
    );
    let tolerance = 0.01 * stocky.height() / 1.8;
    println!(
        "own pair foot heights vs scaled source: contact pass on worst {with:.5} m, off {without:.5} m (tolerance {tolerance:.4} m)"
    );
    assert!(with < tolerance);
}

/// The contact pass on a target with a twist bone between each shin and
/// its foot: the feet at the scaled source's as without it. (Before, such
/// a leg was skipped in silence: its feet at the plain transfer's heights,
/// 8.3 mm off, `problem()` None.)
#[test]
fn contact_pass_reaches_through_a_twist_bone() {
    let stocky = MannequinSpec::stocky();
    let ((with, feet), (without, _)) = (
        foot_contact_worst(true, true),
        foot_contact_worst(false, true),
    );
    let (_, plain_feet) = foot_contact_worst(true, false);
    // The feet turned as without the twist bones (their rotations are
    // posed from the twist's, not the shin's).
    let turned = feet
        .iter()
        .zip(&plain_feet)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(a, b)| a.angle_between(*b)))
        .fold(0.0f32, f32::max);
    let tolerance = 0.01 * stocky.height() / 1.8;
    println!(
        "twist bones between shins and feet: contact pass on worst {with:.5} m, off {without:.5} m (tolerance {tolerance:.4} m); feet {turned:.2e} rad from the plain legs'"
    );
    assert!(without > 0.5 * tolerance, "the pass should be needed");
    assert!(with < 0.01 * tolerance, "{with} m");
    assert!(turned < 1e-3, "the feet {turned} rad off");
}

#[test]
fn baked_clip_replays_the_live_retarget() {
    let stocky = MannequinSpec::stocky();
    // Live: the standard walk on the stocky mannequin, recorded for a cycle.
    let mut live = headless_app();
    let (_, target) = own_pair(&mut live, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
    live.world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::default());
    let mut recorded = Vec::new();
    for _ in 0..70 {
        live.update();
        recorded.push(
            target
                .bones
                .iter()
                .map(|bone| *live.world().get::<Transform>(*bone).unwrap())
                .collect::<Vec<_>>(),
        );
    }
    let recorder = live.world().get::<RetargetRecorder>(target.root).unwrap();
    assert_eq!(recorder.len(), 70);
    let clip = recorder.bake().expect("a bake");
    let times = recorder.times().to_vec();

    // Replay: an ordinary AnimationPlayer plays the baked clip on a fresh stocky.
    let mut replay = headless_app();
    let handle = replay
        .world_mut()
        .resource_mut::<Assets<AnimationClip>>()
        .add(clip);
    let fresh = spawn_mannequin(replay.world_mut(), &stocky, Transform::default(), &[]);
    let (graph, node) = AnimationGraph::from_clip(handle);
    let graph = replay
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    let mut root = replay.world_mut().entity_mut(fresh.root);
    root.insert(bevy::animation::graph::AnimationGraphHandle(graph));
    root.get_mut::<AnimationPlayer>().unwrap().play(node);
    let mut worst = 0.0f32;
    let mut compared = 0;
    // (The first update starts the player; it samples from the next one on.)
    replay.update();
    for _ in 0..60 {
        replay.update();
        // The live frame recorded at the time the player is at.
        let seek = replay
            .world()
            .get::<AnimationPlayer>(fresh.root)
            .unwrap()
            .animation(node)
            .unwrap()
            .seek_time();
        let Some(frame) = times.iter().position(|t| (t - seek).abs() < 1e-4) else {
            continue;
        };
        compared += 1;
        for (bone, live_local) in fresh.bones.iter().zip(&recorded[frame]) {
            let local = replay.world().get::<Transform>(*bone).unwrap();
            worst = worst.max(local.translation.distance(live_local.translation));
            worst = worst.max(bevy_ik_rig::solvers::rotation_angle_between(
                local.rotation,
                live_local.rotation,
            ));
        }
    }
    assert!(
        compared >= 55,
        "only {compared} replay frames met a recorded time"
    );
    println!(
        "baked clip vs live retarget at {compared} sampled times: worst difference {worst:e} (m or rad)"
    );
    assert!(
        worst < 1e-4,
        "the baked clip differs from the live retarget by {worst}"
    );

    // Nothing to bake: no motion, too short.
    assert_eq!(
        RetargetRecorder::default().bake().unwrap_err(),
        BakeError::TooShort
    );
    let mut still = headless_app();
    let (_, target) = own_pair(
        &mut still,
        Transform::from_xyz(1.0, 0.0, 0.0),
        false,
        |_| {},
    );
    still
        .world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::default());
    for _ in 0..5 {
        still.update();
    }
    let error = still
        .world()
        .get::<RetargetRecorder>(target.root)
        .unwrap()
        .bake()
        .unwrap_err();
    assert_eq!(error, BakeError::NoMotion);
    assert!(error.to_string().contains("clip"), "{error}");
}

#[test]
fn humanoid_matcher_knows_the_common_schemes() {
    let mixamo = HumanoidMap::match_names([
        "mixamorig:Hips",
        "mixamorig:Spine",
        "mixamorig:Spine1",
        "mixamorig:Spine2",
        "mixamorig:Neck",
        "mixamorig:Head",
        "mixamorig:LeftUpLeg",
        "mixamorig:LeftLeg",
        "mixamorig:LeftFoot",
        "mixamorig:LeftToeBase",
        "mixamorig:RightUpLeg",
        "mixamorig:RightLeg",
        "mixamorig:RightFoot",
        "mixamorig:RightToeBase",
        "mixamorig:LeftShoulder",
        "mixamorig:LeftArm",
        "mixamorig:LeftForeArm",
        "mixamorig:LeftHand",
        "mixamorig:RightShoulder",
        "mixamorig:RightArm",
        "mixamorig:RightForeArm",
        "mixamorig:RightHand",
    ]);
    assert_eq!(mixamo.check(), Ok(()));
    assert_eq!(mixamo.name(HumanoidBone::Chest), Some("mixamorig:Spine2"));
    assert_eq!(
        mixamo.name(HumanoidBone::UpperArmL),
        Some("mixamorig:LeftArm")
    );
    assert_eq!(mixamo.unmatched, vec!["mixamorig:Spine1".to_string()]);

    let unreal = HumanoidMap::match_names([
        "pelvis",
        "spine_01",
        "spine_02",
        "neck_01",
        "head",
        "thigh_l",
        "calf_l",
        "foot_l",
        "ball_l",
        "thigh_r",
        "calf_r",
        "foot_r",
        "ball_r",
        "clavicle_l",
        "upperarm_l",
        "lowerarm_l",
        "hand_l",
        "clavicle_r",
        "upperarm_r",
        "lowerarm_r",
        "hand_r",
    ]);
    assert_eq!(unreal.check(), Ok(()));
    assert_eq!(unreal.name(HumanoidBone::LowerLegR), Some("calf_r"));
    assert_eq!(unreal.name(HumanoidBone::Spine), Some("spine_01"));

    // Blender/Quaternius names: an abdomen or a torso for the spine, a
    // palm or a fist for the hand (the best name a rig has wins).
    let quaternius = HumanoidMap::match_names([
        "Hips",
        "Torso",
        "Chest",
        "Neck",
        "Head",
        "UpperLeg.L",
        "LowerLeg.L",
        "Foot.L",
        "UpperLeg.R",
        "LowerLeg.R",
        "Foot.R",
        "Shoulder.L",
        "UpperArm.L",
        "LowerArm.L",
        "Palm.L",
        "Shoulder.R",
        "UpperArm.R",
        "LowerArm.R",
        "Fist.R",
    ]);
    assert_eq!(quaternius.check(), Ok(()));
    assert_eq!(quaternius.name(HumanoidBone::Spine), Some("Torso"));
    assert_eq!(quaternius.name(HumanoidBone::HandL), Some("Palm.L"));
    assert_eq!(quaternius.name(HumanoidBone::HandR), Some("Fist.R"));
    let both = HumanoidMap::match_names(["Abdomen", "Torso", "Hand.L", "Palm.L", "Fist.L"]);
    assert_eq!(both.name(HumanoidBone::Spine), Some("Abdomen"));
    assert_eq!(both.name(HumanoidBone::HandL), Some("Hand.L"));

    // Two left thighs: reported, not guessed.
    let ambiguous = HumanoidMap::match_names(["hips", "thigh.L", "upperleg.l"]);
    assert_eq!(ambiguous.ambiguous.len(), 1);
    assert!(ambiguous.name(HumanoidBone::UpperLegL).is_none());
    let error = ambiguous.check().unwrap_err().to_string();
    assert!(
        error.contains("thigh.L") && error.contains("upperleg.l"),
        "{error}"
    );
    // Missing bones are listed.
    let error = HumanoidMap::match_names(["hips"])
        .check()
        .unwrap_err()
        .to_string();
    assert!(error.contains("UpperLegL"), "{error}");
    // An explicit map naming a bone that is not there.
    let error = HumanoidMap::explicit([(HumanoidBone::Hips, "Pelvis")], &["hips"])
        .unwrap_err()
        .to_string();
    assert!(error.contains("Pelvis"), "{error}");
}

fn shared_assets() -> Option<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
    if dir.join("gdquest_mannequin/mannequiny.glb").exists() {
        Some(dir.canonicalize().unwrap())
    } else {
        println!("skipping: ../shared/assets (third-party test characters) is not here");
        None
    }
}

/// [`shared_assets`], when it holds Quaternius' characters too.
fn quaternius_assets() -> Option<std::path::PathBuf> {
    let dir = shared_assets()?;
    if dir.join("quaternius/Character.glb").exists() {
        Some(dir)
    } else {
        println!("skipping: ../shared/assets/quaternius is not here");
        None
    }
}

/// The glTF scenes `first` at the origin and `second` 1.5 m along +X:
/// the first's holder and glTF handle (kept: loading the file again would
/// respawn its scene), and the second's holder.
fn side_by_side(
    app: &mut App,
    first: &str,
    second: &str,
) -> ((Entity, Handle<bevy::gltf::Gltf>), Entity) {
    let first = spawn_gltf_scene(app, first);
    let (second, _) = spawn_gltf_scene(app, second);
    app.world_mut()
        .get_mut::<Transform>(second)
        .unwrap()
        .translation
        .x = 1.5;
    (first, second)
}

fn bone_names(app: &mut App, root: Entity) -> Vec<String> {
    let mut names = Vec::new();
    let mut stack = vec![root];
    while let Some(entity) = stack.pop() {
        if let Some(name) = app.world().get::<Name>(entity) {
            names.push(name.as_str().to_string());
        }
        if let Some(children) = app.world().get::<Children>(entity) {
            stack.extend(children.iter());
        }
    }
    names
}

/// KayKit's skinned mannequin under an unnamed holder moved 0.9 m down
/// and turned (feet at the foot of a player's capsule), the retarget's
/// source the player above the holder: the GDQuest target takes the pose
/// it takes from the holder itself. (A review feared the skin's bind pose,
/// put in the player's frame, would carry the holder's move into the top
/// bone's rest, which the bones' own transforms leave out; measured, the
/// two agree to the bit.)
#[test]
fn a_source_under_a_moved_unnamed_holder_retargets_as_without() {
    let Some(dir) = shared_assets() else { return };
    let mut app = gltf_app(&dir, |_| {});
    let (holder, _) = spawn_gltf_scene(&mut app, "kaykit_mannequin/mannequin.glb");
    let player = app
        .world_mut()
        .spawn(Transform::from_xyz(-1.5, 0.0, 0.0))
        .id();
    app.world_mut().entity_mut(holder).insert((
        ChildOf(player),
        Transform::from_xyz(0.0, -0.9, 0.0).with_rotation(Quat::from_rotation_y(0.5)),
    ));
    let targets = [player, holder].map(|source| {
        let (target, _) = spawn_gltf_scene(&mut app, "gdquest_mannequin/mannequiny.glb");
        app.world_mut()
            .entity_mut(target)
            .insert(Retarget::from(source));
        target
    });
    for _ in 0..5 {
        app.update();
    }
    let locals = |app: &mut App, root: Entity| {
        let bones: Vec<Entity> = ["pelvis", "thigh.l", "calf.l", "foot.l"]
            .iter()
            .filter_map(|name| find_named(app, root, name))
            .collect();
        assert_eq!(bones.len(), 4, "GDQuest's bones");
        bones
            .iter()
            .map(|bone| *app.world().get::<Transform>(*bone).unwrap())
            .collect::<Vec<_>>()
    };
    for target in targets {
        let state = app.world().get::<RetargetState>(target).unwrap();
        assert_eq!(state.problem(), None, "{:?}", state.map_error());
    }
    let (from_player, from_holder) = (locals(&mut app, targets[0]), locals(&mut app, targets[1]));
    let mut worst = (0.0f32, 0.0f32);
    for (a, b) in from_player.iter().zip(&from_holder) {
        worst.0 = worst.0.max(a.translation.distance(b.translation));
        worst.1 = worst.1.max(a.rotation.angle_between(b.rotation));
    }
    println!(
        "from the player vs from the holder: bones {:.5} m, {:.5} rad apart",
        worst.0, worst.1
    );
    assert!(worst.0 < 1e-4 && worst.1 < 1e-4, "{worst:?}");
}

#[test]
fn kaykit_walk_on_the_gdquest_mannequin() {
    let Some(dir) = shared_assets() else { return };
    let mut app = gltf_app(&dir, |_| {});
    let ((kaykit, _), gdquest) = side_by_side(
        &mut app,
        "kaykit_mannequin/mannequin.glb",
        "gdquest_mannequin/mannequiny.glb",
    );

    // The auto-map finds every leg, arm, spine and head bone on both.
    let kaykit_map =
        HumanoidMap::match_names(bone_names(&mut app, kaykit).iter().map(String::as_str));
    let gdquest_map =
        HumanoidMap::match_names(bone_names(&mut app, gdquest).iter().map(String::as_str));
    let found = |map: &HumanoidMap| -> Vec<String> {
        HumanoidBone::ALL
            .iter()
            .map(|bone| format!("{bone:?}={}", map.name(*bone).unwrap_or("-")))
            .collect()
    };
    println!("KayKit: {:?}", found(&kaykit_map));
    println!("GDQuest: {:?}", found(&gdquest_map));
    use HumanoidBone::*;
    let expected_kaykit = [
        (Hips, "hips"),
        (Spine, "spine"),
        (Chest, "chest"),
        (Head, "head"),
        (UpperLegL, "upperleg.l"),
        (LowerLegL, "lowerleg.l"),
        (FootL, "foot.l"),
        (ToeL, "toes.l"),
        (UpperLegR, "upperleg.r"),
        (LowerLegR, "lowerleg.r"),
        (FootR, "foot.r"),
        (ToeR, "toes.r"),
        (UpperArmL, "upperarm.l"),
        (LowerArmL, "lowerarm.l"),
        (HandL, "hand.l"),
        (UpperArmR, "upperarm.r"),
        (LowerArmR, "lowerarm.r"),
        (HandR, "hand.r"),
    ];
    let expected_gdquest = [
        (Hips, "pelvis"),
        (Spine, "spine_01"),
        (Chest, "spine_02"),
        (Neck, "neck_01"),
        (Head, "head"),
        (UpperLegL, "thigh.l"),
        (LowerLegL, "calf.l"),
        (FootL, "foot.l"),
        (ToeL, "ball.l"),
        (UpperLegR, "thigh.r"),
        (LowerLegR, "calf.r"),
        (FootR, "foot.r"),
        (ToeR, "ball.r"),
        (ShoulderL, "clavicle.l"),
        (UpperArmL, "upperarm.l"),
        (LowerArmL, "lowerarm.l"),
        (HandL, "hand.l"),
        (ShoulderR, "clavicle.r"),
        (UpperArmR, "upperarm.r"),
        (LowerArmR, "lowerarm.r"),
        (HandR, "hand.r"),
    ];
    for (bone, name) in expected_kaykit {
        assert_eq!(kaykit_map.name(bone), Some(name), "KayKit {bone:?}");
    }
    for (bone, name) in expected_gdquest {
        assert_eq!(gdquest_map.name(bone), Some(name), "GDQuest {bone:?}");
    }
    assert_eq!(kaykit_map.check(), Ok(()));
    assert_eq!(gdquest_map.check(), Ok(()));

    let feet = |app: &mut App, root: Entity, names: [&str; 2]| {
        names.map(|n| find_named(app, root, n).unwrap())
    };
    let kaykit_feet = feet(&mut app, kaykit, ["foot.l", "foot.r"]);
    let gdquest_feet = feet(&mut app, gdquest, ["foot.l", "foot.r"]);

    // Retarget the KayKit walk (clips from a separate file) onto GDQuest.
    app.world_mut()
        .entity_mut(gdquest)
        .insert(Retarget::from(kaykit));
    let rig = find_named(&mut app, kaykit, "Rig_Medium").unwrap();
    let clip = {
        let gltf: Handle<bevy::gltf::Gltf> = app
            .world()
            .resource::<AssetServer>()
            .load("kaykit_mannequin/Med_MovementBasic.glb");
        loop {
            if let Some(gltf) = app
                .world()
                .resource::<Assets<bevy::gltf::Gltf>>()
                .get(&gltf)
            {
                break gltf.named_animations["Rig_Medium|Walking_A"].clone();
            }
            app.update();
        }
    };
    play_on_unanimated_rig(&mut app, rig, clip);
    let mut worst = 0.0f32;
    let thigh = find_named(&mut app, gdquest, "thigh.l").unwrap();
    let knee = find_named(&mut app, gdquest, "calf.l").unwrap();
    let mut swing = (f32::INFINITY, f32::NEG_INFINITY);
    for _ in 0..120 {
        app.update();
        assert_all_transforms_finite(&mut app);
        worst = worst.max(worst_limb_angle(&app, kaykit, gdquest));
        let at = |e| app.world().get::<GlobalTransform>(e).unwrap().translation();
        let forward = (at(knee) - at(thigh)).normalize().z;
        swing = (swing.0.min(forward), swing.1.max(forward));
    }
    // The target's thigh really swings back and forth with the walk.
    assert!(
        swing.1 - swing.0 > 0.3,
        "the GDQuest thigh barely moved: {swing:?}"
    );
    // With the contact pass, the GDQuest feet follow the KayKit feet's
    // heights, scaled by the ratio of leg lengths.
    app.world_mut()
        .get_mut::<Retarget>(gdquest)
        .unwrap()
        .settings
        .foot_contact = true;
    let mut heights = Vec::new();
    for _ in 0..120 {
        app.update();
        assert_all_transforms_finite(&mut app);
        heights.push([0, 1].map(|side| {
            (
                model_height(&app, kaykit, kaykit_feet[side]),
                model_height(&app, gdquest, gdquest_feet[side]),
            )
        }));
    }
    let scale = retarget_scale(&app, gdquest);
    let worst_height = worst_foot_height(&heights, scale);
    let tolerance = 0.01; // the GDQuest mannequin is about 1.8 m tall
    println!(
        "KayKit Walking_A -> GDQuest with the contact pass: worst foot height error {worst_height:.4} m"
    );
    assert!(
        worst_height < tolerance,
        "foot heights differ by {worst_height} m"
    );
    println!(
        "KayKit Walking_A -> GDQuest mannequin, 120 frames: worst limb direction error {worst:.4} deg"
    );
    assert!(worst < 2.0, "limb directions differ by {worst} deg");
}

#[test]
fn broken_files_and_non_humanoids_give_clear_errors() {
    // (It may warn: the warnings' guard, so no other test counts it.)
    let _serial = common::warnings::capture_warnings();
    let dir = std::env::temp_dir().join(format!("bevy_ik_rig_broken_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/mannequin.glb"),
    )
    .unwrap();
    std::fs::write(dir.join("truncated.glb"), &good[..good.len() / 3]).unwrap();
    std::fs::write(dir.join("garbage.glb"), b"this is not a glTF file").unwrap();
    let mut app = gltf_app(&dir, |_| {});
    for file in ["truncated.glb", "garbage.glb", "missing.glb"] {
        let handle: Handle<bevy::gltf::Gltf> = app.world().resource::<AssetServer>().load(file);
        let mut error = None;
        for _ in 0..2000 {
            app.update();
            if let Some(bevy::asset::LoadState::Failed(failure)) = app
                .world()
                .resource::<AssetServer>()
                .get_load_state(handle.id())
            {
                error = Some(failure.to_string());
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let error = error.unwrap_or_else(|| panic!("{file} did not fail to load"));
        println!("{file}: {error}");
        assert!(error.contains(file), "the error names the file: {error}");
    }

    // A retarget whose source never got its skeleton (its scene failed):
    // a warning naming what is missing, no panic, and the target untouched.
    let stocky = MannequinSpec::stocky();
    let empty_source = app
        .world_mut()
        .spawn((Transform::default(), Name::new("failed scene")))
        .id();
    let target = spawn_mannequin(app.world_mut(), &stocky, Transform::default(), &[]);
    app.world_mut()
        .entity_mut(target.root)
        .insert(Retarget::from(empty_source));
    for _ in 0..10 {
        app.update();
    }
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), Some(bevy_ik_rig::IkProblem::NotHumanoid));
    let why = state.map_error().unwrap();
    assert!(why.contains("Hips") && why.contains("UpperLegL"), "{why}");
    assert!(
        target
            .bones
            .iter()
            .all(|bone| app.world().get::<Transform>(*bone).unwrap().rotation == Quat::IDENTITY)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The KayKit walk on Quaternius' `Character.glb` (issue 16): a Blender
/// export whose armature node is scaled x100 (bones about 0.01 long),
/// whose legs hang from `Body` beside `Hips`, and whose shins end in
/// `LowerLeg.L_end` (its `Foot.L` is an IK control bone under the
/// armature). Mapped by name alone; the scale is measured in the
/// characters' model space (on 0106210: 0.018, the armature's x100 left
/// out).
#[test]
fn kaykit_walk_on_the_quaternius_character() {
    let Some(dir) = quaternius_assets() else {
        return;
    };
    let mut app = gltf_app(&dir, |_| {});
    let ((kaykit, _), character) = side_by_side(
        &mut app,
        "kaykit_mannequin/mannequin.glb",
        "quaternius/Character.glb",
    );
    app.update();
    // The legs as they stand, world space: the ratio the scale should be.
    let leg_length = |app: &mut App, root: Entity, names: [&str; 3]| {
        let at = names.map(|name| {
            let bone = find_named(app, root, name).unwrap();
            app.world()
                .get::<GlobalTransform>(bone)
                .unwrap()
                .translation()
        });
        at[0].distance(at[1]) + at[1].distance(at[2])
    };
    let kaykit_leg = leg_length(&mut app, kaykit, ["upperleg.l", "lowerleg.l", "foot.l"]);
    let character_leg = leg_length(
        &mut app,
        character,
        ["UpperLeg.L", "LowerLeg.L", "LowerLeg.L_end"],
    );
    // The foot control bones' offsets from the shins' ends at rest (in the
    // end's frame, world units): the retarget carries them along.
    let feet = ["L", "R"].map(|side| {
        [format!("LowerLeg.{side}_end"), format!("Foot.{side}")]
            .map(|name| find_named(&mut app, character, &name).unwrap())
    });
    let foot_offset = |app: &App, [end, foot]: [Entity; 2]| {
        let end = app.world().get::<GlobalTransform>(end).unwrap();
        let foot = app.world().get::<GlobalTransform>(foot).unwrap();
        let (_, rotation, at) = end.to_scale_rotation_translation();
        let (_, foot_rotation, foot_at) = foot.to_scale_rotation_translation();
        (
            rotation.inverse() * (foot_at - at),
            rotation.inverse() * foot_rotation,
        )
    };
    // The file's default pose puts the foot 26.9 degrees off its bind pose
    // relative to the shin; the retarget's rest is the bind pose, so the
    // foot's turn is held to the first retargeted frame's.
    let rest_positions = feet.map(|bones| foot_offset(&app, bones).0);
    let mut first_rotations = None;
    let mut worst_foot = (0.0f32, 0.0f32);
    let mut track_feet = |app: &App| {
        let offsets = feet.map(|bones| foot_offset(app, bones));
        let first = *first_rotations.get_or_insert(offsets.map(|(_, rotation)| rotation));
        for side in 0..2 {
            let (offset, rotation) = offsets[side];
            worst_foot.0 = worst_foot
                .0
                .max(offset.distance(rest_positions[side]) / character_leg);
            worst_foot.1 = worst_foot
                .1
                .max(rotation.angle_between(first[side]).to_degrees());
        }
    };
    app.world_mut()
        .entity_mut(character)
        .insert(Retarget::from(kaykit));
    let rig = find_named(&mut app, kaykit, "Rig_Medium").unwrap();
    let clip = named_clip(
        &mut app,
        "kaykit_mannequin/Med_MovementBasic.glb",
        "Rig_Medium|Walking_A",
    );
    play_on_unanimated_rig(&mut app, rig, clip);
    let mut worst = 0.0f32;
    for _ in 0..60 {
        app.update();
        assert_all_transforms_finite(&mut app);
        let state = app.world().get::<RetargetState>(character).unwrap();
        assert_eq!(state.problem(), None, "{:?}", state.map_error());
        worst = worst.max(worst_limb_angle(&app, kaykit, character));
        track_feet(&app);
    }
    let state = app.world().get::<RetargetState>(character).unwrap();
    // The detached foot bones were found, each carried by its shin's end.
    let carried: Vec<[Entity; 2]> = state.carried_bones().map(|(bone, by)| [by, bone]).collect();
    assert_eq!(
        carried,
        feet.to_vec(),
        "the foot control bones follow the shins"
    );
    let scale = state.scale().unwrap();
    let expected = character_leg / kaykit_leg;
    println!(
        "KayKit -> Character.glb: scale() {scale:.4}, world leg lengths {character_leg:.4} / {kaykit_leg:.4} = {expected:.4}; worst limb direction error {worst:.4} deg"
    );
    assert!(
        (scale / expected - 1.0).abs() < 0.02,
        "scale() {scale} against {expected}"
    );
    assert!(worst < 2.0, "limb directions differ by {worst} deg");

    // A bake keys the carried foot bones too, rotation and translation
    // (before, only the mapped bones: in the clip the skinned feet stayed
    // at rest while the shins walked).
    app.world_mut()
        .entity_mut(character)
        .insert(RetargetRecorder::default());
    for _ in 0..10 {
        app.update();
    }
    let clip = app
        .world()
        .get::<RetargetRecorder>(character)
        .unwrap()
        .bake()
        .expect("a bake");
    app.world_mut()
        .entity_mut(character)
        .remove::<RetargetRecorder>();
    for [_, foot] in feet {
        let id = *app
            .world()
            .get::<bevy::animation::AnimationTargetId>(foot)
            .expect("the glTF foot has an animation target id");
        let curves = clip.curves_for_target(id).map_or(0, Vec::len);
        assert_eq!(curves, 2, "the carried foot's rotation and translation");
    }
    // It keys `Torso` too, which is not mapped (between the mapped
    // `Abdomen` and `Chest`) but held at its bind pose, 28 degrees from
    // its node's own rotation: on a fresh copy the baked clip would leave
    // it there, and turn the chest, head and arms by as much (before, it
    // had no curve and `bake()` said nothing).
    let torso = find_named(&mut app, character, "Torso").expect("Character.glb's Torso");
    let id = *app
        .world()
        .get::<bevy::animation::AnimationTargetId>(torso)
        .unwrap();
    assert_eq!(
        clip.curves_for_target(id).map_or(0, Vec::len),
        2,
        "Torso's held rotation and translation"
    );
    // And the translation of a mapped bone whose bind translation is not
    // its node's (`Shoulder.L`: 1.2 cm up in the bind pose, 2.3 in the
    // node): the live retarget writes the bind translation, so a fresh
    // copy needs it keyed (before, only its rotation was: on a copy the
    // arms hung 1.1 cm off where they were live).
    let shoulder =
        find_named(&mut app, character, "Shoulder.L").expect("Character.glb's Shoulder.L");
    let id = *app
        .world()
        .get::<bevy::animation::AnimationTargetId>(shoulder)
        .unwrap();
    assert_eq!(
        clip.curves_for_target(id).map_or(0, Vec::len),
        2,
        "Shoulder.L's rotation and bind translation"
    );

    // The contact pass puts the feet at the scaled source heights.
    app.world_mut()
        .get_mut::<Retarget>(character)
        .unwrap()
        .settings
        .foot_contact = true;
    let source_feet = ["foot.l", "foot.r"].map(|n| find_named(&mut app, kaykit, n).unwrap());
    let target_feet =
        ["LowerLeg.L_end", "LowerLeg.R_end"].map(|n| find_named(&mut app, character, n).unwrap());
    let mut heights = Vec::new();
    for _ in 0..120 {
        app.update();
        assert_all_transforms_finite(&mut app);
        heights.push([0, 1].map(|side| {
            (
                model_height(&app, kaykit, source_feet[side]),
                model_height(&app, character, target_feet[side]),
            )
        }));
        track_feet(&app);
    }
    // The foot bones (the skin of the feet hangs from them) keep their rest
    // offset from the shins' ends (before: the leg walked, the foot bone
    // stood still under `Root`).
    println!(
        "KayKit -> Character.glb: foot bones' offset from the shins' ends changed by at most {:.5} % of the leg and {:.4} deg",
        100.0 * worst_foot.0,
        worst_foot.1
    );
    assert!(
        worst_foot.0 < 0.005 && worst_foot.1 < 0.5,
        "the foot bones come off the legs: {worst_foot:?}"
    );
    let worst_height = worst_foot_height(&heights, scale);
    // The feet stand on the character's floor, near where its rest pose
    // has them (0.016 above the root): the hips' motion is put into the
    // x100 armature's units (on 0106210 they stood 0.2 up, with the
    // KayKit bind pose read turned 90 degrees). The walk's ankles dip
    // below the source's bind-pose height, scaled: within 5 % of the leg.
    let lowest = heights
        .iter()
        .flat_map(|frame| frame.iter().map(|(_, target)| *target))
        .fold(f32::INFINITY, f32::min);
    println!("KayKit -> Character.glb: lowest ankle {lowest:.4} above the root (rest: 0.016)");
    assert!(
        (lowest - 0.016).abs() < 0.05 * character_leg,
        "the feet stand {lowest} above the floor"
    );
    // 1 cm for a 1.8 m human, scaled: the character is about 1.3 tall.
    let tolerance = 0.01 * 1.31 / 1.8;
    println!("KayKit -> Character.glb, contact pass: worst foot height error {worst_height:.4}");
    assert!(
        worst_height < tolerance,
        "foot heights differ by {worst_height}"
    );
}

/// A node beside the armature named like a bone (a prop, a mesh: Blender
/// files have them) neither enters the skeleton nor makes the name
/// ambiguous: where the character has a skin, its skeleton is the skin's
/// joints, their ancestors and what hangs below them.
#[test]
fn a_node_named_like_a_bone_outside_the_skin_is_not_a_bone() {
    // (It may warn: the warnings' guard, so no other test counts it.)
    let _serial = common::warnings::capture_warnings();
    let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut app = gltf_app(&assets, |_| {});
    let (source_holder, _) = spawn_gltf_scene(&mut app, "mannequin.glb");
    let (target_holder, _) = spawn_gltf_scene(&mut app, "stocky.glb");
    // A prop named like the target's left hand, beside its armature.
    let stocky_root = find_named(&mut app, target_holder, "stocky").unwrap();
    let prop = app
        .world_mut()
        .spawn((
            Name::new("mixamorig:LeftHand"),
            Transform::from_xyz(0.3, 0.0, 0.0),
            ChildOf(stocky_root),
        ))
        .id();
    app.world_mut()
        .entity_mut(target_holder)
        .insert(Retarget::from(source_holder));
    for _ in 0..3 {
        app.update();
    }
    let state = app.world().get::<RetargetState>(target_holder).unwrap();
    assert_eq!(state.problem(), None, "{:?}", state.map_error());
    let (_, target_bones) = state.bones().unwrap();
    assert!(!target_bones.contains(&prop), "the prop became a bone");
}

/// One loop of the source's walk, baked: the clip ends where it starts,
/// and its last step (into the loop's start) is no larger than a frame of
/// the live motion; recorded for longer instead, the seam jumps.
#[test]
fn a_one_loop_bake_loops_without_a_jump() {
    let mut live = headless_app();
    let (_, target) = own_pair(&mut live, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
    let period = {
        let clips = live.world().resource::<Assets<AnimationClip>>();
        let mut durations = clips.iter().map(|(_, clip)| clip.duration());
        let period = durations.next().expect("the source's walk");
        assert!(durations.next().is_none(), "one clip in the app");
        period
    };
    // Added once the source's walk plays (its player samples from its
    // second frame on).
    for _ in 0..2 {
        live.update();
    }
    live.world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::one_loop(period));
    let frames = (period / common::FRAME.as_secs_f32()).ceil() as usize + 10;
    for _ in 0..frames {
        live.update();
    }
    let recorder = live.world().get::<RetargetRecorder>(target.root).unwrap();
    assert!(recorder.is_finished());
    let (times, poses) = (recorder.times(), recorder.frames());
    assert_eq!(*times.last().unwrap(), period);
    assert_eq!(poses.last(), poses.first());
    // The largest change of any bone between two keys (m or rad).
    let step = |a: &[Transform], b: &[Transform]| {
        a.iter().zip(b).fold(0.0f32, |worst, (a, b)| {
            worst.max(a.translation.distance(b.translation)).max(
                bevy_ik_rig::solvers::rotation_angle_between(a.rotation, b.rotation),
            )
        })
    };
    let n = poses.len();
    let live_step = poses[..n - 1]
        .windows(2)
        .map(|pair| step(&pair[0], &pair[1]))
        .fold(0.0f32, f32::max);
    let seam = step(&poses[n - 2], &poses[n - 1]);
    // A recording that ran one frame past the loop, looped as it is: the
    // seam jumps.
    let unbounded_seam = step(&poses[n - 2], &poses[1]);
    println!(
        "one-loop bake of {period:.3} s, {n} keys: seam step {seam:.5}, largest live step {live_step:.5}; a recording one frame too long would jump {unbounded_seam:.5}"
    );
    assert!(seam <= live_step, "the loop's seam jumps {seam}");
    recorder.bake().expect("a bake");
}

/// A retarget whose root motion scale is NaN says so and leaves the target
/// in its own pose (before, the hips' motion was dropped in silence while
/// the limbs still followed), and plays again once it is fixed.
#[test]
fn a_nan_root_motion_scale_is_reported() {
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = headless_app();
    let (source, target) = own_pair(
        &mut app,
        Transform::from_xyz(1.0, 0.0, 0.0),
        true,
        |retarget| {
            retarget.settings.root_motion_scale.x = f32::NAN;
        },
    );
    let thigh = target.get(HumanoidBone::UpperLegL);
    let own = app.world().get::<Transform>(thigh).unwrap().rotation;
    let warnings = run("a NaN root motion scale", &mut app, 5);
    let problem = |app: &App| {
        app.world()
            .get::<RetargetState>(target.root)
            .unwrap()
            .problem()
    };
    assert!(
        matches!(problem(&app), Some(IkProblem::InvalidSetting(what)) if what.contains("root_motion_scale")),
        "{:?}",
        problem(&app)
    );
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(app.world().get::<Transform>(thigh).unwrap().rotation, own);

    let mut retarget = app.world_mut().get_mut::<Retarget>(target.root).unwrap();
    retarget.settings.root_motion_scale = Vec3::ONE;
    run("fixed", &mut app, 5);
    assert_eq!(problem(&app), None);
    assert!(worst_limb_angle(&app, source.root, target.root) < 2.0);
}

/// A frame whose target cannot be read (a bad `target_map`, the target's
/// scene not there yet or respawning) keeps the source as it was read: its
/// rest pose was taken as the retarget was added, before the walk, and a
/// source read again mid-walk would take a stride for its rest (the hips
/// stood 6 cm high, the limbs turned, with no problem said).
#[test]
fn a_target_that_cannot_be_read_keeps_the_source_rest() {
    // (It warns of its bad map: the warnings' guard, so no other test sees
    // it.)
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let (_, target) = own_pair(&mut app, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
    for _ in 0..20 {
        app.update();
    }
    let rest = |app: &App| {
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        state.skeletons().map(|(source, _)| source.rest.clone())
    };
    let before = rest(&app).expect("resolved");
    let unknown = HumanoidMap {
        bones: vec![Some("NoSuchThigh".to_string()); HumanoidBone::ALL.len()],
        ..default()
    };
    app.world_mut()
        .get_mut::<Retarget>(target.root)
        .unwrap()
        .target_map = Some(unknown);
    app.update();
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert!(state.problem().is_some(), "the bad map is reported");
    app.world_mut()
        .get_mut::<Retarget>(target.root)
        .unwrap()
        .target_map = None;
    for _ in 0..5 {
        app.update();
    }
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), None);
    let after = rest(&app).expect("resolved again");
    assert!(
        after == before,
        "the source's rest was read again mid-walk: its first bone at {} (was {})",
        after[0].translation,
        before[0].translation
    );
}

/// A named prop in the source's hand despawned mid-walk (a weapon
/// dropped): the source is read again for its new bones, and the bones
/// still there keep the rest they were read with, so the target walks on
/// as it did. (Before, the unskinned source's rest was read again from
/// its pose of that frame, a stride, and the target walked off it for
/// good, its joints up to 5.1 cm from the walk that kept the prop,
/// `problem()` None.)
#[test]
fn a_source_prop_despawned_mid_walk_keeps_the_source_rest() {
    // The target's joints each frame, with the prop despawned at frame 20
    // or kept.
    let run = |despawn: bool| {
        let mut app = headless_app();
        // (The rest poses are read as the retarget is added, the sword's
        // too.)
        let (_, target, sword) = own_pair_with_a_source_sword(&mut app, true);
        let mut poses = Vec::new();
        for frame in 0..40 {
            if despawn && frame == 20 {
                app.world_mut().entity_mut(sword).despawn();
            }
            app.update();
            let state = app.world().get::<RetargetState>(target.root).unwrap();
            assert_eq!(state.problem(), None, "frame {frame}");
            poses.push(
                target
                    .bones
                    .iter()
                    .map(|&bone| global_translation(&app, bone))
                    .collect::<Vec<_>>(),
            );
        }
        poses
    };
    let (kept, dropped) = (run(false), run(true));
    let worst = kept
        .iter()
        .zip(&dropped)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(a, b)| a.distance(*b)))
        .fold(0.0f32, f32::max);
    println!("the target's joints {worst:e} m from the walk that kept the prop");
    assert!(worst < 1e-5, "{worst} m");
}

/// A source bone posed NaN (its translation, or its rotation): the
/// retarget names it, and the target keeps its own pose, finite. (Before,
/// a NaN hips translation was dropped in silence, the target's hips held
/// at rest height with `problem()` None, and a NaN thigh rotation was
/// `NonFiniteResult`, whose advice blamed the solver.)
#[test]
fn a_source_bone_posed_nan_is_named() {
    for (bone, nan) in [
        (HumanoidBone::Hips, Transform::from_translation(Vec3::NAN)),
        (
            HumanoidBone::UpperLegL,
            Transform::from_rotation(Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0)),
        ),
    ] {
        let _serial = common::warnings::capture_warnings();
        let mut app = headless_app();
        let (source, target) =
            own_pair(&mut app, Transform::from_xyz(1.0, 0.0, 0.0), false, |_| {});
        for _ in 0..5 {
            app.update();
        }
        let bad = source.get(bone);
        *app.world_mut().get_mut::<Transform>(bad).unwrap() = nan;
        for _ in 0..3 {
            app.update();
        }
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(
            state.problem(),
            Some(bevy_ik_rig::IkProblem::BadJoint(bad)),
            "{bone:?}"
        );
        for &joint in &target.bones {
            let local = app.world().get::<Transform>(joint).unwrap();
            assert!(local.is_finite(), "{bone:?}: {local:?}");
        }
    }
}

/// A prop in the source's hand posed NaN (a physics prop gone wrong): the
/// transfer does not read it, so the retarget plays on, saying nothing.
#[test]
fn a_source_prop_posed_nan_does_not_stop_the_retarget() {
    // (It may warn: the warnings' guard, so no other test counts it.)
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let (source, target, sword) = own_pair_with_a_source_sword(&mut app, false);
    app.update();
    app.world_mut()
        .get_mut::<Transform>(sword)
        .unwrap()
        .translation = Vec3::NAN;
    let thigh = source.get(HumanoidBone::UpperLegL);
    app.world_mut()
        .get_mut::<Transform>(thigh)
        .unwrap()
        .rotation = Quat::from_rotation_x(0.5);
    app.update();
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), None);
    let turned = app
        .world()
        .get::<Transform>(target.get(HumanoidBone::UpperLegL))
        .unwrap()
        .rotation;
    assert!(turned.angle_between(Quat::IDENTITY) > 0.3, "{turned:?}");
}

/// A recording across a target whose skeleton is read anew (a bone
/// despawned, the character respawned, its map changed) starts again with
/// that skeleton, with a warning, rather than mixing frames of two
/// skeletons (`bake()` panicked, indexing a shorter frame, or keyed bones
/// with another's pose).
#[test]
fn a_recording_across_a_new_target_skeleton_starts_again() {
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let (_, target, prop) = own_pair_with_a_prop(&mut app, Name::new("Torch"));
    app.world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::default());
    for _ in 0..10 {
        app.update();
    }
    let bones = |app: &App| {
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        state.bones().map(|(_, target)| target.len())
    };
    let before = bones(&app).expect("resolved");
    // A bone the map does not need goes, and a map edited for a frame has
    // the target read again (without it).
    app.world_mut().entity_mut(prop).despawn();
    let unknown = HumanoidMap {
        bones: vec![Some("NoSuchThigh".to_string()); HumanoidBone::ALL.len()],
        ..default()
    };
    for map in [Some(unknown), None] {
        app.world_mut()
            .get_mut::<Retarget>(target.root)
            .unwrap()
            .target_map = map;
        app.update();
    }
    for _ in 0..4 {
        app.update();
    }
    let after = bones(&app).expect("resolved again");
    assert!(after < before, "{after} bones, {before} before");
    let recorder = app.world().get::<RetargetRecorder>(target.root).unwrap();
    assert!(
        recorder.frames().iter().all(|frame| frame.len() == after),
        "frames of {:?} bones",
        recorder.frames().iter().map(Vec::len).collect::<Vec<_>>()
    );
    assert!(recorder.len() < 10, "{} frames kept", recorder.len());
    recorder
        .bake()
        .expect("a bake of the new skeleton's frames");
    let warnings = common::warnings::take_warnings();
    assert!(
        warnings.iter().any(|w| w.contains("starts again")),
        "{warnings:?}"
    );
}

/// Quaternius' `Character.glb` as the source (its own walk) on the GDQuest
/// mannequin: its animated foot is `Foot.L`, an IK control bone under the
/// armature, while its shin ends in the leaf `LowerLeg.L_end` that the map
/// takes for the foot. The target's foot turns against its shin as the
/// source's real foot does (before, it kept the shin's turn: a rigid
/// ankle, 0 of the walk's 39 degrees, with no problem said).
#[test]
fn a_blender_source_s_control_foot_drives_the_target_foot() {
    let Some(dir) = quaternius_assets() else {
        return;
    };
    let mut app = gltf_app(&dir, |_| {});
    let ((character, file), gdquest) = side_by_side(
        &mut app,
        "quaternius/Character.glb",
        "gdquest_mannequin/mannequiny.glb",
    );
    let walk = gltf_clip(&app, &file, "CharacterArmature|Walk");
    let player = player_below(&mut app, character).expect("Character.glb's AnimationPlayer");
    play_on_player(&mut app, player, walk);
    app.world_mut()
        .entity_mut(gdquest)
        .insert(Retarget::from(character));
    let sides = [
        (["LowerLeg.L", "Foot.L"], ["calf.l", "foot.l"]),
        (["LowerLeg.R", "Foot.R"], ["calf.r", "foot.r"]),
    ]
    .map(|(source, target)| {
        (
            source.map(|name| find_named(&mut app, character, name).unwrap()),
            target.map(|name| find_named(&mut app, gdquest, name).unwrap()),
        )
    });
    // The foot's rotation against its shin's.
    let ankle = |app: &App, [shin, foot]: [Entity; 2]| {
        let rotation = |entity| {
            app.world()
                .get::<GlobalTransform>(entity)
                .unwrap()
                .to_scale_rotation_translation()
                .1
        };
        rotation(shin).inverse() * rotation(foot)
    };
    for _ in 0..3 {
        app.update();
    }
    let first = sides.map(|(source, target)| (ankle(&app, source), ankle(&app, target)));
    let (mut source_range, mut worst) = (0.0f32, 0.0f32);
    for _ in 0..60 {
        app.update();
        for ((source, target), (source_first, target_first)) in sides.iter().zip(first) {
            let source_turn = ankle(&app, *source)
                .angle_between(source_first)
                .to_degrees();
            let target_turn = ankle(&app, *target)
                .angle_between(target_first)
                .to_degrees();
            source_range = source_range.max(source_turn);
            worst = worst.max((source_turn - target_turn).abs());
        }
    }
    let state = app.world().get::<RetargetState>(gdquest).unwrap();
    assert_eq!(state.problem(), None);
    println!(
        "Character.glb Walk -> GDQuest: the source's ankle turns up to {source_range:.1} deg; the target's differs by at most {worst:.2} deg"
    );
    assert!(source_range > 20.0, "the source's foot barely turned");
    assert!(
        worst < 3.0,
        "the target's ankle turns {worst} deg apart from the source's"
    );
}

/// Two walking sources, one of them turned inside its root (its hips under
/// a named `Model` node turned by `turn` about up, as a player entity with
/// a turned visual child is), each retargeted onto a stocky mannequin: the
/// two targets walk alike, bone for bone (a turn is where a character
/// faces, not how it moves). Before, the source's model-space turns were
/// laid on the target as they were: turned a quarter, its legs swung
/// sideways; turned a half, its arms crossed to the other side of the
/// body; no problem said.
fn a_source_turned_in_its_root_moves_its_target_alike(turn: f32) {
    let mut app = headless_app();
    let standard = MannequinSpec::standard();
    let clips = vec![standard.sample_walk(48)];
    let mut pairs = Vec::new();
    for turned in [false, true] {
        let source = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &clips);
        if turned {
            let model = app
                .world_mut()
                .spawn((
                    Name::new("Model"),
                    Transform::from_rotation(Quat::from_rotation_y(turn)),
                    ChildOf(source.root),
                ))
                .id();
            let hips = source.get(HumanoidBone::Hips);
            app.world_mut().entity_mut(hips).insert(ChildOf(model));
        }
        let target = spawn_mannequin(
            app.world_mut(),
            &MannequinSpec::stocky(),
            Transform::from_xyz(1.0, 0.0, 0.0),
            &[],
        );
        app.world_mut()
            .entity_mut(target.root)
            .insert(Retarget::from(source.root));
        app.world_mut()
            .get_mut::<AnimationPlayer>(source.root)
            .unwrap()
            .play(source.clips[0])
            .repeat();
        pairs.push(target);
    }
    let mut worst = 0f32;
    for _ in 0..40 {
        app.update();
        worst = worst.max(bones_apart(&app, &pairs[0], &pairs[1]));
    }
    let state = app.world().get::<RetargetState>(pairs[1].root).unwrap();
    println!(
        "turned {turn}: worst bone {worst} rad (or m) from the plain pair's, {:?}",
        state.problem()
    );
    assert!(worst < 1e-4, "{worst} rad (or m) apart");
}

#[test]
fn a_source_turned_a_quarter_in_its_root_moves_its_target_alike() {
    a_source_turned_in_its_root_moves_its_target_alike(core::f32::consts::FRAC_PI_2);
}

#[test]
fn a_source_turned_a_half_in_its_root_moves_its_target_alike() {
    a_source_turned_in_its_root_moves_its_target_alike(core::f32::consts::PI);
}

#[test]
fn a_source_turned_a_little_in_its_root_moves_its_target_alike() {
    a_source_turned_in_its_root_moves_its_target_alike(0.5);
}

/// A target with a node named like its left hand under its root (a prop,
/// a socket), no skin to tell them apart, and an explicit map naming that
/// hand: which of the two is meant cannot be told, so the map is refused
/// and says so (as the name matcher does). Before, the explicit map took
/// the node nearer the root: the forearm swung to point at it and the real
/// hand was never written, no problem said.
#[test]
fn an_explicit_map_naming_a_bone_the_skeleton_has_twice_is_refused() {
    use bevy_ik_rig::prelude::IkProblem;
    use common::warnings::{capture_warnings, run};
    let _serial = capture_warnings();
    let mut app = headless_app();
    let stocky = MannequinSpec::stocky();
    let names: Vec<String> = spawn_mannequin(app.world_mut(), &stocky, Transform::default(), &[])
        .bones
        .iter()
        .map(|bone| app.world().get::<Name>(*bone).unwrap().to_string())
        .collect();
    let map = HumanoidMap::match_names(names.iter().map(String::as_str));
    let hand = map.name(HumanoidBone::HandL).unwrap().to_string();
    let (_, target) = own_pair_with(
        &mut app,
        Transform::from_xyz(1.0, 0.0, 0.0),
        true,
        |retarget| retarget.target_map = Some(map),
        |app, _, target| {
            app.world_mut().spawn((
                Name::new(hand.clone()),
                Transform::from_xyz(0.5, 2.0, 0.0),
                ChildOf(target.root),
            ));
        },
    );
    let warnings = run("a hand named twice", &mut app, 3);
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), Some(IkProblem::NotHumanoid));
    let error = state.map_error().unwrap_or_default();
    assert!(error.contains(&hand), "{error}");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
}

/// A recording while the retarget is turned off for a while: the frames
/// before the gap are not baked with those after (a clip would slide from
/// the last pose before the gap to the first after it, a pose the retarget
/// never wrote); the recording starts again, and says so. Before, the
/// gap's frames were baked as a slide across it, no warning.
#[test]
fn a_recording_across_frames_the_retarget_is_off_starts_again() {
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let (_, target) = own_pair(&mut app, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
    app.world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::default());
    for _ in 0..10 {
        app.update();
    }
    for enabled in [false, true] {
        app.world_mut()
            .get_mut::<Retarget>(target.root)
            .unwrap()
            .enabled = enabled;
        for _ in 0..5 {
            app.update();
        }
    }
    let recorder = app.world().get::<RetargetRecorder>(target.root).unwrap();
    assert_eq!(recorder.len(), 5, "{} frames kept", recorder.len());
    let steps = recorder.times().windows(2).map(|pair| pair[1] - pair[0]);
    assert!(
        steps.clone().all(|step| step < 0.02),
        "{:?}",
        steps.collect::<Vec<_>>()
    );
    let warnings = common::warnings::take_warnings();
    assert!(
        warnings.iter().any(|w| w.contains("starts again")),
        "{warnings:?}"
    );
}

/// The game turns a named `Model` node between the target's root and its
/// hips every frame (to face where it walks): the turn shows, and the
/// target's bones below it move as a twin's whose model is not turned.
/// Before, the retarget wrote every node above the mapped bones back to
/// the rest it read: the game's turn never showed, no problem said.
#[test]
fn a_node_the_game_turns_above_the_target_s_hips_keeps_the_turn() {
    #[derive(Component)]
    struct Facing;
    let turn = Quat::from_rotation_y(0.5);
    let mut app = headless_app_with(|app| {
        app.add_systems(
            Update,
            move |mut models: Query<&mut Transform, With<Facing>>| {
                for mut model in &mut models {
                    model.rotation = turn;
                }
            },
        );
    });
    let standard = MannequinSpec::standard();
    let clips = vec![standard.sample_walk(48)];
    let source = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &clips);
    let mut targets = Vec::new();
    for facing in [false, true] {
        let target = spawn_mannequin(
            app.world_mut(),
            &MannequinSpec::stocky(),
            Transform::from_xyz(1.0, 0.0, 0.0),
            &[],
        );
        if facing {
            let model = app
                .world_mut()
                .spawn((
                    Name::new("Model"),
                    Facing,
                    Transform::default(),
                    ChildOf(target.root),
                ))
                .id();
            let hips = target.get(HumanoidBone::Hips);
            app.world_mut().entity_mut(hips).insert(ChildOf(model));
        }
        app.world_mut()
            .entity_mut(target.root)
            .insert(Retarget::from(source.root));
        targets.push(target);
    }
    app.world_mut()
        .get_mut::<AnimationPlayer>(source.root)
        .unwrap()
        .play(source.clips[0])
        .repeat();
    let model = |app: &App| {
        let hips = targets[1].get(HumanoidBone::Hips);
        app.world().get::<ChildOf>(hips).unwrap().parent()
    };
    let mut worst = 0f32;
    for _ in 0..30 {
        app.update();
        let shown = app.world().get::<Transform>(model(&app)).unwrap().rotation;
        assert!(shown.angle_between(turn) < 1e-4, "the model shows {shown}");
        worst = worst.max(bones_apart(&app, &targets[0], &targets[1]));
    }
    let state = app.world().get::<RetargetState>(targets[1].root).unwrap();
    assert_eq!(state.problem(), None);
    assert!(worst < 1e-4, "{worst} rad (or m) from the twin's");
}

/// `Character.glb` as a source named by its armature node
/// (`CharacterArmature`, x100, turned a quarter about X: a Z-up rig),
/// whose skinned meshes are beside it, not below: its rest is the skin's
/// bind pose and its model space is turned upright, as when the scene's
/// root is named, and the two targets move alike. Before, no skin was
/// found below the armature node (the file's own pose, 28 degrees off
/// the bind pose at the hips, taken for the rest) and its Z-up model
/// space was laid on the target's Y-up one: limbs 2.0 rad off, no
/// problem.
#[test]
fn a_source_named_by_its_armature_node_is_read_from_its_skin() {
    let Some(dir) = quaternius_assets() else {
        return;
    };
    let mut app = gltf_app(&dir, |_| {});
    let (character, gltf) = spawn_gltf_scene(&mut app, "quaternius/Character.glb");
    let clip = gltf_clip(&app, &gltf, "CharacterArmature|Walk");
    let player = player_below(&mut app, character).expect("an AnimationPlayer");
    let armature = find_named(&mut app, character, "CharacterArmature").expect("the armature");
    let targets = [character, armature].map(|source| stocky_following(&mut app, source));
    play_on_player(&mut app, player, clip);
    let mut worst = 0f32;
    for _ in 0..20 {
        app.update();
        worst = worst.max(bones_apart(&app, &targets[0], &targets[1]));
    }
    for target in &targets {
        let state = app.world().get::<RetargetState>(target.root).unwrap();
        assert_eq!(state.problem(), None, "{:?}", state.map_error());
    }
    println!("by the armature node vs by the root: {worst} rad (or m) apart");
    assert!(worst < 1e-4, "{worst}");
}

/// A recorder for one loop of a clip of no length (its duration read
/// before the clip loaded, which reads 0), or of a NaN or negative time:
/// its bake says the length is the trouble. Before, a loop of 0 finished
/// at its second frame and its bake said the pose never changed (is the
/// clip playing?); a NaN length never finished.
#[test]
fn a_recorder_of_no_length_says_so() {
    for length in [
        RecordLength::Loop(0.0),
        RecordLength::Loop(f32::NAN),
        RecordLength::Duration(-1.0),
    ] {
        let mut app = headless_app();
        let (_, target) = own_pair(&mut app, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
        let mut recorder = RetargetRecorder::default();
        recorder.length = length;
        app.world_mut().entity_mut(target.root).insert(recorder);
        for _ in 0..5 {
            app.update();
        }
        let recorder = app.world().get::<RetargetRecorder>(target.root).unwrap();
        let error = recorder.bake().unwrap_err();
        assert!(
            matches!(error, BakeError::BadLength(_)),
            "{length:?}: {error:?}"
        );
        assert!(error.to_string().contains("loaded"), "{error}");
    }
}

/// [`a_recording_across_frames_the_retarget_is_off_starts_again`], with
/// the `Retarget` taken off for a while and put back (no frame of the
/// retarget's in between to say it wrote nothing): the recording starts
/// again too. Before, the frames on both sides were baked together.
#[test]
fn a_recording_across_a_retarget_taken_off_starts_again() {
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let (source, target) = own_pair(&mut app, Transform::from_xyz(1.0, 0.0, 0.0), true, |_| {});
    app.world_mut()
        .entity_mut(target.root)
        .insert(RetargetRecorder::default());
    for _ in 0..10 {
        app.update();
    }
    app.world_mut().entity_mut(target.root).remove::<Retarget>();
    for _ in 0..5 {
        app.update();
    }
    app.world_mut()
        .entity_mut(target.root)
        .insert(Retarget::from(source.root));
    for _ in 0..5 {
        app.update();
    }
    let recorder = app.world().get::<RetargetRecorder>(target.root).unwrap();
    assert_eq!(recorder.len(), 5, "{} frames kept", recorder.len());
    let warnings = common::warnings::take_warnings();
    assert!(
        warnings.iter().any(|w| w.contains("starts again")),
        "{warnings:?}"
    );
}

/// A retarget switched to a source that is not there (a despawned
/// character: `SourceMissing`) and back: the walker keeps the rest read
/// for it first, as a twin that followed it throughout shows. Before, the
/// source read was dropped with the missing one, and read again mid-stride
/// on the way back (a bone 0.54 rad off the twin's, no problem).
#[test]
fn a_retarget_switched_to_a_missing_source_and_back_keeps_its_rest() {
    let _serial = common::warnings::capture_warnings();
    let mut app = headless_app();
    let standard = MannequinSpec::standard();
    let walker = walking_mannequin(&mut app, &standard, Vec3::ZERO);
    let [target, twin] = [2.0, 3.0].map(|x| {
        spawn_mannequin(
            app.world_mut(),
            &standard,
            Transform::from_xyz(x, 0.0, 0.0),
            &[],
        )
    });
    for mannequin in [&target, &twin] {
        app.world_mut()
            .entity_mut(mannequin.root)
            .insert(Retarget::from(walker.root));
    }
    common::warnings::run("walking", &mut app, 20);
    let gone = app.world_mut().spawn(Transform::default()).id();
    app.world_mut().despawn(gone);
    let set_source = |app: &mut App, source| {
        app.world_mut()
            .get_mut::<Retarget>(target.root)
            .unwrap()
            .source = source;
    };
    set_source(&mut app, gone);
    common::warnings::run("a missing source", &mut app, 3);
    set_source(&mut app, walker.root);
    common::warnings::run("the walker again", &mut app, 5);
    let off = bones_apart(&app, &target, &twin);
    let state = app.world().get::<RetargetState>(target.root).unwrap();
    assert_eq!(state.problem(), None);
    assert!(off < 1e-4, "{off} off the twin");
}

/// `Character.glb` as a source with its sword (the first skinned mesh,
/// whose skin binds the legs too) hidden by a zero scale: its rest is read
/// from a skin whose mesh it can see, and its target moves as one from the
/// same character with the sword shown. Before, the sword's skin was read
/// in a flattened frame: the target's hips 61 m off, no problem.
#[test]
fn a_source_with_a_skinned_prop_hidden_reads_its_rest_from_another_skin() {
    let Some(dir) = quaternius_assets() else {
        return;
    };
    let mut app = gltf_app(&dir, |_| {});
    let mut targets = Vec::new();
    let mut players = Vec::new();
    // (Both spawned before either plays: spawning runs frames.)
    let spawned =
        [false, true].map(|hide| (hide, spawn_gltf_scene(&mut app, "quaternius/Character.glb")));
    for (hide, (character, gltf)) in spawned {
        if hide {
            let sword = find_named(&mut app, character, "Sword").expect("the sword");
            app.world_mut().get_mut::<Transform>(sword).unwrap().scale = Vec3::ZERO;
        }
        let clip = gltf_clip(&app, &gltf, "CharacterArmature|Walk");
        let player = player_below(&mut app, character).expect("an AnimationPlayer");
        let target = stocky_following(&mut app, character);
        players.push((player, clip));
        targets.push(target);
    }
    for (player, clip) in players {
        play_on_player(&mut app, player, clip);
    }
    let mut worst = 0f32;
    for _ in 0..20 {
        app.update();
        worst = worst.max(bones_apart(&app, &targets[0], &targets[1]));
    }
    println!("with the sword hidden vs shown: {worst} rad (or m) apart");
    assert!(worst < 1e-4, "{worst}");
}

/// `Character.glb` as a target spawned at a scale of 0 (a spawn-in
/// effect) and grown to full size, the `Retarget` added at spawn: it
/// plays as a twin spawned at full size does. Before, its skin's bind pose
/// was put in the root's frame through the root's pose of no size, and its
/// rest was wrong for good (read once): bones 0.88 rad off the twin's, no
/// problem.
#[test]
fn a_target_spawned_at_no_size_is_read_once_it_grows() {
    let Some(dir) = quaternius_assets() else {
        return;
    };
    let _serial = common::warnings::capture_warnings();
    let mut app = gltf_app(&dir, |_| {});
    // (A source that stands: an unskinned one read while it walks takes
    // that frame's pose for its rest, and the two would read it at other
    // frames.)
    let source = spawn_mannequin(
        app.world_mut(),
        &MannequinSpec::standard(),
        Transform::from_xyz(-2.0, 0.0, 0.0),
        &[],
    );
    let mut characters = Vec::new();
    for grown in [true, false] {
        let (character, _) = spawn_gltf_scene(&mut app, "quaternius/Character.glb");
        if !grown {
            app.world_mut()
                .get_mut::<Transform>(character)
                .unwrap()
                .scale = Vec3::ZERO;
        }
        app.world_mut()
            .entity_mut(character)
            .insert(Retarget::from(source.root));
        characters.push(character);
    }
    for _ in 0..3 {
        app.update();
    }
    app.world_mut()
        .get_mut::<Transform>(characters[1])
        .unwrap()
        .scale = Vec3::ONE;
    for _ in 0..3 {
        app.update();
    }
    let pairs = ["Body", "UpperLeg.L", "LowerLeg.L", "UpperArm.R", "Head"].map(|name| {
        [characters[0], characters[1]].map(|root| find_named(&mut app, root, name).unwrap())
    });
    let worst = transforms_apart(&app, &pairs);
    common::warnings::take_warnings();
    println!("grown from no size vs spawned full: {worst} rad (or m) apart");
    assert!(worst < 1e-4, "{worst}");
}

/// A target made of meshes with skins of their own (a modular character),
/// the first one found a helmet's, whose skin binds the head alone, then
/// the body's, binding every bone: the skeleton is read from the skin that
/// binds the most of it, and the target plays as an unskinned twin does.
/// Before, the first skin was taken: the bones it does not bind (legs,
/// arms) were left out of the skeleton and the retarget refused it
/// (`NotHumanoid`: no legs).
#[test]
fn a_target_whose_first_skin_binds_its_head_alone_is_read_from_its_body() {
    use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
    use bevy_ik_rig::prelude::IkProblem;
    let mut app = headless_app_with(|app| {
        app.init_asset::<SkinnedMeshInverseBindposes>();
    });
    let standard = MannequinSpec::standard();
    let source = spawn_mannequin(app.world_mut(), &standard, Transform::default(), &[]);
    let [skinned, twin] = [1.5, 3.0].map(|x| {
        spawn_mannequin(
            app.world_mut(),
            &MannequinSpec::stocky(),
            Transform::from_xyz(x, 0.0, 0.0),
            &[],
        )
    });
    app.update();
    // (In the mesh's frame, as glTF's are: the mesh sits at the root.)
    let inverse_bind = |app: &App, bones: &[Entity]| -> Vec<Mat4> {
        let mesh = app
            .world()
            .get::<GlobalTransform>(skinned.root)
            .unwrap()
            .to_matrix();
        bones
            .iter()
            .map(|bone| {
                let joint = app
                    .world()
                    .get::<GlobalTransform>(*bone)
                    .unwrap()
                    .to_matrix();
                joint.inverse() * mesh
            })
            .collect()
    };
    let head = vec![skinned.get(HumanoidBone::Head)];
    for joints in [head, skinned.bones.clone()] {
        let matrices = inverse_bind(&app, &joints);
        let inverse_bindposes = app
            .world_mut()
            .resource_mut::<Assets<SkinnedMeshInverseBindposes>>()
            .add(SkinnedMeshInverseBindposes::from(matrices));
        app.world_mut().spawn((
            SkinnedMesh {
                inverse_bindposes,
                joints,
            },
            Transform::default(),
            ChildOf(skinned.root),
        ));
    }
    for target in [&skinned, &twin] {
        app.world_mut()
            .entity_mut(target.root)
            .insert(Retarget::from(source.root));
    }
    let _serial = common::warnings::capture_warnings();
    common::warnings::run("a helmet's skin first", &mut app, 3);
    let state = app.world().get::<RetargetState>(skinned.root).unwrap();
    let problem: Option<IkProblem> = state.problem();
    assert_eq!(problem, None, "{:?}", state.map_error());
    let off = bones_apart(&app, &skinned, &twin);
    assert!(off < 1e-4, "{off} off the twin");
}
