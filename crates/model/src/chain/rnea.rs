//! An independent recursive Newton-Euler (Craig ch. 6) of the chain, for cross-checking
//! [`super::dynamics`]: the bodies as given (mass, centre of mass, inertia about it; the payload
//! on frame 4), its own DH transforms, and the track as a *curved joint* whose frame depends on
//! `s`: frame C at `P(s)` with axes `Rz(phi(s))`, moving with `omega = kappa s' z0`,
//! `omega' = kappa s'' z0` and origin acceleration `t s'' + kappa s'² n`. Its generalised force is
//! the power-conjugate of that motion, `F_s = f · t + n_z kappa` (force and moment transmitted to
//! the carriage, about C's origin). The rail is a prismatic joint along z_C. Shares nothing with
//! the closed form but the [`Chain`]'s parameters and track geometry. Not fast.

use super::{Chain, S, Z_B};
use crate::dynamics::Energy;
use crate::model::RigidBody;
use nalgebra::{Matrix3, Rotation3, Vector3, Vector5};

use super::dynamics::Matrix5;

#[derive(Debug, Clone, Copy)]
enum Joint {
    /// The curved track (first link only): motion given by the track at `s`.
    Track,
    Revolute(usize),
    Prismatic(usize),
    Fixed,
}

#[derive(Debug, Clone, Copy)]
struct Link {
    rot: Matrix3<f64>,
    origin: Vector3<f64>,
    joint: Joint,
    body: Option<RigidBody>,
}

fn dh(alpha: f64, a: f64, theta: f64, d: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
    let rot = (rx * rz).into_inner();
    (
        rot,
        Vector3::new(a, 0.0, 0.0) + rot * Vector3::new(0.0, 0.0, d),
    )
}

/// Links in order: carriage (C), slider (B, with a rail), turntable (1), upper arm (2),
/// forearm (3), tool point (4, payload). Returns the links and how many there are.
fn chain(c: &Chain, q: &Vector5<f64>) -> ([Link; 6], usize) {
    let m = c.model();
    let g = m.geometry();
    let b = m.bodies();
    let tp = c.track().at(q[S]);
    let phi = tp.sin_phi.atan2(tp.cos_phi);
    let carriage = Link {
        rot: Rotation3::from_axis_angle(&Vector3::z_axis(), phi).into_inner(),
        origin: Vector3::new(tp.p.x, tp.p.y, 0.0),
        joint: Joint::Track,
        body: Some(b.carriage),
    };
    let (r1, o1) = dh(0.0, 0.0, q[0], g.d1);
    let (r2, o2) = dh(std::f64::consts::FRAC_PI_2, 0.0, q[1], 0.0);
    let (r3, o3) = dh(0.0, g.a2, q[2], 0.0);
    let (r4, o4) = dh(0.0, g.a3, 0.0, 0.0);
    let arm = [
        Link {
            rot: r1,
            origin: o1,
            joint: Joint::Revolute(0),
            body: Some(b.turntable),
        },
        Link {
            rot: r2,
            origin: o2,
            joint: Joint::Revolute(1),
            body: Some(b.upper_arm),
        },
        Link {
            rot: r3,
            origin: o3,
            joint: Joint::Revolute(2),
            body: Some(b.forearm),
        },
        Link {
            rot: r4,
            origin: o4,
            joint: Joint::Fixed,
            body: b.payload,
        },
    ];
    match c.rail() {
        Some(rail) => (
            [
                carriage,
                Link {
                    rot: Matrix3::identity(),
                    origin: Vector3::new(0.0, 0.0, q[Z_B]),
                    joint: Joint::Prismatic(Z_B),
                    body: Some(rail.slider),
                },
                arm[0],
                arm[1],
                arm[2],
                arm[3],
            ],
            6,
        ),
        None => ([carriage, arm[0], arm[1], arm[2], arm[3], arm[3]], 5),
    }
}

