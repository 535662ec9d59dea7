//! Time integration: the classic fourth-order Runge-Kutta step of
//! `(Theta, Theta')' = (Theta', Theta'')`, and the plant's physical end stops.
//!
//! The plant ODE integrated by [`plant_step`] is
//!
//! ```text
//! Theta''  = M(Theta)⁻¹ (tau + f_stop(Theta, Theta') - V(Theta, Theta') - G(Theta))
//! ```
//!
//! with `tau` held constant over the step and `f_stop` the one-sided end-stop forces of
//! [`end_stop_forces`] (a Kelvin-Voigt spring-damper per coordinate that acts only beyond a limit
//! and never pulls). See `docs/dynamics.md`.

use crate::dynamics::{forward_dynamics, DynamicsError};
use crate::model::{Model, Range, NDOF};
use nalgebra::{SVector, Vector4};

/// Position and velocity of the generalised coordinates `Theta = [theta1, theta2, theta3, y_b]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Theta (rad, rad, rad, m).
    pub q: Vector4<f64>,
    /// Theta' (rad/s, rad/s, rad/s, m/s).
    pub qd: Vector4<f64>,
}

impl State {
    /// A state at rest at `q`.
    pub fn at_rest(q: Vector4<f64>) -> Self {
        Self {
            q,
            qd: Vector4::zeros(),
        }
    }
}

/// One classic RK4 step of size `dt` of `(q, qd)' = (qd, f(q, qd))`. An error of `f` at any
/// stage aborts the step.
#[inline]
pub fn rk4<E>(
    s: &State,
    dt: f64,
    mut f: impl FnMut(&State) -> Result<Vector4<f64>, E>,
) -> Result<State, E> {
    let (q, qd) = rk4_n(&s.q, &s.qd, dt, |q, qd| f(&State { q: *q, qd: *qd }))?;
    Ok(State { q, qd })
}

/// [`rk4`] for any number of coordinates (the chain's 5 uses it too): the same operations in
/// the same order, so the 4-coordinate step is bit for bit the one it always was.
#[inline]
pub fn rk4_n<const N: usize, E>(
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    dt: f64,
    mut f: impl FnMut(&SVector<f64, N>, &SVector<f64, N>) -> Result<SVector<f64, N>, E>,
) -> Result<(SVector<f64, N>, SVector<f64, N>), E> {
    let h2 = 0.5 * dt;
    let a1 = f(q, qd)?;
    let (q2, qd2) = (q + qd * h2, qd + a1 * h2);
    let a2 = f(&q2, &qd2)?;
    let (q3, qd3) = (q + qd2 * h2, qd + a2 * h2);
    let a3 = f(&q3, &qd3)?;
    let (q4, qd4) = (q + qd3 * dt, qd + a3 * dt);
    let a4 = f(&q4, &qd4)?;
    let h6 = dt / 6.0;
    Ok((
        q + (qd + (qd2 + qd3) * 2.0 + qd4) * h6,
        qd + (a1 + (a2 + a3) * 2.0 + a4) * h6,
    ))
}

/// One RK4 step of the free dynamics with `tau` held over the step (no end stops).
#[inline]
pub fn rk4_step(m: &Model, s: &State, tau: &Vector4<f64>, dt: f64) -> Result<State, DynamicsError> {
    check_dt(dt)?;
    rk4(s, dt, |x| forward_dynamics(m, &x.q, &x.qd, tau))
}

pub(crate) fn check_dt(dt: f64) -> Result<(), DynamicsError> {
    if dt.is_finite() {
        Ok(())
    } else {
        Err(DynamicsError::NonFinite {
            field: "dt",
            index: 0,
            value: dt,
        })
    }
}

/// Stiffness and damping of the physical end stops at the limits of [`Model::limits`], per
/// coordinate in Theta order: N·m/rad and N·m·s/rad for the joints, N/m and N·s/m for the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndStops {
    /// Spring rate beyond a limit.
    pub stiffness: [f64; NDOF],
    /// Damping rate while beyond a limit.
    pub damping: [f64; NDOF],
}

