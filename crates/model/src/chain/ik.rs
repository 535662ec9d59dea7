//! Inverse kinematics of the chain: the closed form at a given `(s, z_b)` (the 4-DOF
//! [`crate::ik`] in the base frame `0T_B(s, z_b)`), the feasible sets of the redundant
//! coordinates, and the redundancy resolved by a [`ChainPolicy`].
//!
//! # Feasible sets
//!
//! - [`feasible_s`] (`z_b` held): the `s` at which the target has an in-limit solution, a union
//!   of intervals, found as the straight track's search does: every joint bound and reach
//!   radius is crossed only at closed-form breakpoints, the pieces between them are tested at their
//!   midpoints, interval ends bisected to [`TRACK_TOLERANCE`] (1e-12 m) on the feasible side.
//!   On a **line** this *is* the straight track's search ([`crate::ik::feasible_track`]) in
//!   the line's frame.
//!   On an **arc** of radius `R` round `C` the base's horizontal distance to the target is
//!   `h² = rho² + R² - 2 rho R cos(gamma)` (`rho` the target's distance from `C`, `gamma` its
//!   polar angle minus the base's), so a reach radius or a theta3 / theta2 bound (`h² = const`)
//!   is crossed at `cos(gamma) = (rho² + R² - h²) / (2 rho R)`, a theta1 bound `b` at
//!   `rho sin(gamma - b) = ∓R sin b`, and the shoulder axis (`y_local = 0`) at `sin(gamma) = 0`:
//!   exact breakpoints again, plus 32 safety samples per piece.
//! - [`feasible_z`] (`s` held): the `z_b` on the rail, likewise: the reach and theta3 bounds at
//!   `w = ±sqrt(d² - h²)`, theta2 = b at `w = a2 sin b ± sqrt(a3² - (±h - a2 cos b)²)`.
//!
//! # Policies
//!
//! At 4 DOF (`s` only) both searches are exact as above: [`ChainPolicy::Nearest`] takes the
//! nearest interval end; [`ChainPolicy::Manipulability`] evaluates the closed-form candidates
//! (interval ends, `y_local = 0`, the stationary points of `h² (1 - c3²)`, on arcs mapped to
//! `gamma`) and keeps the best. At 5 DOF the set is two-dimensional: for each `s` the best
//! `z_b` is exact (nearest: the nearest point of [`feasible_z`]; manipulability: `c3` closest
//! to 0, i.e. `w² = a2² + a3² - h²`, or an interval end), and `s` is searched on a grid of
//! [`S_GRID`] samples over the track plus `s_current` and the ends of [`feasible_s`] at
//! `z_current`, the best refined by golden section to [`S_TOLERANCE`] (1e-9 m). A feasible
//! region narrower in `s` than the grid step (L / 64, 2.6 cm round the chair) that contains
//! none of those candidates can be missed; the returned solution is always verified in limits.

use super::{Chain, S, Z_B};
use crate::ik::{self, IkError, TRACK_TOLERANCE};
use crate::kinematics::manipulability;
use crate::model::Range;
use crate::track::Piece;
use nalgebra::{Vector3, Vector4, Vector5};

/// Grid samples of `s` in the 5-DOF outer search.
pub const S_GRID: usize = 64;
/// Resolution of the golden-section refinement of `s` in the 5-DOF search, m.
pub const S_TOLERANCE: f64 = 1e-9;
/// Safety samples per piece of the 1-D searches, on top of the closed-form breakpoints.
const SAFETY_SAMPLES: usize = 32;

/// Why a target has no (in-limit) solution on the chain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainIkError {
    /// The 4-DOF model's reasons (reach, joint limits, track position, no feasible `s`).
    #[error(transparent)]
    Ik(#[from] IkError),
    /// A requested rail position is off the rail.
    #[error("z_b = {value:.6} m is outside the rail [{min:.6}, {max:.6}] m")]
    Rail {
        /// Requested `z_b`, m.
        value: f64,
        /// Rail bottom, m.
        min: f64,
        /// Rail top, m.
        max: f64,
    },
    /// No `(s, z_b)` gives an in-limit solution.
    #[error("no (s, z_b) on the track and rail gives a solution within the joint limits: searched s in [{s_min:.6}, {s_max:.6}] m, z_b in [{z_min:.6}, {z_max:.6}] m")]
    NoBasePosition {
        /// Track range searched, m.
        s_min: f64,
        /// See `s_min`.
        s_max: f64,
        /// Rail range searched, m.
        z_min: f64,
        /// See `z_min`.
        z_max: f64,
    },
}

