//! Byl and Tedrake's mesh method: the MFPT of a walker from a deterministic discretisation of
//! its step-to-step Markov chain, with no sampling at all.
//!
//! The walking process is a Markov chain on the section state, `xi' = S(xi, s)` with slopes
//! `s ~ N(0, sigma^2)` i.i.d. per step (rad). The mesh method replaces the chain by a finite
//! one on the nodes of a grid and reads the MFPT off it.
//!
//! **Mesh coordinates** (`coords`), two choices:
//! - `"history"` (the default, measured the more accurate): the last `k` slopes in std units,
//!   newest first, `y = (s_-1, .., s_-k) / sigma`; the point stands for the state
//!   `S(..S(S(xi_l, s_-k), s_-k+1).., s_-1)` these slopes lead to from the limit cycle `xi_l`
//!   (the memory of older slopes truncated: the map contracts, their influence fades with the
//!   Floquet moduli, B 0.80, A 0.76, 0.75, 0.75). Every node is a state the walker can reach,
//!   and a step of slope `u` std lands exactly on the shifted history `(u, y_0, .., y_(k-2))`:
//!   no projection and no interpolation of states; a node whose history already falls is
//!   treated as falling (`infeasible_nodes`).
//! - `"principal"`: the `k` leading principal coordinates of the linearised stationary law.
//!   `z = (xi_free - xi_l_free, eta)` (the state of
//!   [`crate::mfpt::kernel::linearized_covariance`]: free section components, then the slope
//!   of the step just walked; rad and rad/s) has the stationary covariance `sigma^2 Sigma_1`.
//!   With `D = diag(Sigma_1)^(1/2)` and the correlation matrix `D^-1 Sigma_1 D^-1 = U L U^T`
//!   (eigenvalues decreasing), `y = W z`, `W = L_k^(-1/2) U_k^T D^-1 / sigma` (dimensionless,
//!   `y ~ N(0, I_k)` under the linearised stationary law at texture `sigma`). A point `y` maps
//!   back to `xi = xi_l + V y`, `V = sigma D U_k L_k^(1/2)`: the conditional mean of `z` given
//!   `y` under that Gaussian (the other principal coordinates at their mean 0); components that
//!   are not free (Model A's tied angles) stay at `xi_l`. `W V = I_k`, and `W` is also the
//!   Mahalanobis-orthogonal projection onto the span of `V`. Measured: at `k = 3` the one-step fall
//!   rates of these states are off those of the walker's own states they stand for by up to 2x
//!   (B: 0.042 against 0.020), and a third of the box's nodes fall for every slope, so that this choice gives MFPTs low by a factor 3 (B at
//!   sigma 0.03: 10.8 against direct 34.5), while the history mesh is high by the memory it
//!   forgets (B at sigma 0.03: 50 with 3 slopes, 43 with 4).
//!
//! **Grid.** `n` nodes per dimension (odd, so that a node sits on `xi_l`), at
//! `g_i = R sinh(c u_i) / sinh(c)`, `u_i` uniform in `[-1, 1]` (`c` = `stretch`; `c = 0` is the
//! uniform grid): spacing `~ 2 R c / (sinh(c) (n - 1))` std at the centre, wider outside. The
//! nodes are the tensor product, `n^k` of them. Defaults ([`MeshOptions::resolved`]):
//! `R = max(6, 0.12 rad / sigma)` std (the box reaches the slopes of 0.1 rad that decide both
//! walkers' falls at every texture), `c` keeping the central spacing of `R = 6, c = 1`.
//!
//! **Transitions.** At each node, the fall set in the next slope `s` is located by a scan of
//! `scan` slopes uniform in `[-L, L]`, `L = min(40 sigma, 0.5 rad)`, and a bisection of every
//! fall/no-fall change between neighbouring scan slopes down to `1e-4 sigma`; slopes beyond
//! `+-L` count as falls (their mass is below `1e-300` or beyond a 0.5 rad slope). Measured on
//! both walkers: from the limit cycle the fall set is `{s > s_hi}` (an uphill threshold, A
//! 0.122 rad, B 0.2125 rad; nothing falls downhill down to -0.5 rad); a downhill slope lowers
//! A's threshold (to about 0 after -0.1 rad), and a large uphill slope opens a downhill fall set
//! `{s < s_lo}` for B (`s_lo` -0.36 to -0.02 rad after 0.04 to 0.1 rad), after 0.08 rad the
//! band `[-0.43, -0.18]` rad. So the fall set is not always one or two tails: the scan sees more
//! than one no-fall interval at 1-4 % of the nodes (diagnostic `nodes_multi_interval`), and
//! every change is bisected, whatever the number of intervals. The fall probability is the Gaussian mass of the fall set,
//! from tail probabilities `Q(x) = erfc(x / sqrt 2) / 2` with a relative accuracy of `1.2e-7`
//! down to `1e-300` (no cancellation: far-tail masses keep their relative precision). The
//! no-fall mass is cut at `{0, +-1, ..., +-span}` std into sub-intervals (the tail beyond
//! `+-span` std joins the outermost one), and each sub-interval is integrated by `quad`-point
//! Gauss-Legendre in the normal's probability coordinate `u = Phi(s / sigma)`: every point
//! carries an exactly known, possibly tiny, mass, so a large slope that does not fell the walker
//! at once moves the right (small) mass to the states it leads to. Each quadrature slope's next
//! state is projected onto the mesh coordinates, `y' = W z'`, clamped to the box `[-R, R]^k`
//! (the clamped mass is the `boundary_share` diagnostic), and spread over the `2^k` surrounding
//! nodes by multilinear interpolation. In history coordinates no quadrature is needed: the
//! no-fall mass of each slope cell (cells between the midpoints of the stretched grid's points,
//! the outer cells unbounded, their mass beyond the box being `boundary_share`) lands on the
//! shifted history, the cell's node being the conditional mean of the normal in the cell (a
//! node at the grid point would move a far-tail cell's mass outward: a cell `[4.8, 15.7]` std
//! would put its mass `Q(4.8) = 8e-7` on a slope of 7.5 std, where the true probability is
//! `3e-14`; measured, this made A's MFPT at sigma 0.005 come out 1e6 on 7 nodes).
//!
//! **MFPT.** `Q` (the no-fall part of the node-to-node transition matrix) is substochastic with
//! row sums `1 - f_i`. When falls are rare `I - Q` is near singular (a leak of 1e-20 is lost in
//! rounding), so the start distribution (the node on `xi_l`) is propagated, `p_(m+1) = p_m Q`,
//! renormalised at every step, with the leak `kappa_m = sum_i p_m,i f_i` of each step taken from
//! the per-node fall probabilities (relative precision kept at any size). The normalised
//! distribution converges to the quasi-stationary distribution `pi` (the left Perron vector of
//! `Q`) and `kappa_m` to the quasi-stationary leak rate `kappa = sum_i pi_i f_i`. Two numbers
//! come out:
//! - the quasi-stationary MFPT `(1 - kappa) / kappa`: the mean number of completed steps
//!   before a fall of a walker whose state is distributed as `pi` (steps counted as the direct
//!   estimator counts them: heel strikes reached before the fall), and
//! - the MFPT from `xi_l` (the estimate), `sum_(m>=1) P(survive m steps)` with
//!   `P(survive m) = prod_(j<m) (1 - kappa_j)`, summed until the distribution has converged and
//!   completed by the geometric tail `P(survive M) (1 - kappa) / kappa`: the exact solution of
//!   `(I - Q) t = Q 1` from the start node, without solving the near-singular system. The two
//!   differ by the few steps the walker needs to forget its start.
//!
//! **Error estimate.** The interval `ci95` is *not* statistical (nothing is random): it is
//! `estimate * exp(+-|ln(estimate / coarse)|)`, the difference to the same computation on the
//! coarse mesh of every other node (`(n + 1) / 2` per dimension, the same node states and fall
//! sets; history coordinates: the coarse mesh's own slope cells; principal coordinates: the
//! same landings spread onto the coarse nodes) as a mesh-refinement error indicator. It does
//! not measure the truncation of the memory or of the principal directions at `k`, which is
//! the dominant error: forgetting slopes older than `k` steps biases the MFPT high (Model A,
//! with three slow modes, was high by 5x at sigma 0.02 with 3 slopes on grid-point nodes, hence
//! its default of 5;
//! Model B by 1.5x at sigma 0.03 and 3x at 0.02 with its default of 3). In principal coordinates
//! the multilinear spreading is moreover a discretisation diffusion that inflates the tails of
//! `pi` (it moves mass up to a node spacing outward, where the fall probability is
//! exponentially larger), biasing the MFPT low.
//!
//! Deterministic (no random numbers), parallel over nodes with rayon (results collected in node
//! order), cancellable through [`crate::cancel`] (the integrator checks the flag; one
//! [`crate::cancel::tick`] per node analysed and per 100 propagation steps).

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::stats::normal_sf;
use super::{empty_reasons, EstimatorRun, MfptResult, Tally};
use crate::error::{HeadstabError, Result};
use crate::limit_cycle::LimitCycle;
use crate::section::{free_components, NXI, XI_ETA};
use crate::walker::Walker;

