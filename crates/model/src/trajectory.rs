//! Joint-space trajectories: the paper's cubic (eq. 16-26), the general cubic with end
//! velocities, the quintic, multi-segment via-point trajectories, and the shortest duration
//! that respects speed bounds.
//!
//! A [`Trajectory`] is a list of contiguous [`Segment`]s; each holds one polynomial
//! ([`Poly`]) per coordinate of `Theta = [theta1, theta2, theta3, y_b]` (and `z_b` with the rail,
//! [`SLOTS`]) in the local time
//! `tau = t - t0` of the segment. Positions are in rad (m for `y_b`), times in s.
//!
//! The paper's cubic (eq. 20) `theta(t) = b0 + b1 t + b2 t² + b3 t³` with rest at both ends
//! (eq. 16-19) has `b0 = theta0`, `b1 = 0`, `b2 = 3 (thetaf - theta0) / tf²`,
//! `b3 = -2 (thetaf - theta0) / tf³` (eq. 23-26); [`Trajectory::cubic`] builds exactly that.

use nalgebra::Vector5;

/// Slots of a trajectory's joint vectors: `[theta1, theta2, theta3, y_b (or s), z_b]`. A
/// 4-DOF model (no rail) uses the first four; slot 4 then stays 0 and is never sent.
pub const SLOTS: usize = 5;

/// The name of slot `j` in error messages.
fn slot_name(j: usize) -> &'static str {
    ["theta1", "theta2", "theta3", "y_b", "z_b"][j.min(SLOTS - 1)]
}

/// A polynomial of degree at most 5 in the local time `tau`:
/// `c0 + c1 tau + c2 tau² + c3 tau³ + c4 tau⁴ + c5 tau⁵`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Poly {
    /// `[c0, c1, c2, c3, c4, c5]`.
    pub coeffs: [f64; 6],
}

impl Poly {
    /// A polynomial from its coefficients, lowest degree first.
    pub const fn new(coeffs: [f64; 6]) -> Self {
        Self { coeffs }
    }

    /// Value at `tau` (Horner).
    pub fn value(&self, tau: f64) -> f64 {
        let c = &self.coeffs;
        c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    }

    /// First derivative at `tau`.
    pub fn derivative(&self, tau: f64) -> f64 {
        let c = &self.coeffs;
        c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])))
    }

    /// Second derivative at `tau`.
    pub fn second_derivative(&self, tau: f64) -> f64 {
        let c = &self.coeffs;
        2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]))
    }

    /// Third derivative (jerk) at `tau`.
    pub fn third_derivative(&self, tau: f64) -> f64 {
        let c = &self.coeffs;
        6.0 * c[3] + tau * (24.0 * c[4] + tau * 60.0 * c[5])
    }

    /// The cubic Hermite polynomial from `(q0, v0)` at `tau = 0` to `(qf, vf)` at `tau = t`.
    fn cubic(q0: f64, v0: f64, qf: f64, vf: f64, t: f64) -> Self {
        let d = qf - q0;
        Self::new([
            q0,
            v0,
            3.0 * d / (t * t) - (2.0 * v0 + vf) / t,
            -2.0 * d / (t * t * t) + (v0 + vf) / (t * t),
            0.0,
            0.0,
        ])
    }

    /// The quintic from `(q0, v0, a0)` at `tau = 0` to `(qf, vf, af)` at `tau = t`.
    fn quintic(b0: [f64; 3], bf: [f64; 3], t: f64) -> Self {
        let [q0, v0, a0] = b0;
        let [qf, vf, af] = bf;
        let d = qf - q0;
        let (t2, t3) = (t * t, t * t * t);
        Self::new([
            q0,
            v0,
            0.5 * a0,
            (20.0 * d - (8.0 * vf + 12.0 * v0) * t - (3.0 * a0 - af) * t2) / (2.0 * t3),
            (-30.0 * d + (14.0 * vf + 16.0 * v0) * t + (3.0 * a0 - 2.0 * af) * t2) / (2.0 * t3 * t),
            (12.0 * d - 6.0 * (vf + v0) * t - (a0 - af) * t2) / (2.0 * t3 * t2),
        ])
    }
}

/// One piece of a trajectory: `joints[i]` gives coordinate `i` at local time
/// `tau = t - t0`, `0 <= tau <= duration`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start time, s.
    pub t0: f64,
    /// Duration, s (> 0).
    pub duration: f64,
    /// One polynomial per coordinate, Theta order.
    pub joints: [Poly; SLOTS],
}

impl Segment {
    /// `t0 + duration`.
    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }

    /// Position, velocity and acceleration at local time `tau` (not clamped).
    pub fn sample_local(&self, tau: f64) -> Sample {
        Sample {
            q: Vector5::from_fn(|i, _| self.joints[i].value(tau)),
            qd: Vector5::from_fn(|i, _| self.joints[i].derivative(tau)),
            qdd: Vector5::from_fn(|i, _| self.joints[i].second_derivative(tau)),
        }
    }
}

/// Position, velocity and acceleration of every coordinate at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Positions, Theta order (rad, rad, rad, m).
    pub q: Vector5<f64>,
    /// Velocities (rad/s, m/s).
    pub qd: Vector5<f64>,
    /// Accelerations (rad/s², m/s²).
    pub qdd: Vector5<f64>,
}

