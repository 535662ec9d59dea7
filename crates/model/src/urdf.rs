//! URDF export of the model, for Pinocchio, MuJoCo, the Rerun viewer and ROS tools.
//!
//! The kinematic tree is the modified-DH chain of [`crate::kinematics`]: each URDF link frame
//! *is* the corresponding DH frame, so a link's pose in `chair` equals
//! [`crate::kinematics::frames`] and `end_effector` equals
//! [`crate::kinematics::tool_transform`] (the tests compose the parsed joints and check this).
//!
//! | link           | frame | parent joint | type      | origin (in parent)     | axis  |
//! |----------------|-------|--------------|-----------|------------------------|-------|
//! | `chair`        | 0     | (root)       |           |                        |       |
//! | `carriage`     | B     | `y_b`        | prismatic | identity               | 0 1 0 |
//! | `turntable`    | 1     | `theta1`     | revolute  | xyz 0 0 d1             | 0 0 1 |
//! | `upper_arm`    | 2     | `theta2`     | revolute  | rpy pi/2 0 0 (z2 = -y1)| 0 0 1 |
//! | `forearm`      | 3     | `theta3`     | revolute  | xyz a2 0 0             | 0 0 1 |
//! | `end_effector` | 4     | `tool`       | fixed     | xyz a3 0 0             |       |
//! | `payload`      | 4     | `payload_mount` | fixed  | identity (if a payload)|       |
//!
//! Inertials come from the model's bodies: the centre of mass as the inertial origin (no
//! rotation) and the full inertia tensor about it in the link axes. `chair` is the fixed root
//! and has no inertial (Pinocchio and KDL treat the root as fixed; ROS tools warn about a root
//! inertia), and `end_effector` is a massless frame on a fixed joint (MuJoCo's importer fuses
//! it into `forearm`). MuJoCo also needs every *moving* link's inertia diagonal to be positive:
//! the default model's are; a model with a point-mass body needs MuJoCo's `balanceinertia` or
//! `inertiafromgeom`. Joint limits, efforts and speeds are the model's; an angle without
//! finite limits becomes a `continuous` joint and an unbounded track gets ±1e6 m. Visuals are
//! plain boxes, cylinders and spheres. Numbers are printed in Rust's shortest round-trip form,
//! so parsing them back gives the model's values bit for bit.

use crate::chain::{Chain, S};
use crate::model::{Range, RigidBody, THETA1, THETA2, THETA3, Y_B};
use crate::track::Piece;
use std::fmt::Write as _;

/// Limit used for an unbounded prismatic joint, m (URDF needs numbers).
const UNBOUNDED_TRACK: f64 = 1e6;

fn inertial(out: &mut String, b: &RigidBody) {
    let [x, y, z] = b.com;
    let [ixx, iyy, izz, ixy, ixz, iyz] = b.inertia;
    let _ = writeln!(out, "    <inertial>");
    let _ = writeln!(out, "      <origin xyz=\"{x} {y} {z}\" rpy=\"0 0 0\"/>");
    let _ = writeln!(out, "      <mass value=\"{}\"/>", b.mass);
    let _ = writeln!(
        out,
        "      <inertia ixx=\"{ixx}\" ixy=\"{ixy}\" ixz=\"{ixz}\" iyy=\"{iyy}\" iyz=\"{iyz}\" izz=\"{izz}\"/>"
    );
    let _ = writeln!(out, "    </inertial>");
}

