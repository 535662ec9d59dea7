//! Compiles `wmra/v1/wmra.proto` and the Foxglove schemas of `foxglove/` (the MCAP output's)
//! with protox (pure Rust, no system `protoc`; it brings the well-known types such as
//! `google/protobuf/timestamp.proto`) and prost-build, and writes one serialized
//! `FileDescriptorSet` per MCAP schema (the root file and its imports, no source info) to
//! `OUT_DIR`.

use std::path::PathBuf;

/// The files whose messages are generated; the Foxglove ones also name an MCAP schema's
/// descriptor set file.
const ROOTS: [(&str, &str); 3] = [
    ("wmra/v1/wmra.proto", "wmra.fds"),
    (
        "foxglove/FrameTransforms.proto",
        "foxglove_frame_transforms.fds",
    ),
    ("foxglove/SceneUpdate.proto", "foxglove_scene_update.fds"),
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=wmra");
    println!("cargo:rerun-if-changed=foxglove");
    for dir in ["wmra/v1", "foxglove"] {
        for entry in std::fs::read_dir(dir)? {
            println!("cargo:rerun-if-changed={}", entry?.path().display());
        }
    }
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    for (root, name) in ROOTS {
        let bytes = protox::Compiler::new(["."])?
            .include_imports(true)
            .include_source_info(false)
            .open_file(root)?
            .encode_file_descriptor_set();
        std::fs::write(out.join(name), bytes)?;
    }
    let fds = protox::compile(ROOTS.map(|(root, _)| root), ["."])?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
