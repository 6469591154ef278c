//! What every example shares: an orbit camera, a line of key help, bone
//! meshes, G and P for the gizmos and the tuning panel, and a
//! `--screenshot PATH` mode that renders some frames, saves a
//! PNG and exits (how the examples are checked under Xvfb).
#![allow(dead_code)]

use bevy::input::mouse::MouseScrollUnit;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_egui::EguiGlobalSettings;
use bevy_egui::input::egui_wants_any_pointer_input;
use bevy_ik_rig::debug::IkDebugSettings;
use bevy_ik_rig::panel::IkPanel;
use std::path::PathBuf;

/// Command-line options every example takes.
#[derive(Resource, Clone, Debug, Default)]
pub struct ExampleArgs {
    /// Write a screenshot here after `frames` frames, then exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to render before the screenshot.
    pub frames: u32,
    /// Other `--flags` (an example's own options).
    pub flags: Vec<String>,
}

/// The examples' own flags, and the example each is for.
const EXAMPLE_FLAGS: [(&str, &str); 3] = [
    ("--avian", "foot_planting"),
    ("--kaykit", "retarget"),
    ("--face", "look_at"),
];

impl ExampleArgs {
    /// Reads `--screenshot PATH` and `--frames N` (default 90) and the
    /// examples' flags, once (what it ignores is told once).
    pub fn from_env() -> Self {
        static ARGS: std::sync::OnceLock<ExampleArgs> = std::sync::OnceLock::new();
        ARGS.get_or_init(Self::parse).clone()
    }

    fn parse() -> Self {
        let mut args = Self {
            screenshot: None,
            frames: 90,
            flags: Vec::new(),
        };
        let mut words = std::env::args().skip(1);
        while let Some(word) = words.next() {
            match word.as_str() {
                "--screenshot" => args.screenshot = Some(screenshot_path(words.next())),
                "--frames" => {
                    args.frames = words
                        .next()
                        .and_then(|n| n.parse().ok())
                        .unwrap_or(args.frames)
                }
                flag if flag.starts_with("--") => {
                    if !EXAMPLE_FLAGS.iter().any(|(known, _)| *known == flag) {
                        let known: Vec<String> = EXAMPLE_FLAGS
                            .iter()
                            .map(|(flag, example)| format!("{flag} ({example})"))
                            .collect();
                        eprintln!(
                            "ignoring unknown flag {flag:?} (known: --screenshot PATH, --frames N, {})",
                            known.join(", ")
                        );
                    }
                    args.flags.push(flag.to_string());
                }
                other => {
                    eprintln!("ignoring argument {other:?} (known: --screenshot PATH, --frames N)")
                }
            }
        }
        args
    }
}

/// The path given to `--screenshot`, checked before any frame is drawn (a
/// screenshot that cannot be written would be found out only after the
/// frames are rendered, with an error in the log): a `.png` file, in a
/// directory made if missing. Exits with a message if it is not one.
fn screenshot_path(given: Option<String>) -> PathBuf {
    let refuse = |why: &str| -> ! {
        eprintln!("--screenshot PATH: {why}");
        std::process::exit(2)
    };
    let Some(path) = given
        .filter(|given| !given.starts_with("--"))
        .map(PathBuf::from)
    else {
        refuse("no path given (e.g. --screenshot /tmp/shot.png)");
    };
    if !path
        .extension()
        .is_some_and(|extension| extension.eq_ignore_ascii_case("png"))
    {
        refuse(&format!("{} is not a .png file", path.display()));
    }
    if let Some(directory) = path
        .parent()
        .filter(|parent| !parent.as_os_str().is_empty())
        && let Err(error) = std::fs::create_dir_all(directory)
    {
        refuse(&format!("cannot make {}: {error}", directory.display()));
    }
    path
}

/// The shared example plumbing.
pub struct ExampleSupportPlugin;

impl Plugin for ExampleSupportPlugin {
    fn build(&self, app: &mut App) {
        let args = ExampleArgs::from_env();
        if args.screenshot.is_some() {
            // Screenshots must not depend on how fast the software renderer is.
            app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
                std::time::Duration::from_secs_f32(1.0 / 60.0),
            ));
        }
        app.insert_resource(args)
            .add_systems(Startup, let_egui_take_its_input)
            .add_systems(
                Update,
                (
                    orbit_camera.run_if(not(egui_wants_any_pointer_input)),
                    toggle_gizmos_and_panel,
                    screenshot_and_exit,
                ),
            );
    }
}

/// Keys and clicks that the panel (or the world inspector) takes are not
/// the examples' too: typing a number does not toggle the gizmos, a drag
/// on a slider does not orbit the camera.
fn let_egui_take_its_input(settings: Option<ResMut<EguiGlobalSettings>>) {
    if let Some(mut settings) = settings {
        settings.enable_absorb_bevy_input_system = true;
    }
}

/// Orbits the camera about `focus`: drag with the left mouse button,
/// zoom with the wheel.
#[derive(Component, Clone, Debug)]
pub struct OrbitCamera {
    pub focus: Vec3,
    pub distance: f32,
    pub yaw: f32,
    pub pitch: f32,
}

impl OrbitCamera {
    pub fn transform(&self) -> Transform {
        let rotation = Quat::from_euler(EulerRot::YXZ, self.yaw, self.pitch, 0.0);
        Transform::from_translation(self.focus + rotation * Vec3::new(0.0, 0.0, self.distance))
            .looking_at(self.focus, Vec3::Y)
    }
}

