//! Native policies against the free walker: walking steps per second of Model B with the paper's
//! PD (the peer) and of Model B driven by a 64x64 tanh MLP through the env's control semantics
//! (set-point, residual and torque modes at 10 ms; set-point with gain scales once per step).
//!
//! `cargo bench --bench policy`; each iteration walks `STEPS` steps on rough ground (sigma 0.01,
//! so falls are rare) from the limit cycle, restarting on the next stream after a fall.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use headstab::batch::cached_limit_cycle;
use headstab::mfpt::WalkerProcess;
use headstab::{Model, Walker, WalkerParams};

#[path = "common/policy_fixture.rs"]
mod policy_fixture;
use policy_fixture::{process, walk, CASES, SIGMA};

const STEPS: u64 = 50;

fn policies(c: &mut Criterion) {
    let mut g = c.benchmark_group("policy_walking_steps");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(20);
    let params = WalkerParams::default();
    let xi = cached_limit_cycle(Model::B, &params).unwrap().xi;
    let b = Walker::paper(Model::B);
    let free = WalkerProcess::new(&b, SIGMA).unwrap();
    g.bench_function(BenchmarkId::new("B", "paper_pd"), |bch| {
        bch.iter(|| black_box(walk(&free, &xi, STEPS)))
    });
    for (name, mode, act_at, gains) in CASES {
        let proc_ = process(&params, mode, act_at, gains);
        g.bench_function(BenchmarkId::new("mlp64x64", name), |bch| {
            bch.iter(|| black_box(walk(&proc_, &xi, STEPS)))
        });
    }
    g.finish();
}

criterion_group!(benches, policies);
criterion_main!(benches);