/// How [`solve`] chooses the redundant coordinates `s` (and `z_b` with a rail).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ChainPolicy {
    /// Hold both (`z_b` ignored without a rail).
    Fixed {
        /// Arc length, m.
        s: f64,
        /// Rail position, m.
        z_b: f64,
    },
    /// Stay if possible, else the feasible `(s, z_b)` nearest (Euclidean, metres) to these.
    Nearest {
        /// Current arc length, m.
        s: f64,
        /// Current rail position, m.
        z_b: f64,
    },
    /// The feasible `(s, z_b)` maximising the arm's manipulability.
    Manipulability,
}

fn v5(q: &Vector4<f64>, s: f64, z: f64) -> Vector5<f64> {
    Vector5::new(q[0], q[1], q[2], s, z)
}

fn check(target: &Vector3<f64>) -> Result<(), IkError> {
    for (v, field) in target.iter().zip(["target.x", "target.y", "target.z"]) {
        if !v.is_finite() {
            return Err(IkError::NonFinite { field });
        }
    }
    Ok(())
}

/// The target in the base frame at `(s, z_b)`.
fn local(c: &Chain, target: &Vector3<f64>, s: f64, z_b: f64) -> Vector3<f64> {
    let t = c.track().at(s);
    let (dx, dy) = (target.x - t.p.x, target.y - t.p.y);
    Vector3::new(
        t.cos_phi * dx + t.sin_phi * dy,
        -t.sin_phi * dx + t.cos_phi * dy,
        target.z - z_b,
    )
}

/// The closed form at `(s, z_b)`, without range checks on `s`, `z_b`.
fn joints_at(
    c: &Chain,
    target: &Vector3<f64>,
    s: f64,
    z_b: f64,
    limits: bool,
) -> Result<Vector5<f64>, IkError> {
    let q = ik::solve_joints(c.model(), &local(c, target, s, z_b), 0.0, limits)?;
    Ok(v5(&q, s, z_b))
}

/// Solve at a given `(s, z_b)` (`z_b` ignored without a rail): the 4-DOF [`ik::solve_at`] in
/// the base frame. With `limits`, `s` must be on the track and `z_b` on the rail.
pub fn solve_at(
    c: &Chain,
    target: &Vector3<f64>,
    s: f64,
    z_b: f64,
    limits: bool,
) -> Result<Vector5<f64>, ChainIkError> {
    if c.is_straight() {
        return Ok(v5(&ik::solve_at(c.model(), target, s, limits)?, s, 0.0));
    }
    check(target)?;
    if !s.is_finite() {
        return Err(IkError::NonFinite { field: "s" }.into());
    }
    let lim = c.position_limits();
    if limits && !lim[S].contains(s, 0.0) {
        return Err(IkError::Track {
            value: s,
            min: lim[S].min,
            max: lim[S].max,
        }
        .into());
    }
    let z = match c.rail() {
        Some(r) => {
            if !z_b.is_finite() {
                return Err(IkError::NonFinite { field: "z_b" }.into());
            }
            if limits && !r.range.contains(z_b, 0.0) {
                return Err(ChainIkError::Rail {
                    value: z_b,
                    min: r.range.min,
                    max: r.range.max,
                });
            }
            z_b
        }
        None => 0.0,
    };
    Ok(joints_at(c, target, s, z, limits)?)
}

