//! Foot planting on characters as Blender users export them (issue 16):
//! the three Quaternius files in `../shared/assets/quaternius/`, whose
//! feet are IK control bones outside the legs (`Foot.L` under the
//! armature, `IKFrontLeg.L` carrying a hoof) and whose armature is scaled
//! x100. Each test walks a character in place on a 12 degree slope or on
//! a step, with planting off and on, and prints its figures. Skipped, with
//! a message, when `../shared/assets` is absent.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::foot_planting::{
    FootControl, FootPlanting, FootPlantingLeg, FootPlantingPlugin, FootPlantingState, HeightField,
    HeightFieldGround,
};
use bevy_ik_rig::set_up::PlantHumanoidFeet;
use common::*;
use std::path::PathBuf;

fn quaternius() -> Option<PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
    if dir.join("quaternius/Character.glb").exists() {
        Some(dir.canonicalize().unwrap())
    } else {
        println!("skipping: ../shared/assets/quaternius (third-party test characters) is not here");
        None
    }
}

/// A character and the clip it plays.
struct Character {
    file: &'static str,
    clip: &'static str,
    pelvis: &'static str,
    /// Per leg: hip, knee, (hock,) ankle, and last the bone that carries
    /// the foot.
    legs: Vec<Vec<&'static str>>,
}

/// The ground under the character.
#[derive(Clone, Copy, Debug)]
enum Terrain {
    /// Rising 12 degrees along +Z.
    Slope,
    /// A step up of 6 % of the leg length for `x > 0` (the left foot).
    Step,
}

impl Terrain {
    fn field(self, leg_length: f32) -> HeightField {
        match self {
            Self::Slope => HeightField::new(|p: Vec2| 12f32.to_radians().tan() * p.y),
            Self::Step => HeightField::new(
                move |p: Vec2| {
                    if p.x > 0.0 { 0.06 * leg_length } else { 0.0 }
                },
            ),
        }
    }
}

/// One frame, per leg: the ankle's world pose, the foot bone's, and where
/// each joint hip to ankle is.
#[derive(Clone)]
struct LegFrame {
    ankle: Transform,
    foot: Transform,
    joints: Vec<Vec3>,
}

/// The bend at each inner joint, signed about world X (the characters
/// face +Z, so legs bend about X); `None` where a joint is nearly straight.
fn bend_signs(joints: &[Vec3]) -> Vec<Option<f32>> {
    (1..joints.len() - 1)
        .map(|joint| {
            let before = (joints[joint] - joints[joint - 1]).normalize();
            let after = (joints[joint + 1] - joints[joint]).normalize();
            let sine = before.cross(after).dot(Vec3::X);
            (sine.abs() > 0.05).then_some(sine.signum())
        })
        .collect()
}

/// The foot bone's offset from the ankle, in the ankle's frame (position,
/// world units; rotation).
fn offset(frame: &LegFrame) -> (Vec3, Quat) {
    let inverse = frame.ankle.rotation.inverse();
    (
        inverse * (frame.foot.translation - frame.ankle.translation),
        inverse * frame.foot.rotation,
    )
}

struct Run {
    frames: Vec<Vec<LegFrame>>,
    leg_length: f32,
    reports: Vec<Option<Entity>>,
    foot_entities: Vec<Entity>,
    errors: Vec<f32>,
}

/// How a run plants the feet.
enum Planting<'a> {
    Off,
    /// A `FootPlanting` written here with these foot heights.
    ByHand(&'a [f32], FootControl),
    /// The rig `PlantHumanoidFeet` sets up.
    OneCall,
}

