//! `solve_ccd_many` on chains of two lengths, grouped and interleaved:
//! prints ns per chain for both, three times. Interleaved lengths (as a
//! query hands over chains of arms and tails spawned together) must fill
//! the lanes as well as grouped ones.
//!
//! `cargo run --release -p bevy_ik_rig_bench --bin ccd_mixed_lengths`

use bevy_ik_rig_bench::solver::{ccd_cases, measure_ccd_batched};

fn main() {
    let three = ccd_cases(3, 512, 1);
    let six = ccd_cases(6, 512, 2);
    let grouped: Vec<_> = three.iter().chain(&six).cloned().collect();
    let interleaved: Vec<_> = three
        .iter()
        .zip(&six)
        .flat_map(|(a, b)| [a.clone(), b.clone()])
        .collect();
    println!("solve_ccd_many, 512 three-joint and 512 six-joint chains, 10 iterations:");
    for _ in 0..3 {
        let grouped = measure_ccd_batched(&grouped, 10, 31);
        let interleaved = measure_ccd_batched(&interleaved, 10, 31);
        println!(
            "grouped by length {:.0} ns per chain ({:.2} % reached); interleaved {:.0} ns per chain ({:.2} % reached)",
            grouped.ns_per_solve,
            100.0 * grouped.reached_share,
            interleaved.ns_per_solve,
            100.0 * interleaved.reached_share,
        );
    }
}