/// The feasible sub-intervals of `domain` given the breakpoints in `pts` (points where
/// feasibility may change): the straight track's walk over points and the open pieces between
/// them.
fn scan(pts: &mut Vec<f64>, domain: Range, ok: impl Fn(f64) -> bool, out: &mut Vec<Range>) {
    pts.push(domain.min);
    pts.push(domain.max);
    let span = domain.span();
    for k in 1..=SAFETY_SAMPLES {
        pts.push(domain.min + span * k as f64 / (SAFETY_SAMPLES + 1) as f64);
    }
    pts.retain(|y| y.is_finite() && domain.contains(*y, 0.0));
    pts.sort_unstable_by(f64::total_cmp);
    pts.dedup();
    crate::ik::track::walk(pts, &ok, &ok, |lo, hi| out.push(Range::new(lo, hi)));
}

/// Horizontal-distance-squared values `h²` at which feasibility can change, for a target at
/// height `w` above the shoulder: reach radii, theta3 bounds, theta2 bounds (`r = ±h`).
fn h2_breaks(c: &Chain, w: f64, limits: bool, out: &mut Vec<f64>) {
    let g = c.model().geometry();
    let (a2, a3) = (g.a2, g.a3);
    let mut radii = vec![
        a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * (1.0 + ik::REACH_TOLERANCE),
        a2 * a2 + a3 * a3 - 2.0 * a2 * a3 * (1.0 + ik::REACH_TOLERANCE),
    ];
    let lim = c.model().limits().position;
    if limits {
        for b in [lim[2].min, lim[2].max] {
            if b.is_finite() {
                radii.push(a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * b.cos());
            }
        }
    }
    for d2 in radii {
        out.push(d2 - w * w);
    }
    if limits {
        for b in [lim[1].min, lim[1].max] {
            if b.is_finite() {
                let (sb, cb) = b.sin_cos();
                let rad = a3 * a3 - (w - a2 * sb).powi(2);
                if rad >= 0.0 {
                    for r in [a2 * cb + rad.sqrt(), a2 * cb - rad.sqrt()] {
                        out.push(r * r);
                    }
                }
            }
        }
    }
}

/// The feasible `s` for `target` at rail position `z_b` (0 without a rail): sorted, disjoint
/// closed intervals within the track's `s` range (module docs). Empty when none.
pub fn feasible_s(
    c: &Chain,
    target: &Vector3<f64>,
    z_b: f64,
    limits: bool,
) -> Result<Vec<Range>, IkError> {
    check(target)?;
    let z_b = if c.rail().is_some() { z_b } else { 0.0 };
    if c.is_straight() {
        let mut t = *target;
        t.z -= z_b;
        return ik::feasible_track(c.model(), &t, limits);
    }
    let mut out = Vec::new();
    for i in 0..c.track().pieces().len() {
        piece_feasible(c, target, z_b, limits, i, &mut out);
    }
    // Merge intervals that touch at a junction.
    out.sort_by(|a, b| a.min.total_cmp(&b.min));
    let mut merged: Vec<Range> = Vec::with_capacity(out.len());
    for r in out {
        match merged.last_mut() {
            Some(last) if r.min <= last.max + 2.0 * TRACK_TOLERANCE => {
                last.max = last.max.max(r.max)
            }
            _ => merged.push(r),
        }
    }
    Ok(merged)
}

/// Whether some `s` reaches `target` at rail position `z_b` (the first feasible piece ends the
/// search; pieces farther than the arm's reach are skipped). Same answer as
/// `!feasible_s(..).is_empty()`.
pub fn reachable_at_z(c: &Chain, target: &Vector3<f64>, z_b: f64, limits: bool) -> bool {
    if c.is_straight() {
        return feasible_s(c, target, z_b, limits).is_ok_and(|v| !v.is_empty());
    }
    let g = c.model().geometry();
    let reach = g.a2 + g.a3;
    let w = target.z - z_b - g.d1;
    if w.abs() > reach * (1.0 + 1e-9) {
        return false;
    }
    let horizontal = (reach * reach - w * w).max(0.0).sqrt() * (1.0 + 1e-9) + 1e-12;
    let mut out = Vec::new();
    let n = c.track().pieces().len();
    for i in 0..n {
        let p = &c.track().pieces()[i];
        let mid = p.at(p.s0() + 0.5 * p.length());
        let d = ((target.x - mid.p.x).powi(2) + (target.y - mid.p.y).powi(2)).sqrt();
        let extended = i == 0 || i + 1 == n;
        if !extended && d > 0.5 * p.length() + horizontal {
            continue;
        }
        piece_feasible(c, target, z_b, limits, i, &mut out);
        if !out.is_empty() {
            return true;
        }
    }
    false
}

