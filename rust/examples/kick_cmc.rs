//! Conditional Monte Carlo over the kick ([`headstab::mfpt::kick_cmc`]) for Model B, at one
//! texture, for several scan resolutions on the same excursions.
//!
//! ```text
//! cargo run --release --example kick_cmc -- [sigma (0.0075)] [excursions (800)] [seed (1)]
//!     [cells (0.1,0.05,0.025,0.0125)] [level (0.033 rad / sigma)] [theta_c (0.1 rad)]
//!     [tail share (0: none)] [tail depth (1.5 std)] [edge tol (0: no edge search)]
//!     [clearance Lipschitz bound (m/rad; 0: none)]
//! cargo run --release --example kick_cmc -- profile [sigma (0.0075)] [seed (1)] [slivers (3)]
//! ```
//! Each row is one run of `excursions` final excursions after two cross-entropy pilot rounds of
//! 400, on the same streams in every row: the scan's cell width differs, and with it what the
//! pilot rounds refit. The proposals start
//! from the fall path of docs/MODEL.md section 9 (precursors of -0.35, -1.55 and -1.58 std
//! before the kick, -1.2 and +2.2 std after it at sigma 0.0075), scaled to the texture as
//! `0.0075 / sigma`. The level defaults to 0.033 rad, half the flat-ground fall threshold at the
//! limit cycle ([`headstab::mfpt::threshold`]). `theta_c` is the walker's clearance threshold
//! (MODEL.md section 5; the contract's 0.1 rad by default): raising it to 0.2 rad leaves the
//! limit cycle as it is, and the estimate then no longer depends on the cell width (docs/MODEL.md
//! section 9). A blind tail ([`headstab::mfpt::kick_cmc::FallCells::tail`]) of the given share
//! starts `tail depth` std below the lowest fall cell.
//!
//! `profile` shows the fall slivers: from entrance states of the kernel, with the two slopes
//! after the kick drawn from the proposals above and two nominal ones, it scans the kick from
//! the level to 8 std in steps of 0.01 std (`#` falls within those four slopes, `.` does not;
//! returns to the kernel are not checked) and, for the first `slivers` scans whose first fall
//! island is at most 0.05 std wide with more falls above it, prints each step's duration and
//! heel-strike `theta`, with the swing toe's height (mm) when `theta` passed `theta_c` and its
//! first trough after it (`-`: none; [`headstab::mfpt::kick_cmc::kick_steps`]), for kicks just
//! below, inside and just above that island.
use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::kernel::{DEFAULT_Q, DEFAULT_RANK_TOL};
use headstab::mfpt::kick_cmc::{kick_cmc, kick_steps, KickCmcOptions, DEFAULT_LEVEL_RAD};
use headstab::mfpt::{walker_kernel, EntranceOptions, EntrancePool, Kernel, WalkerProcess};
use headstab::{Model, NeckDrive, Walker, WalkerParams};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.first().map(String::as_str) == Some("profile") {
        profile(&a[1..]);
        return;
    }
    let arg = |i: usize, d: &str| a.get(i).cloned().unwrap_or_else(|| d.to_string());
    let sigma: f64 = arg(0, "0.0075").parse().expect("sigma");
    let excursions: u64 = arg(1, "800").parse().expect("excursions");
    let seed: u64 = arg(2, "1").parse().expect("seed");
    let cells: Vec<f64> = arg(3, "0.1,0.05,0.025,0.0125")
        .split(',')
        .map(|c| c.parse().expect("cell"))
        .collect();
    let level: f64 = a
        .get(4)
        .filter(|s| s.as_str() != "-")
        .map_or(DEFAULT_LEVEL_RAD / sigma, |s| s.parse().expect("level"));
    let mut params = WalkerParams::default();
    if let Some(t) = a.get(5) {
        params.theta_c = t.parse().expect("theta_c");
    }
    let w = Walker::new(Model::B, params, NeckDrive::PaperPd).expect("walker");
    let tail_share: f64 = a.get(6).map_or(0.0, |s| s.parse().expect("tail share"));
    let tail_depth: f64 = a.get(7).map_or(1.5, |s| s.parse().expect("tail depth"));
    let edge_tol: f64 = a.get(8).map_or(0.0, |s| s.parse().expect("edge tol"));
    let lipschitz: f64 = a.get(9).map_or(0.0, |s| s.parse().expect("lipschitz"));
    let (kernel, pool) = kernel_and_pool(&w, sigma, seed);
    println!(
        "B sigma {sigma}, theta_c {}, {excursions} excursions, seed {seed}, level {level:.2} std, \
         tail {tail_share}/{tail_depth}, edge tol {edge_tol}, lipschitz {lipschitz}",
        w.params().theta_c
    );
    println!(
        "cell (std) | p_f | rel. half-width | MFPT | ESS | pareto_k | outside share | step maps \
         | wall (s)"
    );
    for cell in cells {
        let o = KickCmcOptions {
            level,
            cell,
            tail_share,
            tail_depth,
            edge_tol,
            clearance_lipschitz: lipschitz,
            ..KickCmcOptions::model_b(sigma, seed)
        };
        let t0 = Instant::now();
        let r = kick_cmc(&w, &kernel, &pool, &o).expect("kick_cmc");
        println!(
            "{cell} | {:.3e} | {:.3} | {:.3e} | {:.1} | {:.2} | {:.3} | {} | {:.1}",
            r.p_f,
            1.96 * r.se / r.p_f,
            r.mfpt,
            r.ess,
            r.pareto_k,
            r.outside_share,
            r.step_maps,
            t0.elapsed().as_secs_f64()
        );
    }
}

