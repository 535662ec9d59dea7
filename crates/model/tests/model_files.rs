//! The example model files of the chain (`examples/models/`) parse, and hold what their
//! comments say: the track round the chair of docs/model.md, 4 DOF without the rail, 5 with.

use std::path::PathBuf;
use wmra_model::chain::Chain;
use wmra_model::track::Track;

fn file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/models")
        .join(name)
}

#[test]
fn the_example_chains_are_the_chair_track() {
    let chair = Track::new(&Track::around_the_chair()).expect("the built-in chair track");
    let plain = Chain::from_file(&file("around-chair.toml")).expect("around-chair.toml");
    assert_eq!(plain.dof(), 4);
    assert!(!plain.is_straight());
    assert_eq!(plain.track(), &chair);
    let rail = Chain::from_file(&file("around-chair-rail.toml")).expect("around-chair-rail.toml");
    assert_eq!(rail.dof(), 5);
    assert_eq!(rail.track(), &chair);
    let r = rail.rail().expect("a rail");
    assert_eq!((r.range.min, r.range.max), (-0.5, 0.3));
    assert_eq!(
        rail.joint_names(),
        &["theta1", "theta2", "theta3", "s", "z_b"]
    );
    assert!((plain.track().length() - (1.38 + 0.1 * std::f64::consts::PI)).abs() < 1e-12);
}

#[test]
fn limits_off_and_margins_on_the_chain() {
    use wmra_model::Model;
    let closed = Chain::default().without_limits();
    assert_eq!(closed, Chain::straight(Model::default().without_limits()));
    let m = [0.01, 0.02, 0.03, 0.004, 0.005];
    assert_eq!(
        Chain::default().with_position_margin(&m),
        Model::default()
            .with_position_margin(&[0.01, 0.02, 0.03, 0.004])
            .map(Chain::straight),
        "the 4-DOF model's margins on the straight track"
    );
    let rail = Chain::from_file(&file("around-chair-rail.toml")).expect("around-chair-rail.toml");
    let free = rail.without_limits();
    let (a, b) = (rail.position_limits(), free.position_limits());
    assert!(b[0].min.is_infinite() && b[1].max.is_infinite() && b[2].min.is_infinite());
    assert_eq!(
        (b[3], b[4]),
        (a[3], a[4]),
        "the track's and the rail's ends stay"
    );
    let m = rail
        .with_position_margin(&[0.01, 0.01, 0.01, 0.02, 0.05])
        .expect("margins fit");
    let c = m.position_limits();
    assert!(
        (c[4].min - (a[4].min + 0.05)).abs() < 1e-15
            && (c[4].max - (a[4].max - 0.05)).abs() < 1e-15
    );
    assert!((c[3].max - (a[3].max - 0.02)).abs() < 1e-15);
    assert!(
        rail.with_position_margin(&[0.0, 0.0, 0.0, 0.0, 0.5])
            .is_none(),
        "0.8 m rail, 2 x 0.5 m margin"
    );
}
