//! Look-at and aim with `AimIk`: one mannequin walks in place, its chest,
//! neck and head following a target that flies around it (clamped to what
//! a neck can do, speed-limited, kept level), and its eyes (two eyeballs
//! hung in the head, each a one-joint `AimIk` aimed after the head has
//! turned) taking the rest of the way, within their own cone; a second one points a rod
//! held in its right hand at the same target, chest, shoulder and arm
//! turning, while its left hand holds the rod's rear end with a
//! `TwoBoneIk` (the aim runs first, so the hand reaches the rod where the
//! aim put it). When `../shared/assets` is there, Quaternius's Character
//! (a Blender export, armature scaled x100) walks beside them, its chest,
//! neck and head following the target too.
//!
//! `cargo run --example look_at --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits;
//! `-- --face` starts with the camera on the first mannequin's face)

#[path = "support/mod.rs"]
mod support;

use bevy::color::palettes::css;
use bevy::gltf::{Gltf, GltfAssetLabel};
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use support::{
    ExampleArgs, ExampleSupportPlugin, OrbitCamera, StatusText, default_plugins, play_below,
    spawn_camera_and_lights, spawn_help, spawn_status_line,
};

fn main() {
    let mut app = App::new();
    // The third-party character, read in place (never copied into assets/).
    app.register_asset_source(
        "shared",
        bevy::asset::io::AssetSourceBuilder::platform_default(SHARED_ASSETS, None),
    );
    app.add_plugins((
        default_plugins("bevy_ik_rig: look at"),
        IkPlugin,
        IkPanelPlugin,
        ExampleSupportPlugin,
    ))
    .add_systems(Startup, setup)
    .add_systems(Update, (fly_target, toggle_aim, update_status))
    .run();
}

/// Where the third-party characters are, beside the project.
const SHARED_ASSETS: &str = "../shared/assets";
/// The third-party character that walks behind the two mannequins.
const GUEST: &str = "quaternius/Character.glb";

/// The guest's file, for its named clips.
#[derive(Resource)]
struct GuestFile(Handle<Gltf>);

/// The target every character looks and aims at.
#[derive(Component)]
struct Flier;

/// Which character a scene holder is.
#[derive(Component, Clone, Copy, PartialEq)]
enum Role {
    Looker,
    Aimer,
}

fn setup(
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    args: Res<ExampleArgs>,
) {
    let camera = if args.flags.iter().any(|flag| flag == "--face") {
        // In front of the first mannequin's head, to see its eyes.
        OrbitCamera {
            focus: Vec3::new(-0.7, 1.75, 0.2),
            distance: 1.3,
            yaw: 0.25,
            pitch: -0.05,
        }
    } else {
        OrbitCamera {
            focus: Vec3::new(0.2, 1.3, 0.6),
            distance: 5.0,
            yaw: 0.9,
            pitch: -0.15,
        }
    };
    spawn_camera_and_lights(&mut commands, camera);
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   A: aim on/off   G: gizmos   P: panel",
    );
    spawn_status_line(&mut commands);
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(30.0, 30.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.32, 0.36, 0.3))),
    ));
    let glow = css::GOLD;
    commands.spawn((
        Flier,
        Mesh3d(meshes.add(Sphere::new(0.06))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: glow.into(),
            emissive: (glow * 3.0).into(),
            ..default()
        })),
        Transform::from_xyz(0.0, 1.6, 1.5),
    ));
    let scene = asset_server.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
    for (role, x) in [(Role::Looker, -0.7), (Role::Aimer, 0.7)] {
        commands
            .spawn((
                role,
                WorldAssetRoot(scene.clone()),
                Transform::from_xyz(x, 0.0, 0.0),
            ))
            .observe(set_up_character);
    }
    let guest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(SHARED_ASSETS)
        .join(GUEST);
    if guest.exists() {
        let file = format!("shared://{GUEST}");
        commands.insert_resource(GuestFile(asset_server.load(file.clone())));
        commands
            .spawn((
                WorldAssetRoot(asset_server.load(GltfAssetLabel::Scene(0).from_asset(file))),
                Transform::from_xyz(-1.9, 0.0, 0.3),
            ))
            .observe(set_up_guest);
    } else {
        info!("{SHARED_ASSETS}/{GUEST} is not here: showing the project's own mannequins only");
    }
}

