//! A bevy_egui window that lists every IK chain, foot-planting rig and
//! retarget and tunes them live (feature `egui`). It draws
//! [`IkInspector`] (the data model, which works without a UI) and the
//! [`IkDebugSettings`] toggles.
//!
//! ```no_run
//! # use bevy::prelude::*;
//! # use bevy_ik_rig::prelude::*;
//! use bevy_ik_rig::panel::IkPanelPlugin;
//! App::new()
//!     .add_plugins((DefaultPlugins, IkPlugin, IkPanelPlugin))
//!     .run();
//! ```

use bevy::app::{App, Plugin};
use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use bevy::math::Vec3;
use bevy::prelude::{ReflectDefault, ReflectResource};
use bevy::reflect::{PartialReflect, Reflect, ReflectMut};
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use core::ops::RangeInclusive;

use crate::debug::{IkDebugPlugin, IkDebugSettings};
use crate::inspector::*;
use crate::solvers::JointLimit;

/// Adds the panel, and with it [`IkInspectorPlugin`], [`IkDebugPlugin`]
/// and bevy_egui's `EguiPlugin` when they are not added yet.
#[derive(Default)]
pub struct IkPanelPlugin;

/// Whether the panel window is open (its close button, or your own key).
#[derive(Resource, Reflect, Clone, Copy, Debug)]
#[reflect(Resource, Default)]
pub struct IkPanel {
    /// Shown when `true`.
    pub open: bool,
}

impl Default for IkPanel {
    fn default() -> Self {
        Self { open: true }
    }
}

impl Plugin for IkPanelPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        if !app.is_plugin_added::<IkInspectorPlugin>() {
            app.add_plugins(IkInspectorPlugin);
        }
        if !app.is_plugin_added::<IkDebugPlugin>() {
            app.add_plugins(IkDebugPlugin);
        }
        app.init_resource::<IkPanel>()
            .register_type::<IkPanel>()
            .add_systems(EguiPrimaryContextPass, draw_panel);
    }
}

fn draw_panel(
    mut contexts: EguiContexts,
    mut panel: ResMut<IkPanel>,
    mut inspector: ResMut<IkInspector>,
    mut debug: ResMut<IkDebugSettings>,
) -> bevy::ecs::error::Result {
    if !panel.open {
        return Ok(());
    }
    let ctx = contexts.ctx_mut()?;
    let mut open = panel.open;
    egui::Window::new("bevy_ik_rig")
        .open(&mut open)
        .default_width(430.0)
        .anchor(egui::Align2::RIGHT_TOP, [-8.0, 8.0])
        .show(ctx, |ui| {
            // Only write resources when something changed, so change
            // detection stays meaningful.
            let mut settings = debug.clone();
            debug_toggles(ui, &mut settings);
            if settings != *debug {
                *debug = settings;
            }
            let timings = inspector.timings;
            ui.label(format!(
                "IK this frame: {:.3} ms (retarget {:.3}, feet {:.3}, aim {:.3}, chains {:.3}, bookkeeping {:.3})",
                ms(timings.total()),
                ms(timings.retarget),
                ms(timings.foot_planting),
                ms(timings.aim),
                ms(timings.solve),
                ms(timings.bookkeeping)
            ));
            for note in &inspector.notes {
                ui.monospace(note);
            }
            ui.separator();
            let mut rigs = inspector.rigs.clone();
            egui::ScrollArea::vertical()
                .max_height(560.0)
                .show(ui, |ui| {
                    for rig in &mut rigs {
                        rig_section(ui, rig);
                    }
                });
            if rigs != inspector.rigs {
                inspector.rigs = rigs;
            }
        });
    panel.open = open;
    Ok(())
}

fn ms(duration: core::time::Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}

fn debug_toggles(ui: &mut egui::Ui, debug: &mut IkDebugSettings) {
    ui.horizontal_wrapped(|ui| {
        ui.checkbox(&mut debug.enabled, "gizmos:");
        ui.add_enabled_ui(debug.enabled, |ui| {
            ui.checkbox(&mut debug.bones, "bones");
            ui.checkbox(&mut debug.targets, "targets");
            ui.checkbox(&mut debug.limits, "limits");
            ui.checkbox(&mut debug.foot_planting, "feet");
            ui.checkbox(&mut debug.retarget, "retarget");
        });
    });
}