fn profile(a: &[String]) {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let sigma: f64 = a.first().map_or(0.0075, |s| s.parse().expect("sigma"));
    let seed: u64 = a.get(1).map_or(1, |s| s.parse().expect("seed"));
    let wanted: usize = a.get(2).map_or(3, |s| s.parse().expect("slivers"));
    let w = Walker::paper(Model::B);
    let (_, pool) = kernel_and_pool(&w, sigma, seed);
    let (level, s) = (0.033 / sigma, 0.0075 / sigma);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
    let grid: Vec<f64> = (0..)
        .map(|j| level + 0.01 * j as f64)
        .take_while(|k| *k <= 8.0)
        .collect();
    let fell = |x: &[f64; 12], k: f64, after: &[f64]| {
        kick_steps(&w, sigma, x, k, after)
            .expect("steps")
            .last()
            .is_some_and(|st| st.fell)
    };
    let (mut found, mut scanned) = (0, 0);
    println!(
        "B sigma {sigma}, theta_c {} rad, kicks {level:.2}-8 std by 0.01",
        w.params().theta_c
    );
    for i in 0..pool.len() as u64 {
        if found == wanted {
            break;
        }
        let x = *pool.start(i);
        let after = [-1.2 * s + 0.8 * z(), 2.2 * s + 0.8 * z(), z(), z()];
        let pattern: Vec<bool> = grid.iter().map(|&k| fell(&x, k, &after)).collect();
        scanned += 1;
        let Some(i0) = pattern.iter().position(|f| *f) else {
            continue;
        };
        let width = pattern[i0..].iter().take_while(|f| **f).count();
        if width > 5 || !pattern[i0 + width..].iter().any(|f| *f) {
            continue;
        }
        found += 1;
        let line: String = pattern.iter().map(|f| if *f { '#' } else { '.' }).collect();
        println!(
            "\nentrance state {i}, slopes after the kick {:.2?} std:\n{line}",
            after
        );
        let (k0, k1) = (grid[i0], grid[i0 + width - 1]);
        for k in [k0 - 0.01, k0, 0.5 * (k0 + k1), k1, k1 + 0.01] {
            let steps = kick_steps(&w, sigma, &x, k, &after).expect("steps");
            let row: Vec<String> = steps
                .iter()
                .map(|st| {
                    let mm =
                        |h: Option<f64>| h.map_or("-".to_string(), |h| format!("{:+.2}", 1e3 * h));
                    let toe = format!(
                        "{}, trough {}",
                        mm(st.clearance_height),
                        mm(st.clearance_trough)
                    );
                    if st.fell {
                        format!("{:.3} s FALL (toe {toe} mm)", st.period)
                    } else {
                        format!("{:.3} s (theta {:.3}, toe {toe} mm)", st.period, st.theta)
                    }
                })
                .collect();
            println!("  kick {k:.3} std: {}", row.join(", "));
        }
    }
    println!("\n{found} slivers in {scanned} scans");
}

/// The default kernel at `sigma` and its entrance pool (seed `seed`), as the estimators build
/// them.
fn kernel_and_pool(w: &Walker, sigma: f64, seed: u64) -> (Kernel, EntrancePool) {
    let c = paper_limit_cycle(w).expect("limit cycle");
    let kernel = walker_kernel(w, &c, sigma, DEFAULT_Q, DEFAULT_RANK_TOL).expect("kernel");
    let proc_ = WalkerProcess::new(w, sigma).expect("process");
    let pool = EntrancePool::build(
        &proc_,
        &c.xi,
        &kernel,
        &EntranceOptions::default(),
        seed,
        true,
        100_000,
    )
    .expect("entrance pool");
    (kernel, pool)
}