/// Once the guest is in the world: its walk, and its head's aim, its axes
/// found from the head's rest pose (whatever the rig's bone axes are).
#[allow(clippy::too_many_arguments)]
fn set_up_guest(
    ready: On<WorldInstanceReady>,
    mut commands: Commands,
    file: Res<GuestFile>,
    gltfs: Res<Assets<Gltf>>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut players: Query<(Entity, &mut AnimationPlayer)>,
    children: Query<&Children>,
    names: Query<&Name>,
    rest: Query<(&Transform, Option<&ChildOf>)>,
    flier: Single<Entity, With<Flier>>,
) {
    let root = ready.entity;
    let walk = gltfs
        .get(&file.0)
        .and_then(|gltf| gltf.named_animations.get("CharacterArmature|Walk"));
    let Some(walk) = walk else {
        warn!("{GUEST} has no `CharacterArmature|Walk` clip: the guest stands still");
        return;
    };
    play_below(
        &mut commands,
        root,
        walk.clone(),
        &mut graphs,
        &mut players,
        &children,
    );
    let head = children
        .iter_descendants(root)
        .find(|entity| names.get(*entity).is_ok_and(|n| n.as_str() == "Head"));
    let Some(head) = head else {
        warn!("{GUEST} has no `Head` bone: the guest does not look");
        return;
    };
    // The head's world rotation at rest (transforms are not propagated yet:
    // its ancestors' rotations, composed).
    let mut rotation = Quat::IDENTITY;
    let mut bone = Some(head);
    while let Some((transform, parent)) = bone.and_then(|entity| rest.get(entity).ok()) {
        rotation = transform.rotation * rotation;
        bone = parent.map(ChildOf::parent);
    }
    // The character faces +Z; its eyes 7 cm above and 10 cm ahead of the
    // head joint (world units, in the head's axes).
    let local = rotation.inverse();
    commands.entity(head).insert(AimIk {
        target: IkTarget::Entity(*flier),
        chain_length: 3, // chest, neck, head
        axis: AimAxis {
            forward: local * Vec3::Z,
            up: local * Vec3::Y,
            offset: local * Vec3::new(0.0, 0.07, 0.1),
        },
        clamp: AimClamp::cone(75f32.to_radians()),
        world_up: Some(Vec3::Y),
        max_speed: 300f32.to_radians(),
        ..default()
    });
}

