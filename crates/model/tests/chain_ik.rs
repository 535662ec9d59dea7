//! Kinematics and inverse kinematics of the chain (`wmra_model::chain`, `chain::ik`): round
//! trips on random in-limit poses of the 5-DOF chain round the chair, the feasible sets
//! against brute force, the straight track against the 4-DOF IK, and the workspace figures'
//! ordering.

use nalgebra::{Vector3, Vector4, Vector5};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use wmra_model::chain::ik::{feasible_s, feasible_z, solve, solve_at, ChainPolicy};
use wmra_model::chain::workspace::{reach, reaches_mouth, BaseSet, Chair};
use wmra_model::chain::{Chain, ChainConfig, RailConfig, S, Z_B};
use wmra_model::model::ModelConfig;
use wmra_model::track::{SegmentConfig, Track, TrackConfig};
use wmra_model::{ik, kinematics, workspace, Model};

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0x1c4a_1e12),
        ..Config::default()
    }
}

fn chair(rail: bool) -> Chain {
    Chain::new(ChainConfig {
        model: ModelConfig::default(),
        track: Some(Track::around_the_chair()),
        rail: rail.then_some(RailConfig {
            z_m: [-0.5, 0.3],
            velocity: None,
            effort: None,
            slider: None,
        }),
    })
    .expect("valid chain")
}

/// A pose within every limit of `c`, from unit fractions.
fn pose(c: &Chain, u: [f64; 5]) -> Vector5<f64> {
    let lim = c.position_limits();
    let mut q = Vector5::zeros();
    for i in 0..c.dof() {
        q[i] = lim[i].min + u[i] * lim[i].span();
    }
    q
}

fn in_limits(c: &Chain, q: &Vector5<f64>) -> bool {
    let lim = c.position_limits();
    (0..c.dof()).all(|i| lim[i].contains(q[i], 0.0))
}

