//! The extended chain of the paper's future work: the arm on a track that follows a path
//! ([`crate::track`], Fig. 13) and, optionally, on a vertical rail `z_b` under its base (the
//! "path in the Z direction"). Joint vector
//!
//! ```text
//! q = [theta1, theta2, theta3, s, z_b]     (5 DOF, with a rail)
//! q = [theta1, theta2, theta3, s]          (4 DOF: z_b is absent; slot 4 is held at 0)
//! ```
//!
//! always stored in a [`Vector5`] (slot 4 unused at 4 DOF, and ignored on input). SI units.
//!
//! Frames: the carriage frame C at `P(s)` with yaw `phi(s)` ([`crate::track`]), the arm's base
//! frame `B = C · Dz(z_b)` (the rail is vertical, along z0), then the paper's arm, frames 1-4 of
//! Table 1 relative to B. So `0T_B(s, z_b) = D(P(s) + z_b z0) Rz(phi(s))` and the tool is
//! `0T_B · BT_4(theta)`, `BT_4` being eq. 3 at `y_b = 0`. Bodies: `carriage` on C, the rail's
//! `slider` on B (5 DOF only), then the arm's bodies as in the 4-DOF model.
//!
//! **The straight-track 4-DOF model is the special case** of the straight track through the
//! origin along +y0 without a rail ([`Chain::is_straight`]): every function here then calls its
//! closed forms ([`crate::kinematics`], [`crate::ik`], [`crate::dynamics`], [`crate::integrator`])
//! and returns their results bit for bit. Everything else goes through the general code of
//! the submodules:
//!
//! - `mod.rs`: [`Chain`], its file format ([`ChainConfig`]), FK, the Jacobian.
//! - [`dynamics`]: M, V, G, inverse and forward dynamics, energy (the Lagrangian of the arm on
//!   a moving base, reduced by the track's map; see `docs/dynamics.md`).
//! - [`rnea`]: an independent recursive Newton-Euler of the same chain (the cross-check).
//! - [`ik`]: closed-form IK at a given `(s, z_b)`, the exact feasible set of `s` (per `z_b`)
//!   and of `z_b` (per `s`), and the redundancy resolved by [`ChainPolicy`].
//! - [`integrator`]: RK4 and the end stops for the chain's state.
//! - [`workspace`]: reachable volumes (fixed base, straight track, around the chair, with the
//!   rail) and the reach of the floor and of the user's mouth.

pub mod dynamics;
pub mod ik;
pub mod integrator;
pub mod rnea;
pub mod workspace;

use crate::kinematics;
use crate::model::{Model, ModelConfig, ModelError, Range, RigidBody, JOINT_NAMES, Y_B};
use crate::scene::{Scene, SceneConfig};
use crate::track::{Track, TrackConfig, TrackPoint};
use nalgebra::{Isometry3, Matrix3x5, Translation3, UnitQuaternion, Vector3, Vector4, Vector5};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// Index of the track's arc length `s` in `q` (the slot of `y_b` in the 4-DOF Theta).
pub const S: usize = 3;
/// Index of the rail coordinate `z_b` in `q` (5 DOF only).
pub const Z_B: usize = 4;
/// Names of the five coordinates.
pub const CHAIN_JOINT_NAMES: [&str; 5] = ["theta1", "theta2", "theta3", "s", "z_b"];

/// `[rail]` of a model file: the vertical rail under the arm's base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RailConfig {
    /// `[min, max]` of `z_b`, metres (the base's height above the track's plane).
    pub z_m: [f64; 2],
    /// Speed bound, m/s (default 0.3).
    #[serde(default)]
    pub velocity: Option<f64>,
    /// Actuator bound, N (default 50).
    #[serde(default)]
    pub effort: Option<f64>,
    /// The slider riding the rail and carrying the arm's base, in frame B (default: 0.3 kg,
    /// an 8 x 8 x 4 cm block under the base).
    #[serde(default)]
    pub slider: Option<RigidBody>,
}

/// The validated rail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rail {
    /// Range of `z_b`, m.
    pub range: Range,
    /// Speed bound, m/s.
    pub velocity: f64,
    /// Actuator bound, N.
    pub effort: f64,
    /// The slider's body, frame B.
    pub slider: RigidBody,
}