/// Once a character's scene is in the world: its clip, and its aim.
#[allow(clippy::too_many_arguments)]
fn set_up_character(
    ready: On<WorldInstanceReady>,
    mut commands: Commands,
    roles: Query<&Role>,
    asset_server: Res<AssetServer>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut players: Query<(Entity, &mut AnimationPlayer)>,
    children: Query<&Children>,
    names: Query<&Name>,
    flier: Single<Entity, With<Flier>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let root = ready.entity;
    let Ok(&role) = roles.get(root) else {
        return;
    };
    // The looker walks in place; the aimer stands (the idle clip).
    let clip = if role == Role::Looker { 0 } else { 1 };
    let clip = asset_server.load(GltfAssetLabel::Animation(clip).from_asset("mannequin.glb"));
    play_below(
        &mut commands,
        root,
        clip,
        &mut graphs,
        &mut players,
        &children,
    );
    let bone = |name: &str| {
        children
            .iter_descendants(root)
            .find(|entity| names.get(*entity).is_ok_and(|n| n.as_str() == name))
    };
    let target = IkTarget::Entity(*flier);
    match role {
        Role::Looker => {
            let Some(head) = bone("head") else { return };
            // The mannequin's bones rest with no rotation, facing +Z.
            commands.entity(head).insert(AimIk {
                target,
                chain_length: 3, // chest, neck, head
                axis: AimAxis {
                    forward: Vec3::Z,
                    up: Vec3::Y,
                    offset: Vec3::new(0.0, 0.09, 0.1), // the eyes
                },
                clamp: AimClamp {
                    cone: 80f32.to_radians(),
                    pitch: 45f32.to_radians(),
                    ..AimClamp::NONE
                },
                world_up: Some(Vec3::Y),
                max_speed: 300f32.to_radians(),
                ..default()
            });
            // Eyeballs in the face, each turning its pupil (its +Z) to the
            // target: aimed after the head they hang in, from its turned
            // pose, and held within 35 degrees of where the head looks.
            let (eyeball, white) = (
                meshes.add(Sphere::new(0.022)),
                materials.add(Color::srgb(0.95, 0.95, 0.92)),
            );
            let (pupil, black) = (
                meshes.add(Sphere::new(0.011)),
                materials.add(Color::srgb(0.05, 0.05, 0.08)),
            );
            for (name, side) in [("eye.L", 0.04), ("eye.R", -0.04)] {
                commands
                    .spawn((
                        Name::new(name),
                        Mesh3d(eyeball.clone()),
                        MeshMaterial3d(white.clone()),
                        Transform::from_xyz(side, 0.1, 0.1),
                        ChildOf(head),
                        AimIk {
                            target,
                            axis: AimAxis {
                                forward: Vec3::Z,
                                up: Vec3::Y,
                                offset: Vec3::ZERO,
                            },
                            clamp: AimClamp::cone(35f32.to_radians()),
                            ..default()
                        },
                    ))
                    .with_child((
                        Mesh3d(pupil.clone()),
                        MeshMaterial3d(black.clone()),
                        Transform::from_xyz(0.0, 0.0, 0.016),
                    ));
            }
        }
        Role::Aimer => {
            let (Some(right_hand), Some(left_hand)) = (bone("hand.R"), bone("hand.L")) else {
                return;
            };
            // A rod through the right hand along the arm (the hand's -Y; the
            // arm hangs in the rest pose), held like a rifle: its rear end
            // runs back under the forearm, where the left hand holds it.
            // The chest, the shoulder and the arm turn to point it.
            let (front, back) = (0.45, 0.3);
            commands.spawn((
                Mesh3d(meshes.add(Cylinder::new(0.025, front + back))),
                MeshMaterial3d(materials.add(Color::srgb(0.75, 0.35, 0.1))),
                Transform::from_xyz(0.0, -0.5 * (front - back), 0.05),
                ChildOf(right_hand),
            ));
            let grip = commands
                .spawn((
                    Transform::from_xyz(0.0, back - 0.04, 0.05),
                    Visibility::default(),
                    ChildOf(right_hand),
                ))
                .id();
            commands.entity(right_hand).insert(AimIk {
                target,
                chain_length: 5, // chest, shoulder, upper arm, forearm, hand
                axis: AimAxis {
                    forward: Vec3::NEG_Y,
                    up: Vec3::X,
                    offset: Vec3::new(0.0, 0.0, 0.05), // the rod's line
                },
                shares: vec![3.0, 0.5, 4.0, 1.0, 0.5],
                max_speed: 400f32.to_radians(),
                ..default()
            });
            commands.entity(left_hand).insert(TwoBoneIk {
                target: IkTarget::Entity(grip),
                pole: Some(IkPole::Direction(Vec3::new(-1.0, -1.0, 0.0))),
                ..default()
            });
        }
    }
}

/// The target flies a loop around and over the two characters.
fn fly_target(time: Res<Time>, mut flier: Single<&mut Transform, With<Flier>>) {
    let t = time.elapsed_secs() * 0.6;
    flier.translation = Vec3::new(
        1.8 * t.sin(),
        1.6 + 0.5 * (1.7 * t).sin(),
        1.6 + 0.8 * t.cos(),
    );
}

/// A switches every aim on and off.
fn toggle_aim(keys: Res<ButtonInput<KeyCode>>, mut aims: Query<&mut AimIk>) {
    if keys.just_pressed(KeyCode::KeyA) {
        for mut aim in &mut aims {
            aim.enabled = !aim.enabled;
        }
    }
}

fn update_status(
    aims: Query<(&AimIk, &IkChainState, Option<&Name>)>,
    mut status: Single<&mut Text, With<StatusText>>,
) {
    let lines: Vec<String> = aims
        .iter()
        .map(|(aim, state, name)| {
            format!(
                "{} ({} joints): {} (miss {:.1} cm){}",
                name.map_or("aim", Name::as_str),
                aim.chain_length,
                if !aim.enabled {
                    "off"
                } else if state.aim_clamped() {
                    "clamped"
                } else {
                    "on target"
                },
                state.error() * 100.0,
                state
                    .problem()
                    .map(|p| format!(", {p:?}"))
                    .unwrap_or_default()
            )
        })
        .collect();
    status.0 = lines.join("   ");
}
