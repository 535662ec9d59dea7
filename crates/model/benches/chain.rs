//! Criterion benches of the chain's kernels (track round the chair, with and without the rail;
//! the straight 4-DOF track through the same API) on seeded random in-limit states, and the
//! clearance to the default scene.
//!
//! `cargo bench -p wmra-model --bench chain`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector5;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use wmra_model::chain::dynamics::{forward_dynamics, inverse_dynamics};
use wmra_model::chain::integrator::{plant_step, rk4_step, ChainEndStops, ChainState};
use wmra_model::chain::{Chain, ChainConfig, RailConfig};
use wmra_model::model::ModelConfig;
use wmra_model::track::Track;

const N: usize = 1024;

fn chain(rail: bool) -> Chain {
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

/// Seeded states within the limits, and small torques.
fn inputs(c: &Chain) -> Vec<(ChainState, Vector5<f64>)> {
    let mut rng = StdRng::seed_from_u64(7);
    let lim = c.position_limits();
    (0..N)
        .map(|_| {
            let mut q = Vector5::zeros();
            let mut qd = Vector5::zeros();
            let mut tau = Vector5::zeros();
            for i in 0..c.dof() {
                q[i] = rng.random_range(lim[i].min..lim[i].max);
                qd[i] = rng.random_range(-2.0..2.0);
                tau[i] = rng.random_range(-0.5..0.5);
            }
            (ChainState { q, qd }, tau)
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let stops = ChainEndStops::default();
    for (name, ch) in [
        ("straight_4dof", Chain::default()),
        ("chair_4dof", chain(false)),
        ("chair_rail_5dof", chain(true)),
    ] {
        let data = inputs(&ch);
        let mut k = 0;
        let mut next = || {
            k = (k + 1) % N;
            k
        };
        c.bench_function(&format!("{name}/inverse_dynamics"), |b| {
            b.iter(|| {
                let (s, t) = &data[next()];
                inverse_dynamics(&ch, black_box(&s.q), black_box(&s.qd), black_box(t))
            })
        });
        c.bench_function(&format!("{name}/forward_dynamics"), |b| {
            b.iter(|| {
                let (s, t) = &data[next()];
                forward_dynamics(&ch, black_box(&s.q), black_box(&s.qd), black_box(t))
            })
        });
        c.bench_function(&format!("{name}/rk4_step"), |b| {
            b.iter(|| {
                let (s, t) = &data[next()];
                rk4_step(&ch, black_box(s), black_box(t), black_box(1e-3))
            })
        });
        // The smallest distance from every link to the default scene (chair and user).
        c.bench_function(&format!("{name}/scene_clearance"), |b| {
            b.iter(|| {
                let (s, _) = &data[next()];
                ch.scene().clearance(&ch, black_box(&s.q))
            })
        });
        // The same on the states clear of the scene (what a run's per-step check meets).
        let free: Vec<_> = data
            .iter()
            .filter(|(s, _)| {
                ch.scene()
                    .clearance(&ch, &s.q)
                    .is_some_and(|c| c.distance > 0.0)
            })
            .map(|(s, _)| s.q)
            .collect();
        let mut f = 0;
        c.bench_function(&format!("{name}/scene_clearance_clear_states"), |b| {
            b.iter(|| {
                f = (f + 1) % free.len();
                ch.scene().clearance(&ch, black_box(&free[f]))
            })
        });
        c.bench_function(&format!("{name}/scene_pairs"), |b| {
            b.iter(|| {
                let (s, _) = &data[next()];
                ch.scene().pairs(&ch, black_box(&s.q))
            })
        });
        c.bench_function(&format!("{name}/plant_step_4_substeps"), |b| {
            b.iter(|| {
                let (s, t) = &data[next()];
                plant_step(&ch, &stops, black_box(s), black_box(t), black_box(1e-3), 4)
            })
        });
    }
}

criterion_group!(chain_benches, benches);
criterion_main!(chain_benches);
