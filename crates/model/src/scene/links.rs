//! The arm's collision shapes at a configuration, in frame 0.
//!
//! | link | shape | frame | size |
//! |---|---|---|---|
//! | `carriage` | box | C (on the track) | 10 × 8 × 4 cm, centre 2 cm below C (the carriage body's block) |
//! | `slider` (rail only) | box | B | 8 × 8 × 4 cm, centre 2 cm below B (the slider's block) |
//! | `turntable` | capsule, axis z_B | B | radius 5 cm, from `z = r` to `z = max(d1, r)`: the uArm base column up to the shoulder |
//! | `upper_arm` | capsule | 2 | radius 2.5 cm round the segment from the shoulder (frame 2) to the elbow (frame 3), length a2 |
//! | `forearm` | capsule | 3 | radius 2.5 cm round the segment from the elbow to the tool point (frame 4), length a3 |
//!
//! The radii cover the 3 × 3 cm link bodies of `docs/model.md` (half diagonal 2.1 cm) and the
//! uArm's round base. The lengths are the model's `d1`, `a2`, `a3`, so every arm geometry
//! gets its own shapes.

use super::Shape;
use crate::chain::Chain;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector5};

/// Half extents of the carriage's box, m.
pub const CARRIAGE_HALF_EXTENTS: [f64; 3] = [0.05, 0.04, 0.02];
/// Half extents of the rail slider's box, m.
pub const SLIDER_HALF_EXTENTS: [f64; 3] = [0.04, 0.04, 0.02];
/// Radius of the turntable's capsule, m.
pub const TURNTABLE_RADIUS: f64 = 0.05;
/// Radius of the upper arm's and the forearm's capsules, m.
pub const LINK_RADIUS: f64 = 0.025;

/// Names of the links, indexed by [`Link`].
pub const LINK_NAMES: [&str; 5] = ["carriage", "slider", "turntable", "upper_arm", "forearm"];

/// A link of the arm with a collision shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Link {
    /// The carriage on the track (frame C).
    Carriage = 0,
    /// The rail's slider carrying the base (frame B; with a rail only).
    Slider = 1,
    /// The turntable column from the base to the shoulder.
    Turntable = 2,
    /// The upper arm, shoulder to elbow.
    UpperArm = 3,
    /// The forearm, elbow to the tool point.
    Forearm = 4,
}

impl Link {
    /// The link's name ([`LINK_NAMES`]).
    pub fn name(self) -> &'static str {
        LINK_NAMES[self as usize]
    }
}

/// A link's shape and its pose in frame 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkShape {
    /// Which link.
    pub link: Link,
    /// Its shape.
    pub shape: Shape,
    /// Its pose in frame 0.
    pub pose: Isometry3<f64>,
}

/// The links' shapes of one configuration: 4 without a rail, 5 with one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkShapes {
    items: [LinkShape; 5],
    len: usize,
}

impl LinkShapes {
    /// The shapes in [`Link`] order (the slider only with a rail).
    pub fn as_slice(&self) -> &[LinkShape] {
        &self.items[..self.len]
    }
}

fn shift(f: &Isometry3<f64>, x: f64, y: f64, z: f64) -> Isometry3<f64> {
    f * Translation3::new(x, y, z)
}

/// The arm's collision shapes of `chain` at `q`, in frame 0.
pub fn link_shapes(chain: &Chain, q: &Vector5<f64>) -> LinkShapes {
    let g = chain.model().geometry();
    let f = chain.frames(q);
    let b = f[0];
    // Frame C: B lowered by z_b (B itself without a rail).
    let c = if chain.rail().is_some() {
        Translation3::new(0.0, 0.0, -q[crate::chain::Z_B]) * b
    } else {
        b
    };
    // z of the capsules' local frame onto x of frames 2 and 3.
    let along_x = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    let r = TURNTABLE_RADIUS;
    let top = g.d1.max(r);
    let boxed = |h: [f64; 3]| Shape::Box {
        half_extents: Vector3::from(h),
    };
    let carriage = LinkShape {
        link: Link::Carriage,
        shape: boxed(CARRIAGE_HALF_EXTENTS),
        pose: shift(&c, 0.0, 0.0, -CARRIAGE_HALF_EXTENTS[2]),
    };
    let turntable = LinkShape {
        link: Link::Turntable,
        shape: Shape::Capsule {
            radius: r,
            half_length: 0.5 * (top - r),
        },
        pose: shift(&b, 0.0, 0.0, 0.5 * (top + r)),
    };
    let upper_arm = LinkShape {
        link: Link::UpperArm,
        shape: Shape::Capsule {
            radius: LINK_RADIUS,
            half_length: 0.5 * g.a2,
        },
        pose: shift(&f[2], 0.5 * g.a2, 0.0, 0.0) * along_x,
    };
    let forearm = LinkShape {
        link: Link::Forearm,
        shape: Shape::Capsule {
            radius: LINK_RADIUS,
            half_length: 0.5 * g.a3,
        },
        pose: shift(&f[3], 0.5 * g.a3, 0.0, 0.0) * along_x,
    };
    match chain.rail() {
        None => LinkShapes {
            items: [carriage, turntable, upper_arm, forearm, forearm],
            len: 4,
        },
        Some(_) => LinkShapes {
            items: [
                carriage,
                LinkShape {
                    link: Link::Slider,
                    shape: boxed(SLIDER_HALF_EXTENTS),
                    pose: shift(&b, 0.0, 0.0, -SLIDER_HALF_EXTENTS[2]),
                },
                turntable,
                upper_arm,
                forearm,
            ],
            len: 5,
        },
    }
}