/// The feasible `s` on piece `i` (its share of the `s` range), pushed into `out`.
fn piece_feasible(
    c: &Chain,
    target: &Vector3<f64>,
    z_b: f64,
    limits: bool,
    i: usize,
    out: &mut Vec<Range>,
) {
    let lim = c.position_limits()[S];
    let model = c.model();
    let g = model.geometry();
    let w = target.z - z_b - g.d1;
    let pieces = c.track().pieces();
    let mut pts = Vec::new();
    let piece = &pieces[i];
    {
        // The piece's share of the s range (the first and last pieces extend beyond [0, L]).
        let lo = if i == 0 {
            f64::NEG_INFINITY
        } else {
            piece.s0()
        };
        let hi = if i + 1 == pieces.len() {
            f64::INFINITY
        } else {
            piece.s0() + piece.length()
        };
        let (lo, hi) = (lo.max(lim.min), hi.min(lim.max));
        if lo > hi {
            return;
        }
        let mut found = Vec::new();
        match *piece {
            Piece::Line { s0, .. } => {
                let start = piece.at(s0);
                let (dx, dy) = (target.x - start.p.x, target.y - start.p.y);
                let t = Vector3::new(
                    start.cos_phi * dx + start.sin_phi * dy,
                    -start.sin_phi * dx + start.cos_phi * dy,
                    target.z - z_b,
                );
                ik::feasible_offsets(model, &t, limits, &Range::new(lo - s0, hi - s0), &mut found);
                for r in &mut found {
                    *r = Range::new(r.min + s0, r.max + s0);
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
                pts.clear();
                let (dx, dy) = (target.x - center.x, target.y - center.y);
                let rho = (dx * dx + dy * dy).sqrt();
                let beta = dy.atan2(dx);
                let mut gammas: Vec<f64> = vec![0.0, std::f64::consts::PI];
                let mut h2 = Vec::new();
                h2_breaks(c, w, limits, &mut h2);
                if rho > 0.0 {
                    for h in h2 {
                        let cg = (rho * rho + radius * radius - h) / (2.0 * rho * radius);
                        if cg.abs() <= 1.0 {
                            gammas.push(cg.acos());
                            gammas.push(-cg.acos());
                        }
                    }
                    if limits {
                        let l1 = model.limits().position[0];
                        for b in [l1.min, l1.max] {
                            if b.is_finite() {
                                let x = -sign * radius * b.sin() / rho;
                                if x.abs() <= 1.0 {
                                    // gamma - b = asin(x) or pi - asin(x) (CCW); b - gamma for CW.
                                    for a in [x.asin(), std::f64::consts::PI - x.asin()] {
                                        gammas.push(if sign > 0.0 { b + a } else { b - a });
                                    }
                                }
                            }
                        }
                    }
                }
                let turn = 2.0 * std::f64::consts::PI * radius;
                for gm in gammas {
                    let alpha = beta - gm;
                    let base = s0 + sign * radius * (alpha - alpha0);
                    let k0 = ((lo - base) / turn).floor();
                    let mut s = base + k0 * turn;
                    while s <= hi + turn {
                        pts.push(s);
                        s += turn;
                    }
                }
                scan(
                    &mut pts,
                    Range::new(lo, hi),
                    |s| joints_at(c, target, s, z_b, limits).is_ok(),
                    &mut found,
                );
            }
        }
        out.extend(found);
    }
}

/// The feasible `z_b` on the rail for `target` at arc length `s`: sorted, disjoint closed
/// intervals (module docs). Empty without a rail or when none.
pub fn feasible_z(
    c: &Chain,
    target: &Vector3<f64>,
    s: f64,
    limits: bool,
) -> Result<Vec<Range>, IkError> {
    check(target)?;
    let Some(rail) = c.rail() else {
        return Ok(Vec::new());
    };
    let g = c.model().geometry();
    let l = local(c, target, s, 0.0);
    let h2 = l.x * l.x + l.y * l.y;
    let h = h2.sqrt();
    let (a2, a3) = (g.a2, g.a3);
    let z0 = target.z - g.d1;
    let mut pts = Vec::new();
    let mut d2s = vec![
        a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * (1.0 + ik::REACH_TOLERANCE),
        a2 * a2 + a3 * a3 - 2.0 * a2 * a3 * (1.0 + ik::REACH_TOLERANCE),
    ];
    let lim = c.model().limits().position;
    if limits {
        for b in [lim[2].min, lim[2].max] {
            d2s.push(a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * b.cos());
        }
        for b in [lim[1].min, lim[1].max] {
            let (sb, cb) = b.sin_cos();
            for r in [h, -h] {
                let rad = a3 * a3 - (r - a2 * cb).powi(2);
                if rad >= 0.0 {
                    for w in [a2 * sb + rad.sqrt(), a2 * sb - rad.sqrt()] {
                        pts.push(z0 - w);
                    }
                }
            }
        }
    }
    for d2 in d2s {
        if d2 >= h2 {
            let w = (d2 - h2).sqrt();
            pts.push(z0 - w);
            pts.push(z0 + w);
        }
    }
    pts.push(z0); // w = 0
    let mut out = Vec::new();
    let domain = if limits {
        rail.range
    } else {
        Range::new(z0 - (a2 + a3) * 1.01, z0 + (a2 + a3) * 1.01)
    };
    scan(
        &mut pts,
        domain,
        |z| joints_at(c, target, s, z, limits).is_ok(),
        &mut out,
    );
    Ok(out)
}

/// Candidates maximising `h² (1 - c3²)` over `s` in `[lo, hi]` on one piece.
fn manip_candidates_s(c: &Chain, target: &Vector3<f64>, z_b: f64, r: &Range, out: &mut Vec<f64>) {
    out.push(r.min);
    out.push(r.max);
    let piece = c.track().pieces()[c.track().piece_index(0.5 * (r.min + r.max))];
    let model = c.model();
    let g = model.geometry();
    match piece {
        Piece::Line { s0, .. } => {
            let start = piece.at(s0);
            let (dx, dy) = (target.x - start.p.x, target.y - start.p.y);
            let t = Vector3::new(
                start.cos_phi * dx + start.sin_phi * dy,
                -start.sin_phi * dx + start.cos_phi * dy,
                target.z - z_b,
            );
            for y in ik::manipulability_candidates(model, &t, r.min - s0, r.max - s0)
                .iter()
                .flatten()
            {
                out.push(y + s0);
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
            let (a2, a3) = (g.a2, g.a3);
            let w = target.z - z_b - g.d1;
            let (dx, dy) = (target.x - center.x, target.y - center.y);
            let rho = (dx * dx + dy * dy).sqrt();
            let beta = dy.atan2(dx);
            let big_a = a2 * a2 + a3 * a3;
            let big_b = 2.0 * a2 * a3;
            let bt = (big_a - w * w) / big_b;
            let root = (bt * bt + 3.0).sqrt();
            let mut gammas = vec![0.0, std::f64::consts::PI];
            for c3 in [(-bt + root) / 3.0, (-bt - root) / 3.0] {
                let t = big_b * c3 - w * w + big_a;
                if rho > 0.0 {
                    let cg = (rho * rho + radius * radius - t) / (2.0 * rho * radius);
                    if cg.abs() <= 1.0 {
                        gammas.push(cg.acos());
                        gammas.push(-cg.acos());
                    }
                }
            }
            let turn = 2.0 * std::f64::consts::PI * radius;
            for gm in gammas {
                let base = s0 + sign * radius * (beta - gm - alpha0);
                let k0 = ((r.min - base) / turn).ceil();
                let mut s = base + k0 * turn;
                while s <= r.max {
                    out.push(s);
                    s += turn;
                }
            }
        }
    }
}

/// Manipulability of a solution.
fn mu(c: &Chain, q: &Vector5<f64>) -> f64 {
    manipulability(c.model(), &Vector4::new(q[0], q[1], q[2], 0.0))
}

/// The best `z_b` at `s` by the policy's inner criterion: nearest to `z_c`, or most
/// manipulable; `None` when nothing is feasible at `s`. Returns (score to minimise, solution).
fn best_z(
    c: &Chain,
    target: &Vector3<f64>,
    s: f64,
    policy: &ChainPolicy,
    limits: bool,
) -> Option<(f64, Vector5<f64>)> {
    let zs = feasible_z(c, target, s, limits).ok()?;
    let mut best: Option<(f64, Vector5<f64>)> = None;
    let mut consider = |z: f64, score: &dyn Fn(&Vector5<f64>) -> f64| {
        if let Ok(q) = joints_at(c, target, s, z, limits) {
            let sc = score(&q);
            if best.is_none_or(|(b, bq)| sc < b || (sc == b && q[Z_B] < bq[Z_B])) {
                best = Some((sc, q));
            }
        }
    };
    match *policy {
        ChainPolicy::Nearest { s: sc, z_b: zc } => {
            for r in &zs {
                let z = r.clamp(zc);
                consider(z, &|q| (q[S] - sc).powi(2) + (q[Z_B] - zc).powi(2));
            }
        }
        _ => {
            let g = c.model().geometry();
            let l = local(c, target, s, 0.0);
            let h2 = l.x * l.x + l.y * l.y;
            let w2 = g.a2 * g.a2 + g.a3 * g.a3 - h2;
            for r in &zs {
                let mut cand = vec![r.min, r.max];
                if w2 >= 0.0 {
                    let z0 = target.z - g.d1;
                    for z in [z0 - w2.sqrt(), z0 + w2.sqrt()] {
                        if r.contains(z, 0.0) {
                            cand.push(z);
                        }
                    }
                }
                for z in cand {
                    consider(z, &|q| -mu(c, q));
                }
            }
        }
    }
    best
}

/// Solve with the redundant coordinates chosen by `policy` (module docs). A returned solution
/// is within every limit when `limits` is on. Deterministic.
pub fn solve(
    c: &Chain,
    target: &Vector3<f64>,
    policy: &ChainPolicy,
    limits: bool,
) -> Result<Vector5<f64>, ChainIkError> {
    check(target)?;
    if c.is_straight() {
        let track = match *policy {
            ChainPolicy::Fixed { s, .. } => ik::TrackPolicy::Fixed(s),
            ChainPolicy::Nearest { s, .. } => ik::TrackPolicy::Nearest(s),
            ChainPolicy::Manipulability => ik::TrackPolicy::Manipulability,
        };
        let q = ik::solve(c.model(), target, &ik::IkOptions { limits, track })?;
        return Ok(v5(&q, q[3], 0.0));
    }
    let lim = c.position_limits();
    match *policy {
        ChainPolicy::Fixed { s, z_b } => solve_at(c, target, s, z_b, limits),
        ChainPolicy::Nearest { s, z_b } if c.rail().is_none() || !limits => {
            if let Ok(q) = solve_at(c, target, s, z_b, limits) {
                return Ok(q);
            }
            let z = if c.rail().is_some() { z_b } else { 0.0 };
            let ivals = feasible_s(c, target, z, limits)?;
            let mut best: Option<(f64, f64)> = None;
            for r in &ivals {
                for y in [r.min, r.max] {
                    let d = (y - s).abs();
                    if best.is_none_or(|(bd, by)| d < bd || (d == bd && y < by)) {
                        best = Some((d, y));
                    }
                }
            }
            match best {
                Some((_, y)) => Ok(joints_at(c, target, y, z, limits)?),
                None => Err(no_position(c, target, z, limits)),
            }
        }
        ChainPolicy::Manipulability if c.rail().is_none() => {
            let ivals = feasible_s(c, target, 0.0, limits)?;
            let mut best: Option<(f64, Vector5<f64>)> = None;
            let mut cand = Vec::new();
            for r in &ivals {
                cand.clear();
                manip_candidates_s(c, target, 0.0, r, &mut cand);
                for y in &cand {
                    if let Ok(q) = joints_at(c, target, *y, 0.0, limits) {
                        let m = mu(c, &q);
                        if best.is_none_or(|(bm, bq)| m > bm || (m == bm && q[S] < bq[S])) {
                            best = Some((m, q));
                        }
                    }
                }
            }
            best.map(|(_, q)| q)
                .ok_or_else(|| no_position(c, target, 0.0, limits))
        }
        _ => {
            // 5 DOF: exact in z_b at each s, s by grid + golden section.
            if let ChainPolicy::Nearest { s, z_b } = *policy {
                if let Ok(q) = solve_at(c, target, s, z_b, limits) {
                    return Ok(q);
                }
            }
            let dom = lim[S];
            let mut cands: Vec<f64> = (0..=S_GRID)
                .map(|k| dom.min + dom.span() * k as f64 / S_GRID as f64)
                .collect();
            if let ChainPolicy::Nearest { s, z_b } = *policy {
                cands.push(dom.clamp(s));
                for r in feasible_s(c, target, z_b, limits)? {
                    cands.push(r.min);
                    cands.push(r.max);
                }
            }
            let step = dom.span() / S_GRID as f64;
            let mut best: Option<(f64, Vector5<f64>)> = None;
            for s in cands {
                if let Some((sc, q)) = best_z(c, target, s, policy, limits) {
                    if best.is_none_or(|(b, bq)| sc < b || (sc == b && q[S] < bq[S])) {
                        best = Some((sc, q));
                    }
                }
            }
            let Some((_, q0)) = best else {
                let rail = c.rail().map_or(Range::new(0.0, 0.0), |r| r.range);
                return Err(ChainIkError::NoBasePosition {
                    s_min: dom.min,
                    s_max: dom.max,
                    z_min: rail.min,
                    z_max: rail.max,
                });
            };
            // Golden section on the neighbourhood of the best sample (infeasible = +inf).
            let f =
                |s: f64| best_z(c, target, s, policy, limits).map_or(f64::INFINITY, |(sc, _)| sc);
            let (mut a, mut b) = ((q0[S] - step).max(dom.min), (q0[S] + step).min(dom.max));
            let r = 0.5 * (5f64.sqrt() - 1.0);
            let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
            let (mut f1, mut f2) = (f(x1), f(x2));
            while b - a > S_TOLERANCE {
                if f1 <= f2 {
                    b = x2;
                    x2 = x1;
                    f2 = f1;
                    x1 = b - r * (b - a);
                    f1 = f(x1);
                } else {
                    a = x1;
                    x1 = x2;
                    f1 = f2;
                    x2 = a + r * (b - a);
                    f2 = f(x2);
                }
            }
            let refined = best_z(c, target, 0.5 * (a + b), policy, limits);
            let base = best_z(c, target, q0[S], policy, limits);
            Ok(match (refined, base) {
                (Some((sr, qr)), Some((sb, _))) if sr < sb => qr,
                _ => q0,
            })
        }
    }
}

fn no_position(c: &Chain, target: &Vector3<f64>, z_b: f64, limits: bool) -> ChainIkError {
    // Report the nearest miss at the s closest to the target (or the track's ends).
    let lim = c.position_limits()[S];
    let mut best: Option<(f64, IkError)> = None;
    for k in 0..=64 {
        let s = lim.min + lim.span() * k as f64 / 64.0;
        if let Err(e) = joints_at(c, target, s, z_b, limits) {
            let by = match &e {
                IkError::OutOfReach { by, .. } => *by,
                _ => 0.0,
            };
            if best.as_ref().is_none_or(|(b, _)| by < *b) {
                best = Some((by, e));
            }
        }
    }
    match best {
        Some((
            _,
            IkError::OutOfReach {
                distance,
                min,
                max,
                by,
            },
        )) => IkError::OutOfReach {
            distance,
            min,
            max,
            by,
        }
        .into(),
        Some((_, e)) => IkError::NoTrackPosition {
            reason: format!(
                "searched s in [{:.6}, {:.6}] m at z_b = {z_b:.6} m; {e}",
                lim.min, lim.max
            ),
        }
        .into(),
        None => IkError::NoTrackPosition {
            reason: format!("searched s in [{:.6}, {:.6}] m", lim.min, lim.max),
        }
        .into(),
    }
}
