//! Shared helpers of the integration tests: seeded random models and states.
#![allow(dead_code)]

pub mod python;

use nalgebra::{Matrix3, Rotation3, Vector3, Vector4};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use wmra_model::{Model, ModelParams, RigidBody};

/// A physically valid random rigid body: random mass, centre of mass and a random inertia
/// tensor about the COM (principal moments from random second moments, so the triangle
/// inequality holds, then rotated by a random rotation).
pub fn random_body(rng: &mut StdRng) -> RigidBody {
    let mass = rng.random_range(0.05..2.0);
    let com = [
        rng.random_range(-0.1..0.1),
        rng.random_range(-0.1..0.1),
        rng.random_range(-0.1..0.1),
    ];
    let s: [f64; 3] = [
        rng.random_range(0.0..0.01),
        rng.random_range(0.0..0.01),
        rng.random_range(0.0..0.01),
    ];
    let principal = Matrix3::from_diagonal(&Vector3::new(s[1] + s[2], s[0] + s[2], s[0] + s[1]));
    let r = Rotation3::from_euler_angles(
        rng.random_range(-3.2..3.2),
        rng.random_range(-3.2..3.2),
        rng.random_range(-3.2..3.2),
    )
    .into_inner();
    let i = r * principal * r.transpose();
    RigidBody {
        mass,
        com,
        inertia: [
            i[(0, 0)],
            i[(1, 1)],
            i[(2, 2)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 2)],
        ],
    }
}

/// A random valid model: random geometry, bodies, a tilted gravity vector, and a payload when
/// `payload` is set.
pub fn random_model(seed: u64, payload: bool) -> Model {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut p = ModelParams::default();
    p.geometry.d1 = rng.random_range(0.05..0.3);
    p.geometry.a2 = rng.random_range(0.05..0.4);
    p.geometry.a3 = rng.random_range(0.05..0.4);
    p.bodies.carriage = random_body(&mut rng);
    p.bodies.turntable = random_body(&mut rng);
    p.bodies.upper_arm = random_body(&mut rng);
    p.bodies.forearm = random_body(&mut rng);
    p.bodies.payload = payload.then(|| random_body(&mut rng));
    p.gravity = [
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        -9.81 + rng.random_range(-0.5..0.5),
    ];
    Model::new(p).expect("random model is valid")
}

/// The default model with a 0.3 kg payload (a 6 cm cube centred 2 cm beyond the tool point).
pub fn payload_model() -> Model {
    let mut p = ModelParams::default();
    p.bodies.payload = Some(RigidBody::solid_box(
        0.3,
        [0.02, 0.0, 0.0],
        [0.06, 0.06, 0.06],
    ));
    Model::new(p).expect("valid")
}

/// A random state: angles in [-pi, pi], the track in [-1, 1] m, speeds up to 3 rad/s (m/s),
/// accelerations up to 10 rad/s² (m/s²).
pub fn random_state(rng: &mut StdRng) -> (Vector4<f64>, Vector4<f64>, Vector4<f64>) {
    let pi = std::f64::consts::PI;
    let q = Vector4::new(
        rng.random_range(-pi..pi),
        rng.random_range(-pi..pi),
        rng.random_range(-pi..pi),
        rng.random_range(-1.0..1.0),
    );
    let qd = Vector4::from_fn(|_, _| rng.random_range(-3.0..3.0));
    let qdd = Vector4::from_fn(|_, _| rng.random_range(-10.0..10.0));
    (q, qd, qdd)
}

/// Norm-wise relative difference `|a - b| / max(|a|, |b|, floor)`.
pub fn rel<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
    floor: f64,
) -> f64 {
    (a - b).norm() / a.norm().max(b.norm()).max(floor)
}

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}
