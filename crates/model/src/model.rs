//! The physical model: geometry (Table 1/2 of the paper), joint limits, inertial parameters,
//! actuator bounds and gravity; loaded from TOML and validated.
//!
//! Frames (modified DH, Craig's convention, Table 1; see `docs/paper-map.md`):
//! - frame 0: fixed to the wheelchair; the track runs along +y0, gravity along -z0.
//! - frame B: the carriage, translated by `y_b` along y0 (eq. 2). Body `carriage`.
//! - frame 1: turntable, at height `d1` above B, rotated `theta1` about z. Body `turntable`.
//! - frame 2: upper arm, alpha1 = +90 deg, rotated `theta2` about z2 (= -y1). Body `upper_arm`.
//! - frame 3: forearm, `a2` along x2, rotated `theta3` about z3. Body `forearm`.
//! - frame 4: the tool point, `a3` along x3 (no rotation). Optional body `payload`.
//!
//! Every body's centre of mass and inertia tensor are expressed in its own frame; the inertia
//! tensor is taken about the centre of mass.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Index of each coordinate in `Theta = [theta1, theta2, theta3, y_b]`.
pub const THETA1: usize = 0;
/// Index of theta2 in Theta.
pub const THETA2: usize = 1;
/// Index of theta3 in Theta.
pub const THETA3: usize = 2;
/// Index of the track coordinate y_b in Theta.
pub const Y_B: usize = 3;
/// Number of generalised coordinates.
pub const NDOF: usize = 4;
/// Names of the coordinates, in Theta order, as used in URDF, messages and JSON.
pub const JOINT_NAMES: [&str; NDOF] = ["theta1", "theta2", "theta3", "y_b"];

/// Errors found while loading or validating a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A parameter is outside its physical bound.
    #[error("{field} = {value} is invalid: must be {bound}")]
    Invalid {
        /// Dotted path of the parameter, e.g. `bodies.forearm.mass`.
        field: String,
        /// The offending value.
        value: f64,
        /// The bound it violates, in words, e.g. `> 0`.
        bound: String,
    },
    /// A lower bound is not strictly below its upper bound.
    #[error("{field}: lower bound {min} must be < upper bound {max}")]
    EmptyRange {
        /// Dotted path of the range.
        field: String,
        /// Lower bound as given.
        min: f64,
        /// Upper bound as given.
        max: f64,
    },
    /// A non-numeric field (a name, a shape) is refused.
    #[error("{field} = {value:?} is invalid: must be {bound}")]
    InvalidText {
        /// Dotted path of the field, e.g. `obstacle[2].shape`.
        field: String,
        /// The offending value.
        value: String,
        /// What it must be, in words.
        bound: String,
    },
    /// The TOML text could not be parsed into a model.
    #[error("model config: {0}")]
    Parse(String),
    /// The config file could not be read.
    #[error("model config {path}: {message}")]
    Io {
        /// Path that was read.
        path: String,
        /// The I/O error text.
        message: String,
    },
}

/// Link lengths of Table 1/2, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// Height of the shoulder (frame 1) above the carriage, m. Paper: 10 cm.
    pub d1: f64,
    /// Upper-arm length, m. Paper: 15 cm.
    pub a2: f64,
    /// Forearm length, m. Paper: 16 cm.
    pub a3: f64,
}

/// A closed interval `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl Range {
    /// A new range (not validated).
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }
    /// True when `min <= v <= max`, with an absolute slack `eps`.
    pub fn contains(&self, v: f64, eps: f64) -> bool {
        v >= self.min - eps && v <= self.max + eps
    }
    /// `max - min`.
    pub fn span(&self) -> f64 {
        self.max - self.min
    }
    /// Mid point.
    pub fn mid(&self) -> f64 {
        0.5 * (self.min + self.max)
    }
    /// `v` clamped into the range.
    pub fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.min, self.max)
    }
}

/// Joint and track limits in SI (rad, m). Paper Table 2: theta1 0..180 deg, theta2 0..90 deg,
/// theta3 10..120 deg, track 0..54 cm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Position range of each coordinate, Theta order (rad, rad, rad, m).
    pub position: [Range; NDOF],
    /// Speed bound of each coordinate (rad/s, rad/s, rad/s, m/s), used by URDF and planners.
    pub velocity: [f64; NDOF],
    /// Actuator bound of each coordinate (N·m, N·m, N·m, N).
    pub effort: [f64; NDOF],
}