/// Plays `character` for `frames` frames on `terrain`, planted as
/// `planting` says.
fn run(
    dir: &std::path::Path,
    character: &Character,
    terrain: Terrain,
    planting: Planting,
    frames: usize,
) -> Run {
    let mut app = gltf_app(dir, |app| {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
    });
    let (root, gltf) = spawn_gltf_scene(&mut app, character.file);
    let clip = gltf_clip(&app, &gltf, character.clip);
    let player = player_below(&mut app, root).expect("an AnimationPlayer");
    play_on_player(&mut app, player, clip);
    let named = |app: &mut App, name: &str| {
        find_named(app, root, name).unwrap_or_else(|| panic!("no bone {name}"))
    };
    let legs: Vec<Vec<Entity>> = character
        .legs
        .iter()
        .map(|names| names.iter().map(|name| named(&mut app, name)).collect())
        .collect();
    app.update();
    let at = |app: &App, e| app.world().get::<GlobalTransform>(e).unwrap().translation();
    let joints = &legs[0][..legs[0].len() - 1];
    let leg_length: f32 = joints
        .windows(2)
        .map(|bone| at(&app, bone[0]).distance(at(&app, bone[1])))
        .sum();
    app.insert_resource(terrain.field(leg_length));
    if let Planting::OneCall = &planting {
        app.world_mut()
            .entity_mut(root)
            .insert(PlantHumanoidFeet::default());
    }
    if let Planting::ByHand(heights, foot_control) = &planting {
        app.world_mut().entity_mut(root).insert(FootPlanting {
            pelvis: character.pelvis.into(),
            legs: character
                .legs
                .iter()
                .zip(*heights)
                .map(|(names, height)| FootPlantingLeg {
                    foot_height: Some(*height),
                    foot_control: foot_control.clone(),
                    ..match names[..] {
                        [hip, knee, ankle, _] => FootPlantingLeg::named(hip, knee, ankle),
                        [hip, knee, hock, ankle, _] => {
                            FootPlantingLeg::named_digitigrade(hip, knee, hock, ankle)
                        }
                        _ => panic!("a leg of {names:?}"),
                    }
                })
                .collect(),
            ..FootPlanting::scaled(leg_length)
        });
    }
    let mut recorded = Vec::new();
    let mut errors = vec![0.0f32; legs.len()];
    for _ in 0..frames {
        app.update();
        assert_all_transforms_finite(&mut app);
        let pose = |e| {
            app.world()
                .get::<GlobalTransform>(e)
                .unwrap()
                .compute_transform()
        };
        recorded.push(
            legs.iter()
                .map(|bones| {
                    let (joints, foot) = bones.split_at(bones.len() - 1);
                    LegFrame {
                        ankle: pose(*joints.last().unwrap()),
                        foot: pose(foot[0]),
                        joints: joints
                            .iter()
                            .map(|&joint| pose(joint).translation)
                            .collect(),
                    }
                })
                .collect(),
        );
        if let Some(state) = app.world().get::<FootPlantingState>(root) {
            assert_eq!(state.problem(), None, "{}", character.file);
            for (error, leg) in errors.iter_mut().zip(state.legs()) {
                *error = error.max(leg.error);
            }
        }
    }
    let (reports, foot_entities) = match app.world().get::<FootPlantingState>(root) {
        Some(state) => (
            state.legs().iter().map(|leg| leg.foot_control).collect(),
            state.foot_controls().collect(),
        ),
        None => (Vec::new(), Vec::new()),
    };
    Run {
        frames: recorded,
        leg_length,
        reports,
        foot_entities,
        errors,
    }
}

/// The lowest ankle height above the ground of each leg with planting off
/// (on flat ground under the animation: the floor is y = 0 at the root).
fn lowest_ankles(run: &Run) -> Vec<f32> {
    (0..run.frames[0].len())
        .map(|leg| {
            run.frames
                .iter()
                .map(|frame| frame[leg].ankle.translation.y)
                .fold(f32::INFINITY, f32::min)
        })
        .collect()
}

/// Runs `character` on `terrain` off and on; checks the foot bones follow
/// the legs and the planted ankles touch the ground.
fn check(dir: &std::path::Path, name: &str, character: &Character, terrain: Terrain) {
    check_planted(dir, name, character, terrain, false);
}

