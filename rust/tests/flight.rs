//! The flight-phase variant against the pinned walker (MODEL.md section 5): on episodes without
//! lift-off both walk the same steps bit for bit; with lift-off every flight ends in a touchdown
//! or a fall, and the walker walks on after it.

use headstab::flight::FlightPhaseProcess;
use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::{StepOutcome, StepProcess, Stream, WalkerProcess};
use headstab::{Model, Walker};

/// Episodes of both processes from the limit cycle on the same terrain streams, compared step by
/// step: identical (outcomes and full states) up to the step in which the flight variant first
/// lifts off. Returns (episodes without any lift-off, compared to their end; steps compared in
/// all).
fn compare(model: Model, sigma: f64, episodes: u64, cap: u64) -> (u64, u64) {
    let w = Walker::paper(model);
    let xi = paper_limit_cycle(&w).unwrap().xi;
    let (mut plain, mut compared) = (0, 0);
    for e in 0..episodes {
        let stream = Stream::episode(11, e);
        let mut a = WalkerProcess::new(&w, sigma).unwrap();
        let mut b = FlightPhaseProcess::new(&w, sigma).unwrap();
        a.reset(&xi, stream).unwrap();
        b.reset(&xi, stream).unwrap();
        for step in 0..cap {
            let ob = b.step().unwrap();
            if b.stats.liftoffs > 0 {
                break;
            }
            let oa = a.step().unwrap();
            assert_eq!(oa, ob, "{model:?} episode {e} step {step}");
            assert_eq!(a.state(), b.state());
            compared += 1;
            if matches!(oa, StepOutcome::Fall(_)) || step + 1 == cap {
                plain += 1;
                break;
            }
        }
    }
    (plain, compared)
}

#[test]
fn without_liftoff_the_flight_variant_is_the_pinned_walker_bit_for_bit() {
    let mut plain = 0;
    // every episode lifts off sooner or later (often in its falling step); Model B at sigma
    // 0.02 walks its first 40 steps without lift-off in most episodes
    let cases = [
        (Model::A, 0.01, 150),
        (Model::A, 0.02, 150),
        (Model::B, 0.02, 40),
        (Model::B, 0.03, 150),
    ];
    for (model, sigma, cap) in cases {
        let (p, steps) = compare(model, sigma, 16, cap);
        eprintln!("{model:?} sigma {sigma}: {p} of 16 episodes without lift-off, {steps} steps");
        assert!(steps > 16, "{model:?}");
        plain += p;
    }
    assert!(
        plain > 0,
        "no episode without lift-off to compare to its end"
    );
}

#[test]
fn every_flight_ends_in_a_touchdown_or_a_fall() {
    let w = Walker::paper(Model::B);
    let xi = paper_limit_cycle(&w).unwrap().xi;
    let mut total = headstab::flight::FlightStats::default();
    for e in 0..24 {
        let mut pr = FlightPhaseProcess::new(&w, 0.03).unwrap();
        pr.reset(&xi, Stream::episode(3, e)).unwrap();
        while pr.steps() < 300 {
            if let StepOutcome::Fall(_) = pr.step().unwrap() {
                break;
            }
        }
        total.add(&pr.stats);
    }
    let s = total;
    eprintln!("{s:?}");
    assert!(
        s.liftoffs > 0,
        "Model B lifts off at sigma 0.03 (MODEL.md section 5)"
    );
    assert_eq!(
        s.liftoffs,
        s.ended_old_toe + s.ended_heel_strike + s.ended_fall
    );
    assert!(s.grazing <= s.ended_old_toe);
    assert!(s.flight_time >= 0.0 && s.flight_time_max <= s.flight_time);
    // flights are short: the walker falls back within a step
    assert!(s.flight_time_max < 1.0, "{}", s.flight_time_max);
}
