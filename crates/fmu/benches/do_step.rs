//! What the closed-loop FMU's `doStep` costs per control period against the fused loop it
//! wraps (`wmra run --fused` without a record): the same 2 s motion (2036 periods of 1 ms to
//! the plant's end), stepped one period per `doStep`, ten per `doStep`, and by the loop itself.
//!
//! `cargo bench -p wmra-fmu --bench do_step -- --warm-up-time 1 --measurement-time 5`

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use std::hint::black_box;
use wmra_fmu::{Kind, Unit};
use wmra_model::chain::Chain;
use wmra_sim::fused::{Loop, Turn};

/// Control periods of the motion to the plant's end (its record has 2036 lines).
const PERIODS: u64 = 2036;

fn unit() -> Unit {
    let mut u = Unit::new(Kind::ClosedLoop, Chain::default());
    u.enter_initialization().expect("init");
    u.exit_initialization().expect("exit");
    u
}

/// The value reference of `name`.
fn vr(u: &Unit, name: &str) -> u32 {
    u.variables()
        .iter()
        .position(|v| v.name == name)
        .and_then(|i| u32::try_from(i).ok())
        .expect("a variable of the unit")
}

fn motion(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed loop, 2 s motion");
    g.throughput(criterion::Throughput::Elements(PERIODS));
    g.bench_function("fused loop", |b| {
        let mut opts = wmra_sim::RunOptions::new(wmra_fmu::description::DEFAULT_GOAL);
        opts.duration = Some(2.0);
        b.iter_batched(
            || Loop::new(&opts).expect("loop"),
            |mut l| {
                let mut n = 0u64;
                while let Turn::Answered = l.answer(&mut |_| Ok(())).expect("answer") {
                    l.advance().expect("advance");
                    n += 1;
                }
                black_box(n)
            },
            BatchSize::SmallInput,
        )
    });
    for per_call in [1u64, 10] {
        g.bench_function(format!("doStep of {per_call} dt"), |b| {
            b.iter_batched(
                unit,
                |mut u| {
                    let q = vr(&u, "q.theta1");
                    let h = per_call as f64 * 0.001;
                    for k in 0..PERIODS.div_ceil(per_call) {
                        u.do_step(k as f64 * h, h).expect("step");
                    }
                    black_box(u.get_real(q).expect("q"))
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, motion);
criterion_main!(benches);
