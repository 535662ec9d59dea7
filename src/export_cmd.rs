//! `wmra export RECORD.jsonl --mcap FILE`: a JSONL record as MCAP (the channels of
//! `wmra_bridge::mcap`), for the model the record was made with.

use std::path::PathBuf;

use anyhow::Context;

use crate::args::ModelArgs;

/// `wmra export`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The record (JSONL, as `--record` writes it).
    pub record: PathBuf,
    /// The MCAP file to write (created or replaced).
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: PathBuf,
    /// The model the record was made with.
    #[command(flatten)]
    pub model: ModelArgs,
}

/// Convert the record; prints what was written.
pub fn run(args: &ExportArgs) -> anyhow::Result<i32> {
    let chain = args.model.load()?;
    let text = std::fs::read_to_string(&args.record)
        .with_context(|| format!("reading the record {}", args.record.display()))?;
    let lines = wmra_bridge::parse_lines(&text)
        .with_context(|| format!("{}: not a wmra record", args.record.display()))?;
    let opened = wmra_bridge::mcap::export(&lines, &chain, &args.mcap)
        .with_context(|| format!("--mcap {}", args.mcap.display()))?;
    println!(
        "{}: {} steps{}",
        args.mcap.display(),
        lines.len(),
        match &opened.urdf_skipped {
            Some(why) => format!(" (no URDF: {why})"),
            None => String::new(),
        }
    );
    Ok(0)
}