/// Largest mesh dimension.
pub const MAX_K: usize = 6;
/// A point in mesh coordinates (entries beyond `k` are 0).
pub type Point = [f64; MAX_K];

/// Slopes beyond this (rad) are not evaluated: they count as falls.
pub const MAX_SLOPE: f64 = 0.5;
/// Half-width of the slope scan in std units (capped at [`MAX_SLOPE`]).
pub const SCAN_STD: f64 = 40.0;
/// Bisection tolerance of the fall thresholds, in std units of the slope.
pub const THRESHOLD_TOL_STD: f64 = 1e-4;

/// The mesh coordinates (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coords {
    /// The `k` leading principal coordinates of the linearised stationary covariance.
    Principal,
    /// The last `k` slopes (std units, newest first), the state rebuilt from `xi_l` by them.
    History,
}

impl Coords {
    /// `"principal"` or `"history"`.
    pub fn name(self) -> &'static str {
        match self {
            Coords::Principal => "principal",
            Coords::History => "history",
        }
    }

    /// From [`Coords::name`].
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "principal" => Ok(Coords::Principal),
            "history" => Ok(Coords::History),
            _ => Err(HeadstabError::arg(
                "coords",
                format!("expected 'principal' or 'history', got {name:?}"),
            )),
        }
    }
}

/// Options of the mesh method (see the module docs for what each one does).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshOptions {
    /// The mesh coordinates.
    pub coords: Coords,
    /// Mesh dimension `k` (slopes of memory or principal directions kept), 1..=[`MAX_K`].
    pub k: usize,
    /// Nodes per dimension `n`, odd, >= 5.
    pub n: usize,
    /// Half-width `R` of the box, in std units (> 0); `None`: [`MeshOptions::resolved`].
    pub r: Option<f64>,
    /// Grid stretch `c` (>= 0; 0 = uniform); `None`: [`MeshOptions::resolved`].
    pub stretch: Option<f64>,
    /// Gauss-Legendre points per 1-std slope sub-interval (1..=16).
    pub quad: usize,
    /// Slopes beyond this many std are integrated with the outermost sub-interval (>= 1).
    pub span: f64,
    /// Slopes of the fall-set scan (>= 5).
    pub scan: usize,
    /// Most propagation steps of the chain (>= 10).
    pub max_iter: usize,
    /// L1 change of the normalised distribution at which the propagation has converged.
    pub tol: f64,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions {
            coords: Coords::History,
            k: 3,
            n: 15,
            r: None,
            stretch: None,
            quad: 2,
            span: 12.0,
            scan: 25,
            max_iter: 100_000,
            tol: 1e-13,
        }
    }
}

impl MeshOptions {
    /// The measured defaults of a walker model: the memory must cover its slow modes. Model B
    /// (one slow Floquet mode, 0.80): the last 3 slopes on 15 nodes (3375 nodes; B at sigma
    /// 0.03: 50.3 against direct 34.5, 42.7 with 4 slopes on 9 nodes). Model A (three, 0.76,
    /// 0.75, 0.75): the last 5 slopes on 7 nodes (16807 nodes; A at sigma 0.03 and 0.02: 7.84
    /// and 18.5 against direct 6.96 and 11.07). The forgotten memory biases the MFPT high, more
    /// so the smaller sigma.
    pub fn for_model(model: crate::model::Model) -> Self {
        match model {
            crate::model::Model::B => MeshOptions::default(),
            crate::model::Model::A => MeshOptions {
                k: 5,
                n: 7,
                ..MeshOptions::default()
            },
        }
    }

    /// The box half-width `R` (std) and grid stretch `c` at texture `sigma` (rad): the given
    /// ones, else `R = max(6, 0.12 rad / sigma)` (the box reaches slopes of 0.12 rad, where
    /// both walkers' falls are decided, at every texture) and the stretch that keeps the
    /// central node spacing of `R = 6, c = 1` (`R c / sinh(c) = 6 / sinh(1)`; `c = 1` at
    /// `R = 6`).
    pub fn resolved(&self, sigma: f64) -> (f64, f64) {
        let r = self.r.unwrap_or_else(|| (0.12 / sigma).max(6.0));
        let c = self.stretch.unwrap_or_else(|| {
            // c / sinh(c) decreases from 1: bisect c / sinh(c) = (6 / sinh 1) / r
            let target = (6.0 / 1f64.sinh() / r).min(1.0);
            let (mut lo, mut hi) = (0.0f64, 10.0f64);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let v = if mid == 0.0 { 1.0 } else { mid / mid.sinh() };
                if v > target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        });
        (r, c)
    }

    /// Check every option; the error names the offending one.
    pub fn check(&self) -> Result<()> {
        if !(1..=MAX_K).contains(&self.k) {
            return Err(HeadstabError::arg(
                "k",
                format!("mesh dimension must be in 1..={MAX_K}, got {}", self.k),
            ));
        }
        if self.n < 5 || self.n % 2 == 0 {
            return Err(HeadstabError::arg(
                "n",
                format!(
                    "nodes per dimension must be odd and >= 5 (a node on the limit cycle, and a \
                     coarse mesh of every other node), got {}",
                    self.n
                ),
            ));
        }
        let nodes = (self.n as f64).powi(self.k as i32);
        if nodes > 2e6 {
            return Err(HeadstabError::arg(
                "n",
                format!("n^k = {nodes:.0} nodes is more than 2e6"),
            ));
        }
        if let Some(r) = self.r {
            if !(r.is_finite() && r > 0.0) {
                return Err(HeadstabError::arg(
                    "r",
                    format!("box half-width (std) must be finite and > 0, got {r}"),
                ));
            }
        }
        if let Some(c) = self.stretch {
            if !(c.is_finite() && (0.0..=10.0).contains(&c)) {
                return Err(HeadstabError::arg(
                    "stretch",
                    format!("grid stretch must be in [0, 10], got {c}"),
                ));
            }
        }
        if !(1..=16).contains(&self.quad) {
            return Err(HeadstabError::arg(
                "quad",
                format!("quadrature points must be in 1..=16, got {}", self.quad),
            ));
        }
        if !(self.span.is_finite() && (1.0..=SCAN_STD).contains(&self.span)) {
            return Err(HeadstabError::arg(
                "span",
                format!(
                    "quadrature span (std) must be in [1, {SCAN_STD}], got {}",
                    self.span
                ),
            ));
        }
        if self.scan < 5 {
            return Err(HeadstabError::arg(
                "scan",
                format!("scan slopes must be >= 5, got {}", self.scan),
            ));
        }
        if self.max_iter < 10 {
            return Err(HeadstabError::arg(
                "max_iter",
                format!("must be >= 10, got {}", self.max_iter),
            ));
        }
        if !(self.tol.is_finite() && self.tol > 0.0 && self.tol < 1.0) {
            return Err(HeadstabError::arg(
                "tol",
                format!("must be in (0, 1), got {}", self.tol),
            ));
        }
        Ok(())
    }
}

