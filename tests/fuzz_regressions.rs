//! Every input the fuzzer found a fault with (`fuzz/regressions/`, kept
//! after the fix) and, when a fuzz run left one, its corpus
//! (`fuzz/corpus/solvers/`): each must pass the solver checks now.

mod common;

use common::solver_check::{check, decode};
use std::path::Path;

fn inputs(folder: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(folder);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut inputs: Vec<(String, Vec<u8>)> = entries
        .filter_map(|entry| {
            let path = entry.ok()?.path();
            Some((path.display().to_string(), std::fs::read(&path).ok()?))
        })
        .collect();
    inputs.sort();
    inputs
}

#[test]
fn fuzz_regressions_pass() {
    let regressions = inputs("fuzz/regressions");
    assert!(!regressions.is_empty(), "fuzz/regressions/ is committed");
    for (name, bytes) in &regressions {
        let problem = decode(bytes);
        if std::panic::catch_unwind(|| check(&problem)).is_err() {
            panic!("{name} fails again: {problem:?}");
        }
    }
    let corpus = inputs("fuzz/corpus/solvers");
    for (_, bytes) in &corpus {
        check(&decode(bytes));
    }
    println!(
        "{} fuzz regressions and {} corpus inputs pass",
        regressions.len(),
        corpus.len()
    );
}
