//! The control law: computed-torque control around the planned reference.
//!
//! ```text
//! ff   = M(q_ref) qdd_ref + V(q_ref, qd_ref) + G(q_ref)                 (eq. 31 along the path)
//! a    = qdd_ref + Kp (q_ref - q) + Kd (qd_ref - qd)
//! tau  = M(q) a + V(q, qd) + G(q)
//! feedback = tau - ff
//! ```
//!
//! `tau` is evaluated as `inverse_dynamics(q, qd, a)`, which is `M(q) a + V(q, qd) + G(q)` by
//! definition; so on the reference (`q = q_ref`, `qd = qd_ref`) `a == qdd_ref` and
//! `tau == ff` bit for bit, `feedback == 0` exactly. With an exact model the closed loop obeys
//! `e'' + Kd e' + Kp e = 0` for `e = q_ref - q` on every coordinate independently: with the
//! defaults `Kp = 900 s⁻², Kd = 60 s⁻¹` a critically damped response at 30 rad/s. The gains
//! are accelerations per unit error, so the same values serve the joints (rad) and the track
//! (m). The torque is not clamped to the effort limits: the service warns, the plant decides.
//!
//! The model is the chain ([`Chain`]): joint vectors are `[theta1, theta2, theta3, s, z_b]`
//! in a [`Vector5`], slot 4 (the rail `z_b`) used only at 5 DOF. At 4 DOF slot 4 of every
//! output is 0, whatever the gains' slot 4 holds; on the straight track the chain's
//! inverse dynamics is the 4-DOF closed form, so the numbers are the 4-DOF law's bit for bit.

use wmra_model::chain::dynamics::inverse_dynamics;
use wmra_model::chain::{Chain, Z_B};
use wmra_model::Vector5;

/// Feedback gains, per coordinate in `q` order (slot 4, the rail's, used only at 5 DOF).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Position gain, s⁻² (>= 0).
    pub kp: Vector5<f64>,
    /// Velocity gain, s⁻¹ (>= 0).
    pub kd: Vector5<f64>,
}

impl Gains {
    /// Critically damped gains with natural frequency `omega` (rad/s) on every coordinate,
    /// the rail's included: `Kp = omega²`, `Kd = 2 omega`.
    pub fn critically_damped(omega: f64) -> Self {
        Self {
            kp: Vector5::repeat(omega * omega),
            kd: Vector5::repeat(2.0 * omega),
        }
    }
}

/// The reference the controller tracks at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Position (rad, m).
    pub q: Vector5<f64>,
    /// Velocity (rad/s, m/s).
    pub qd: Vector5<f64>,
    /// Acceleration (rad/s², m/s²).
    pub qdd: Vector5<f64>,
}

impl Reference {
    /// Hold at `q`: zero velocity and acceleration. The controller then compensates gravity
    /// and damps the velocity (`a = -Kd qd`); it does not pull back towards an earlier
    /// position, since the reference follows the arm.
    pub fn hold(q: Vector5<f64>) -> Self {
        Self {
            q,
            qd: Vector5::zeros(),
            qdd: Vector5::zeros(),
        }
    }
}

impl From<wmra_model::trajectory::Sample> for Reference {
    fn from(s: wmra_model::trajectory::Sample) -> Self {
        Self {
            q: s.q,
            qd: s.qd,
            qdd: s.qdd,
        }
    }
}

/// The torque of one step and its parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Torque {
    /// Total command `[tau1, tau2, tau3 (N·m), F_s (N), F_z (N, 5 DOF only)]`.
    pub tau: Vector5<f64>,
    /// Inverse dynamics along the reference.
    pub feedforward: Vector5<f64>,
    /// `tau - feedforward`.
    pub feedback: Vector5<f64>,
}

impl Torque {
    /// The first non-finite entry, as `(field, index, value)`.
    pub fn first_non_finite(&self) -> Option<(&'static str, usize, f64)> {
        [
            ("tau", &self.tau),
            ("feedforward", &self.feedforward),
            ("feedback", &self.feedback),
        ]
        .into_iter()
        .find_map(|(name, v)| {
            v.iter()
                .position(|x| !x.is_finite())
                .map(|i| (name, i, v[i]))
        })
    }
}

