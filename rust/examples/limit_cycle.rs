//! Print the limit cycle of Model A or B as one JSON object, beside the paper's table.
//!
//! `cargo run --release --example limit_cycle -- --model B [--integrator rk4|dp] [--dt 0.001]`

use headstab::limit_cycle::{paper_limit_cycle, paper_table};
use headstab::section::SECTION_NAMES;
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};
use serde_json::{json, Map, Value};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut model = Model::B;
    let mut params = WalkerParams::default();
    let mut i = 0;
    while i < args.len() {
        let value = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--model" => {
                model =
                    Model::parse(&value).unwrap_or_else(|| die(&format!("unknown model {value:?}")))
            }
            "--dt" => params.dt = value.parse().unwrap_or_else(|_| die("--dt takes seconds")),
            "--integrator" => {
                params.integrator = match value.as_str() {
                    "rk4" => Integrator::Rk4,
                    "dp" => Integrator::dormand_prince_default(),
                    _ => die("--integrator is rk4 or dp"),
                }
            }
            other => die(&format!("unknown option {other:?}")),
        }
        i += 2;
    }
    let walker =
        Walker::new(model, params, NeckDrive::PaperPd).unwrap_or_else(|e| die(&e.to_string()));
    let cycle = paper_limit_cycle(&walker).unwrap_or_else(|e| die(&e.to_string()));
    let paper = paper_table(model);
    let mut fixed = Map::new();
    let mut table = Map::new();
    for (k, name) in SECTION_NAMES.iter().enumerate() {
        fixed.insert(name.to_string(), json!(cycle.xi[k]));
        let tied = model == Model::A && (6..10).contains(&k);
        table.insert(
            name.to_string(),
            if tied { Value::Null } else { json!(paper[k]) },
        );
    }
    let out = json!({
        "model": format!("{model:?}"),
        "fixed_point": fixed,
        "paper_table": table,
        "residual": cycle.residual,
        "newton_iterations": cycle.iterations,
        "step_period": cycle.step_period,
        "step_length": cycle.step_length,
        "speed": cycle.speed,
        "floquet_moduli": cycle.floquet_moduli,
        "floquet_multipliers": cycle.floquet.iter().map(|(re, im)| json!([re, im])).collect::<Vec<_>>(),
        "paper_notes": "Model A's gamma/beta entries are tied to alpha (rigid neck); the paper gives no step period, length or speed; its theta_dot sign convention appears opposite to MODEL.md's.",
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
}

fn die(msg: &str) -> ! {
    eprintln!("limit_cycle: {msg}");
    std::process::exit(2)
}