/// Mass properties of one rigid body, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBody {
    /// Mass, kg (> 0).
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: [f64; 3],
    /// Inertia about the centre of mass in body axes, kg·m²: `[ixx, iyy, izz, ixy, ixz, iyz]`.
    pub inertia: [f64; 6],
}

impl RigidBody {
    /// The inertia tensor about the centre of mass as a symmetric 3×3 matrix.
    pub fn inertia_matrix(&self) -> Matrix3<f64> {
        let [ixx, iyy, izz, ixy, ixz, iyz] = self.inertia;
        Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
    }
    /// Centre of mass as a vector.
    pub fn com_vector(&self) -> Vector3<f64> {
        Vector3::from(self.com)
    }
    /// A solid box of the given size (x, y, z), centred at `com`.
    pub fn solid_box(mass: f64, com: [f64; 3], size: [f64; 3]) -> Self {
        let [x, y, z] = size;
        let k = mass / 12.0;
        Self {
            mass,
            com,
            inertia: [
                k * (y * y + z * z),
                k * (x * x + z * z),
                k * (x * x + y * y),
                0.0,
                0.0,
                0.0,
            ],
        }
    }
    /// A point mass at `com`.
    pub fn point(mass: f64, com: [f64; 3]) -> Self {
        Self {
            mass,
            com,
            inertia: [0.0; 6],
        }
    }
}

/// The bodies of the system. See the module docs for the frame each one is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bodies {
    /// Carriage riding the track (frame B; only its mass matters, it never rotates).
    pub carriage: RigidBody,
    /// Turntable with the three servos (frame 1).
    pub turntable: RigidBody,
    /// Upper arm (frame 2).
    pub upper_arm: RigidBody,
    /// Forearm (frame 3).
    pub forearm: RigidBody,
    /// Optional payload held at the tool (frame 4: at the tool point, axes of frame 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<RigidBody>,
}

/// All parameters of the model, in SI. This is what a TOML file holds (see [`ModelConfig`] for
/// the file's own layout, where joint limits are typed in degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelParams {
    /// Link lengths.
    pub geometry: Geometry,
    /// Limits.
    pub limits: Limits,
    /// Inertial parameters.
    pub bodies: Bodies,
    /// Gravity vector in frame 0, m/s². Default `[0, 0, -9.81]`.
    pub gravity: [f64; 3],
}

impl Default for ModelParams {
    /// The uArm-like default. Geometry and limits from the paper's Table 2; masses and
    /// inertias are our own estimates (the paper gives none), documented in `docs/model.md`.
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            geometry: Geometry {
                d1: 0.10,
                a2: 0.15,
                a3: 0.16,
            },
            limits: Limits {
                position: [
                    Range::new(0.0, 180.0 * deg),
                    Range::new(0.0, 90.0 * deg),
                    Range::new(10.0 * deg, 120.0 * deg),
                    Range::new(0.0, 0.54),
                ],
                velocity: [
                    std::f64::consts::PI,
                    std::f64::consts::PI,
                    std::f64::consts::PI,
                    0.5,
                ],
                effort: [5.0, 10.0, 5.0, 50.0],
            },
            bodies: Bodies {
                // Aluminium slider with its drive: 0.5 kg, a 10 x 8 x 4 cm block under the base.
                carriage: RigidBody::solid_box(0.5, [0.0, 0.0, -0.02], [0.10, 0.08, 0.04]),
                // uArm base with its three servos: 0.45 kg, 12 x 12 x 10 cm, centre 5 cm below
                // the shoulder axis.
                turntable: RigidBody::solid_box(0.45, [0.0, 0.0, -0.05], [0.12, 0.12, 0.10]),
                // Upper arm: 0.12 kg aluminium link 15 cm long, 3 x 3 cm section.
                upper_arm: RigidBody::solid_box(0.12, [0.075, 0.0, 0.0], [0.15, 0.03, 0.03]),
                // Forearm with the wrist: 0.10 kg, 16 cm long, 3 x 3 cm section.
                forearm: RigidBody::solid_box(0.10, [0.08, 0.0, 0.0], [0.16, 0.03, 0.03]),
                payload: None,
            },
            gravity: [0.0, 0.0, -9.81],
        }
    }
}

