use super::*;
use crate::chain::ik::{solve, ChainPolicy};
use crate::chain::workspace::Chair;
use crate::chain::Chain;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

fn home() -> Vector5<f64> {
    Vector5::new(FRAC_PI_2, FRAC_PI_4, FRAC_PI_2, 0.0, 0.0)
}

fn refused(text: &str, field: &str) {
    let err = Chain::from_toml_str(text).expect_err(text);
    assert!(err.to_string().contains(field), "{field} not in: {err}");
}

#[test]
fn the_default_scene_is_every_models_scene() {
    let c = Chain::from_toml_str("[geometry]\nd1 = 0.1\na2 = 0.15\na3 = 0.16\n").expect("ok");
    assert_eq!(c.scene(), &Scene::default());
    assert_eq!(Chain::default().scene(), &Scene::default());
    let s = c.scene();
    assert_eq!(s.obstacles().len(), 22);
    assert_eq!(s.required_clearance(), 0.02);
    assert_eq!(s.stature(), Some(1.75));
    // The allowed contacts: the riders of the track against the armrests, nothing else.
    let allowed: usize = (0..s.obstacles().len())
        .map(|j| {
            [
                Link::Carriage,
                Link::Slider,
                Link::Turntable,
                Link::UpperArm,
                Link::Forearm,
            ]
            .iter()
            .filter(|l| s.is_allowed(**l, j))
            .count()
        })
        .sum();
    assert_eq!(allowed, 6);
    assert_eq!(s.pairs(&c, &home()).len(), 4 * 22 - 4);
}

#[test]
fn the_head_holds_the_mouth_of_the_chair_frame() {
    let mouth = Scene::default().mouth().expect("built-in user");
    let docs = Chair::default().mouth;
    assert!((mouth - docs).norm() < 0.02, "{mouth} vs {docs}");
    // A taller user's mouth is higher.
    let tall = Chain::from_toml_str("[user]\nstature = 1.90\n").expect("ok");
    assert!(tall.scene().mouth().expect("user").z > mouth.z + 0.05);
}

#[test]
fn home_and_the_readme_goal_are_clear_of_the_scene() {
    let c = Chain::default();
    let s = c.scene();
    let at_home = s.clearance(&c, &home()).expect("obstacles");
    assert!(at_home.distance > s.required_clearance(), "{at_home:?}");
    let goal = Vector3::new(0.20, 0.30, 0.25);
    for policy in [
        ChainPolicy::Nearest { s: 0.0, z_b: 0.0 },
        ChainPolicy::Manipulability,
    ] {
        let q = solve(&c, &goal, &policy, true).expect("reachable");
        let cl = s.clearance(&c, &q).expect("obstacles");
        assert!(cl.distance > s.required_clearance(), "{policy:?}: {cl:?}");
    }
    // A goal inside a seated user's chest, (-0.15, 0.10, 0.30) m, lies inside the torso.
    let chest = Vector3::new(-0.15, 0.10, 0.30);
    let torso = s
        .obstacles()
        .iter()
        .find(|o| o.name == "torso")
        .expect("torso");
    let local = torso.pose.inverse_transform_point(&chest.into());
    let Shape::Box { half_extents } = torso.shape else {
        panic!("torso is a box")
    };
    assert!((0..3).all(|i| local[i].abs() < half_extents[i]));
}

#[test]
fn clearance_is_the_smallest_pair() {
    let c = Chain::default();
    let s = c.scene();
    let q = Vector5::new(2.8, 0.3, 1.2, 0.25, 0.0);
    let best = s.clearance(&c, &q).expect("obstacles");
    let min = s
        .pairs(&c, &q)
        .into_iter()
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
        .expect("pairs");
    assert!(
        (best.distance - min.distance).abs() < 1e-12,
        "{best:?} vs {min:?}"
    );
    // The tool in the user's chest: a penetration, with its depth.
    let chest = Vector3::new(-0.15, 0.10, 0.30);
    let q = solve(&c, &chest, &ChainPolicy::Nearest { s: 0.1, z_b: 0.0 }, true).expect("reachable");
    let hit = s.clearance(&c, &q).expect("obstacles");
    assert!(hit.distance < -0.02, "{hit:?}");
    assert_eq!(hit.obstacle, "torso");
}

