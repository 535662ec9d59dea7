//! The track as a path: a chain of straight segments and circular arcs in frame 0's horizontal
//! plane (`z = 0`), parametrised by arc length `s` (paper Fig. 13: the track along the edges of
//! the wheelchair).
//!
//! # The base frame `0T_B(s)`
//!
//! At arc length `s` the carriage sits at `P(s) = (x(s), y(s), 0)` with unit tangent
//! `t(s) = (cos psi, sin psi, 0)` (`psi` the heading, from x0 towards y0). The carriage's axes
//! **rotate with the tangent**: `y_B = t`, `z_B = z0`, `x_B = t × z0` (the right-hand normal of
//! the direction of travel), i.e. `R_0B = Rz(phi)` with `phi = psi - pi/2`. Why: the carriage
//! is clamped to the rail, so the turntable turns with it; the joint limits of theta1 (Table 2:
//! 0..180°, i.e. from x_B through the direction of travel to -x_B) then mean the same thing
//! relative to the chair everywhere along the path. On the straight track along +y0,
//! `psi = 90°`, `phi = 0` and `0T_B = Dy(s)`, eq. 2 exactly. On a chain run counter-clockwise
//! round the chair (seen from above) `x_B` points outward, away from the seat, and theta1 = 180°
//! over the seat.
//!
//! Along a piece the curvature `kappa` is constant (0 on a line, `±1/R` on an arc, positive
//! turning left); so `dt/ds = kappa n` with `n = z0 × t = -x_B`, and the carriage turns at
//! `phi' = kappa s'`. The chain is G1 (position and tangent continuous, checked on load to
//! [`JOIN_TOLERANCE`]) but not G2: the curvature jumps at a junction, and so does the mass
//! matrix of the chain (`crate::chain`); a motion across a junction is continuous in position
//! and velocity only.
//!
//! Outside `[0, L]` the first and last pieces are extended (a line straight on, an arc round
//! its circle), so that end stops can push a carriage that overshot back.

use crate::model::ModelError;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// How far the start of a piece may be from the end of the previous one (m), and its start
/// heading from the previous end heading (rad), for the chain to count as G1 continuous.
pub const JOIN_TOLERANCE: f64 = 1e-9;

/// One piece of a track as written in a model file (`[[track.segment]]`), in frame 0's
/// horizontal plane, metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum SegmentConfig {
    /// A straight segment from `from` to `to`, `[x, y]` in metres.
    Line {
        /// Start point `[x, y]`, m.
        from: [f64; 2],
        /// End point `[x, y]`, m.
        to: [f64; 2],
    },
    /// A circular arc round `center` of `radius`, starting at the polar angle `from_deg` (from
    /// x0 towards y0) and sweeping `sweep_deg` (> 0 counter-clockwise seen from above, i.e. a
    /// left turn; < 0 clockwise).
    Arc {
        /// Centre `[x, y]`, m.
        center: [f64; 2],
        /// Radius, m (> 0).
        radius: f64,
        /// Polar angle of the start point about the centre, degrees.
        from_deg: f64,
        /// Signed angle swept, degrees (0 < |sweep| <= 360).
        sweep_deg: f64,
    },
}

/// `[track]` of a model file: the chain of pieces, in order of increasing `s`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackConfig {
    /// The pieces: `[[track.segment]]` tables with `kind = "line"` or `kind = "arc"`.
    pub segment: Vec<SegmentConfig>,
}

/// The carriage's pose and rates at one arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Position `P(s)` in frame 0's horizontal plane, m.
    pub p: Vector2<f64>,
    /// `cos phi`, `sin phi` of the carriage's yaw `phi = psi - pi/2` (`x_B = (cos, sin)`).
    pub cos_phi: f64,
    /// See `cos_phi`.
    pub sin_phi: f64,
    /// Signed curvature of the piece, 1/m (0 on a line, > 0 turning left).
    pub kappa: f64,
}

impl TrackPoint {
    /// Unit tangent `t = y_B = (-sin phi, cos phi)`.
    pub fn tangent(&self) -> Vector2<f64> {
        Vector2::new(-self.sin_phi, self.cos_phi)
    }
    /// Yaw `phi` of the carriage (rad, in `(-pi, pi]`).
    pub fn phi(&self) -> f64 {
        self.sin_phi.atan2(self.cos_phi)
    }
}

