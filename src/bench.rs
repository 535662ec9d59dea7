//! `wmra bench model`: nanoseconds per call of the model kernels on random states, after a
//! warm-up, printed as one JSON object. (The criterion benches in `crates/model/benches` are the
//! careful measurement; this is the quick one other programs can call.)

use std::hint::black_box;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use wmra_model::integrator::{rk4_step, State};
use wmra_model::{dynamics, Model, Vector4, NDOF};

/// ns per call of each kernel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModelBench {
    /// `dynamics::inverse_dynamics`.
    pub inverse_dynamics_ns: f64,
    /// `dynamics::forward_dynamics`.
    pub forward_dynamics_ns: f64,
    /// `integrator::rk4_step` (four forward-dynamics evaluations).
    pub rk4_step_ns: f64,
}

/// Random in-limit states (seeded: the same every run).
pub fn random_states(
    model: &Model,
    n: usize,
    seed: u64,
) -> Vec<(Vector4<f64>, Vector4<f64>, Vector4<f64>)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let lim = model.limits().position;
    (0..n)
        .map(|_| {
            let mut q = Vector4::zeros();
            let mut qd = Vector4::zeros();
            let mut u = Vector4::zeros();
            for i in 0..NDOF {
                q[i] = rng.random_range(lim[i].min..=lim[i].max);
                qd[i] = rng.random_range(-1.0..=1.0);
                u[i] = rng.random_range(-1.0..=1.0);
            }
            (q, qd, u)
        })
        .collect()
}

fn time_per_call(budget: Duration, mut f: impl FnMut(usize)) -> f64 {
    // Warm-up, then batches until the budget is spent.
    for i in 0..10_000 {
        f(i);
    }
    let start = Instant::now();
    let mut calls = 0usize;
    while start.elapsed() < budget {
        for _ in 0..10_000 {
            f(calls);
            calls += 1;
        }
    }
    start.elapsed().as_nanos() as f64 / calls as f64
}

/// Measure, spending about `budget` on each kernel.
pub fn run(model: &Model, budget: Duration) -> ModelBench {
    let states = random_states(model, 1024, 7);
    let n = states.len();
    let inverse_dynamics_ns = time_per_call(budget, |i| {
        let (q, qd, qdd) = &states[i % n];
        black_box(dynamics::inverse_dynamics(
            model,
            black_box(q),
            black_box(qd),
            black_box(qdd),
        ));
    });
    let forward_dynamics_ns = time_per_call(budget, |i| {
        let (q, qd, tau) = &states[i % n];
        let _ = black_box(dynamics::forward_dynamics(
            model,
            black_box(q),
            black_box(qd),
            black_box(tau),
        ));
    });
    let rk4_step_ns = time_per_call(budget, |i| {
        let (q, qd, tau) = &states[i % n];
        let s = State { q: *q, qd: *qd };
        let _ = black_box(rk4_step(model, black_box(&s), black_box(tau), 1e-3));
    });
    ModelBench {
        inverse_dynamics_ns,
        forward_dynamics_ns,
        rk4_step_ns,
    }
}
