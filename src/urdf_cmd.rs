//! `wmra urdf`: the URDF of a model file.

use crate::args::ModelArgs;

/// `wmra urdf`.
#[derive(Debug, Clone, clap::Args)]
pub struct UrdfArgs {
    /// Model selection.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Export the chain with its carriage fixed at this arc length of the track, metres (the
    /// only URDF of a track with arcs; any track takes it).
    #[arg(long, value_name = "S")]
    pub track: Option<f64>,
}

/// Print the URDF.
pub fn run(args: &UrdfArgs) -> anyhow::Result<i32> {
    let model = args.model.load()?;
    print!("{}", wmra_model::urdf::to_urdf(&model, args.track)?);
    Ok(0)
}
