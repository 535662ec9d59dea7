//! An independent formulation of the dynamics for cross-checking [`crate::dynamics`]: the
//! recursive Newton-Euler algorithm (Craig, ch. 6) written from the DH table and the bodies as
//! given (mass, centre of mass, inertia about the centre of mass; the payload as its own body on
//! frame 4). It uses neither the lumped parameters nor the generated code, and builds its own
//! link transforms, so the two formulations share nothing but the [`Model`]. Not fast: it
//! allocates nothing but recomputes everything, and the mass matrix takes four passes.

use crate::dynamics::Energy;
use crate::model::{Model, RigidBody, NDOF, THETA1, THETA2, THETA3, Y_B};
use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3, Vector4};

/// How a link moves relative to its parent.
#[derive(Debug, Clone, Copy)]
enum Joint {
    /// Revolute about the child's z axis; the index of its coordinate in Theta.
    Revolute(usize),
    /// Prismatic along the given child-frame axis; the index of its coordinate in Theta.
    Prismatic(usize, Vector3<f64>),
    /// Rigidly attached.
    Fixed,
}

/// One link of the chain: the transform from its parent and the body it carries.
#[derive(Debug, Clone, Copy)]
struct Link {
    /// Orientation of this frame in the parent frame.
    rot: Matrix3<f64>,
    /// Origin of this frame in the parent frame.
    origin: Vector3<f64>,
    joint: Joint,
    body: Option<RigidBody>,
}

/// Craig's modified DH transform `Rx(alpha) Dx(a) Rz(theta) Dz(d)` as (rotation, origin).
fn dh(alpha: f64, a: f64, theta: f64, d: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
    let rot = (rx * rz).into_inner();
    // Dz(d) happens after the rotations: the origin moves d along the new z axis.
    let origin = Vector3::new(a, 0.0, 0.0) + rot * Vector3::new(0.0, 0.0, d);
    (rot, origin)
}

/// The chain in physical order: carriage (B), turntable (1), upper arm (2), forearm (3),
/// tool point (4, carrying the payload if any).
fn chain(m: &Model, q: &Vector4<f64>) -> [Link; 5] {
    let g = m.geometry();
    let b = m.bodies();
    let half_pi = std::f64::consts::FRAC_PI_2;
    let (r1, o1) = dh(0.0, 0.0, q[THETA1], g.d1);
    let (r2, o2) = dh(half_pi, 0.0, q[THETA2], 0.0);
    let (r3, o3) = dh(0.0, g.a2, q[THETA3], 0.0);
    let (r4, o4) = dh(0.0, g.a3, 0.0, 0.0);
    [
        Link {
            rot: Matrix3::identity(),
            origin: Vector3::new(0.0, q[Y_B], 0.0),
            joint: Joint::Prismatic(Y_B, Vector3::y()),
            body: Some(b.carriage),
        },
        Link {
            rot: r1,
            origin: o1,
            joint: Joint::Revolute(THETA1),
            body: Some(b.turntable),
        },
        Link {
            rot: r2,
            origin: o2,
            joint: Joint::Revolute(THETA2),
            body: Some(b.upper_arm),
        },
        Link {
            rot: r3,
            origin: o3,
            joint: Joint::Revolute(THETA3),
            body: Some(b.forearm),
        },
        Link {
            rot: r4,
            origin: o4,
            joint: Joint::Fixed,
            body: b.payload,
        },
    ]
}

/// Newton-Euler with an arbitrary base acceleration `-gravity` (frame 0).
fn newton_euler(
    m: &Model,
    q: &Vector4<f64>,
    qd: &Vector4<f64>,
    qdd: &Vector4<f64>,
    gravity: &Vector3<f64>,
) -> Vector4<f64> {
    let links = chain(m, q);
    // Outward: angular velocity/acceleration and linear acceleration of each frame origin, in
    // that frame's axes; then the net force and moment on each body about its COM.
    let mut w = Vector3::zeros();
    let mut wd = Vector3::zeros();
    let mut vd = -gravity; // gravity as a fictitious upward acceleration of the base
    let mut force = [Vector3::zeros(); 5];
    let mut moment = [Vector3::zeros(); 5];
    for (i, l) in links.iter().enumerate() {
        let rt = l.rot.transpose();
        // Acceleration of this origin expressed in the parent frame, then rotated in.
        let vd_parent = vd + wd.cross(&l.origin) + w.cross(&w.cross(&l.origin));
        let (w_new, wd_new, vd_new) = match l.joint {
            Joint::Revolute(k) => {
                let z = Vector3::z();
                let w_in = rt * w;
                (
                    w_in + z * qd[k],
                    rt * wd + w_in.cross(&(z * qd[k])) + z * qdd[k],
                    rt * vd_parent,
                )
            }
            Joint::Prismatic(k, axis) => {
                let w_in = rt * w;
                (
                    w_in,
                    rt * wd,
                    rt * vd_parent + w_in.cross(&(axis * qd[k])) * 2.0 + axis * qdd[k],
                )
            }
            Joint::Fixed => (rt * w, rt * wd, rt * vd_parent),
        };
        w = w_new;
        wd = wd_new;
        vd = vd_new;
        if let Some(b) = &l.body {
            let c = b.com_vector();
            let ic = b.inertia_matrix();
            let vdc = wd.cross(&c) + w.cross(&w.cross(&c)) + vd;
            force[i] = vdc * b.mass;
            moment[i] = ic * wd + w.cross(&(ic * w));
        }
    }
    // Inward: the force and moment each link's joint transmits, and their joint components.
    let mut tau = Vector4::zeros();
    let mut f_child = Vector3::zeros();
    let mut n_child = Vector3::zeros();
    for i in (0..links.len()).rev() {
        let l = &links[i];
        let com = l
            .body
            .map(|b| b.com_vector())
            .unwrap_or_else(Vector3::zeros);
        // The child's transform (rotation and origin in this frame), if any.
        let (f, n) = match links.get(i + 1) {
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
            Joint::Revolute(k) => tau[k] = n.z,
            Joint::Prismatic(k, axis) => tau[k] = f.dot(&axis),
            Joint::Fixed => {}
        }
        f_child = f;
        n_child = n;
    }
    tau
}

