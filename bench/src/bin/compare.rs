//! Prints the whole comparison table: solver level, three.js, bevy_mod_inverse_kinematics
//! and the crowd, all measured in this one run.
//!
//! `cargo run --release -p bevy_ik_rig_bench --bin compare`
//! (`-- --quick` for fewer frames, `-- --only peer,crowd` for some sections;
//! needs Node.js for the three.js row)

use bevy_ik_rig::solvers::AimClamp;
use bevy_ik_rig_bench::alloc::CountingAllocator;
use bevy_ik_rig_bench::crowd::{CrowdGround, CrowdOptions, crowd_run_with};
use bevy_ik_rig_bench::peer::{FrameFigures, PeerRun, Side, StartPose, Targets, peer_run};
use bevy_ik_rig_bench::solver::*;
use bevy_ik_rig_bench::{Chain, Rng, median, random_chain, reachable_target};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs of each crowd configuration (1 and 2 threads taking turns).
const CROWD_ROUNDS: usize = 3;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("crowd") {
        // A child process: the thread count is fixed once per process.
        let number = |index: usize| {
            args[index]
                .parse::<usize>()
                .expect("crowd N THREADS WARMUP FRAMES")
        };
        let options = CrowdOptions::from_args(&args[5..]).expect("crowd options");
        let figures = crowd_run_with(number(1), number(2), number(3), number(4), options);
        println!(
            "{{\"animation_ms\":{},\"ik_ms\":{},\"foot_planting_ms\":{},\"arm_ms\":{},\"aim_ms\":{},\"frame_ms\":{},\"ik_allocations\":{},\"frame_allocations\":{},\"worst_leg_error\":{},\"worst_arm_error\":{},\"mean_arm_sweeps\":{},\"worst_aim_error\":{},\"aims_on_target\":{},\"rays\":{},\"ray_hits\":{},\"feet_held\":{}}}",
            figures.animation_ms,
            figures.ik_ms,
            figures.foot_planting_ms,
            figures.arm_ms,
            figures.aim_ms,
            figures.frame_ms,
            figures.ik_allocations,
            figures.frame_allocations,
            figures.worst_leg_error,
            figures.worst_arm_error,
            figures.mean_arm_sweeps,
            figures.worst_aim_error,
            figures.aims_on_target,
            figures.rays,
            figures.ray_hits,
            figures.feet_held
        );
        return;
    }
    let quick = args.iter().any(|arg| arg == "--quick");
    println!("# bevy_ik_rig benchmarks\n");
    println!("{}\n", machine());

    // `--only solvers,peer` (any of solvers, threejs, peer, coherent,
    // crowd, aim, aim-crowd, ground, locking) runs those sections alone.
    let only = args
        .iter()
        .position(|arg| arg == "--only")
        .and_then(|index| args.get(index + 1));
    let wanted = |section: &str| only.is_none_or(|only| only.split(',').any(|s| s == section));
    if wanted("solvers") {
        solver_level(quick);
    }
    if wanted("threejs") {
        three_js(quick);
    }
    if wanted("peer") {
        peer(quick);
    }
    if wanted("coherent") {
        coherent(quick);
    }
    if wanted("crowd") {
        crowd(quick);
    }
    if wanted("aim") {
        aim_solver(quick);
    }
    if wanted("aim-crowd") {
        aim_crowd(quick);
    }
    if wanted("ground") {
        ground_crowd(quick);
    }
    if wanted("locking") {
        locking_crowd(quick);
    }
}

/// The feet's ground rays through each ground query, in the app: the crowd
/// of 1,000 on the same hills as a height function, as meshes and as
/// avian3d colliders. The rays' cost is the foot planting time less that
/// on the height function (whose "ray" is one evaluation of the function).
fn ground_crowd(quick: bool) {
    let characters = 1000;
    println!(
        "## Ground rays: the crowd of {characters} (one ray per leg per frame) on the same hills through each `GroundQuery`\n"
    );
    println!(
        "Tiles are 4 m with 10 cm cells (3,200 triangles each); the heightfield collider has the same cells. \"Ray cost\" is foot planting's time less its time on the height function, per ray.\n"
    );
    println!(
        "| ground | threads | rays per frame | rays that hit | foot planting ms | ray cost, ns per ray | worst planted ankle error, mm |"
    );
    println!("|---|---|---|---|---|---|---|");
    for threads in [1usize, 2] {
        let mut baseline = None;
        for ground in CrowdGround::ALL {
            let options = CrowdOptions {
                ground,
                ..CrowdOptions::default()
            };
            let row = format!("| {} | {threads}", ground.description());
            let Some(figures) = crowd_row(characters, threads, quick, options, &row, 4) else {
                continue;
            };
            let number = |key: &str| figures[key].as_f64().unwrap_or(f64::NAN);
            let feet_ms = number("foot_planting_ms");
            let baseline_ms = *baseline.get_or_insert(feet_ms);
            println!(
                "| {} | {threads} | {:.0} | {:.1} % | {feet_ms:.3} | {:.0} | {:.2} |",
                ground.description(),
                number("rays"),
                100.0 * number("ray_hits"),
                (feet_ms - baseline_ms) * 1e6 / number("rays"),
                1e3 * number("worst_leg_error"),
            );
        }
    }
    println!();
}

