//! MODEL.md section 8's acceptance for any integrator: the flat-ground fixed point's distance to
//! the converged one (RK4 at 62.5 us), and on seeded rough terrain the number of episodes that
//! fall at the same step as fine RK4 (125 us), beside RK4 at 1 ms.
//!
//! `cargo run --release --example accuracy -- --model B --episodes 128 --integrator rk4
//!  --integrator '{"kind":"rosenbrock_w","rtol":1e-4,"atol":1e-5,"h_max":0.01}'`
//!
//! Every integrator starts its episodes from the same state (the fine reference's fixed point)
//! on the same terrain streams (seed 11, episodes 0..n), with the step cap `--cap`; an episode
//! agrees when both runs fall at the same step, or both reach the cap. The reference runs are
//! cached in `--cache` (JSON) because they dominate the cost. Prints one JSON line per
//! integrator.

use std::collections::BTreeMap;

use headstab::limit_cycle::{find_limit_cycle, paper_table, NewtonOptions};
use headstab::mfpt::direct::run_one;
use headstab::mfpt::{Stream, WalkerProcess};
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};
use rayon::prelude::*;
use serde_json::{json, Value};

const SEED: u64 = 11;

fn walker(model: Model, integrator: Integrator, dt: f64) -> Walker {
    let p = WalkerParams {
        integrator,
        dt,
        ..WalkerParams::default()
    };
    Walker::new(model, p, NeckDrive::PaperPd).unwrap()
}

fn fixed_point(w: &Walker) -> [f64; 12] {
    find_limit_cycle(w, &paper_table(w.model()), &NewtonOptions::default())
        .unwrap()
        .xi
}

fn fall_steps(w: &Walker, xi: &[f64; 12], sigma: f64, n: u64, cap: u64) -> Vec<u64> {
    let p = WalkerProcess::new(w, sigma).unwrap();
    (0..n)
        .into_par_iter()
        .map(|i| {
            run_one(&p, xi, Stream::episode(SEED, i), cap)
                .unwrap()
                .steps
        })
        .collect()
}

fn dist(a: &[f64; 12], b: &[f64; 12]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut model = Model::B;
    let mut episodes = 128u64;
    let mut cap = 5000u64;
    let mut cache = String::new();
    let mut sigmas = vec![0.02, 0.03];
    let mut integrators: Vec<(Integrator, f64)> = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let v = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--model" => model = Model::parse(&v).expect("model A or B"),
            "--episodes" => episodes = v.parse().expect("count"),
            "--cap" => cap = v.parse().expect("count"),
            "--cache" => cache = v,
            "--sigmas" => sigmas = v.split(',').map(|s| s.parse().expect("rad")).collect(),
            "--integrator" => integrators.push(match v.as_str() {
                "rk4" => (Integrator::Rk4, 1e-3),
                "dp" => (Integrator::dormand_prince_default(), 1e-3),
                "rosw" => (Integrator::rosenbrock_w_default(), 1e-3),
                "auto" => (Integrator::Auto, 1e-3),
                s if s.starts_with("rk4:") => (Integrator::Rk4, s[4..].parse().expect("dt")),
                s if s.contains('@') => {
                    // JSON@dt: the integrator with WalkerParams::dt set (RK4's step, the adaptive
                    // schemes' first trial step)
                    let (j, dt) = s.split_once('@').unwrap();
                    (
                        serde_json::from_str(j).expect("integrator JSON"),
                        dt.parse().expect("dt"),
                    )
                }
                s => (serde_json::from_str(s).expect("integrator JSON"), 1e-3),
            }),
            other => panic!("unknown option {other}"),
        }
        i += 2;
    }
    let key = format!("{model:?}/{episodes}/{cap}/{sigmas:?}");
    let mut stored: BTreeMap<String, Value> = std::fs::read_to_string(&cache)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let reference = stored.get(&key).cloned().unwrap_or_else(|| {
        let conv = fixed_point(&walker(model, Integrator::Rk4, 6.25e-5));
        let fine = walker(model, Integrator::Rk4, 1.25e-4);
        let start = fixed_point(&fine);
        let falls: Vec<Vec<u64>> = sigmas
            .iter()
            .map(|&s| fall_steps(&fine, &start, s, episodes, cap))
            .collect();
        let v = json!({"converged": conv.to_vec(), "start": start.to_vec(), "falls": falls});
        stored.insert(key.clone(), v.clone());
        if !cache.is_empty() {
            std::fs::write(&cache, serde_json::to_string(&stored).unwrap()).unwrap();
        }
        v
    });
    let vec12 = |v: &Value| -> [f64; 12] {
        let mut a = [0.0; 12];
        for (k, x) in v.as_array().unwrap().iter().enumerate() {
            a[k] = x.as_f64().unwrap();
        }
        a
    };
    let conv = vec12(&reference["converged"]);
    let start = vec12(&reference["start"]);
    for (integ, dt) in integrators {
        let w = walker(model, integ, dt);
        let t0 = std::time::Instant::now();
        let xi = fixed_point(&w);
        let mut same = Vec::new();
        let mut mean_steps = Vec::new();
        for (k, &s) in sigmas.iter().enumerate() {
            let refs: Vec<u64> = reference["falls"][k]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap())
                .collect();
            let got = fall_steps(&w, &start, s, episodes, cap);
            same.push(refs.iter().zip(&got).filter(|(a, b)| a == b).count());
            mean_steps.push(got.iter().sum::<u64>() as f64 / episodes as f64);
        }
        println!(
            "{}",
            json!({
                "model": format!("{model:?}"),
                "integrator": integ,
                "dt": dt,
                "fixed_point_error": dist(&xi, &conv),
                "fixed_point_error_by_component": xi.iter().zip(&conv).map(|(a, b)| a - b).collect::<Vec<f64>>(),
                "sigmas": sigmas,
                "same_fall_step": same,
                "episodes": episodes,
                "mean_steps": mean_steps,
                "wall_s": t0.elapsed().as_secs_f64(),
            })
        );
    }
}
