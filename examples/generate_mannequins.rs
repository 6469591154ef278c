//! Writes the project's own characters into `assets/`: two rigged, skinned
//! mannequins with walk and idle clips, of different proportions and bone
//! names (a retargeting pair). The files in the repository come from this.
//!
//! `cargo run --example generate_mannequins --features mannequin`

use bevy_ik_rig::mannequin::{MannequinSpec, write_glb};

fn main() -> std::io::Result<()> {
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    std::fs::create_dir_all(&out)?;
    for spec in [MannequinSpec::standard(), MannequinSpec::stocky()] {
        let clips = [spec.sample_walk(48), spec.sample_idle(48)];
        let bytes = write_glb(&spec, &clips);
        let path = out.join(format!("{}.glb", spec.name));
        std::fs::write(&path, &bytes)?;
        println!(
            "wrote {} ({} bytes, {:.2} m tall, walks at {:.2} m/s)",
            path.display(),
            bytes.len(),
            spec.height(),
            spec.walk_speed()
        );
    }
    Ok(())
}