fn visual(out: &mut String, xyz: [f64; 3], rpy: [f64; 3], geometry: &str, material: &str) {
    let _ = writeln!(out, "    <visual>");
    let _ = writeln!(
        out,
        "      <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    );
    let _ = writeln!(out, "      <geometry>{geometry}</geometry>");
    let _ = writeln!(out, "      <material name=\"{material}\"/>");
    let _ = writeln!(out, "    </visual>");
}

/// `<limit>` of a joint: `(Some((lower, upper)) or None for continuous, effort, velocity)`.
type Limit = (Option<(f64, f64)>, f64, f64);

#[allow(clippy::too_many_arguments)]
fn joint(
    out: &mut String,
    name: &str,
    kind: &str,
    parent: &str,
    child: &str,
    xyz: [f64; 3],
    rpy: [f64; 3],
    axis: Option<[f64; 3]>,
    limit: Option<Limit>,
) {
    let _ = writeln!(out, "  <joint name=\"{name}\" type=\"{kind}\">");
    let _ = writeln!(out, "    <parent link=\"{parent}\"/>");
    let _ = writeln!(out, "    <child link=\"{child}\"/>");
    let _ = writeln!(
        out,
        "    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    );
    if let Some([x, y, z]) = axis {
        let _ = writeln!(out, "    <axis xyz=\"{x} {y} {z}\"/>");
    }
    if let Some((range, effort, velocity)) = limit {
        match range {
            Some((lo, hi)) => {
                let _ = writeln!(
                    out,
                    "    <limit lower=\"{lo}\" upper=\"{hi}\" effort=\"{effort}\" velocity=\"{velocity}\"/>"
                );
            }
            None => {
                let _ = writeln!(
                    out,
                    "    <limit effort=\"{effort}\" velocity=\"{velocity}\"/>"
                );
            }
        }
    }
    let _ = writeln!(out, "  </joint>");
}

/// The track drawn on `chair`: a bar along each line of it (on the straight track along +y0,
/// along the range of `y_b`, 6 cm past each end; 1 m round the origin when unbounded). Arcs are
/// not drawn (URDF has no curved primitive).
fn track_visuals(out: &mut String, c: &Chain) {
    if c.track().is_straight_y() {
        let track = c.position_limits()[S];
        let (mid, len) = if track.min.is_finite() && track.max.is_finite() {
            (track.mid(), track.span() + 0.12)
        } else {
            (0.0, 1.0)
        };
        visual(
            out,
            [0.0, mid, -0.05],
            [0.0; 3],
            &format!("<box size=\"0.04 {len} 0.02\"/>"),
            "rail",
        );
        return;
    }
    for p in c.track().pieces() {
        if let Piece::Line {
            length,
            start,
            cos_phi,
            sin_phi,
            ..
        } = p
        {
            // The bar's centre: start + (length / 2) t, t = (-sin phi, cos phi).
            let h = 0.5 * length;
            visual(
                out,
                [start.x - h * sin_phi, start.y + h * cos_phi, -0.05],
                [0.0, 0.0, sin_phi.atan2(*cos_phi)],
                &format!("<box size=\"0.04 {length} 0.02\"/>"),
                "rail",
            );
        }
    }
}

/// Why a chain has no URDF of the asked form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UrdfError {
    /// A track with arcs has no URDF joint that follows it.
    #[error(
        "the track has {arcs} arc(s): a URDF joint cannot follow a curved track; export the chain with its base fixed at arc length S with --track S (S in [{min}, {max}] m)"
    )]
    CurvedTrack {
        /// Arcs in the track.
        arcs: usize,
        /// Lowest `s`, m.
        min: f64,
        /// Highest `s`, m.
        max: f64,
    },
    /// The fixed base lies outside the track's range.
    #[error("--track {value}: must be in [{min}, {max}] m (the range of s)")]
    TrackOutOfRange {
        /// The asked arc length, m.
        value: f64,
        /// Lowest `s`, m.
        min: f64,
        /// Highest `s`, m.
        max: f64,
    },
}

/// How the carriage hangs from `chair`.
enum Mount {
    /// A prismatic joint along a straight track: the joint's name, its origin (start point and
    /// yaw), the range of `s`.
    Slide {
        name: &'static str,
        start: [f64; 2],
        yaw: f64,
        range: Range,
    },
    /// A fixed joint at one point of the track (`P(s)`, yaw `phi(s)`).
    Fixed { at: [f64; 2], yaw: f64 },
}