/// A model file with the chain's sections: the arm's fields ([`ModelConfig`]) plus `[track]`
/// and `[rail]`, both optional (see `docs/model.md`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChainConfig {
    /// Everything a model file without `[track]` and `[rail]` holds.
    pub model: ModelConfig,
    /// `[track]`: the path (absent: the straight track along +y0, `s = y_b`).
    pub track: Option<TrackConfig>,
    /// `[rail]`: the vertical rail (absent: 4 DOF).
    pub rail: Option<RailConfig>,
}

/// Mass properties of a body that rides the carriage (yaw `phi`), about its frame origin:
/// mass, first moment, and the inertia about the frame's z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rider {
    pub m: f64,
    pub h: Vector3<f64>,
    pub jzz: f64,
}

impl Rider {
    fn of(b: &RigidBody) -> Self {
        let c = b.com_vector();
        Self {
            m: b.mass,
            h: c * b.mass,
            jzz: b.inertia[2] + b.mass * (c.x * c.x + c.y * c.y),
        }
    }
}

/// The chain: the arm ([`Model`]: geometry, joint limits, bodies, gravity), the track,
/// the optional rail, and the scene round it ([`Scene`]: obstacles, clearance; it takes no
/// part in the dynamics). Immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    model: Model,
    track: Track,
    rail: Option<Rail>,
    /// Shared: the chain's variants (margins, limits off) keep the same scene.
    scene: Arc<Scene>,
    pub(crate) carriage: Rider,
    pub(crate) slider: Option<Rider>,
    /// Mass of the arm proper (turntable, upper arm, forearm, payload), kg.
    pub(crate) arm_mass: f64,
}

impl Default for Chain {
    /// The default model on the straight track, no rail.
    fn default() -> Self {
        Self::straight(Model::default())
    }
}

fn invalid(field: &str, value: f64, bound: &str) -> ModelError {
    ModelError::Invalid {
        field: field.into(),
        value,
        bound: bound.into(),
    }
}

impl Chain {
    /// The model on the straight track (`s = y_b`), no rail: [`Chain::is_straight`].
    pub fn straight(model: Model) -> Self {
        Self::assemble(model, Track::default(), None, Arc::new(Scene::default()))
    }

    fn assemble(model: Model, track: Track, rail: Option<Rail>, scene: Arc<Scene>) -> Self {
        let l = model.lumped();
        Self {
            carriage: Rider::of(&model.bodies().carriage),
            slider: rail.map(|r| Rider::of(&r.slider)),
            arm_mass: l[1].m + l[2].m + l[3].m,
            model,
            track,
            rail,
            scene,
        }
    }