/// The TOML layout of a model file. Every field is optional: what is left out keeps the default.
/// Lengths in metres, masses in kg, inertias in kg·m², joint limits in **degrees** (keys end in
/// `_deg`), the track in metres.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `[geometry]`: d1, a2, a3 in metres.
    #[serde(default)]
    pub geometry: Option<Geometry>,
    /// `[limits]`.
    #[serde(default)]
    pub limits: Option<LimitsConfig>,
    /// `[bodies.*]`.
    #[serde(default)]
    pub bodies: Option<BodiesConfig>,
    /// `gravity = [gx, gy, gz]`, m/s², frame 0.
    #[serde(default)]
    pub gravity: Option<[f64; 3]>,
}

/// `[limits]` of a model file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// `[min, max]` of theta1, degrees.
    pub theta1_deg: Option<[f64; 2]>,
    /// `[min, max]` of theta2, degrees.
    pub theta2_deg: Option<[f64; 2]>,
    /// `[min, max]` of theta3, degrees.
    pub theta3_deg: Option<[f64; 2]>,
    /// `[min, max]` of the track coordinate y_b, metres.
    pub track_m: Option<[f64; 2]>,
    /// Speed bounds `[rad/s, rad/s, rad/s, m/s]`.
    pub velocity: Option<[f64; 4]>,
    /// Actuator bounds `[N·m, N·m, N·m, N]`.
    pub effort: Option<[f64; 4]>,
}

/// `[bodies]` of a model file: each body replaces the default whole.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodiesConfig {
    /// `[bodies.carriage]`.
    pub carriage: Option<RigidBody>,
    /// `[bodies.turntable]`.
    pub turntable: Option<RigidBody>,
    /// `[bodies.upper_arm]`.
    pub upper_arm: Option<RigidBody>,
    /// `[bodies.forearm]`.
    pub forearm: Option<RigidBody>,
    /// `[bodies.payload]`.
    pub payload: Option<RigidBody>,
}

impl ModelConfig {
    /// Apply the file over the defaults, converting degrees to radians.
    pub fn into_params(self) -> ModelParams {
        let mut p = ModelParams::default();
        let deg = std::f64::consts::PI / 180.0;
        if let Some(g) = self.geometry {
            p.geometry = g;
        }
        if let Some(l) = self.limits {
            let deg_range = |r: [f64; 2]| Range::new(r[0] * deg, r[1] * deg);
            if let Some(r) = l.theta1_deg {
                p.limits.position[THETA1] = deg_range(r);
            }
            if let Some(r) = l.theta2_deg {
                p.limits.position[THETA2] = deg_range(r);
            }
            if let Some(r) = l.theta3_deg {
                p.limits.position[THETA3] = deg_range(r);
            }
            if let Some(r) = l.track_m {
                p.limits.position[Y_B] = Range::new(r[0], r[1]);
            }
            if let Some(v) = l.velocity {
                p.limits.velocity = v;
            }
            if let Some(e) = l.effort {
                p.limits.effort = e;
            }
        }
        if let Some(b) = self.bodies {
            if let Some(x) = b.carriage {
                p.bodies.carriage = x;
            }
            if let Some(x) = b.turntable {
                p.bodies.turntable = x;
            }
            if let Some(x) = b.upper_arm {
                p.bodies.upper_arm = x;
            }
            if let Some(x) = b.forearm {
                p.bodies.forearm = x;
            }
            if b.payload.is_some() {
                p.bodies.payload = b.payload;
            }
        }
        if let Some(g) = self.gravity {
            p.gravity = g;
        }
        p
    }
}

/// Lumped (barycentric) inertial parameters of one moving body about its frame origin:
/// mass `m`, first moment `h = m c`, and second moment `j = I_c + m (|c|² 1 - c cᵀ)`.
/// The dynamics is linear in these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lumped {
    /// Mass, kg.
    pub m: f64,
    /// First moment of mass about the frame origin, kg·m (body axes).
    pub h: Vector3<f64>,
    /// Inertia about the frame origin, kg·m² (body axes).
    pub j: Matrix3<f64>,
}

