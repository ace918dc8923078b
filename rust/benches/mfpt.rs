//! MFPT estimator throughput: direct Monte Carlo on 1 and 2 threads (Model A, sigma = 0.01),
//! and the estimator overhead on the synthetic AR(1) chain.
//!
//! `cargo bench --bench mfpt`.

use criterion::{criterion_group, criterion_main, Criterion};
use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::{
    direct, rare_is, Ar1Process, DirectOptions, IsOptions, Kernel, WalkerProcess,
};
use headstab::{Model, Walker};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let w = Walker::paper(Model::A);
    let cycle = paper_limit_cycle(&w).unwrap();
    let p = WalkerProcess::new(&w, 0.01).unwrap();
    let mut g = c.benchmark_group("mfpt");
    g.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(format!("direct_model_a_sigma0.01_64ep_{threads}t"), |b| {
            b.iter(|| {
                pool.install(|| {
                    black_box(
                        direct(
                            &p,
                            &cycle.xi,
                            &DirectOptions {
                                episodes: 64,
                                max_steps: 100_000,
                                seed: 1,
                            },
                        )
                        .unwrap(),
                    )
                })
            })
        });
    }
    let ar = Ar1Process::new(0.5, 1.0, 3.5).unwrap();
    let k = Kernel::new(
        vec![0],
        vec![0.0],
        &[vec![ar.stationary_variance()]],
        0.09,
        0.0,
        "ar1",
    )
    .unwrap();
    g.bench_function("rare_is_ar1", |b| {
        b.iter(|| {
            black_box(
                rare_is(
                    &ar,
                    &[0.0; 12],
                    &k,
                    &IsOptions {
                        pilot: 500,
                        excursions: 5000,
                        ..Default::default()
                    },
                )
                .unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
