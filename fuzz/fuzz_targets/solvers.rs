//! Arbitrary bytes decoded into a chain, limits, a target and settings
//! (`tests/common/solver_check.rs`), solved by the two-bone and the CCD
//! solver. A panic, a non-finite output from finite input, a stretched
//! bone, a broken joint limit, a CCD solve that ends farther away than it
//! started or a non-deterministic result is a crash.
//!
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run solvers` (from the repository root)
#![no_main]

#[path = "../../tests/common/solver_check.rs"]
#[allow(dead_code)]
mod solver_check;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    solver_check::check(&solver_check::decode(data));
});
