//! Property tests of the solvers (issue 7), over random chains and targets
//! decoded from random bytes (see `common/solver_check.rs` for what is
//! generated and what is checked). 256 cases per property by default;
//! `PROPTEST_CASES=100000 cargo test --release --test properties` for the
//! large run.

mod common;

use common::solver_check::{TargetKind, check, decode};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Any chain, any target: finite, normalised, bones kept, CCD never
    /// worse and within its limits, both solvers deterministic.
    #[test]
    fn solvers_keep_their_properties(bytes in prop::collection::vec(any::<u8>(), 0..1200)) {
        check(&decode(&bytes));
    }

    /// The same with the target forced reachable and nothing poisoned: the
    /// analytic solve lands within 1e-4 x reach (checked in `check`).
    #[test]
    fn two_bone_reaches_every_reachable_target(mut bytes in prop::collection::vec(any::<u8>(), 600..1200)) {
        let mut found = None;
        for _ in 0..bytes.len() {
            let problem = decode(&bytes);
            if problem.target_kind == TargetKind::Reachable && !problem.poisoned && problem.joints.len() >= 3 {
                found = Some(problem);
                break;
            }
            bytes.rotate_left(1);
        }
        prop_assume!(found.is_some());
        check(&found.unwrap());
    }
}
