//! Walk `STEPS` steps of Model B with the paper's PD or with a 64x64 MLP policy in one mode, for
//! instruction counts under `valgrind --tool=callgrind` (repeatable on a loaded machine):
//! `cargo run --release --example policy_cost -- setpoint_10ms`.
use std::sync::Arc;

use headstab::batch::cached_limit_cycle;
use headstab::env_spec::ActAt;
use headstab::mfpt::{StepOutcome, StepProcess, Stream, WalkerProcess};
use headstab::policy::{Activation, Dense, Mlp, NeckPolicy, PolicyProcess};
use headstab::{ControlSpec, Model, NeckMode, Walker, WalkerParams};

const STEPS: u64 = 200;

fn mlp(obs: usize, act: usize) -> Mlp {
    let layer = |o: usize, i: usize| Dense {
        weight: (0..o)
            .map(|r| {
                (0..i)
                    .map(|c| 0.01 * (((r * 31 + c * 17) % 13) as f64 - 6.0))
                    .collect()
            })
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

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "B".into());
    let params = WalkerParams::default();
    let xi = cached_limit_cycle(Model::B, &params).unwrap().xi;
    let n = if which == "B" {
        let b = Walker::paper(Model::B);
        walk(&WalkerProcess::new(&b, 0.01).unwrap(), &xi)
    } else {
        let (mode, act_at, gains) = match which.as_str() {
            "setpoint_10ms" => (NeckMode::Setpoint, ActAt::Period, false),
            "residual_10ms" => (NeckMode::Residual, ActAt::Period, false),
            "torque_10ms" => (NeckMode::Torque, ActAt::Period, false),
            _ => (NeckMode::Setpoint, ActAt::HeelStrike, true),
        };
        let mut spec = ControlSpec::new(mode);
        spec.act_at = act_at;
        spec.gain_scales = gains;
        let net: Arc<dyn NeckPolicy> = Arc::new(mlp(spec.obs_dim(), spec.action_dim()).compile());
        walk(&PolicyProcess::new(params, net, spec, 0.01).unwrap(), &xi)
    };
    println!("{which}: {n} steps");
}
