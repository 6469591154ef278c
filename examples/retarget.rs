//! The standard mannequin's walk played on the stocky one (other bone
//! names, other proportions) by `Retarget`.
//!
//! `cargo run --example retarget --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::color::palettes::css;
use bevy::gltf::GltfAssetLabel;
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::mannequin::MannequinSpec;
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::{HumanoidBone, Retarget, RetargetState, direction_child};
use support::{
    ExampleSupportPlugin, OrbitCamera, StatusText, default_plugins, play_below,
    spawn_camera_and_lights, spawn_help, spawn_status_line,
};

fn main() {
    App::new()
        .add_plugins((
            default_plugins("bevy_ik_rig: retarget"),
            IkPlugin,
            ExampleSupportPlugin,
        ))
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (start_when_ready, toggle_compensation, update_status),
        )
        .add_systems(PostUpdate, draw_limbs.after(TransformSystems::Propagate))
        .run();
}

/// Which character a scene holder is.
#[derive(Component, Clone, Copy, PartialEq, Eq)]
enum Role {
    Source,
    Target,
}

/// Set by the scenes' ready observers.
#[derive(Component)]
struct Ready;

fn setup(
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(0.0, 0.85, 0.0),
            distance: 3.6,
            yaw: 0.5,
            pitch: -0.15,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   C: raw transfer / full retarget",
    );
    spawn_status_line(&mut commands);
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(30.0, 30.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.45, 0.5, 0.45))),
    ));
    for (role, spec, x) in [
        (Role::Source, MannequinSpec::standard(), -0.7),
        (Role::Target, MannequinSpec::stocky(), 0.7),
    ] {
        let scene =
            asset_server.load(GltfAssetLabel::Scene(0).from_asset(format!("{}.glb", spec.name)));
        commands
            .spawn((
                Name::new(spec.name),
                WorldAssetRoot(scene),
                Transform::from_xyz(x, 0.0, 0.0),
                role,
            ))
            .observe(|ready: On<WorldInstanceReady>, mut commands: Commands| {
                commands.entity(ready.entity).insert(Ready);
            });
    }
}

/// Once both characters are in the world: the source walks, the target
/// follows it.
fn start_when_ready(
    mut commands: Commands,
    holders: Query<(Entity, &Role), With<Ready>>,
    started: Query<(), With<Retarget>>,
    asset_server: Res<AssetServer>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut players: Query<(Entity, &mut AnimationPlayer)>,
    children: Query<&Children>,
) {
    if !started.is_empty() || holders.iter().count() < 2 {
        return;
    }
    let find = |role| {
        holders
            .iter()
            .find(|(_, r)| **r == role)
            .map(|(e, _)| e)
            .unwrap()
    };
    let (source, target) = (find(Role::Source), find(Role::Target));
    // The rest poses are taken now, before the source moves.
    commands.entity(target).insert(Retarget::from(source));
    let walk = asset_server.load(GltfAssetLabel::Animation(0).from_asset("mannequin.glb"));
    play_below(
        &mut commands,
        source,
        walk,
        &mut graphs,
        &mut players,
        &children,
    );
}

fn toggle_compensation(keys: Res<ButtonInput<KeyCode>>, mut retargets: Query<&mut Retarget>) {
    if keys.just_pressed(KeyCode::KeyC) {
        for mut retarget in &mut retargets {
            retarget.settings.compensate = !retarget.settings.compensate;
        }
    }
}

fn update_status(
    retargets: Query<(&Retarget, &RetargetState)>,
    mut text: Query<&mut Text, With<StatusText>>,
) {
    let Ok(mut text) = text.single_mut() else {
        return;
    };
    text.0 = match retargets.single() {
        Ok((retarget, state)) => format!(
            "{}   problem: {}",
            if retarget.settings.compensate {
                "full retarget: rest-pose compensation, limb directions, scaled hips"
            } else {
                "raw transfer: local rotations copied"
            },
            state.problem().map_or("none".into(), |p| format!("{p:?}"))
        ),
        Err(_) => "loading mannequin.glb and stocky.glb ...".into(),
    };
}

/// Each character's limbs as lines: source orange, target blue.
fn draw_limbs(
    mut gizmos: Gizmos,
    retargets: Query<&RetargetState>,
    transforms: Query<&GlobalTransform>,
) {
    for state in &retargets {
        let (Some((source_bones, target_bones)), Some((source, target))) =
            (state.bones(), state.skeletons())
        else {
            continue;
        };
        for (bones, skeleton, color) in [
            (source_bones, source, css::ORANGE),
            (target_bones, target, css::DEEP_SKY_BLUE),
        ] {
            for bone in HumanoidBone::ALL {
                let (Some(from), Some(to)) = (
                    skeleton.bone(bone),
                    direction_child(bone).and_then(|c| skeleton.bone(c)),
                ) else {
                    continue;
                };
                if let (Ok(a), Ok(b)) = (transforms.get(bones[from]), transforms.get(bones[to])) {
                    gizmos.line(a.translation(), b.translation(), color);
                }
            }
        }
    }
}
