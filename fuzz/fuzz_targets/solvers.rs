//! Arbitrary bytes decoded into a chain, limits, a target and settings,
//! solved by the two-bone and the CCD solver. A panic, a non-finite output
//! from finite input, a stretched bone or a broken joint limit is a crash.
//!
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run solvers` (from the repository root)
#![no_main]

use bevy_ik_rig::solvers::fuzzing::check_solvers;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check_solvers(data);
});
