//! The scene round the arm: the wheelchair, its seated user and the model file's own
//! obstacles, the arm's collision shapes, and the distances between them.
//!
//! - `mod.rs`: [`Shape`], [`Obstacle`], [`Scene`], the queries [`Scene::clearance`] and
//!   [`Scene::pairs`].
//! - `config.rs`: the scene's part of the model file ([`SceneConfig`]: `[scene]`, `[user]`,
//!   `[[obstacle]]`) and its validation.
//! - [`builtin`]: the default scene in the chair frame of `docs/model.md` — the chair (seat,
//!   backrest, armrests, big wheels, footrest) and a seated adult scaled by stature from
//!   Drillis & Contini's segment fractions.
//! - [`links`]: the arm's collision shapes at a configuration (carriage, rail slider,
//!   turntable, upper arm, forearm) from the chain's geometry.
//! - `distance`: signed distances between two shapes with parry (`parry3d-f64`).
//!
//! Every shape is convex and given by its kind, its dimensions and its pose in frame 0 (the
//! obstacles) or computed from `q` (the links). A distance is signed: positive between
//! separated shapes, minus the penetration depth between overlapping ones, 0 at contact.
//! Shapes with a radius (sphere, capsule) are handled as their core (a point, a segment)
//! dilated by the radius, so the distance of two shapes is that of their cores minus both
//! radii: exact for separated and penetrating pairs alike.
//!
//! Poses in the file are `xyz` (m) and `rpy = [roll, pitch, yaw]` (rad), the rotation
//! `Rz(yaw) Ry(pitch) Rx(roll)` (URDF's convention). Capsules and cylinders have their axis
//! along the local z axis, boxes are given by their half extents.
//!
//! **Allowed contact**: the track lies on the armrests, so the parts riding it (carriage,
//! slider, turntable) against the built-in armrests are not measured. Every other link ×
//! obstacle pair is.

pub mod builtin;
mod closed;
mod config;
mod distance;
pub mod links;

use crate::chain::Chain;
use crate::model::ModelError;
use nalgebra::{Isometry3, Vector3, Vector5};
use serde::{Deserialize, Serialize};

use config::{invalid, non_negative};
pub use config::{ObstacleConfig, PoseConfig, SceneConfig, SceneSection, UserSection};
pub use links::{link_shapes, Link, LinkShape, LINK_NAMES};

/// Default of `[scene] clearance`, m: the distance plans and runs keep from the scene.
pub const DEFAULT_CLEARANCE: f64 = 0.02;
/// Default of `[user] stature`, m.
pub const DEFAULT_STATURE: f64 = 1.75;
/// Statures the built-in chair seats, m (inclusive).
pub const STATURE_RANGE: [f64; 2] = [1.40, 2.00];

/// A convex shape in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box centred on the origin, with these half extents along x, y, z, m.
    Box {
        /// Half extents, m.
        half_extents: Vector3<f64>,
    },
    /// A capsule: the segment from `-half_length` to `+half_length` along z, dilated by
    /// `radius`.
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Half the length of the axis segment, m (the caps add `radius` at each end).
        half_length: f64,
    },
    /// A sphere centred on the origin.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
    /// A solid cylinder, axis along z from `-half_height` to `+half_height`.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half the height, m.
        half_height: f64,
    },
}

impl Shape {
    /// The kind's name, as in the model file.
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Box { .. } => "box",
            Shape::Capsule { .. } => "capsule",
            Shape::Sphere { .. } => "sphere",
            Shape::Cylinder { .. } => "cylinder",
        }
    }

    /// Half extents of the axis-aligned box bounding the shape at `pose`.
    pub(crate) fn half_aabb(&self, pose: &Isometry3<f64>) -> Vector3<f64> {
        let r = pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        match *self {
            Shape::Box { half_extents } => m.abs() * half_extents,
            Shape::Sphere { radius } => Vector3::repeat(radius),
            Shape::Capsule {
                radius,
                half_length,
            } => m.column(2).abs() * half_length + Vector3::repeat(radius),
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let a = m.column(2);
                Vector3::from_fn(|i, _| {
                    half_height * a[i].abs() + radius * (1.0 - a[i] * a[i]).max(0.0).sqrt()
                })
            }
        }
    }
}

/// Which group an obstacle belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// A part of the built-in wheelchair.
    Chair,
    /// A body part of the built-in seated user.
    User,
    /// An `[[obstacle]]` of the model file.
    File,
}

