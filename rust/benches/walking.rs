//! Simulated walking steps per second per core: Models A and B, flat and rough ground, RK4 1 ms
//! (the default, the paper's scheme), the adaptive Dormand-Prince scheme, the graded
//! Rosenbrock-W grid and `auto` (Rosenbrock-W for B, Dormand-Prince at rtol 3e-6 for A), plus one
//! dynamics evaluation.
//!
//! `cargo bench --bench walking`; each iteration walks `STEPS` steps from the limit cycle, so
//! steps/s = STEPS / (time per iteration). Criterion reports the element throughput directly.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use headstab::limit_cycle::paper_limit_cycle;
use headstab::terrain::RoughTerrain;
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};
use std::hint::black_box;

const STEPS: u64 = 50;

fn walker(model: Model, integrator: Integrator) -> Walker {
    Walker::new(
        model,
        WalkerParams {
            integrator,
            ..WalkerParams::default()
        },
        NeckDrive::PaperPd,
    )
    .unwrap()
}

fn walking(c: &mut Criterion) {
    let mut g = c.benchmark_group("walking_steps");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(20);
    for model in [Model::A, Model::B] {
        for (iname, integ) in [
            ("rk4_1ms", Integrator::Rk4),
            ("dopri", Integrator::dormand_prince_default()),
            ("rosw", Integrator::rosenbrock_w_default()),
            ("auto", Integrator::Auto),
        ] {
            let w = walker(model, integ);
            let xi = paper_limit_cycle(&w).unwrap().xi;
            for (tname, sigma) in [("flat", 0.0), ("rough_0.01", 0.01)] {
                let id = BenchmarkId::new(format!("{model:?}/{iname}"), tname);
                g.bench_function(id, |b| {
                    b.iter(|| {
                        // exactly STEPS walking steps: after a fall a new episode (next terrain
                        // stream) restarts from the limit cycle
                        let mut done = 0;
                        let mut episode = 0;
                        while done < STEPS {
                            let mut terrain = RoughTerrain::new(sigma, 3, episode);
                            let mut st = w.start_after_heel_strike(&xi, 0.0).unwrap();
                            let out = w.walk(&mut st, &mut terrain, STEPS - done, None).unwrap();
                            done += out.steps.len() as u64;
                            episode += 1;
                        }
                        black_box(done)
                    })
                });
            }
        }
    }
    g.finish();
}

fn dynamics(c: &mut Criterion) {
    let x = [
        0.2, 0.98, 0.5, -0.03, -0.02, 0.0, 1.0, 0.01, -1.0, -0.2, -0.06, -0.01,
    ];
    for model in [Model::A, Model::B] {
        let w = walker(model, Integrator::Rk4);
        c.bench_function(&format!("rhs/{model:?}"), |b| {
            b.iter(|| black_box(w.dynamics.rhs(black_box(&x))))
        });
    }
}

criterion_group!(benches, walking, dynamics);
criterion_main!(benches);