fn unit() -> impl Strategy<Value = [f64; 5]> {
    [0.0..1.0f64, 0.0..1.0, 0.0..1.0, 0.0..1.0, 0.0..1.0]
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn ik_round_trips_on_the_5_dof_chain(u in unit(), rail in any::<bool>()) {
        let c = chair(rail);
        let q = pose(&c, u);
        let target = c.tool_position(&q);
        // At the pose's own (s, z_b).
        let back = solve_at(&c, &target, q[S], q[Z_B], true).expect("in-limit pose solves");
        prop_assert!(in_limits(&c, &back), "{back}");
        prop_assert!((c.tool_position(&back) - target).norm() < 1e-9, "{back} vs {q}");
        // By every policy: in limits, on target.
        for policy in [
            ChainPolicy::Nearest { s: 0.0, z_b: 0.0 },
            ChainPolicy::Nearest { s: q[S], z_b: q[Z_B] },
            ChainPolicy::Manipulability,
        ] {
            let sol = solve(&c, &target, &policy, true).expect("reachable");
            prop_assert!(in_limits(&c, &sol), "{policy:?}: {sol}");
            prop_assert!((c.tool_position(&sol) - target).norm() < 1e-9, "{policy:?}: {sol}");
            if let ChainPolicy::Nearest { s, z_b } = policy {
                if s == q[S] {
                    // Feasible where it is: it stays.
                    prop_assert!(sol[S] == s && sol[Z_B] == z_b);
                }
            }
        }
        // The manipulability policy is not beaten by the pose itself (to the s resolution).
        let best = solve(&c, &target, &ChainPolicy::Manipulability, true).expect("reachable");
        prop_assert!(c.manipulability(&best) >= c.manipulability(&q) * (1.0 - 1e-6) - 1e-12);
    }

    #[test]
    fn feasible_s_matches_brute_force(u in unit()) {
        let c = chair(false);
        let target = c.tool_position(&pose(&c, u));
        let ivals = feasible_s(&c, &target, 0.0, true).expect("finite target");
        prop_assert!(!ivals.is_empty());
        let len = c.position_limits()[S].max;
        for r in &ivals {
            prop_assert!(solve_at(&c, &target, r.min, 0.0, true).is_ok(), "end {r:?}");
            prop_assert!(solve_at(&c, &target, r.max, 0.0, true).is_ok(), "end {r:?}");
        }
        for k in 0..=2000 {
            let s = len * k as f64 / 2000.0;
            let near_end = ivals.iter().any(|r| (s - r.min).abs() < 1e-9 || (s - r.max).abs() < 1e-9);
            if near_end {
                continue;
            }
            let inside = ivals.iter().any(|r| r.contains(s, 0.0));
            let ok = solve_at(&c, &target, s, 0.0, true).is_ok();
            prop_assert_eq!(inside, ok, "s = {} in {:?}", s, ivals);
        }
        // Nearest from 0: no feasible sample is closer.
        let sol = solve(&c, &target, &ChainPolicy::Nearest { s: 0.0, z_b: 0.0 }, true).expect("ok");
        for k in 0..=2000 {
            let s = len * k as f64 / 2000.0;
            if solve_at(&c, &target, s, 0.0, true).is_ok() {
                prop_assert!(sol[S] <= s + 1e-9, "{} vs feasible {s}", sol[S]);
                break;
            }
        }
    }

    #[test]
    fn feasible_z_matches_brute_force(u in unit()) {
        let c = chair(true);
        let q = pose(&c, u);
        let target = c.tool_position(&q);
        let ivals = feasible_z(&c, &target, q[S], true).expect("finite");
        prop_assert!(ivals.iter().any(|r| r.contains(q[Z_B], 1e-12)), "{ivals:?} misses {}", q[Z_B]);
        let rail = c.position_limits()[Z_B];
        for k in 0..=1000 {
            let z = rail.min + rail.span() * k as f64 / 1000.0;
            if ivals.iter().any(|r| (z - r.min).abs() < 1e-9 || (z - r.max).abs() < 1e-9) {
                continue;
            }
            let inside = ivals.iter().any(|r| r.contains(z, 0.0));
            prop_assert_eq!(inside, solve_at(&c, &target, q[S], z, true).is_ok(), "z = {}", z);
        }
    }

    #[test]
    fn chain_jacobian_matches_central_differences(u in unit(), rail in any::<bool>()) {
        let c = chair(rail);
        let q = pose(&c, u);
        let j = c.jacobian(&q);
        let h = 1e-6;
        for k in 0..c.dof() {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            if k == S && c.track().piece_index(qp[S]) != c.track().piece_index(qm[S]) {
                continue;
            }
            let fd = (c.tool_position(&qp) - c.tool_position(&qm)) / (2.0 * h);
            prop_assert!((fd - j.column(k)).norm() < 1e-8, "column {k}: {fd} vs {}", j.column(k));
        }
        let f = c.frames(&q);
        prop_assert!((f[4].translation.vector - c.tool_position(&q)).norm() < 1e-14);
    }

    #[test]
    fn straight_track_ik_is_the_closed_form(u in unit(), y0 in -0.5..0.5f64) {
        let m = Model::default();
        // Interior poses: at theta1 = 0 or pi (the target in the shoulder's vertical plane
        // through the track) two branches tie on their margin and rounding picks one.
        let q4 = Vector4::new(0.1 + u[0] * 2.9, 0.05 + u[1] * 1.45, 0.2 + u[2] * 1.8, u[3] * 0.54);
        let target = kinematics::tool_position(&m, &q4);
        // The straight chain: the same code path as the 4-DOF IK.
        let closed = ik::solve_at(&m, &target, q4[3], true);
        let c = Chain::straight(m.clone());
        let got = solve_at(&c, &target, q4[3], 0.0, true);
        prop_assert_eq!(closed.clone().map(|q| q.fixed_rows::<3>(0).into_owned()).ok(),
            got.clone().map(|q| q.fixed_rows::<3>(0).into_owned()).ok());
        for policy in [ChainPolicy::Nearest { s: 0.1, z_b: 0.0 }, ChainPolicy::Manipulability] {
            let tp = match policy {
                ChainPolicy::Nearest { s, .. } => ik::TrackPolicy::Nearest(s),
                _ => ik::TrackPolicy::Manipulability,
            };
            let a = ik::solve(&m, &target, &ik::IkOptions { limits: true, track: tp }).ok();
            let b = solve(&c, &target, &policy, true).ok().map(|q| Vector4::new(q[0], q[1], q[2], q[3]));
            prop_assert_eq!(a, b);
        }
        // The general code on a straight line from (0, y0 - 1) along +y0 (s shifted by 1 - y0).
        let shifted = Chain::new(ChainConfig {
            model: ModelConfig::default(),
            track: Some(TrackConfig { segment: vec![SegmentConfig::Line { from: [0.0, y0 - 1.0], to: [0.0, y0 + 2.0] }] }),
            rail: None,
        }).expect("valid");
        let s = q4[3] - y0 + 1.0;
        let q5 = Vector5::new(q4[0], q4[1], q4[2], s, 0.0);
        prop_assert!((shifted.tool_position(&q5) - target).norm() < 1e-15);
        if let Ok(t) = closed {
            let g = solve_at(&shifted, &target, s, 0.0, true).expect("same pose solves");
            // The general path's base position P(s) = (0, y0 - 1 + s) rounds differently
            // from y_b (~1e-16 m), which moves theta1 by ~1e-16 / r for a horizontal reach r.
            prop_assert!((g.fixed_rows::<3>(0) - t.fixed_rows::<3>(0)).abs().max() < 1e-12, "{g} vs {t}");
            prop_assert!((shifted.tool_position(&g) - target).norm() < 1e-15);
        }
    }
}