/// Polynomial family of [`Trajectory::via_points`] and [`min_duration`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViaKind {
    /// Cubic pieces: C2 spline through the points (via points) / the general cubic (single
    /// segment).
    Cubic,
    /// Quintic pieces: C2 with heuristic via velocities and accelerations, zero velocity and
    /// acceleration at both ends.
    Quintic,
}

/// Invalid input to a trajectory constructor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// A duration is zero, negative, NaN or infinite.
    #[error("{field} = {value} s is invalid: a duration must be finite and > 0")]
    Duration {
        /// Which one, e.g. `tf` or `durations[2]`.
        field: String,
        /// The value given.
        value: f64,
    },
    /// A position, velocity, acceleration or time is NaN or infinite.
    #[error("{field} = {value} is not finite")]
    NonFinite {
        /// Which one, e.g. `q0.theta2`, `points[3].y_b`, `t0`.
        field: String,
        /// The value given.
        value: f64,
    },
    /// `points.len()` is not `durations.len() + 1`.
    #[error("{points} via points need {} durations, got {durations}", .points.saturating_sub(1))]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of durations.
        durations: usize,
    },
    /// Fewer than two via points.
    #[error("a via-point trajectory needs at least 2 points, got {got}")]
    TooFewPoints {
        /// Number of points given.
        got: usize,
    },
    /// A speed bound is not > 0 (NaN included).
    #[error("{field} = {value} is invalid: a speed bound must be > 0")]
    Bound {
        /// Which one, e.g. `vmax.theta1`.
        field: String,
        /// The value given.
        value: f64,
    },
    /// The initial speed already exceeds its bound, so no duration can respect it.
    #[error(
        "{joint}: initial speed {value} exceeds its bound {max} (by {}); no duration keeps the \
         profile within it",
        .value.abs() - .max
    )]
    InitialSpeed {
        /// The coordinate.
        joint: &'static str,
        /// Its initial velocity.
        value: f64,
        /// Its speed bound.
        max: f64,
    },
}

fn check_duration(field: impl FnOnce() -> String, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrajectoryError::Duration {
            field: field(),
            value,
        })
    }
}

fn check_scalar(field: &str, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(TrajectoryError::NonFinite {
            field: field.to_string(),
            value,
        })
    }
}

fn check_vec(field: &str, v: &Vector5<f64>) -> Result<(), TrajectoryError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(TrajectoryError::NonFinite {
                field: format!("{field}.{}", slot_name(i)),
                value: *x,
            });
        }
    }
    Ok(())
}

/// A piecewise-polynomial joint trajectory.
///
/// # Sampling outside the time span
///
/// Before [`start_time`](Self::start_time) the trajectory holds its start position, and after
/// [`end_time`](Self::end_time) its end position, with zero velocity and acceleration: the
/// reference is at rest there. That is continuous in position always, and in velocity where
/// the trajectory starts or ends at rest (every constructor except a
/// [`cubic_with_velocity`](Self::cubic_with_velocity) / [`quintic`](Self::quintic) with a
/// non-zero end velocity). A planner that replaces a moving trajectory splices the new one in
/// from `sample(t_now)` with [`cubic_with_velocity`](Self::cubic_with_velocity), so it never
/// samples past a moving end. A NaN time samples as before the start. An empty trajectory
/// (no segments) starts and ends at 0 s and samples to the zero state.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Contiguous segments in time order (`segments[k + 1].t0 == segments[k].end_time()`).
    pub segments: Vec<Segment>,
}

impl Trajectory {
    /// The paper's cubic (eq. 20-26): from rest at `q0` at time `t0` to rest at `qf`, taking
    /// `tf` seconds (the paper's `t_f`, a duration: the segment spans `[t0, t0 + tf]`).
    pub fn cubic(
        t0: f64,
        q0: Vector5<f64>,
        qf: Vector5<f64>,
        tf: f64,
    ) -> Result<Self, TrajectoryError> {
        Self::cubic_with_velocity(t0, q0, Vector5::zeros(), qf, Vector5::zeros(), tf)
    }

    /// The general cubic from `(q0, v0)` at `t0` to `(qf, vf)` at `t0 + tf`, e.g. for a new
    /// goal arriving while the arm moves (`v0` = the current velocity, `vf = 0`):
    /// `c2 = 3 (qf - q0) / tf² - (2 v0 + vf) / tf`, `c3 = -2 (qf - q0) / tf³ + (v0 + vf) / tf²`.
    pub fn cubic_with_velocity(
        t0: f64,
        q0: Vector5<f64>,
        v0: Vector5<f64>,
        qf: Vector5<f64>,
        vf: Vector5<f64>,
        tf: f64,
    ) -> Result<Self, TrajectoryError> {
        check_scalar("t0", t0)?;
        check_duration(|| "tf".to_string(), tf)?;
        check_vec("q0", &q0)?;
        check_vec("v0", &v0)?;
        check_vec("qf", &qf)?;
        check_vec("vf", &vf)?;
        let joints = std::array::from_fn(|i| Poly::cubic(q0[i], v0[i], qf[i], vf[i], tf));
        Ok(Self {
            segments: vec![Segment {
                t0,
                duration: tf,
                joints,
            }],
        })
    }