/// Foot locking's cost in the app: the crowd walking forward (not in
/// place) on the height field, with and without its stance feet held.
fn locking_crowd(quick: bool) {
    println!(
        "## Crowd walking forward with foot locking: the crowd's roots move at the clip's speed; `FootLocking` off, then on\n"
    );
    println!(
        "| characters | threads | locking | animation sampling ms | foot planting ms | feet / animation | legs held (last frame) | heap allocations in IK per frame |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for characters in [1000usize, 10000] {
        for threads in [1usize, 2] {
            for locking in [false, true] {
                let options = CrowdOptions {
                    locking,
                    ..CrowdOptions::default()
                };
                let row = format!("| {characters} | {threads} | {locking}");
                let Some(figures) = crowd_row(characters, threads, quick, options, &row, 4) else {
                    continue;
                };
                let number = |key: &str| figures[key].as_f64().unwrap_or(f64::NAN);
                println!(
                    "| {characters} | {threads} | {} | {:.2} | {:.3} | {:.3} | {:.1} % | {:.1} |",
                    if locking { "on" } else { "off" },
                    number("animation_ms"),
                    number("foot_planting_ms"),
                    number("foot_planting_ms") / number("animation_ms"),
                    100.0 * number("feet_held"),
                    number("ik_allocations"),
                );
            }
        }
    }
    println!();
}

/// Look-at: the solver one chain at a time, per solve and per aimed joint
/// (against ozz-animation's `IKAimJob`, 62 ns per solve of one joint,
/// measured on this machine).
fn aim_solver(quick: bool) {
    let repeats = if quick { 5 } else { 31 };
    println!("## Aim (`solve_aim`, one thread): ns per solve and per aimed joint\n");
    println!(
        "| chain | clamp | ns per solve | ns per joint | on target (within 1e-4 x distance) of those not clamped | worst miss / distance | clamped |"
    );
    println!("|---|---|---|---|---|---|---|");
    for joints in [1usize, 3, 4] {
        let cases = aim_cases(joints, 4096, 40 + joints as u64);
        for (name, clamp) in [
            ("none", AimClamp::NONE),
            ("cone 80 deg", AimClamp::cone(80f32.to_radians())),
        ] {
            let figures = measure_aim(&cases, clamp, repeats * 4);
            println!(
                "| {joints} joint{} | {name} | {:.1} | {:.1} | {:.2} % | {:.1e} | {:.1} % |",
                if joints == 1 { "" } else { "s" },
                figures.ns_per_solve,
                figures.ns_per_solve / joints as f64,
                100.0 * figures.on_target_share,
                figures.worst_relative_miss,
                100.0 * figures.clamped_share,
            );
        }
    }
    let cases = aim_cases(1, 4096, 41);
    for (name, clamp) in [
        ("none", AimClamp::NONE),
        ("cone 80 deg", AimClamp::cone(80f32.to_radians())),
    ] {
        let (ns, same) = measure_aim_batched(&cases, clamp, repeats * 4);
        println!(
            "| 1 joint, batched (`solve_aim_many`) | {name} | {ns:.1} | {ns:.1} | {} | | |",
            if same {
                "the one-joint solve's bits"
            } else {
                "**differs from the one-joint solve**"
            },
        );
    }
    println!();
}