/// A step-to-step map in mesh coordinates: what the mesh discretises.
pub trait MeshStep: Sync {
    /// The state a mesh point stands for.
    type State: Send;
    /// Mesh dimension `k` (1..=[`MAX_K`]).
    fn dim(&self) -> usize;
    /// The state of mesh point `y`; `None` when it does not exist (a walker state needs its
    /// swing toe on the ground): such a node is treated as falling with probability 1.
    fn state(&self, y: &Point) -> Result<Option<Self::State>>;
    /// One step from `x` onto ground of slope `s` (rad): `None` for a fall, else the next
    /// state's mesh coordinates (not clamped; unused when [`MeshStep::shifts`]).
    fn step(&self, x: &Self::State, s: f64) -> Result<Option<Point>>;
    /// Whether the coordinates are slope histories (std units, newest first): a step of slope
    /// `u` std from `y` then lands on `(u, y_0, .., y_(k-2))` exactly, and the no-fall mass is
    /// assigned to the grid's slope cells (between the midpoints of the nodes) without further
    /// evaluations of the map.
    fn shifts(&self) -> bool {
        false
    }
}

// ---------------------------------------------------------------------------------------------
// Normal tail probabilities and quantiles.

/// `P(a < N(0,1) < b)` for `a <= b` (std units, infinities allowed), without cancellation when
/// both ends are in the same tail.
fn normal_mass(a: f64, b: f64) -> f64 {
    if a >= b {
        return 0.0;
    }
    if a >= 0.0 {
        (normal_sf(a) - normal_sf(b)).max(0.0)
    } else if b <= 0.0 {
        (normal_sf(-b) - normal_sf(-a)).max(0.0)
    } else {
        (1.0 - normal_sf(-a) - normal_sf(b)).max(0.0)
    }
}

/// The standard normal quantile refined by one Newton step on [`normal_sf`] (`lower`: `p` is a
/// lower-tail probability; else an upper-tail one). `p` in (0, 0.5].
fn normal_quantile_tail(p: f64, lower: bool) -> f64 {
    // x with P(N > x) = p, x >= 0
    let mut x = -super::stats::normal_quantile(p);
    if x.is_finite() && x > 0.0 {
        let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        if pdf > 0.0 {
            x += (normal_sf(x) - p) / pdf;
        }
    }
    if lower {
        -x
    } else {
        x
    }
}

/// The std-unit slope of tail probability `p` (`lower`: `P(N < x) = p`, else `P(N > x) = p`),
/// clamped to `[q0, q1]`; `q0` or `q1` where `p` underflowed.
fn quantile_or(p: f64, lower: bool, q0: f64, q1: f64) -> f64 {
    let x = if p <= 0.0 {
        if lower {
            q0
        } else {
            q1
        }
    } else if p >= 0.5 {
        0.0
    } else {
        normal_quantile_tail(p, lower)
    };
    x.clamp(q0, q1)
}