    /// The quintic from `(q0, v0, a0)` at `t0` to `(qf, vf, af)` at `t0 + tf` (continuous
    /// acceleration at both ends; with zero end velocities and accelerations its peak speed is
    /// `15/8 |qf - q0| / tf`).
    #[allow(clippy::too_many_arguments)]
    pub fn quintic(
        t0: f64,
        q0: Vector5<f64>,
        v0: Vector5<f64>,
        a0: Vector5<f64>,
        qf: Vector5<f64>,
        vf: Vector5<f64>,
        af: Vector5<f64>,
        tf: f64,
    ) -> Result<Self, TrajectoryError> {
        check_scalar("t0", t0)?;
        check_duration(|| "tf".to_string(), tf)?;
        for (name, v) in [
            ("q0", &q0),
            ("v0", &v0),
            ("a0", &a0),
            ("qf", &qf),
            ("vf", &vf),
            ("af", &af),
        ] {
            check_vec(name, v)?;
        }
        let joints = std::array::from_fn(|i| {
            Poly::quintic([q0[i], v0[i], a0[i]], [qf[i], vf[i], af[i]], tf)
        });
        Ok(Self {
            segments: vec![Segment {
                t0,
                duration: tf,
                joints,
            }],
        })
    }

    /// A multi-segment trajectory from rest at `points[0]` (time `t0`) through every via point
    /// to rest at the last one; segment `k` goes from `points[k]` to `points[k + 1]` in
    /// `durations[k]` seconds.
    ///
    /// - [`ViaKind::Cubic`]: the C2 cubic spline with zero velocity at both ends ("clamped"):
    ///   the via velocities solve the tridiagonal system of acceleration continuity,
    ///   `T_k v_{k-1} + 2 (T_{k-1} + T_k) v_k + T_{k-1} v_{k+1}
    ///    = 3 (T_{k-1} / T_k (q_{k+1} - q_k) + T_k / T_{k-1} (q_k - q_{k-1}))`.
    ///   Position, velocity and acceleration are continuous at every via point; the
    ///   acceleration at the two ends is whatever the spline needs (not zero).
    /// - [`ViaKind::Quintic`]: quintic pieces with zero velocity and acceleration at both ends
    ///   and, at via point `k`, the heuristic velocity and acceleration (Craig, §7.3): with
    ///   the slopes `s_k = (q_{k+1} - q_k) / T_k`, `v_k = (s_{k-1} + s_k) / 2` when both
    ///   slopes have the same strict sign and `0` otherwise (the joint stops where it turns
    ///   back, so it never overshoots a via point), and `a_k = (s_k - s_{k-1}) / ((T_{k-1} +
    ///   T_k) / 2)`, the three-point estimate of the second derivative. Position, velocity and
    ///   acceleration are continuous (C2) everywhere, including the ends.
    pub fn via_points(
        t0: f64,
        points: &[Vector5<f64>],
        durations: &[f64],
        kind: ViaKind,
    ) -> Result<Self, TrajectoryError> {
        check_scalar("t0", t0)?;
        if points.len() < 2 {
            return Err(TrajectoryError::TooFewPoints { got: points.len() });
        }
        if durations.len() + 1 != points.len() {
            return Err(TrajectoryError::LengthMismatch {
                points: points.len(),
                durations: durations.len(),
            });
        }
        for (k, p) in points.iter().enumerate() {
            check_vec(&format!("points[{k}]"), p)?;
        }
        for (k, d) in durations.iter().enumerate() {
            check_duration(|| format!("durations[{k}]"), *d)?;
        }
        let n = points.len();
        let mut vel = vec![Vector5::zeros(); n];
        let mut acc = vec![Vector5::zeros(); n];
        match kind {
            ViaKind::Cubic => {
                for j in 0..SLOTS {
                    let q: Vec<f64> = points.iter().map(|p| p[j]).collect();
                    let v = clamped_spline_velocities(&q, durations);
                    for (k, vk) in v.into_iter().enumerate() {
                        vel[k][j] = vk;
                    }
                }
            }
            ViaKind::Quintic => {
                for k in 1..n - 1 {
                    let (ta, tb) = (durations[k - 1], durations[k]);
                    for j in 0..SLOTS {
                        let sa = (points[k][j] - points[k - 1][j]) / ta;
                        let sb = (points[k + 1][j] - points[k][j]) / tb;
                        let same_sign = (sa > 0.0 && sb > 0.0) || (sa < 0.0 && sb < 0.0);
                        vel[k][j] = if same_sign { 0.5 * (sa + sb) } else { 0.0 };
                        acc[k][j] = (sb - sa) / (0.5 * (ta + tb));
                    }
                }
            }
        }
        let mut segments = Vec::with_capacity(n - 1);
        let mut t = t0;
        for k in 0..n - 1 {
            let d = durations[k];
            let joints = std::array::from_fn(|j| match kind {
                ViaKind::Cubic => {
                    Poly::cubic(points[k][j], vel[k][j], points[k + 1][j], vel[k + 1][j], d)
                }
                ViaKind::Quintic => Poly::quintic(
                    [points[k][j], vel[k][j], acc[k][j]],
                    [points[k + 1][j], vel[k + 1][j], acc[k + 1][j]],
                    d,
                ),
            });
            segments.push(Segment {
                t0: t,
                duration: d,
                joints,
            });
            t += d;
        }
        Ok(Self { segments })
    }

