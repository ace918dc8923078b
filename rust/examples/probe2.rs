use headstab::{limit_cycle::*, Model, Walker, WalkerParams, NeckControl};
fn main() {
    for m in [Model::A, Model::B] {
        for dt in [1e-3] {
            let p = WalkerParams { dt, ..Default::default() };
            let w = Walker::new(m, p, NeckControl::PaperPd).unwrap();
            match paper_limit_cycle(&w) { Ok(c) => println!("{m:?} dt {dt}: {:?}", c.xi.iter().map(|v| format!("{v:.9}")).collect::<Vec<_>>()), Err(e) => println!("{m:?} dt {dt}: {e}") }
        }
    }
    let w = Walker::paper(Model::B);
    let x = [0.2, 0.98, 0.5, -0.03, -0.02, 0.0, 1.0, 0.01, -1.0, -0.2, -0.06, -0.01];
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    for i in 0..10_000_000 { let mut y = x; y[0] += i as f64 * 1e-9; acc += w.dynamics.rhs(&y)[7]; }
    println!("rhs: {:.1} ns ({acc})", t0.elapsed().as_secs_f64() / 1e7 * 1e9);
    let p = WalkerParams::default();
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    for i in 0..10_000_000 { let mut q = [0.2, 0.98, 0.5, -0.03, -0.02, 0.0]; q[0] += i as f64 * 1e-9; let mb = headstab::dynamics::mass_and_bias(&q, &[1.0, 0.01, -1.0, -0.2, -0.06, -0.01], &p); acc += mb.m[0][0] + mb.h[3]; }
    println!("mass_and_bias: {:.1} ns ({acc})", t0.elapsed().as_secs_f64() / 1e7 * 1e9);
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    for i in 0..10_000_000 { let mut x = 0.2 + i as f64 * 1e-9; for _ in 0..5 { let (s, c) = x.sin_cos(); acc += s; x = c * 0.5; } }
    println!("5 sincos: {:.1} ns ({acc})", t0.elapsed().as_secs_f64() / 1e7 * 1e9);
}
#[allow(dead_code)]
fn extra() {}