    /// Build from parsed sections. With a `[track]`, `s` runs over `[0, L]`; a
    /// `limits.track_m` given as well must lie inside `[0, L]` (it then bounds `s`). The rail's
    /// range must be finite and non-empty, its bounds positive.
    pub fn new(cfg: ChainConfig) -> Result<Self, ModelError> {
        let mut params = cfg.model.clone().into_params();
        let track = match &cfg.track {
            None => Track::default(),
            Some(t) => {
                let track = Track::new(t)?;
                let len = track.length();
                match cfg.model.limits.as_ref().and_then(|l| l.track_m) {
                    Some([lo, hi]) => {
                        if lo.is_nan() || lo < 0.0 {
                            return Err(invalid(
                                "limits.track_m[0]",
                                lo,
                                ">= 0 (the track starts at s = 0)",
                            ));
                        }
                        if hi.is_nan() || hi > len + crate::track::JOIN_TOLERANCE {
                            return Err(invalid(
                                "limits.track_m[1]",
                                hi,
                                &format!("<= {len:.9} m (the track's length L)"),
                            ));
                        }
                    }
                    None => params.limits.position[Y_B] = Range::new(0.0, len),
                }
                track
            }
        };
        let model = Model::new(params)?;
        let rail = match cfg.rail {
            None => None,
            Some(r) => {
                let [lo, hi] = r.z_m;
                for (i, v) in r.z_m.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(invalid(&format!("rail.z_m[{i}]"), *v, "finite"));
                    }
                }
                if lo >= hi {
                    return Err(ModelError::EmptyRange {
                        field: "rail.z_m".into(),
                        min: lo,
                        max: hi,
                    });
                }
                let velocity = r.velocity.unwrap_or(0.3);
                let effort = r.effort.unwrap_or(50.0);
                if !(velocity.is_finite() && velocity > 0.0) {
                    return Err(invalid("rail.velocity", velocity, "> 0"));
                }
                if !(effort.is_finite() && effort > 0.0) {
                    return Err(invalid("rail.effort", effort, "> 0"));
                }
                let slider = r.slider.unwrap_or_else(default_slider);
                // Validate the slider by the rules of a body (a model with it as payload).
                let mut probe = *model.params();
                probe.bodies.payload = Some(slider);
                Model::new(probe).map_err(|e| match e {
                    ModelError::Invalid {
                        field,
                        value,
                        bound,
                    } => ModelError::Invalid {
                        field: field.replace("bodies.payload", "rail.slider"),
                        value,
                        bound,
                    },
                    other => other,
                })?;
                Some(Rail {
                    range: Range::new(lo, hi),
                    velocity,
                    effort,
                    slider,
                })
            }
        };
        Ok(Self::assemble(
            model,
            track,
            rail,
            Arc::new(Scene::default()),
        ))
    }

    /// Parse a model file's text: the arm's fields plus `[track]`, `[rail]` and the scene's
    /// `[scene]`, `[user]` and `[[obstacle]]` ([`crate::scene`]).
    pub fn from_toml_str(text: &str) -> Result<Self, ModelError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ModelError::Parse(e.to_string()))?;
        let scene = SceneConfig::take_from(&mut table)?;
        let track = table
            .remove("track")
            .map(|v| v.try_into::<TrackConfig>())
            .transpose()
            .map_err(|e| ModelError::Parse(format!("[track]: {e}")))?;
        let rail = table
            .remove("rail")
            .map(|v| v.try_into::<RailConfig>())
            .transpose()
            .map_err(|e| ModelError::Parse(format!("[rail]: {e}")))?;
        let model: ModelConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e| ModelError::Parse(e.to_string()))?;
        let chain = Self::new(ChainConfig { model, track, rail })?;
        Ok(chain.with_scene(Scene::new(&scene)?))
    }

    /// The same chain in another scene.
    pub fn with_scene(self, scene: Scene) -> Self {
        Self {
            scene: Arc::new(scene),
            ..self
        }
    }

    /// The scene round the chain.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Read and parse a model file.
    pub fn from_file(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// Read and parse a model file, or the built-in model (the straight track, no rail)
    /// when there is none.
    pub fn from_optional_file(path: Option<&Path>) -> Result<Self, ModelError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Ok(Self::default()),
        }
    }

    /// The same chain with a different arm model (geometry, limits, bodies, gravity); the track
    /// and rail are kept. The arm's track limit is replaced by this chain's `s` range.
    pub fn with_model(&self, model: &Model) -> Result<Self, ModelError> {
        let mut p = *model.params();
        p.limits.position[Y_B] = self.model.limits().position[Y_B];
        Ok(Self::assemble(
            Model::new(p)?,
            self.track.clone(),
            self.rail,
            self.scene.clone(),
        ))
    }

    /// The chain with its position limits off (the paper's own example runs so): the arm's
    /// joints unbounded. On the straight track this is [`Model::without_limits`] (`y_b`
    /// unbounded too, bit for bit); on any other track `s` keeps `[0, L]` (the track
    /// has ends). The rail keeps its range (it has ends too).
    pub fn without_limits(&self) -> Self {
        if self.track.is_straight_y() {
            return Self::assemble(
                self.model.without_limits(),
                self.track.clone(),
                self.rail,
                self.scene.clone(),
            );
        }
        let s = self.model.limits().position[Y_B];
        Self::assemble(
            self.model.without_limits().with_track_range(s),
            self.track.clone(),
            self.rail,
            self.scene.clone(),
        )
    }

    /// The chain with every position range shrunk by `margin[i]` at both ends (q order: rad,
    /// rad, rad, m, m; slot 4 only with a rail), or `None` when a range is narrower than twice
    /// its margin or a margin is negative or not finite ([`Model::with_position_margin`]).
    pub fn with_position_margin(&self, margin: &[f64; 5]) -> Option<Self> {
        let m4 = [margin[0], margin[1], margin[2], margin[3]];
        let model = self.model.with_position_margin(&m4)?;
        let rail = match self.rail {
            None => None,
            Some(r) => {
                let d = margin[Z_B];
                if !(d.is_finite() && d >= 0.0) || r.range.span() < 2.0 * d {
                    return None;
                }
                Some(Rail {
                    range: Range::new(r.range.min + d, r.range.max - d),
                    ..r
                })
            }
        };
        Some(Self::assemble(
            model,
            self.track.clone(),
            rail,
            self.scene.clone(),
        ))
    }

    /// The same chain with the rail `rail` (or none).
    pub fn with_rail(&self, rail: Option<Rail>) -> Self {
        Self::assemble(
            self.model.clone(),
            self.track.clone(),
            rail,
            self.scene.clone(),
        )
    }

    /// The arm's model. Its track limit (`limits().position[3]`) is the range of `s`.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The track.
    pub fn track(&self) -> &Track {
        &self.track
    }
    /// The rail, if any.
    pub fn rail(&self) -> Option<&Rail> {
        self.rail.as_ref()
    }
    /// 4 without a rail, 5 with one.
    pub fn dof(&self) -> usize {
        if self.rail.is_some() {
            5
        } else {
            4
        }
    }
    /// True for the straight-track 4-DOF model: the straight track through the origin along
    /// +y0 and no rail. Every function of this module then returns the straight track's closed
    /// forms bit for bit.
    pub fn is_straight(&self) -> bool {
        self.track.is_straight_y() && self.rail.is_none()
    }
    /// Names of the coordinates (`y_b` for the straight track, `s` otherwise).
    pub fn joint_names(&self) -> &'static [&'static str] {
        if self.is_straight() {
            &JOINT_NAMES
        } else {
            &CHAIN_JOINT_NAMES[..self.dof()]
        }
    }
    /// Position ranges in `q` order (rad, rad, rad, m, m); slot 4 is `[0, 0]` without a rail.
    pub fn position_limits(&self) -> [Range; 5] {
        let p = &self.model.limits().position;
        let z = self.rail.map_or(Range::new(0.0, 0.0), |r| r.range);
        [p[0], p[1], p[2], p[3], z]
    }
    /// Speed bounds in `q` order; slot 4 is 0 without a rail.
    pub fn velocity_limits(&self) -> [f64; 5] {
        let v = &self.model.limits().velocity;
        [
            v[0],
            v[1],
            v[2],
            v[3],
            self.rail.map_or(0.0, |r| r.velocity),
        ]
    }
    /// Actuator bounds in `q` order; slot 4 is 0 without a rail.
    pub fn effort_limits(&self) -> [f64; 5] {
        let e = &self.model.limits().effort;
        [e[0], e[1], e[2], e[3], self.rail.map_or(0.0, |r| r.effort)]
    }
    /// Total moving mass, kg (carriage, slider, arm).
    pub fn total_mass(&self) -> f64 {
        self.carriage.m + self.slider.map_or(0.0, |s| s.m) + self.arm_mass
    }

    /// A joint vector from a slice of `dof()` values (error naming the field otherwise).
    pub fn joints(&self, field: &'static str, v: &[f64]) -> Result<Vector5<f64>, ChainError> {
        if v.len() != self.dof() {
            return Err(ChainError::Length {
                field,
                len: v.len(),
                dof: self.dof(),
            });
        }
        let mut q = Vector5::zeros();
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(ChainError::NonFinite {
                    field,
                    index: i,
                    value: *x,
                });
            }
            q[i] = *x;
        }
        Ok(q)
    }

    /// The carriage's pose at `s`.
    #[inline]
    pub fn track_point(&self, s: f64) -> TrackPoint {
        self.track.at(s)
    }

    /// `z_b` of `q` (0 without a rail, whatever slot 4 holds).
    #[inline]
    pub(crate) fn zb(&self, q: &Vector5<f64>) -> f64 {
        if self.rail.is_some() {
            q[Z_B]
        } else {
            0.0
        }
    }

    /// The base frame `0T_B(s, z_b)`: origin `P(s) + z_b z0`, axes `Rz(phi(s))`.
    pub fn base_frame(&self, s: f64, z_b: f64) -> Isometry3<f64> {
        let t = self.track.at(s);
        Isometry3::from_parts(
            Translation3::new(t.p.x, t.p.y, z_b),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t.phi()),
        )
    }

    /// Poses in frame 0 of frames B, 1, 2, 3 and the tool frame 4 (as
    /// [`kinematics::frames`]).
    pub fn frames(&self, q: &Vector5<f64>) -> [Isometry3<f64>; 5] {
        let arm = Vector4::new(q[0], q[1], q[2], 0.0);
        if self.is_straight() {
            return kinematics::frames(&self.model, &Vector4::new(q[0], q[1], q[2], q[S]));
        }
        let base = self.base_frame(q[S], self.zb(q));
        kinematics::frames(&self.model, &arm).map(|f| base * f)
    }

    /// Tool position in frame 0, m: `P(s) + z_b z0 + Rz(phi) p_B(theta)` with `p_B` eq. 4-6
    /// at `y_b = 0`.
    #[inline]
    pub fn tool_position(&self, q: &Vector5<f64>) -> Vector3<f64> {
        if self.is_straight() {
            return kinematics::tool_position(&self.model, &Vector4::new(q[0], q[1], q[2], q[S]));
        }
        let t = self.track.at(q[S]);
        let p = kinematics::tool_position(&self.model, &Vector4::new(q[0], q[1], q[2], 0.0));
        Vector3::new(
            t.p.x + t.cos_phi * p.x - t.sin_phi * p.y,
            t.p.y + t.sin_phi * p.x + t.cos_phi * p.y,
            self.zb(q) + p.z,
        )
    }

    /// The tool frame 4 in frame 0 as a homogeneous transform (on the straight track:
    /// [`kinematics::tool_transform`]).
    pub fn tool_transform(&self, q: &Vector5<f64>) -> nalgebra::Matrix4<f64> {
        if self.is_straight() {
            return kinematics::tool_transform(&self.model, &Vector4::new(q[0], q[1], q[2], q[S]));
        }
        let arm = Vector4::new(q[0], q[1], q[2], 0.0);
        self.base_frame(q[S], self.zb(q)).to_homogeneous()
            * kinematics::tool_transform(&self.model, &arm)
    }

    /// The positional Jacobian `d(tool)/dq` (3x5; column 4 is zero without a rail): the arm's
    /// columns rotated by `phi`, the track's `t + kappa z0 × (tool - P)`, the rail's `z0`.
    pub fn jacobian(&self, q: &Vector5<f64>) -> Matrix3x5<f64> {
        let mut j = Matrix3x5::zeros();
        if self.is_straight() {
            let j4 = kinematics::jacobian(&self.model, &Vector4::new(q[0], q[1], q[2], q[S]));
            j.fixed_view_mut::<3, 4>(0, 0).copy_from(&j4);
            return j;
        }
        let t = self.track.at(q[S]);
        let arm = Vector4::new(q[0], q[1], q[2], 0.0);
        let ja = kinematics::jacobian(&self.model, &arm);
        let p = kinematics::tool_position(&self.model, &arm);
        let (c, s) = (t.cos_phi, t.sin_phi);
        for k in 0..3 {
            let col = ja.column(k);
            j[(0, k)] = c * col[0] - s * col[1];
            j[(1, k)] = s * col[0] + c * col[1];
            j[(2, k)] = col[2];
        }
        // Tool relative to P in frame 0 axes (horizontal part): Rz(phi) p_B.
        let rx = c * p.x - s * p.y;
        let ry = s * p.x + c * p.y;
        let tan = t.tangent();
        j[(0, S)] = tan.x - t.kappa * ry;
        j[(1, S)] = tan.y + t.kappa * rx;
        if self.rail.is_some() {
            j[(2, Z_B)] = 1.0;
        }
        j
    }

    /// Yoshikawa's manipulability of the arm (independent of `s`, `z_b`; see
    /// [`kinematics::manipulability`]).
    pub fn manipulability(&self, q: &Vector5<f64>) -> f64 {
        kinematics::manipulability(&self.model, &Vector4::new(q[0], q[1], q[2], 0.0))
    }
}