    /// Start time of the first segment, s (0 for an empty trajectory).
    pub fn start_time(&self) -> f64 {
        self.segments.first().map_or(0.0, |s| s.t0)
    }

    /// End time of the last segment, s (0 for an empty trajectory).
    pub fn end_time(&self) -> f64 {
        self.segments.last().map_or(0.0, Segment::end_time)
    }

    /// `end_time() - start_time()`, s.
    pub fn duration(&self) -> f64 {
        self.end_time() - self.start_time()
    }

    /// The state at time `t` (see the type's docs for times outside the span).
    pub fn sample(&self, t: f64) -> Sample {
        let (Some(first), Some(last)) = (self.segments.first(), self.segments.last()) else {
            return Sample {
                q: Vector5::zeros(),
                qd: Vector5::zeros(),
                qdd: Vector5::zeros(),
            };
        };
        let at_rest = |q: Vector5<f64>| Sample {
            q,
            qd: Vector5::zeros(),
            qdd: Vector5::zeros(),
        };
        // Before the start, NaN included.
        if t.partial_cmp(&first.t0).is_none_or(|o| o.is_lt()) {
            return at_rest(first.sample_local(0.0).q);
        }
        if t > last.end_time() {
            return at_rest(last.sample_local(last.duration).q);
        }
        // The last segment starting at or before t.
        let k = self
            .segments
            .partition_point(|s| s.t0 <= t)
            .saturating_sub(1);
        let seg = &self.segments[k];
        seg.sample_local((t - seg.t0).clamp(0.0, seg.duration))
    }
}

/// Via velocities of the clamped (zero end velocity) C2 cubic spline through `q` with segment
/// durations `d`, by the Thomas algorithm (the system is strictly diagonally dominant).
fn clamped_spline_velocities(q: &[f64], d: &[f64]) -> Vec<f64> {
    let n = q.len();
    let mut v = vec![0.0; n];
    if n < 3 {
        return v;
    }
    // Unknowns v_1 .. v_{n-2}; row k: sub = T_k, diag = 2 (T_{k-1} + T_k), sup = T_{k-1}.
    let m = n - 2;
    let mut diag = vec![0.0; m];
    let mut sup = vec![0.0; m];
    let mut sub = vec![0.0; m];
    let mut rhs = vec![0.0; m];
    for i in 0..m {
        let k = i + 1;
        let (ta, tb) = (d[k - 1], d[k]);
        sub[i] = tb;
        diag[i] = 2.0 * (ta + tb);
        sup[i] = ta;
        rhs[i] = 3.0 * (ta / tb * (q[k + 1] - q[k]) + tb / ta * (q[k] - q[k - 1]));
    }
    // Forward sweep.
    for i in 1..m {
        let w = sub[i] / diag[i - 1];
        diag[i] -= w * sup[i - 1];
        rhs[i] -= w * rhs[i - 1];
    }
    // Back substitution.
    let mut x = vec![0.0; m];
    x[m - 1] = rhs[m - 1] / diag[m - 1];
    for i in (0..m - 1).rev() {
        x[i] = (rhs[i] - sup[i] * x[i + 1]) / diag[i];
    }
    v[1..=m].copy_from_slice(&x);
    v
}

/// Peak of `|v0 g(s) + k h(s)|` over `s` in `[0, 1]`: the speed profile of a single segment
/// from `(q0, v0)` to rest, normalised by `s = tau / T`, with `k = (qf - q0) / T`.
///
/// Cubic (vf = 0): `g = (1 - s)(1 - 3s)`, `h = 6 s (1 - s)`. Quintic (a0 = vf = af = 0):
/// `g = 1 - 18 s² + 32 s³ - 15 s⁴`, `h = 30 s² (1 - s)²`. The extrema are at the ends and at
/// the roots of the derivative, found in closed form.
fn peak_speed(kind: ViaKind, v0: f64, k: f64) -> f64 {
    let speed = |s: f64| -> f64 {
        match kind {
            ViaKind::Cubic => v0 * (1.0 - s) * (1.0 - 3.0 * s) + k * 6.0 * s * (1.0 - s),
            ViaKind::Quintic => {
                let s2 = s * s;
                v0 * (1.0 - 18.0 * s2 + 32.0 * s2 * s - 15.0 * s2 * s2)
                    + k * 30.0 * s2 * (1.0 - s) * (1.0 - s)
            }
        }
        .abs()
    };
    let mut peak = speed(0.0).max(speed(1.0));
    let mut consider = |s: f64| {
        if s.is_finite() && s > 0.0 && s < 1.0 {
            peak = peak.max(speed(s));
        }
    };
    match kind {
        ViaKind::Cubic => {
            // d/ds: v0 (6 s - 4) + k (6 - 12 s) = 0.
            let den = 6.0 * v0 - 12.0 * k;
            if den != 0.0 {
                consider((4.0 * v0 - 6.0 * k) / den);
            }
        }
        ViaKind::Quintic => {
            // d/ds = s [(120 k - 60 v0) s² + (96 v0 - 180 k) s + (60 k - 36 v0)].
            let a = 120.0 * k - 60.0 * v0;
            let b = 96.0 * v0 - 180.0 * k;
            let c = 60.0 * k - 36.0 * v0;
            if a == 0.0 {
                if b != 0.0 {
                    consider(-c / b);
                }
            } else {
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    let r = disc.sqrt();
                    consider((-b + r) / (2.0 * a));
                    consider((-b - r) / (2.0 * a));
                }
            }
        }
    }
    peak
}

