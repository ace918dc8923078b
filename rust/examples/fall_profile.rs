//! How a walker falls at small texture: the fall thresholds of its stationary states and the
//! probability that one large slope fells it when the later slopes are random.
//!
//! ```text
//! cargo run --release --example fall_profile -- [sigma (default 0.01)] [model A|B (default B)]
//! ```
//! Walks 1500 steps on terrain of texture `sigma` from the limit cycle (restarting there after a
//! fall) and keeps every tenth pre-impact state. For each kept state it prints summary
//! statistics of the flat-ground fall threshold of the next slope
//! ([`headstab::mfpt::fall_thresholds`], horizon 4), in std units. Then, for slopes of 3 to 6.5
//! std stepped onto from the first 40 states, followed by 10 steps on random slopes (200
//! continuations each), it prints the fall fraction `P` and `phi(e) P`, the density of the
//! nominal fall probability over the size `e` of that slope.
//!
//! Measured on Model B at sigma 0.01: thresholds 6.55 +- 0.33 std (5.4 to 7.8); `P` is 0.0006 at
//! 4.5 std, 0.011 at 5, 0.065 at 5.5, 0.21 at 6 and 0.53 at 6.5 std, so `phi P` peaks near 5
//! std, 1.5 std below the typical threshold: falls are a large slope followed by unlucky ones,
//! which a proposal of the large slope alone cannot make likely.

use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::fall_thresholds;
use headstab::{Model, Walker};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn main() {
    let mut args = std::env::args().skip(1);
    let sigma: f64 = args.next().map_or(0.01, |s| s.parse().expect("sigma"));
    let model = match args.next().as_deref() {
        Some("A") => Model::A,
        _ => Model::B,
    };
    let w = Walker::paper(model);
    let c = paper_limit_cycle(&w).expect("limit cycle");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = Normal::new(0.0, sigma).expect("sigma > 0");
    let mut xi = c.xi;
    let mut states = vec![];
    for k in 0..1500 {
        let (r, x) = w.step_map(&xi, n.sample(&mut rng)).expect("step");
        if r.fall.is_some() {
            xi = c.xi;
            continue;
        }
        xi = x;
        if k % 10 == 9 {
            states.push(xi);
        }
    }
    let mut ups: Vec<f64> = states
        .iter()
        .filter_map(|x| fall_thresholds(&w, x, 4).expect("thresholds").up)
        .map(|t| t / sigma)
        .collect();
    ups.sort_by(|a, b| a.total_cmp(b));
    let m = ups.iter().sum::<f64>() / ups.len() as f64;
    let sd = (ups.iter().map(|u| (u - m).powi(2)).sum::<f64>() / ups.len() as f64).sqrt();
    println!(
        "{} states: uphill threshold {m:.3} +- {sd:.3} std, min {:.3}, max {:.3}",
        ups.len(),
        ups[0],
        ups[ups.len() - 1]
    );
    for e in [3.0f64, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5] {
        let (mut falls, mut total) = (0u32, 0u32);
        for x in states.iter().take(40) {
            for rep in 0..200 {
                let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + rep);
                let (r, mut y) = w.step_map(x, e * sigma).expect("step");
                let mut fell = r.fall.is_some();
                for _ in 0..10 {
                    if fell {
                        break;
                    }
                    let (r, z) = w.step_map(&y, n.sample(&mut r2)).expect("step");
                    fell = r.fall.is_some();
                    y = z;
                }
                falls += fell as u32;
                total += 1;
            }
        }
        let p = falls as f64 / total as f64;
        let phi = (-0.5 * e * e).exp() / (2.0 * std::f64::consts::PI).sqrt();
        println!(
            "slope {e} std: P(fall) {p:.4} ({falls}/{total}), phi P {:.3e}",
            phi * p
        );
    }
}