/// Look-at in the app: a crowd whose heads look at a target.
fn aim_crowd(quick: bool) {
    println!(
        "## Crowd with heads looking: each mannequin of the crowd above also turns chest, neck and head (`AimIk`, 3 joints), or its head alone (one joint: `solve_aim_many`'s lanes), toward one target flying over the crowd (80 degree cone, kept level, 300 degrees per second)\n"
    );
    println!(
        "| looking | characters | threads | animation sampling ms | aim ms | aim / animation | IK ms (all) | heads on target | worst miss on target |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (head_only, characters) in [
        (false, 1000usize),
        (false, 10000),
        (true, 1000),
        (true, 10000),
    ] {
        for threads in [1usize, 2] {
            let options = CrowdOptions {
                heads: true,
                head_only,
                ..CrowdOptions::default()
            };
            let looking = if head_only {
                "head"
            } else {
                "chest, neck, head"
            };
            let row = format!("| {looking} | {characters} | {threads}");
            let Some(figures) = crowd_row(characters, threads, quick, options, &row, 5) else {
                continue;
            };
            let number = |key: &str| figures[key].as_f64().unwrap_or(f64::NAN);
            println!(
                "{row} | {:.2} | {:.3} | {:.3} | {:.2} | {:.1} % | {:.1e} |",
                number("animation_ms"),
                number("aim_ms"),
                number("aim_ms") / number("animation_ms"),
                number("ik_ms"),
                100.0 * number("aims_on_target"),
                number("worst_aim_error"),
            );
        }
    }
    println!();
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|line| line.starts_with("model name"))
                .and_then(|line| line.split(':').nth(1))
                .map(|model| model.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    let rustc = Command::new("rustc")
        .arg("-V")
        .output()
        .ok()
        .map(|out| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .unwrap_or_default();
    format!("Machine: {cpu}, {threads} hardware threads; {rustc}; release build.")
}

fn solver_level(quick: bool) {
    let repeats = if quick { 5 } else { 31 };
    println!("## Solver level (pure solvers, one thread)\n");
    println!(
        "| solver | joints | iterations (max) | ns per solve | reached within 1e-3 x reach | mean sweeps |"
    );
    println!("|---|---|---|---|---|---|");
    let cases = two_bone_cases(4096, 1);
    let figures = measure_two_bone(&cases, repeats * 4);
    println!(
        "| analytic two-bone | 2 | - | {:.1} | {:.2} % | - |",
        figures.ns_per_solve,
        100.0 * figures.reached_share
    );
    let figures = measure_two_bone_batched(&cases, repeats * 4);
    println!(
        "| analytic two-bone, batched (`solve_two_bone_many`, {} chains per call) | 2 | - | {:.1} | {:.2} % | - |",
        cases.len(),
        figures.ns_per_solve,
        100.0 * figures.reached_share
    );
    // ozz-animation 0.16's IKTwoBoneJob on these legs, this machine (C++,
    // -O3 -msse2): 137 ns straight, 138 bent.
    for (name, knee_z) in [("straight", 0.0), ("bent, knee z 0.02", 0.02)] {
        let cases = ozz_leg_cases(knee_z);
        let single = measure_two_bone(&cases, repeats * 4);
        let batched = measure_two_bone_batched(&cases, repeats * 4);
        println!(
            "| analytic two-bone, ozz's leg ({name}; ozz 137 / 138 ns) | 2 | - | {:.1} one at a time, {:.1} batched | {:.2} % / {:.2} % | - |",
            single.ns_per_solve,
            batched.ns_per_solve,
            100.0 * single.reached_share,
            100.0 * batched.reached_share
        );
    }
    for joints in [2, 6, 16] {
        let cases = ccd_cases(joints, 1000, 2 + joints as u64);
        for iterations in [10, 32] {
            let figures = measure_ccd(&cases, iterations, repeats);
            println!(
                "| CCD | {joints} | {iterations} | {:.0} | {:.1} % | {:.2} |",
                figures.ns_per_solve,
                100.0 * figures.reached_share,
                figures.mean_iterations
            );
            let figures = measure_ccd_batched(&cases, iterations, repeats);
            println!(
                "| CCD, batched (`solve_ccd_many`, {} chains per call) | {joints} | {iterations} | {:.0} | {:.1} % | {:.2} |",
                cases.len(),
                figures.ns_per_solve,
                100.0 * figures.reached_share,
                figures.mean_iterations
            );
        }
    }
    println!();
}

fn three_js(quick: bool) {
    println!("## CCD, 6 joints, 10 iterations: bevy_ik_rig against three.js's CCDIKSolver\n");
    let mut rng = Rng::new(42);
    let chain = random_chain(&mut rng, 6);
    let targets: Vec<_> = (0..1000)
        .map(|_| reachable_target(&chain, &mut rng))
        .collect();
    let cases = fixed_chain_cases(&chain, &targets);
    let repeats = if quick { 5 } else { 31 };
    let ours = measure_ccd(&cases, 10, repeats);
    let batched = measure_ccd_batched(&cases, 10, repeats);
    let path = std::env::temp_dir().join("bevy_ik_rig_bench_ccd6_cases.json");
    write_cases(&path, &chain, &targets, 10);
    println!(
        "| solver | ns per solve | reached within 1e-3 x reach | mean error | max error | mean sweeps |"
    );
    println!("|---|---|---|---|---|---|");
    println!(
        "| bevy_ik_rig `CcdSolver` (f32) | {:.0} | {:.1} % | {:.2e} | {:.2e} | {:.2} |",
        ours.ns_per_solve,
        100.0 * ours.reached_share,
        ours.mean_error,
        ours.max_error,
        ours.mean_iterations
    );
    println!(
        "| bevy_ik_rig `solve_ccd_many` (f32, the {} targets in one call, 8 chains per SIMD batch) | {:.0} | {:.1} % | {:.2e} | {:.2e} | {:.2} |",
        cases.len(),
        batched.ns_per_solve,
        100.0 * batched.reached_share,
        batched.mean_error,
        batched.max_error,
        batched.mean_iterations
    );
    match run_three_js(&path, quick) {
        Ok(theirs) => {
            let number = |key: &str| theirs[key].as_f64().unwrap_or(f64::NAN);
            println!(
                "| three.js {} `CCDIKSolver` (Node {}, f64) | {:.0} | {:.1} % | {:.2e} | {:.2e} | {:.2} |",
                theirs["three_version"].as_str().unwrap_or("?"),
                theirs["node"].as_str().unwrap_or("?"),
                number("ns_per_solve"),
                100.0 * number("reached_share"),
                number("mean_error"),
                number("max_error"),
                number("sweeps_run_mean"),
            );
            println!(
                "\nOn the same chain, targets and iteration cap, bevy_ik_rig is {:.1}x faster per solve one chain at a time, {:.1}x batched.\n",
                number("ns_per_solve") / ours.ns_per_solve,
                number("ns_per_solve") / batched.ns_per_solve
            );
        }
        Err(why) => println!("| three.js | not run: {why} | | | | |\n"),
    }
}

fn write_cases(path: &Path, chain: &Chain, targets: &[bevy::math::Vec3], iterations: u32) {
    let vec3 = |v: bevy::math::Vec3| format!("[{},{},{}]", v.x, v.y, v.z);
    let quat = |q: bevy::math::Quat| format!("[{},{},{},{}]", q.x, q.y, q.z, q.w);
    let list = |items: Vec<String>| format!("[{}]", items.join(","));
    let json = format!(
        "{{\"joints\":{},\"iterations\":{},\"tolerance\":{},\"reach\":{},\"base_position\":{},\"base_rotation\":{},\"rest\":{},\"offsets\":{},\"targets\":{}}}",
        chain.locals.len(),
        iterations,
        REACHED * chain.reach(),
        chain.reach(),
        vec3(chain.base_position),
        quat(chain.base_rotation),
        list(chain.locals.iter().map(|q| quat(*q)).collect()),
        list(chain.offsets.iter().map(|v| vec3(*v)).collect()),
        list(targets.iter().map(|v| vec3(*v)).collect()),
    );
    std::fs::write(path, json).expect("write the cases file");
}

fn run_three_js(cases: &Path, quick: bool) -> Result<serde_json::Value, String> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("threejs");
    if !dir.join("node_modules/three").exists() {
        let status = Command::new("npm")
            .args(["ci", "--silent"])
            .current_dir(&dir)
            .status()
            .map_err(|e| format!("npm: {e}"))?;
        if !status.success() {
            return Err("`npm ci` failed".into());
        }
    }
    let mut command = Command::new("node");
    command
        .arg("ccd_bench.mjs")
        .arg(cases)
        .arg("--detail")
        .current_dir(&dir);
    if quick {
        command.args(["--repeat", "5"]);
    }
    let out = command.output().map_err(|e| format!("node: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().ok_or("no output")?;
    serde_json::from_str(line).map_err(|e| format!("{e}: {line}"))
}

fn peer(quick: bool) {
    let (warmup, frames) = if quick { (5, 20) } else { (20, 240) };
    // Each row is run this many times, the rows taking turns, and its
    // median time shown: on this shared machine one run's figure moved by
    // a quarter from run to run (the twenty-ninth session), with the
    // machine's speed, so that a ratio of two rows run one after the other
    // moved with it.
    let runs = if quick { 1 } else { 5 };
    println!(
        "## Same chains, same targets, headless Bevy app: bevy_ik_rig against bevy_mod_inverse_kinematics 0.12\n"
    );
    println!(
        "1000 chains, a new reachable target each frame, chains back at rest before IK (as after animation), one thread; {}.\n",
        if runs == 1 {
            format!("one run of {frames} frames a row")
        } else {
            format!(
                "each row's time the median of {runs} runs of {frames} frames, the rows taking turns"
            )
        }
    );
    println!(
        "| chains | solver | ms per frame in IK | reached within 1e-3 x reach | mean error | max error |"
    );
    println!("|---|---|---|---|---|---|");
    // The peer stops once the squared distance is below 0.001: 3.16 cm.
    let peer_tolerance = 0.001f32.sqrt();
    /// One row: whose solver, its iteration cap, our CCD's tolerance (1e-3
    /// x reach unless given).
    #[derive(Clone, Copy)]
    struct Row {
        side: Side,
        iterations: u32,
        tolerance: Option<f32>,
    }
    let ours = |iterations, tolerance| Row {
        side: Side::Ours,
        iterations,
        tolerance,
    };
    let peer_solver = Row {
        side: Side::Peer,
        iterations: 10,
        tolerance: None,
    };
    for joints in [2, 6] {
        let rows = if joints == 2 {
            vec![ours(10, None), peer_solver]
        } else {
            // 10 iterations leave a few of our chains further off than the
            // peer's worst; 16 is the cap at which ours is as accurate as
            // the peer's or better in all three columns.
            vec![
                ours(10, None),
                ours(16, None),
                ours(10, Some(peer_tolerance)),
                peer_solver,
            ]
        };
        // Every row's runs, the rows taking turns.
        let mut runs_of_row: Vec<Vec<FrameFigures>> = vec![Vec::new(); rows.len()];
        for _ in 0..runs {
            for (row, row_runs) in rows.iter().zip(&mut runs_of_row) {
                row_runs.push(peer_run(PeerRun {
                    side: row.side,
                    joints,
                    chains: 1000,
                    iterations: row.iterations,
                    tolerance: row.tolerance,
                    warmup,
                    frames,
                    seed: 11,
                    targets: Targets::Jumping,
                    start: StartPose::Rest,
                }));
            }
        }
        let mut times = Vec::new();
        for (row, row_runs) in rows.iter().zip(runs_of_row) {
            let Row {
                side,
                iterations,
                tolerance,
            } = *row;
            // The median time; the accuracy is the same in each run.
            let mut run_times: Vec<f64> = row_runs.iter().map(|run| run.ms_per_frame).collect();
            let figures = FrameFigures {
                ms_per_frame: median(&mut run_times),
                ..row_runs[0]
            };
            let name = match (side, joints, tolerance) {
                (Side::Ours, 2, _) => "bevy_ik_rig `TwoBoneIk`".to_string(),
                (Side::Ours, _, None) => {
                    format!("bevy_ik_rig `CcdIk`, {iterations} iterations, tolerance 1e-3 x reach")
                }
                (Side::Ours, _, Some(_)) => format!(
                    "bevy_ik_rig `CcdIk`, {iterations} iterations, the peer's tolerance (3.16 cm)"
                ),
                (Side::Peer, _, _) => format!(
                    "bevy_mod_inverse_kinematics `IkConstraint`, {iterations} iterations (stops within 3.16 cm)"
                ),
            };
            println!(
                "| 1000 x {joints} joints | {name} | {:.3} | {:.1} % | {:.2e} | {:.2e} |",
                figures.ms_per_frame,
                100.0 * figures.reached_share,
                figures.mean_error,
                figures.max_error
            );
            times.push((name, figures.ms_per_frame));
        }
        let (_, peer) = times.pop().expect("the peer's row is last");
        for (name, ours) in &times {
            let name = name.trim_start_matches("bevy_ik_rig ");
            println!("| | peer time / ours ({name}) | {:.2} | | | |", peer / ours);
        }
    }
    println!();
}

/// Targets that move smoothly, as in a game: ours against the peer in the
/// app, and (pure solver) whether CCD started from last frame's solution
/// saves sweeps.
fn coherent(quick: bool) {
    let (warmup, frames) = if quick { (5, 20) } else { (20, 240) };
    println!(
        "## Targets moving smoothly: each chain's target goes round a circle it reaches all round (radius 0.2 x reach, less where its reachable band is narrower) at one reach per second, 60 frames per second\n"
    );
    println!(
        "1000 chains, headless Bevy app, one thread; the chains at their rest pose before IK each frame (as after animation), or left where IK put them last frame.\n"
    );
    println!(
        "| chains | solver | chains start from | ms per frame in IK | reached within 1e-3 x reach | mean error | max error | mean sweeps |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for joints in [2, 6] {
        let mut rows = vec![
            (Side::Ours, StartPose::Rest),
            (Side::Peer, StartPose::Rest),
            (Side::Peer, StartPose::LastSolution),
        ];
        if joints > 2 {
            // `CcdIk::warm_start` (the two-bone solve has nothing to warm).
            rows.push((Side::Ours, StartPose::LastSolution));
        }
        let mut times = Vec::new();
        for (side, start) in rows {
            let figures = peer_run(PeerRun {
                side,
                joints,
                chains: 1000,
                iterations: 10,
                tolerance: None,
                warmup,
                frames,
                seed: 11,
                targets: Targets::Circling,
                start,
            });
            let name = match (side, joints, start) {
                (Side::Ours, 2, _) => "bevy_ik_rig `TwoBoneIk`",
                (Side::Ours, _, StartPose::Rest) => {
                    "bevy_ik_rig `CcdIk`, 10 iterations, tolerance 1e-3 x reach"
                }
                (Side::Ours, _, StartPose::LastSolution) => {
                    "bevy_ik_rig `CcdIk`, 10 iterations, tolerance 1e-3 x reach, `warm_start`"
                }
                (Side::Peer, _, _) => {
                    "bevy_mod_inverse_kinematics `IkConstraint`, 10 iterations (stops within 3.16 cm)"
                }
            };
            let from = match start {
                StartPose::Rest => "rest",
                StartPose::LastSolution => "last frame's solution",
            };
            let sweeps = figures
                .mean_sweeps
                .map_or("-".to_string(), |sweeps| format!("{sweeps:.2}"));
            println!(
                "| 1000 x {joints} joints | {name} | {from} | {:.3} | {:.1} % | {:.2e} | {:.2e} | {sweeps} |",
                figures.ms_per_frame,
                100.0 * figures.reached_share,
                figures.mean_error,
                figures.max_error
            );
            times.push(figures.ms_per_frame);
        }
        println!(
            "| | peer time / ours (both from rest) | | {:.2} | | | | |",
            times[1] / times[0]
        );
        if let Some(warm) = times.get(3) {
            println!(
                "| | peer time / ours (both from last frame's solution) | | {:.2} | | | | |",
                times[2] / warm
            );
        }
    }
    println!();
    println!(
        "Our CCD (pure solver, `CcdSolver`, 6 joints, 10 iterations, tolerance 1e-3 x reach) on the same kind of targets, 1000 chains x {frames} frames, each solve timed alone:\n"
    );
    let figures = measure_ccd_warm_start(6, 1000, frames, 10);
    println!(
        "| starts from | ns per solve | reached within 1e-3 x reach | mean error | max error | mean sweeps |"
    );
    println!("|---|---|---|---|---|---|");
    for (from, run) in [
        ("rest", figures.cold),
        ("last frame's solution", figures.warm),
    ] {
        println!(
            "| {from} | {:.0} | {:.1} % | {:.2e} | {:.2e} | {:.2} |",
            run.ns_per_solve,
            100.0 * run.reached_share,
            run.mean_error,
            run.max_error,
            run.mean_iterations
        );
    }
    println!(
        "\nThe two put the effector at most {:.2e} reach apart; their joints are {:.2e} reach apart on average (the warm chain's shape drifts from the one solved from rest).\n",
        figures.worst_effector_apart, figures.mean_joint_apart
    );
}

/// Frames to warm up and to measure for a crowd of `characters`.
fn crowd_frames(quick: bool, characters: usize) -> (usize, usize) {
    match (quick, characters) {
        (true, _) => (10, 20),
        (false, 1000) => (60, 240),
        (false, _) => (30, 90),
    }
}

/// [`crowd_child`] for one row of a table: its figures, or `None` after
/// printing the row (`row`: its first cells) as failed, with `empty` empty
/// cells.
fn crowd_row(
    characters: usize,
    threads: usize,
    quick: bool,
    options: CrowdOptions,
    row: &str,
    empty: usize,
) -> Option<serde_json::Value> {
    let frames = crowd_frames(quick, characters);
    crowd_child(characters, threads, frames, &options.args())
        .map_err(|error| println!("{row} | failed: {error}{}", " |".repeat(empty + 1)))
        .ok()
}

/// One crowd run in a child process of this binary (the thread count is
/// fixed once per process), `extra` appended to its arguments: its figures,
/// or the last line it wrote to stderr.
fn crowd_child(
    characters: usize,
    threads: usize,
    (warmup, frames): (usize, usize),
    extra: &[String],
) -> Result<serde_json::Value, String> {
    let exe = std::env::current_exe().expect("own path");
    let mut args = vec![
        "crowd".to_string(),
        characters.to_string(),
        threads.to_string(),
        warmup.to_string(),
        frames.to_string(),
    ];
    args.extend(extra.iter().cloned());
    let out = Command::new(&exe)
        .args(&args)
        .output()
        .expect("run the crowd");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()
        .and_then(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .ok_or_else(|| {
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .to_string()
        })
}

fn crowd(quick: bool) {
    println!(
        "## Crowd: mannequins walking with an AnimationPlayer, two planted legs on a height field, one CCD arm\n"
    );
    println!(
        "| characters | threads | animation sampling ms | IK ms | of which feet / arm | IK / animation | frame ms | heap allocations in IK per frame | in the whole frame |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for characters in [1000usize, 10000] {
        let frames = crowd_frames(quick, characters);
        // Each configuration runs CROWD_ROUNDS times, 1 and 2 threads taking
        // turns, and the median of each figure is shown: one run's
        // 2-thread speed-up varied from 1.33x to 1.72x on this machine.
        let rounds = if quick { 1 } else { CROWD_ROUNDS };
        let mut runs: [Vec<serde_json::Value>; 2] = [Vec::new(), Vec::new()];
        for _ in 0..rounds {
            for (slot, threads) in [1usize, 2].into_iter().enumerate() {
                match crowd_child(characters, threads, frames, &[]) {
                    Ok(figures) => runs[slot].push(figures),
                    Err(error) => {
                        println!("| {characters} | {threads} | failed: {error} | | | | | | |")
                    }
                }
            }
        }
        let number =
            |figures: &serde_json::Value, key: &str| figures[key].as_f64().unwrap_or(f64::NAN);
        let median_of = |slot: usize, figure: &dyn Fn(&serde_json::Value) -> f64| {
            let mut values: Vec<f64> = runs[slot].iter().map(figure).collect();
            if values.is_empty() {
                f64::NAN
            } else {
                median(&mut values)
            }
        };
        for (slot, threads) in [1usize, 2].into_iter().enumerate() {
            let key = |name: &'static str| move |figures: &serde_json::Value| number(figures, name);
            println!(
                "| {characters} | {threads} | {:.2} | {:.2} | {:.2} / {:.2} | {:.2} | {:.2} | {:.1} | {:.0} |",
                median_of(slot, &key("animation_ms")),
                median_of(slot, &key("ik_ms")),
                median_of(slot, &key("foot_planting_ms")),
                median_of(slot, &key("arm_ms")),
                median_of(slot, &|figures| number(figures, "ik_ms")
                    / number(figures, "animation_ms")),
                median_of(slot, &key("frame_ms")),
                median_of(slot, &key("ik_allocations")),
                median_of(slot, &key("frame_allocations")),
            );
        }
        let mut speedups: Vec<f64> = runs[0]
            .iter()
            .zip(&runs[1])
            .map(|(one, two)| number(one, "ik_ms") / number(two, "ik_ms"))
            .collect();
        let each = speedups
            .iter()
            .map(|speedup| format!("{speedup:.2}"))
            .collect::<Vec<_>>()
            .join(", ");
        if !speedups.is_empty() {
            println!(
                "| {characters} | 2 vs 1 | | {:.2}x faster (runs: {each}) | | | | | |",
                median(&mut speedups)
            );
        }
    }
    println!();
}
