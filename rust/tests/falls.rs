//! Fall conditions and heel-strike location (MODEL.md section 5), against geometry written out
//! by hand from the contract and against a second, much finer integration.

mod common;

use common::kin::height;
use common::{cycle, walker_dt};
use headstab::events::{check_fall, within_envelope, FallReason, MAX_RATE};
use headstab::model::{LP, NQ, PHI, THETA};
use headstab::walker::Advance;
use headstab::{Integrator, Model, NeckDrive, RoughTerrain, Trajectory, Walker, WalkerParams};

/// `e(u) = (sin u, cos u)` of MODEL.md section 2.
fn e(u: f64) -> [f64; 2] {
    [u.sin(), u.cos()]
}

/// Heights above the ground line of slope `s` of hip, neck base, head base and head mass,
/// from MODEL.md section 2 directly.
fn contact_heights(q: &[f64; NQ], s: f64, p: &WalkerParams) -> [f64; 4] {
    let add = |a: [f64; 2], l: f64, u: f64| [a[0] + l * e(u)[0], a[1] + l * e(u)[1]];
    let hip = add([0.0, 0.0], q[LP], q[PHI]);
    let n0 = add(hip, p.l_t, q[3]);
    let n1 = add(n0, p.l_n, q[4]);
    let head = add(n1, p.l_h, q[5]);
    [
        height(hip, s),
        height(n0, s),
        height(n1, s),
        height(head, s),
    ]
}

/// Angle `u` with `height(base + l e(u)) = target` on slope `s`, leaning forward (the height
/// of `l e(u)` above a line of slope `s` is `l cos(u + s)`).
fn angle_for(base_height: f64, l: f64, target: f64, s: f64) -> f64 {
    ((target - base_height) / l).acos() - s
}

/// A configuration with `phi`, on slope `s`, whose contact points have the given heights above
/// the ground (the hip's from phi; the others solved for the torso, neck and head angles).
fn configuration(phi: f64, s: f64, n0: f64, n1: f64, head: f64, p: &WalkerParams) -> [f64; NQ] {
    let hip = (phi + s).cos();
    let alpha = angle_for(hip, p.l_t, n0, s);
    let gamma = angle_for(n0, p.l_n, n1, s);
    let beta = angle_for(n1, p.l_h, head, s);
    [phi, 1.0, 0.2, alpha, gamma, beta]
}

/// Body contact fires for each contact point alone (hip, neck base, head base, head mass) at or
/// below the ground line of a sloped stance, up- and downhill, forward and backward, and not
/// when the same point is just above it; the `forward` flag is the sign of phi. Heights are
/// computed by hand from the contract, not by the skeleton code.
#[test]
fn body_contact_from_each_point_on_sloped_ground() {
    let p = WalkerParams::default();
    for (phi, s) in [(1.0f64, 0.2f64), (0.9, -0.15), (-1.0, -0.2), (-0.9, 0.15)] {
        let hip_h = (phi + s).cos();
        assert!(
            hip_h > 0.2 && hip_h + 0.015 < p.l_t,
            "test geometry: hip height {hip_h}"
        );
        for point in 1..4 {
            for (depth, falls) in [(-0.01, true), (-1e-6, true), (1e-6, false), (0.01, false)] {
                // heights of (neck base, head base, head mass): the tested point at `depth`,
                // the others above the ground and within reach of their links
                let h = match point {
                    1 => [depth, 0.04, 0.1],
                    2 => [0.04, depth, 0.06],
                    _ => [0.04, 0.07, depth],
                };
                let q = configuration(phi, s, h[0], h[1], h[2], &p);
                let got = contact_heights(&q, s, &p);
                assert!((got[point] - depth).abs() < 1e-12, "test geometry {got:?}");
                assert!(
                    (0..4).all(|i| i == point || got[i] > 0.02),
                    "test geometry {got:?}"
                );
                let fall = check_fall(&q, s, 0.3, &p);
                if falls {
                    let f = fall.unwrap_or_else(|| panic!("point {point} at {depth}: no fall"));
                    assert_eq!(f.reason, FallReason::BodyContact, "point {point}");
                    assert_eq!(f.forward, phi > 0.0);
                    assert_eq!(f.step_time, 0.3);
                } else {
                    assert!(fall.is_none(), "point {point} above ground: {fall:?}");
                }
            }
        }
    }
    // the hip alone: a stance leg leaning into an uphill slope (phi + s > pi/2) with the torso
    // upright; the same phi on flat ground is no fall
    for (phi, s) in [(1.15, 0.45), (-1.15, -0.45)] {
        let q = [phi, 1.0, 0.2, 0.0, 0.0, 0.0];
        let got = contact_heights(&q, s, &p);
        assert!(got[0] < 0.0 && got[1..].iter().all(|&h| h > 0.0), "{got:?}");
        let f = check_fall(&q, s, 0.1, &p).unwrap();
        assert_eq!(f.reason, FallReason::BodyContact);
        assert_eq!(f.forward, phi > 0.0);
        assert!(check_fall(&q, 0.0, 0.1, &p).is_none());
    }
}