impl Lumped {
    fn of(b: &RigidBody) -> Self {
        let c = b.com_vector();
        Self {
            m: b.mass,
            h: c * b.mass,
            j: b.inertia_matrix() + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * b.mass,
        }
    }
    /// Sum of two bodies' lumped parameters expressed in the same frame.
    fn plus(&self, o: &Self) -> Self {
        Self {
            m: self.m + o.m,
            h: self.h + o.h,
            j: self.j + o.j,
        }
    }
}

/// A validated model, ready for the numeric routines. Immutable: build a new one from changed
/// [`ModelParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    params: ModelParams,
    /// Lumped parameters: carriage (frame B), turntable (1), upper arm (2), forearm plus payload
    /// (3; the payload is moved from frame 4 into frame 3 by the parallel-axis theorem).
    lumped: [Lumped; 4],
    gravity: Vector3<f64>,
}

impl Default for Model {
    fn default() -> Self {
        // The defaults are valid by construction; the test `default_model_is_valid` holds that.
        let params = ModelParams::default();
        let lumped = lumped_of(&params);
        Self {
            params,
            lumped,
            gravity: Vector3::from(params.gravity),
        }
    }
}

fn lumped_of(p: &ModelParams) -> [Lumped; 4] {
    let b = &p.bodies;
    let mut forearm = Lumped::of(&b.forearm);
    if let Some(payload) = &b.payload {
        // Frame 4 = frame 3 translated by a3 along x3: shift the COM, keep the axes.
        let mut shifted = *payload;
        shifted.com[0] += p.geometry.a3;
        forearm = forearm.plus(&Lumped::of(&shifted));
    }
    [
        Lumped::of(&b.carriage),
        Lumped::of(&b.turntable),
        Lumped::of(&b.upper_arm),
        forearm,
    ]
}

impl Model {
    /// Validate `params` and precompute the lumped inertial parameters.
    pub fn new(params: ModelParams) -> Result<Self, ModelError> {
        validate(&params)?;
        let lumped = lumped_of(&params);
        Ok(Self {
            params,
            lumped,
            gravity: Vector3::from(params.gravity),
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &ModelParams {
        &self.params
    }
    /// Link lengths.
    pub fn geometry(&self) -> &Geometry {
        &self.params.geometry
    }
    /// Limits.
    pub fn limits(&self) -> &Limits {
        &self.params.limits
    }
    /// Inertial parameters as given.
    pub fn bodies(&self) -> &Bodies {
        &self.params.bodies
    }
    /// Lumped parameters `[carriage (B), turntable (1), upper arm (2), forearm + payload (3)]`.
    pub fn lumped(&self) -> &[Lumped; 4] {
        &self.lumped
    }
    /// Gravity in frame 0, m/s².
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }
    /// Total moving mass (everything rides the carriage), kg.
    pub fn total_mass(&self) -> f64 {
        self.lumped.iter().map(|l| l.m).sum()
    }
    /// The same model with its joint limits replaced by `(-inf, inf)` (track included), for
    /// reproducing the paper's example, which leaves Table 2's limits.
    pub fn without_limits(&self) -> Self {
        let mut m = self.clone();
        m.params.limits.position = [Range::new(f64::NEG_INFINITY, f64::INFINITY); NDOF];
        m
    }

    /// The same model with the track's range `y_b` (or `s`) set to `r`, unchecked (the chain
    /// keeps its track's ends with the arm's limits off).
    pub(crate) fn with_track_range(&self, r: Range) -> Self {
        let mut m = self.clone();
        m.params.limits.position[Y_B] = r;
        m
    }

    /// The same model with every position range shrunk by `margin[i]` at both ends (rad, rad,
    /// rad, m), or `None` when a range is narrower than twice its margin (or a margin is
    /// negative or not finite). Planners solve with it first to keep off the end stops.
    pub fn with_position_margin(&self, margin: &[f64; NDOF]) -> Option<Self> {
        let mut m = self.clone();
        for (r, d) in m.params.limits.position.iter_mut().zip(margin) {
            if !(d.is_finite() && *d >= 0.0) || r.span() < 2.0 * d {
                return None;
            }
            *r = Range::new(r.min + d, r.max - d);
        }
        Some(m)
    }

    /// A model file text (TOML) that reproduces this model, limits in degrees.
    pub fn to_toml(&self) -> String {
        let p = &self.params;
        let rad = 180.0 / std::f64::consts::PI;
        let r = |i: usize| {
            [
                p.limits.position[i].min * rad,
                p.limits.position[i].max * rad,
            ]
        };
        let cfg = ModelConfig {
            geometry: Some(p.geometry),
            limits: Some(LimitsConfig {
                theta1_deg: Some(r(THETA1)),
                theta2_deg: Some(r(THETA2)),
                theta3_deg: Some(r(THETA3)),
                track_m: Some([p.limits.position[Y_B].min, p.limits.position[Y_B].max]),
                velocity: Some(p.limits.velocity),
                effort: Some(p.limits.effort),
            }),
            bodies: Some(BodiesConfig {
                carriage: Some(p.bodies.carriage),
                turntable: Some(p.bodies.turntable),
                upper_arm: Some(p.bodies.upper_arm),
                forearm: Some(p.bodies.forearm),
                payload: p.bodies.payload,
            }),
            gravity: Some(p.gravity),
        };
        toml::to_string_pretty(&cfg).unwrap_or_default()
    }
}

fn invalid(field: impl Into<String>, value: f64, bound: impl Into<String>) -> ModelError {
    ModelError::Invalid {
        field: field.into(),
        value,
        bound: bound.into(),
    }
}

fn finite(field: &str, v: f64) -> Result<(), ModelError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, v, "finite"))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ModelError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "> 0"))
    }
}