/// Gauss-Legendre nodes and weights on [0, 1] (Newton on the Legendre recurrence).
fn gauss_legendre01(m: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(m);
    for i in 0..m {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (m as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for j in 2..=m {
                let p2 = ((2 * j - 1) as f64 * x * p1 - (j - 1) as f64 * p0) / j as f64;
                p0 = p1;
                p1 = p2;
            }
            if m == 1 {
                p0 = 1.0;
                p1 = x;
            }
            dp = m as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push((0.5 * (1.0 - x), 0.5 * w));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

// ---------------------------------------------------------------------------------------------
// The grid.

#[derive(Debug, Clone)]
struct Grid {
    k: usize,
    /// Node coordinates along every dimension (increasing).
    g: Vec<f64>,
    /// Slope cells of the history coordinates: `n + 1` boundaries, `-inf` to `inf`.
    cells: Vec<f64>,
}

/// Cell boundaries halfway between the nodes `g`, the outer cells unbounded.
fn midpoint_cells(g: &[f64]) -> Vec<f64> {
    let mut c = vec![f64::NEG_INFINITY];
    c.extend(g.windows(2).map(|w| 0.5 * (w[0] + w[1])));
    c.push(f64::INFINITY);
    c
}

impl Grid {
    /// The grid of nodes `g` with midpoint cells.
    fn from_nodes(k: usize, g: Vec<f64>) -> Self {
        let cells = midpoint_cells(&g);
        Grid { k, g, cells }
    }

    /// History coordinates: keep the midpoint cells of the nodes and move every node to the
    /// conditional mean of the standard normal in its cell, so that a cell's mass sits where
    /// the slopes of the cell are on average (a node at the cell's middle would push the
    /// far-tail mass outward, where falls are exponentially likelier).
    fn with_cell_means(mut self) -> Self {
        let pdf = |x: f64| {
            if x.is_finite() {
                (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
            } else {
                0.0
            }
        };
        for j in 0..self.g.len() {
            let (a, b) = (self.cells[j], self.cells[j + 1]);
            let mass = normal_mass(a, b);
            if mass > 1e-300 {
                let m = (pdf(a) - pdf(b)) / mass;
                if m.is_finite() {
                    self.g[j] = m.clamp(a.max(-1e300), b.min(1e300));
                }
            }
        }
        self
    }

    fn new(k: usize, n: usize, r: f64, stretch: f64) -> Self {
        let g = (0..n)
            .map(|i| {
                let u = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                if stretch > 0.0 {
                    r * (stretch * u).sinh() / stretch.sinh()
                } else {
                    r * u
                }
            })
            .collect();
        Grid::from_nodes(k, g)
    }

    fn n(&self) -> usize {
        self.g.len()
    }

    fn nodes(&self) -> usize {
        self.n().pow(self.k as u32)
    }

    fn point(&self, mut idx: usize) -> Point {
        let mut y = [0.0; MAX_K];
        let n = self.n();
        for yd in y.iter_mut().take(self.k) {
            *yd = self.g[idx % n];
            idx /= n;
        }
        y
    }

    /// Multilinear weights of `y` (clamped into the box) on the surrounding nodes, pushed as
    /// `(node, weight * mass)`; returns whether `y` was outside the box.
    fn spread(&self, y: &Point, mass: f64, out: &mut Vec<(usize, f64)>) -> bool {
        let n = self.n();
        let (lo, hi) = (self.g[0], self.g[n - 1]);
        let mut base = [0usize; MAX_K];
        let mut frac = [0.0; MAX_K];
        let mut outside = false;
        for d in 0..self.k {
            let v = if y[d] < lo || y[d] > hi {
                outside = true;
                y[d].clamp(lo, hi)
            } else {
                y[d]
            };
            // the cell [g_j, g_(j+1)] holding v
            let j = match self.g.binary_search_by(|g| g.total_cmp(&v)) {
                Ok(j) => j.min(n - 2),
                Err(j) => j.saturating_sub(1).min(n - 2),
            };
            base[d] = j;
            frac[d] = ((v - self.g[j]) / (self.g[j + 1] - self.g[j])).clamp(0.0, 1.0);
        }
        for corner in 0..(1usize << self.k) {
            let mut w = mass;
            let mut idx = 0;
            let mut stride = 1;
            for d in 0..self.k {
                let up = (corner >> d) & 1 == 1;
                w *= if up { frac[d] } else { 1.0 - frac[d] };
                idx += (base[d] + usize::from(up)) * stride;
                stride *= n;
            }
            if w > 0.0 {
                out.push((idx, w));
            }
        }
        outside
    }
}

// ---------------------------------------------------------------------------------------------
// One node's transitions.

/// What a node's slope analysis found.
#[derive(Debug, Clone)]
struct NodeLaw {
    /// Fall probability of the next step.
    fall: f64,
    /// No-fall quadrature points: (mass, next mesh coordinates).
    landings: Vec<(f64, Point)>,
    /// No-fall slope intervals (rad).
    intervals: Vec<(f64, f64)>,
    /// No-fall mass of the slopes beyond the box (history coordinates: clamped to the box).
    clamped: f64,
    feasible: bool,
}

/// The sub-interval masses and the fall mass come from the same tail probabilities, whose
/// 1.2e-7 relative error leaves their sum off 1 by as much: scale the landings to the row sum
/// `1 - fall` (the fall mass keeps its relative precision).
fn scale_to(landings: &mut [(f64, Point)], fall: f64) {
    let landed: f64 = landings.iter().map(|l| l.0).sum();
    if landed > 0.0 {
        let scale = (1.0 - fall) / landed;
        for l in landings {
            l.0 *= scale;
        }
    }
}

/// Slope-history landings from the node `y`: the no-fall mass (no-fall slope intervals
/// `intervals_std`, std units) of every slope cell of `grid` (between the midpoints of its
/// nodes, the outer cells unbounded) lands on the shifted history `(g_j, y_0, .., y_(k-2))`.
/// Also returns the no-fall mass beyond the box (clamped to its outer nodes).
fn shift_landings(
    intervals_std: &[(f64, f64)],
    y: &Point,
    grid: &Grid,
) -> (Vec<(f64, Point)>, f64) {
    let n = grid.n();
    let mut landings = Vec::with_capacity(n);
    let mut clamped = 0.0;
    for j in 0..n {
        let (c0, c1) = (grid.cells[j], grid.cells[j + 1]);
        let mut mass = 0.0;
        for &(lo, hi) in intervals_std {
            mass += normal_mass(lo.max(c0), hi.min(c1));
            if j == 0 {
                clamped += normal_mass(lo, hi.min(grid.g[0]));
            }
            if j + 1 == n {
                clamped += normal_mass(lo.max(grid.g[n - 1]), hi);
            }
        }
        if mass > 0.0 {
            let mut next = [0.0; MAX_K];
            next[0] = grid.g[j];
            next[1..grid.k].copy_from_slice(&y[..grid.k - 1]);
            landings.push((mass, next));
        }
    }
    (landings, clamped)
}

fn analyse_node<S: MeshStep>(
    map: &S,
    y: &Point,
    sigma: f64,
    opts: &MeshOptions,
    gl: &[(f64, f64)],
    grid: &Grid,
) -> Result<NodeLaw> {
    crate::cancel::check()?;
    let Some(x) = map.state(y)? else {
        return Ok(NodeLaw {
            fall: 1.0,
            landings: Vec::new(),
            intervals: Vec::new(),
            clamped: 0.0,
            feasible: false,
        });
    };
    let falls = |s: f64| -> Result<bool> { Ok(map.step(&x, s)?.is_none()) };
    let l = (SCAN_STD * sigma).min(MAX_SLOPE);
    let m = opts.scan;
    let slopes: Vec<f64> = (0..m)
        .map(|i| -l + 2.0 * l * i as f64 / (m - 1) as f64)
        .collect();
    let flags: Vec<bool> = slopes.iter().map(|&s| falls(s)).collect::<Result<_>>()?;
    let tol = THRESHOLD_TOL_STD * sigma;
    // boundaries of the no-fall intervals
    let mut intervals = Vec::new();
    let mut start = if flags[0] { None } else { Some(-l) };
    for i in 1..m {
        if flags[i] == flags[i - 1] {
            continue;
        }
        // bisect between slopes[i-1] and slopes[i]; `a` keeps the flag of slopes[i-1]
        let (mut a, mut b) = (slopes[i - 1], slopes[i]);
        while b - a > tol {
            let mid = 0.5 * (a + b);
            if falls(mid)? == flags[i - 1] {
                a = mid;
            } else {
                b = mid;
            }
        }
        let t = 0.5 * (a + b);
        if flags[i] {
            // no-fall -> fall
            if let Some(s0) = start.take() {
                intervals.push((s0, t));
            }
        } else {
            start = Some(t);
        }
    }
    if let Some(s0) = start {
        intervals.push((s0, l));
    }
    // std units; the scan ends mean +-infinity for the masses beyond them
    let std_of = |s: f64| s / sigma;
    let mut island = 0.0;
    let mut landings = Vec::new();
    let intervals_std: Vec<(f64, f64)> = intervals
        .iter()
        .map(|&(a, b)| {
            let lo = if a <= -l {
                f64::NEG_INFINITY
            } else {
                std_of(a)
            };
            let hi = if b >= l { f64::INFINITY } else { std_of(b) };
            (lo, hi)
        })
        .collect();
    let mut clamped = 0.0;
    if map.shifts() {
        (landings, clamped) = shift_landings(&intervals_std, y, grid);
    }
    for &(a, b) in intervals.iter().filter(|_| !map.shifts()) {
        let (ta, tb) = (std_of(a), std_of(b));
        // cut points: every integer std within +-span, the ends of the interval
        let mut cuts = vec![ta];
        let lo_cut = (-opts.span).max(ta.ceil());
        let hi_cut = opts.span.min(tb.floor());
        let mut c = lo_cut;
        while c <= hi_cut {
            if c > ta && c < tb {
                cuts.push(c);
            }
            c += 1.0;
        }
        cuts.push(tb);
        // the tails beyond +-span join the outermost sub-interval
        let n_sub = cuts.len() - 1;
        for j in 0..n_sub {
            let (u0, u1) = (cuts[j], cuts[j + 1]);
            if u1 <= u0 {
                continue;
            }
            // the mass of the sub-interval, as tail probabilities (a scan end is infinity)
            let lo = if j == 0 && a <= -l {
                f64::NEG_INFINITY
            } else {
                u0
            };
            let hi = if j + 1 == n_sub && b >= l {
                f64::INFINITY
            } else {
                u1
            };
            let mass = normal_mass(lo, hi);
            if mass < 1e-300 {
                continue;
            }
            // the quadrature runs over the sub-interval clipped to +-span: the no-fall mass
            // beyond +-span std is carried by the slope at +-span
            let q0 = if u1 > -opts.span {
                u0.max(-opts.span)
            } else {
                u0
            };
            let q1 = if u0 < opts.span {
                u1.min(opts.span)
            } else {
                u1
            };
            let points: Vec<(f64, f64)> = if q1 - q0 < 1e-12 {
                vec![(q0, 1.0)]
            } else if q0 + q1 <= 0.0 {
                // lower half: the coordinate P(N < x)
                let (p0, p1) = (normal_sf(-q0), normal_sf(-q1));
                gl.iter()
                    .map(|&(t, w)| (quantile_or(p0 + (p1 - p0) * t, true, q0, q1), w))
                    .collect()
            } else {
                // upper half: the coordinate P(N > x)
                let (p0, p1) = (normal_sf(q0), normal_sf(q1));
                gl.iter()
                    .map(|&(t, w)| (quantile_or(p0 + (p1 - p0) * t, false, q0, q1), w))
                    .collect()
            };
            for (xs, w) in points {
                match map.step(&x, xs * sigma)? {
                    Some(next) => landings.push((mass * w, next)),
                    // a quadrature slope inside a no-fall interval fell (a fall island narrower
                    // than the scan spacing): its share falls
                    None => island += mass * w,
                }
            }
        }
    }
    let fall = (fall_mass(&intervals, sigma, l) + island).min(1.0);
    scale_to(&mut landings, fall);
    crate::cancel::tick();
    Ok(NodeLaw {
        fall,
        landings,
        intervals,
        clamped,
        feasible: true,
    })
}

/// Gaussian mass of the complement of the no-fall `intervals` (rad), scan ends at `+-l` meaning
/// infinity, summed from tail probabilities (relative precision kept when tiny).
fn fall_mass(intervals: &[(f64, f64)], sigma: f64, l: f64) -> f64 {
    let mut edges = vec![f64::NEG_INFINITY];
    for &(a, b) in intervals {
        edges.push(if a <= -l {
            f64::NEG_INFINITY
        } else {
            a / sigma
        });
        edges.push(if b >= l { f64::INFINITY } else { b / sigma });
    }
    edges.push(f64::INFINITY);
    edges
        .chunks(2)
        .map(|p| {
            if p[0] == f64::NEG_INFINITY && p[1] == f64::NEG_INFINITY || p[0] == f64::INFINITY {
                0.0
            } else {
                normal_mass(p[0], p[1])
            }
        })
        .sum()
}

// ---------------------------------------------------------------------------------------------
// The chain on a grid, and its solution.

/// The solution of one mesh chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSolution {
    /// Quasi-stationary leak rate `kappa` (falls per step).
    pub kappa: f64,
    /// Quasi-stationary MFPT `(1 - kappa) / kappa` (steps).
    pub mfpt_qs: f64,
    /// MFPT from the start point (steps).
    pub mfpt_start: f64,
    /// Quasi-stationary share of the no-fall mass clamped to the box per step.
    pub boundary_share: f64,
    /// Propagation steps used.
    pub iterations: usize,
    /// Whether the distribution converged within `max_iter`.
    pub converged: bool,
    /// Number of nodes.
    pub nodes: usize,
}

/// Build the substochastic matrix (transposed: for each target node, its sources and weights)
/// of `grid` from the laws of its nodes, and solve it from the start point `y0`.
fn solve_chain(
    grid: &Grid,
    laws: &[&NodeLaw],
    y0: &Point,
    opts: &MeshOptions,
) -> Result<ChainSolution> {
    let nn = grid.nodes();
    let rows: Vec<(Vec<(usize, f64)>, f64)> = laws
        .par_iter()
        .map(|law| {
            let mut row = Vec::new();
            let mut outside = law.clamped;
            for (mass, y) in &law.landings {
                if grid.spread(y, *mass, &mut row) {
                    outside += mass;
                }
            }
            row.sort_by_key(|e| e.0);
            let mut merged: Vec<(usize, f64)> = Vec::with_capacity(row.len());
            for (j, w) in row {
                match merged.last_mut() {
                    Some(last) if last.0 == j => last.1 += w,
                    _ => merged.push((j, w)),
                }
            }
            (merged, outside)
        })
        .collect();
    // transpose
    let mut counts = vec![0usize; nn + 1];
    for (row, _) in &rows {
        for &(j, _) in row {
            counts[j + 1] += 1;
        }
    }
    for j in 0..nn {
        counts[j + 1] += counts[j];
    }
    let mut src = vec![(0usize, 0.0f64); counts[nn]];
    let mut fill = counts.clone();
    for (i, (row, _)) in rows.iter().enumerate() {
        for &(j, w) in row {
            src[fill[j]] = (i, w);
            fill[j] += 1;
        }
    }
    let f: Vec<f64> = laws.iter().map(|l| l.fall).collect();
    let outside: Vec<f64> = rows.iter().map(|r| r.1).collect();
    drop(rows);
    // start distribution
    let mut start = Vec::new();
    grid.spread(y0, 1.0, &mut start);
    let mut p = vec![0.0; nn];
    for (j, w) in start {
        p[j] += w;
    }
    let dot = |p: &[f64], v: &[f64]| -> f64 { p.iter().zip(v).map(|(a, b)| a * b).sum() };
    let mut log_surv = 0.0; // ln P(survive m steps)
    let mut sum_surv = 0.0; // sum_(j=1..m) P(survive j)
    let mut kappa = dot(&p, &f);
    let mut converged = false;
    let mut iterations = 0;
    for it in 1..=opts.max_iter {
        iterations = it;
        if it % 100 == 0 {
            crate::cancel::check()?;
            crate::cancel::tick();
        }
        kappa = dot(&p, &f);
        if kappa >= 1.0 {
            // everything falls from here
            log_surv = f64::NEG_INFINITY;
            converged = true;
            break;
        }
        log_surv += (-kappa).ln_1p();
        sum_surv += log_surv.exp();
        let next: Vec<f64> = (0..nn)
            .into_par_iter()
            .map(|j| {
                src[counts[j]..counts[j + 1]]
                    .iter()
                    .map(|&(i, w)| p[i] * w)
                    .sum()
            })
            .collect();
        let total: f64 = next.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(HeadstabError::arg(
                "mesh",
                "the chain lost all its mass (every landing fell or left the mesh)",
            ));
        }
        let next: Vec<f64> = next.iter().map(|v| v / total).collect();
        let change: f64 = next.iter().zip(&p).map(|(a, b)| (a - b).abs()).sum();
        p = next;
        if change < opts.tol && it >= 3 {
            converged = true;
            kappa = dot(&p, &f);
            break;
        }
    }
    let mfpt_qs = if kappa > 0.0 {
        (1.0 - kappa) / kappa
    } else {
        f64::INFINITY
    };
    let mfpt_start = if log_surv == f64::NEG_INFINITY {
        sum_surv
    } else {
        sum_surv + log_surv.exp() * mfpt_qs
    };
    let nofall: f64 = p.iter().zip(&f).map(|(a, b)| a * (1.0 - b)).sum();
    let boundary_share = if nofall > 0.0 {
        dot(&p, &outside) / nofall
    } else {
        0.0
    };
    Ok(ChainSolution {
        kappa,
        mfpt_qs,
        mfpt_start,
        boundary_share,
        iterations,
        converged,
        nodes: nn,
    })
}

/// Everything one mesh computation found (fine and coarse meshes).
#[derive(Debug, Clone)]
pub struct MeshSolution {
    /// The mesh of `n` nodes per dimension.
    pub fine: ChainSolution,
    /// The coarse mesh of every other node (`(n + 1) / 2` per dimension).
    pub coarse: ChainSolution,
    /// Fall probability of the next step from the start point.
    pub fall_at_start: f64,
    /// No-fall slope intervals (rad) at the start point.
    pub start_intervals: Vec<(f64, f64)>,
    /// Nodes whose state does not exist (treated as falling).
    pub infeasible_nodes: usize,
    /// Nodes whose no-fall set has more than one interval.
    pub multi_interval_nodes: usize,
    /// Nodes that fall for every slope.
    pub always_fall_nodes: usize,
    /// Quadrature points that did not fall (landings), over all nodes.
    pub landings: usize,
}

/// Solve the mesh chain of `map` at texture `sigma` (rad) from the mesh origin (the start
/// point `y = 0`).
pub fn solve_mesh<S: MeshStep>(map: &S, sigma: f64, opts: &MeshOptions) -> Result<MeshSolution> {
    opts.check()?;
    crate::terrain::check_rough_sigma(sigma, "the mesh method")?;
    if map.dim() != opts.k {
        return Err(HeadstabError::arg(
            "k",
            format!(
                "the step map has dimension {}, options say {}",
                map.dim(),
                opts.k
            ),
        ));
    }
    let (r, stretch) = opts.resolved(sigma);
    let base = Grid::new(opts.k, opts.n, r, stretch);
    let grid = if map.shifts() {
        base.clone().with_cell_means()
    } else {
        base.clone()
    };
    let gl = gauss_legendre01(opts.quad);
    let laws: Vec<NodeLaw> = (0..grid.nodes())
        .into_par_iter()
        .map(|i| analyse_node(map, &grid.point(i), sigma, opts, &gl, &grid))
        .collect::<Result<_>>()?;
    let y0 = [0.0; MAX_K];
    let fine_refs: Vec<&NodeLaw> = laws.iter().collect();
    let fine = solve_chain(&grid, &fine_refs, &y0, opts)?;
    // coarse mesh: every other node along every dimension
    let nc = opts.n.div_ceil(2);
    let coarse_base = Grid::from_nodes(opts.k, base.g.iter().step_by(2).copied().collect());
    let coarse_idx: Vec<usize> = (0..coarse_base.nodes())
        .map(|ic| {
            let (mut rem, mut idx, mut stride) = (ic, 0, 1);
            for _ in 0..opts.k {
                idx += 2 * (rem % nc) * stride;
                rem /= nc;
                stride *= opts.n;
            }
            idx
        })
        .collect();
    let coarse = if map.shifts() {
        // slope histories: the coarse mesh's own cells and nodes (their conditional means are
        // not fine nodes: the coarse nodes are analysed afresh, (1/2)^k of the fine cost)
        let coarse_grid = coarse_base.with_cell_means();
        let coarse_laws: Vec<NodeLaw> = (0..coarse_grid.nodes())
            .into_par_iter()
            .map(|i| analyse_node(map, &coarse_grid.point(i), sigma, opts, &gl, &coarse_grid))
            .collect::<Result<_>>()?;
        let refs: Vec<&NodeLaw> = coarse_laws.iter().collect();
        solve_chain(&coarse_grid, &refs, &y0, opts)?
    } else {
        let refs: Vec<&NodeLaw> = coarse_idx.iter().map(|&i| &laws[i]).collect();
        solve_chain(&coarse_base, &refs, &y0, opts)?
    };
    let centre = {
        let mid = opts.n / 2;
        let mut idx = 0;
        let mut stride = 1;
        for _ in 0..opts.k {
            idx += mid * stride;
            stride *= opts.n;
        }
        idx
    };
    Ok(MeshSolution {
        fine,
        coarse,
        fall_at_start: laws[centre].fall,
        start_intervals: laws[centre].intervals.clone(),
        infeasible_nodes: laws.iter().filter(|l| !l.feasible).count(),
        multi_interval_nodes: laws.iter().filter(|l| l.intervals.len() > 1).count(),
        always_fall_nodes: laws
            .iter()
            .filter(|l| l.feasible && l.intervals.is_empty())
            .count(),
        landings: laws.iter().map(|l| l.landings.len()).sum(),
    })
}

// ---------------------------------------------------------------------------------------------
// The walker in mesh coordinates.

/// A walker's step-to-step map in the mesh coordinates of its linearised stationary covariance
/// at texture `sigma` (module docs).
#[derive(Debug, Clone)]
pub struct WalkerMesh<'a> {
    walker: &'a Walker,
    base: [f64; NXI],
    free: &'static [usize],
    k: usize,
    /// `V` (d x k): `z = V y`.
    v: Vec<Point>,
    /// `W` (k x d): `y = W z`.
    w: Vec<Vec<f64>>,
    /// Share of the correlation matrix's trace in the k leading directions.
    pub captured: f64,
}

/// The texture and mesh dimension both mesh coordinates need: rough terrain, `1 <= k <= MAX_K`.
fn check_mesh_args(sigma: f64, k: usize) -> Result<()> {
    crate::terrain::check_rough_sigma(sigma, "the mesh method")?;
    if !(1..=MAX_K).contains(&k) {
        return Err(HeadstabError::arg(
            "k",
            format!("mesh dimension must be in 1..={MAX_K}, got {k}"),
        ));
    }
    Ok(())
}

impl<'a> WalkerMesh<'a> {
    /// The mesh coordinates of `walker` around `cycle` at texture `sigma` (rad), `k` leading
    /// principal directions.
    pub fn new(walker: &'a Walker, cycle: &LimitCycle, sigma: f64, k: usize) -> Result<Self> {
        check_mesh_args(sigma, k)?;
        let unit = super::kernel::linearized_covariance(walker, cycle)?;
        let d = unit.len();
        let sd: Vec<f64> = (0..d).map(|i| unit[i][i].max(0.0).sqrt()).collect();
        if sd.iter().any(|&s| s <= 0.0 || !s.is_finite()) {
            return Err(HeadstabError::NotContracting(
                "a component of the linearised stationary covariance has no variance".into(),
            ));
        }
        let corr = DMatrix::from_fn(d, d, |i, j| unit[i][j] / (sd[i] * sd[j]));
        let eig = corr.symmetric_eigen();
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let trace: f64 = eig.eigenvalues.iter().sum();
        let mut v = vec![[0.0; MAX_K]; d];
        let mut w = vec![vec![0.0; d]; k];
        let mut captured = 0.0;
        for (c, &e) in order.iter().take(k).enumerate() {
            let lam = eig.eigenvalues[e];
            if lam <= 1e-12 * trace {
                return Err(HeadstabError::arg(
                    "k",
                    format!(
                        "principal direction {} has no variance; use a smaller k",
                        c + 1
                    ),
                ));
            }
            captured += lam / trace;
            for i in 0..d {
                let u = eig.eigenvectors[(i, e)];
                v[i][c] = sigma * sd[i] * u * lam.sqrt();
                w[c][i] = u / (lam.sqrt() * sd[i] * sigma);
            }
        }
        Ok(WalkerMesh {
            walker,
            base: cycle.xi,
            free: free_components(walker.model()),
            k,
            v,
            w,
            captured,
        })
    }

    /// The section state of mesh point `y`.
    pub fn state(&self, y: &Point) -> [f64; NXI] {
        let mut xi = self.base;
        let m = self.free.len();
        for (r, vr) in self.v.iter().enumerate() {
            let dz: f64 = (0..self.k).map(|c| vr[c] * y[c]).sum();
            let idx = if r < m { self.free[r] } else { XI_ETA };
            xi[idx] += dz;
        }
        xi
    }

    /// The mesh coordinates of the section state `xi`.
    pub fn coords(&self, xi: &[f64; NXI]) -> Point {
        let m = self.free.len();
        let mut y = [0.0; MAX_K];
        for (c, wc) in self.w.iter().enumerate() {
            y[c] = wc
                .iter()
                .enumerate()
                .map(|(r, w)| {
                    let idx = if r < m { self.free[r] } else { XI_ETA };
                    w * (xi[idx] - self.base[idx])
                })
                .sum();
        }
        y
    }
}

impl MeshStep for WalkerMesh<'_> {
    type State = [f64; NXI];

    fn dim(&self) -> usize {
        self.k
    }

    fn state(&self, y: &Point) -> Result<Option<[f64; NXI]>> {
        let xi = WalkerMesh::state(self, y);
        Ok(self.walker.state_from_section(&xi).is_ok().then_some(xi))
    }

    fn step(&self, xi: &[f64; NXI], s: f64) -> Result<Option<Point>> {
        let (res, next) = self.walker.step_map(xi, s)?;
        Ok(match res.fall {
            Some(_) => None,
            None => Some(self.coords(&next)),
        })
    }
}