/// The chain as a URDF document (see the module docs for the tree, frames and inertials).
///
/// - The straight track along +y0 without a rail is the table above (joint `y_b`).
/// - A track of lines only (a G1 chain of lines is one straight line) is a prismatic joint `s`
///   whose origin is the track's start, turned by the carriage's yaw, axis `0 1 0` (the
///   tangent `y_B`).
/// - A track with arcs has no URDF joint: `track = Some(S)` exports the chain with the carriage
///   fixed at arc length `S` (joint `track_mount`, origin `P(S)`, yaw `phi(S)`); without it the
///   export is refused ([`UrdfError::CurvedTrack`]). `Some(S)` works on any track.
/// - A rail is a prismatic joint `z_b` (axis `0 0 1`) from `carriage` to the link `slider`
///   (the slider's inertial), which carries `theta1`.
pub fn to_urdf(c: &Chain, track: Option<f64>) -> Result<String, UrdfError> {
    let lim = c.position_limits()[S];
    let mount = match track {
        Some(s) => {
            if !(s.is_finite() && s >= lim.min && s <= lim.max) {
                return Err(UrdfError::TrackOutOfRange {
                    value: s,
                    min: lim.min,
                    max: lim.max,
                });
            }
            let t = c.track_point(s);
            Mount::Fixed {
                at: [t.p.x, t.p.y],
                yaw: t.phi(),
            }
        }
        None => {
            let pieces = c.track().pieces();
            let arcs = pieces
                .iter()
                .filter(|p| matches!(p, Piece::Arc { .. }))
                .count();
            if arcs > 0 {
                return Err(UrdfError::CurvedTrack {
                    arcs,
                    min: lim.min,
                    max: lim.max,
                });
            }
            match pieces.first() {
                Some(Piece::Line {
                    start,
                    cos_phi,
                    sin_phi,
                    ..
                }) if !c.track().is_straight_y() => Mount::Slide {
                    name: "s",
                    start: [start.x, start.y],
                    yaw: sin_phi.atan2(*cos_phi),
                    range: lim,
                },
                _ => Mount::Slide {
                    name: "y_b",
                    start: [0.0, 0.0],
                    yaw: 0.0,
                    range: lim,
                },
            }
        }
    };
    Ok(write(c, &mount))
}