fn validate_body(name: &str, b: &RigidBody) -> Result<(), ModelError> {
    positive(&format!("bodies.{name}.mass"), b.mass)?;
    for (i, c) in b.com.iter().enumerate() {
        finite(&format!("bodies.{name}.com[{i}]"), *c)?;
    }
    const KEYS: [&str; 6] = ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"];
    for (k, v) in KEYS.iter().zip(b.inertia) {
        finite(&format!("bodies.{name}.inertia.{k}"), v)?;
    }
    let [ixx, iyy, izz, ..] = b.inertia;
    for (k, v) in KEYS.iter().zip([ixx, iyy, izz]) {
        if v < 0.0 {
            return Err(invalid(format!("bodies.{name}.inertia.{k}"), v, ">= 0"));
        }
    }
    // Physical validity: the principal moments are >= 0 and obey the triangle inequality
    // (each <= the sum of the other two). A point mass (all zero) is allowed.
    let eig = b.inertia_matrix().symmetric_eigen().eigenvalues;
    let scale = eig
        .iter()
        .fold(0.0_f64, |a, e| a.max(e.abs()))
        .max(f64::MIN_POSITIVE);
    let tol = 1e-12 * scale;
    for (i, e) in eig.iter().enumerate() {
        if *e < -tol {
            return Err(invalid(
                format!("bodies.{name}.inertia (principal moment {i})"),
                *e,
                ">= 0 (the tensor must be positive semi-definite)",
            ));
        }
        let others = eig.sum() - e;
        if *e > others + tol {
            return Err(invalid(
                format!("bodies.{name}.inertia (principal moment {i})"),
                *e,
                format!(
                    "<= {others} (sum of the other two principal moments: triangle inequality)"
                ),
            ));
        }
    }
    Ok(())
}

