//! `tpdg serve`: the guidance service on the configured listeners until SIGTERM or SIGINT.

use std::process::ExitCode;

use anyhow::{Context, Result};
use tokio::net::TcpListener;
use tpdg::Config;

use super::ConfigArgs;

/// Arguments of `tpdg serve`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Listen address, overriding server.listen (e.g. 127.0.0.1:0 for any free port). Without
    /// --grpc-listen, gRPC follows it: the same host, the HTTP port + 10000 (0 stays 0), so two
    /// instances on different ports start without more settings.
    #[arg(long)]
    listen: Option<String>,
    /// gRPC listen address, overriding server.grpc_listen ("" switches gRPC off).
    #[arg(long)]
    grpc_listen: Option<String>,
}

/// Logs to stderr: JSON lines when `server.log_format = "json"`, colour only on a terminal.
fn init_tracing(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi);
    if config.server.log_format == "json" {
        fmt.json().init();
    } else {
        fmt.init();
    }
}

/// Binds `addr`, or nothing when it is empty (a listener switched off).
async fn bind(addr: &str) -> Result<Option<TcpListener>> {
    if addr.is_empty() {
        return Ok(None);
    }
    let l = TcpListener::bind(addr)
        .await
        .with_context(|| format!("binding {addr}"))?;
    Ok(Some(l))
}

/// Serves until a shutdown signal, then drains.
pub fn run(args: Args) -> Result<ExitCode> {
    let mut config = args.config.load()?;
    match (args.listen, args.grpc_listen) {
        (Some(l), None) => {
            config.server.grpc_listen = match config.server.grpc_following(&l) {
                Some(g) => g,
                // gRPC off stays off; a malformed --listen is named by validate() below.
                None if config.server.grpc_listen.is_empty()
                    || l.parse::<std::net::SocketAddr>().is_err() =>
                {
                    config.server.grpc_listen.clone()
                }
                None => anyhow::bail!(
                    "--listen {l}: the gRPC port would be its port + {} (over 65535); pass --grpc-listen",
                    tpdg::config::GRPC_PORT_OFFSET
                ),
            };
            config.server.listen = l;
        }
        (l, g) => {
            if let Some(l) = l {
                config.server.listen = l;
            }
            if let Some(g) = g {
                config.server.grpc_listen = g;
            }
        }
    }
    config.validate()?;
    init_tracing(&config);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let state = tpdg::server::AppState::new(config.clone())?;
        let listener = bind(&config.server.listen)
            .await?
            .context("server.listen must not be empty")?;
        let admin = bind(&config.server.admin_listen).await?;
        let grpc = bind(&config.server.grpc_listen).await?;
        let addr = listener.local_addr()?;
        if let Some(reason) = &state.degraded_reason {
            tracing::warn!(%reason, "DEGRADED: serving the full search only");
        }
        tracing::info!(%addr, workers = state.pool.size(), queue = config.server.queue, "listening");
        // The addresses on stdout, for scripts and tests that read the first line(s). Write
        // errors are ignored: a reader that closed the pipe (`tpdg serve | head -1`) must not
        // take the service down (println! panics on EPIPE).
        let mut banner = format!("tpdg listening on http://{addr}\n");
        if let Some(a) = &admin {
            banner += &format!("tpdg metrics on http://{}/metrics\n", a.local_addr()?);
        }
        if let Some(g) = &grpc {
            banner += &format!("tpdg gRPC on {}\n", g.local_addr()?);
        }
        {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            let _ = out.write_all(banner.as_bytes()).and_then(|()| out.flush());
        }
        tpdg::server::serve_all(state, listener, admin, grpc, tpdg::server::shutdown_signal())
            .await?;
        tracing::info!("drained, exiting");
        anyhow::Ok(())
    })?;
    Ok(ExitCode::SUCCESS)
}
