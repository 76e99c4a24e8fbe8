//! Compiles `proto/` with protox (a pure-Rust protobuf compiler, so `cargo build` needs no
//! `protoc` on the machine) into the gRPC stubs of `src/grpc`, and writes the encoded
//! descriptor sets that server reflection serves: ours (`territory.v1`) and DeepMind's
//! environment protocol (`dm_env_rpc.v1`, vendored with `google.rpc.Status`).

use std::path::PathBuf;

use protox::prost::Message as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    // sqlx's `migrate!` embeds the files of `migrations/`; a changed migration must rebuild.
    println!("cargo:rerun-if-changed=migrations");

    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    for (root, descriptor) in [
        ("territory/v1/territory.proto", "territory_descriptor.bin"),
        (
            "dm_env_rpc/v1/dm_env_rpc.proto",
            "dm_env_rpc_descriptor.bin",
        ),
    ] {
        let fds = protox::compile([root], ["proto"])?;
        std::fs::write(out.join(descriptor), fds.encode_to_vec())?;
        tonic_prost_build::configure()
            .emit_rerun_if_changed(false)
            .compile_fds(fds)?;
    }
    Ok(())
}