/// A named convex shape fixed in frame 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Unique name (`seat`, `head`, `right_forearm`, or the file's `name`).
    pub name: String,
    /// Its shape.
    pub shape: Shape,
    /// Its pose in frame 0.
    pub pose: Isometry3<f64>,
    /// Chair, user or file.
    pub group: Group,
}

/// The validated scene: its obstacles, the clearance to keep, and which link × obstacle
/// pairs are allowed to touch. Immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    obstacles: Vec<Obstacle>,
    /// Per obstacle: bit `l` set when link `l` may touch it (not measured).
    allowed: Vec<u8>,
    /// Per obstacle: centre and half extents of its bounding box in frame 0.
    bounds: Vec<(Vector3<f64>, Vector3<f64>)>,
    clearance: f64,
    stature: Option<f64>,
}

impl Default for Scene {
    /// The built-in chair and user at the default stature, clearance 0.02 m.
    fn default() -> Self {
        Self::assemble(
            builtin::obstacles(DEFAULT_STATURE),
            DEFAULT_CLEARANCE,
            Some(DEFAULT_STATURE),
        )
    }
}

/// The result of a clearance query: the closest link × obstacle pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance<'a> {
    /// Signed distance, m: > 0 apart, <= 0 in contact (minus the penetration depth).
    pub distance: f64,
    /// The link ([`LINK_NAMES`]).
    pub link: &'static str,
    /// The obstacle's name.
    pub obstacle: &'a str,
    /// Points in frame 0 on the link and on the obstacle: the closest points when apart, the
    /// contact points on each surface when penetrating (their distance is the depth).
    pub points: [Vector3<f64>; 2],
}

/// Signed distance of shape `a` at pose `pa` and shape `b` at `pb` (m: > 0 apart, minus the
/// penetration depth when they overlap) and the closest (deepest) points on `a` and on `b`.
pub fn signed_distance(
    a: &Shape,
    pa: &Isometry3<f64>,
    b: &Shape,
    pb: &Isometry3<f64>,
) -> (f64, [Vector3<f64>; 2]) {
    distance::signed(a, pa, b, pb)
}

impl Scene {
    /// A scene of `obstacles` (names must be unique; not checked here) keeping `clearance`.
    /// The built-in armrests are the allowed contacts of the parts riding the track.
    fn assemble(obstacles: Vec<Obstacle>, clearance: f64, stature: Option<f64>) -> Self {
        let riders = (1u8 << Link::Carriage as u8)
            | (1u8 << Link::Slider as u8)
            | (1u8 << Link::Turntable as u8);
        let allowed = obstacles
            .iter()
            .map(|o| {
                if o.group == Group::Chair && builtin::ARMRESTS.contains(&o.name.as_str()) {
                    riders
                } else {
                    0
                }
            })
            .collect();
        let bounds = obstacles
            .iter()
            .map(|o| (o.pose.translation.vector, o.shape.half_aabb(&o.pose)))
            .collect();
        Self {
            obstacles,
            allowed,
            bounds,
            clearance,
            stature,
        }
    }

    /// No obstacles at all.
    pub fn empty() -> Self {
        Self::assemble(Vec::new(), DEFAULT_CLEARANCE, None)
    }

    /// Validate the scene's sections of a model file.
    pub fn new(cfg: &SceneConfig) -> Result<Self, ModelError> {
        let clearance = non_negative(
            "scene.clearance".into(),
            cfg.scene.clearance.unwrap_or(DEFAULT_CLEARANCE),
        )?;
        let stature = cfg.user.stature.unwrap_or(DEFAULT_STATURE);
        let [lo, hi] = STATURE_RANGE;
        if !(stature.is_finite() && (lo..=hi).contains(&stature)) {
            return Err(invalid(
                "user.stature".into(),
                stature,
                &format!("in [{lo}, {hi}] m (the statures the built-in chair seats)"),
            ));
        }
        let builtin = cfg.scene.default.unwrap_or(true);
        let mut obstacles = if builtin {
            builtin::obstacles(stature)
        } else {
            Vec::new()
        };
        let n_builtin = obstacles.len();
        for (i, o) in cfg.obstacles.iter().enumerate() {
            let o = o.obstacle(i)?;
            if let Some(j) = obstacles.iter().position(|p| p.name == o.name) {
                let other = match obstacles[j].group {
                    Group::File => format!("obstacle[{}]", j - n_builtin),
                    _ => "the built-in scene".into(),
                };
                return Err(ModelError::InvalidText {
                    field: format!("obstacle[{i}].name"),
                    value: o.name,
                    bound: format!("unique ({other} has this name)"),
                });
            }
            obstacles.push(o);
        }
        Ok(Self::assemble(
            obstacles,
            clearance,
            builtin.then_some(stature),
        ))
    }

