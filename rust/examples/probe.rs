use headstab::{limit_cycle::*, Model, Walker, RoughTerrain, Integrator, WalkerParams, NeckControl};
fn main() {
    for m in [Model::A, Model::B] {
        for integ in [Integrator::Rk4, Integrator::dormand_prince_default()] {
            let p = WalkerParams { integrator: integ, ..Default::default() };
            let w = Walker::new(m, p, NeckControl::PaperPd).unwrap();
            let c = paper_limit_cycle(&w).unwrap();
            let mut st = w.start_after_heel_strike(&c.xi, 0.0).unwrap();
            let mut flat = RoughTerrain::flat();
            let t0 = std::time::Instant::now();
            let out = w.walk(&mut st, &mut flat, 2000, None).unwrap();
            let el = t0.elapsed().as_secs_f64();
            println!("{m:?} {integ:?}: {} steps in {el:.3}s = {:.0} steps/s; xi0 {:.10} ", out.steps.len(), out.steps.len() as f64/el, c.xi[0]);
        }
    }
}