/// [`check`], planting with the rig `PlantHumanoidFeet` sets up (foot
/// heights from the bind pose) when `one_call`.
fn check_planted(
    dir: &std::path::Path,
    name: &str,
    character: &Character,
    terrain: Terrain,
    one_call: bool,
) {
    let frames = 180;
    let off = run(dir, character, terrain, Planting::Off, frames);
    let heights = lowest_ankles(&off);
    let planting = if one_call {
        Planting::OneCall
    } else {
        Planting::ByHand(&heights, FootControl::Auto)
    };
    let on = run(dir, character, terrain, planting, frames);
    // What planting did before foot controls (0106210): the foot bone
    // stays where the animation put it.
    let left_behind = run(
        dir,
        character,
        terrain,
        Planting::ByHand(&heights, FootControl::Off),
        frames,
    );
    let before = off
        .frames
        .iter()
        .zip(&left_behind.frames)
        .flat_map(|(a, b)| a.iter().zip(b))
        .map(|(a, b)| offset(a).0.distance(offset(b).0) / off.leg_length)
        .fold(0.0f32, f32::max);
    let leg = off.leg_length;
    let field = terrain.field(leg);
    // Each foot bone was found by itself, and named in the leg's report.
    assert_eq!(on.reports.len(), character.legs.len());
    assert!(
        on.reports.iter().all(Option::is_some),
        "{name}: a leg found no foot control: {:?}",
        on.reports
    );
    assert_eq!(on.foot_entities.len(), character.legs.len());
    // The foot bone's offset from the ankle: as the animation has it.
    let mut worst_offset = 0.0f32;
    let mut worst_turn = 0.0f32;
    // Contact: a stance ankle (within 4 % of the leg of its lowest) stands
    // as high above the ground as the animation has it above the floor.
    let threshold = 0.04 * leg;
    let mut worst_contact = 0.0f32;
    let mut stance = 0;
    let mut flipped = 0;
    let mut bends = 0;
    for (frame_off, frame_on) in off.frames.iter().zip(&on.frames) {
        for (index, (a, b)) in frame_off.iter().zip(frame_on).enumerate() {
            for (was, now) in bend_signs(&a.joints).iter().zip(bend_signs(&b.joints)) {
                if let (Some(was), Some(now)) = (was, now) {
                    bends += 1;
                    flipped += usize::from(*was != now);
                }
            }
            let (position_off, rotation_off) = offset(a);
            let (position_on, rotation_on) = offset(b);
            worst_offset = worst_offset.max(position_off.distance(position_on) / leg);
            let turn = bevy_ik_rig::solvers::rotation_angle_between(rotation_off, rotation_on);
            worst_turn = worst_turn.max(turn);
            let above_floor = a.ankle.translation.y;
            if above_floor <= heights[index] + threshold {
                stance += 1;
                let ankle = b.ankle.translation;
                let above_ground = ankle.y - field.height(ankle.x, ankle.z);
                // The sole turned to a slope lifts the ankle by its height
                // times (1 / cos - 1): allowed.
                let tilt = heights[index] * (1.0 / 12f32.to_radians().cos() - 1.0);
                worst_contact = worst_contact.max((above_ground - above_floor).abs() - tilt);
            }
        }
    }
    let tolerance = 0.01 * leg / 0.9;
    println!(
        "{name}: leg {leg:.3}, {stance} stance samples: foot bone offset from the ankle differs from the animation's by at most {:.4} % of the leg ({worst_turn:.2e} rad; {:.2} % with FootControl::Off); contact max {worst_contact:.4} (tolerance {tolerance:.4}); {flipped} of {bends} bends flipped; solver error max {:?}",
        100.0 * worst_offset,
        100.0 * before,
        on.errors
    );
    assert!(stance > 30, "{name}: too few stance samples");
    assert_eq!(
        flipped, 0,
        "{name}: a joint bent the other way than the animation's"
    );
    assert!(
        worst_offset <= 0.005,
        "{name}: a foot bone came off its leg by {} % of the leg length",
        100.0 * worst_offset
    );
    assert!(
        worst_turn < 1e-3,
        "{name}: a foot bone turned {worst_turn} rad off its leg"
    );
    assert!(
        worst_contact <= tolerance,
        "{name}: a stance ankle was {worst_contact} off the ground"
    );
}

