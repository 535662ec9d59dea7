//! `wmra workspace`: the workspace maps of the paper (Fig. 4-6) as point files, and their
//! area / volume table, with and without the track.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::ValueEnum;
use wmra_model::workspace::{self, WorkspaceMap, WorkspaceSettings};

use crate::args::ModelArgs;

/// Workspace map output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MapFormat {
    /// `x,y,z` per line with a header.
    Csv,
    /// ASCII PLY point cloud.
    Ply,
}

/// `wmra workspace`.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkspaceArgs {
    /// Model selection.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Folder for the point sets (one file per map); none: only print the table.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Format of the point sets.
    #[arg(long, value_enum, default_value_t = MapFormat::Csv)]
    pub format: MapFormat,
    /// Grid cell for the area / volume estimate, metres (smaller: finer, slower).
    #[arg(long, value_name = "M")]
    pub cell: Option<f64>,
}

fn write_map(map: &WorkspaceMap, path: &std::path::Path, format: MapFormat) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    match format {
        MapFormat::Csv => {
            writeln!(w, "x_m,y_m,z_m")?;
            for p in &map.points {
                writeln!(w, "{},{},{}", p.x, p.y, p.z)?;
            }
        }
        MapFormat::Ply => {
            writeln!(
                w,
                "ply\nformat ascii 1.0\ncomment wmra workspace map {} ({}), metres",
                map.name, map.description
            )?;
            writeln!(w, "element vertex {}\nproperty double x\nproperty double y\nproperty double z\nend_header", map.points.len())?;
            for p in &map.points {
                writeln!(w, "{} {} {}", p.x, p.y, p.z)?;
            }
        }
    }
    w.flush()?;
    Ok(())
}

/// Compute the maps, write them if asked, print the table.
pub fn run(args: &WorkspaceArgs) -> anyhow::Result<()> {
    let model = args.model.load()?;
    let mut settings = WorkspaceSettings::default();
    if let Some(c) = args.cell {
        if !(c.is_finite() && (1e-3..=0.1).contains(&c)) {
            anyhow::bail!("--cell {c}: must be in [0.001, 0.1] metres");
        }
        settings.cell = c;
    }
    let maps = workspace::maps(&model, &settings);
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let ext = match args.format {
            MapFormat::Csv => "csv",
            MapFormat::Ply => "ply",
        };
        for m in &maps {
            let path = dir.join(format!("{}.{ext}", m.name));
            write_map(m, &path, args.format)?;
            eprintln!("wrote {} ({} points)", path.display(), m.points.len());
        }
    }
    print!("{}", workspace::table(&maps));
    Ok(())
}
