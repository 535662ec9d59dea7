//! The workspace figures of the chain: reachable volume with a fixed base, on the straight
//! track, on the track round the chair, and round the chair with the rail; the floor's
//! reachable area and the user's mouth (chair frame: `docs/model.md`).
//!
//! `cargo run --release -p wmra-model --example chain_reach -- [CELL_M]` (default 0.01 m)

use wmra_model::chain::workspace::{reach, reaches_mouth, BaseSet, Chair};
use wmra_model::chain::{Chain, ChainConfig, RailConfig};
use wmra_model::model::{LimitsConfig, ModelConfig};
use wmra_model::track::Track;

fn chair(rail: bool, theta2_deg: Option<[f64; 2]>) -> Result<Chain, wmra_model::ModelError> {
    Chain::new(ChainConfig {
        model: ModelConfig {
            limits: theta2_deg.map(|r| LimitsConfig {
                theta2_deg: Some(r),
                ..LimitsConfig::default()
            }),
            ..ModelConfig::default()
        },
        track: Some(Track::around_the_chair()),
        rail: rail.then_some(RailConfig {
            z_m: [-0.5, 0.3],
            velocity: None,
            effort: None,
            slider: None,
        }),
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cell: f64 = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => 0.01,
    };
    let frame = Chair::default();
    let straight = Chain::default();
    let rows = [
        ("fixed base (s = 0)", straight.clone(), BaseSet::Fixed(0.0)),
        ("straight track 0.54 m", straight, BaseSet::Chain),
        (
            "around the chair, L = 1.694 m",
            chair(false, None)?,
            BaseSet::Chain,
        ),
        (
            "around the chair + rail z_b in [-0.5, 0.3] m",
            chair(true, None)?,
            BaseSet::Chain,
        ),
        (
            "around the chair + rail, theta2 in [-90, 90] deg",
            chair(true, Some([-90.0, 90.0]))?,
            BaseSet::Chain,
        ),
    ];
    let t0 = std::time::Instant::now();
    let mut fixed = None;
    println!(
        "cell {cell} m; floor z = {} m; mouth {:?} m",
        frame.floor_z,
        frame.mouth.as_slice()
    );
    println!("| configuration | volume m^3 | x fixed base | lowest / highest reach m | floor area m^2 | mouth |");
    println!("|---|---|---|---|---|---|");
    for (name, c, base) in rows {
        let r = reach(&c, base, cell, &frame);
        let f = *fixed.get_or_insert(r.volume);
        let mouth = match base {
            BaseSet::Fixed(s) => {
                match wmra_model::chain::ik::solve_at(&c, &frame.mouth, s, 0.0, true) {
                    Ok(_) => "reached".to_string(),
                    Err(e) => format!("no: {e}"),
                }
            }
            BaseSet::Chain => match reaches_mouth(&c, &frame) {
                Ok((s, z)) => format!("reached from s = {s:.3} m, z_b = {z:.3} m"),
                Err(e) => format!("no: {e}"),
            },
        };
        println!(
            "| {name} | {:.4} | {:.2} | {:.3} / {:.3} | {:.4} | {mouth} |",
            r.volume,
            r.volume / f,
            r.z_range.min,
            r.z_range.max,
            r.floor_area
        );
    }
    println!("({:.1} s)", t0.elapsed().as_secs_f64());
    Ok(())
}