/// A walker's step-to-step map in slope-history coordinates: the mesh point
/// `y = (s_-1, .., s_-k) / sigma` (std units, newest first) stands for the state
/// `S(..S(S(xi_l, s_-k), s_-k+1).., s_-1)` that these slopes lead to from the limit cycle (the
/// memory of older slopes truncated; the map contracts, so it fades as the largest Floquet
/// modulus to the power `k`). No state is reconstructed off the walker's reachable set, and a
/// step lands exactly on the shifted history (no projection, no interpolation).
#[derive(Debug, Clone)]
pub struct HistoryMesh<'a> {
    walker: &'a Walker,
    base: [f64; NXI],
    sigma: f64,
    k: usize,
}

impl<'a> HistoryMesh<'a> {
    /// History coordinates of memory `k` at texture `sigma` (rad) around `cycle`.
    pub fn new(walker: &'a Walker, cycle: &LimitCycle, sigma: f64, k: usize) -> Result<Self> {
        check_mesh_args(sigma, k)?;
        Ok(HistoryMesh {
            walker,
            base: cycle.xi,
            sigma,
            k,
        })
    }
}

impl MeshStep for HistoryMesh<'_> {
    type State = [f64; NXI];

    fn dim(&self) -> usize {
        self.k
    }

    fn state(&self, y: &Point) -> Result<Option<[f64; NXI]>> {
        let mut xi = self.base;
        for &u in y[..self.k].iter().rev() {
            let (res, next) = self.walker.step_map(&xi, u * self.sigma)?;
            if res.fall.is_some() {
                return Ok(None);
            }
            xi = next;
        }
        Ok(Some(xi))
    }

    fn step(&self, xi: &[f64; NXI], s: f64) -> Result<Option<Point>> {
        let (res, _) = self.walker.step_map(xi, s)?;
        Ok(res.fall.is_none().then_some([0.0; MAX_K]))
    }

    fn shifts(&self) -> bool {
        true
    }
}

