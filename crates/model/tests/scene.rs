//! Properties of the scene's distances (`wmra_model::scene`) on every example model, and the
//! model file example of `docs/model.md` with its extra obstacle.

mod common;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector5};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use wmra_model::chain::Chain;
use wmra_model::scene::{signed_distance, Shape};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn models() -> Vec<Chain> {
    vec![
        Chain::default(),
        Chain::from_file(&root().join("examples/models/around-chair.toml")).expect("loads"),
        Chain::from_file(&root().join("examples/models/around-chair-rail.toml")).expect("loads"),
    ]
}

fn shape() -> impl Strategy<Value = Shape> {
    prop_oneof![
        (0.01..0.3f64, 0.01..0.3f64, 0.01..0.3f64).prop_map(|(x, y, z)| Shape::Box {
            half_extents: Vector3::new(x, y, z)
        }),
        (0.01..0.2f64).prop_map(|radius| Shape::Sphere { radius }),
        (0.01..0.1f64, 0.0..0.3f64).prop_map(|(radius, half_length)| Shape::Capsule {
            radius,
            half_length
        }),
        (0.01..0.3f64, 0.01..0.2f64).prop_map(|(radius, half_height)| Shape::Cylinder {
            radius,
            half_height
        }),
    ]
}

fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (
        prop::array::uniform3(-0.6..0.6f64),
        prop::array::uniform3(-3.2..3.2f64),
    )
        .prop_map(|(t, r)| {
            Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
            )
        })
}

fn in_limits(c: &Chain, u: &[f64; 5]) -> Vector5<f64> {
    let lim = c.position_limits();
    Vector5::from_fn(|i, _| {
        if i < c.dof() {
            lim[i].min + u[i] * (lim[i].max - lim[i].min)
        } else {
            0.0
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(20), ..ProptestConfig::default() })]

    #[test]
    fn distance_is_symmetric_and_invariant_under_rigid_motion(
        a in shape(), pa in pose(), b in shape(), pb in pose(), m in pose()
    ) {
        let (d, p) = signed_distance(&a, &pa, &b, &pb);
        let (e, r) = signed_distance(&b, &pb, &a, &pa);
        prop_assert!((d - e).abs() < 1e-9, "{d} vs {e}");
        let (f, _) = signed_distance(&a, &(m * pa), &b, &(m * pb));
        prop_assert!((d - f).abs() < 1e-9, "{d} vs {f} after a rigid motion");
        if d > 1e-9 {
            // Apart: the points are that far apart, and swapping swaps them.
            prop_assert!(((p[1] - p[0]).norm() - d).abs() < 1e-9);
            prop_assert!((p[0] - r[1]).norm() < 1e-6 && (p[1] - r[0]).norm() < 1e-6);
        }
    }

    #[test]
    fn moving_apart_along_the_closest_points_adds_the_step(
        a in shape(), pa in pose(), b in shape(), pb in pose(), t in 0.0..0.5f64
    ) {
        let (d, p) = signed_distance(&a, &pa, &b, &pb);
        prop_assume!(d > 1e-6);
        let n = (p[1] - p[0]) / (p[1] - p[0]).norm();
        let moved = Translation3::from(n * t) * pb;
        let (e, _) = signed_distance(&a, &pa, &b, &moved);
        prop_assert!((e - (d + t)).abs() < 1e-9, "{d} + {t} vs {e}");
    }

    #[test]
    fn clearance_is_the_smallest_pair_on_every_model(
        u in prop::array::uniform5(0.0..=1.0f64), k in 0usize..3
    ) {
        let c = &models()[k];
        let q = in_limits(c, &u);
        let best = c.scene().clearance(c, &q).expect("obstacles");
        let min = c.scene().pairs(c, &q).into_iter().map(|p| p.distance).fold(f64::INFINITY, f64::min);
        // The smallest to rounding: of two pairs equally far, either may be reported.
        prop_assert!((best.distance - min).abs() < 1e-12, "{} vs {}", best.distance, min);
        // Lifting the arm on the rail by dz moves no link by more than dz.
        if c.dof() == 5 {
            let mut up = q;
            up[4] = (q[4] + 0.05).min(c.position_limits()[4].max);
            let lifted = c.scene().clearance(c, &up).expect("obstacles");
            prop_assert!((lifted.distance - best.distance).abs() <= up[4] - q[4] + 1e-9);
        }
    }
}

#[test]
fn the_docs_example_with_an_extra_obstacle_loads() {
    let docs = std::fs::read_to_string(root().join("docs/model.md")).expect("docs/model.md");
    let start = docs
        .find("## The scene: the chair and its user")
        .expect("the scene section");
    let section = &docs[start..];
    let block = section
        .split("```toml\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("a toml block");
    let c = Chain::from_toml_str(block).expect("the docs example loads");
    let s = c.scene();
    let cup = s
        .obstacles()
        .iter()
        .find(|o| o.name == "cup")
        .expect("the cup");
    assert_eq!(cup.shape.kind(), "cylinder");
    assert_eq!(s.stature(), Some(1.75));
    assert_eq!(s.obstacles().len(), 23);
    // The home pose is clear of the whole scene, the cup included.
    let home = Vector5::new(
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_4,
        std::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
    );
    assert!(s.clearance(&c, &home).expect("obstacles").distance > s.required_clearance());
}

/// The home pose keeps `clearance` on every model. The README's goal (0.20, 0.30, 0.25) is
/// clear of contact on every model and keeps `clearance` on the 4-DOF ones; with the rail the
/// nearest-(s, z_b) solution from home passes 0.014 m from the right upper arm.
#[test]
fn home_and_the_readme_goal_are_clear_on_every_model() {
    use wmra_model::chain::ik::{solve, ChainPolicy};
    let goal = Vector3::new(0.20, 0.30, 0.25);
    for c in models() {
        let lim = c.position_limits();
        let (s0, z0) = (lim[3].clamp(0.0), lim[4].clamp(0.0));
        let home = Vector5::new(
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            s0,
            z0,
        );
        let scene = c.scene();
        let cl = scene.clearance(&c, &home).expect("obstacles");
        assert!(cl.distance > scene.required_clearance(), "{cl:?}");
        for policy in [
            ChainPolicy::Nearest { s: s0, z_b: z0 },
            ChainPolicy::Manipulability,
        ] {
            let q = solve(&c, &goal, &policy, true).expect("reachable");
            let cl = scene.clearance(&c, &q).expect("obstacles");
            let keep = if c.dof() == 4 || policy == ChainPolicy::Manipulability {
                scene.required_clearance()
            } else {
                0.01
            };
            assert!(cl.distance > keep, "{policy:?}: {cl:?}");
        }
    }
}
