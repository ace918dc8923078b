use headstab::{limit_cycle::*, Model, Walker, RoughTerrain};
fn main() {
    for m in [Model::A, Model::B] {
        let w = Walker::paper(m);
        let xi = paper_table(m);
        let mut st = w.start_after_heel_strike(&xi, 0.0).unwrap();
        let mut flat = RoughTerrain::flat();
        let out = w.walk(&mut st, &mut flat, 30, None).unwrap();
        println!("{m:?}: steps {} fall {:?}", out.steps.len(), out.fall);
        for r in out.steps.iter().rev().take(2) { println!("  T={:.4} L={:.4} xi={:?}", r.period, r.step_length, r.xi.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>()); }
        let t0 = std::time::Instant::now();
        match paper_limit_cycle(&w) { Ok(c) => println!("  LC res {:.2e} it {} T {:.4} L {:.4} v {:.4}\n  xi {:?}\n  moduli {:?}  ({:?})", c.residual, c.iterations, c.step_period, c.step_length, c.speed, c.xi, c.floquet_moduli, t0.elapsed()), Err(e) => println!("  LC err {e}") }
    }
}