/// One validated piece, with its arc-length offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    /// A straight segment.
    Line {
        /// Arc length at its start, m.
        s0: f64,
        /// Length, m.
        length: f64,
        /// Start point.
        start: Vector2<f64>,
        /// `cos phi`, `sin phi` of the carriage's yaw along it.
        cos_phi: f64,
        /// See `cos_phi`.
        sin_phi: f64,
    },
    /// A circular arc.
    Arc {
        /// Arc length at its start, m.
        s0: f64,
        /// Length `R |sweep|`, m.
        length: f64,
        /// Centre.
        center: Vector2<f64>,
        /// Radius, m.
        radius: f64,
        /// Polar angle of the start point, rad.
        alpha0: f64,
        /// +1 counter-clockwise, -1 clockwise.
        sign: f64,
    },
}

impl Piece {
    /// Arc length at the start of the piece.
    pub fn s0(&self) -> f64 {
        match *self {
            Piece::Line { s0, .. } | Piece::Arc { s0, .. } => s0,
        }
    }
    /// Length of the piece.
    pub fn length(&self) -> f64 {
        match *self {
            Piece::Line { length, .. } | Piece::Arc { length, .. } => length,
        }
    }
    /// The pose at arc length `s` (extrapolating beyond the piece's ends).
    #[inline]
    pub fn at(&self, s: f64) -> TrackPoint {
        match *self {
            Piece::Line {
                s0,
                start,
                cos_phi,
                sin_phi,
                ..
            } => {
                let d = s - s0;
                TrackPoint {
                    p: Vector2::new(start.x - sin_phi * d, start.y + cos_phi * d),
                    cos_phi,
                    sin_phi,
                    kappa: 0.0,
                }
            }
            Piece::Arc {
                s0,
                center,
                radius,
                alpha0,
                sign,
                ..
            } => {
                let alpha = alpha0 + sign * (s - s0) / radius;
                let (sa, ca) = alpha.sin_cos();
                // Counter-clockwise: x_B is the outward radial (cos a, sin a); clockwise: inward.
                TrackPoint {
                    p: Vector2::new(center.x + radius * ca, center.y + radius * sa),
                    cos_phi: sign * ca,
                    sin_phi: sign * sa,
                    kappa: sign / radius,
                }
            }
        }
    }
    /// Heading `psi` of the tangent at the start of the piece (rad).
    fn start_heading(&self) -> f64 {
        let p = self.at(self.s0());
        p.phi() + FRAC_PI_2
    }
    fn end(&self) -> TrackPoint {
        self.at(self.s0() + self.length())
    }
}

/// A validated track: a G1 chain of pieces by arc length, `s` in `[0, length()]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pieces: Vec<Piece>,
    length: f64,
    /// The default straight track: one line from the origin along +y0, `s = y_b` (eq. 2).
    straight_y: bool,
}

impl Default for Track {
    /// The straight track (the paper's): the line through frame 0's origin along +y0 with
    /// `s = y_b`, unbounded (the model's `limits.track_m` bounds it).
    fn default() -> Self {
        Self {
            pieces: vec![Piece::Line {
                s0: 0.0,
                length: f64::INFINITY,
                start: Vector2::zeros(),
                cos_phi: 1.0,
                sin_phi: 0.0,
            }],
            length: f64::INFINITY,
            straight_y: true,
        }
    }
}

fn invalid(field: String, value: f64, bound: impl Into<String>) -> ModelError {
    ModelError::Invalid {
        field,
        value,
        bound: bound.into(),
    }
}

fn finite(field: String, v: f64) -> Result<f64, ModelError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(field, v, "finite"))
    }
}

/// Angle difference wrapped into `(-pi, pi]`.
fn wrap(a: f64) -> f64 {
    let x = (a + PI).rem_euclid(TAU) - PI;
    if x == -PI {
        PI
    } else {
        x
    }
}