/// The shortest duration `T` (s) for which the single segment from `q0` with velocity `v0` to
/// rest at `qf` stays within the speed bounds `vmax` (rad/s, m/s; Theta order, one per coordinate of the
/// model: 4, or 5 with the rail) on every
/// coordinate, so that a planner can time a goal that gives no duration.
///
/// `kind` selects the profile: [`ViaKind::Cubic`] = [`Trajectory::cubic_with_velocity`] with
/// `vf = 0` (rest to rest: `T = 1.5 |qf - q0| / vmax`), [`ViaKind::Quintic`] =
/// [`Trajectory::quintic`] with `a0 = vf = af = 0` (rest to rest: `T = 1.875 |qf - q0| / vmax`).
/// For `v0 != 0` the peak speed of the normalised profile is convex in the mean speed
/// `(qf - q0) / T`, so the bound holds for every duration above the returned one; the
/// threshold is found by bisection to rounding. Returns 0 when nothing moves.
///
/// Errors: non-finite input, a bound that is not > 0 (`f64::INFINITY` means unbounded), or an
/// initial speed above its bound ([`TrajectoryError::InitialSpeed`]).
pub fn min_duration(
    q0: &Vector5<f64>,
    qf: &Vector5<f64>,
    v0: &Vector5<f64>,
    vmax: &[f64],
    kind: ViaKind,
) -> Result<f64, TrajectoryError> {
    check_vec("q0", q0)?;
    check_vec("qf", qf)?;
    check_vec("v0", v0)?;
    let rest_peak = match kind {
        ViaKind::Cubic => 1.5,
        ViaKind::Quintic => 1.875,
    };
    let mut t_min: f64 = 0.0;
    for j in 0..vmax.len().min(SLOTS) {
        let bound = vmax[j];
        if bound.is_nan() || bound <= 0.0 {
            return Err(TrajectoryError::Bound {
                field: format!("vmax.{}", slot_name(j)),
                value: bound,
            });
        }
        let v = v0[j];
        if v.abs() > bound {
            return Err(TrajectoryError::InitialSpeed {
                joint: slot_name(j),
                value: v,
                max: bound,
            });
        }
        let d = qf[j] - q0[j];
        if d == 0.0 || bound.is_infinite() {
            // Returning to q0 keeps |v| <= |v0| <= vmax for any duration.
            continue;
        }
        let t = if v == 0.0 {
            rest_peak * d.abs() / bound
        } else {
            // Largest mean speed k (sign of d) with peak(k) <= bound; peak is convex in k and
            // peak(0) = |v0| <= bound.
            let sign = d.signum();
            let mut good = 0.0;
            let mut bad = bound;
            while peak_speed(kind, v, sign * bad) <= bound {
                good = bad;
                bad *= 2.0;
            }
            for _ in 0..200 {
                let mid = 0.5 * (good + bad);
                if mid == good || mid == bad {
                    break;
                }
                if peak_speed(kind, v, sign * mid) <= bound {
                    good = mid;
                } else {
                    bad = mid;
                }
            }
            d.abs() / good
        };
        t_min = t_min.max(t);
    }
    Ok(t_min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::{assert_abs_diff_eq, assert_relative_eq};
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, RngSeed};

    fn config() -> Config {
        Config {
            cases: 256,
            rng_algorithm: RngAlgorithm::ChaCha,
            rng_seed: RngSeed::Fixed(0x7261_6a65),
            failure_persistence: None,
            ..Config::default()
        }
    }

    fn vec4() -> impl Strategy<Value = Vector5<f64>> {
        (-2.0..2.0, -2.0..2.0, -2.0..2.0, -0.5..0.5f64)
            .prop_map(|(a, b, c, d)| Vector5::new(a, b, c, d, 0.0))
    }

    fn v(a: f64, b: f64, c: f64, d: f64) -> Vector5<f64> {
        Vector5::new(a, b, c, d, 0.0)
    }

    /// Largest deviation of the analytic derivatives from central differences.
    fn fd_error(tr: &Trajectory) -> f64 {
        let h = 1e-5;
        let (t0, t1) = (tr.start_time(), tr.end_time());
        let mut err: f64 = 0.0;
        for k in 1..200 {
            let t = t0 + (t1 - t0) * k as f64 / 200.0;
            let (sp, s, sm) = (tr.sample(t + h), tr.sample(t), tr.sample(t - h));
            let qd = (sp.q - sm.q) / (2.0 * h);
            let qdd = (sp.qd - sm.qd) / (2.0 * h);
            err = err
                .max((qd - s.qd).abs().max())
                .max((qdd - s.qdd).abs().max());
        }
        err
    }

    #[test]
    fn cubic_is_eq23_26() {
        let (q0, qf, tf) = (v(0.1, 0.2, 0.3, 0.0), v(1.0, -0.5, 1.2, 0.5), 2.5);
        let tr = Trajectory::cubic(0.0, q0, qf, tf).expect("valid");
        assert_eq!(tr.segments.len(), 1);
        for i in 0..4 {
            let d = qf[i] - q0[i];
            let c = tr.segments[0].joints[i].coeffs;
            assert_eq!(c[0], q0[i]); // eq. 23
            assert_eq!(c[1], 0.0); // eq. 24
            assert_relative_eq!(c[2], 3.0 / (tf * tf) * d, max_relative = 1e-15); // eq. 25
            assert_relative_eq!(c[3], -2.0 / (tf * tf * tf) * d, max_relative = 1e-15); // eq. 26
            assert_eq!((c[4], c[5]), (0.0, 0.0));
        }
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn cubic_with_velocity_meets_its_ends(
            q0 in vec4(), v0 in vec4(), qf in vec4(), vf in vec4(), t0 in -5.0..5.0f64, tf in 0.05..5.0f64,
        ) {
            let tr = Trajectory::cubic_with_velocity(t0, q0, v0, qf, vf, tf).expect("valid");
            let s0 = tr.sample(t0);
            let s1 = tr.sample(t0 + tf);
            prop_assert!((s0.q - q0).abs().max() < 1e-12);
            prop_assert!((s0.qd - v0).abs().max() < 1e-12);
            prop_assert!((s1.q - qf).abs().max() < 1e-9);
            prop_assert!((s1.qd - vf).abs().max() < 1e-9);
            prop_assert!(fd_error(&tr) < 1e-4 * (1.0 + 1.0 / (tf * tf * tf)));
            prop_assert_eq!(tr.start_time(), t0);
            prop_assert_eq!(tr.end_time(), t0 + tf);
        }

        #[test]
        fn quintic_meets_its_ends(
            q0 in vec4(), v0 in vec4(), a0 in vec4(), qf in vec4(), vf in vec4(), af in vec4(),
            tf in 0.2..5.0f64,
        ) {
            let tr = Trajectory::quintic(1.0, q0, v0, a0, qf, vf, af, tf).expect("valid");
            let s0 = tr.segments[0].sample_local(0.0);
            let s1 = tr.segments[0].sample_local(tf);
            prop_assert!((s0.q - q0).abs().max() < 1e-12);
            prop_assert!((s0.qd - v0).abs().max() < 1e-12);
            prop_assert!((s0.qdd - a0).abs().max() < 1e-12);
            prop_assert!((s1.q - qf).abs().max() < 1e-9);
            prop_assert!((s1.qd - vf).abs().max() < 1e-8);
            prop_assert!((s1.qdd - af).abs().max() < 1e-7);
            prop_assert!(fd_error(&tr) < 1e-3);
        }

        #[test]
        fn via_points_are_continuous(
            pts in prop::collection::vec(vec4(), 2..7),
            durs in prop::collection::vec(0.3..3.0f64, 6),
            quintic in any::<bool>(),
        ) {
            let durations = &durs[..pts.len() - 1];
            let kind = if quintic { ViaKind::Quintic } else { ViaKind::Cubic };
            let tr = Trajectory::via_points(0.5, &pts, durations, kind).expect("valid");
            prop_assert_eq!(tr.segments.len(), pts.len() - 1);
            // Passes through every point, at rest at both ends.
            for (k, seg) in tr.segments.iter().enumerate() {
                prop_assert!((seg.sample_local(0.0).q - pts[k]).abs().max() < 1e-12);
                prop_assert!((seg.sample_local(seg.duration).q - pts[k + 1]).abs().max() < 1e-9);
            }
            let first = tr.segments[0].sample_local(0.0);
            let last_seg = tr.segments[tr.segments.len() - 1];
            let last = last_seg.sample_local(last_seg.duration);
            prop_assert!(first.qd.abs().max() < 1e-12 && last.qd.abs().max() < 1e-9);
            if quintic {
                prop_assert!(first.qdd.abs().max() < 1e-12 && last.qdd.abs().max() < 1e-8);
            }
            // C2 at every via point (both kinds promise it).
            for w in tr.segments.windows(2) {
                let a = w[0].sample_local(w[0].duration);
                let b = w[1].sample_local(0.0);
                prop_assert!((w[0].end_time() - w[1].t0).abs() < 1e-12);
                prop_assert!((a.q - b.q).abs().max() < 1e-9);
                prop_assert!((a.qd - b.qd).abs().max() < 1e-8, "velocity jump {}", (a.qd - b.qd).abs().max());
                prop_assert!((a.qdd - b.qdd).abs().max() < 1e-7, "acceleration jump {}", (a.qdd - b.qdd).abs().max());
            }
            prop_assert!(fd_error(&tr) < 1e-3);
        }

        #[test]
        fn min_duration_is_tight(q0 in vec4(), qf in vec4(), v0 in vec4(), quintic in any::<bool>()) {
            let kind = if quintic { ViaKind::Quintic } else { ViaKind::Cubic };
            let vmax = [3.0, 3.0, 3.0, 0.6];
            let t = min_duration(&q0, &qf, &v0, &vmax, kind).expect("|v0| < vmax");
            prop_assume!(t > 1e-3);
            let build = |t: f64| match kind {
                ViaKind::Cubic => Trajectory::cubic_with_velocity(0.0, q0, v0, qf, Vector5::zeros(), t),
                ViaKind::Quintic => Trajectory::quintic(0.0, q0, v0, Vector5::zeros(), qf, Vector5::zeros(), Vector5::zeros(), t),
            }.expect("valid");
            let peak = |tr: &Trajectory| -> [f64; 4] {
                let mut p = [0.0f64; 4];
                for k in 0..=4000 {
                    let s = tr.sample(t * 1.02 * k as f64 / 4000.0);
                    for (pj, v) in p.iter_mut().zip(s.qd.iter()) { *pj = pj.max(v.abs()); }
                }
                p
            };
            let at = peak(&build(t));
            for j in 0..4 { prop_assert!(at[j] <= vmax[j] * (1.0 + 1e-9), "joint {j}: {} > {}", at[j], vmax[j]); }
            // 2% faster breaks some bound.
            let faster = peak(&build(0.98 * t));
            prop_assert!((0..4).any(|j| faster[j] > vmax[j]), "{faster:?}");
        }
    }

    #[test]
    fn rest_to_rest_min_duration_closed_form() {
        let q0 = v(0.0, 0.0, 0.0, 0.0);
        let qf = v(1.0, -0.5, 0.2, 0.3);
        let vmax = [2.0, 2.0, 2.0, 0.5];
        let t = min_duration(&q0, &qf, &Vector5::zeros(), &vmax, ViaKind::Cubic).expect("valid");
        // max(1.5 * 1 / 2, 1.5 * 0.3 / 0.5) = 0.9 s, set by the track.
        assert_relative_eq!(t, 0.9, max_relative = 1e-15);
        let t5 = min_duration(&q0, &qf, &Vector5::zeros(), &vmax, ViaKind::Quintic).expect("valid");
        assert_relative_eq!(t5, 1.125, max_relative = 1e-15);
        // The bisection path agrees with the closed form for a vanishing initial speed.
        let tiny = v(1e-300, 0.0, 0.0, 0.0);
        let tb =
            min_duration(&q0, &v(1.0, 0.0, 0.0, 0.0), &tiny, &vmax, ViaKind::Cubic).expect("valid");
        assert_relative_eq!(tb, 0.75, max_relative = 1e-12);
        let tb5 = min_duration(&q0, &v(1.0, 0.0, 0.0, 0.0), &tiny, &vmax, ViaKind::Quintic)
            .expect("valid");
        assert_relative_eq!(tb5, 0.9375, max_relative = 1e-12);
        assert_eq!(
            min_duration(&q0, &q0, &Vector5::zeros(), &vmax, ViaKind::Cubic),
            Ok(0.0)
        );
    }

    #[test]
    fn min_duration_errors() {
        let z = Vector5::zeros();
        let err = min_duration(&z, &z, &v(0.0, 3.0, 0.0, 0.0), &[2.0; 4], ViaKind::Cubic)
            .expect_err("too fast already");
        assert_eq!(
            err,
            TrajectoryError::InitialSpeed {
                joint: "theta2",
                value: 3.0,
                max: 2.0
            }
        );
        assert!(
            err.to_string()
                .contains("theta2: initial speed 3 exceeds its bound 2 (by 1)"),
            "{err}"
        );
        let err =
            min_duration(&z, &z, &z, &[2.0, 0.0, 2.0, 2.0], ViaKind::Cubic).expect_err("bad bound");
        assert!(err.to_string().contains("vmax.theta2 = 0"), "{err}");
        let err = min_duration(
            &v(f64::NAN, 0.0, 0.0, 0.0),
            &z,
            &z,
            &[2.0; 4],
            ViaKind::Cubic,
        )
        .expect_err("NaN");
        assert!(
            matches!(err, TrajectoryError::NonFinite { ref field, .. } if field == "q0.theta1")
        );
        // Unbounded coordinates never limit the duration.
        let t = min_duration(
            &z,
            &v(1.0, 0.0, 0.0, 0.0),
            &z,
            &[f64::INFINITY, 1.0, 1.0, 1.0],
            ViaKind::Cubic,
        );
        assert_eq!(t, Ok(0.0));
    }

    #[test]
    fn constructor_errors_name_the_field() {
        let z = Vector5::zeros();
        let e = Trajectory::cubic(0.0, z, z, 0.0).expect_err("zero duration");
        assert_eq!(
            e,
            TrajectoryError::Duration {
                field: "tf".into(),
                value: 0.0
            }
        );
        assert!(e
            .to_string()
            .contains("tf = 0 s is invalid: a duration must be finite and > 0"));
        let e = Trajectory::cubic(0.0, z, z, f64::NAN).expect_err("NaN duration");
        assert!(matches!(e, TrajectoryError::Duration { .. }));
        let e = Trajectory::cubic(f64::INFINITY, z, z, 1.0).expect_err("t0");
        assert!(matches!(e, TrajectoryError::NonFinite { ref field, .. } if field == "t0"));
        let e = Trajectory::cubic(0.0, z, v(0.0, 0.0, f64::NAN, 0.0), 1.0).expect_err("qf");
        assert!(e.to_string().starts_with("qf.theta3 = NaN"), "{e}");
        let pts = [z, v(1.0, 0.0, 0.0, 0.0), z];
        let e = Trajectory::via_points(0.0, &pts, &[1.0], ViaKind::Cubic).expect_err("lengths");
        assert_eq!(
            e,
            TrajectoryError::LengthMismatch {
                points: 3,
                durations: 1
            }
        );
        assert!(e
            .to_string()
            .contains("3 via points need 2 durations, got 1"));
        let e = Trajectory::via_points(0.0, &pts, &[1.0, -1.0], ViaKind::Quintic)
            .expect_err("negative");
        assert!(e.to_string().contains("durations[1] = -1 s"), "{e}");
        let e = Trajectory::via_points(0.0, &pts[..1], &[], ViaKind::Cubic).expect_err("one point");
        assert_eq!(e, TrajectoryError::TooFewPoints { got: 1 });
        let bad = [z, v(0.0, f64::INFINITY, 0.0, 0.0)];
        let e = Trajectory::via_points(0.0, &bad, &[1.0], ViaKind::Cubic).expect_err("inf");
        assert!(e.to_string().starts_with("points[1].theta2 = inf"), "{e}");
    }

    #[test]
    fn sampling_outside_the_span_holds_at_rest() {
        let (q0, qf) = (v(0.1, 0.2, 0.3, 0.1), v(1.0, 1.0, 1.0, 0.4));
        let tr = Trajectory::cubic(2.0, q0, qf, 3.0).expect("valid");
        for t in [-10.0, 1.999, f64::NAN] {
            let s = tr.sample(t);
            assert_eq!(s.q, q0);
            assert_eq!((s.qd, s.qdd), (Vector5::zeros(), Vector5::zeros()));
        }
        let s = tr.sample(5.0 + 1e-9);
        assert_abs_diff_eq!(s.q, qf, epsilon = 1e-12);
        assert_eq!((s.qd, s.qdd), (Vector5::zeros(), Vector5::zeros()));
        // At the end itself: the polynomial (rest velocity, the cubic's final acceleration).
        let s = tr.sample(5.0);
        assert_abs_diff_eq!(s.qd, Vector5::zeros(), epsilon = 1e-12);
        assert_abs_diff_eq!(s.qdd[0], -6.0 * 0.9 / 9.0, epsilon = 1e-12);
        // Mid-way the cubic is at the half point with peak speed 1.5 delta / T.
        let s = tr.sample(3.5);
        assert_abs_diff_eq!(s.q, 0.5 * (q0 + qf), epsilon = 1e-12);
        assert_abs_diff_eq!(s.qd, (qf - q0) * 1.5 / 3.0, epsilon = 1e-12);
        let empty = Trajectory { segments: vec![] };
        assert_eq!(empty.sample(1.0).q, Vector5::zeros());
        assert_eq!((empty.start_time(), empty.end_time()), (0.0, 0.0));
    }

    #[test]
    fn via_points_pick_the_right_segment() {
        let pts = [
            v(0.0, 0.0, 0.0, 0.0),
            v(1.0, 0.5, 0.2, 0.1),
            v(0.5, 1.0, 0.4, 0.3),
        ];
        let tr = Trajectory::via_points(1.0, &pts, &[2.0, 1.0], ViaKind::Cubic).expect("valid");
        assert_eq!(tr.start_time(), 1.0);
        assert_eq!(tr.end_time(), 4.0);
        assert_abs_diff_eq!(tr.sample(3.0).q, pts[1], epsilon = 1e-12);
        assert_abs_diff_eq!(tr.sample(4.0).q, pts[2], epsilon = 1e-12);
        // Theta1 turns back at the via point: the quintic heuristic stops there.
        let q5 = Trajectory::via_points(1.0, &pts, &[2.0, 1.0], ViaKind::Quintic).expect("valid");
        assert_abs_diff_eq!(q5.sample(3.0).qd[0], 0.0, epsilon = 1e-12);
        // Theta2 keeps going: mean of the slopes (0.25 and 0.5 rad/s).
        assert_abs_diff_eq!(q5.sample(3.0).qd[1], 0.375, epsilon = 1e-12);
        // The cubic spline's via velocity solves the continuity equation: for theta1,
        // 1 v0 + 2 (2 + 1) v1 + 2 v2 = 3 (2/1 (0.5 - 1) + 1/2 (1 - 0)) with v0 = v2 = 0.
        assert_abs_diff_eq!(
            tr.sample(3.0).qd[0],
            3.0 * (-1.0 + 0.5) / 6.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn spline_is_the_single_cubic_for_two_points() {
        let (a, b) = (v(0.0, 1.0, 2.0, 0.0), v(1.0, 0.0, 1.0, 0.5));
        let via = Trajectory::via_points(0.0, &[a, b], &[2.0], ViaKind::Cubic).expect("valid");
        let one = Trajectory::cubic(0.0, a, b, 2.0).expect("valid");
        assert_eq!(via, one);
    }
}
