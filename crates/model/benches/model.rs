//! Criterion benches of the dynamics kernels on seeded random states of the default model.
//!
//! `cargo bench -p wmra-model --bench model`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector4;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use wmra_model::chain::{rnea, Chain};
use wmra_model::integrator::{plant_step, rk4_step, EndStops, State};
use wmra_model::{dynamics, Model, Vector5};

const N: usize = 1024;

struct Inputs {
    q: Vec<Vector4<f64>>,
    qd: Vec<Vector4<f64>>,
    v: Vec<Vector4<f64>>,
}

/// Seeded random states within the default joint limits; `v` is an acceleration or a torque.
fn inputs(m: &Model, scale: f64) -> Inputs {
    let mut rng = StdRng::seed_from_u64(7);
    let lim = m.limits().position;
    let mut q = Vec::with_capacity(N);
    let mut qd = Vec::with_capacity(N);
    let mut v = Vec::with_capacity(N);
    for _ in 0..N {
        q.push(Vector4::from_fn(|i, _| {
            rng.random_range(lim[i].min..lim[i].max)
        }));
        qd.push(Vector4::from_fn(|_, _| rng.random_range(-2.0..2.0)));
        v.push(Vector4::from_fn(|_, _| rng.random_range(-scale..scale)));
    }
    Inputs { q, qd, v }
}

fn benches(c: &mut Criterion) {
    let m = Model::default();
    let acc = inputs(&m, 5.0);
    let trq = inputs(&m, 0.5);
    let stops = EndStops::default();

    let mut k = 0;
    let mut next = || {
        k = (k + 1) % N;
        k
    };
    c.bench_function("inverse_dynamics", |b| {
        b.iter(|| {
            let i = next();
            dynamics::inverse_dynamics(
                &m,
                black_box(&acc.q[i]),
                black_box(&acc.qd[i]),
                black_box(&acc.v[i]),
            )
        })
    });
    c.bench_function("forward_dynamics", |b| {
        b.iter(|| {
            let i = next();
            dynamics::forward_dynamics(
                &m,
                black_box(&trq.q[i]),
                black_box(&trq.qd[i]),
                black_box(&trq.v[i]),
            )
        })
    });
    c.bench_function("mass_matrix", |b| {
        b.iter(|| {
            let i = next();
            dynamics::mass_matrix(&m, black_box(&acc.q[i]))
        })
    });
    c.bench_function("terms", |b| {
        b.iter(|| {
            let i = next();
            dynamics::terms(&m, black_box(&acc.q[i]), black_box(&acc.qd[i]))
        })
    });
    c.bench_function("rk4_step", |b| {
        b.iter(|| {
            let i = next();
            let s = State {
                q: trq.q[i],
                qd: trq.qd[i],
            };
            rk4_step(&m, black_box(&s), black_box(&trq.v[i]), black_box(1e-3))
        })
    });
    c.bench_function("plant_step_4_substeps", |b| {
        b.iter(|| {
            let i = next();
            let s = State {
                q: trq.q[i],
                qd: trq.qd[i],
            };
            plant_step(
                &m,
                &stops,
                black_box(&s),
                black_box(&trq.v[i]),
                black_box(1e-3),
                4,
            )
        })
    });
    // The independent Newton-Euler (of the straight chain: the same arm and track).
    let chain = Chain::straight(m.clone());
    let v5 = |v: &nalgebra::Vector4<f64>| Vector5::new(v[0], v[1], v[2], v[3], 0.0);
    let (q5, qd5, qdd5): (Vec<_>, Vec<_>, Vec<_>) = (
        acc.q.iter().map(v5).collect(),
        acc.qd.iter().map(v5).collect(),
        acc.v.iter().map(v5).collect(),
    );
    c.bench_function("rnea_inverse_dynamics", |b| {
        b.iter(|| {
            let i = next();
            rnea::inverse_dynamics(
                &chain,
                black_box(&q5[i]),
                black_box(&qd5[i]),
                black_box(&qdd5[i]),
            )
        })
    });
}

criterion_group!(model, benches);
criterion_main!(model);
