//! The bridge's command line ([`Args`]) and its program ([`main`]).

use std::path::PathBuf;

use wmra_bus::ServiceArgs;

use crate::rerun_sink::{open_rerun_async, RerunSink, DEFAULT_VIEWER_URL};
use crate::{run, Config, Params, Summary, APP_ID};

/// CLI arguments of the bridge (also `wmra bridge`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags, model, parameter file (see `Params`), instance name (default `main`).
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Write the JSON-lines recording, one line per plant step.
    #[arg(long, value_name = "FILE.jsonl")]
    pub record: Option<PathBuf>,
    /// Write the run as MCAP as it goes (Foxglove, Rerun, ROS tools): the record's lines as
    /// joint states and frame transforms, the scene, the URDF. A new file: it cannot be
    /// continued by --append.
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "append")]
    pub mcap: Option<PathBuf>,
    /// Save the Rerun recording to a file.
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["connect_viewer", "spawn"])]
    pub save: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = DEFAULT_VIEWER_URL,
        conflicts_with = "spawn"
    )]
    pub connect_viewer: Option<String>,
    /// Start a Rerun viewer and stream to it (`pip install rerun-sdk==0.36.3`).
    #[arg(long)]
    pub spawn: bool,
    /// Log every Nth plant step to Rerun (overrides `every` of --params).
    #[arg(long, value_name = "N")]
    pub every: Option<u64>,
    /// Append to an existing --record file (a restarted bridge): after its last complete
    /// line, the missed steps fetched from the plant's history.
    #[arg(long, requires = "record")]
    pub append: bool,
}

impl Args {
    /// The Rerun sink these flags ask for.
    pub fn rerun_sink(&self) -> RerunSink {
        if let Some(p) = &self.save {
            RerunSink::Save(p.clone())
        } else if let Some(url) = &self.connect_viewer {
            RerunSink::Connect(url.clone())
        } else if self.spawn {
            RerunSink::Spawn
        } else {
            RerunSink::None
        }
    }

    /// Build the configuration (reads the files).
    pub fn into_config(self) -> anyhow::Result<Config> {
        let rerun = self.rerun_sink();
        let c = self.service.load("main", |p: &mut Params| {
            if let Some(n) = self.every {
                p.every = n;
            }
            if self.append {
                p.append = true;
            }
        })?;
        Ok(Config {
            topics: c.topics,
            instance: c.instance,
            model: c.model,
            params: c.params,
            record: self.record,
            mcap: self.mcap,
            rerun,
        })
    }
}

/// The bridge as a program: open the session and the Rerun sink from the flags, and run until
/// the run finishes or Ctrl-C / SIGTERM.
pub async fn main(args: Args) -> anyhow::Result<Summary> {
    let zenoh = args.service.zenoh.clone();
    let cfg = args.into_config()?;
    let rec = open_rerun_async(&cfg.rerun, APP_ID).await?;
    if let Some(rec) = &rec {
        if let Err(e) = rec.send_recording_name(cfg.topics.run()) {
            tracing::warn!("rerun recording name: {e}");
        }
    }
    let summary = wmra_bus::serve(&zenoh, |s| async move {
        run(&s, cfg, rec, wmra_bus::shutdown_signal()).await
    })
    .await?;
    if let Some(why) = &summary.incomplete {
        anyhow::bail!("{why}");
    }
    Ok(summary)
}
