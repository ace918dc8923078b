//! The Rosenbrock-W scheme under the env's actuated neck drives: its W matrix carries the neck
//! law's gains (times the gain scales) and drops a joint's gains while its torque is saturated
//! (`NeckDrive::SetPoint` with finite limits), and has no neck gains under held external
//! torques. Episodes of the env engine in `setpoint` mode with gain scales, `residual` and
//! `torque` modes, with large (saturating) actions, are compared with the same episodes under fine
//! RK4 (125 us), beside RK4 at 1 ms (the default scheme) as the yardstick.
//!
//! Decisions come at each heel strike (`act_at = "heel_strike"`), so every scheme decides at the
//! same instants (heel strikes are located to 1e-12 m whatever the grid) with the same action:
//! the action of walking step k of episode e is a fixed function of (e, k), so the comparison
//! measures the integration alone (with decisions every `control_dt` a period would end on each
//! scheme's own grid point, a different instant).

use headstab::batch::{BatchEnv, EnvConfig};
use headstab::env_spec::ActAt;
use headstab::events::FallReason;
use headstab::{Integrator, NeckMode};
use rayon::prelude::*;

/// How one episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outcome {
    /// Walking steps completed.
    steps: u64,
    /// Why it fell (`None`: it reached the step cap).
    fall: Option<FallReason>,
    /// World position of the last stance toe (m).
    toe: [f64; 2],
    /// Time of the last heel strike (s).
    t_strike: f64,
}

