//! Compiles `proto/tpdg/v1/guidance.proto` with protox (pure Rust, no `protoc` binary) into
//! the tonic server and client of `src/grpc/`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let fds = protox::compile(["tpdg/v1/guidance.proto"], ["proto"])?;
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