impl Track {
    /// Validate a `[track]` table: at least one piece; finite numbers; lines of positive
    /// length, arcs of positive radius and `0 < |sweep| <= 360°`; each piece starting where the
    /// previous one ends (within [`JOIN_TOLERANCE`] m) and tangent to it (within
    /// [`JOIN_TOLERANCE`] rad). Errors name the segment (`track.segment[i]`, 0-based) and the bound.
    pub fn new(cfg: &TrackConfig) -> Result<Self, ModelError> {
        if cfg.segment.is_empty() {
            return Err(invalid(
                "track.segment (count)".into(),
                0.0,
                ">= 1 (a track needs a piece)",
            ));
        }
        let mut pieces = Vec::with_capacity(cfg.segment.len());
        let mut s0 = 0.0;
        for (i, seg) in cfg.segment.iter().enumerate() {
            let f = |name: &str| format!("track.segment[{i}].{name}");
            let piece = match *seg {
                SegmentConfig::Line { from, to } => {
                    let a = Vector2::new(
                        finite(f("from[0]"), from[0])?,
                        finite(f("from[1]"), from[1])?,
                    );
                    let b = Vector2::new(finite(f("to[0]"), to[0])?, finite(f("to[1]"), to[1])?);
                    let length = (b - a).norm();
                    if length <= JOIN_TOLERANCE {
                        return Err(invalid(
                            f("to (length)"),
                            length,
                            format!("> {JOIN_TOLERANCE:e} m (from and to must differ)"),
                        ));
                    }
                    let t = (b - a) / length;
                    Piece::Line {
                        s0,
                        length,
                        start: a,
                        cos_phi: t.y,
                        sin_phi: 0.0 - t.x,
                    }
                }
                SegmentConfig::Arc {
                    center,
                    radius,
                    from_deg,
                    sweep_deg,
                } => {
                    let c = Vector2::new(
                        finite(f("center[0]"), center[0])?,
                        finite(f("center[1]"), center[1])?,
                    );
                    let r = finite(f("radius"), radius)?;
                    if r <= 0.0 {
                        return Err(invalid(f("radius"), r, "> 0 m"));
                    }
                    let from = finite(f("from_deg"), from_deg)?;
                    let sweep = finite(f("sweep_deg"), sweep_deg)?;
                    if sweep == 0.0 || sweep.abs() > 360.0 {
                        return Err(invalid(f("sweep_deg"), sweep, "0 < |sweep_deg| <= 360"));
                    }
                    Piece::Arc {
                        s0,
                        length: r * sweep.abs().to_radians(),
                        center: c,
                        radius: r,
                        alpha0: from.to_radians(),
                        sign: sweep.signum(),
                    }
                }
            };
            if let Some(prev) = pieces.last() {
                let prev: &Piece = prev;
                let end = prev.end();
                let start = piece.at(piece.s0());
                let gap = (start.p - end.p).norm();
                if gap > JOIN_TOLERANCE {
                    return Err(invalid(
                        format!(
                            "track.segment[{i}] start ({:.9}, {:.9}) m: distance from the end \
                             ({:.9}, {:.9}) m of track.segment[{}]",
                            start.p.x,
                            start.p.y,
                            end.p.x,
                            end.p.y,
                            i - 1
                        ),
                        gap,
                        format!("<= {JOIN_TOLERANCE:e} m (the chain must be continuous)"),
                    ));
                }
                let turn = wrap(piece.start_heading() - (end.phi() + FRAC_PI_2));
                if turn.abs() > JOIN_TOLERANCE {
                    return Err(invalid(
                        format!(
                            "track.segment[{i}] start heading: angle (deg) to the end tangent of \
                             track.segment[{}]",
                            i - 1
                        ),
                        turn.to_degrees(),
                        format!(
                            "|angle| <= {JOIN_TOLERANCE:e} rad (G1: each piece starts tangent to \
                             the previous one)"
                        ),
                    ));
                }
            }
            s0 += piece.length();
            pieces.push(piece);
        }
        let straight_y = matches!(
            pieces.as_slice(),
            [Piece::Line { start, cos_phi, sin_phi, .. }]
                if *start == Vector2::zeros() && *cos_phi == 1.0 && *sin_phi == 0.0
        );
        Ok(Self {
            pieces,
            length: s0,
            straight_y,
        })
    }

    /// Total arc length `L`, m (infinite for the default straight track).
    pub fn length(&self) -> f64 {
        self.length
    }
    /// The pieces in order of `s`.
    pub fn pieces(&self) -> &[Piece] {
        &self.pieces
    }
    /// True for the straight track through the origin along +y0 (`s = y_b`, eq. 2): the chain
    /// then uses the straight track's closed forms ([`crate::kinematics`], [`crate::dynamics`]).
    pub fn is_straight_y(&self) -> bool {
        self.straight_y
    }
    /// Index of the piece that holds `s` (the first piece whose end is `>= s`; the first or
    /// last piece outside `[0, L]`).
    #[inline]
    pub fn piece_index(&self, s: f64) -> usize {
        let n = self.pieces.len();
        let mut i = 0;
        while i + 1 < n && s > self.pieces[i].s0() + self.pieces[i].length() {
            i += 1;
        }
        i
    }
    /// The carriage's pose at arc length `s`.
    #[inline]
    pub fn at(&self, s: f64) -> TrackPoint {
        self.pieces[self.piece_index(s)].at(s)
    }