fn default_slider() -> RigidBody {
    RigidBody::solid_box(0.3, [0.0, 0.0, -0.02], [0.08, 0.08, 0.04])
}

impl Rail {
    /// A rail over `range` with the default speed (0.3 m/s), effort (50 N) and slider.
    pub fn new(range: Range) -> Self {
        Self {
            range,
            velocity: 0.3,
            effort: 50.0,
            slider: default_slider(),
        }
    }
}

/// Why a chain computation was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ChainError {
    /// A joint vector has the wrong number of entries.
    #[error("{field} has {len} entries: must have {dof} (the model's DOF count)")]
    Length {
        /// Which input.
        field: &'static str,
        /// Entries given.
        len: usize,
        /// The chain's DOF count.
        dof: usize,
    },
    /// An input is NaN or infinite.
    #[error("{field}[{index}] = {value} is not finite")]
    NonFinite {
        /// Which input.
        field: &'static str,
        /// Index into it.
        index: usize,
        /// The value.
        value: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    pub(crate) fn chair_rail() -> Chain {
        Chain::new(ChainConfig {
            model: ModelConfig::default(),
            track: Some(Track::around_the_chair()),
            rail: Some(RailConfig {
                z_m: [-0.4, 0.3],
                velocity: None,
                effort: None,
                slider: None,
            }),
        })
        .expect("valid chain")
    }

    #[test]
    fn file_with_track_and_rail_loads() {
        let text = r#"
            [limits]
            theta2_deg = [0.0, 90.0]
            [[track.segment]]
            kind = "line"
            from = [0.0, 0.0]
            to = [0.0, 0.54]
            [[track.segment]]
            kind = "arc"
            center = [-0.1, 0.54]
            radius = 0.1
            from_deg = 0.0
            sweep_deg = 90.0
            [rail]
            z_m = [-0.4, 0.3]
            effort = 80.0
        "#;
        let c = Chain::from_toml_str(text).expect("loads");
        assert_eq!(c.dof(), 5);
        assert_abs_diff_eq!(
            c.position_limits()[S].max,
            0.54 + 0.05 * std::f64::consts::PI,
            epsilon = 1e-15
        );
        assert_eq!(c.effort_limits()[Z_B], 80.0);
        assert_eq!(c.joint_names(), &CHAIN_JOINT_NAMES);
        // A file without `[track]` and `[rail]` is the straight-track 4-DOF model.
        let d = Chain::from_toml_str("[geometry]\nd1 = 0.1\na2 = 0.15\na3 = 0.16\n").expect("ok");
        assert!(d.is_straight());
        assert_eq!(d.joint_names(), &JOINT_NAMES);
    }

    #[test]
    fn bad_rail_and_track_limits_name_the_field() {
        let err = Chain::from_toml_str("[rail]\nz_m = [0.3, -0.4]\n").expect_err("empty");
        assert!(err.to_string().contains("rail.z_m"), "{err}");
        let err = Chain::from_toml_str("[rail]\nz_m = [0.0, 0.3]\nvelocity = -1.0\n")
            .expect_err("negative speed");
        assert!(err.to_string().contains("rail.velocity"), "{err}");
        let err = Chain::from_toml_str(
            "[rail]\nz_m = [0.0, 0.3]\n[rail.slider]\nmass = 0.0\ncom = [0.0, 0.0, 0.0]\ninertia = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
        )
        .expect_err("massless slider");
        assert!(err.to_string().contains("rail.slider.mass"), "{err}");
        let err = Chain::from_toml_str(
            "[limits]\ntrack_m = [0.0, 2.0]\n[[track.segment]]\nkind = \"line\"\nfrom = [0.0, 0.0]\nto = [0.0, 1.0]\n",
        )
        .expect_err("beyond the track");
        assert!(err.to_string().contains("limits.track_m[1]"), "{err}");
        let err = Chain::from_toml_str("[rail]\nz_m = [0.0, 0.3]\nspeed = 1.0\n").expect_err("key");
        assert!(err.to_string().contains("speed"), "{err}");
    }

    #[test]
    fn joints_checks_the_dof_count() {
        let c = chair_rail();
        assert!(c.joints("q", &[0.0; 5]).is_ok());
        let err = c.joints("q", &[0.0; 4]).expect_err("short");
        assert_eq!(
            err.to_string(),
            "q has 4 entries: must have 5 (the model's DOF count)"
        );
        let err = Chain::default()
            .joints("q", &[0.0, f64::NAN, 0.0, 0.0])
            .expect_err("NaN");
        assert!(matches!(err, ChainError::NonFinite { index: 1, .. }));
    }
}