/// Toppling is |phi| > phi_max whatever the slope, every point above the ground, in both
/// directions; just inside phi_max nothing fires.
#[test]
fn toppled_on_sloped_ground_both_ways() {
    let p = WalkerParams::default();
    for (phi, s) in [(1.25, -0.5), (-1.25, 0.5), (1.21, 0.0), (-1.21, 0.0)] {
        let q = [phi, 1.0, 0.2, 0.0, 0.0, 0.0];
        assert!(contact_heights(&q, s, &p).iter().all(|&h| h > 0.0));
        let f = check_fall(&q, s, 0.2, &p).unwrap();
        assert_eq!(f.reason, FallReason::Toppled);
        assert_eq!(f.forward, phi > 0.0);
        let mut inside = q;
        inside[PHI] = phi.signum() * (p.phi_max - 1e-9);
        if contact_heights(&inside, s, &p).iter().all(|&h| h > 0.0) {
            assert!(check_fall(&inside, s, 0.2, &p).is_none());
        }
    }
}

/// Stall through t_max in a simulation: with t_max shorter than the gait's step the walker
/// stalls at the first grid point past t_max (at most one step of the scheme late: `dt` for
/// RK4, `h_max` for Model A's Dormand-Prince under the default), before any heel strike; with
/// t_max longer it walks.
#[test]
fn stall_ends_a_step_longer_than_t_max() {
    let c = cycle(&Walker::paper(Model::A));
    let dp_h_max = match Integrator::dormand_prince_model_a() {
        Integrator::DormandPrince { h_max, .. } => h_max,
        _ => unreachable!(),
    };
    for (integrator, late_max) in [(Integrator::Rk4, 1e-3), (Integrator::Auto, dp_h_max)] {
        for (t_max, stalls) in [(0.25, true), (c.step_period + 0.05, false)] {
            let p = WalkerParams {
                t_max,
                integrator,
                ..WalkerParams::default()
            };
            let w = Walker::new(Model::A, p.clone(), NeckDrive::PaperPd).unwrap();
            let mut st = w.start_after_heel_strike(&c.xi, 0.0).unwrap();
            let out = w.walk(&mut st, &mut RoughTerrain::flat(), 3, None).unwrap();
            if stalls {
                assert!(out.steps.is_empty());
                let f = out.fall.expect("a stall");
                assert_eq!(f.reason, FallReason::Stall);
                assert!(f.step_time > t_max && f.step_time <= t_max + late_max + 1e-9);
                assert!((st.time - f.step_time).abs() < 1e-12);
            } else {
                assert_eq!(out.steps.len(), 3);
                assert!(out.fall.is_none());
            }
        }
    }
}