/// The mesh MFPT of `walker` (which should be the walker whose limit cycle `cycle` is) at
/// texture `sigma` (rad), as an [`MfptResult`] with method `"mesh"` (module docs): the estimate
/// is the MFPT from `xi_l`, the interval the fine-to-coarse mesh difference (not statistical).
pub fn mfpt_mesh(
    walker: &Walker,
    cycle: &LimitCycle,
    sigma: f64,
    opts: &MeshOptions,
) -> Result<MfptResult> {
    opts.check()?;
    crate::terrain::check_rough_sigma(sigma, "the mesh method")?;
    let t0 = Instant::now();
    let (sol, captured) = match opts.coords {
        Coords::Principal => {
            let map = WalkerMesh::new(walker, cycle, sigma, opts.k)?;
            (solve_mesh(&map, sigma, opts)?, map.captured)
        }
        Coords::History => {
            let map = HistoryMesh::new(walker, cycle, sigma, opts.k)?;
            (solve_mesh(&map, sigma, opts)?, f64::NAN)
        }
    };
    let est = sol.fine.mfpt_start;
    let coarse = sol.coarse.mfpt_start;
    let spread = if est.is_finite() && coarse.is_finite() && est > 0.0 && coarse > 0.0 {
        (est / coarse).ln().abs()
    } else {
        f64::INFINITY
    };
    let ci95 = if spread.is_finite() {
        (est * (-spread).exp(), est * spread.exp())
    } else {
        (0.0, f64::INFINITY)
    };
    let mut diag = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        diag.insert(k.to_string(), v);
    };
    put("k", opts.k as f64);
    put("n", opts.n as f64);
    let (r, stretch) = opts.resolved(sigma);
    put("r_std", r);
    put("stretch", stretch);
    put("quad", opts.quad as f64);
    put("span_std", opts.span);
    put("nodes", sol.fine.nodes as f64);
    if captured.is_finite() {
        put("captured_variance", captured);
    }
    put(
        "history_coords",
        f64::from(u8::from(opts.coords == Coords::History)),
    );
    put("leak_rate", sol.fine.kappa);
    put("mfpt_quasi_stationary", sol.fine.mfpt_qs);
    put("mfpt_from_xi_l", sol.fine.mfpt_start);
    put("boundary_share", sol.fine.boundary_share);
    put("fall_prob_at_xi_l", sol.fall_at_start);
    put("coarse_n", opts.n.div_ceil(2) as f64);
    put("coarse_estimate", coarse);
    put("coarse_leak_rate", sol.coarse.kappa);
    put("coarse_mfpt_quasi_stationary", sol.coarse.mfpt_qs);
    put("coarse_boundary_share", sol.coarse.boundary_share);
    put("iterations", sol.fine.iterations as f64);
    put("converged", f64::from(u8::from(sol.fine.converged)));
    put("infeasible_nodes", sol.infeasible_nodes as f64);
    put("nodes_multi_interval", sol.multi_interval_nodes as f64);
    put("nodes_always_fall", sol.always_fall_nodes as f64);
    if let Some(&(lo, hi)) = sol.start_intervals.first() {
        put("no_fall_slope_lo_at_xi_l", lo);
        put("no_fall_slope_hi_at_xi_l", hi);
    }
    let wall = t0.elapsed().as_secs_f64();
    put("wall_time_s", wall);
    let coords = match opts.coords {
        Coords::Principal => format!(
            "{} principal directions of the linearised stationary covariance ({:.1} % of its \
             correlation trace)",
            opts.k,
            100.0 * captured
        ),
        Coords::History => format!("the last {} slopes", opts.k),
    };
    let notes = vec![
        format!(
            "mesh (Byl & Tedrake): {} nodes ({} per dimension on {coords}), box +-{} std, \
             stretch {}; deterministic, no sampling",
            sol.fine.nodes, opts.n, r, stretch
        ),
        "estimate: MFPT from xi_l (the chain propagated from the node on xi_l, completed by the \
         quasi-stationary geometric tail); diagnostics mfpt_quasi_stationary = (1 - kappa) / kappa"
            .into(),
        "ci95 is a mesh-refinement error indicator (estimate times exp(+-|ln(fine / coarse)|), \
         coarse = every other node), not a statistical interval"
            .into(),
    ];
    let tally = Tally {
        episodes: 0,
        falls: 0,
        censored: 0,
        total_steps: 0,
        fall_reasons: empty_reasons(),
    };
    let run = EstimatorRun::untimed(0, sigma);
    let mut res = run.finish("mesh", (est, ci95), tally, diag, notes);
    res.wall_time_s = wall;
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::super::stats::ln_normal_sf;
    use super::*;

    /// AR(1) in std units: `x' = a x + sqrt(1 - a^2) s / sigma` (stationary N(0, 1) without
    /// falls), falling when `x' > b`.
    struct Ar1 {
        a: f64,
        b: f64,
        sigma: f64,
    }

    impl MeshStep for Ar1 {
        type State = Point;
        fn dim(&self) -> usize {
            1
        }
        fn state(&self, y: &Point) -> Result<Option<Point>> {
            Ok(Some(*y))
        }
        fn step(&self, y: &Point, s: f64) -> Result<Option<Point>> {
            let x = self.a * y[0] + (1.0 - self.a * self.a).sqrt() * s / self.sigma;
            Ok(if x > self.b {
                None
            } else {
                let mut next = [0.0; MAX_K];
                next[0] = x;
                Some(next)
            })
        }
    }

    /// The quasi-stationary leak of the AR(1) chain by an independent Nystrom discretisation of
    /// its transition density on a fine Gauss-Legendre grid of `[-lo, b]` (no interpolation,
    /// no projection): power iteration of `K(x, x') = phi((x' - a x) / c) / c`.
    fn nystrom_leak(a: f64, b: f64, m: usize) -> f64 {
        let c = (1.0 - a * a).sqrt();
        let lo = -10.0;
        let gl = gauss_legendre01(m);
        let xs: Vec<f64> = gl.iter().map(|(t, _)| lo + (b - lo) * t).collect();
        let ws: Vec<f64> = gl.iter().map(|(_, w)| w * (b - lo)).collect();
        let phi = |u: f64| (-0.5 * u * u).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let mut p = vec![1.0 / m as f64; m];
        let mut kappa = 0.0;
        for _ in 0..2000 {
            let mut next = vec![0.0; m];
            for i in 0..m {
                for j in 0..m {
                    next[j] += p[i] * ws[j] * phi((xs[j] - a * xs[i]) / c) / c;
                }
            }
            let total: f64 = next.iter().sum();
            kappa = 1.0 - total;
            p = next.iter().map(|v| v / total).collect();
        }
        kappa
    }

    fn opts(n: usize) -> MeshOptions {
        MeshOptions {
            coords: Coords::Principal,
            k: 1,
            n,
            r: Some(8.0),
            stretch: Some(0.0),
            quad: 4,
            span: 12.0,
            ..MeshOptions::default()
        }
    }

    #[test]
    fn tails_are_accurate_far_out() {
        // Q(x) reference values (Abramowitz & Stegun 26.2 / exact erfc tables)
        for (x, q) in [
            (0.0, 0.5),
            (1.0, 0.158_655_253_931_457_05),
            (3.0, 1.349_898_031_630_094_6e-3),
            (10.0, 7.619_853_024_160_527e-24),
            (20.0, 2.753_624_118_606_233_6e-89),
        ] {
            assert!(((normal_sf(x) - q) / q).abs() < 2e-7, "Q({x})");
        }
        assert!((ln_normal_sf(40.0) - (-804.608_442_013_754)).abs() < 1e-5);
        assert!((normal_mass(9.0, 10.0) - (1.128_588e-19 - 7.619_853e-24)).abs() < 1e-24);
        let gl = gauss_legendre01(5);
        let s: f64 = gl.iter().map(|(_, w)| w).sum();
        let m4: f64 = gl.iter().map(|(t, w)| w * t.powi(8)).sum();
        assert!((s - 1.0).abs() < 1e-14 && (m4 - 1.0 / 9.0).abs() < 1e-14);
        for p in [1e-30, 1e-8, 0.01, 0.3] {
            let x = normal_quantile_tail(p, false);
            assert!(((normal_sf(x) - p) / p).abs() < 1e-6, "{p}");
        }
    }

    #[test]
    fn iid_slopes_give_the_exact_tail_leak() {
        // a = 0: x' = s / sigma, a fall when s > 10 sigma; kappa = Q(10) exactly, from every
        // node, and the MFPT from anywhere is (1 - kappa) / kappa.
        let map = Ar1 {
            a: 0.0,
            b: 10.0,
            sigma: 0.01,
        };
        let sol = solve_mesh(&map, 0.01, &opts(21)).unwrap();
        let q10 = 7.619_853_024_160_527e-24;
        assert!(
            ((sol.fine.kappa - q10) / q10).abs() < 1e-5,
            "{}",
            sol.fine.kappa
        );
        let expect = (1.0 - q10) / q10;
        assert!(((sol.fine.mfpt_start - expect) / expect).abs() < 1e-5);
        assert!(((sol.fine.mfpt_qs - expect) / expect).abs() < 1e-5);
        assert_eq!(sol.multi_interval_nodes, 0);
    }

    #[test]
    fn ar1_leak_converges_to_an_independent_nystrom_value() {
        // Correlated chain (a = 0.6) with a fall at 2.5 std: kappa ~ 1e-2. The mesh error must
        // shrink under refinement and end within 3 % of the Nystrom value.
        let (a, b) = (0.6, 2.5);
        let reference = nystrom_leak(a, b, 400);
        let map = Ar1 { a, b, sigma: 0.02 };
        let errs: Vec<f64> = [11, 41, 161]
            .iter()
            .map(|&n| {
                let sol = solve_mesh(&map, 0.02, &opts(n)).unwrap();
                assert!(sol.fine.converged);
                (sol.fine.kappa / reference - 1.0).abs()
            })
            .collect();
        assert!(errs[2] < errs[0], "{errs:?} (reference {reference})");
        assert!(errs[2] < 0.03, "{errs:?} (reference {reference})");
    }

    #[test]
    fn start_mfpt_solves_the_linear_system() {
        // Where (I - Q) is well conditioned, the propagated MFPT from the start node equals the
        // dense solve of (I - Q) t = Q 1 on the same mesh.
        let (a, b) = (0.6, 1.5);
        let map = Ar1 { a, b, sigma: 0.02 };
        let o = opts(21);
        let (r, c) = o.resolved(0.02);
        let grid = Grid::new(1, o.n, r, c);
        let gl = gauss_legendre01(o.quad);
        let laws: Vec<NodeLaw> = (0..grid.nodes())
            .map(|i| analyse_node(&map, &grid.point(i), 0.02, &o, &gl, &grid).unwrap())
            .collect();
        let refs: Vec<&NodeLaw> = laws.iter().collect();
        let sol = solve_chain(&grid, &refs, &[0.0; MAX_K], &o).unwrap();
        let nn = grid.nodes();
        let mut q = DMatrix::<f64>::zeros(nn, nn);
        for (i, law) in laws.iter().enumerate() {
            let mut row = Vec::new();
            for (m, y) in &law.landings {
                grid.spread(y, *m, &mut row);
            }
            for (j, w) in row {
                q[(i, j)] += w;
            }
        }
        let rhs = DMatrix::from_fn(nn, 1, |i, _| 1.0 - laws[i].fall);
        let t = (DMatrix::<f64>::identity(nn, nn) - &q)
            .lu()
            .solve(&rhs)
            .unwrap();
        let t0 = t[(nn / 2, 0)];
        assert!(
            ((sol.mfpt_start - t0) / t0).abs() < 1e-8,
            "{} vs {t0}",
            sol.mfpt_start
        );
    }

    /// The AR(1) chain of [`Ar1`] in slope-history coordinates of memory `k`: the state of
    /// `y` is `sum_j a^j sqrt(1 - a^2) y_j` (older slopes forgotten).
    struct Ar1History {
        a: f64,
        b: f64,
        sigma: f64,
        k: usize,
    }

    impl MeshStep for Ar1History {
        type State = f64;
        fn dim(&self) -> usize {
            self.k
        }
        fn state(&self, y: &Point) -> Result<Option<f64>> {
            let c = (1.0 - self.a * self.a).sqrt();
            Ok(Some(
                (0..self.k).map(|j| self.a.powi(j as i32) * c * y[j]).sum(),
            ))
        }
        fn step(&self, x: &f64, s: f64) -> Result<Option<Point>> {
            let next = self.a * x + (1.0 - self.a * self.a).sqrt() * s / self.sigma;
            Ok((next <= self.b).then_some([0.0; MAX_K]))
        }
        fn shifts(&self) -> bool {
            true
        }
    }

    #[test]
    fn history_mesh_matches_the_nystrom_leak() {
        // a = 0.3: the memory of 3 slopes leaves a^3 = 2.7 % of the state's scale out; the leak
        // over a fall at 2.5 std must come within 10 % of the independent Nystrom value, and
        // memory 1 must be further off.
        let (a, b) = (0.3, 2.5);
        let reference = nystrom_leak(a, b, 400);
        let o = MeshOptions {
            coords: Coords::History,
            k: 3,
            n: 21,
            r: Some(5.0),
            stretch: Some(0.0),
            ..MeshOptions::default()
        };
        let map = Ar1History {
            a,
            b,
            sigma: 0.01,
            k: 3,
        };
        let sol = solve_mesh(&map, 0.01, &o).unwrap();
        let err3 = (sol.fine.kappa / reference - 1.0).abs();
        let one = Ar1History { k: 1, ..map };
        let sol1 = solve_mesh(&one, 0.01, &MeshOptions { k: 1, ..o }).unwrap();
        let err1 = (sol1.fine.kappa / reference - 1.0).abs();
        assert!(
            err3 < 0.1 && err3 < err1,
            "{err3} {err1} (reference {reference})"
        );
        // memory 1 is the MA(1) chain x = c (u_0 + a u_1): its leak is near
        // Q(b / (c sqrt(1 + a^2))) (exactly that with a stationary, unconditioned last slope)
        let c = (1.0 - a * a).sqrt();
        let q = normal_sf(b / (c * (1.0 + a * a).sqrt()));
        assert!(
            ((sol1.fine.kappa - q) / q).abs() < 0.05,
            "{} vs {q}",
            sol1.fine.kappa
        );
    }

    #[test]
    fn bad_options_name_the_option() {
        let map = Ar1 {
            a: 0.0,
            b: 3.0,
            sigma: 0.01,
        };
        for (o, name) in [
            (MeshOptions { n: 20, ..opts(21) }, "n"),
            (MeshOptions { k: 0, ..opts(21) }, "k"),
            (MeshOptions { k: 2, ..opts(21) }, "k"),
            (
                MeshOptions {
                    r: Some(-1.0),
                    ..opts(21)
                },
                "r",
            ),
            (
                MeshOptions {
                    quad: 0,
                    ..opts(21)
                },
                "quad",
            ),
        ] {
            match solve_mesh(&map, 0.01, &o) {
                Err(HeadstabError::InvalidArgument { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{other:?}"),
            }
        }
    }
}