/// A deterministic action entry in [-1, -0.5] or [0.5, 1] for (episode, walking step, entry).
fn action_entry(e: u64, k: u64, j: u64) -> f64 {
    let mut z = e
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k.wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add(j.wrapping_mul(0x94D0_49BB_1331_11EB))
        .wrapping_add(1);
    z ^= z >> 31;
    z = z.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    z ^= z >> 29;
    let u = (z >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
    let mag = 0.5 + 0.5 * (2.0 * u).fract();
    if u < 0.5 {
        -mag
    } else {
        mag
    }
}

const CAP: u64 = 25;

fn config(mode: NeckMode, integrator: Integrator, dt: f64, sigma: f64) -> EnvConfig {
    let mut cfg = EnvConfig::new(mode);
    cfg.control.act_at = ActAt::HeelStrike;
    cfg.control.gain_scales = mode == NeckMode::Setpoint;
    cfg.terrain_sigma = sigma;
    cfg.max_walking_steps = Some(CAP);
    cfg.params.integrator = integrator;
    cfg.params.dt = dt;
    cfg
}

fn episode(cfg: &EnvConfig, e: u64, scale: f64) -> Outcome {
    let mut env = BatchEnv::new(cfg.clone(), 1).unwrap();
    env.reset_episode(0, 7, e).unwrap();
    let d = cfg.obs_dim();
    let k = cfg.action_dim();
    let (mut obs, mut fo) = (vec![0.0; d], vec![0.0; d]);
    loop {
        let steps = env.slots[0].state.steps;
        let a: Vec<f64> = (0..k as u64)
            .map(|j| scale * action_entry(e, steps, j))
            .collect();
        let out = env.step(&a, &mut obs, &mut fo).unwrap()[0];
        if out.terminated || out.truncated {
            let st = &env.slots[0].state;
            return Outcome {
                steps: st.steps,
                fall: out.fall,
                toe: st.stance_toe,
                t_strike: st.time - st.step_time,
            };
        }
    }
}

fn episodes(cfg: &EnvConfig, n: u64, scale: f64) -> Vec<Outcome> {
    (0..n)
        .into_par_iter()
        .map(|e| episode(cfg, e, scale))
        .collect()
}

/// Episodes that end at the same walking step (with the same fall reason, or both at the cap)
/// as the reference, and the largest difference of the last stance toe (m) and heel-strike
/// time (s) over those episodes.
fn agreement(reference: &[Outcome], got: &[Outcome]) -> (usize, f64, f64) {
    let mut same = 0;
    let (mut dx, mut dt) = (0.0f64, 0.0f64);
    for (a, b) in reference.iter().zip(got) {
        if a.steps == b.steps && a.fall == b.fall {
            same += 1;
            dx = dx.max((a.toe[0] - b.toe[0]).abs().max((a.toe[1] - b.toe[1]).abs()));
            dt = dt.max((a.t_strike - b.t_strike).abs());
        }
    }
    (same, dx, dt)
}

fn sorted_toe_deviations(reference: &[Outcome], got: &[Outcome]) -> Vec<f64> {
    let mut d: Vec<f64> = reference
        .iter()
        .zip(got)
        .filter(|(a, b)| a.steps == b.steps && a.fall == b.fall)
        .map(|(a, b)| (a.toe[0] - b.toe[0]).abs())
        .collect();
    d.sort_by(f64::total_cmp);
    d
}

/// 24 episodes per mode at sigma 0.02, capped at 25 walking steps, with an action drawn anew at
/// every heel strike, every entry of magnitude 0.5 to 1: set-points of 0.15-0.3 rad with gains
/// scaled by 2-4 or divided by 2-4 (`setpoint`, the torques saturate at 50 N m after most
/// impacts), offsets of 25-50 N m (`residual`, saturating whenever the law pushes the same way),
/// and held torques of 7.5-15 N m (`torque`). Measured (RK4 1 ms / Rosenbrock-W, episodes ending
/// at fine RK4's walking step with its fall reason, of 24):
///
/// - `setpoint`: 0 / 24. RK4 at 1 ms is unstable once the gains are scaled by 4 (h lambda near
///   -7 for the neck-head mode); the W matrix carries the scaled gains.
/// - `residual`: 24 / 23. The one miss is a fall at step 13 where fine RK4 walks all 25; over
///   the agreeing episodes the last stance toe is within 1e-2 m of fine RK4's for RK4 but up to
///   0.9 m (median 0.2 m) for Rosenbrock-W: 25-50 N m offsets hold the light neck far from its
///   set-point, and the W matrix lacks the configuration dependence of the mass matrix times
///   those forces (a stiff term of its own there), so the 5 ms steps are much less accurate in
///   this regime than RK4 at 1 ms (1.25 ms Rosenbrock-W steps bring it to 0.1 m).
/// - `torque`: 22 / 20. Held torques leave the neck a free link, which both schemes follow less
///   well than fine RK4 (the misses are blow-ups, the fall `diverged`, at different steps).
///
/// So the assertions: with the saturation rule of `headstab::scheme` (a saturated joint has no
/// gains in the W matrix, and steps of `dt` while one is saturated) at most one miss in
/// `setpoint` and two in `residual` (without the rule: 3 and 6 agreeing episodes), and no more
/// than two misses beyond RK4's in `torque`; the toe deviations are printed.
#[test]
fn rosenbrock_w_follows_fine_rk4_under_saturating_neck_actions() {
    let n = 24u64;
    let sigma = 0.02;
    for (mode, scale, slack) in [
        (NeckMode::Setpoint, 1.0, 1),
        (NeckMode::Residual, 1.0, 2),
        (NeckMode::Torque, 0.3, 4),
    ] {
        let fine = episodes(&config(mode, Integrator::Rk4, 1.25e-4, sigma), n, scale);
        let rk4 = episodes(&config(mode, Integrator::Rk4, 1e-3, sigma), n, scale);
        let rosw = episodes(
            &config(mode, Integrator::rosenbrock_w_default(), 1e-3, sigma),
            n,
            scale,
        );
        let (s_rk4, x_rk4, t_rk4) = agreement(&fine, &rk4);
        let (s_rosw, x_rosw, t_rosw) = agreement(&fine, &rosw);
        let d = sorted_toe_deviations(&fine, &rosw);
        let median = d.get(d.len() / 2).copied().unwrap_or(0.0);
        let mean = fine.iter().map(|o| o.steps as f64).sum::<f64>() / n as f64;
        eprintln!(
            "{mode:?}: fine mean steps {mean:.1}; same end: RK4 1 ms {s_rk4}/{n} (toe within \
             {x_rk4:.1e} m, strike {t_rk4:.1e} s), Rosenbrock-W {s_rosw}/{n} (toe within \
             {x_rosw:.1e} m, median {median:.1e}, strike {t_rosw:.1e} s)"
        );
        for (i, (a, b)) in fine.iter().zip(&rosw).enumerate() {
            if a.steps != b.steps || a.fall != b.fall {
                eprintln!("  episode {i}: fine {a:?}\n              rosw {b:?}");
            }
        }
        let floor = match mode {
            NeckMode::Torque => s_rk4.saturating_sub(2),
            _ => n as usize - slack,
        };
        assert!(
            s_rosw >= floor,
            "{mode:?}: {s_rosw}/{n} episodes end as fine RK4's (RK4 1 ms {s_rk4})"
        );
    }
}
