//! RK4 and the physical end stops for the chain's state `(q, q')`, `q = [theta1, theta2,
//! theta3, s, z_b]`: [`crate::integrator`] extended to the track's arc length and the rail.
//! On the straight track (no rail) these call [`crate::integrator`] and agree with it bit
//! for bit. Slot 4 stays 0 at 4 DOF.

use super::dynamics::forward_dynamics;
use super::{Chain, Z_B};
use crate::dynamics::DynamicsError;
use crate::integrator::{self as i4, EndStops, State};
use nalgebra::{Vector4, Vector5};

/// Position and velocity of the chain's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainState {
    /// q (rad, rad, rad, m, m).
    pub q: Vector5<f64>,
    /// q' (rad/s, rad/s, rad/s, m/s, m/s).
    pub qd: Vector5<f64>,
}

impl ChainState {
    /// At rest at `q`.
    pub fn at_rest(q: Vector5<f64>) -> Self {
        Self {
            q,
            qd: Vector5::zeros(),
        }
    }
    fn four(&self) -> State {
        State {
            q: Vector4::new(self.q[0], self.q[1], self.q[2], self.q[3]),
            qd: Vector4::new(self.qd[0], self.qd[1], self.qd[2], self.qd[3]),
        }
    }
    fn from_four(s: &State) -> Self {
        Self {
            q: Vector5::new(s.q[0], s.q[1], s.q[2], s.q[3], 0.0),
            qd: Vector5::new(s.qd[0], s.qd[1], s.qd[2], s.qd[3], 0.0),
        }
    }
}

/// Stiffness and damping of the end stops per coordinate, `q` order: the 4-DOF model's
/// [`EndStops`] for the first four (the track's at both ends of `s`), the rail's last.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainEndStops {
    /// Spring rate beyond a limit (N·m/rad, N/m).
    pub stiffness: [f64; 5],
    /// Damping while beyond a limit (N·m·s/rad, N·s/m).
    pub damping: [f64; 5],
}

impl Default for ChainEndStops {
    /// The 4-DOF model's stops; the rail's as the track's (5e5 N/m, 700 N·s/m): the slider
    /// carries the whole arm (about 1 kg at least), so its fastest stop mode stays below 1000 rad/s.
    fn default() -> Self {
        let d = EndStops::default();
        Self {
            stiffness: [
                d.stiffness[0],
                d.stiffness[1],
                d.stiffness[2],
                d.stiffness[3],
                5.0e5,
            ],
            damping: [
                d.damping[0],
                d.damping[1],
                d.damping[2],
                d.damping[3],
                700.0,
            ],
        }
    }
}

impl ChainEndStops {
    fn four(&self) -> EndStops {
        EndStops {
            stiffness: [
                self.stiffness[0],
                self.stiffness[1],
                self.stiffness[2],
                self.stiffness[3],
            ],
            damping: [
                self.damping[0],
                self.damping[1],
                self.damping[2],
                self.damping[3],
            ],
        }
    }
}

/// One classic RK4 step of `(q, q')' = (q', f(q, q'))` ([`i4::rk4_n`], the 4-DOF step's
/// own arithmetic).
#[inline]
pub fn rk4<E>(
    s: &ChainState,
    dt: f64,
    mut f: impl FnMut(&ChainState) -> Result<Vector5<f64>, E>,
) -> Result<ChainState, E> {
    let (q, qd) = i4::rk4_n(&s.q, &s.qd, dt, |q, qd| f(&ChainState { q: *q, qd: *qd }))?;
    Ok(ChainState { q, qd })
}

/// One RK4 step of the free dynamics with `tau` held (no end stops).
#[inline]
pub fn rk4_step(
    c: &Chain,
    s: &ChainState,
    tau: &Vector5<f64>,
    dt: f64,
) -> Result<ChainState, DynamicsError> {
    if c.is_straight() {
        let t = Vector4::new(tau[0], tau[1], tau[2], tau[3]);
        return i4::rk4_step(c.model(), &s.four(), &t, dt).map(|x| ChainState::from_four(&x));
    }
    i4::check_dt(dt)?;
    rk4(s, dt, |x| forward_dynamics(c, &x.q, &x.qd, tau))
}

/// End-stop forces at `s` (the 4-DOF model's one-sided spring-dampers,
/// [`i4::end_stop_forces`], over [`Chain::position_limits`]; none on slot 4 at 4 DOF).
#[inline]
pub fn end_stop_forces(c: &Chain, stops: &ChainEndStops, s: &ChainState) -> Vector5<f64> {
    let lim = c.position_limits();
    let mut f = Vector5::zeros();
    for i in 0..c.dof() {
        f[i] = i4::end_stop_force(
            s.q[i],
            s.qd[i],
            lim[i],
            stops.stiffness[i],
            stops.damping[i],
        );
    }
    f
}

/// The plant's step: `substeps` RK4 steps of `dt / substeps` under `tau + end stops`
/// (`substeps = 0` is 1).
pub fn plant_step(
    c: &Chain,
    stops: &ChainEndStops,
    s: &ChainState,
    tau: &Vector5<f64>,
    dt: f64,
    substeps: u32,
) -> Result<ChainState, DynamicsError> {
    if c.is_straight() {
        let t = Vector4::new(tau[0], tau[1], tau[2], tau[3]);
        return i4::plant_step(c.model(), &stops.four(), &s.four(), &t, dt, substeps)
            .map(|x| ChainState::from_four(&x));
    }
    let mut x = *s;
    if c.rail().is_none() {
        x.q[Z_B] = 0.0;
        x.qd[Z_B] = 0.0;
    }
    i4::substepped(&x, dt, substeps, |x, h| {
        rk4(x, h, |y| {
            forward_dynamics(c, &y.q, &y.qd, &(tau + end_stop_forces(c, stops, y)))
        })
    })
}
