//! Cooperative interruption ([`headstab::cancel`]). The stop flag is process-wide, so this file
//! holds a single test: a test binary of its own, with nothing running beside it that a stop
//! request could interrupt.

mod common;

use common::{cycle, walker_dt};
use headstab::{cancel, HeadstabError, Model, RoughTerrain};

#[test]
fn a_stop_request_interrupts_walking_and_clearing_it_lets_walking_resume() {
    let w = walker_dt(Model::B, 1e-3);
    let c = cycle(&w);
    let walk = || {
        let mut st = w.start_after_heel_strike(&c.xi, 0.0).unwrap();
        w.walk(&mut st, &mut RoughTerrain::flat(), 3, None)
    };

    cancel::clear();
    assert!(cancel::check().is_ok());
    assert_eq!(
        walk().unwrap().steps.len(),
        3,
        "the limit cycle walks on flat ground"
    );

    cancel::request();
    assert!(matches!(cancel::check(), Err(HeadstabError::Interrupted)));
    assert!(
        matches!(walk(), Err(HeadstabError::Interrupted)),
        "a pending request stops the integrator before the first step ends"
    );

    cancel::clear();
    assert!(cancel::check().is_ok());
    assert_eq!(
        walk().unwrap().steps.len(),
        3,
        "a withdrawn request leaves no trace"
    );
}
