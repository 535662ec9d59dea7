//! The planner's margin from the limits: the same chain with every position range shrunk by
//! the planner's `joint_margin` / `track_margin` (the arm's joints, the track's `s` range and
//! the rail's `z_b` range), so that IK on it keeps the targets off the end stops.
//!
//! On today's straight track without a rail this is today's
//! [`wmra_model::Model::with_position_margin`] on the straight chain, bit for bit. Otherwise the
//! chain is rebuilt from its parts: [`Chain::with_model`] keeps the chain's own `s` range, so
//! the shrunk `s` range needs a chain built anew on the same track ([`track_config`] writes the
//! validated track back as its `[track]` section; the rebuilt pieces agree with the chain's to
//! rounding, ~1e-16 m), and a solution found on it is solved again at its `(s, z_b)` on the
//! chain itself ([`on_chain`]). `Chain::with_position_margin` (same contract, the track kept
//! as it is) replaces both once the model crate has it.

use wmra_model::chain::ik;
use wmra_model::chain::{Chain, ChainConfig, Rail, S, Z_B};
use wmra_model::model::{LimitsConfig, ModelConfig, Range};
use wmra_model::track::{Piece, SegmentConfig, TrackConfig};
use wmra_model::trajectory::SLOTS;
use wmra_model::{Vector3, Vector5};

/// `chain` with each position range `[min, max]` shrunk to `[min + m, max - m]` (`margin` in
/// `q` order; slot 4 is used with a rail only). `None` when a range is narrower than twice
/// its margin, or a margin is negative or not finite.
pub fn with_margin(chain: &Chain, margin: &[f64; SLOTS]) -> Option<Chain> {
    let arm = chain
        .model()
        .with_position_margin(&[margin[0], margin[1], margin[2], margin[S]])?;
    if chain.is_straight() {
        return Some(Chain::straight(arm));
    }
    let s = arm.limits().position[S];
    let track = if chain.track().is_straight_y() {
        None
    } else {
        Some(track_config(chain)?)
    };
    let base = Chain::new(ChainConfig {
        model: ModelConfig {
            limits: Some(LimitsConfig {
                track_m: Some([s.min, s.max]),
                ..LimitsConfig::default()
            }),
            ..ModelConfig::default()
        },
        track,
        rail: None,
    })
    .ok()?;
    let shrunk = base.with_model(&arm).ok()?;
    match chain.rail() {
        None => Some(shrunk),
        Some(r) => {
            let d = margin[Z_B];
            if !(d.is_finite() && d >= 0.0) || r.range.span() < 2.0 * d {
                return None;
            }
            Some(shrunk.with_rail(Some(Rail {
                range: Range::new(r.range.min + d, r.range.max - d),
                ..*r
            })))
        }
    }
}

/// The chain's track as a `[track]` section (lines from their start along their tangent,
/// arcs from their start angle through their sweep).
pub fn track_config(chain: &Chain) -> Option<TrackConfig> {
    let segment = chain
        .track()
        .pieces()
        .iter()
        .map(|p| match *p {
            Piece::Line {
                length,
                start,
                cos_phi,
                sin_phi,
                ..
            } => SegmentConfig::Line {
                from: [start.x, start.y],
                to: [start.x - length * sin_phi, start.y + length * cos_phi],
            },
            Piece::Arc {
                length,
                center,
                radius,
                alpha0,
                sign,
                ..
            } => SegmentConfig::Arc {
                center: [center.x, center.y],
                radius,
                from_deg: alpha0.to_degrees(),
                sweep_deg: (sign * length / radius).to_degrees().clamp(-360.0, 360.0),
            },
        })
        .collect::<Vec<_>>();
    if segment.iter().any(|s| match s {
        SegmentConfig::Line { to, .. } => !to.iter().all(|v| v.is_finite()),
        SegmentConfig::Arc { .. } => false,
    }) {
        return None;
    }
    Some(TrackConfig { segment })
}

/// A solution `q` found on the margin chain, solved again at its `(s, z_b)` on `chain` itself
/// (the margin chain's track is rebuilt from `chain`'s and agrees with it only to rounding), so
/// that the tool lands on the target by `chain`'s own closed form. The branch is the same: the
/// closed form keeps the in-limit branch with the largest margin, and every joint's margin is
/// the margin chain's plus the same `joint_margin`. Today's straight chain is left alone (its
/// margin chain has the very same track), as is `q` when the solve fails.
pub fn on_chain(
    chain: &Chain,
    target: &Vector3<f64>,
    q: Vector5<f64>,
    limits: bool,
) -> Vector5<f64> {
    if chain.is_straight() {
        return q;
    }
    ik::solve_at(chain, target, q[S], q[Z_B], limits).unwrap_or(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn example(name: &str) -> Chain {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/models")
            .join(name);
        Chain::from_file(&p).expect("example model")
    }

    #[test]
    fn the_straight_chain_is_todays_margin_model() {
        let c = Chain::default();
        let m = [0.01, 0.02, 0.03, 0.004, 0.005];
        let shrunk = with_margin(&c, &m).expect("fits");
        let today = c
            .model()
            .with_position_margin(&[0.01, 0.02, 0.03, 0.004])
            .expect("fits");
        assert_eq!(shrunk, Chain::straight(today));
        assert!(shrunk.is_straight());
    }

    #[test]
    fn every_range_of_the_chain_round_the_chair_shrinks() {
        for name in ["around-chair.toml", "around-chair-rail.toml"] {
            let c = example(name);
            let m = [0.01, 0.02, 0.03, 0.004, 0.005];
            let shrunk = with_margin(&c, &m).expect("fits");
            assert_eq!(shrunk.dof(), c.dof());
            let (a, b) = (c.position_limits(), shrunk.position_limits());
            for j in 0..c.dof() {
                assert_eq!(b[j].min, a[j].min + m[j], "{name} {j}");
                assert_eq!(b[j].max, a[j].max - m[j], "{name} {j}");
            }
            // Same track (to rounding), same bodies, same speed and effort bounds.
            assert_eq!(shrunk.track().pieces().len(), c.track().pieces().len());
            for k in 0..=100 {
                let s = c.track().length() * k as f64 / 100.0;
                let (p, q) = (c.track_point(s), shrunk.track_point(s));
                assert!((p.p - q.p).norm() < 1e-14, "{name} s = {s}");
                assert!((p.phi() - q.phi()).abs() < 1e-14, "{name} s = {s}");
            }
            assert_eq!(shrunk.velocity_limits(), c.velocity_limits());
            assert_eq!(shrunk.effort_limits(), c.effort_limits());
            assert_eq!(shrunk.model().bodies(), c.model().bodies());
            assert_eq!(shrunk.total_mass(), c.total_mass());
        }
    }

    #[test]
    fn a_margin_wider_than_a_range_is_none() {
        let c = example("around-chair-rail.toml");
        assert!(with_margin(&c, &[0.0, 0.0, 0.0, 0.0, 0.5]).is_none());
        assert!(with_margin(&c, &[0.0, 0.0, 0.0, 1.0, 0.0]).is_none());
        assert!(with_margin(&c, &[-1.0, 0.0, 0.0, 0.0, 0.0]).is_none());
    }
}