/// `Diverged`: huge constant neck torques blow Model B's head up; the episode ends with
/// `Diverged` (not another reason, not a panic), the state kept is inside the envelope, and the
/// very next RK4 step from it leaves the envelope (the walker stopped exactly there).
#[test]
fn diverged_under_extreme_neck_torques() {
    let c = cycle(&Walker::paper(Model::B));
    let w = Walker::new(
        Model::B,
        WalkerParams::default(),
        NeckDrive::External([2e4, -2e4]),
    )
    .unwrap();
    let mut st = w.start_after_heel_strike(&c.xi, 0.0).unwrap();
    let out = w.walk(&mut st, &mut RoughTerrain::flat(), 5, None).unwrap();
    let f = out.fall.expect("a fall");
    assert_eq!(f.reason, FallReason::Diverged, "{f:?}");
    let mut x = [0.0; 12];
    x[..6].copy_from_slice(&st.q);
    x[6..].copy_from_slice(&st.qd);
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(st.qd.iter().all(|v| v.abs() <= MAX_RATE));
    let rhs = |s: &[f64; 12]| w.dynamics.rhs(s);
    let next = headstab::integrate::rk4_step(&rhs, &x, w.params().dt);
    assert!(!within_envelope(&next));
}

/// Swing-toe height (by hand) of a state.
fn toe_height(q: &[f64; NQ], s: f64, p: &WalkerParams) -> f64 {
    let hip = [q[LP] * q[PHI].sin(), q[LP] * q[PHI].cos()];
    let psi = q[THETA] - q[PHI];
    height(
        [hip[0] + p.l_p0 * psi.sin(), hip[1] - p.l_p0 * psi.cos()],
        s,
    )
}

/// Integrate one single support from just after a heel strike on the cycle to the next event.
fn one_step(
    w: &Walker,
    xi: &[f64; 12],
    slope: f64,
) -> (Advance, headstab::WalkerState, Trajectory) {
    let mut st = w.start_after_heel_strike(xi, slope).unwrap();
    let mut rec = Trajectory::new(1);
    let adv = w.integrate(&mut st, f64::INFINITY, Some(&mut rec)).unwrap();
    (adv, st, rec)
}

/// Heel-strike location: on flat and sloped ground the located swing toe is on the ground line
/// (hand-computed height) to the event tolerance, strictly inside an integration step (not on
/// the grid), the toe above the ground one step before, and at the same time as a 16x finer
/// integration locates it (a second method: the two agree to RK4's error, far below the 1 ms
/// grid).
#[test]
fn heel_strike_is_located_on_the_ground_line() {
    for model in [Model::A, Model::B] {
        let c = cycle(&Walker::paper(model));
        for slope in [0.0, 0.03, -0.03] {
            let coarse = Walker::paper(model);
            let fine = walker_dt(model, 1e-3 / 16.0);
            let (adv, st, rec) = one_step(&coarse, &c.xi, slope);
            assert_eq!(adv, Advance::PreImpact, "{model:?} slope {slope}");
            let p = coarse.params();
            let h = toe_height(&st.q, slope, p);
            assert!(h.abs() <= 1e-11, "{model:?}: toe height {h:e} at the event");
            assert!(st.q[THETA] > p.theta_c);
            let on_grid = (st.step_time / p.dt).round() * p.dt;
            assert!((st.step_time - on_grid).abs() > 1e-9, "event on the grid");
            // the sample before the event: the toe above the ground
            let n = rec.len();
            assert!(toe_height(&rec.q[n - 2], slope, p) > 0.0);
            let (adv_f, st_f, _) = one_step(&fine, &c.xi, slope);
            assert_eq!(adv_f, Advance::PreImpact);
            let dt_event = (st.step_time - st_f.step_time).abs();
            eprintln!("{model:?} slope {slope}: event at {:.6} s, finer integration {dt_event:.2e} s away", st.step_time);
            // RK4 at 1 ms: Model A's event is exact to ~1e-8 s, Model B's (stiff neck mode)
            // to ~2e-5 s; an event taken at a grid point would be up to 1e-3 s off
            let bound = if model == Model::A { 1e-7 } else { 1e-4 };
            assert!(dt_event < bound, "{model:?} slope {slope}: {dt_event:e} s");
        }
    }
}