/// Spawns a 3D camera that orbits, a sun and some ambient light.
pub fn spawn_camera_and_lights(commands: &mut Commands, orbit: OrbitCamera) {
    commands.spawn((Camera3d::default(), orbit.transform(), orbit));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(4.0, 8.0, 5.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 400.0,
        ..default()
    });
}

fn orbit_camera(
    mut cameras: Query<(&mut OrbitCamera, &mut Transform)>,
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
) {
    for (mut orbit, mut transform) in &mut cameras {
        if buttons.pressed(MouseButton::Left) {
            orbit.yaw -= motion.delta.x * 0.005;
            orbit.pitch = (orbit.pitch - motion.delta.y * 0.005).clamp(-1.5, 1.5);
        }
        // A wheel's notches (lines) or a touchpad's pixels, a tenth per line.
        let lines = match scroll.unit {
            MouseScrollUnit::Line => scroll.delta.y,
            MouseScrollUnit::Pixel => scroll.delta.y / 40.0,
        };
        let zoom = (1.0 - lines.clamp(-3.0, 3.0) * 0.1).max(0.5);
        orbit.distance = (orbit.distance * zoom).clamp(0.5, 200.0);
        *transform = orbit.transform();
    }
}

/// G switches the debug gizmos, P the tuning panel.
fn toggle_gizmos_and_panel(
    keys: Res<ButtonInput<KeyCode>>,
    debug: Option<ResMut<IkDebugSettings>>,
    panel: Option<ResMut<IkPanel>>,
) {
    if keys.just_pressed(KeyCode::KeyG)
        && let Some(mut debug) = debug
    {
        debug.enabled = !debug.enabled;
    }
    if keys.just_pressed(KeyCode::KeyP)
        && let Some(mut panel) = panel
    {
        panel.open = !panel.open;
    }
}

/// Bevy's default plugins with a 1280x720 window titled `title`.
pub fn default_plugins(title: &str) -> impl PluginGroup {
    DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: title.into(),
            resolution: (1280, 720).into(),
            ..default()
        }),
        ..default()
    })
}

/// The second line of text at the top left: what the example is doing.
#[derive(Component)]
pub struct StatusText;

/// Spawns the (empty) [`StatusText`] line under the key help.
pub fn spawn_status_line(commands: &mut Commands) {
    commands.spawn((
        Text::new(""),
        TextFont::from_font_size(15.0),
        Node {
            position_type: PositionType::Absolute,
            top: Val::Px(32.0),
            left: Val::Px(12.0),
            ..default()
        },
        StatusText,
    ));
}

/// Plays `clip` (looping) on every `AnimationPlayer` below `root`: how a
/// glTF character's own player gets a clip.
pub fn play_below(
    commands: &mut Commands,
    root: Entity,
    clip: Handle<AnimationClip>,
    graphs: &mut Assets<AnimationGraph>,
    players: &mut Query<(Entity, &mut AnimationPlayer)>,
    children: &Query<&Children>,
) {
    let (graph, node) = AnimationGraph::from_clip(clip);
    let graph = graphs.add(graph);
    for descendant in children.iter_descendants(root) {
        if let Ok((entity, mut player)) = players.get_mut(descendant) {
            player.play(node).repeat();
            commands
                .entity(entity)
                .insert(AnimationGraphHandle(graph.clone()));
        }
    }
}

/// A line of key help at the top left of the window.
pub fn spawn_help(commands: &mut Commands, text: &str) {
    commands.spawn((
        Text::new(text),
        TextFont::from_font_size(15.0),
        TextColor(Color::WHITE),
        Node {
            position_type: PositionType::Absolute,
            top: Val::Px(10.0),
            left: Val::Px(12.0),
            ..default()
        },
    ));
}

/// Gives a joint a visible bone: a capsule from the joint to `child_offset`
/// (the next joint's local translation).
pub fn attach_bone_mesh(
    commands: &mut Commands,
    joint: Entity,
    child_offset: Vec3,
    radius: f32,
    mesh_assets: &mut Assets<Mesh>,
    material: Handle<StandardMaterial>,
) {
    let length = child_offset.length();
    if length <= 2.0 * radius {
        return;
    }
    let mesh = mesh_assets.add(Capsule3d::new(radius, length - 2.0 * radius));
    commands.spawn((
        Mesh3d(mesh),
        MeshMaterial3d(material),
        Transform::from_translation(child_offset * 0.5)
            .with_rotation(Quat::from_rotation_arc(Vec3::Y, child_offset / length)),
        ChildOf(joint),
    ));
}

fn screenshot_and_exit(mut commands: Commands, args: Res<ExampleArgs>, mut frame: Local<u32>) {
    let Some(path) = &args.screenshot else {
        return;
    };
    *frame += 1;
    // (`--frames 0` takes the first frame: the count starts at 1.)
    if *frame == args.frames.max(1) {
        let path = path.clone();
        // (Not an old one's: the file is there only if this run wrote it.)
        let _ = std::fs::remove_file(&path);
        let mut save = save_to_disk(path.clone());
        commands.spawn(Screenshot::primary_window()).observe(
            move |captured: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                  mut exit: MessageWriter<AppExit>| {
                save(captured);
                // Bevy's save only logs an error: the exit code says it.
                exit.write(if path.is_file() {
                    AppExit::Success
                } else {
                    error!("no screenshot was written to {}", path.display());
                    AppExit::error()
                });
            },
        );
    }
}
