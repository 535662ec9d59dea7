//! Cross-check of the scene's distances (`wmra_model::scene`, parry) against coal, Pinocchio's
//! collision library (`tools/check_scene.py`): every measured link × obstacle pair of the
//! default scene at seeded random in-limit configurations of every example model (the
//! straight track, `examples/models/around-chair.toml`, `around-chair-rail.toml`).
//!
//! Separated pairs agree to 1e-9 m; penetrating pairs have the same sign and their
//! penetration depths (parry's EPA, coal's EPA) agree to 1e-9 m too.
//!
//! Needs `python3` with `coal` (`pip install -r tools/requirements.txt`). Without it the test
//! fails with that install hint; `WMRA_SKIP_PYTHON_CHECKS=1` skips it instead, saying so
//! loudly (see `common/python.rs`).

mod common;

use nalgebra::{Isometry3, Vector5};
use rand::Rng;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use wmra_model::chain::Chain;
use wmra_model::scene::{link_shapes, Shape};

const CONFIGS: usize = 100;
const TOL: f64 = 1e-9;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shape_json(s: &Shape, p: &Isometry3<f64>) -> Value {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    let mut v = match *s {
        Shape::Box { half_extents } => {
            json!({"kind": "box", "half_extents": half_extents.as_slice()})
        }
        Shape::Sphere { radius } => json!({"kind": "sphere", "radius": radius}),
        Shape::Capsule {
            radius,
            half_length,
        } => {
            json!({"kind": "capsule", "radius": radius, "half_length": half_length})
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            json!({"kind": "cylinder", "radius": radius, "half_height": half_height})
        }
    };
    v["t"] = json!([t.x, t.y, t.z]);
    v["q"] = json!([q.i, q.j, q.k, q.w]);
    v
}

fn random_q(c: &Chain, rng: &mut rand::rngs::StdRng) -> Vector5<f64> {
    let lim = c.position_limits();
    Vector5::from_fn(|i, _| {
        if i < c.dof() {
            rng.random_range(lim[i].min..=lim[i].max)
        } else {
            0.0
        }
    })
}

struct Worst {
    separated: f64,
    penetrating: f64,
    pairs: usize,
    penetrating_pairs: usize,
    worst: String,
    worst_separated: String,
}

fn check(name: &str, c: &Chain, seed: u64) -> Worst {
    let scene = c.scene();
    let mut rng = common::rng(seed);
    let mut cases = Vec::new();
    let mut ours = Vec::new();
    let mut labels = Vec::new();
    for _ in 0..CONFIGS {
        let q = random_q(c, &mut rng);
        let links = link_shapes(c, &q);
        let pairs = scene.pairs(c, &q);
        let mut k = 0;
        for l in links.as_slice() {
            for (j, o) in scene.obstacles().iter().enumerate() {
                if scene.is_allowed(l.link, j) {
                    continue;
                }
                let p = &pairs[k];
                assert_eq!((p.link, p.obstacle), (l.link.name(), o.name.as_str()));
                cases.push(
                    json!({"a": shape_json(&l.shape, &l.pose), "b": shape_json(&o.shape, &o.pose)}),
                );
                ours.push(p.distance);
                labels.push(format!(
                    "{} x {} at q = {:?}",
                    p.link,
                    p.obstacle,
                    q.as_slice()
                ));
                k += 1;
            }
        }
        assert_eq!(k, pairs.len());
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("scene-coal-{name}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (input, output) = (dir.join("input.json"), dir.join("output.json"));
    std::fs::write(&input, json!({ "cases": cases }).to_string()).expect("write input");
    let out = Command::new("python3")
        .arg(root().join("tools/check_scene.py"))
        .arg(&input)
        .arg(&output)
        .output()
        .expect("run python3 tools/check_scene.py");
    assert!(
        out.status.success(),
        "check_scene.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: Value =
        serde_json::from_str(&std::fs::read_to_string(&output).expect("read output"))
            .expect("json");
    let theirs = theirs["distance"].as_array().expect("distances");
    assert_eq!(theirs.len(), ours.len());
    let mut w = Worst {
        separated: 0.0,
        penetrating: 0.0,
        pairs: ours.len(),
        penetrating_pairs: 0,
        worst: String::new(),
        worst_separated: String::new(),
    };
    for ((d, t), label) in ours.iter().zip(theirs).zip(&labels) {
        let t = t.as_f64().expect("number");
        if *d > TOL || t > TOL {
            let e = (d - t).abs();
            assert!(
                e <= TOL,
                "{name}: {label}: parry {d} m, coal {t} m (difference {e:e})"
            );
            if e > w.separated {
                w.separated = e;
                w.worst_separated = label.split(" at ").next().unwrap_or_default().to_string();
            }
        } else {
            assert!(
                *d <= TOL && t <= TOL,
                "{name}: {label}: parry {d} m, coal {t} m (signs differ)"
            );
            let e = (d - t).abs();
            assert!(
                e <= TOL,
                "{name}: {label}: depth parry {d} m, coal {t} m (difference {e:e})"
            );
            w.penetrating_pairs += 1;
            if (d - t).abs() > w.penetrating {
                w.penetrating = (d - t).abs();
                w.worst = format!("{label}: parry {d:.6} m, coal {t:.6} m");
            }
        }
    }
    w
}

#[test]
fn scene_distances_agree_with_coal() {
    if !common::python::require_imports(
        Command::new("python3"),
        "coal",
        "the scene's distances against coal",
        common::python::INSTALL_HINT,
    ) {
        return;
    }
    let models = [
        ("straight", Chain::default()),
        (
            "around-chair",
            Chain::from_file(&root().join("examples/models/around-chair.toml")).expect("loads"),
        ),
        (
            "around-chair-rail",
            Chain::from_file(&root().join("examples/models/around-chair-rail.toml"))
                .expect("loads"),
        ),
    ];
    for (i, (name, c)) in models.iter().enumerate() {
        let w = check(name, c, 20 + i as u64);
        eprintln!(
            "{name}: {} pairs, largest difference separated {:.3e} m ({}); {} penetrating (same sign), largest depth difference {:.3e} m ({})",
            w.pairs, w.separated, w.worst_separated, w.penetrating_pairs, w.penetrating, w.worst
        );
    }
}
