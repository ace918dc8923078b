//! Walk a fixed number of steps from the limit cycle and report the cost per walking step: the
//! profiling driver (`valgrind --tool=callgrind --toggle-collect=walk::walk_steps`) and a quick
//! throughput check beside the criterion `walking` bench.
//!
//! `cargo run --release --example walk -- --model B --integrator rk4 --sigma 0.01 --steps 200`
//!
//! Prints one JSON object: walking steps, integration steps per walking step, wall time and
//! steps/s. Episodes restart from the limit cycle after a fall (next terrain stream), as in the
//! bench.

use std::hint::black_box;
use std::time::Instant;

use headstab::limit_cycle::paper_limit_cycle;
use headstab::terrain::RoughTerrain;
use headstab::Trajectory;
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};
use serde_json::json;

#[inline(never)]
fn walk_steps(w: &Walker, xi: &[f64; 12], sigma: f64, steps: u64) -> u64 {
    let mut done = 0;
    let mut episode = 0;
    while done < steps {
        let mut terrain = RoughTerrain::new(sigma, 3, episode);
        let mut st = w.start_after_heel_strike(xi, 0.0).unwrap();
        let out = w.walk(&mut st, &mut terrain, steps - done, None).unwrap();
        done += out.steps.len() as u64;
        episode += 1;
    }
    black_box(done)
}

fn integration_steps(w: &Walker, xi: &[f64; 12], sigma: f64, steps: u64) -> (u64, usize) {
    let mut done = 0;
    let mut episode = 0;
    let mut samples = 0;
    while done < steps {
        let mut terrain = RoughTerrain::new(sigma, 3, episode);
        let mut st = w.start_after_heel_strike(xi, 0.0).unwrap();
        let mut rec = Trajectory::new(1);
        let out = w
            .walk(&mut st, &mut terrain, steps - done, Some(&mut rec))
            .unwrap();
        done += out.steps.len() as u64;
        // every integration step is one sample; each heel strike adds one more
        samples += rec.len() - out.steps.len();
        episode += 1;
    }
    (done, samples)
}

fn die(msg: &str) -> ! {
    eprintln!("walk: {msg}");
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut model = Model::B;
    let mut params = WalkerParams::default();
    let mut sigma = 0.0;
    let mut steps = 200u64;
    let mut i = 0;
    while i < args.len() {
        let value = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--model" => model = Model::parse(&value).unwrap_or_else(|| die("model is A or B")),
            "--dt" => params.dt = value.parse().unwrap_or_else(|_| die("--dt takes seconds")),
            "--sigma" => sigma = value.parse().unwrap_or_else(|_| die("--sigma takes rad")),
            "--steps" => {
                steps = value
                    .parse()
                    .unwrap_or_else(|_| die("--steps takes a count"))
            }
            "--integrator" => {
                params.integrator = match value.as_str() {
                    "rk4" => Integrator::Rk4,
                    "dp" => Integrator::dormand_prince_default(),
                    "rosw" => Integrator::rosenbrock_w_default(),
                    "auto" => Integrator::Auto,
                    json_text => serde_json::from_str(json_text)
                        .unwrap_or_else(|e| die(&format!("--integrator: {e}"))),
                }
            }
            other => die(&format!("unknown option {other:?}")),
        }
        i += 2;
    }
    let w = Walker::new(model, params, NeckDrive::PaperPd).unwrap_or_else(|e| die(&e.to_string()));
    let xi = paper_limit_cycle(&w)
        .unwrap_or_else(|e| die(&e.to_string()))
        .xi;
    let t0 = Instant::now();
    let done = walk_steps(&w, &xi, sigma, steps);
    let wall = t0.elapsed().as_secs_f64();
    let (_, samples) = integration_steps(&w, &xi, sigma, steps.min(200));
    let out = json!({
        "model": format!("{model:?}"),
        "integrator": w.params().integrator,
        "sigma": sigma,
        "steps": done,
        "integration_steps_per_walking_step": samples as f64 / steps.min(200) as f64,
        "wall_s": wall,
        "steps_per_s": done as f64 / wall,
    });
    println!("{out}");
}