    /// The around-the-chair chain documented in `docs/model.md` (the chair frame's dimensions
    /// there): right armrest forward along +y0 from the origin (0.54 m, the paper's track),
    /// front-right corner (a left quarter turn of radius 0.10 m), across the front (0.30 m),
    /// front-left corner, left armrest back to y = 0 (0.54 m): L = 1.38 + 0.1 pi = 1.694 m.
    pub fn around_the_chair() -> TrackConfig {
        TrackConfig {
            segment: vec![
                SegmentConfig::Line {
                    from: [0.0, 0.0],
                    to: [0.0, 0.54],
                },
                SegmentConfig::Arc {
                    center: [-0.10, 0.54],
                    radius: 0.10,
                    from_deg: 0.0,
                    sweep_deg: 90.0,
                },
                SegmentConfig::Line {
                    from: [-0.10, 0.64],
                    to: [-0.40, 0.64],
                },
                SegmentConfig::Arc {
                    center: [-0.40, 0.54],
                    radius: 0.10,
                    from_deg: 90.0,
                    sweep_deg: 90.0,
                },
                SegmentConfig::Line {
                    from: [-0.50, 0.54],
                    to: [-0.50, 0.0],
                },
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn around_the_chair_is_g1_and_has_its_length() {
        let t = Track::new(&Track::around_the_chair()).expect("valid chain");
        assert_abs_diff_eq!(t.length(), 1.38 + 0.1 * PI, epsilon = 1e-15);
        assert!(!t.is_straight_y());
        // Ends: the origin heading +y0 (x_B = +x0, outward), and (-0.5, 0) heading -y0.
        let a = t.at(0.0);
        assert_abs_diff_eq!(a.p, Vector2::zeros(), epsilon = 0.0);
        assert_abs_diff_eq!(a.tangent(), Vector2::new(0.0, 1.0), epsilon = 0.0);
        let b = t.at(t.length());
        assert_abs_diff_eq!(b.p, Vector2::new(-0.5, 0.0), epsilon = 1e-15);
        assert_abs_diff_eq!(b.tangent(), Vector2::new(0.0, -1.0), epsilon = 1e-15);
        // x_B points outward (away from the seat centre x = -0.25) everywhere.
        for k in 0..=100 {
            let s = t.length() * k as f64 / 100.0;
            let q = t.at(s);
            let out = Vector2::new(q.cos_phi, q.sin_phi);
            assert!((q.p - Vector2::new(-0.25, 0.3)).dot(&out) > 0.0, "s = {s}");
        }
    }

    #[test]
    fn tangent_and_curvature_are_the_derivatives_of_the_path() {
        let t = Track::new(&Track::around_the_chair()).expect("valid chain");
        let h = 1e-6;
        for k in 1..200 {
            let s = t.length() * k as f64 / 200.0;
            let (a, m, b) = (t.at(s - h), t.at(s), t.at(s + h));
            if t.piece_index(s - h) != t.piece_index(s + h) {
                continue;
            }
            let dp = (b.p - a.p) / (2.0 * h);
            assert_abs_diff_eq!(dp, m.tangent(), epsilon = 1e-9);
            let dt = (b.tangent() - a.tangent()) / (2.0 * h);
            let n = Vector2::new(-m.tangent().y, m.tangent().x);
            assert_abs_diff_eq!(dt, n * m.kappa, epsilon = 1e-8);
            let dphi = wrap(b.phi() - a.phi()) / (2.0 * h);
            assert_abs_diff_eq!(dphi, m.kappa, epsilon = 1e-8);
        }
    }

    #[test]
    fn a_gap_names_the_segment_and_the_bound() {
        let mut cfg = Track::around_the_chair();
        cfg.segment[2] = SegmentConfig::Line {
            from: [-0.10, 0.645],
            to: [-0.40, 0.645],
        };
        let err = Track::new(&cfg).expect_err("gap refused").to_string();
        assert!(err.contains("track.segment[2]"), "{err}");
        assert!(err.contains("track.segment[1]"), "{err}");
        assert!(err.contains("1e-9 m"), "{err}");
        assert!(err.contains("0.005"), "{err}");
    }

    #[test]
    fn a_kink_names_the_segment_and_the_bound() {
        // Continuous in position, but turning 90 degrees on the spot.
        let cfg = TrackConfig {
            segment: vec![
                SegmentConfig::Line {
                    from: [0.0, 0.0],
                    to: [0.0, 0.5],
                },
                SegmentConfig::Line {
                    from: [0.0, 0.5],
                    to: [-0.3, 0.5],
                },
            ],
        };
        let err = Track::new(&cfg).expect_err("kink refused").to_string();
        assert!(err.contains("track.segment[1] start heading"), "{err}");
        assert!(err.contains("= 90 "), "{err}");
        assert!(err.contains("G1"), "{err}");
        // An arc leaving the line backwards (clockwise from the wrong polar angle) is a kink too.
        let cfg = TrackConfig {
            segment: vec![
                SegmentConfig::Line {
                    from: [0.0, 0.0],
                    to: [0.0, 0.5],
                },
                SegmentConfig::Arc {
                    center: [-0.1, 0.5],
                    radius: 0.1,
                    from_deg: 0.0,
                    sweep_deg: -90.0,
                },
            ],
        };
        let err = Track::new(&cfg).expect_err("reversal refused").to_string();
        assert!(err.contains("track.segment[1] start heading"), "{err}");
    }

    #[test]
    fn bad_pieces_are_refused_with_their_field() {
        let cases = [
            (
                SegmentConfig::Arc {
                    center: [0.0, 0.0],
                    radius: -0.1,
                    from_deg: 0.0,
                    sweep_deg: 90.0,
                },
                "track.segment[0].radius",
            ),
            (
                SegmentConfig::Arc {
                    center: [0.0, 0.0],
                    radius: 0.1,
                    from_deg: 0.0,
                    sweep_deg: 400.0,
                },
                "track.segment[0].sweep_deg",
            ),
            (
                SegmentConfig::Line {
                    from: [0.0, 0.0],
                    to: [0.0, 0.0],
                },
                "track.segment[0].to (length)",
            ),
            (
                SegmentConfig::Line {
                    from: [f64::NAN, 0.0],
                    to: [0.0, 1.0],
                },
                "track.segment[0].from[0]",
            ),
        ];
        for (seg, field) in cases {
            let err = Track::new(&TrackConfig { segment: vec![seg] })
                .expect_err("refused")
                .to_string();
            assert!(err.contains(field), "{err}");
        }
        let err = Track::new(&TrackConfig::default())
            .expect_err("empty")
            .to_string();
        assert!(err.contains("track.segment"), "{err}");
    }

    #[test]
    fn one_line_from_the_origin_along_y_is_the_straight_track() {
        let cfg = TrackConfig {
            segment: vec![SegmentConfig::Line {
                from: [0.0, 0.0],
                to: [0.0, 0.54],
            }],
        };
        let t = Track::new(&cfg).expect("valid");
        assert!(t.is_straight_y());
        let d = Track::default();
        for s in [0.0, 0.1, 0.54, -0.2, 0.7] {
            assert_eq!(t.at(s).p, d.at(s).p);
            assert_eq!(t.at(s).p, Vector2::new(0.0, s));
        }
    }

    #[test]
    fn toml_segments_parse() {
        let text = r#"
            [[segment]]
            kind = "line"
            from = [0.0, 0.0]
            to = [0.0, 0.54]
            [[segment]]
            kind = "arc"
            center = [-0.1, 0.54]
            radius = 0.1
            from_deg = 0.0
            sweep_deg = 90.0
        "#;
        let cfg: TrackConfig = toml::from_str(text).expect("parses");
        assert_eq!(cfg.segment, Track::around_the_chair().segment[..2].to_vec());
        let bad = "[[segment]]\nkind = \"arc\"\ncentre = [0.0, 0.0]\nradius = 1.0\nfrom_deg = 0.0\nsweep_deg = 1.0\n";
        let err = toml::from_str::<TrackConfig>(bad)
            .expect_err("unknown key")
            .to_string();
        assert!(err.contains("centre"), "{err}");
    }
}
