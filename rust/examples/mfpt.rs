//! MFPT estimates of the paper's walkers as JSON (one object per line).
//!
//! ```text
//! cargo run --release --example mfpt -- run --model A --sigma 0.01 --method direct --episodes 2000
//! cargo run --release --example mfpt -- run --model B --sigma 0.01 --method rare --particles 100 --runs 8
//! cargo run --release --example mfpt -- table --model B --sigmas 0.005,0.01,0.02 --method rare
//! cargo run --release --example mfpt -- speedup --model A --sigma 0.01 --episodes 2000
//! ```
//! Options: --method direct|renewal|rare|is (rare = AMS, is = importance sampling), --pilot N, --ce-updates N, --proposal mixture|tail_bins|state_tilt, --episodes N (direct episodes / renewal excursions),
//! --max-steps N, --seed S, --threads T, --q Q (kernel size, stationary Mahalanobis units),
//! --particles N, --runs R, --paper-return (return test without a prior exit).

use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::{
    direct,
    kernel::{DEFAULT_Q, DEFAULT_RANK_TOL},
    mfpt_ams, rare_is, renewal, walker_kernel, AmsOptions, DirectOptions, IsOptions, IsProposal,
    MfptResult, RenewalOptions, WalkerProcess,
};
use headstab::{Model, Walker};
use serde_json::json;

struct Args {
    cmd: String,
    model: Model,
    sigmas: Vec<f64>,
    method: String,
    episodes: u64,
    max_steps: u64,
    seed: u64,
    threads: usize,
    q: f64,
    particles: u64,
    runs: u64,
    require_exit: bool,
    rank_tol: f64,
    pilot: u64,
    ce_updates: u64,
    proposal: IsProposal,
}

fn die(msg: &str) -> ! {
    eprintln!("mfpt: {msg}");
    std::process::exit(2)
}

fn parse() -> Args {
    let v: Vec<String> = std::env::args().skip(1).collect();
    let mut a = Args {
        cmd: v
            .first()
            .cloned()
            .unwrap_or_else(|| die("command: run | table | speedup")),
        model: Model::A,
        sigmas: vec![0.01],
        method: "direct".into(),
        episodes: 1000,
        max_steps: 1_000_000,
        seed: 0,
        threads: 0,
        q: DEFAULT_Q,
        particles: 100,
        runs: 8,
        require_exit: true,
        rank_tol: DEFAULT_RANK_TOL,
        pilot: 1000,
        ce_updates: IsOptions::default().ce_updates,
        proposal: IsProposal::default(),
    };
    let mut i = 1;
    while i < v.len() {
        let val = v.get(i + 1).cloned().unwrap_or_default();
        let num = |s: &str| -> f64 {
            s.parse()
                .unwrap_or_else(|_| die(&format!("bad number {s:?}")))
        };
        match v[i].as_str() {
            "--model" => a.model = Model::parse(&val).unwrap_or_else(|| die("model A or B")),
            "--sigma" | "--sigmas" => a.sigmas = val.split(',').map(num).collect(),
            "--method" => a.method = val,
            "--episodes" => a.episodes = num(&val) as u64,
            "--max-steps" => a.max_steps = num(&val) as u64,
            "--seed" => a.seed = num(&val) as u64,
            "--threads" => a.threads = num(&val) as usize,
            "--q" => a.q = num(&val),
            "--rank-tol" => a.rank_tol = num(&val),
            "--pilot" => a.pilot = num(&val) as u64,
            "--ce-updates" => a.ce_updates = num(&val) as u64,
            "--proposal" => {
                a.proposal = IsProposal::parse(&val).unwrap_or_else(|e| die(&e.to_string()))
            }
            "--particles" => a.particles = num(&val) as u64,
            "--runs" => a.runs = num(&val) as u64,
            "--paper-return" => {
                a.require_exit = false;
                i += 1;
                continue;
            }
            o => die(&format!("unknown option {o:?}")),
        }
        i += 2;
    }
    a
}