fn validate(p: &ModelParams) -> Result<(), ModelError> {
    let g = &p.geometry;
    positive("geometry.d1", g.d1)?;
    positive("geometry.a2", g.a2)?;
    positive("geometry.a3", g.a3)?;
    const NAMES: [&str; NDOF] = [
        "limits.theta1",
        "limits.theta2",
        "limits.theta3",
        "limits.track",
    ];
    for (name, r) in NAMES.iter().zip(p.limits.position.iter()) {
        finite(&format!("{name}.min"), r.min)?;
        finite(&format!("{name}.max"), r.max)?;
        if r.min >= r.max {
            return Err(ModelError::EmptyRange {
                field: name.to_string(),
                min: r.min,
                max: r.max,
            });
        }
    }
    for (name, r) in NAMES.iter().zip(p.limits.position.iter()).take(3) {
        let tau = 2.0 * std::f64::consts::PI;
        if r.span() > tau + 1e-12 {
            return Err(invalid(
                format!("{name}.max - min"),
                r.span(),
                "<= 2*pi (360 deg)",
            ));
        }
    }
    for i in 0..NDOF {
        positive(&format!("limits.velocity[{i}]"), p.limits.velocity[i])?;
        positive(&format!("limits.effort[{i}]"), p.limits.effort[i])?;
    }
    let b = &p.bodies;
    validate_body("carriage", &b.carriage)?;
    validate_body("turntable", &b.turntable)?;
    validate_body("upper_arm", &b.upper_arm)?;
    validate_body("forearm", &b.forearm)?;
    if let Some(pl) = &b.payload {
        validate_body("payload", pl)?;
    }
    for (i, v) in p.gravity.iter().enumerate() {
        finite(&format!("gravity[{i}]"), *v)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model file's arm, read by the one loader ([`crate::chain::Chain::from_toml_str`]).
    fn parse(text: &str) -> Result<Model, ModelError> {
        crate::chain::Chain::from_toml_str(text).map(|c| c.model().clone())
    }

    #[test]
    fn default_model_is_valid() {
        let m = Model::new(ModelParams::default()).expect("default model validates");
        assert_eq!(m, Model::default());
    }

    #[test]
    fn toml_roundtrip_keeps_the_model() {
        let m = Model::default();
        let text = m.to_toml();
        let back = parse(&text).expect("roundtrip parses");
        for i in 0..NDOF {
            approx::assert_relative_eq!(
                back.limits().position[i].min,
                m.limits().position[i].min,
                epsilon = 1e-15
            );
        }
        assert_eq!(back.bodies(), m.bodies());
        assert_eq!(back.geometry(), m.geometry());
    }

    #[test]
    fn negative_mass_names_the_field_and_bound() {
        let text = "[bodies.forearm]\nmass = -0.1\ncom = [0.08, 0.0, 0.0]\ninertia = [1e-5, 2e-4, 2e-4, 0.0, 0.0, 0.0]\n";
        let err = parse(text).expect_err("negative mass is refused");
        let msg = err.to_string();
        assert!(msg.contains("bodies.forearm.mass"), "{msg}");
        assert!(msg.contains("> 0"), "{msg}");
    }

    #[test]
    fn inertia_violating_triangle_inequality_is_refused() {
        let text = "[bodies.upper_arm]\nmass = 0.1\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 0.1, 0.1, 0.0, 0.0, 0.0]\n";
        let err = parse(text).expect_err("invalid inertia is refused");
        assert!(err.to_string().contains("triangle inequality"), "{err}");
    }

    #[test]
    fn empty_range_is_refused() {
        let err = parse("[limits]\ntheta2_deg = [90.0, 0.0]\n").expect_err("refused");
        assert!(
            matches!(err, ModelError::EmptyRange { ref field, .. } if field == "limits.theta2")
        );
    }

    #[test]
    fn unknown_key_is_refused() {
        let err =
            parse("[geometry]\nd1 = 0.1\na2 = 0.15\na3 = 0.16\nd4 = 1.0\n").expect_err("refused");
        assert!(err.to_string().contains("d4"), "{err}");
    }

    #[test]
    fn payload_is_lumped_into_the_forearm() {
        let mut p = ModelParams::default();
        p.bodies.payload = Some(RigidBody::point(0.2, [0.0, 0.0, 0.0]));
        let m = Model::new(p).expect("valid");
        let l = m.lumped()[3];
        let f = Model::default().lumped()[3];
        approx::assert_relative_eq!(l.m, f.m + 0.2, epsilon = 1e-15);
        approx::assert_relative_eq!(l.h.x, f.h.x + 0.2 * 0.16, epsilon = 1e-15);
        approx::assert_relative_eq!(
            l.j[(1, 1)],
            f.j[(1, 1)] + 0.2 * 0.16 * 0.16,
            epsilon = 1e-15
        );
    }
}
