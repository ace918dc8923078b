//! What the `policy` bench and the `policy_cost` example share: the cases (one per action mode),
//! a fixed 64x64 tanh MLP and the walk of a fixed number of steps from the limit cycle.

use std::sync::Arc;

use headstab::env_spec::ActAt;
use headstab::mfpt::{StepOutcome, StepProcess, Stream};
use headstab::policy::{Activation, Dense, Mlp, NeckPolicy, PolicyProcess};
use headstab::{ControlSpec, NeckMode, WalkerParams};

/// Terrain texture (rad): falls are rare, so the walk measures walking, not restarts.
pub const SIGMA: f64 = 0.01;

/// The cases: name, mode, decision timing, gain scales.
pub const CASES: [(&str, NeckMode, ActAt, bool); 4] = [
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

/// A 64x64 tanh MLP with fixed small weights (an arbitrary deterministic policy).
pub fn mlp(obs: usize, act: usize) -> Mlp {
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

/// The policy process of one case, driven by [`mlp`].
pub fn process(params: &WalkerParams, mode: NeckMode, act_at: ActAt, gains: bool) -> PolicyProcess {
    let mut spec = ControlSpec::new(mode);
    spec.act_at = act_at;
    spec.gain_scales = gains;
    let net: Arc<dyn NeckPolicy> = Arc::new(mlp(spec.obs_dim(), spec.action_dim()).compile());
    PolicyProcess::new(params.clone(), net, spec, SIGMA).unwrap()
}

/// Walk `steps` steps from `xi`, restarting on the next terrain stream after a fall.
pub fn walk<P: StepProcess>(proto: &P, xi: &[f64; 12], steps: u64) -> u64 {
    let mut done = 0;
    let mut episode = 0;
    while done < steps {
        let mut p = proto.clone();
        p.reset(xi, Stream::episode(3, episode)).unwrap();
        while done < steps {
            match p.step().unwrap() {
                StepOutcome::Step(_) => done += 1,
                StepOutcome::Fall(_) => break,
            }
        }
        episode += 1;
    }
    done
}