/// The theta_c guard and re-arming after a scuff: in mid-swing the rigid swing leg dips below
/// the ground (scuff) while theta < theta_c and no heel strike happens there; the toe comes up
/// before the strike. With theta_c lowered to a value at which the toe is still below the ground
/// the event is unchanged (the toe must first come up: re-arming), and with theta_c raised
/// above the cycle's strike angle the walker does not strike where it used to.
#[test]
fn no_heel_strike_before_theta_c_and_re_arming_after_a_scuff() {
    for model in [Model::A, Model::B] {
        let w = Walker::paper(model);
        let c = cycle(&w);
        let p = w.params().clone();
        let (adv, st, rec) = one_step(&w, &c.xi, 0.0);
        assert_eq!(adv, Advance::PreImpact);
        let heights: Vec<f64> = rec.q.iter().map(|q| toe_height(q, 0.0, &p)).collect();
        // a scuff: samples with the toe below the ground and theta < theta_c, before the event
        let scuff: Vec<usize> = (0..rec.len() - 1)
            .filter(|&i| heights[i] < 0.0 && rec.q[i][THETA] < p.theta_c)
            .collect();
        assert!(!scuff.is_empty(), "{model:?}: no scuff in the swing");
        let last_scuff = *scuff.last().unwrap();
        // re-armed: the toe came up between the scuff and the strike
        assert!(heights[last_scuff..rec.len() - 1].iter().any(|&h| h > 0.0));
        // theta where it first exceeds a low threshold, the toe still below: re-arming needed
        let low = (0..rec.len())
            .find(|&i| rec.q[i][THETA] > 0.0 && heights[i] < 0.0)
            .map(|i| rec.q[i][THETA]);
        if let Some(theta_low) = low {
            let w_low = Walker::new(
                model,
                WalkerParams {
                    theta_c: theta_low.max(1e-3),
                    ..p.clone()
                },
                NeckDrive::PaperPd,
            )
            .unwrap();
            let (adv_l, st_l, _) = one_step(&w_low, &c.xi, 0.0);
            assert_eq!(adv_l, Advance::PreImpact);
            assert!(
                (st_l.step_time - st.step_time).abs() < 1e-12,
                "{model:?}: theta_c = {theta_low}: strike at {} instead of {}",
                st_l.step_time,
                st.step_time
            );
        } else {
            panic!("{model:?}: the toe was never below ground with theta > 0");
        }
        // theta_c above the strike angle: no strike at the old event
        let w_high = Walker::new(
            model,
            WalkerParams {
                theta_c: st.q[THETA] + 0.05,
                ..p.clone()
            },
            NeckDrive::PaperPd,
        )
        .unwrap();
        let (adv_h, st_h, _) = one_step(&w_high, &c.xi, 0.0);
        assert!(st_h.step_time > st.step_time + 0.01, "{model:?}: {adv_h:?}");
        if adv_h == Advance::PreImpact {
            assert!(st_h.q[THETA] > st.q[THETA] + 0.05);
        }
    }
}