fn rig_section(ui: &mut egui::Ui, rig: &mut IkRig) {
    let kind = match &rig.settings {
        IkRigSettings::Chain(chain) => match chain.solver {
            IkSolverKind::Analytic => "two-bone",
            IkSolverKind::Ccd => "CCD",
        },
        IkRigSettings::Aim(_) => "aim",
        IkRigSettings::FootPlanting(_) => "foot planting",
        IkRigSettings::Retarget(_) => "retarget",
    };
    egui::CollapsingHeader::new(format!("{} ({kind})", rig.label))
        .id_salt((rig.entity, rig.kind(), rig.settings.solver()))
        .default_open(true)
        .show(ui, |ui| {
            match &mut rig.settings {
                IkRigSettings::Chain(chain) => chain_fields(ui, chain),
                IkRigSettings::Aim(aim) => aim_fields(ui, aim),
                IkRigSettings::FootPlanting(feet) => foot_planting_fields(ui, feet),
                IkRigSettings::Retarget(retarget) => retarget_fields(ui, retarget),
            }
            status_lines(ui, &rig.status);
            if let Some(error) = &rig.edit_error {
                ui.colored_label(egui::Color32::LIGHT_RED, error);
            }
        });
}

fn chain_fields(ui: &mut egui::Ui, chain: &mut ChainSettings) {
    ui.horizontal(|ui| {
        ui.checkbox(&mut chain.enabled, "enabled");
        ui.checkbox(&mut chain.show_gizmos, "gizmos");
        ui.label("solver");
        ui.selectable_value(&mut chain.solver, IkSolverKind::Analytic, "analytic");
        ui.selectable_value(&mut chain.solver, IkSolverKind::Ccd, "CCD");
    });
    number(ui, "weight", &mut chain.weight, 0.01, 0.0..=1.0);
    match chain.solver {
        IkSolverKind::Analytic => {
            number(ui, "soft reach", &mut chain.soft_reach, 0.005, 0.0..=0.5);
        }
        IkSolverKind::Ccd => {
            ui.horizontal(|ui| {
                let mut iterations = chain.iterations;
                ui.label("iterations");
                if ui
                    .add(shown_as_is(
                        egui::DragValue::new(&mut iterations).range(1..=256),
                    ))
                    .changed()
                {
                    chain.iterations = iterations;
                }
            });
            number(ui, "tolerance", &mut chain.tolerance, 1e-4, 0.0..=f32::MAX);
            ui.checkbox(
                &mut chain.warm_start,
                "warm start (from last frame's solution)",
            );
            for joint in &mut chain.limits {
                limit_fields(ui, joint);
            }
        }
    }
}

fn limit_fields(ui: &mut egui::Ui, joint: &mut JointLimitSetting) {
    let limit = joint.limit.unwrap_or_default();
    let name = match limit {
        JointLimit::Free => "free",
        JointLimit::Hinge { .. } => "hinge",
        JointLimit::SwingTwist { .. } => "swing-twist",
    };
    ui.horizontal(|ui| {
        ui.label(format!("{}:", joint.label));
        egui::ComboBox::from_id_salt(("limit", joint.joint))
            .selected_text(name)
            .show_ui(ui, |ui| {
                let mut choice = limit;
                ui.selectable_value(&mut choice, JointLimit::Free, "free");
                if !matches!(limit, JointLimit::Hinge { .. }) {
                    let hinge = JointLimit::hinge(Vec3::Z, -90f32.to_radians(), 90f32.to_radians());
                    ui.selectable_value(&mut choice, hinge, "hinge (local Z)");
                }
                if !matches!(limit, JointLimit::SwingTwist { .. }) {
                    let cone = JointLimit::SwingTwist {
                        twist_axis: Vec3::Y,
                        max_swing: 45f32.to_radians(),
                        min_twist: -30f32.to_radians(),
                        max_twist: 30f32.to_radians(),
                    };
                    ui.selectable_value(&mut choice, cone, "swing-twist (local Y)");
                }
                if choice != limit {
                    joint.limit = Some(choice);
                }
            });
    });
    if let Some(limit) = &mut joint.limit {
        ui.indent(("limit angles", joint.joint), |ui| match limit {
            JointLimit::Free => {}
            JointLimit::Hinge {
                min_angle,
                max_angle,
                ..
            } => {
                degrees(ui, "min", min_angle, -180.0..=180.0);
                degrees(ui, "max", max_angle, -180.0..=180.0);
            }
            JointLimit::SwingTwist {
                max_swing,
                min_twist,
                max_twist,
                ..
            } => {
                degrees(ui, "swing", max_swing, 0.0..=180.0);
                degrees(ui, "twist min", min_twist, -180.0..=180.0);
                degrees(ui, "twist max", max_twist, -180.0..=180.0);
            }
        });
    }
}