/// Computed-torque control of `chain` at state `(q, qd)` against `reference` (see the module
/// docs). Never panics; non-finite inputs give non-finite outputs (in the first `dof` slots;
/// slot 4 is 0 at 4 DOF).
pub fn computed_torque(
    chain: &Chain,
    gains: &Gains,
    q: &Vector5<f64>,
    qd: &Vector5<f64>,
    reference: &Reference,
) -> Torque {
    let mut feedforward = inverse_dynamics(chain, &reference.q, &reference.qd, &reference.qdd);
    let a = reference.qdd
        + gains.kp.component_mul(&(reference.q - q))
        + gains.kd.component_mul(&(reference.qd - qd));
    let mut tau = inverse_dynamics(chain, q, qd, &a);
    if chain.dof() < 5 {
        // No rail: its slot carries nothing (not even a NaN of 0 · NaN on a curved track).
        feedforward[Z_B] = 0.0;
        tau[Z_B] = 0.0;
    }
    Torque {
        tau,
        feedforward,
        feedback: tau - feedforward,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use wmra_model::chain::dynamics::{forward_dynamics, gravity_terms};
    use wmra_model::{Model, Vector4};

    fn gains() -> Gains {
        Gains::critically_damped(30.0)
    }

    fn reference() -> Reference {
        Reference {
            q: Vector5::new(1.0, 0.6, 1.2, 0.2, 0.0),
            qd: Vector5::new(0.3, -0.2, 0.5, 0.05, 0.0),
            qdd: Vector5::new(-1.0, 2.0, 0.5, 0.1, 0.0),
        }
    }

    #[test]
    fn default_gains_are_critically_damped_at_30_rad_s() {
        let g = gains();
        assert_eq!(g.kp, Vector5::repeat(900.0));
        assert_eq!(g.kd, Vector5::repeat(60.0));
    }

    #[test]
    fn on_the_reference_feedback_is_zero_and_tau_is_the_feedforward() {
        let m = Chain::default();
        let r = reference();
        let t = computed_torque(&m, &gains(), &r.q, &r.qd, &r);
        assert_eq!(t.tau, t.feedforward);
        assert_eq!(t.feedback, Vector5::zeros());
        let id = inverse_dynamics(&m, &r.q, &r.qd, &r.qdd);
        assert_eq!(t.feedforward, id);
        // Holding still: tau is the gravity torque.
        let h = Reference::hold(r.q);
        let t = computed_torque(&m, &gains(), &r.q, &Vector5::zeros(), &h);
        let g = gravity_terms(&m, &r.q);
        for j in 0..4 {
            assert_relative_eq!(t.tau[j], g[j], epsilon = 1e-12);
        }
    }

    #[test]
    fn on_the_straight_chain_the_command_is_the_closed_form_s_bit_for_bit() {
        // The 4-DOF law, written out on the Model with Vector4, against the chain's.
        let m = Model::default();
        let c = Chain::default();
        let r = reference();
        let q = r.q + Vector5::new(0.05, -0.03, 0.02, -0.01, 0.0);
        let qd = r.qd + Vector5::new(-0.2, 0.1, 0.0, 0.02, 0.0);
        let g = gains();
        let v4 = |v: &Vector5<f64>| Vector4::new(v[0], v[1], v[2], v[3]);
        let ff4 = wmra_model::dynamics::inverse_dynamics(&m, &v4(&r.q), &v4(&r.qd), &v4(&r.qdd));
        let a4 = v4(&r.qdd)
            + v4(&g.kp).component_mul(&(v4(&r.q) - v4(&q)))
            + v4(&g.kd).component_mul(&(v4(&r.qd) - v4(&qd)));
        let tau4 = wmra_model::dynamics::inverse_dynamics(&m, &v4(&q), &v4(&qd), &a4);
        let t = computed_torque(&c, &g, &q, &qd, &r);
        assert_eq!(v4(&t.tau), tau4);
        assert_eq!(v4(&t.feedforward), ff4);
        assert_eq!(v4(&t.feedback), tau4 - ff4);
        assert_eq!(
            (t.tau[Z_B], t.feedforward[Z_B], t.feedback[Z_B]),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn closed_loop_acceleration_is_the_pd_law() {
        let m = Chain::default();
        let r = reference();
        let q = r.q + Vector5::new(0.05, -0.03, 0.02, -0.01, 0.0);
        let qd = r.qd + Vector5::new(-0.2, 0.1, 0.0, 0.02, 0.0);
        let t = computed_torque(&m, &gains(), &q, &qd, &r);
        let qdd = forward_dynamics(&m, &q, &qd, &t.tau).expect("solves");
        let g = gains();
        let expected = r.qdd + g.kp.component_mul(&(r.q - q)) + g.kd.component_mul(&(r.qd - qd));
        for j in 0..4 {
            assert_relative_eq!(qdd[j], expected[j], epsilon = 1e-8, max_relative = 1e-10);
        }
        assert_relative_eq!(t.feedback, t.tau - t.feedforward);
    }

    #[test]
    fn feedback_pulls_towards_the_reference() {
        // Integrate the plant under the control law (semi-implicit Euler, 0.1 ms) against a
        // fixed reference: the error decays like a critically damped 30 rad/s system.
        let m = Chain::default();
        let r = Reference::hold(Vector5::new(1.0, 0.6, 1.2, 0.2, 0.0));
        let mut q = r.q + Vector5::new(0.1, -0.1, 0.1, 0.02, 0.0);
        let mut qd = Vector5::zeros();
        let e0 = (r.q - q).norm();
        let dt = 1e-4;
        for _ in 0..3000 {
            let t = computed_torque(&m, &gains(), &q, &qd, &r);
            let qdd = forward_dynamics(&m, &q, &qd, &t.tau).expect("solves");
            qd += qdd * dt;
            q += qd * dt;
        }
        // After 0.3 s: (1 + w t) exp(-w t) = 10 exp(-9) ~ 1.2e-3 of the initial error.
        let e = (r.q - q).norm();
        assert!(e < 3e-3 * e0, "{e} vs {e0}");
    }

    #[test]
    fn non_finite_inputs_do_not_panic_and_are_reported() {
        let m = Chain::default();
        let r = reference();
        let q = Vector5::new(f64::NAN, 0.0, 0.0, 0.0, 0.0);
        let t = computed_torque(&m, &gains(), &q, &r.qd, &r);
        assert!(t.first_non_finite().is_some());
        let t = computed_torque(&m, &gains(), &r.q, &r.qd, &r);
        assert_eq!(t.first_non_finite(), None);
    }
}
