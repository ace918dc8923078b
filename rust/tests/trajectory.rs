//! Recorded time series: mechanical power is the time derivative of mechanical energy, and the
//! heel-strike losses show as jumps.

mod common;

use common::{cycle, walker_dt};
use headstab::{Model, RoughTerrain, Trajectory};

/// Under RK4 at 1 ms, whose samples are dense enough for the trapezoid rule (the default's
/// Rosenbrock-W and Dormand-Prince steps reach 5 and 20 ms).
#[test]
fn power_integrates_to_the_energy_change_within_each_step() {
    for model in [Model::A, Model::B] {
        let w = walker_dt(model, 1e-3);
        let c = cycle(&w);
        let mut st = w.start_after_heel_strike(&c.xi, 0.0).unwrap();
        let mut rec = Trajectory::new(1);
        let out = w
            .walk(&mut st, &mut RoughTerrain::flat(), 3, Some(&mut rec))
            .unwrap();
        assert_eq!(out.steps.len(), 3);
        assert!(rec.len() > 1000);
        // the steps' samples, split at the heel strikes (the step counter changes)
        let mut start = 0;
        let mut checked = 0;
        for i in 1..rec.len() {
            if rec.step[i] != rec.step[i - 1] || i == rec.len() - 1 {
                let end = i - 1;
                let mut work = 0.0;
                for k in start..end {
                    work += 0.5 * (rec.power[k] + rec.power[k + 1]) * (rec.t[k + 1] - rec.t[k]);
                }
                let de = rec.energy[end] - rec.energy[start];
                // measured: 0.08 % (A) and 0.02 % (B), the trapezoid rule's error at 1 ms samples
                // across the post-impact power transient; a wrong power term is off by far more
                assert!(
                    (work - de).abs() < 2e-3 * de.abs(),
                    "{model:?}: work {work} vs energy change {de}"
                );
                checked += 1;
                start = i;
            }
        }
        assert!(checked >= 3);
        // on the cycle the impact losses balance the work of the actuators over a step
        let s = &out.steps[2];
        assert!(s.impact.kinetic_energy_post < s.impact.kinetic_energy_after_impulse);
        assert!(s.impact.toe_off_impulse > 0.0);
        assert!((s.period - c.step_period).abs() < 1e-9);
    }
}