fn write(c: &Chain, mount: &Mount) -> String {
    let m = c.model();
    let g = m.geometry();
    let lim = m.limits();
    let b = m.bodies();
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    match (mount, c.rail()) {
        (Mount::Slide { name: "y_b", .. }, None) => {
            let _ = writeln!(
                out,
                "<!-- wmra: 3R arm on a linear track (y_b along y of frame 0), modified DH frames. \
                 Generated by wmra_model::urdf::to_urdf; SI units. -->"
            );
        }
        _ => {
            let track = match mount {
                Mount::Slide { name, .. } => format!("a linear track ({name})"),
                Mount::Fixed { .. } => "a fixed point of its track".to_string(),
            };
            let rail = if c.rail().is_some() {
                ", a vertical rail (z_b)"
            } else {
                ""
            };
            let _ = writeln!(
                out,
                "<!-- wmra: 3R arm on {track}{rail}, modified DH frames. \
                 Generated by wmra_model::urdf::to_urdf; SI units. -->"
            );
        }
    }
    let _ = writeln!(out, "<robot name=\"wmra\">");
    for (name, rgba) in [
        ("rail", "0.35 0.35 0.38 1"),
        ("carriage", "0.2 0.4 0.8 1"),
        ("servo", "0.15 0.15 0.15 1"),
        ("link", "0.85 0.85 0.88 1"),
        ("tool", "0.9 0.3 0.1 1"),
    ] {
        let _ = writeln!(
            out,
            "  <material name=\"{name}\"><color rgba=\"{rgba}\"/></material>"
        );
    }

    let _ = writeln!(out, "  <link name=\"chair\">");
    track_visuals(&mut out, c);
    let _ = writeln!(out, "  </link>");

    let angle_limit = |i: usize| {
        let r = lim.position[i];
        let range = (r.min.is_finite() && r.max.is_finite()).then_some((r.min, r.max));
        (range, lim.effort[i], lim.velocity[i])
    };
    let kind = |i: usize| {
        if angle_limit(i).0.is_some() {
            "revolute"
        } else {
            "continuous"
        }
    };
    let bounded = |x: f64| x.clamp(-UNBOUNDED_TRACK, UNBOUNDED_TRACK);

    match mount {
        Mount::Slide {
            name,
            start,
            yaw,
            range,
        } => joint(
            &mut out,
            name,
            "prismatic",
            "chair",
            "carriage",
            [start[0], start[1], 0.0],
            [0.0, 0.0, *yaw],
            Some([0.0, 1.0, 0.0]),
            Some((
                Some((bounded(range.min), bounded(range.max))),
                lim.effort[Y_B],
                lim.velocity[Y_B],
            )),
        ),
        Mount::Fixed { at, yaw } => joint(
            &mut out,
            "track_mount",
            "fixed",
            "chair",
            "carriage",
            [at[0], at[1], 0.0],
            [0.0, 0.0, *yaw],
            None,
            None,
        ),
    }
    let _ = writeln!(out, "  <link name=\"carriage\">");
    inertial(&mut out, &b.carriage);
    visual(
        &mut out,
        [0.0, 0.0, -0.02],
        [0.0; 3],
        "<box size=\"0.1 0.08 0.04\"/>",
        "carriage",
    );
    let _ = writeln!(out, "  </link>");

    let arm_root = match c.rail() {
        None => "carriage",
        Some(rail) => {
            joint(
                &mut out,
                "z_b",
                "prismatic",
                "carriage",
                "slider",
                [0.0; 3],
                [0.0; 3],
                Some([0.0, 0.0, 1.0]),
                Some((
                    Some((rail.range.min, rail.range.max)),
                    rail.effort,
                    rail.velocity,
                )),
            );
            let _ = writeln!(out, "  <link name=\"slider\">");
            inertial(&mut out, &rail.slider);
            visual(
                &mut out,
                rail.slider.com,
                [0.0; 3],
                "<box size=\"0.08 0.08 0.04\"/>",
                "rail",
            );
            let _ = writeln!(out, "  </link>");
            "slider"
        }
    };

    joint(
        &mut out,
        "theta1",
        kind(THETA1),
        arm_root,
        "turntable",
        [0.0, 0.0, g.d1],
        [0.0; 3],
        Some([0.0, 0.0, 1.0]),
        Some(angle_limit(THETA1)),
    );
    let _ = writeln!(out, "  <link name=\"turntable\">");
    inertial(&mut out, &b.turntable);
    visual(
        &mut out,
        [0.0, 0.0, -0.5 * g.d1],
        [0.0; 3],
        &format!("<cylinder radius=\"0.05\" length=\"{}\"/>", g.d1),
        "servo",
    );
    let _ = writeln!(out, "  </link>");

    joint(
        &mut out,
        "theta2",
        kind(THETA2),
        "turntable",
        "upper_arm",
        [0.0; 3],
        [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
        Some([0.0, 0.0, 1.0]),
        Some(angle_limit(THETA2)),
    );
    let _ = writeln!(out, "  <link name=\"upper_arm\">");
    inertial(&mut out, &b.upper_arm);
    visual(
        &mut out,
        [0.5 * g.a2, 0.0, 0.0],
        [0.0; 3],
        &format!("<box size=\"{} 0.03 0.03\"/>", g.a2),
        "link",
    );
    let _ = writeln!(out, "  </link>");

    joint(
        &mut out,
        "theta3",
        kind(THETA3),
        "upper_arm",
        "forearm",
        [g.a2, 0.0, 0.0],
        [0.0; 3],
        Some([0.0, 0.0, 1.0]),
        Some(angle_limit(THETA3)),
    );
    let _ = writeln!(out, "  <link name=\"forearm\">");
    inertial(&mut out, &b.forearm);
    visual(
        &mut out,
        [0.5 * g.a3, 0.0, 0.0],
        [0.0; 3],
        &format!("<box size=\"{} 0.025 0.025\"/>", g.a3),
        "link",
    );
    let _ = writeln!(out, "  </link>");

    joint(
        &mut out,
        "tool",
        "fixed",
        "forearm",
        "end_effector",
        [g.a3, 0.0, 0.0],
        [0.0; 3],
        None,
        None,
    );
    let _ = writeln!(out, "  <link name=\"end_effector\">");
    visual(
        &mut out,
        [0.0; 3],
        [0.0; 3],
        "<sphere radius=\"0.012\"/>",
        "tool",
    );
    let _ = writeln!(out, "  </link>");

    if let Some(p) = &b.payload {
        joint(
            &mut out,
            "payload_mount",
            "fixed",
            "end_effector",
            "payload",
            [0.0; 3],
            [0.0; 3],
            None,
            None,
        );
        let _ = writeln!(out, "  <link name=\"payload\">");
        inertial(&mut out, p);
        visual(
            &mut out,
            p.com,
            [0.0; 3],
            "<sphere radius=\"0.02\"/>",
            "tool",
        );
        let _ = writeln!(out, "  </link>");
    }
    let _ = writeln!(out, "</robot>");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{frames, tool_transform};
    use crate::model::{Model, ModelParams, JOINT_NAMES, NDOF};
    use nalgebra::{Matrix4, Rotation3, Translation3, Unit, Vector3, Vector4};
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
    use std::collections::HashMap;

    fn config() -> Config {
        Config {
            cases: 256,
            rng_algorithm: RngAlgorithm::ChaCha,
            rng_seed: RngSeed::Fixed(0x0075_7264),
            failure_persistence: None,
            ..Config::default()
        }
    }

    fn urdf_of(m: &Model) -> String {
        to_urdf(&Chain::straight(m.clone()), None).expect("the straight track has a URDF")
    }

    fn nums(s: &str) -> Vec<f64> {
        s.split_whitespace()
            .map(|t| t.parse().expect("a number"))
            .collect()
    }

    fn v3(s: &str) -> [f64; 3] {
        let v = nums(s);
        assert_eq!(v.len(), 3, "{s}");
        [v[0], v[1], v[2]]
    }

    /// A parsed joint: parent, child, type, origin transform, axis.
    #[derive(Debug, Clone)]
    struct J {
        name: String,
        parent: String,
        kind: String,
        origin: Matrix4<f64>,
        axis: Vector3<f64>,
        limit: Option<(Option<f64>, Option<f64>, f64, f64)>,
    }

    fn parse(text: &str) -> (HashMap<String, J>, roxmltree::Document<'_>) {
        let doc = roxmltree::Document::parse(text).expect("well-formed XML");
        let mut by_child = HashMap::new();
        for j in doc.descendants().filter(|n| n.has_tag_name("joint")) {
            let attr = |tag: &str, a: &str| {
                j.children()
                    .find(|c| c.has_tag_name(tag))
                    .and_then(|c| c.attribute(a))
                    .map(str::to_string)
            };
            let xyz = v3(&attr("origin", "xyz").expect("origin xyz"));
            let rpy = v3(&attr("origin", "rpy").expect("origin rpy"));
            // URDF: R = Rz(yaw) Ry(pitch) Rx(roll).
            let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), rpy[2])
                * Rotation3::from_axis_angle(&Vector3::y_axis(), rpy[1])
                * Rotation3::from_axis_angle(&Vector3::x_axis(), rpy[0]);
            let origin =
                Translation3::new(xyz[0], xyz[1], xyz[2]).to_homogeneous() * rot.to_homogeneous();
            let axis = attr("axis", "xyz").map_or(Vector3::x(), |a| Vector3::from(v3(&a)));
            let limit = j.children().find(|c| c.has_tag_name("limit")).map(|l| {
                let f = |a: &str| l.attribute(a).map(|v| v.parse::<f64>().expect("number"));
                (
                    f("lower"),
                    f("upper"),
                    f("effort").expect("effort"),
                    f("velocity").expect("velocity"),
                )
            });
            let child = attr("child", "link").expect("child");
            by_child.insert(
                child,
                J {
                    name: j.attribute("name").expect("name").to_string(),
                    parent: attr("parent", "link").expect("parent"),
                    kind: j.attribute("type").expect("type").to_string(),
                    origin,
                    axis,
                    limit,
                },
            );
        }
        (by_child, doc)
    }

    /// Pose of `link` in the root for joint values by name.
    fn pose(joints: &HashMap<String, J>, link: &str, q: &HashMap<&str, f64>) -> Matrix4<f64> {
        let Some(j) = joints.get(link) else {
            return Matrix4::identity();
        };
        let parent = pose(joints, &j.parent, q);
        let v = q.get(j.name.as_str()).copied().unwrap_or(0.0);
        let motion = match j.kind.as_str() {
            "revolute" | "continuous" => {
                Rotation3::from_axis_angle(&Unit::new_normalize(j.axis), v).to_homogeneous()
            }
            "prismatic" => Translation3::from(j.axis * v).to_homogeneous(),
            _ => Matrix4::identity(),
        };
        parent * j.origin * motion
    }

    fn by_name(q: &Vector4<f64>) -> HashMap<&'static str, f64> {
        (0..NDOF).map(|i| (JOINT_NAMES[i], q[i])).collect()
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn urdf_chain_is_the_dh_chain(
            q in (-3.2..3.2, -3.2..3.2, -3.2..3.2, -1.0..1.0f64).prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d)),
        ) {
            let m = Model::default();
            let text = urdf_of(&m);
            let (joints, _doc) = parse(&text);
            let qn = by_name(&q);
            let ee = pose(&joints, "end_effector", &qn);
            prop_assert!((ee - tool_transform(&m, &q)).abs().max() < 1e-12);
            let f = frames(&m, &q);
            for (k, link) in ["carriage", "turntable", "upper_arm", "forearm", "end_effector"].iter().enumerate() {
                let t = pose(&joints, link, &qn);
                prop_assert!((t - f[k].to_homogeneous()).abs().max() < 1e-12, "{link}");
            }
        }
    }

    #[test]
    fn names_limits_and_inertials_are_the_models() {
        let m = Model::default();
        let text = urdf_of(&m);
        let (joints, doc) = parse(&text);
        let links: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("link"))
            .filter_map(|n| n.attribute("name"))
            .collect();
        assert_eq!(
            links,
            [
                "chair",
                "carriage",
                "turntable",
                "upper_arm",
                "forearm",
                "end_effector"
            ]
        );
        let expect = [
            ("carriage", "y_b", "prismatic", "chair", Y_B),
            ("turntable", "theta1", "revolute", "carriage", THETA1),
            ("upper_arm", "theta2", "revolute", "turntable", THETA2),
            ("forearm", "theta3", "revolute", "upper_arm", THETA3),
        ];
        for (child, name, kind, parent, i) in expect {
            let j = &joints[child];
            assert_eq!(
                (j.name.as_str(), j.kind.as_str(), j.parent.as_str()),
                (name, kind, parent)
            );
            let r = m.limits().position[i];
            let (lo, hi, effort, velocity) = j.limit.expect("limits");
            assert_eq!((lo, hi), (Some(r.min), Some(r.max)), "{name}");
            assert_eq!(
                (effort, velocity),
                (m.limits().effort[i], m.limits().velocity[i])
            );
        }
        assert_eq!(joints["carriage"].axis, Vector3::y());
        assert_eq!(joints["end_effector"].kind, "fixed");
        assert_eq!(joints["end_effector"].name, "tool");
        // Inertials: exactly the bodies, on every moving link; none on chair / end_effector.
        let b = m.bodies();
        for (link, body) in [
            ("carriage", b.carriage),
            ("turntable", b.turntable),
            ("upper_arm", b.upper_arm),
            ("forearm", b.forearm),
        ] {
            let node = doc
                .descendants()
                .find(|n| n.has_tag_name("link") && n.attribute("name") == Some(link))
                .expect("link");
            let inertial = node
                .children()
                .find(|c| c.has_tag_name("inertial"))
                .expect("inertial");
            let child = |t: &str| inertial.children().find(|c| c.has_tag_name(t)).expect(t);
            assert_eq!(v3(child("origin").attribute("xyz").expect("xyz")), body.com);
            let mass: f64 = child("mass")
                .attribute("value")
                .expect("mass")
                .parse()
                .expect("number");
            assert_eq!(mass, body.mass);
            assert!(mass > 0.0);
            let inertia = child("inertia");
            let get = |a: &str| -> f64 { inertia.attribute(a).expect(a).parse().expect("number") };
            let [ixx, iyy, izz, ixy, ixz, iyz] = body.inertia;
            assert_eq!(
                [
                    get("ixx"),
                    get("iyy"),
                    get("izz"),
                    get("ixy"),
                    get("ixz"),
                    get("iyz")
                ],
                [ixx, iyy, izz, ixy, ixz, iyz]
            );
            assert!(
                ixx > 0.0 && iyy > 0.0 && izz > 0.0,
                "MuJoCo needs a positive diagonal on {link}"
            );
            assert!(
                node.children().any(|c| c.has_tag_name("visual")),
                "{link} has a visual"
            );
        }
        for link in ["chair", "end_effector"] {
            let node = doc
                .descendants()
                .find(|n| n.has_tag_name("link") && n.attribute("name") == Some(link))
                .expect("link");
            assert!(
                !node.children().any(|c| c.has_tag_name("inertial")),
                "{link}"
            );
        }
    }

    #[test]
    fn payload_is_a_fixed_link_on_the_end_effector() {
        let mut p = ModelParams::default();
        p.bodies.payload = Some(RigidBody::solid_box(
            0.2,
            [0.01, 0.0, 0.0],
            [0.04, 0.04, 0.04],
        ));
        let m = Model::new(p).expect("valid");
        let text = urdf_of(&m);
        let (joints, doc) = parse(&text);
        let j = &joints["payload"];
        assert_eq!(
            (j.name.as_str(), j.kind.as_str(), j.parent.as_str()),
            ("payload_mount", "fixed", "end_effector")
        );
        let node = doc
            .descendants()
            .find(|n| n.has_tag_name("link") && n.attribute("name") == Some("payload"))
            .expect("payload link");
        let mass = node
            .descendants()
            .find(|c| c.has_tag_name("mass"))
            .and_then(|c| c.attribute("value"))
            .expect("mass");
        assert_eq!(mass, "0.2");
        // Its frame is the tool frame.
        let q = Vector4::new(0.3, 0.2, 0.9, 0.1);
        let t = pose(&joints, "payload", &by_name(&q));
        assert!((t - tool_transform(&m, &q)).abs().max() < 1e-12);
    }

    #[test]
    fn unbounded_joints_become_continuous() {
        let m = Model::default().without_limits();
        let text = urdf_of(&m);
        let (joints, _) = parse(&text);
        for child in ["turntable", "upper_arm", "forearm"] {
            assert_eq!(joints[child].kind, "continuous");
            let (lo, hi, _, _) = joints[child].limit.expect("effort and velocity");
            assert_eq!((lo, hi), (None, None));
        }
        let (lo, hi, _, _) = joints["carriage"].limit.expect("track");
        assert_eq!((lo, hi), (Some(-UNBOUNDED_TRACK), Some(UNBOUNDED_TRACK)));
    }

    fn chair_chain(rail: bool) -> Chain {
        use crate::chain::{ChainConfig, RailConfig};
        Chain::new(ChainConfig {
            model: crate::model::ModelConfig::default(),
            track: Some(crate::track::Track::around_the_chair()),
            rail: rail.then_some(RailConfig {
                z_m: [-0.4, 0.3],
                velocity: None,
                effort: None,
                slider: None,
            }),
        })
        .expect("valid chain")
    }

    /// Joint values by URDF name for chain coordinates (the track's joint is fixed here).
    fn chain_names(c: &Chain, q: &nalgebra::Vector5<f64>) -> HashMap<&'static str, f64> {
        let mut m: HashMap<&str, f64> = ["theta1", "theta2", "theta3"]
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, q[i]))
            .collect();
        m.insert("s", q[S]);
        m.insert("y_b", q[S]);
        if c.rail().is_some() {
            m.insert("z_b", q[crate::chain::Z_B]);
        }
        m
    }

    proptest! {
        #![proptest_config(Config { cases: 64, ..config() })]

        #[test]
        fn a_chain_fixed_at_s_is_the_chains_frames(
            th in (-3.2..3.2, -3.2..3.2, -3.2..3.2f64),
            s_frac in 0.0..1.0f64,
            z in -0.4..0.3f64,
            rail in proptest::bool::ANY,
        ) {
            let c = chair_chain(rail);
            let s = s_frac * c.track().length();
            let q = nalgebra::Vector5::new(th.0, th.1, th.2, s, if rail { z } else { 0.0 });
            let text = to_urdf(&c, Some(s)).expect("a fixed base has a URDF");
            let (joints, _doc) = parse(&text);
            let qn = chain_names(&c, &q);
            let f = c.frames(&q);
            let links = if rail {
                ["slider", "turntable", "upper_arm", "forearm", "end_effector"]
            } else {
                ["carriage", "turntable", "upper_arm", "forearm", "end_effector"]
            };
            for (k, link) in links.iter().enumerate() {
                let t = pose(&joints, link, &qn);
                prop_assert!((t - f[k].to_homogeneous()).abs().max() < 1e-12, "{link}");
            }
        }
    }

    #[test]
    fn a_curved_track_is_refused_without_a_fixed_base() {
        let c = chair_chain(false);
        let err = to_urdf(&c, None).expect_err("arcs");
        let text = err.to_string();
        assert!(
            text.contains("2 arc(s)") && text.contains("--track S"),
            "{text}"
        );
        let err = to_urdf(&c, Some(2.0)).expect_err("beyond L");
        assert!(
            err.to_string().contains("--track 2: must be in [0, 1.694"),
            "{err}"
        );
        assert!(to_urdf(&c, Some(f64::NAN)).is_err());
    }

    #[test]
    fn a_straight_track_elsewhere_and_a_rail_are_prismatic_joints() {
        use crate::chain::{ChainConfig, RailConfig};
        use crate::track::{SegmentConfig, TrackConfig};
        let c = Chain::new(ChainConfig {
            model: crate::model::ModelConfig::default(),
            track: Some(TrackConfig {
                segment: vec![SegmentConfig::Line {
                    from: [0.1, -0.2],
                    to: [0.5, 0.1],
                }],
            }),
            rail: Some(RailConfig {
                z_m: [-0.3, 0.2],
                velocity: None,
                effort: Some(70.0),
                slider: None,
            }),
        })
        .expect("valid");
        let text = to_urdf(&c, None).expect("a line has a URDF");
        let (joints, _) = parse(&text);
        assert_eq!(
            (
                joints["carriage"].name.as_str(),
                joints["carriage"].kind.as_str()
            ),
            ("s", "prismatic")
        );
        assert_eq!(
            (
                joints["slider"].name.as_str(),
                joints["slider"].kind.as_str()
            ),
            ("z_b", "prismatic")
        );
        let (lo, hi, effort, _) = joints["slider"].limit.expect("rail limits");
        assert_eq!((lo, hi, effort), (Some(-0.3), Some(0.2), 70.0));
        let (lo, hi, _, _) = joints["carriage"].limit.expect("track limits");
        assert_eq!((lo, hi), (Some(0.0), Some(0.5)));
        for q in [
            nalgebra::Vector5::new(0.3, 0.4, 1.0, 0.2, 0.1),
            nalgebra::Vector5::new(2.0, 1.2, 0.3, 0.45, -0.25),
        ] {
            let qn = chain_names(&c, &q);
            let f = c.frames(&q);
            let t = pose(&joints, "end_effector", &qn);
            assert!((t - f[4].to_homogeneous()).abs().max() < 1e-12);
        }
    }
}