fn aim_fields(ui: &mut egui::Ui, settings: &mut AimRigSettings) {
    let aim = &mut settings.aim;
    ui.horizontal(|ui| {
        ui.checkbox(&mut aim.enabled, "enabled");
        ui.checkbox(&mut settings.show_gizmos, "gizmos");
    });
    number(ui, "weight", &mut aim.weight, 0.01, 0.0..=1.0);
    degrees(ui, "clamp cone", &mut aim.clamp.cone, 0.0..=180.0);
    degrees(ui, "clamp yaw", &mut aim.clamp.yaw, 0.0..=180.0);
    degrees(ui, "clamp pitch", &mut aim.clamp.pitch, 0.0..=90.0);
    ui.horizontal(|ui| {
        let mut limited = aim.max_speed.is_finite();
        if ui.checkbox(&mut limited, "speed limit").changed() {
            aim.max_speed = if limited {
                360f32.to_radians()
            } else {
                f32::INFINITY
            };
        }
        if limited {
            let mut per_second = aim.max_speed.to_degrees();
            if ui
                .add(
                    shown_as_is(egui::DragValue::new(&mut per_second))
                        .speed(1.0)
                        .range(0.0..=3600.0)
                        .suffix(" deg/s"),
                )
                .changed()
            {
                aim.max_speed = per_second.to_radians();
            }
        }
    });
    let joints = aim.chain_length.max(1);
    if aim.shares.len() != joints {
        // Shown as the default shares, which an edit then makes explicit.
        let defaults: Vec<f32> = (0..joints)
            .map(|index| crate::solvers::default_aim_share(index, joints))
            .collect();
        let mut shown = defaults.clone();
        share_fields(ui, &mut shown);
        if shown != defaults {
            aim.shares = shown;
        }
    } else {
        share_fields(ui, &mut aim.shares);
    }
}

/// Each joint's share of an aim's turn, root first.
fn share_fields(ui: &mut egui::Ui, shares: &mut [f32]) {
    ui.horizontal_wrapped(|ui| {
        ui.label("shares");
        for share in shares {
            ui.add(
                shown_as_is(egui::DragValue::new(share))
                    .speed(0.05)
                    .range(0.0..=100.0),
            );
        }
    });
}

fn foot_planting_fields(ui: &mut egui::Ui, feet: &mut FootPlantingSettings) {
    ui.checkbox(&mut feet.show_gizmos, "gizmos");
    let before = feet.rig.locking;
    reflected_fields(ui, &mut feet.rig, &foot_planting_field);
    // A foot is let go below `release_stance` and held from `lock_stance`:
    // an edit that puts the first above the second (an invalid setting)
    // takes the first down with it.
    let locking = &mut feet.rig.locking;
    if locking.release_stance > locking.lock_stance && before.release_stance <= before.lock_stance {
        locking.release_stance = locking.lock_stance;
    }
}

/// How the panel shows a [`FootPlanting`](crate::foot_planting::FootPlanting)
/// number: its label, drag speed, range and whether it is an angle (shown
/// in degrees); a field not listed shows with its own name.
fn foot_planting_field(name: &str) -> NumberField {
    let length = |label, speed| NumberField {
        label,
        speed,
        range: 0.0..=f32::MAX,
        degrees: false,
    };
    let angle = |label, most| NumberField {
        label,
        speed: 0.5,
        range: 0.0..=most,
        degrees: true,
    };
    match name {
        "weight" => NumberField {
            label: "weight",
            speed: 0.01,
            range: 0.0..=1.0,
            degrees: false,
        },
        "foot_height" => length("foot height", 0.001),
        "max_step_up" => length("max step up", 0.005),
        "max_step_down" => length("max step down", 0.005),
        "swing_height" => length("swing height", 0.001),
        "ray_above" => length("ray above", 0.005),
        "ray_below" => length("ray below", 0.005),
        // (0 would take every move for a teleport: refused.)
        "teleport_distance" => NumberField {
            range: 0.001..=f32::MAX,
            ..length("teleport distance", 0.01)
        },
        // (A rate of 0 is an invalid setting: the feet would never move.)
        "smoothing" => NumberField {
            label: "smoothing (1/s)",
            speed: 0.1,
            range: 0.01..=1000.0,
            degrees: false,
        },
        // (0 would let a held foot go at any slide: refused.)
        "release_radius" => NumberField {
            range: 0.001..=f32::MAX,
            ..length("release radius", 0.005)
        },
        "release_turn" => angle("release turn", 180.0),
        "min_root_speed" => length("min root speed (/s)", 0.005),
        "min_root_turn" => angle("min root turn (/s)", 360.0),
        "release_time" => NumberField {
            label: "release time (s)",
            speed: 0.01,
            range: 0.0..=5.0,
            degrees: false,
        },
        "max_stretch" => NumberField {
            label: "",
            speed: 0.01,
            range: 0.0..=1.0,
            degrees: false,
        },
        // (0 holds every foot, in the air too, and 0 to let go never lets
        // one go by its stance: both refused.)
        "lock_stance" | "release_stance" => NumberField {
            label: "",
            speed: 0.01,
            range: 0.01..=1.0,
            degrees: false,
        },
        "max_foot_tilt" => NumberField {
            label: "max foot tilt",
            speed: 0.5,
            range: 0.0..=89.0,
            degrees: true,
        },
        _ => NumberField {
            label: "",
            speed: 0.01,
            range: f32::MIN..=f32::MAX,
            degrees: false,
        },
    }
}

