//! Closed-form inverse kinematics (eq. 4-15 of the paper, derived again and corrected), its
//! four branches, joint-limit handling and the choice of the track position `y_b`.
//!
//! # Derivation
//!
//! Write `u = Y - y_b`, `w = Z - d1` and let `r` be the signed horizontal reach of the arm in
//! its own vertical plane. Rotating eq. 4-6 by `-theta1` gives
//!
//! ```text
//! X = c1 r,   u = s1 r,   r = a2 c2 + a3 c23,   w = a2 s2 + a3 s23.
//! ```
//!
//! So `r = +sqrt(X² + u²)` with `theta1 = atan2(u, X)` (eq. 15), **or** `r = -sqrt(X² + u²)`
//! with `theta1 + pi` (the shoulder reaching back over the turntable; the paper keeps only the
//! first). Squaring and adding, `r² + w² = a2² + a3² + 2 a2 a3 c3`, which is eq. 7; both signs
//! of `s3 = ±sqrt(1 - c3²)` solve it (eq. 8 keeps `+`). Expanding `c23` and `s23`,
//!
//! ```text
//! r = (a2 + a3 c3) c2 - a3 s3 s2
//! w = a3 s3 c2 + (a2 + a3 c3) s2
//! ```
//!
//! is linear in `(c2, s2)` with determinant `D = (a2 + a3 c3)² + (a3 s3)² = a2² + a3² + 2 a2 a3 c3`.
//! Cramer's rule gives
//!
//! ```text
//! c2 = ( r (a2 + a3 c3) + w a3 s3) / D        (eq. 12, correct)
//! s2 = ( w (a2 + a3 c3) - r a3 s3) / D        (eq. 13 has "+": wrong)
//! ```
//!
//! and `theta2 = atan2(s2, c2)`; `D > 0` cancels, so we use `atan2(D s2, D c2)` directly.
//! The test `paper_eq13_is_wrong` (`crates/model/tests/ik/paper.rs`) shows the paper's sign
//! puts the tool elsewhere.
//!
//! # Branches and limits
//!
//! [`branches`] returns all four solutions at a given `y_b`: index `2 * shoulder + elbow` with
//! shoulder 0 = `theta1 = atan2(u, X)` (`r > 0`, the paper's), 1 = flipped (`theta1 + pi`,
//! `r < 0`); elbow 0 = `s3 >= 0` (the paper's eq. 8), 1 = `s3 <= 0`. Angles are normalised to
//! `(-pi, pi]`.
//!
//! Joint limits are checked modulo 2 pi: an angle satisfies `[min, max]` when some
//! `angle + 2 k pi` lies in it, and [`solve_at`] / [`solve`] return that representative, so a
//! returned solution always satisfies `m.limits().position[i].contains(q[i], 0.0)` exactly.
//! With Table 2's ranges the representative is the `(-pi, pi]` value. An angle that misses its
//! range by at most [`ANGLE_TOLERANCE`] (rounding in the closed form, e.g. a target computed
//! from a pose exactly at a limit) is snapped onto the bound; this moves the tool by less than
//! `ANGLE_TOLERANCE * (a2 + a3)`.
//!
//! # The track
//!
//! The track coordinate is redundant for a position target: [`TrackPolicy`] chooses it. The
//! set of feasible `y_b` (reachable, and every joint within limits) is a finite union of
//! intervals. [`feasible_track`] finds it exactly: every joint bound and both reach radii
//! are crossed only at `y_b` values known in closed form (e.g. `theta3 = b` where
//! `X² + u² + w² = a2² + a3² + 2 a2 a3 cos b`; `theta2 = b` where the target is on the circle of
//! radius `a3` around the elbow at `a2 (cos b, sin b)`; `theta1 = b` where `u cos b = X sin b`).
//! These breakpoints, plus 32 evenly spaced safety samples, cut the track into pieces of
//! constant feasibility; each piece is tested at its midpoint and each interval end is bisected
//! to [`TRACK_TOLERANCE`] on the feasible side, so every reported end is itself a verified
//! feasible position. Everything is deterministic and allocation-free except the `Vec` that
//! [`feasible_track`] returns.
//!
//! # Files
//!
//! - `closed_form.rs`: the closed form at one track position ([`branches`], [`solve_at`]).
//! - `limits.rs`: angles modulo a turn against the joint limits ([`fit_to_limits`],
//!   [`normalize_angle`]).
//! - `track.rs`: the feasible track set ([`feasible_track`]).
//! - `policy.rs`: [`solve`], the track position chosen by [`TrackPolicy`].
//! - `error.rs`: [`IkError`].

mod closed_form;
mod error;
mod limits;
mod policy;
pub(crate) mod track;

pub(crate) use closed_form::solve_joints;
pub use closed_form::{branches, solve_at};
pub use error::IkError;
pub use limits::{fit_to_limits, normalize_angle};
pub(crate) use policy::manipulability_candidates;
pub use policy::solve;
pub(crate) use track::feasible_offsets;
pub use track::feasible_track;

/// An angle that misses its limit by at most this much (rad) is snapped onto the limit.
pub const ANGLE_TOLERANCE: f64 = 1e-12;
/// A target whose `c3` (eq. 7) exceeds 1 in magnitude by at most this much is treated as on
/// the boundary of the reachable annulus (`c3` is clamped to ±1), so that a target computed
/// from a straight or folded arm is still solved.
pub const REACH_TOLERANCE: f64 = 1e-12;
/// Resolution (m) to which the ends of the feasible track intervals are bisected.
pub const TRACK_TOLERANCE: f64 = 1e-12;

/// How [`solve`] chooses the track position `y_b` (the redundant coordinate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackPolicy {
    /// Hold `y_b` at this value (m). With limits on, a value outside the track is an
    /// [`IkError::Track`].
    Fixed(f64),
    /// Keep `y_b` at the given current value (m) when the target is reachable there (within
    /// limits when they are on); otherwise move to the feasible `y_b` closest to it (ties: the
    /// smaller `y_b`). The returned `y_b` lies inside the feasible set, at most
    /// [`TRACK_TOLERANCE`] from its boundary when the current value is outside it.
    Nearest(f64),
    /// The feasible `y_b` maximising [`manipulability`](crate::kinematics::manipulability) of the chosen solution. The
    /// manipulability `a2 a3 |s3| |r|` depends on `y_b` only through `t = X² + (Y - y_b)²`, and
    /// its square is a cubic in `t`, so the maximiser over each feasible interval is one of the
    /// interval ends, `u = 0`, or the closed-form stationary points; all are evaluated and the
    /// best wins (ties: the smaller `y_b`).
    Manipulability,
}

/// Options of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Enforce the joint and track limits of the model. When false, every limit (track
    /// included) is ignored and the paper's branch is returned.
    pub limits: bool,
    /// How to choose `y_b`.
    pub track: TrackPolicy,
}

impl Default for IkOptions {
    /// Limits on, stay at `y_b = 0` when possible ([`TrackPolicy::Nearest`]`(0.0)`).
    fn default() -> Self {
        Self {
            limits: true,
            track: TrackPolicy::Nearest(0.0),
        }
    }
}
