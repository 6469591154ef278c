//! One row of the bevy_mod_inverse_kinematics comparison, alone and for as
//! many frames as asked: for profiling one side (`perf record`).
//!
//! `cargo run --release -p bevy_ik_rig_bench --bin peer_row -- ours|peer JOINTS FRAMES [ITERATIONS]`
//! (10 iterations unless given)

use bevy_ik_rig_bench::peer::{PeerRun, Side, StartPose, Targets, peer_run};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "peer_row ours|peer JOINTS FRAMES [ITERATIONS]";
    let side = match args.first().map(String::as_str) {
        Some("ours") => Side::Ours,
        Some("peer") => Side::Peer,
        _ => panic!("{usage}"),
    };
    let number = |index: usize| -> usize {
        args.get(index)
            .and_then(|arg| arg.parse().ok())
            .unwrap_or_else(|| panic!("{usage}"))
    };
    let (joints, frames) = (number(1), number(2));
    let iterations = if args.len() > 3 { number(3) as u32 } else { 10 };
    let figures = peer_run(PeerRun {
        side,
        joints,
        chains: 1000,
        iterations,
        tolerance: None,
        warmup: 30,
        frames,
        seed: 11,
        targets: Targets::Jumping,
        start: StartPose::Rest,
    });
    println!(
        "{side:?}, 1000 x {joints} joints, {iterations} iterations: {:.3} ms per frame in IK, {:.1} % reached, mean error {:.2e}, max error {:.2e}",
        figures.ms_per_frame,
        100.0 * figures.reached_share,
        figures.mean_error,
        figures.max_error
    );
}
