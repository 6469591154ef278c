//! `CcdIk::warm_start` (issue 19, item 3): a chain whose target moves
//! smoothly starts each solve from its last solution, and takes fewer
//! sweeps; a frame without a solve leaves nothing stale to start from.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::*;

const BONE: f32 = 0.25;
const JOINTS: usize = 6;

/// Where the target is on `frame`: a circle of radius 0.3 the chain
/// reaches all round, gone round at about one reach per second.
fn circle(frame: usize) -> Vec3 {
    let reach = BONE * JOINTS as f32;
    let angle = reach / 0.3 / 60.0 * frame as f32;
    Vec3::new(0.5, 0.8, 0.3) + 0.3 * Vec3::new(angle.cos(), angle.sin(), 0.5 * angle.sin())
}

/// One frame of a run: the chain's error and sweeps, and where its end is.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Frame {
    error: f32,
    sweeps: u32,
    end: Vec3,
}

/// A 6-joint chain (bones of 0.25 in a slight zig-zag) following the
/// circle for `frames` frames, with `warm_start` as given, off for the
/// frame `off_at`.
fn follow_circle(warm_start: bool, frames: usize, off_at: Option<usize>) -> Vec<Frame> {
    let (mut app, end) = zigzag_chain(warm_start);
    (0..frames)
        .map(|frame| {
            let mut ik = app.world_mut().get_mut::<CcdIk>(end).unwrap();
            ik.target = IkTarget::Position(circle(frame));
            ik.enabled = off_at != Some(frame);
            app.update();
            frame_of(&app, end)
        })
        .collect()
}

/// The chain's error and sweeps, and where its end is, after the frame.
fn frame_of(app: &App, end: Entity) -> Frame {
    let state = app.world().get::<IkChainState>(end).unwrap();
    Frame {
        error: state.error(),
        sweeps: state.iterations(),
        end: global_translation(app, end),
    }
}

/// An app with the 6-joint chain, its `CcdIk` on its end (returned)
/// aimed at the circle's start.
fn zigzag_chain(warm_start: bool) -> (App, Entity) {
    let mut app = headless_app();
    let offsets: Vec<Vec3> = (0..=JOINTS)
        .map(|index| match index {
            0 => Vec3::ZERO,
            _ => Vec3::new(if index % 2 == 0 { 0.02 } else { -0.02 }, BONE, 0.0),
        })
        .collect();
    let bones = spawn_bones(app.world_mut(), None, &offsets);
    let end = *bones.last().unwrap();
    app.world_mut().entity_mut(end).insert(CcdIk {
        target: IkTarget::Position(circle(0)),
        chain_length: JOINTS,
        iterations: 10,
        tolerance: 1e-3 * BONE * JOINTS as f32,
        warm_start,
        ..default()
    });
    (app, end)
}

fn mean_sweeps(frames: &[Frame]) -> f32 {
    frames.iter().map(|frame| frame.sweeps as f32).sum::<f32>() / frames.len() as f32
}

#[test]
fn a_warm_chain_reaches_every_target_in_fewer_sweeps() {
    let tolerance = 1e-3 * BONE * JOINTS as f32;
    let cold = follow_circle(false, 240, None);
    let warm = follow_circle(true, 240, None);
    let worst = warm.iter().map(|frame| frame.error).fold(0.0, f32::max);
    let (cold_sweeps, warm_sweeps) = (mean_sweeps(&cold), mean_sweeps(&warm));
    let cold_missed = cold.iter().filter(|frame| frame.error > tolerance).count();
    println!(
        "mean sweeps cold {cold_sweeps:.2}, warm {warm_sweeps:.2}; worst warm error {worst:.2e} (tolerance {tolerance:.1e}); cold missed {cold_missed} of 240"
    );
    // The error is measured where the end landed, not taken on trust.
    for (frame, (state, want)) in warm.iter().zip((0..).map(circle)).enumerate() {
        assert!(
            (state.end.distance(want) - state.error).abs() < 1e-5,
            "frame {frame}: error {} but the end is {} away",
            state.error,
            state.end.distance(want)
        );
    }
    assert!(worst <= tolerance, "a warm solve missed: {worst}");
    assert!(
        warm_sweeps < 0.7 * cold_sweeps,
        "warm {warm_sweeps} sweeps against cold {cold_sweeps}"
    );
}

#[test]
fn a_frame_off_leaves_no_stale_start() {
    let cold = follow_circle(false, 60, None);
    let warm = follow_circle(true, 60, Some(40));
    // Frame 40 solved nothing; frame 41 starts from the pre-IK pose, as a
    // chain without warm start does, to the bit.
    assert_eq!(warm[41], cold[41]);
    assert_ne!(warm[39], cold[39], "the warm start was not used");
}

/// A chain taken off no longer reports its last result, and put back it
/// starts afresh, as a chain added for the first time does, to the bit.
/// (Before, its state kept the last `error()` while the joints went back
/// to the animation, and the warm turns of the chain taken off were the
/// start of the one put back.)
#[test]
fn a_chain_taken_off_reports_nothing_and_put_back_starts_afresh() {
    let (mut app, end) = zigzag_chain(true);
    for frame in 0..30 {
        app.world_mut().get_mut::<CcdIk>(end).unwrap().target = IkTarget::Position(circle(frame));
        app.update();
    }
    assert!(frame_of(&app, end).error < 1e-3 * BONE * JOINTS as f32);
    let ik = app.world_mut().entity_mut(end).take::<CcdIk>().unwrap();
    app.update();
    let taken_off = frame_of(&app, end);
    assert!(
        taken_off.error.is_infinite() && taken_off.sweeps == 0,
        "{taken_off:?}"
    );
    let target = IkTarget::Position(circle(30));
    app.world_mut().entity_mut(end).insert(CcdIk {
        target,
        ..ik.clone()
    });
    app.update();
    let (mut fresh, fresh_end) = zigzag_chain(true);
    fresh
        .world_mut()
        .get_mut::<CcdIk>(fresh_end)
        .unwrap()
        .target = target;
    fresh.update();
    assert_eq!(frame_of(&app, end), frame_of(&fresh, fresh_end));
}
