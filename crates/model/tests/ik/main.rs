//! Inverse kinematics through the public API of `wmra_model::ik`: property tests (FK of IK is
//! the target, the track policies keep every limit, the feasible track matches dense
//! sampling), the paper's derivation and its Pos1/Pos2, and the error and limit cases.

mod cases;
mod paper;
mod properties;

use nalgebra::Vector3;

fn deg(d: f64) -> f64 {
    d.to_radians()
}

fn dist(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm()
}

fn pos1() -> Vector3<f64> {
    Vector3::new(0.31, 0.0, 0.10)
}

fn pos2() -> Vector3<f64> {
    Vector3::new(0.251, 0.645, 0.175)
}