fn newton_euler(
    c: &Chain,
    q: &Vector5<f64>,
    qd: &Vector5<f64>,
    qdd: &Vector5<f64>,
    gravity: &Vector3<f64>,
) -> Vector5<f64> {
    let (links, n) = chain(c, q);
    let links = &links[..n];
    let tp = c.track().at(q[S]);
    let t0 = Vector3::new(tp.tangent().x, tp.tangent().y, 0.0);
    let n0 = Vector3::z().cross(&t0);
    let kappa = tp.kappa;
    let mut w = Vector3::zeros();
    let mut wd = Vector3::zeros();
    let mut vd = -gravity;
    let mut force = [Vector3::zeros(); 6];
    let mut moment = [Vector3::zeros(); 6];
    for (i, l) in links.iter().enumerate() {
        let rt = l.rot.transpose();
        let vd_parent = vd + wd.cross(&l.origin) + w.cross(&w.cross(&l.origin));
        let z = Vector3::z();
        let (w_new, wd_new, vd_new) = match l.joint {
            Joint::Track => {
                // The parent is frame 0 (inertial): the carriage's motion is the track's.
                let a = vd + t0 * qdd[S] + n0 * (kappa * qd[S] * qd[S]);
                (z * (kappa * qd[S]), z * (kappa * qdd[S]), rt * a)
            }
            Joint::Revolute(k) => {
                let w_in = rt * w;
                (
                    w_in + z * qd[k],
                    rt * wd + w_in.cross(&(z * qd[k])) + z * qdd[k],
                    rt * vd_parent,
                )
            }
            Joint::Prismatic(k) => {
                let w_in = rt * w;
                (
                    w_in,
                    rt * wd,
                    rt * vd_parent + w_in.cross(&(z * qd[k])) * 2.0 + z * qdd[k],
                )
            }
            Joint::Fixed => (rt * w, rt * wd, rt * vd_parent),
        };
        w = w_new;
        wd = wd_new;
        vd = vd_new;
        if let Some(b) = &l.body {
            let cm = b.com_vector();
            let ic = b.inertia_matrix();
            force[i] = (wd.cross(&cm) + w.cross(&w.cross(&cm)) + vd) * b.mass;
            moment[i] = ic * wd + w.cross(&(ic * w));
        }
    }
    let mut tau = Vector5::zeros();
    let mut f_child = Vector3::zeros();
    let mut n_child = Vector3::zeros();
    for i in (0..n).rev() {
        let l = &links[i];
        let com = l
            .body
            .map(|b| b.com_vector())
            .unwrap_or_else(Vector3::zeros);
        let (f, nn) = match links.get(i + 1) {
            Some(child) => {
                let f_in = child.rot * f_child;
                (
                    f_in + force[i],
                    moment[i]
                        + child.rot * n_child
                        + com.cross(&force[i])
                        + child.origin.cross(&f_in),
                )
            }
            None => (force[i], moment[i] + com.cross(&force[i])),
        };
        match l.joint {
            Joint::Track => {
                // Tangent in carriage axes, and the carriage's rotation rate per unit s'.
                let t_c = l.rot.transpose() * t0;
                tau[S] = f.dot(&t_c) + nn.z * kappa;
            }
            Joint::Revolute(k) => tau[k] = nn.z,
            Joint::Prismatic(k) => tau[k] = f.z,
            Joint::Fixed => {}
        }
        f_child = f;
        n_child = nn;
    }
    tau
}

/// Inverse dynamics `tau = M q'' + V + G` by Newton-Euler.
pub fn inverse_dynamics(
    c: &Chain,
    q: &Vector5<f64>,
    qd: &Vector5<f64>,
    qdd: &Vector5<f64>,
) -> Vector5<f64> {
    newton_euler(c, q, qd, qdd, c.model().gravity())
}

/// Mass matrix by unit-acceleration columns (row and column 4 zero at 4 DOF).
pub fn mass_matrix(c: &Chain, q: &Vector5<f64>) -> Matrix5 {
    let mut out = Matrix5::zeros();
    for j in 0..c.dof() {
        let mut e = Vector5::zeros();
        e[j] = 1.0;
        out.set_column(
            j,
            &newton_euler(c, q, &Vector5::zeros(), &e, &Vector3::zeros()),
        );
    }
    out
}

/// Gravity terms `G(q) = RNEA(q, 0, 0)`.
pub fn gravity_terms(c: &Chain, q: &Vector5<f64>) -> Vector5<f64> {
    newton_euler(
        c,
        q,
        &Vector5::zeros(),
        &Vector5::zeros(),
        c.model().gravity(),
    )
}

/// Velocity terms `V(q, q') = RNEA(q, q', 0)` without gravity.
pub fn velocity_terms(c: &Chain, q: &Vector5<f64>, qd: &Vector5<f64>) -> Vector5<f64> {
    newton_euler(c, q, qd, &Vector5::zeros(), &Vector3::zeros())
}

/// Kinetic and potential energy body by body (COM velocities from the link transforms and the
/// track's motion), potential `-gᵀ sum m_i p_ci`.
pub fn energy(c: &Chain, q: &Vector5<f64>, qd: &Vector5<f64>) -> Energy {
    let (links, n) = chain(c, q);
    let tp = c.track().at(q[S]);
    let t0 = Vector3::new(tp.tangent().x, tp.tangent().y, 0.0);
    let mut rot = Matrix3::identity();
    let mut pos = Vector3::zeros();
    let mut w = Vector3::zeros();
    let mut v = Vector3::zeros();
    let (mut kinetic, mut potential) = (0.0, 0.0);
    for l in &links[..n] {
        let offset = rot * l.origin;
        v += w.cross(&offset);
        pos += offset;
        rot *= l.rot;
        match l.joint {
            Joint::Track => {
                v += t0 * qd[S];
                w += Vector3::z() * (tp.kappa * qd[S]);
            }
            Joint::Revolute(k) => w += rot * Vector3::z() * qd[k],
            Joint::Prismatic(k) => v += rot * Vector3::z() * qd[k],
            Joint::Fixed => {}
        }
        if let Some(b) = &l.body {
            let cm = rot * b.com_vector();
            let vc = v + w.cross(&cm);
            let wb = rot.transpose() * w;
            kinetic += 0.5 * b.mass * vc.dot(&vc) + 0.5 * wb.dot(&(b.inertia_matrix() * wb));
            potential -= b.mass * c.model().gravity().dot(&(pos + cm));
        }
    }
    Energy { kinetic, potential }
}