fn estimate(a: &Args, walker: &Walker, xi: &[f64; 12], sigma: f64) -> MfptResult {
    let cycle = paper_limit_cycle(walker).unwrap_or_else(|e| die(&e.to_string()));
    let proc_ = WalkerProcess::new(walker, sigma).unwrap_or_else(|e| die(&e.to_string()));
    let r = match a.method.as_str() {
        "direct" => direct(
            &proc_,
            xi,
            &DirectOptions {
                episodes: a.episodes,
                max_steps: a.max_steps,
                seed: a.seed,
            },
        ),
        "renewal" => {
            let k = walker_kernel(walker, &cycle, sigma, a.q, a.rank_tol)
                .unwrap_or_else(|e| die(&e.to_string()));
            renewal(
                &proc_,
                xi,
                &k,
                &RenewalOptions {
                    excursions: a.episodes,
                    max_excursion_steps: a.max_steps,
                    seed: a.seed,
                    require_exit: a.require_exit,
                    ..Default::default()
                },
            )
        }
        "rare" => {
            let k = walker_kernel(walker, &cycle, sigma, a.q, a.rank_tol)
                .unwrap_or_else(|e| die(&e.to_string()));
            mfpt_ams(
                &proc_,
                xi,
                &k,
                &AmsOptions {
                    particles: a.particles,
                    runs: a.runs,
                    max_excursion_steps: a.max_steps,
                    seed: a.seed,
                    require_exit: a.require_exit,
                    ..Default::default()
                },
            )
        }
        "is" => {
            let k = walker_kernel(walker, &cycle, sigma, a.q, a.rank_tol)
                .unwrap_or_else(|e| die(&e.to_string()));
            rare_is(
                &proc_,
                xi,
                &k,
                &IsOptions {
                    pilot: a.pilot,
                    ce_updates: a.ce_updates,
                    proposal: a.proposal,
                    excursions: a.episodes,
                    max_excursion_steps: a.max_steps,
                    seed: a.seed,
                    require_exit: a.require_exit,
                    ..Default::default()
                },
            )
        }
        m => die(&format!("unknown method {m:?}")),
    };
    r.unwrap_or_else(|e| die(&e.to_string()))
}

fn main() {
    let a = parse();
    let walker = Walker::paper(a.model);
    let cycle = paper_limit_cycle(&walker).unwrap_or_else(|e| die(&e.to_string()));
    let xi = cycle.xi;
    let pool = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap_or_else(|e| die(&e.to_string()))
    };
    let model = format!("{:?}", a.model);
    match a.cmd.as_str() {
        "run" | "table" => {
            for &s in &a.sigmas {
                let r = pool(a.threads).install(|| estimate(&a, &walker, &xi, s));
                let mut v = serde_json::to_value(&r).unwrap();
                v["model"] = json!(model);
                v["relative_ci"] = json!(r.relative_ci());
                v["steps_per_s"] = json!(r.total_steps as f64 / r.wall_time_s);
                println!("{}", serde_json::to_string(&v).unwrap());
            }
        }
        "speedup" => {
            let s = a.sigmas[0];
            let r1 = pool(1).install(|| estimate(&a, &walker, &xi, s));
            let r2 = pool(2).install(|| estimate(&a, &walker, &xi, s));
            println!(
                "{}",
                json!({
                    "model": model, "sigma": s, "method": a.method,
                    "identical": r1.same_as(&r2),
                    "steps": r1.total_steps,
                    "wall_1": r1.wall_time_s, "wall_2": r2.wall_time_s,
                    "steps_per_s_1": r1.total_steps as f64 / r1.wall_time_s,
                    "steps_per_s_2": r2.total_steps as f64 / r2.wall_time_s,
                    "speedup": r1.wall_time_s / r2.wall_time_s,
                    "estimate": r1.estimate,
                })
            );
        }
        "trace" => {
            // Kernel distance (stationary Mahalanobis units at sigma) along one direct episode.
            use headstab::mfpt::{StepOutcome, StepProcess, Stream};
            let s = a.sigmas[0];
            let k = walker_kernel(&walker, &cycle, s, 1.0, a.rank_tol)
                .unwrap_or_else(|e| die(&e.to_string()));
            let mut p = WalkerProcess::new(&walker, s).unwrap();
            p.reset(&xi, Stream::episode(a.seed, 0)).unwrap();
            let mut ds = Vec::new();
            let mut xis = Vec::new();
            while p.steps() < a.max_steps {
                match p.step().unwrap() {
                    StepOutcome::Step(x) => {
                        ds.push(k.distance(&x) / k.d0);
                        xis.push(x.to_vec());
                    }
                    StepOutcome::Fall(_) => break,
                }
            }
            println!(
                "{}",
                json!({"d": ds, "xi": xis, "xi_l": xi.to_vec(), "floquet": cycle.floquet_moduli})
            );
        }
        c => die(&format!("unknown command {c:?}")),
    }
}