    /// The obstacles: the built-in chair and user first (when on), then the file's.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The distance plans and runs keep from the scene, m (`[scene] clearance`).
    pub fn required_clearance(&self) -> f64 {
        self.clearance
    }

    /// The built-in user's stature, m (`None` with `[scene] default = false`).
    pub fn stature(&self) -> Option<f64> {
        self.stature
    }

    /// The built-in user's mouth in frame 0 (a point on the head's surface), if the built-in
    /// user is on.
    pub fn mouth(&self) -> Option<Vector3<f64>> {
        self.stature.map(builtin::mouth)
    }

    /// Whether `link` against obstacle `index` is an allowed contact (not measured).
    pub fn is_allowed(&self, link: Link, index: usize) -> bool {
        self.allowed
            .get(index)
            .is_some_and(|m| m & (1u8 << link as u8) != 0)
    }

    /// Lower bound of the squared distance between a link (centre and half extents of its
    /// bounding box) and obstacle `j`: that of their bounding boxes.
    #[inline]
    fn lower_bound2(&self, link: &(Vector3<f64>, Vector3<f64>), j: usize) -> f64 {
        let (c, h) = &self.bounds[j];
        ((link.0 - c).abs() - link.1 - h)
            .sup(&Vector3::zeros())
            .norm_squared()
    }

    /// The closest non-allowed link × obstacle pair of `chain` at `q` (`None` when the scene
    /// has no obstacle or every pair is allowed). Of pairs equally far to rounding, either
    /// may be reported.
    pub fn clearance(&self, chain: &Chain, q: &Vector5<f64>) -> Option<Clearance<'_>> {
        let links = link_shapes(chain, q);
        let links = links.as_slice();
        let n = self.obstacles.len();
        // Squared box bounds of every pair (infinite: allowed), on the stack for scenes of up
        // to STACK_OBSTACLES obstacles.
        const STACK_OBSTACLES: usize = 64;
        let mut stack = [0.0; 5 * STACK_OBSTACLES];
        let mut heap = Vec::new();
        let bounds: &mut [f64] = if n <= STACK_OBSTACLES {
            &mut stack[..links.len() * n]
        } else {
            heap.resize(links.len() * n, 0.0);
            &mut heap
        };
        let mut first = None;
        let mut first_lb = f64::INFINITY;
        for (i, l) in links.iter().enumerate() {
            let lbox = (l.pose.translation.vector, l.shape.half_aabb(&l.pose));
            for j in 0..n {
                let lb = if self.is_allowed(l.link, j) {
                    f64::INFINITY
                } else {
                    self.lower_bound2(&lbox, j)
                };
                bounds[i * n + j] = lb;
                if lb < first_lb {
                    first_lb = lb;
                    first = Some((i, j));
                }
            }
        }
        // The pair with the smallest bound first, then every other pair whose bound is 0
        // (overlapping boxes bound no penetration depth) or at most the best distance.
        let (i0, j0) = first?;
        let mut best = self.pair(&links[i0], j0);
        for (i, l) in links.iter().enumerate() {
            for j in 0..n {
                let lb = bounds[i * n + j];
                if (i, j) == (i0, j0) || lb == f64::INFINITY {
                    continue;
                }
                if lb == 0.0 || (best.distance > 0.0 && lb <= best.distance * best.distance) {
                    let c = self.pair(l, j);
                    if c.distance < best.distance {
                        best = c;
                    }
                }
            }
        }
        Some(best)
    }

    /// Every non-allowed link × obstacle pair of `chain` at `q`, links in [`LINK_NAMES`]
    /// order, obstacles in scene order.
    pub fn pairs(&self, chain: &Chain, q: &Vector5<f64>) -> Vec<Clearance<'_>> {
        let links = link_shapes(chain, q);
        let mut out = Vec::with_capacity(links.as_slice().len() * self.obstacles.len());
        for l in links.as_slice() {
            for j in 0..self.obstacles.len() {
                if !self.is_allowed(l.link, j) {
                    out.push(self.pair(l, j));
                }
            }
        }
        out
    }

    fn pair(&self, l: &LinkShape, j: usize) -> Clearance<'_> {
        let o = &self.obstacles[j];
        let (distance, points) = distance::signed(&l.shape, &l.pose, &o.shape, &o.pose);
        Clearance {
            distance,
            link: l.link.name(),
            obstacle: &o.name,
            points,
        }
    }
}

#[cfg(test)]
mod tests;
