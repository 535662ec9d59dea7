//! `wmra workspace`: the workspace maps of the paper (Fig. 4-6) as point files, and their
//! area / volume table, with and without the track.
//!
//! A model on the paper's straight track gets the paper's four maps
//! ([`wmra_model::workspace::maps`]). A model with a `[track]` (and a `[rail]`) gets the
//! reachable sets of Fig. 13 ([`wmra_model::chain::workspace::reach_visit`]): the base fixed
//! at `s = 0`, the base anywhere on the file's track, and, with a rail, anywhere on the track
//! and the rail; each with its volume, its reach of the floor and of the user's mouth (the
//! chair frame of docs/model.md).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::ValueEnum;
use wmra_model::chain::workspace::{reach_visit, reaches_mouth, BaseSet, Chair};
use wmra_model::chain::Chain;
use wmra_model::workspace::{self, WorkspaceSettings};
use wmra_model::Vector3;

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
    /// Grid cell for the area / volume estimate, metres (smaller: finer, slower; default
    /// 0.005 on the straight track, 0.02 for a model with a `[track]`).
    #[arg(long, value_name = "M")]
    pub cell: Option<f64>,
}

/// The default cell of the chain's reachable sets, m (a 5 mm grid round the chair takes
/// minutes; 2 cm gives the volumes within a few per cent in seconds).
const CHAIN_CELL: f64 = 0.02;

fn write_points(
    name: &str,
    description: &str,
    points: &[Vector3<f64>],
    path: &std::path::Path,
    format: MapFormat,
) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    match format {
        MapFormat::Csv => {
            writeln!(w, "x_m,y_m,z_m")?;
            for p in points {
                writeln!(w, "{},{},{}", p.x, p.y, p.z)?;
            }
        }
        MapFormat::Ply => {
            writeln!(
                w,
                "ply\nformat ascii 1.0\ncomment wmra workspace map {name} ({description}), metres"
            )?;
            writeln!(w, "element vertex {}\nproperty double x\nproperty double y\nproperty double z\nend_header", points.len())?;
            for p in points {
                writeln!(w, "{} {} {}", p.x, p.y, p.z)?;
            }
        }
    }
    w.flush()?;
    Ok(())
}

/// One reachable set of a chain model: a row of the table and its cube centres.
struct ReachMap {
    name: &'static str,
    description: String,
    volume: f64,
    floor_area: f64,
    z_range: [f64; 2],
    mouth: String,
    points: Vec<Vector3<f64>>,
}

/// The reachable sets of a chain off the straight track, in table order.
fn reach_maps(chain: &Chain, cell: f64) -> Vec<ReachMap> {
    let chair = Chair::default();
    let four = chain.with_rail(None);
    let mut bases = vec![
        (
            "fixed_base",
            "base fixed at s = 0 (a conventional mount at the track start)".to_string(),
            &four,
            BaseSet::Fixed(0.0),
        ),
        (
            "track",
            format!(
                "base anywhere on the track, s in [0, {:.3}] m",
                chain.track().length()
            ),
            &four,
            BaseSet::Chain,
        ),
    ];
    if let Some(r) = chain.rail() {
        bases.push((
            "track_rail",
            format!(
                "base anywhere on the track and the rail, z_b in [{:.3}, {:.3}] m",
                r.range.min, r.range.max
            ),
            chain,
            BaseSet::Chain,
        ));
    }
    bases
        .into_iter()
        .map(|(name, description, c, base)| {
            let mut points = Vec::new();
            let r = reach_visit(c, base, cell, &chair, &mut |p| points.push(p));
            let mouth = match base {
                BaseSet::Fixed(s) => {
                    wmra_model::chain::ik::solve_at(c, &chair.mouth, s, 0.0, true).map(|_| (s, 0.0))
                }
                BaseSet::Chain => reaches_mouth(c, &chair),
            };
            ReachMap {
                name,
                description: format!("{description}; {:.1} mm cubes", cell * 1e3),
                volume: r.volume,
                floor_area: r.floor_area,
                z_range: [r.z_range.min, r.z_range.max],
                mouth: match mouth {
                    Ok((s, z_b)) => format!("yes (s = {s:.3} m, z_b = {z_b:.3} m)"),
                    Err(e) => format!("no ({e})"),
                },
                points,
            }
        })
        .collect()
}

/// The table of [`reach_maps`], then how much the track (and the rail) multiply the volume.
fn reach_table(maps: &[ReachMap]) -> String {
    use std::fmt::Write as _;
    let chair = Chair::default();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<12} {:>10} {:>8} {:>17} {:>8}  description; mouth at ({}, {}, {}) m reached",
        "map",
        "volume_m3",
        "floor_m2",
        "z_range_m",
        "points",
        chair.mouth.x,
        chair.mouth.y,
        chair.mouth.z
    );
    for m in maps {
        let _ = writeln!(
            out,
            "{:<12} {:>10.6} {:>8.4} {:>8.3},{:>8.3} {:>8}  {}; mouth: {}",
            m.name,
            m.volume,
            m.floor_area,
            m.z_range[0],
            m.z_range[1],
            m.points.len(),
            m.description,
            m.mouth
        );
    }
    if let Some(fixed) = maps.first().map(|m| m.volume).filter(|v| *v > 0.0) {
        for m in &maps[1..] {
            let _ = writeln!(out, "{} / fixed_base = {:.2}", m.name, m.volume / fixed);
        }
    }
    let _ = writeln!(
        out,
        "floor: z = {} m in frame 0 (the layer of cubes holding it)",
        chair.floor_z
    );
    out
}

/// Create `dir` and write one point file per map.
fn write_all<'a>(
    dir: &std::path::Path,
    format: MapFormat,
    maps: impl Iterator<Item = (&'a str, &'a str, &'a [Vector3<f64>])>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let ext = match format {
        MapFormat::Csv => "csv",
        MapFormat::Ply => "ply",
    };
    for (name, description, points) in maps {
        let path = dir.join(format!("{name}.{ext}"));
        write_points(name, description, points, &path, format)?;
        eprintln!("wrote {} ({} points)", path.display(), points.len());
    }
    Ok(())
}

/// Compute the maps, write them if asked, print the table.
pub fn run(args: &WorkspaceArgs) -> anyhow::Result<()> {
    let chain = args.model.load()?;
    if let Some(c) = args.cell {
        if !(c.is_finite() && (1e-3..=0.1).contains(&c)) {
            anyhow::bail!("--cell {c}: must be in [0.001, 0.1] metres");
        }
    }
    if chain.is_straight() {
        let mut settings = WorkspaceSettings::default();
        if let Some(c) = args.cell {
            settings.cell = c;
        }
        let maps = workspace::maps(chain.model(), &settings);
        if let Some(dir) = &args.out {
            let it = maps
                .iter()
                .map(|m| (m.name, m.description.as_str(), &m.points[..]));
            write_all(dir, args.format, it)?;
        }
        print!("{}", workspace::table(&maps));
    } else {
        let maps = reach_maps(&chain, args.cell.unwrap_or(CHAIN_CELL));
        if let Some(dir) = &args.out {
            let it = maps
                .iter()
                .map(|m| (m.name, m.description.as_str(), &m.points[..]));
            write_all(dir, args.format, it)?;
        }
        print!("{}", reach_table(&maps));
    }
    Ok(())
}
