//! Compiles `proto/` with protox (a pure-Rust protobuf compiler, so `cargo build` needs no
//! `protoc` on the machine) into the gRPC stubs of `src/grpc`, and writes the encoded
//! descriptor set that server reflection serves.

use std::path::PathBuf;

use protox::prost::Message as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    // sqlx's `migrate!` embeds the files of `migrations/`; a changed migration must rebuild.
    println!("cargo:rerun-if-changed=migrations");

    let fds = protox::compile(["territory/v1/territory.proto"], ["proto"])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("territory_descriptor.bin"), fds.encode_to_vec())?;
    tonic_prost_build::configure()
        .emit_rerun_if_changed(false)
        .compile_fds(fds)?;
    Ok(())
}