/// How [`reflected_fields`] shows one `f32` field.
struct NumberField {
    /// Empty: the field's own name.
    label: &'static str,
    speed: f64,
    range: RangeInclusive<f32>,
    degrees: bool,
}

/// Every `bool` and `f32` field of `value`, found through reflection, as a
/// checkbox or a number (`field` says how); other fields are left out.
fn reflected_fields(
    ui: &mut egui::Ui,
    value: &mut dyn PartialReflect,
    field: &dyn Fn(&str) -> NumberField,
) {
    let ReflectMut::Struct(fields) = value.reflect_mut() else {
        return;
    };
    for index in 0..fields.field_len() {
        let name = fields.name_at(index).unwrap_or_default().to_string();
        let Some(value) = fields.field_at_mut(index) else {
            continue;
        };
        if let Some(flag) = value.try_downcast_mut::<bool>() {
            ui.checkbox(flag, name.replace('_', " "));
        } else if let ReflectMut::Struct(_) = value.reflect_mut() {
            // A group of settings (foot planting's `locking`), indented.
            if !value.represents::<Vec3>() {
                ui.label(name.replace('_', " "));
                ui.indent(name.as_str(), |ui| reflected_fields(ui, value, field));
            }
        } else if let Some(number) = value.try_downcast_mut::<f32>() {
            let shown = field(&name);
            let label = if shown.label.is_empty() {
                name.replace('_', " ")
            } else {
                shown.label.to_string()
            };
            if shown.degrees {
                degrees(ui, &label, number, shown.range);
            } else {
                self::number(ui, &label, number, shown.speed, shown.range);
            }
        }
    }
}

fn retarget_fields(ui: &mut egui::Ui, retarget: &mut RetargetSettings) {
    ui.horizontal(|ui| {
        ui.checkbox(&mut retarget.enabled, "enabled");
        ui.checkbox(&mut retarget.show_gizmos, "gizmos");
    });
    ui.horizontal(|ui| {
        ui.checkbox(&mut retarget.compensate, "compensate rest poses");
        ui.checkbox(&mut retarget.foot_contact, "foot contact");
    });
    let scale = &mut retarget.root_motion_scale;
    number(ui, "root motion x", &mut scale.x, 0.01, 0.0..=10.0);
    number(ui, "root motion y", &mut scale.y, 0.01, 0.0..=10.0);
    number(ui, "root motion z", &mut scale.z, 0.01, 0.0..=10.0);
}

fn status_lines(ui: &mut egui::Ui, status: &IkRigStatus) {
    let mut line = String::new();
    if let Some(error) = status.error {
        line += &format!("error {error:.5}");
    }
    if let Some(iterations) = status.iterations {
        line += &format!("   iterations {iterations}");
    }
    if status.clamped == Some(true) {
        line += "   clamped";
    }
    if let Some(offset) = status.pelvis_offset {
        line += &format!("   pelvis {offset:+.4}");
    }
    if let Some(scale) = status.scale {
        line += &format!("scale {scale:.3}");
    }
    if !line.is_empty() {
        ui.monospace(line);
    }
    for joint in &status.joints {
        ui.monospace(format!(
            "  {:<12} {:7.2} deg about ({:+.2}, {:+.2}, {:+.2})",
            joint.label, joint.angle_degrees, joint.axis.x, joint.axis.y, joint.axis.z
        ));
    }
    for (index, leg) in status.legs.iter().enumerate() {
        ui.monospace(format!(
            "  leg {index}: offset {:+.4}  stance {:.2}  error {:.5}{}",
            leg.offset,
            leg.stance,
            leg.error,
            if leg.hit.is_some() {
                ""
            } else {
                "  (no ground)"
            }
        ));
    }
    if let Some(problem) = &status.problem {
        ui.colored_label(egui::Color32::YELLOW, problem);
    }
}

