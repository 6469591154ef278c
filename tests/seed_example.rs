//! The two-bone notes' worked example (see `solvers::two_bone`'s module
//! docs): `l1 = 3`, `l2 = 2`, target `(-3, sqrt 7, 0)`.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::solvers::TwoBoneAngles;
use common::*;

fn target() -> Vec3 {
    Vec3::new(-3.0, 7f32.sqrt(), 0.0)
}

fn assert_degrees(name: &str, radians: f32, expected: f32) {
    let degrees = radians.to_degrees();
    assert!(
        (degrees - expected).abs() < 1e-3,
        "{name} = {degrees} deg, expected {expected}"
    );
}

#[test]
fn angles_match_the_notes() {
    let angles = TwoBoneAngles::solve(3.0, 2.0, target()).unwrap();
    assert_degrees("theta_2", angles.theta_2, -75.5225);
    assert_degrees("theta_1", angles.theta_1, 28.9550);
    assert_degrees("gamma", angles.gamma, 41.4096);
    assert_degrees("beta", angles.beta, 180.0);

    // FK check of the notes: p3 = R_1 * (d_2 + R_2 * d_3).
    let p3 = angles.root_rotation()
        * (Vec3::new(3.0, 0.0, 0.0) + angles.hinge_rotation() * Vec3::new(2.0, 0.0, 0.0));
    assert!(p3.abs_diff_eq(target(), 1e-4), "FK gives {p3}");
    assert!((p3.y - 2.6458).abs() < 1e-4);
}

fn solve_through_plugin(aim: AimMethod) -> (App, Vec<Entity>) {
    let mut app = headless_app();
    let bones = spawn_bones(
        app.world_mut(),
        None,
        &[
            Vec3::ZERO,
            Vec3::new(3.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
        ],
    );
    app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
        target: IkTarget::Position(target()),
        hinge_axis: Some(Vec3::Z),
        aim,
        ..default()
    });
    app.update();
    (app, bones)
}

#[test]
fn plugin_puts_the_effector_on_the_target_in_one_update() {
    for aim in [AimMethod::EulerYawPitch, AimMethod::ShortestArc] {
        let (app, bones) = solve_through_plugin(aim);
        let end = global_translation(&app, bones[2]);
        assert!(
            end.abs_diff_eq(target(), 1e-4),
            "{aim:?}: effector at {end}"
        );
        // Bone lengths kept.
        let knee = global_translation(&app, bones[1]);
        assert!((knee.length() - 3.0).abs() < 1e-5);
        assert!((end.distance(knee) - 2.0).abs() < 1e-5);
    }
}

#[test]
fn plugin_euler_aim_writes_the_notes_rotations() {
    let (app, bones) = solve_through_plugin(AimMethod::EulerYawPitch);
    let angles = TwoBoneAngles::solve(3.0, 2.0, target()).unwrap();
    let root = app.world().get::<Transform>(bones[0]).unwrap().rotation;
    let middle = app.world().get::<Transform>(bones[1]).unwrap().rotation;
    let tolerance = 1e-3f32.to_radians();
    assert!(
        bevy_ik_rig::solvers::rotation_angle_between(root, angles.root_rotation()) < tolerance,
        "R_1 = {root:?}, notes {:?}",
        angles.root_rotation()
    );
    assert!(
        bevy_ik_rig::solvers::rotation_angle_between(middle, angles.hinge_rotation()) < tolerance,
        "R_2 = {middle:?}, notes {:?}",
        angles.hinge_rotation()
    );
}