/// `clearance_height`, the swing toe's height when `theta` passes `theta_c`: for Model A and B,
/// on flat and sloped ground and for three thresholds, the value recorded matches the
/// hand-computed toe height at `theta_c` from a 16x finer RK4 trajectory (interpolated between
/// its two samples around `theta_c`): to 10 um under RK4 at 1 ms (measured: 4e-7 m for A, 4e-6
/// m for B, whose stiff neck mode RK4 resolves less well), to 0.1 mm under the default schemes'
/// longer steps (measured: up to 4e-5 m, linear interpolation over a step of several ms).
#[test]
fn clearance_height_is_the_toe_height_at_theta_c() {
    for model in [Model::A, Model::B] {
        let c = cycle(&Walker::paper(model));
        for slope in [0.0, 0.02, -0.02] {
            for theta_c in [0.05, 0.1, 0.15] {
                let with = |p: WalkerParams| {
                    Walker::new(model, WalkerParams { theta_c, ..p }, NeckDrive::PaperPd).unwrap()
                };
                let fine = with(walker_dt(model, 1e-3 / 16.0).params().clone());
                let (_, _, rec) = one_step(&fine, &c.xi, slope);
                let p = fine.params();
                let i = (0..rec.len() - 1)
                    .find(|&i| rec.q[i][THETA] <= theta_c && rec.q[i + 1][THETA] > theta_c)
                    .expect("theta passes theta_c");
                let (q0, q1) = (&rec.q[i], &rec.q[i + 1]);
                let f = (theta_c - q0[THETA]) / (q1[THETA] - q0[THETA]);
                let (h0, h1) = (toe_height(q0, slope, p), toe_height(q1, slope, p));
                let reference = h0 + f * (h1 - h0);
                for (w, tol) in [
                    (with(WalkerParams::default()), 1e-4),
                    (with(walker_dt(model, 1e-3).params().clone()), 1e-5),
                ] {
                    let (_, st, _) = one_step(&w, &c.xi, slope);
                    let h = st.clearance_height.expect("recorded");
                    assert!(
                        (h - reference).abs() < tol,
                        "{model:?} slope {slope} theta_c {theta_c}: {h:e} against {reference:e}"
                    );
                }
            }
        }
    }
}

/// A pre-impact state of Model B on a fall path at sigma 0.0075 (entrance state 3 of the kernel
/// pool of seed 1, two steps after a kick of 6.6 std; `cargo run --release --example kick_cmc --
/// profile 0.0075 1`): the next step, on an uphill slope of about 0.0128 rad, brings the swing
/// toe down to within a millimetre of the ground just after `theta_c` and up again.
const SKIMMING: [f64; 12] = [
    0.28469001147369044,
    -1.9293208068445873,
    0.9072387904707765,
    -0.020304696906473286,
    0.00012753706600158933,
    -0.18993500823262735,
    -0.017587572960703318,
    -0.0893481862270202,
    -0.0030725649676539095,
    -0.015446151917203482,
    -0.01492151101517214,
    -0.00566743809455334,
];

/// `clearance_trough`, the swing toe's first trough past `theta_c`: on a step that skims the
/// ground after `theta_c` ([`SKIMMING`], four slopes), the value recorded matches the lowest
/// toe height, computed by hand, of a RK4 trajectory at 1/16 ms between `theta_c` and its first
/// rise: to 10 um under the default scheme's steps of several ms (measured: 2.2e-6 m, where the
/// linear interpolation of `clearance_height` is 3.3e-5 m off), and it is below the height at
/// `theta_c`. (RK4 at 1 ms is not compared: on this path its integration error moves the
/// trough by 0.21 mm.) On the limit cycle's steps, whose toe comes down to the heel strike
/// without rising again, there is none.
#[test]
fn clearance_trough_is_the_lowest_toe_height_after_theta_c() {
    let model = Model::B;
    let fine = walker_dt(model, 1e-3 / 16.0);
    let p = fine.params();
    for slope in [0.0120, 0.0124, 0.0128, 0.0132] {
        let (_, st, rec) = one_step(&fine, &SKIMMING, slope);
        let h: Vec<f64> = rec.q.iter().map(|q| toe_height(q, slope, p)).collect();
        let i = (0..rec.len() - 1)
            .find(|&i| rec.q[i][THETA] <= p.theta_c && rec.q[i + 1][THETA] > p.theta_c)
            .expect("theta passes theta_c");
        assert!(h[i + 1] > 0.0, "slope {slope}: the toe is above the ground");
        let j = (i + 1..h.len() - 1)
            .find(|&j| h[j + 1] > h[j])
            .expect("the toe rises again");
        assert!(h[i + 1..=j].iter().all(|&x| x > 0.0));
        let reference = h[j];
        assert!(
            reference > 0.0 && reference < 2e-3,
            "slope {slope}: {reference:e}"
        );
        assert!((st.clearance_trough().expect("recorded") - reference).abs() < 1e-8);
        let (adv, st, _) = one_step(&Walker::paper(model), &SKIMMING, slope);
        assert_eq!(adv, Advance::PreImpact, "slope {slope}");
        let got = st.clearance_trough().expect("recorded");
        let hc = st.clearance_height.expect("recorded");
        assert!(
            (got - reference).abs() < 1e-5,
            "slope {slope}: {got:e} against {reference:e}"
        );
        assert!(got < hc, "slope {slope}: trough {got:e}, at theta_c {hc:e}");
    }
    for model in [Model::A, Model::B] {
        let w = Walker::paper(model);
        let c = cycle(&w);
        for slope in [0.0, 0.02, -0.02] {
            let (r, _) = w.step_map(&c.xi, slope).unwrap();
            assert!(r.fall.is_none());
            assert_eq!(r.clearance_trough, None, "{model:?} slope {slope}");
        }
    }
}

