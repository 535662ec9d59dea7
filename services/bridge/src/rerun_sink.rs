//! Where the Rerun data goes ([`RerunSink`]) and opening the recording stream for it.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use rerun::RecordingStream;

/// Where the Rerun data goes.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum RerunSink {
    /// No Rerun output.
    #[default]
    None,
    /// Write an `.rrd` file.
    Save(PathBuf),
    /// Stream to a running viewer over gRPC, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// Start a viewer (`rerun` on the PATH, from `pip install rerun-sdk==0.36.3`) and stream
    /// to it.
    Spawn,
}

/// The default viewer URL (`rerun+http://127.0.0.1:9876/proxy`).
pub const DEFAULT_VIEWER_URL: &str = rerun::DEFAULT_CONNECT_URL;

/// The application id of wmra recordings.
pub const APP_ID: &str = "wmra";

/// Open the recording stream for `sink` (`None` for [`RerunSink::None`]). The caller passes it
/// to [`crate::run`]; tests pass `RecordingStream::memory()` instead. It may block (it probes a
/// viewer's port for up to a second, or starts a viewer): from async code call
/// [`open_rerun_async`].
pub fn open_rerun(sink: &RerunSink, app_id: &str) -> anyhow::Result<Option<RecordingStream>> {
    let app = rerun::ApplicationId::try_new(app_id)
        .map_err(|e| anyhow::anyhow!("rerun application id {app_id:?}: {e}"))?;
    let b = rerun::RecordingStreamBuilder::new(app);
    let rec = match sink {
        RerunSink::None => return Ok(None),
        RerunSink::Save(path) => b
            .save(path)
            .with_context(|| format!("--save {}", path.display()))?,
        RerunSink::Connect(url) => {
            viewer_reachable(url).with_context(|| format!("--connect-viewer {url}"))?;
            b.connect_grpc_opts(url.clone())
                .with_context(|| format!("--connect-viewer {url}"))?
        }
        RerunSink::Spawn => b.spawn().context(
            "--spawn: could not start the Rerun viewer; install it with `pip install rerun-sdk==0.36.3`",
        )?,
    };
    Ok(Some(rec))
}

/// Refuse a viewer URL nobody listens on: the SDK's gRPC client would queue data and, once its
/// queue is full, block the logging thread until a viewer appears.
fn viewer_reachable(url: &str) -> anyhow::Result<()> {
    use std::net::{TcpStream, ToSocketAddrs};
    let rest = url
        .split_once("://")
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow::anyhow!("not a URL like {DEFAULT_VIEWER_URL}"))?;
    let authority = rest.split('/').next().unwrap_or(rest);
    let addrs: Vec<_> = authority
        .to_socket_addrs()
        .with_context(|| format!("{authority:?} is not a host:port"))?
        .collect();
    for a in &addrs {
        if TcpStream::connect_timeout(a, Duration::from_secs(1)).is_ok() {
            return Ok(());
        }
    }
    anyhow::bail!(
        "no Rerun viewer listens at {authority}: start one with `rerun` (pip install rerun-sdk==0.36.3), or use --spawn or --save FILE.rrd"
    )
}

/// [`open_rerun`] off the async runtime's threads.
pub async fn open_rerun_async(
    sink: &RerunSink,
    app_id: &str,
) -> anyhow::Result<Option<RecordingStream>> {
    let (sink, app) = (sink.clone(), app_id.to_string());
    tokio::task::spawn_blocking(move || open_rerun(&sink, &app))
        .await
        .context("opening the Rerun sink")?
}
