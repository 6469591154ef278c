//! Heavy churn (issue 7): chains spawned and despawned every frame; the
//! entity count and the resident memory stay flat. A test binary of its
//! own, so the memory figure is this test's alone. `IK_CHURN_FULL=1` runs
//! the full 10,000 chains x 1,000 frames (18 minutes in a debug build
//! here, sharing the machine with a CI run: entities 30,041 at frame 100
//! and at the end, resident memory 77.5 MB then 77.4 MB); the default is
//! 1,000 chains x 60 frames.

mod common;

use bevy::prelude::*;
use bevy_ik_rig::prelude::*;
use common::*;

fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Spawns and despawns `chains` chains every frame: the entity count and
/// the memory stay flat.
#[test]
fn chain_churn_keeps_entities_and_memory_flat() {
    let full = std::env::var_os("IK_CHURN_FULL").is_some();
    let (chains, frames) = if full { (10_000, 1_000) } else { (1_000, 60) };
    let mut app = headless_app();
    let count = |app: &mut App| app.world_mut().query::<Entity>().iter(app.world()).count();
    let baseline = count(&mut app);
    let mut live: Vec<Entity> = Vec::new();
    let mut rng = Rng::new(99);
    let mut samples = Vec::new();
    let started = std::time::Instant::now();
    for frame in 0..frames {
        for root in live.drain(..) {
            app.world_mut().entity_mut(root).despawn();
        }
        for index in 0..chains {
            let base = Vec3::new(rng.range(-5.0, 5.0), 0.0, rng.range(-5.0, 5.0));
            let bones = spawn_bones(app.world_mut(), None, &[base, Vec3::X * 0.5, Vec3::X * 0.4]);
            let target = IkTarget::Position(base + Vec3::new(0.3, 0.4, 0.1));
            if index % 2 == 0 {
                app.world_mut().entity_mut(bones[2]).insert(TwoBoneIk {
                    target,
                    ..default()
                });
            } else {
                app.world_mut().entity_mut(bones[2]).insert(CcdIk {
                    target,
                    chain_length: 2,
                    ..default()
                });
            }
            live.push(bones[0]);
        }
        app.update();
        if frame == frames / 10 || frame == frames - 1 {
            samples.push((count(&mut app), resident_bytes().unwrap_or(0)));
        }
    }
    let (early, late) = (samples[0], samples[1]);
    println!(
        "churn: {chains} chains spawned and despawned per frame for {frames} frames in {:.1} s; \
         entities {} at frame {} and {} at the end (baseline {baseline}); resident memory {:.1} MB then {:.1} MB",
        started.elapsed().as_secs_f32(),
        early.0,
        frames / 10,
        late.0,
        early.1 as f64 / 1e6,
        late.1 as f64 / 1e6
    );
    assert_eq!(early.0, late.0, "the entity count grew");
    assert_eq!(late.0, baseline + 3 * chains);
    if early.1 > 0 {
        assert!(
            late.1 < early.1 + early.1 / 5 + 16_000_000,
            "resident memory grew from {} to {} bytes",
            early.1,
            late.1
        );
    } else {
        println!(
            "skipped: the resident memory check (no /proc/self/statm on this system); the entity count was checked"
        );
    }
}