#[test]
fn workspace_grows_with_the_track_and_the_rail() {
    // Coarse cells (3 cm) to keep the test short; the documented figures use finer ones.
    let cell = 0.03;
    let chair_frame = Chair::default();
    let straight = Chain::default();
    let fixed = reach(&straight, BaseSet::Fixed(0.0), cell, &chair_frame);
    let along = reach(&straight, BaseSet::Chain, cell, &chair_frame);
    let round = reach(&chair(false), BaseSet::Chain, cell, &chair_frame);
    let railed = reach(&chair(true), BaseSet::Chain, cell, &chair_frame);
    println!(
        "volumes at {cell} m cells: fixed {:.4}, straight {:.4}, around the chair {:.4}, + rail {:.4} m^3",
        fixed.volume, along.volume, round.volume, railed.volume
    );
    // The straight chain's volume is the 4-DOF model's `full` map, measured the same way (same
    // cells).
    let maps = workspace::maps(
        &Model::default(),
        &workspace::WorkspaceSettings {
            joint_samples: 2,
            cell,
            track_samples: 2,
        },
    );
    let full = maps
        .iter()
        .find(|m| m.name == "full")
        .map(|m| m.measure)
        .expect("full");
    let fixed_closed_form = maps
        .iter()
        .find(|m| m.name == "full_fixed_base")
        .map(|m| m.measure)
        .expect("fixed");
    assert!(
        (along.volume - full).abs() <= 0.02 * full,
        "{} vs the 4-DOF model's {full}",
        along.volume
    );
    assert!(
        (fixed.volume - fixed_closed_form).abs() <= 0.02 * fixed_closed_form,
        "{} vs {fixed_closed_form}",
        fixed.volume
    );
    assert!(
        fixed.volume < along.volume && along.volume < round.volume && round.volume < railed.volume
    );
    // Table 2's arm never reaches below its shoulder: the floor stays out of reach.
    assert_eq!(railed.floor_area, 0.0);
    assert!(railed.z_range.min > chair_frame.floor_z);
}

#[test]
fn the_mouth_needs_the_rail() {
    let chair_frame = Chair::default();
    let err = reaches_mouth(&chair(false), &chair_frame).expect_err("out of reach without a rail");
    assert!(
        err.to_string().contains("outside the reachable annulus"),
        "{err}"
    );
    let (s, z) = reaches_mouth(&chair(true), &chair_frame).expect("reachable with the rail");
    let c = chair(true);
    let q = solve(
        &c,
        &chair_frame.mouth,
        &ChainPolicy::Nearest { s: 0.0, z_b: 0.0 },
        true,
    )
    .expect("ok");
    assert!((c.tool_position(&q) - chair_frame.mouth).norm() < 1e-9);
    assert!(z > 0.0, "the rail lifts the base: z_b = {z}");
    println!("mouth reached from s = {s:.4} m, z_b = {z:.4} m");
    let _ = Vector3::<f64>::zeros();
}