/// The heel-strike guard's rule holds in continuous time (MODEL.md section 5: the toe's height
/// crosses zero from above): a toe that dips under the ground and out again between two
/// integration samples strikes there. So at the edge of the set of slopes whose swing toe, above
/// the ground at `theta_c`, strikes early, its trough only touches the ground: the strike is
/// tangential, the toe's normal velocity vanishing there (`-sqrt(2 a d)` for a dip of depth `d`
/// at normal acceleration `a`). A guard that only watches the samples' signs strikes, at that
/// edge, on a sample: the toe then comes down at `a` times that sample's distance from the
/// trough, up to `a dt / 2`. Checked on three RK4 grids and three Rosenbrock-W grids, whose
/// samples fall at different places of the dip; the toe's rate is differentiated numerically
/// from the contract's geometry.
#[test]
fn at_the_edge_of_early_strikes_the_toe_grazes_the_ground() {
    let model = Model::B;
    let rosw = |f: f64| {
        let integrator = Integrator::RosenbrockW {
            h: 7.5e-3 * f,
            h_first: 3.125e-4 * f,
        };
        let params = WalkerParams {
            integrator,
            ..WalkerParams::default()
        };
        Walker::new(model, params, NeckDrive::PaperPd).unwrap()
    };
    let walkers = [
        walker_dt(model, 1e-3),
        walker_dt(model, 1.003e-3),
        walker_dt(model, 1.006e-3),
        rosw(1.0),
        rosw(1.006),
        rosw(1.018),
    ];
    for w in &walkers {
        let p = w.params();
        // early: struck before the toe came up again (no trough)
        let strike = |s: f64| {
            let (adv, st, _) = one_step(w, &SKIMMING, s);
            assert_eq!(adv, Advance::PreImpact, "slope {s}");
            (st.clearance_trough().is_none(), st)
        };
        let (mut above, mut below) = (0.012, 0.020);
        assert!(!strike(above).0 && strike(below).0);
        for _ in 0..60 {
            let mid = 0.5 * (above + below);
            if strike(mid).0 {
                below = mid;
            } else {
                above = mid;
            }
        }
        let (_, st) = strike(below);
        let e = 1e-7;
        let along = |t: f64| -> [f64; NQ] { std::array::from_fn(|k| st.q[k] + t * st.qd[k]) };
        let rate = (toe_height(&along(e), below, p) - toe_height(&along(-e), below, p)) / (2.0 * e);
        let (_, walk_on) = strike(above);
        assert!(
            rate.abs() < 1e-4,
            "{:?}: edge at slope {below}, the toe comes down at {rate:e} m/s at the strike \
             (t = {} s); at the slope above its trough is {:?}",
            p.integrator,
            st.step_time,
            walk_on.clearance_trough()
        );
        // early: at the trough's time, about a third of the way through the swing
        assert!(st.step_time < 0.5 * walk_on.step_time);
    }
}