impl Default for EndStops {
    /// Stops sized for the default model (`docs/dynamics.md`, "End stops"). The stiffness puts
    /// the fastest stop mode at about 1000 rad/s: `k_i = (1000 rad/s)² · m_i`, rounded down, with
    /// `m_i = 1/(M⁻¹)_ii` the lightest effective inertia of coordinate i over the default model's
    /// limits (1.1e-3, 1.4e-3, 2.0e-4 kg·m²; 0.98 kg). The actuator bounds (5, 10, 5 N·m; 50 N)
    /// then push 5, 10, 25 mrad and 0.1 mm past a stop. The damping is a damping ratio of 0.5 at
    /// that inertia (`c_i = sqrt(k_i m_i)`; lower with a payload). With `|λ| h ≤ 1000 rad/s · h`,
    /// RK4 is stable at dt = 1 ms even without substeps (|λ h| ≤ 1 < 2.6), and with
    /// `plant_step(.., dt = 1 ms, substeps >= 4)` (|λ h| ≤ 0.25) a contact's peak penetration is
    /// within 1 % of a 64-substep reference (both tested). A much lighter model needs more
    /// substeps or softer stops.
    fn default() -> Self {
        Self {
            stiffness: [1000.0, 1000.0, 200.0, 5.0e5],
            damping: [1.0, 1.2, 0.2, 700.0],
        }
    }
}

/// Generalised forces of the end stops at state `s`: for a coordinate `q` beyond its upper limit
/// `max` by `delta = q - max > 0`, `f = -max(0, k delta + c q')`; beyond its lower limit `min` by
/// `delta = min - q > 0`, `f = max(0, k delta - c q')`; zero inside `[min, max]`. The clamp
/// keeps the damper from pulling the coordinate outward while it leaves the stop, so a stop only
/// ever pushes back into the range. Infinite limits never engage.
#[inline]
pub fn end_stop_forces(m: &Model, stops: &EndStops, s: &State) -> Vector4<f64> {
    let lim = &m.limits().position;
    Vector4::from_fn(|i, _| {
        end_stop_force(
            s.q[i],
            s.qd[i],
            lim[i],
            stops.stiffness[i],
            stops.damping[i],
        )
    })
}

/// The end-stop force on one coordinate at position `q`, velocity `qd` with limits `lim`,
/// stiffness `k` and damping `c` ([`end_stop_forces`]); the one rule of every model's stops.
#[inline]
pub(crate) fn end_stop_force(q: f64, qd: f64, lim: Range, k: f64, c: f64) -> f64 {
    if q > lim.max {
        -(k * (q - lim.max) + c * qd).max(0.0)
    } else if q < lim.min {
        (k * (lim.min - q) - c * qd).max(0.0)
    } else {
        0.0
    }
}

/// `substeps` steps of `step` over `dt / substeps` each (`substeps = 0` is 1), after checking
/// `dt`: the plant step's time grid for every model.
pub(crate) fn substepped<S: Copy>(
    s: &S,
    dt: f64,
    substeps: u32,
    mut step: impl FnMut(&S, f64) -> Result<S, DynamicsError>,
) -> Result<S, DynamicsError> {
    check_dt(dt)?;
    let n = substeps.max(1);
    let h = dt / f64::from(n);
    let mut x = *s;
    for _ in 0..n {
        x = step(&x, h)?;
    }
    Ok(x)
}

/// The plant's step: `substeps` RK4 steps of `dt / substeps` of the plant ODE (module docs),
/// i.e. forward dynamics under `tau + end_stop_forces(state)` evaluated at every RK4 stage.
/// `substeps = 0` is taken as 1.
pub fn plant_step(
    m: &Model,
    stops: &EndStops,
    s: &State,
    tau: &Vector4<f64>,
    dt: f64,
    substeps: u32,
) -> Result<State, DynamicsError> {
    substepped(s, dt, substeps, |x, h| {
        rk4(x, h, |y| {
            forward_dynamics(m, &y.q, &y.qd, &(tau + end_stop_forces(m, stops, y)))
        })
    })
}