fn humanoid() -> Character {
    Character {
        file: "quaternius/Character.glb",
        clip: "CharacterArmature|Walk",
        pelvis: "Body",
        legs: vec![
            vec!["UpperLeg.L", "LowerLeg.L", "LowerLeg.L_end", "Foot.L"],
            vec!["UpperLeg.R", "LowerLeg.R", "LowerLeg.R_end", "Foot.R"],
        ],
    }
}

#[test]
fn character_walks_on_a_slope_with_its_foot_bones_on_its_legs() {
    let Some(dir) = quaternius() else { return };
    check(&dir, "Character Walk, slope", &humanoid(), Terrain::Slope);
}

/// The walk on the slope planted with the rig `PlantHumanoidFeet` sets up
/// from the bone names (legs ending at the shins' `_end` bones, the foot
/// control bones found by themselves) and the bind pose.
#[test]
fn character_walks_on_a_slope_planted_with_the_one_call_rig() {
    let Some(dir) = quaternius() else { return };
    check_planted(
        &dir,
        "Character Walk, slope, one-call rig",
        &humanoid(),
        Terrain::Slope,
        true,
    );
}

#[test]
fn character_runs_and_idles_on_a_step_with_its_foot_bones_on_its_legs() {
    let Some(dir) = quaternius() else { return };
    for clip in ["CharacterArmature|Run", "CharacterArmature|Idle_Neutral"] {
        let character = Character { clip, ..humanoid() };
        check(
            &dir,
            &format!("Character {clip}, step"),
            &character,
            Terrain::Step,
        );
    }
}

fn shiba_inu(clip: &'static str) -> Character {
    Character {
        file: "quaternius/ShibaInu.glb",
        clip,
        pelvis: "Body",
        legs: vec![
            vec![
                "FrontUpperLeg.L",
                "FrontLowerLeg.L",
                "FrontLowerLeg.L_end",
                "IKFrontLeg.L",
            ],
            vec![
                "FrontUpperLeg.R",
                "FrontLowerLeg.R",
                "FrontLowerLeg.R_end",
                "IKFrontLeg.R",
            ],
            vec![
                "BackLeg.L",
                "BackUpperLeg.L",
                "BackLowerLeg.L",
                "BackLowerLeg.L_end",
                "IKBackLeg.L",
            ],
            vec![
                "BackLeg.R",
                "BackUpperLeg.R",
                "BackLowerLeg.R",
                "BackLowerLeg.R_end",
                "IKBackLeg.R",
            ],
        ],
    }
}

#[test]
fn shiba_inu_walks_on_four_legs_hind_legs_of_three_segments() {
    let Some(dir) = quaternius() else { return };
    check(
        &dir,
        "ShibaInu Walk, four legs, slope",
        &shiba_inu("AnimalArmature|Walk"),
        Terrain::Slope,
    );
    check(
        &dir,
        "ShibaInu Idle, four legs, step",
        &shiba_inu("AnimalArmature|Idle"),
        Terrain::Step,
    );
}

fn leela(clip: &'static str) -> Character {
    Character {
        file: "quaternius/Leela.glb",
        clip,
        pelvis: "Body",
        legs: vec![
            vec![
                "UpperLeg.L",
                "MidLeg.L",
                "LowerLeg.L",
                "FootBack.L",
                "Foot.L",
            ],
            vec![
                "UpperLeg.R",
                "MidLeg.R",
                "LowerLeg.R",
                "FootBack.R",
                "Foot.R",
            ],
        ],
    }
}

#[test]
fn leela_walks_and_runs_on_legs_of_three_segments() {
    let Some(dir) = quaternius() else { return };
    check(&dir, "Leela Walk, slope", &leela("Walk"), Terrain::Slope);
    check(&dir, "Leela Run, step", &leela("Run"), Terrain::Step);
}