/// Inverse dynamics `tau = M qdd + V + G` by recursive Newton-Euler.
pub fn inverse_dynamics(
    m: &Model,
    q: &Vector4<f64>,
    qd: &Vector4<f64>,
    qdd: &Vector4<f64>,
) -> Vector4<f64> {
    newton_euler(m, q, qd, qdd, m.gravity())
}

/// Mass matrix by unit-acceleration columns: `M e_j = RNEA(q, 0, e_j)` without gravity.
pub fn mass_matrix(m: &Model, q: &Vector4<f64>) -> Matrix4<f64> {
    let mut out = Matrix4::zeros();
    for j in 0..NDOF {
        let mut e = Vector4::zeros();
        e[j] = 1.0;
        let col = newton_euler(m, q, &Vector4::zeros(), &e, &Vector3::zeros());
        out.set_column(j, &col);
    }
    out
}

/// Gravity terms `G(q) = RNEA(q, 0, 0)`.
pub fn gravity_terms(m: &Model, q: &Vector4<f64>) -> Vector4<f64> {
    newton_euler(m, q, &Vector4::zeros(), &Vector4::zeros(), m.gravity())
}

/// Velocity terms `V(q, qd) = RNEA(q, qd, 0)` without gravity.
pub fn velocity_terms(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Vector4<f64> {
    newton_euler(m, q, qd, &Vector4::zeros(), &Vector3::zeros())
}

/// Kinetic and potential energy summed over the bodies as given (COM velocities and
/// positions from the same link transforms), with the potential reference of
/// [`Energy::potential`]: `U = -g^T sum_i m_i p_ci`.
pub fn energy(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Energy {
    let links = chain(m, q);
    let mut rot = Matrix3::identity(); // frame i in frame 0
    let mut pos = Vector3::zeros(); // origin i in frame 0
    let mut w = Vector3::zeros(); // frame 0 axes
    let mut v = Vector3::zeros(); // origin velocity, frame 0 axes
    let (mut kinetic, mut potential) = (0.0, 0.0);
    for l in &links {
        let offset = rot * l.origin;
        v += w.cross(&offset);
        pos += offset;
        rot *= l.rot;
        match l.joint {
            Joint::Revolute(k) => w += rot * Vector3::z() * qd[k],
            Joint::Prismatic(k, axis) => v += rot * axis * qd[k],
            Joint::Fixed => {}
        }
        if let Some(b) = &l.body {
            let c = rot * b.com_vector();
            let vc = v + w.cross(&c);
            let w_body = rot.transpose() * w;
            kinetic +=
                0.5 * b.mass * vc.dot(&vc) + 0.5 * w_body.dot(&(b.inertia_matrix() * w_body));
            potential -= b.mass * m.gravity().dot(&(pos + c));
        }
    }
    Energy { kinetic, potential }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn link_transforms_reproduce_the_tool_position_of_eq_3() {
        let m = Model::default();
        let g = *m.geometry();
        let q = Vector4::new(0.4, 0.7, -0.3, 0.2);
        let links = chain(&m, &q);
        let (mut rot, mut pos) = (Matrix3::identity(), Vector3::zeros());
        for l in &links {
            pos += rot * l.origin;
            rot *= l.rot;
        }
        let (c1, s1) = (q[0].cos(), q[0].sin());
        let r = g.a2 * q[1].cos() + g.a3 * (q[1] + q[2]).cos();
        let expect = Vector3::new(
            c1 * r,
            s1 * r + q[3],
            g.a2 * q[1].sin() + g.a3 * (q[1] + q[2]).sin() + g.d1,
        );
        assert_relative_eq!(pos, expect, epsilon = 1e-14);
        // Tool orientation of eq. 3: third column (s1, -c1, 0).
        assert_relative_eq!(
            rot.column(2).into_owned(),
            Vector3::new(s1, -c1, 0.0),
            epsilon = 1e-14
        );
    }

    #[test]
    fn static_track_force_is_zero_with_vertical_gravity_and_weight_when_tilted() {
        let m = Model::default();
        let q = Vector4::new(0.4, 0.7, 0.3, 0.2);
        assert_relative_eq!(gravity_terms(&m, &q)[Y_B], 0.0, epsilon = 1e-12);
        let mut p = *m.params();
        p.gravity = [0.0, -1.0, -9.81];
        let tilted = Model::new(p).expect("valid");
        assert_relative_eq!(
            gravity_terms(&tilted, &q)[Y_B],
            tilted.total_mass(),
            epsilon = 1e-12
        );
    }
}
