//! `wmra report` (being written by the report work; replaced wholesale).

/// Arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: std::path::PathBuf,
}

/// Write the report.
pub async fn run(args: &ReportArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "wmra report is not built yet (would write to {})",
        args.out.display()
    )
}
