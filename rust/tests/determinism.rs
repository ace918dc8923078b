//! Same seed, same result, whatever the number of threads; invalid parameters name the field.

mod common;

use common::{cycle, episodes};
use headstab::mfpt::direct::Episode;
use headstab::{HeadstabError, Model, NeckDrive, Walker, WalkerParams};

fn episodes_with_threads(threads: usize) -> Vec<Episode> {
    let w = Walker::paper(Model::A);
    let xi = cycle(&w).xi;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| episodes(&w, &xi, 0.02, 42, 12, 200))
}

#[test]
fn identical_results_with_one_and_two_threads() {
    let one = episodes_with_threads(1);
    let two = episodes_with_threads(2);
    assert_eq!(one, two);
    // and the episodes differ from each other (the streams are distinct)
    assert!(one.iter().any(|e| e.steps != one[0].steps));
    assert!(one.iter().any(|e| e.fall.is_some()));
}

#[test]
fn invalid_parameters_are_rejected_naming_the_field() {
    for (field, value) in [
        ("m_h", -1.0),
        ("dt", 0.0),
        ("k_hip_d", -2.0),
        ("theta_c", 1.7),
    ] {
        let mut p = WalkerParams::default();
        p.set(field, value).unwrap();
        match Walker::new(Model::B, p, NeckDrive::PaperPd) {
            Err(HeadstabError::InvalidParameter { field: f, reason }) => {
                assert_eq!(f, field);
                assert!(!reason.is_empty());
            }
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn non_finite_section_state_is_an_error_not_a_panic() {
    let w = Walker::paper(Model::B);
    let mut xi = cycle(&w).xi;
    xi[1] = f64::NAN;
    assert!(matches!(
        w.step_map(&xi, 0.0),
        Err(HeadstabError::InvalidArgument { .. })
    ));
}
