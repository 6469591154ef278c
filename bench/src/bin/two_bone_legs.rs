//! The two-bone rows on ozz-animation's legs (issue #19) alone, for
//! profiling the solver (`perf`, callgrind) without the whole `compare`.
//!
//! `cargo run --release -p bevy_ik_rig_bench --bin two_bone_legs -- [REPEATS]`
//! (124 passes unless given; ozz-animation 0.16's `IKTwoBoneJob` here:
//! 137 ns straight, 138 bent)

use bevy_ik_rig_bench::solver::{measure_two_bone, measure_two_bone_batched, ozz_leg_cases};

fn main() {
    let repeats = std::env::args()
        .nth(1)
        .map(|arg| arg.parse().expect("REPEATS: a number of passes"))
        .unwrap_or(124);
    for (name, knee_z) in [("straight", 0.0), ("bent, knee z 0.02", 0.02)] {
        let cases = ozz_leg_cases(knee_z);
        let single = measure_two_bone(&cases, repeats);
        let batched = measure_two_bone_batched(&cases, repeats);
        println!(
            "ozz's leg ({name}): {:.1} ns one at a time, {:.1} batched; reached {:.2} % / {:.2} %, max error {:.2e} / {:.2e}",
            single.ns_per_solve,
            batched.ns_per_solve,
            100.0 * single.reached_share,
            100.0 * batched.reached_share,
            single.max_error,
            batched.max_error
        );
    }
}
