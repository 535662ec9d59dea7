//! The scene's sections of a model file (`[scene]`, `[user]`, `[[obstacle]]`) and their
//! validation; every refusal names the field (`obstacle[2].radius`, `user.stature`).

use super::{Group, Obstacle, Shape};
use crate::model::ModelError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// `pose` of an `[[obstacle]]`: translation (m) and roll, pitch, yaw (rad), rotation
/// `Rz(yaw) Ry(pitch) Rx(roll)`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Translation, m (default 0).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, rad (default 0).
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// One `[[obstacle]]` table as written: the keys of its shape, the others absent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Unique name.
    pub name: String,
    /// `box`, `capsule`, `sphere` or `cylinder`.
    pub shape: String,
    /// Box: half extents along x, y, z, m.
    #[serde(default)]
    pub half_extents: Option<[f64; 3]>,
    /// Sphere, capsule, cylinder: radius, m.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Capsule: half length of the axis segment along z, m.
    #[serde(default)]
    pub half_length: Option<f64>,
    /// Cylinder: half height along z, m.
    #[serde(default)]
    pub half_height: Option<f64>,
    /// Pose in frame 0 (default: the identity).
    #[serde(default)]
    pub pose: PoseConfig,
}

/// `[scene]` of a model file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSection {
    /// The built-in chair and user (default true).
    #[serde(default)]
    pub default: Option<bool>,
    /// The distance to keep from the scene, m (default 0.02).
    #[serde(default)]
    pub clearance: Option<f64>,
}

/// `[user]` of a model file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserSection {
    /// Stature of the seated user, m (default 1.75; 1.40 to 2.00).
    #[serde(default)]
    pub stature: Option<f64>,
}

/// The scene's sections of a model file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneConfig {
    /// `[scene]`.
    pub scene: SceneSection,
    /// `[user]`.
    pub user: UserSection,
    /// `[[obstacle]]` in file order.
    pub obstacles: Vec<ObstacleConfig>,
}

impl SceneConfig {
    /// Take `scene`, `user` and `obstacle` out of a parsed model file's table.
    pub fn take_from(table: &mut toml::Table) -> Result<Self, ModelError> {
        let scene = table
            .remove("scene")
            .map(|v| v.try_into::<SceneSection>())
            .transpose()
            .map_err(|e| ModelError::Parse(format!("[scene]: {e}")))?
            .unwrap_or_default();
        let user = table
            .remove("user")
            .map(|v| v.try_into::<UserSection>())
            .transpose()
            .map_err(|e| ModelError::Parse(format!("[user]: {e}")))?
            .unwrap_or_default();
        let obstacles = match table.remove("obstacle") {
            None => Vec::new(),
            Some(toml::Value::Array(items)) => items
                .into_iter()
                .enumerate()
                .map(|(i, v)| {
                    v.try_into::<ObstacleConfig>()
                        .map_err(|e| ModelError::Parse(format!("obstacle[{i}]: {e}")))
                })
                .collect::<Result<_, _>>()?,
            Some(other) => {
                return Err(ModelError::InvalidText {
                    field: "obstacle".into(),
                    value: other.to_string(),
                    bound: "an array of tables ([[obstacle]])".into(),
                })
            }
        };
        Ok(Self {
            scene,
            user,
            obstacles,
        })
    }
}

pub(super) fn invalid(field: String, value: f64, bound: &str) -> ModelError {
    ModelError::Invalid {
        field,
        value,
        bound: bound.into(),
    }
}

fn positive(field: String, v: f64) -> Result<f64, ModelError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, v, "> 0"))
    }
}

pub(super) fn non_negative(field: String, v: f64) -> Result<f64, ModelError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, v, ">= 0"))
    }
}

impl ObstacleConfig {
    /// Validate obstacle `i` of the file.
    pub(super) fn obstacle(&self, i: usize) -> Result<Obstacle, ModelError> {
        let at = |key: &str| format!("obstacle[{i}].{key}");
        if self.name.trim().is_empty() {
            return Err(ModelError::InvalidText {
                field: at("name"),
                value: self.name.clone(),
                bound: "a non-empty name".into(),
            });
        }
        let keys: [(&str, bool); 4] = [
            ("half_extents", self.half_extents.is_some()),
            ("radius", self.radius.is_some()),
            ("half_length", self.half_length.is_some()),
            ("half_height", self.half_height.is_some()),
        ];
        let (shape, used): (Shape, &[&str]) = match self.shape.as_str() {
            "box" => {
                let he = self
                    .half_extents
                    .ok_or_else(|| missing(&at("half_extents"), "box"))?;
                for (k, v) in he.iter().enumerate() {
                    positive(at(&format!("half_extents[{k}]")), *v)?;
                }
                (
                    Shape::Box {
                        half_extents: Vector3::from(he),
                    },
                    &["half_extents"],
                )
            }
            "sphere" => (
                Shape::Sphere {
                    radius: positive(
                        at("radius"),
                        self.radius
                            .ok_or_else(|| missing(&at("radius"), "sphere"))?,
                    )?,
                },
                &["radius"],
            ),
            "capsule" => (
                Shape::Capsule {
                    radius: positive(
                        at("radius"),
                        self.radius
                            .ok_or_else(|| missing(&at("radius"), "capsule"))?,
                    )?,
                    half_length: non_negative(
                        at("half_length"),
                        self.half_length
                            .ok_or_else(|| missing(&at("half_length"), "capsule"))?,
                    )?,
                },
                &["radius", "half_length"],
            ),
            "cylinder" => (
                Shape::Cylinder {
                    radius: positive(
                        at("radius"),
                        self.radius
                            .ok_or_else(|| missing(&at("radius"), "cylinder"))?,
                    )?,
                    half_height: positive(
                        at("half_height"),
                        self.half_height
                            .ok_or_else(|| missing(&at("half_height"), "cylinder"))?,
                    )?,
                },
                &["radius", "half_height"],
            ),
            other => {
                return Err(ModelError::InvalidText {
                    field: at("shape"),
                    value: other.into(),
                    bound: "box, capsule, sphere or cylinder".into(),
                })
            }
        };
        if let Some((key, _)) = keys.iter().find(|(k, given)| *given && !used.contains(k)) {
            return Err(ModelError::InvalidText {
                field: at(key),
                value: "given".into(),
                bound: format!(
                    "absent for a {} (its keys: {})",
                    shape.kind(),
                    used.join(", ")
                ),
            });
        }
        for (k, v) in self.pose.xyz.iter().enumerate() {
            if !v.is_finite() {
                return Err(invalid(at(&format!("pose.xyz[{k}]")), *v, "finite"));
            }
        }
        for (k, v) in self.pose.rpy.iter().enumerate() {
            if !v.is_finite() {
                return Err(invalid(at(&format!("pose.rpy[{k}]")), *v, "finite"));
            }
        }
        let [x, y, z] = self.pose.xyz;
        let [roll, pitch, yaw] = self.pose.rpy;
        Ok(Obstacle {
            name: self.name.clone(),
            shape,
            pose: Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            ),
            group: Group::File,
        })
    }
}

fn missing(field: &str, kind: &str) -> ModelError {
    ModelError::InvalidText {
        field: field.into(),
        value: "absent".into(),
        bound: format!("given for a {kind}"),
    }
}
