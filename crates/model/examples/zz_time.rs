use std::hint::black_box;
use std::time::Instant;
use wmra_model::integrator::{rk4_step, State};
use wmra_model::{dynamics, Model, Vector4};
fn min_ns(mut f: impl FnMut(usize)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..60 {
        let t = Instant::now();
        for i in 0..20_000 {
            f(i);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / 20_000.0);
    }
    best
}
fn main() {
    let m = Model::default();
    let lim = m.limits().position;
    let qs: Vec<Vector4<f64>> = (0..1024)
        .map(|i| {
            let u = |k: usize| ((i * 7 + k * 13) as f64 * 0.618_034) % 1.0;
            Vector4::from_fn(|j, _| lim[j].min + lim[j].span() * u(j))
        })
        .collect();
    let qd = Vector4::new(0.5, -0.3, 0.7, 0.1);
    let tau = Vector4::new(0.1, 0.2, 0.05, 1.0);
    let fd = min_ns(|i| {
        black_box(dynamics::forward_dynamics(&m, black_box(&qs[i & 1023]), &qd, &tau).expect("ok"));
    });
    let id = min_ns(|i| {
        black_box(dynamics::inverse_dynamics(
            &m,
            black_box(&qs[i & 1023]),
            &qd,
            &tau,
        ));
    });
    let mm = min_ns(|i| {
        black_box(dynamics::mass_matrix(&m, black_box(&qs[i & 1023])));
    });
    let rk = min_ns(|i| {
        let s = State {
            q: qs[i & 1023],
            qd,
        };
        black_box(rk4_step(&m, black_box(&s), &tau, 1e-3).expect("ok"));
    });
    println!("min ns: forward {fd:.1}, inverse {id:.1}, mass {mm:.1}, rk4 {rk:.1}");
}