#[test]
fn a_file_obstacle_is_measured() {
    let text = r#"
        [scene]
        clearance = 0.03
        [[obstacle]]
        name = "cup"
        shape = "cylinder"
        radius = 0.04
        half_height = 0.06
        pose = { xyz = [0.0, -0.007, 0.41], rpy = [0.0, 0.0, 0.0] }
        [[obstacle]]
        name = "tray"
        shape = "box"
        half_extents = [0.2, 0.15, 0.01]
        pose.xyz = [-0.25, 0.45, 0.05]
    "#;
    let c = Chain::from_toml_str(text).expect("loads");
    let s = c.scene();
    assert_eq!(s.obstacles().len(), 24);
    assert_eq!(s.required_clearance(), 0.03);
    let cup = s.obstacles().iter().find(|o| o.name == "cup").expect("cup");
    assert_eq!(cup.group, Group::File);
    let cl = s.clearance(&c, &home()).expect("obstacles");
    assert_eq!(cl.obstacle, "cup");
    // The cup's bottom (z = 0.35) over the tool: the forearm's cap below it.
    let tool = c.tool_position(&home());
    let expected = 0.35 - tool.z - links::LINK_RADIUS;
    assert!(
        (cl.distance - expected).abs() < 1e-9,
        "{cl:?} vs {expected}"
    );
    // Without the built-in scene only the file's obstacles are left.
    let bare = Chain::from_toml_str(&format!("{text}\n")).expect("ok");
    assert!(bare.scene().stature().is_some());
    let only = Chain::from_toml_str(
        "[scene]\ndefault = false\n[[obstacle]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.05\npose.xyz = [0.0, 0.3, 0.2]\n",
    )
    .expect("ok");
    assert_eq!(only.scene().obstacles().len(), 1);
    assert_eq!(only.scene().mouth(), None);
    let empty = Chain::from_toml_str("[scene]\ndefault = false\n").expect("ok");
    assert_eq!(empty.scene().clearance(&empty, &home()), None);
}

#[test]
fn bad_scene_fields_are_refused_naming_them() {
    let cap = "[[obstacle]]\nname = \"a\"\nshape = \"capsule\"\nhalf_length = 0.1\n";
    refused(
        &format!("{cap}radius = -0.1\n"),
        "obstacle[0].radius = -0.1 is invalid: must be > 0",
    );
    refused(&format!("{cap}radius = nan\n"), "obstacle[0].radius = NaN");
    refused(
        &format!("{cap}radius = 0.1\npose.xyz = [0.0, nan, 0.0]\n"),
        "obstacle[0].pose.xyz[1] = NaN is invalid: must be finite",
    );
    refused(
        &format!("{cap}radius = 0.1\npose.rpy = [0.0, 0.0, inf]\n"),
        "obstacle[0].pose.rpy[2]",
    );
    refused(
        &format!(
            "{cap}radius = 0.1\n{}radius = 0.1\n",
            cap.replace("\"a\"", "\"b\"")
        )
        .replace(
            "[[obstacle]]\nname = \"b\"\nshape = \"capsule\"\nhalf_length = 0.1\n",
            "[[obstacle]]\nname = \"b\"\nshape = \"sphere\"\nhalf_length = 0.1\n",
        ),
        "obstacle[1].half_length",
    );
    refused(
        &format!("{cap}radius = 0.1\n{cap}radius = 0.2\n"),
        "obstacle[1].name = \"a\" is invalid: must be unique (obstacle[0] has this name)",
    );
    refused(
        "[[obstacle]]\nname = \"seat\"\nshape = \"sphere\"\nradius = 0.1\n",
        "obstacle[0].name = \"seat\" is invalid: must be unique (the built-in scene has this name)",
    );
    refused(
        "[[obstacle]]\nname = \"cone\"\nshape = \"cone\"\nradius = 0.1\n",
        "obstacle[0].shape = \"cone\" is invalid: must be box, capsule, sphere or cylinder",
    );
    refused(
        "[[obstacle]]\nname = \"b\"\nshape = \"box\"\n",
        "obstacle[0].half_extents",
    );
    refused(
        "[[obstacle]]\nname = \"b\"\nshape = \"box\"\nhalf_extents = [0.1, 0.0, 0.1]\n",
        "obstacle[0].half_extents[1] = 0 is invalid: must be > 0",
    );
    refused(
        "[[obstacle]]\nname = \"b\"\nshape = \"sphere\"\nradius = 0.1\ncolour = 3\n",
        "colour",
    );
    refused("[user]\nstature = 3.0\n", "user.stature = 3 is invalid");
    refused(
        "[scene]\nclearance = -0.01\n",
        "scene.clearance = -0.01 is invalid: must be >= 0",
    );
    refused("[scene]\nmargin = 0.01\n", "margin");
    refused("obstacle = 3\n", "obstacle");
}

#[test]
fn the_scene_takes_no_part_in_the_dynamics() {
    let plain = Chain::default();
    let other =
        Chain::from_toml_str("[scene]\ndefault = false\n[user]\nstature = 1.5\n").expect("ok");
    let q = Vector5::new(0.3, 0.4, 0.9, 0.2, 0.0);
    assert_eq!(plain.tool_position(&q), other.tool_position(&q));
    assert_eq!(plain.model(), other.model());
    assert_eq!(plain.track(), other.track());
}
