//! Compiles `wmra/v1/wmra.proto` with protox (pure Rust, no system `protoc`) and prost-build.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "wmra/v1/wmra.proto";
    println!("cargo:rerun-if-changed={proto}");
    println!("cargo:rerun-if-changed=build.rs");
    let fds = protox::compile([proto], ["."])?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
