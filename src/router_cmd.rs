//! `wmra router`: a Zenoh router — the zenoh crate's own runtime in router mode — that serves any
//! number of runs (every key is under `wmra/<run>/`) and outlives them. Services and `wmra goal`
//! join it as clients (`--mode client -e tcp/HOST:7447`, or `deploy/client.json5`), and keep
//! trying to reach it for `--connect-timeout` (30 s) when it is not up yet.

use std::time::Duration;

use anyhow::Context;
use wmra_bus::{Mode, ZenohArgs};

/// Where the router listens when neither `-l` nor `--config` says: every interface.
pub const DEFAULT_LISTEN: &str = "tcp/0.0.0.0:7447";

/// `wmra router` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    /// Zenoh flags (`--config deploy/router.json5`, `-l tcp/0.0.0.0:7447`, ...). Without `-l`
    /// and without `--config` it listens on tcp/0.0.0.0:7447 (all interfaces).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Stop after this many seconds (default: run until Ctrl-C / SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    pub for_seconds: Option<f64>,
}

/// Run the router until `shutdown` resolves (or `--for-seconds` pass).
pub async fn run(
    mut args: RouterArgs,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    if args.zenoh.mode.is_some_and(|m| m != Mode::Router) {
        anyhow::bail!("--mode: `wmra router` runs in router mode only");
    }
    args.zenoh.mode = Some(Mode::Router);
    if args.zenoh.listen.is_empty() && args.zenoh.config.is_none() {
        args.zenoh.listen = vec![DEFAULT_LISTEN.to_string()];
    }
    let limit = match args.for_seconds {
        Some(s) if !(s.is_finite() && s > 0.0 && s <= 1e7) => {
            anyhow::bail!("--for-seconds {s}: must be in (0, 1e7] seconds")
        }
        Some(s) => Some(Duration::from_secs_f64(s)),
        None => None,
    };
    let listen = args
        .zenoh
        .to_config()?
        .get_json("listen/endpoints")
        .unwrap_or_else(|_| "[]".into());
    let session =
        args.zenoh.open().await.with_context(|| {
            format!("starting the Zenoh router on {listen} (is the port taken?)")
        })?;
    println!("wmra router {} listening on {listen}", session.zid());
    tracing::info!(zid = %session.zid(), "router up on {listen}");
    match limit {
        Some(d) => {
            tokio::select! {
                _ = shutdown => {}
                _ = tokio::time::sleep(d) => {}
            }
        }
        None => shutdown.await,
    }
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router: {e}"))?;
    Ok(())
}
