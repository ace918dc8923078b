//! Native policies against the free walker: walking steps per second of Model B with the paper's
//! PD (the peer) and of Model B driven by a 64x64 tanh MLP through the env's control semantics
//! (set-point, residual and torque modes at 10 ms; set-point with gain scales once per step).
//!
//! `cargo bench --bench policy`; each iteration walks `STEPS` steps on rough ground (sigma 0.01,
//! so falls are rare) from the limit cycle, restarting on the next stream after a fall.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use headstab::batch::cached_limit_cycle;
use headstab::env_spec::ActAt;
use headstab::mfpt::{StepOutcome, StepProcess, Stream, WalkerProcess};
use headstab::policy::{Activation, Dense, Mlp, NeckPolicy, PolicyProcess};
use headstab::{ControlSpec, Model, NeckMode, Walker, WalkerParams};
use rand::{Rng, SeedableRng};

const STEPS: u64 = 50;
const SIGMA: f64 = 0.01;

fn mlp(obs: usize, act: usize) -> Mlp {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut layer = |o: usize, i: usize| Dense {
        weight: (0..o)
            .map(|_| (0..i).map(|_| 0.1 * (rng.random::<f64>() - 0.5)).collect())
            .collect(),
        bias: vec![0.0; o],
    };
    Mlp {
        layers: vec![layer(64, obs), layer(64, 64), layer(act, 64)],
        activation: Activation::Tanh,
        output_activation: Activation::Identity,
        obs_norm: None,
    }
}

fn walk<P: StepProcess>(proto: &P, xi: &[f64; 12]) -> u64 {
    let mut done = 0;
    let mut episode = 0;
    while done < STEPS {
        let mut p = proto.clone();
        p.reset(xi, Stream::episode(3, episode)).unwrap();
        while done < STEPS {
            match p.step().unwrap() {
                StepOutcome::Step(_) => done += 1,
                StepOutcome::Fall(_) => break,
            }
        }
        episode += 1;
    }
    done
}

fn policies(c: &mut Criterion) {
    let mut g = c.benchmark_group("policy_walking_steps");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(20);
    let params = WalkerParams::default();
    let xi = cached_limit_cycle(Model::B, &params).unwrap().xi;
    let b = Walker::paper(Model::B);
    let free = WalkerProcess::new(&b, SIGMA).unwrap();
    g.bench_function(BenchmarkId::new("B", "paper_pd"), |bch| {
        bch.iter(|| black_box(walk(&free, &xi)))
    });
    let cases = [
        ("setpoint_10ms", NeckMode::Setpoint, ActAt::Period, false),
        ("residual_10ms", NeckMode::Residual, ActAt::Period, false),
        ("torque_10ms", NeckMode::Torque, ActAt::Period, false),
        (
            "setpoint_gains_per_step",
            NeckMode::Setpoint,
            ActAt::HeelStrike,
            true,
        ),
    ];
    for (name, mode, act_at, gains) in cases {
        let mut spec = ControlSpec::new(mode);
        spec.act_at = act_at;
        spec.gain_scales = gains;
        let net: Arc<dyn NeckPolicy> = Arc::new(mlp(spec.obs_dim(), spec.action_dim()).compile());
        let proc_ = PolicyProcess::new(params.clone(), net, spec, SIGMA).unwrap();
        g.bench_function(BenchmarkId::new("mlp64x64", name), |bch| {
            bch.iter(|| black_box(walk(&proc_, &xi)))
        });
    }
    g.finish();
}

criterion_group!(benches, policies);
criterion_main!(benches);
