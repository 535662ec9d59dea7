//! The built-in scene: the wheelchair and a seated adult in the chair frame of
//! `docs/model.md` (origin on the right armrest's top at the track's rear end, x0 to the
//! user's right, y0 forward, z0 up; armrest tops at z = 0, floor at z = -0.70 m).
//!
//! The chair is fixed (metres); the user scales with stature `H`. Standing heights and
//! segment lengths are Drillis & Contini's fractions of `H` (Winter, *Biomechanics and Motor
//! Control of Human Movement*, 4th ed., Fig. 4.1); the seated pose puts the hip joint
//! `0.05 H` above the seat (a sitting height of `0.52 H`) and the trunk upright, so a height
//! `f H` standing is `SEAT_TOP + (0.05 + f - 0.530) H` seated. Segment radii are round
//! fractions of `H` from adult male circumferences and breadths (see `docs/model.md`).

use super::{Group, Obstacle, Shape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The armrests: the track's support, allowed contacts of the parts riding the track.
pub const ARMRESTS: [&str; 2] = ["right_armrest", "left_armrest"];

/// Top of the seat cushion, m.
pub const SEAT_TOP: f64 = -0.28;
/// The user's mid-sagittal plane, m (midway between the armrest tracks).
pub const CENTRE_X: f64 = -0.25;
/// Front face of the backrest, m.
pub const BACKREST_FRONT: f64 = -0.06;

// Drillis & Contini, fractions of stature (standing).
const SHOULDER: f64 = 0.818;
const CHIN: f64 = 0.870;
const EYE: f64 = 0.936;
const HIP: f64 = 0.530;
const UPPER_ARM: f64 = 0.186;
const FOREARM: f64 = 0.146;
const HAND: f64 = 0.108;
const THIGH: f64 = 0.245;
const SHANK: f64 = 0.246;
const FOOT_LENGTH: f64 = 0.152;
const FOOT_WIDTH: f64 = 0.055;
const FOOT_HEIGHT: f64 = 0.039;
const HIP_WIDTH: f64 = 0.191;

// Seated pose and radii (fractions of stature).
/// Hip joint above the seat: sitting height 0.52 H minus the standing vertex-to-hip 0.47 H.
const HIP_ABOVE_SEAT: f64 = 0.050;
/// Hip joint ahead of the backrest (buttock depth).
const HIP_AHEAD_OF_BACKREST: f64 = 0.068;
/// The mouth 40 % of the way from the chin to the eyes.
const MOUTH: f64 = CHIN + 0.4 * (EYE - CHIN);
/// Head: a sphere from the chin to the vertex.
const HEAD_RADIUS: f64 = 0.5 * (1.0 - CHIN);
const HEAD_CENTRE: f64 = 0.5 * (1.0 + CHIN);
const NECK_RADIUS: f64 = 0.034;
const TORSO_DEPTH: f64 = 0.140;
/// Shoulder joints: half the biacromial breadth (0.229 H) less the joint's depth.
const SHOULDER_HALF_SPACING: f64 = 0.090;
const ELBOW_HALF_SPACING: f64 = 0.071;
const ELBOW_AHEAD: f64 = 0.030;
const WRIST_HALF_SPACING: f64 = 0.060;
const HIP_HALF_SPACING: f64 = 0.25 * HIP_WIDTH;
const UPPER_ARM_RADIUS: f64 = 0.026;
const FOREARM_RADIUS: f64 = 0.023;
const HAND_RADIUS: f64 = 0.017;
const THIGH_RADIUS: f64 = 0.051;
const SHANK_RADIUS: f64 = 0.034;
/// The shanks lean forward from the knee by this angle from the vertical, rad (25 deg).
const SHANK_LEAN: f64 = 25.0 * std::f64::consts::PI / 180.0;

/// Seated height in frame 0 of a standing height fraction `f` for stature `h`.
fn seated_z(f: f64, h: f64) -> f64 {
    SEAT_TOP + (HIP_ABOVE_SEAT + f - HIP) * h
}

fn hip_y(h: f64) -> f64 {
    BACKREST_FRONT + HIP_AHEAD_OF_BACKREST * h
}

fn head_centre(h: f64) -> Vector3<f64> {
    Vector3::new(CENTRE_X, hip_y(h), seated_z(HEAD_CENTRE, h))
}

/// The mouth of a user of stature `h`: the point of the head's sphere at the mouth's height,
/// straight ahead of the head's centre.
pub fn mouth(h: f64) -> Vector3<f64> {
    let dz = (HEAD_CENTRE - MOUTH) * h;
    let dy = ((HEAD_RADIUS * h).powi(2) - dz * dz).sqrt();
    head_centre(h) + Vector3::new(0.0, dy, -dz)
}

fn boxed(name: &str, group: Group, lo: [f64; 3], hi: [f64; 3]) -> Obstacle {
    let (lo, hi) = (Vector3::from(lo), Vector3::from(hi));
    let c = 0.5 * (lo + hi);
    Obstacle {
        name: name.into(),
        shape: Shape::Box {
            half_extents: 0.5 * (hi - lo),
        },
        pose: Isometry3::from_parts(Translation3::from(c), UnitQuaternion::identity()),
        group,
    }
}

/// A capsule of radius `r` round the segment from `a` to `b`.
fn capsule(name: &str, a: Vector3<f64>, b: Vector3<f64>, r: f64) -> Obstacle {
    let d = b - a;
    let len = d.norm();
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
        if d.z < 0.0 {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        } else {
            UnitQuaternion::identity()
        }
    });
    Obstacle {
        name: name.into(),
        shape: Shape::Capsule {
            radius: r,
            half_length: 0.5 * len,
        },
        pose: Isometry3::from_parts(Translation3::from(0.5 * (a + b)), rotation),
        group: Group::User,
    }
}