/// A dragged number, written back only when the user changes it.
fn number(ui: &mut egui::Ui, label: &str, value: &mut f32, speed: f64, range: RangeInclusive<f32>) {
    ui.horizontal(|ui| {
        ui.label(label);
        let mut edited = *value;
        if ui
            .add(
                shown_as_is(egui::DragValue::new(&mut edited))
                    .speed(speed)
                    .range(range)
                    .max_decimals(4),
            )
            .changed()
        {
            *value = edited;
        }
    });
}

/// A drag value that shows a value outside its range as it is, and
/// changes it only when the user drags or types: by default egui clamps
/// it into the range on display and reports a change, so merely opening
/// a section would rewrite a setting the systems accept (a
/// `root_motion_scale` of 20, a `max_foot_tilt` of 90 degrees).
fn shown_as_is(value: egui::DragValue<'_>) -> egui::DragValue<'_> {
    value.clamp_existing_to_range(false)
}

/// An angle stored in radians, edited in degrees.
fn degrees(ui: &mut egui::Ui, label: &str, radians: &mut f32, range: RangeInclusive<f32>) {
    ui.horizontal(|ui| {
        ui.label(label);
        let mut edited = radians.to_degrees();
        if ui
            .add(
                shown_as_is(egui::DragValue::new(&mut edited))
                    .speed(0.5)
                    .range(range)
                    .suffix(" deg"),
            )
            .changed()
        {
            *radians = edited.to_radians();
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::reflect::{GetPath, ReflectRef};

    /// Shows `number` once for `value` (range 0 to 1); what it leaves.
    fn shown(value: f32) -> f32 {
        let mut value = value;
        let context = egui::Context::default();
        let _ = context.run_ui(egui::RawInput::default(), |ui| {
            number(ui, "x", &mut value, 0.1, 0.0..=1.0);
        });
        value
    }

    /// Each foot-planting number the panel shows can be dragged to either
    /// end of its range and the rig still takes it (it let smoothing go to
    /// 0 and the ray lengths below 0, invalid settings that put the feet
    /// back to the animation). The two stances are checked against each
    /// other, not each alone (`foot_planting_fields` keeps them in order).
    #[test]
    fn foot_planting_ranges_hold_only_valid_settings() {
        use crate::foot_planting::{FootPlanting, FootPlantingLeg, invalid_setting};
        let mut rig = FootPlanting::scaled(0.9);
        rig.legs
            .push(FootPlantingLeg::named("hip", "knee", "ankle"));
        let mut checked = 0;
        let mut check = |path: String, name: &str| {
            if name.ends_with("_stance") {
                return;
            }
            let shown = foot_planting_field(name);
            for bound in [*shown.range.start(), *shown.range.end()] {
                let value = if shown.degrees {
                    bound.to_radians()
                } else {
                    bound
                };
                let mut edited = rig.clone();
                *edited
                    .reflect_path_mut(path.as_str())
                    .unwrap()
                    .try_downcast_mut::<f32>()
                    .unwrap() = value;
                assert_eq!(invalid_setting(&edited), None, "{path} = {value}");
                checked += 1;
            }
        };
        let ReflectRef::Struct(fields) = rig.reflect_ref() else {
            unreachable!()
        };
        for index in 0..fields.field_len() {
            let name = fields.name_at(index).unwrap();
            let field = fields.field_at(index).unwrap();
            if field.try_downcast_ref::<f32>().is_some() {
                check(name.to_string(), name);
            } else if let ReflectRef::Struct(group) = field.reflect_ref()
                && !field.represents::<Vec3>()
            {
                for inner in 0..group.field_len() {
                    let inner_name = group.name_at(inner).unwrap();
                    if group
                        .field_at(inner)
                        .unwrap()
                        .try_downcast_ref::<f32>()
                        .is_some()
                    {
                        check(format!("{name}.{inner_name}"), inner_name);
                    }
                }
            }
        }
        assert!(checked >= 20, "{checked} bounds checked");
    }

    #[test]
    fn a_value_outside_the_range_is_shown_not_rewritten() {
        assert_eq!(shown(5.0), 5.0);
        assert_eq!(shown(-2.0), -2.0);
        assert_eq!(shown(0.5), 0.5);
    }
}
