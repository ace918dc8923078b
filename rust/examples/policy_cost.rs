//! Walk `STEPS` steps of Model B with the paper's PD or with a 64x64 MLP policy in one mode, for
//! instruction counts under `valgrind --tool=callgrind` (repeatable on a loaded machine):
//! `cargo run --release --example policy_cost -- setpoint_10ms` (the cases of the `policy`
//! bench; `B` for the paper's PD).

use headstab::batch::cached_limit_cycle;
use headstab::mfpt::WalkerProcess;
use headstab::{Model, Walker, WalkerParams};

#[path = "../benches/common/policy_fixture.rs"]
mod policy_fixture;
use policy_fixture::{process, walk, CASES, SIGMA};

const STEPS: u64 = 200;

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "B".into());
    let params = WalkerParams::default();
    let xi = cached_limit_cycle(Model::B, &params).unwrap().xi;
    let n = if which == "B" {
        let b = Walker::paper(Model::B);
        walk(&WalkerProcess::new(&b, SIGMA).unwrap(), &xi, STEPS)
    } else {
        let Some(&(_, mode, act_at, gains)) = CASES.iter().find(|c| c.0 == which) else {
            let names: Vec<&str> = CASES.iter().map(|c| c.0).collect();
            eprintln!("unknown case {which:?}: expected B or one of {names:?}");
            std::process::exit(2);
        };
        walk(&process(&params, mode, act_at, gains), &xi, STEPS)
    };
    println!("{which}: {n} steps");
}