fn wheel(name: &str, x: f64) -> Obstacle {
    Obstacle {
        name: name.into(),
        shape: Shape::Cylinder {
            radius: 0.30,
            half_height: 0.015,
        },
        // Axle along x0 (Ry(90 deg) maps the cylinder's z onto x), 0.30 m above the floor.
        pose: Isometry3::from_parts(
            Translation3::new(x, 0.0, -0.40),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        ),
        group: Group::Chair,
    }
}

/// The chair and its user of stature `h` (m).
pub fn obstacles(h: f64) -> Vec<Obstacle> {
    let chair = Group::Chair;
    let mut out = vec![
        boxed(
            "seat",
            chair,
            [-0.45, -0.06, -0.36],
            [-0.05, 0.40, SEAT_TOP],
        ),
        boxed(
            "backrest",
            chair,
            [-0.44, BACKREST_FRONT - 0.04, SEAT_TOP],
            [-0.06, BACKREST_FRONT, 0.20],
        ),
        boxed(ARMRESTS[0], chair, [-0.05, -0.04, -0.06], [0.05, 0.56, 0.0]),
        boxed(
            ARMRESTS[1],
            chair,
            [-0.55, -0.04, -0.06],
            [-0.45, 0.56, 0.0],
        ),
        wheel("right_wheel", 0.085),
        wheel("left_wheel", -0.585),
    ];
    let y_hip = hip_y(h);
    let z_hip = seated_z(HIP, h);
    let z_shoulder = seated_z(SHOULDER, h);
    let z_chin = seated_z(CHIN, h);
    out.push(Obstacle {
        name: "head".into(),
        shape: Shape::Sphere {
            radius: HEAD_RADIUS * h,
        },
        pose: Isometry3::from_parts(
            Translation3::from(head_centre(h)),
            UnitQuaternion::identity(),
        ),
        group: Group::User,
    });
    out.push(capsule(
        "neck",
        Vector3::new(CENTRE_X, y_hip, z_shoulder),
        Vector3::new(CENTRE_X, y_hip, z_chin),
        NECK_RADIUS * h,
    ));
    let half_w = 0.5 * HIP_WIDTH * h;
    out.push(boxed(
        "torso",
        Group::User,
        [CENTRE_X - half_w, BACKREST_FRONT, SEAT_TOP],
        [
            CENTRE_X + half_w,
            BACKREST_FRONT + TORSO_DEPTH * h,
            z_shoulder,
        ],
    ));
    let mut footrest_y = [f64::INFINITY, f64::NEG_INFINITY];
    let mut foot_bottom = 0.0;
    for (side, sign) in [("right", 1.0), ("left", -1.0)] {
        let x = |f: f64| CENTRE_X + sign * f * h;
        let shoulder = Vector3::new(x(SHOULDER_HALF_SPACING), y_hip, z_shoulder);
        let (dx, dy) = (
            (SHOULDER_HALF_SPACING - ELBOW_HALF_SPACING) * h,
            ELBOW_AHEAD * h,
        );
        let drop = ((UPPER_ARM * h).powi(2) - dx * dx - dy * dy)
            .max(0.0)
            .sqrt();
        let elbow = Vector3::new(x(ELBOW_HALF_SPACING), y_hip + dy, z_shoulder - drop);
        // The wrist rests on the thigh.
        let z_wrist = z_hip + (THIGH_RADIUS + FOREARM_RADIUS) * h;
        let (dx, dz) = (
            (ELBOW_HALF_SPACING - WRIST_HALF_SPACING) * h,
            z_wrist - elbow.z,
        );
        let ahead = ((FOREARM * h).powi(2) - dx * dx - dz * dz).max(0.0).sqrt();
        let wrist = Vector3::new(x(WRIST_HALF_SPACING), elbow.y + ahead, z_wrist);
        let hand_z = z_hip + (THIGH_RADIUS + HAND_RADIUS) * h;
        let hand_a = Vector3::new(wrist.x, wrist.y, hand_z);
        let hand_b = hand_a + Vector3::new(0.0, HAND * h, 0.0);
        let hip = Vector3::new(x(HIP_HALF_SPACING), y_hip, z_hip);
        let knee = hip + Vector3::new(0.0, THIGH * h, 0.0);
        let ankle = knee + SHANK * h * Vector3::new(0.0, SHANK_LEAN.sin(), -SHANK_LEAN.cos());
        let (heel, toe) = (
            ankle.y - 0.25 * FOOT_LENGTH * h,
            ankle.y + 0.75 * FOOT_LENGTH * h,
        );
        foot_bottom = ankle.z - FOOT_HEIGHT * h;
        footrest_y = [
            footrest_y[0].min(heel - 0.02),
            footrest_y[1].max(toe + 0.02),
        ];
        let fw = 0.5 * FOOT_WIDTH * h;
        let foot = boxed(
            &format!("{side}_foot"),
            Group::User,
            [ankle.x - fw, heel, foot_bottom],
            [ankle.x + fw, toe, ankle.z],
        );
        out.extend([
            capsule(
                &format!("{side}_upper_arm"),
                shoulder,
                elbow,
                UPPER_ARM_RADIUS * h,
            ),
            capsule(&format!("{side}_forearm"), elbow, wrist, FOREARM_RADIUS * h),
            capsule(&format!("{side}_hand"), hand_a, hand_b, HAND_RADIUS * h),
            capsule(&format!("{side}_thigh"), hip, knee, THIGH_RADIUS * h),
            capsule(&format!("{side}_shank"), knee, ankle, SHANK_RADIUS * h),
            foot,
        ]);
    }
    out.push(boxed(
        "footrest",
        chair,
        [CENTRE_X - 0.17, footrest_y[0], foot_bottom - 0.02],
        [CENTRE_X + 0.17, footrest_y[1], foot_bottom],
    ));
    out
}