/// `Character.glb` turned under a controller that carries
/// `PlantHumanoidFeet`: its legs end at the shins' `_end` leaves, so no
/// ankle has a toe; the way it faces is read from its hips (left from
/// right), in the controller's frame. Before,
/// a rig with no toe took +Z whatever way the model faced: turned half
/// round, its straight knees were bent toward its back.
#[test]
fn a_one_call_rig_of_toeless_legs_faces_the_way_the_model_does() {
    let Some(dir) = quaternius() else { return };
    // (And under a controller mirrored along X: the rig's forward is read
    // back through the mirror, so it is the model's own +Z.)
    for (turn, mirror) in [(0.0, false), (core::f32::consts::PI, false), (0.0, true)] {
        let mut app = gltf_app(&dir, |app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::flat(0.0));
        });
        let (root, _) = spawn_gltf_scene(&mut app, "quaternius/Character.glb");
        let scale = if mirror {
            Vec3::new(-1.0, 1.0, 1.0)
        } else {
            Vec3::ONE
        };
        let controller = app.world_mut().spawn(Transform::from_scale(scale)).id();
        app.world_mut().entity_mut(root).insert((
            ChildOf(controller),
            Transform::from_rotation(Quat::from_rotation_y(turn)),
        ));
        app.world_mut()
            .entity_mut(controller)
            .insert(PlantHumanoidFeet::default());
        for _ in 0..5 {
            app.update();
        }
        let forward = app
            .world()
            .get::<FootPlanting>(controller)
            .expect("a rig set up")
            .forward;
        // The model faces +Z in its file (its left hip at +X; its foot
        // controls point out, 30 and 60 degrees off it, so they do not
        // tell), turned under the controller.
        let face = Quat::from_rotation_y(turn) * Vec3::Z;
        println!("turned {turn}, mirrored {mirror}: forward {forward}, the model faces {face}");
        assert!(
            forward.angle_between(face) < 0.05,
            "turned {turn}, mirrored {mirror}"
        );
    }
}

/// `Character.glb` set up by `PlantHumanoidFeet` with its sword hidden by
/// a zero scale (the first skinned mesh of the file, whose skin binds the
/// legs too): the legs measure as with the sword shown, from the body's
/// skin. Before, the sword's flattened frame was judged by the fit of its
/// joints, the root's frame won, and the legs measured 0.007 m (a hundred
/// times short), with rays 4 mm long, reported only later as no ground.
#[test]
fn a_one_call_rig_measures_its_legs_with_a_skinned_prop_hidden() {
    let Some(dir) = quaternius() else { return };
    let rig = |hide_sword: bool| {
        let mut app = gltf_app(&dir, |app| {
            app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default())
                .insert_resource(HeightField::flat(0.0));
        });
        let (root, _) = spawn_gltf_scene(&mut app, "quaternius/Character.glb");
        if hide_sword {
            let sword = find_named(&mut app, root, "Sword").expect("Character.glb's Sword");
            app.world_mut().get_mut::<Transform>(sword).unwrap().scale = Vec3::ZERO;
        }
        app.world_mut()
            .entity_mut(root)
            .insert(PlantHumanoidFeet::default());
        for _ in 0..3 {
            app.update();
        }
        app.world()
            .get::<FootPlanting>(root)
            .expect("a rig set up")
            .clone()
    };
    let (shown, hidden) = (rig(false), rig(true));
    println!(
        "rays {} with the sword shown, {} hidden; foot heights {:?} and {:?}",
        shown.ray_above,
        hidden.ray_above,
        shown
            .legs
            .iter()
            .map(|leg| leg.foot_height)
            .collect::<Vec<_>>(),
        hidden
            .legs
            .iter()
            .map(|leg| leg.foot_height)
            .collect::<Vec<_>>()
    );
    assert!((shown.ray_above - hidden.ray_above).abs() < 1e-5 * shown.ray_above);
}
