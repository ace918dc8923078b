//! Rare-event fall probability with the kick integrated out: conditional Monte Carlo over the
//! first large slope of an excursion, with the slopes around it importance sampled.
//!
//! **Why.** At small texture every fall of Model B passes through one uphill slope of 6-10 std
//! (the kick). Importance sampling draws the kick from a Gaussian or a tail; the nominal law
//! falls off as `e^{-k^2/2}`, so a fall's likelihood ratio moves by `e^{k}` per std of its kick,
//! and no fixed proposal follows a fall threshold that moves with the state and with the slopes
//! after it (docs/MODEL.md section 9: thirteen reshapings of the proposal left the effective
//! falls at sigma 0.0075 in one band). Here the kick is not drawn blindly: the set of kicks that
//! fell the walker, given the state they meet and the slopes that follow, is scanned, and the
//! kick is drawn from the nominal law restricted to it.
//!
//! **The decomposition.** Standardised slope draws `e_1, e_2, ...` of an excursion (from a start
//! state of the kernel's entrance pool to a return, a fall or the cap, as in
//! [`super::renewal`](mod@super::renewal)); `a` a level (std). With `tau` the first draw above
//! `a`, `p_f = sum_t P(fall, tau = t) + P(fall, no draw above a)`. The **base path** draws every
//! slope from `N(0, 1)` truncated to `e <= a`; after `t` draws its weight is `(1 - Q(a))^t` (`Q`
//! the normal tail), the nominal probability that none exceeded `a`. From each of its states it
//! runs one **kick evaluation**, an unbiased estimate of `P(fall, tau = t)` for the `tau` it
//! stands for:
//! 1. the [`KickCmcOptions::pre`] precursor slopes (a fall or a return among them scores 0; a
//!    precursor above `a` scores 0);
//! 2. the [`KickCmcOptions::after`] slopes right after the kick, then nominal ones; the
//!    precursors and these are importance sampled, each from `(1 - d) N(m, s^2) + d N(0, 1)`;
//! 3. with those slopes fixed, the kick's **fall cells** ([`FallCells`]): a coarse scan of the
//!    kick from `a` up to its first fall within `horizon` steps, then a fine scan of width
//!    `cell` from one coarse step below it to `span` above it, the tail beyond one cell; with
//!    the **edge search** ([`KickCmcOptions::edge_tol`] > 0), every pair of neighbouring scanned
//!    kicks whose walks differ (one fell, or a step met the scuff rule differently: a
//!    [`ScuffMark`]) bisected down to `edge_tol`, its falling pieces added to the cells;
//! 4. the kick drawn from the nominal law restricted to the cells, or (share `defensive`) the
//!    nominal law above `a`, or (share `tail_share`, optional) the nominal law above
//!    `tail_depth` std below the lowest cell (the blind tail); the excursion run honestly from
//!    there to its end. It scores the likelihood ratios of its draws if it fell.
//!
//! At the base path's first state the evaluations with 0, 1, ... `pre.len()` precursors cover
//! `tau = 1 ... pre.len() + 1`; from the state after `t >= 1` base draws, the one with every
//! precursor covers `tau = t + pre.len() + 1`. A base path that falls with no draw above `a`
//! scores its own weight. Excursion `i`'s score `y_i` is the sum; `p_f = mean(y)`, unbiased
//! whatever the scans find (the defensive share covers every kick above `a`, the mixtures every
//! slope), its standard error clustered on the start states.
//!
//! **What the scans found: fall slivers from the scuff rule.** The set of falling kicks is not
//! an interval. Below the main fall region (kicks of about 6.5-7.5 std at sigma 0.0075) lie
//! slivers 0.005-0.05 std wide, up to 1.5 std lower: there, in the third step from the kick,
//! the swing toe touches the ground just after the inter-leg angle passes the clearance
//! threshold `theta_c`, and the contract (MODEL.md section 5) counts that scuff as a heel strike
//! (a step of 0.16 s instead of 0.43 s), after which the walker topples.
//! Kicks a hundredth of a std either side give the ordinary step and walk on. The slivers
//! persist under RK4 at 0.1 ms, so they are the contract's, not the integrator's; with
//! `theta_c` = 0.2 rad (the same limit cycle) the estimate no longer depends on the cell width.
//! Being low in the tail they carry most of `p_f`: a sliver 0.01 std wide at 5.6 std holds
//! `phi(5.6) 0.01`, 170 times the `Q(6.75)` of the main region behind it. A scan finds the
//! slivers wider than its cells; the rest are reached only through the defensive share, so a
//! coarse scan reads low while its weights look light.
//!
//! **The edge search finds them by what the walk does, not by grid resolution.** A sliver is
//! the set of kicks whose toe is above the ground when `theta` passes `theta_c`
//! ([`crate::walker::WalkerState::clearance_height`] > 0) and then comes down before the toe
//! clears: one of its edges is where the toe's height at `theta_c` changes sign, the other
//! where the early strike stops. Either shows as a change of a step's [`ScuffMark`] between
//! neighbouring scanned kicks, however narrow the sliver, and the bisection follows it to
//! `edge_tol`. What it cannot see is a sliver whose two ends carry the same marks (a dip that
//! comes and goes within one cell); the blind tail is there for those, and shows them as heavy
//! weights, and [`KickCmcOptions::clearance_lipschitz`] bisects the pairs where one could hide:
//! where, at some step, the toe's height at `theta_c` or its first trough past `theta_c`
//! ([`crate::walker::WalkerState::clearance_trough`], the margin by which a toe above the
//! ground there misses it on the way down) is close enough to zero at both ends to cross it
//! in between.
//! Measured at sigma 0.0075: cells of 0.1 and 0.05 std then read the same `p_f` (8.17e-13 and
//! 8.28e-13, half-widths 7 %), where without the search each halving of the cell added about
//! 1e-13; at sigma 0.005 the marks miss slivers with equal marks at their ends (flagged runs),
//! and the Lipschitz rule (on by default, [`DEFAULT_CLEARANCE_LIPSCHITZ`]) finds them: with
//! both margins, five seeds through the user's call at each of 0.01, 0.0075 and 0.005 give 14
//! reliable runs of 15, within 6 % of each other per texture (the flagged one, at 0.0075, meets
//! a sliver the search did not resolve). docs/MODEL.md section 9 has the measurements.
//!
//! Excursion `i` of the final sample starts at pool entry `i mod states` on stream `(seed,
//! TAG_KICK, i)`; pilot round `r` (cross-entropy refits of `pre` and `after`) on `(seed,
//! TAG_KICK_PILOT, r, i)`.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use std::collections::BTreeMap;

use super::entrance::{EntranceOptions, EntrancePool};
use super::kernel::Kernel;
use super::process::WalkerProcess;
use super::stats::{clustered_se, ln_normal_sf, mean_var, normal_sf, pareto_k};
use super::tilt::{log_add, upper_tail_draw, Kick, Tilt};
use super::Stream;
use super::{empty_reasons, renewal_mfpt, EstimatorRun, MfptResult, Tally};
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::section::{StepMapResult, NXI};
use crate::walker::Walker;

const TAG_KICK: u64 = 0x6b69_636b;
const TAG_KICK_PILOT: u64 = 0x6b70_696c;
const TAG_KICK_PLAIN: u64 = 0x6b70_6c6e;
/// Nominal share of the proposal of each precursor and after-kick slope.
pub const SLOPE_DEFENSIVE: f64 = 0.1;
/// Fine cells per step of the coarse scan.
pub const COARSE: u64 = 4;
/// Bounds of a cross-entropy refit's scales (std).
const FIT_SCALE: (f64, f64) = (0.5, 1.5);
/// Fewest falling evaluations a refit is made on.
const MIN_FIT: u64 = 10;

/// The proposal of one importance-sampled slope: `(1 - SLOPE_DEFENSIVE) N(mean, scale^2) +
/// SLOPE_DEFENSIVE N(0, 1)`, standardised units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlopeProposal {
    /// Mean (std).
    pub mean: f64,
    /// Scale (std, > 0).
    pub scale: f64,
}

impl SlopeProposal {
    /// The same law as a [`Tilt`] (its nominal share [`SLOPE_DEFENSIVE`]).
    pub fn tilt(&self) -> Tilt {
        Tilt {
            base: SLOPE_DEFENSIVE,
            kicks: [
                Kick {
                    weight: 1.0 - SLOPE_DEFENSIVE,
                    mean: self.mean,
                    scale: self.scale,
                },
                Kick {
                    weight: 0.0,
                    mean: 0.0,
                    scale: 1.0,
                },
            ],
        }
    }

    /// A draw and its log likelihood ratio `ln phi(u) - ln q(u)`.
    fn draw(&self, rng: &mut ChaCha8Rng) -> (f64, f64) {
        let t = self.tilt();
        let z = std_normal(rng);
        let u = t.draw_from(z, rng.random::<f64>());
        (u, t.log_ratio(u))
    }

    /// `ln phi(u) - ln q(u)`.
    pub fn ln_ratio(&self, u: f64) -> f64 {
        self.tilt().log_ratio(u)
    }
}

/// Options of [`kick_cmc`].
#[derive(Debug, Clone, PartialEq)]
pub struct KickCmcOptions {
    /// Texture (rad, > 0).
    pub sigma: f64,
    /// Final excursions (>= 2).
    pub excursions: u64,
    /// Run seed.
    pub seed: u64,
    /// Level `a` (std): a draw above it is a kick.
    pub level: f64,
    /// Largest kick scanned (std, above `level`).
    pub k_max: f64,
    /// Steps after the kick within which a scanned kick counts as falling (>= 1).
    pub horizon: u64,
    /// Width of a fine cell of the scan (std, > 0).
    pub cell: f64,
    /// How far above the first fall the fine scan goes (std, >= 0).
    pub span: f64,
    /// Share of the kick proposal on the nominal law above `level`, in (0, 1).
    pub defensive: f64,
    /// Share of the kick proposal on the blind tail ([`FallCells::tail`]; 0: none), in [0, 1 -
    /// defensive).
    pub tail_share: f64,
    /// How far below the lowest fall cell the blind tail starts (std, >= 0; not below the
    /// level).
    pub tail_depth: f64,
    /// Resolution (std) of the **edge search** (0: none): adjacent scanned kicks whose steps met
    /// the scuff rule differently ([`ScuffMark`]) or of which one fell are bisected down to this
    /// width, and the falling pieces join the cells. It finds slivers narrower than the cells
    /// whose ends differ in a mark (module docs).
    pub edge_tol: f64,
    /// A heel strike at `theta < theta_c + early_window` (rad, > 0) counts as early in a
    /// [`ScuffMark`].
    pub early_window: f64,
    /// Lipschitz bound (m of a scuff margin per rad of kick, >= 0; 0: none) under which the
    /// edge search also bisects neighbouring kicks whose marks agree but one of whose margins
    /// at some step (the swing toe's height at `theta_c`, or its first trough past `theta_c`:
    /// [`crate::walker::WalkerState::clearance_trough`]), `m_a` and `m_b`, satisfy `|m_a| +
    /// |m_b| < L sigma dk`: a sliver inside (the margin crossing zero and back) is possible
    /// only then.
    pub clearance_lipschitz: f64,
    /// Proposals of the precursor slopes, oldest first.
    pub pre: Vec<SlopeProposal>,
    /// Proposals of the slopes right after the kick.
    pub after: Vec<SlopeProposal>,
    /// Cross-entropy pilot rounds refitting `pre` and `after` before the final sample.
    pub pilot_rounds: u64,
    /// Excursions per pilot round.
    pub pilot: u64,
    /// Step cap per excursion (>= 1).
    pub max_excursion_steps: u64,
    /// A return needs a previous exit from the kernel.
    pub require_exit: bool,
    /// Start states of the excursions ([`mfpt_kick`] builds the pool with them).
    pub entrance: EntranceOptions,
    /// Plain excursions (every slope nominal) for `n_l` (>= 2).
    pub n_l_excursions: u64,
}

/// Plain excursions for `n_l` of [`KickCmcOptions::model_b`].
pub const DEFAULT_N_L_EXCURSIONS: u64 = 4000;
/// Final excursions of [`KickCmcOptions::model_b`].
pub const DEFAULT_EXCURSIONS: u64 = 800;
/// Level (rad) of [`KickCmcOptions::model_b`]: half Model B's flat-ground fall threshold at the
/// limit cycle ([`super::threshold`]).
pub const DEFAULT_LEVEL_RAD: f64 = 0.033;
/// Fine-cell width (std) of [`KickCmcOptions::model_b`].
pub const DEFAULT_CELL: f64 = 0.1;
/// Edge-search resolution (std) of [`KickCmcOptions::model_b`].
pub const DEFAULT_EDGE_TOL: f64 = 0.002;
/// Blind-tail share and depth (std) of [`KickCmcOptions::model_b`].
pub const DEFAULT_TAIL: (f64, f64) = (0.2, 1.5);
/// Early-strike window (rad) of [`KickCmcOptions::model_b`]: with the contract's `theta_c` of
/// 0.1 rad, a strike below 0.2 rad (the limit cycle's is at 0.507).
pub const DEFAULT_EARLY_WINDOW: f64 = 0.1;
/// Lipschitz bound (m of a scuff margin per rad of kick) of [`KickCmcOptions::model_b`]: about
/// three times the 0.63 m/rad measured for the toe's height at `theta_c` across the sliver of
/// docs/MODEL.md section 9, six times the 0.34 m/rad of its trough above the sliver (an
/// assumption, not a proven bound; `outside_share` reports what it misses).
pub const DEFAULT_CLEARANCE_LIPSCHITZ: f64 = 2.0;

impl KickCmcOptions {
    /// The options measured on Model B (docs/MODEL.md section 9) at texture `sigma` (rad): level
    /// [`DEFAULT_LEVEL_RAD`], cells of [`DEFAULT_CELL`] with the edge search at
    /// [`DEFAULT_EDGE_TOL`] and the blind tail [`DEFAULT_TAIL`], falls counted within 4 steps of
    /// the kick, the precursor and after-kick proposals started on the fall path of section 9
    /// (-0.35, -1.55, -1.58 std before the kick, -1.2 and +2.2 after it at sigma 0.0075, in
    /// radians as `0.0075 / sigma` std) and refitted in two pilot rounds of 400 excursions.
    pub fn model_b(sigma: f64, seed: u64) -> Self {
        let s = 0.0075 / sigma;
        let prop = |m: f64, scale: f64| SlopeProposal { mean: m * s, scale };
        KickCmcOptions {
            sigma,
            excursions: DEFAULT_EXCURSIONS,
            seed,
            level: DEFAULT_LEVEL_RAD / sigma,
            k_max: 14.0,
            horizon: 4,
            cell: DEFAULT_CELL,
            span: 1.2,
            defensive: 0.1,
            tail_share: DEFAULT_TAIL.0,
            tail_depth: DEFAULT_TAIL.1,
            edge_tol: DEFAULT_EDGE_TOL,
            early_window: DEFAULT_EARLY_WINDOW,
            clearance_lipschitz: DEFAULT_CLEARANCE_LIPSCHITZ,
            pre: vec![prop(-0.35, 1.0), prop(-1.55, 1.0), prop(-1.58, 1.1)],
            after: vec![prop(-1.2, 0.8), prop(2.2, 0.8)],
            pilot_rounds: 2,
            pilot: 400,
            max_excursion_steps: 100_000,
            require_exit: true,
            entrance: EntranceOptions::default(),
            n_l_excursions: DEFAULT_N_L_EXCURSIONS,
        }
    }

    /// Whether the options are usable.
    pub fn check(&self) -> Result<()> {
        let bad = |name: &str, what: &str| Err(HeadstabError::arg(name, what.to_string()));
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return bad("sigma", "must be finite and > 0");
        }
        if self.excursions < 2 {
            return bad("excursions", "must be >= 2");
        }
        if self.n_l_excursions < 2 {
            return bad("n_l_excursions", "must be >= 2");
        }
        if !(self.level.is_finite() && self.k_max.is_finite() && self.k_max > self.level) {
            return bad("k_max", "must be finite and above level");
        }
        if self.horizon < 1 || self.max_excursion_steps < 1 {
            return bad("horizon", "horizon and max_excursion_steps must be >= 1");
        }
        if !(self.cell.is_finite() && self.cell > 0.0 && self.span.is_finite() && self.span >= 0.0)
        {
            return bad("cell", "cell must be finite and > 0, span finite and >= 0");
        }
        if !(self.defensive > 0.0 && self.defensive < 1.0) {
            return bad("defensive", "must be in (0, 1)");
        }
        if !(self.tail_share >= 0.0
            && self.tail_share < 1.0 - self.defensive
            && self.tail_depth.is_finite()
            && self.tail_depth >= 0.0)
        {
            return bad(
                "tail_share",
                "tail_share must be in [0, 1 - defensive), tail_depth finite and >= 0",
            );
        }
        if !(self.edge_tol.is_finite() && self.edge_tol >= 0.0) {
            return bad("edge_tol", "must be finite and >= 0");
        }
        if !(self.early_window.is_finite() && self.early_window > 0.0) {
            return bad("early_window", "must be finite and > 0");
        }
        if !(self.clearance_lipschitz.is_finite() && self.clearance_lipschitz >= 0.0) {
            return bad("clearance_lipschitz", "must be finite and >= 0");
        }
        let ok = |p: &SlopeProposal| p.mean.is_finite() && p.scale.is_finite() && p.scale > 0.0;
        if !self.pre.iter().chain(&self.after).all(ok) {
            return bad("pre", "slope proposals need finite means and scales > 0");
        }
        if self.pilot_rounds > 0 && self.pilot < 2 {
            return bad("pilot", "must be >= 2 when pilot rounds run");
        }
        Ok(())
    }
}

/// The kick's fall cells from one scan: disjoint intervals `[lo, hi)` of the kick (std, `hi`
/// infinite for the tail), in order, with their nominal masses `Q(lo) - Q(hi)`; optionally a
/// **blind tail** `k > tail_lo` beside them, which reaches slivers narrower than the cells
/// (module docs) at a weight bounded by `Q(tail_lo) / tail_share`.
#[derive(Debug, Clone, PartialEq)]
pub struct FallCells {
    /// The intervals.
    pub cells: Vec<(f64, f64)>,
    ln_mass: Vec<f64>,
    ln_total: f64,
    /// The blind tail: its lower end (std) and its share of the proposal.
    pub tail: Option<(f64, f64)>,
}

impl FallCells {
    /// Cells from their intervals (disjoint, in order), without a blind tail.
    pub fn new(cells: Vec<(f64, f64)>) -> Self {
        let ln_mass: Vec<f64> = cells
            .iter()
            .map(|&(lo, hi)| {
                let lq = ln_normal_sf(lo);
                if hi.is_infinite() {
                    lq
                } else {
                    lq + (-(ln_normal_sf(hi) - lq).exp()).ln_1p()
                }
            })
            .collect();
        let ln_total = ln_mass
            .iter()
            .fold(f64::NEG_INFINITY, |a, m| log_add(a, *m));
        FallCells {
            cells,
            ln_mass,
            ln_total,
            tail: None,
        }
    }

    /// These cells with a blind tail `k > lo` of share `share` (ignored without cells).
    pub fn with_tail(mut self, lo: f64, share: f64) -> Self {
        if !self.cells.is_empty() && share > 0.0 {
            self.tail = Some((lo, share));
        }
        self
    }

    /// `ln` of the nominal mass of all cells.
    /// Whether the kick `k` (std) lies in a cell.
    pub fn contains(&self, k: f64) -> bool {
        self.cells.iter().any(|&(lo, hi)| k >= lo && k < hi)
    }

    pub fn ln_total(&self) -> f64 {
        self.ln_total
    }

    /// A kick from `defensive phi | k > level + tail_share phi | k > tail_lo + (the rest) phi |
    /// cells` (only the first without cells).
    pub fn draw(&self, rng: &mut ChaCha8Rng, defensive: f64, level: f64) -> f64 {
        let mut u01 = || rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u = u01();
        if self.cells.is_empty() || u < defensive {
            return upper_tail_draw(level, u01());
        }
        if let Some((lo, share)) = self.tail {
            if u < defensive + share {
                return upper_tail_draw(lo, u01());
            }
        }
        let mut v = u01();
        let mut pick = self.cells.len() - 1;
        for (c, m) in self.ln_mass.iter().enumerate() {
            let share = (m - self.ln_total).exp();
            if v < share {
                pick = c;
                break;
            }
            v -= share;
        }
        let (lo, hi) = self.cells[pick];
        if hi.is_infinite() {
            return upper_tail_draw(lo, u01());
        }
        // Q(k) uniform on (Q(hi), Q(lo))
        let r = (ln_normal_sf(hi) - ln_normal_sf(lo)).exp();
        upper_tail_draw(lo, r + u01() * (1.0 - r)).clamp(lo, hi)
    }

    /// `ln phi(k) - ln q(k)` of that proposal for a kick `k > level`.
    pub fn ln_ratio(&self, k: f64, defensive: f64, level: f64) -> f64 {
        let ln_q_level = ln_normal_sf(level);
        if self.cells.is_empty() {
            return ln_q_level;
        }
        let tail_share = self.tail.map_or(0.0, |t| t.1);
        let inside = self.contains(k);
        let mut ln_q = defensive.ln() - ln_q_level;
        if inside {
            ln_q = log_add(ln_q, (1.0 - defensive - tail_share).ln() - self.ln_total);
        }
        if let Some((lo, share)) = self.tail {
            if k > lo {
                ln_q = log_add(ln_q, share.ln() - ln_normal_sf(lo));
            }
        }
        -ln_q
    }
}

/// Result of [`kick_cmc`].
#[derive(Debug, Clone, PartialEq)]
pub struct KickCmcRun {
    /// Estimated per-excursion fall probability.
    pub p_f: f64,
    /// Its standard error (clustered on start states).
    pub se: f64,
    /// Mean steps of the plain excursions that returned (`n_l`: every slope nominal,
    /// [`KickCmcOptions::n_l_excursions`] of them from the same pool).
    pub n_l: f64,
    /// Mean steps of the base paths that returned (their draws truncated at the level, which
    /// shortens them: a check on `n_l`, not used).
    pub n_l_truncated: f64,
    /// Score-weighted mean steps of the falls (`n_f`).
    pub n_f: f64,
    /// `MFPT = r n_l + n_f`, `r = (1 - p_f) / p_f`.
    pub mfpt: f64,
    /// Effective number of scores `(sum y)^2 / sum y^2`.
    pub ess: f64,
    /// Pareto tail index of the positive scores.
    pub pareto_k: f64,
    /// Positive scores.
    pub positive: u64,
    /// Kick evaluations of the final sample.
    pub evaluations: u64,
    /// Step-map calls of the final sample.
    pub step_maps: u64,
    /// The proposals the final sample drew from (after the pilot's refits).
    pub pre: Vec<SlopeProposal>,
    /// See [`KickCmcRun::pre`].
    pub after: Vec<SlopeProposal>,
    /// The per-excursion scores.
    pub scores: Vec<f64>,
    /// The per-excursion score-weighted fall lengths (their sum over the scores' is `n_f`).
    pub fall_lengths: Vec<f64>,
    /// Standard error of `n_l`.
    pub se_n_l: f64,
    /// Plain excursions that returned (of [`KickCmcOptions::n_l_excursions`]).
    pub returns: u64,
    /// Excursions stopped by the step cap.
    pub censored: u64,
    /// Falls of the final sample's honest runs and base paths, by reason
    /// ([`FallReason::ALL`] order; counts, not weights).
    pub fall_reasons: [u64; 4],
    /// Step-map calls of the pilot rounds.
    pub pilot_step_maps: u64,
    /// The share of `p_f` carried by kicks outside the scans' cells (falls the scans did not
    /// find, reached by the defensive share or the blind tail).
    pub outside_share: f64,
}

/// How one step met the scuff rule (MODEL.md section 5), the signature the edge search compares
/// between kicks: a fall sliver begins where one of these changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScuffMark {
    /// The swing toe was above the ground when `theta` passed `theta_c` (`None`: it never did).
    pub toe_above_at_clearance: Option<bool>,
    /// The step ended in a heel strike at `theta` below the early window's end.
    pub early_strike: bool,
}

impl ScuffMark {
    /// The mark of a step that ended with `res` at the section state `next`, a heel strike at
    /// `theta < early_theta` (rad) counting as early.
    pub fn of(res: &StepMapResult, next: &[f64; NXI], early_theta: f64) -> Self {
        ScuffMark {
            toe_above_at_clearance: res.clearance_height.map(|h| h > 0.0),
            early_strike: res.fall.is_none() && next[0] < early_theta,
        }
    }
}

/// A scanned kick: whether its walk fell and the marks of its steps.
#[derive(Debug, Clone, PartialEq)]
struct Probe {
    fell: bool,
    marks: Vec<ScuffMark>,
    /// Each step's margins (m) of the scuff rule: the swing toe's height at `theta_c`, and its
    /// first trough past it ([`Margins`]).
    margins: Vec<Margins>,
}

/// A step's two margins (m) of the scuff rule: the swing toe's height when `theta` passes
/// `theta_c` ([`crate::walker::WalkerState::clearance_height`]; crossing zero changes whether
/// the toe is above the ground there), and its first trough past `theta_c`
/// ([`crate::walker::WalkerState::clearance_trough`]; reaching zero is a heel strike there).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Margins {
    at_clearance: Option<f64>,
    trough: Option<f64>,
}

impl Margins {
    fn of(res: &StepMapResult) -> Self {
        Margins {
            at_clearance: res.clearance_height,
            trough: res.clearance_trough,
        }
    }
}

impl Probe {
    /// Whether two walks differ in their fall or in a mark before their first difference.
    fn differs(&self, other: &Probe) -> bool {
        self.fell != other.fell || self.marks.iter().zip(&other.marks).any(|(a, b)| a != b)
    }

    /// Whether, at a step both walks reach with equal marks, one of its margins ([`Margins`]:
    /// the toe's height at `theta_c`, or its first trough past it) is so close to the ground at
    /// both kicks that a margin changing by at most `bound` (m) between them could have crossed
    /// zero and come back: `|m_a| + |m_b| < bound`.
    fn may_hide(&self, other: &Probe, bound: f64) -> bool {
        let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => a.abs() + b.abs() < bound,
            _ => false,
        };
        let steps = self.marks.iter().zip(&other.marks);
        let margins = self.margins.iter().zip(&other.margins);
        for ((ma, mb), (ha, hb)) in steps.zip(margins) {
            if ma != mb {
                return false;
            }
            if close(ha.at_clearance, hb.at_clearance) || close(ha.trough, hb.trough) {
                return true;
            }
        }
        false
    }
}

/// Bisect `[a, b]` (scanned kicks whose walks differ) down to pieces no wider than `tol`,
/// recursing into every half whose ends differ, or `may_hide` a sliver by the Lipschitz bound
/// `lipschitz` (m of toe height per std of kick; 0: not used); the pieces with a falling end,
/// and halves whose ends fell alike, go to `out`.
fn bisect_edges(
    a: &(f64, Probe),
    b: &(f64, Probe),
    tol: f64,
    lipschitz: f64,
    probe: &mut impl FnMut(f64) -> Result<Probe>,
    out: &mut Vec<(f64, f64)>,
) -> Result<()> {
    let mut stack = vec![(a.clone(), b.clone())];
    while let Some((l, r)) = stack.pop() {
        if r.0 - l.0 <= tol {
            if l.1.fell || r.1.fell {
                out.push((l.0, r.0));
            }
            continue;
        }
        let m = 0.5 * (l.0 + r.0);
        let mid = (m, probe(m)?);
        for (u, v) in [(l, mid.clone()), (mid, r)] {
            if needs_search(&u, &v, lipschitz) {
                stack.push((u, v));
            } else if u.1.fell && v.1.fell {
                out.push((u.0, v.0));
            }
        }
    }
    Ok(())
}

/// Whether the edge search must look between two scanned kicks: their walks differ, or (with a
/// Lipschitz bound `lipschitz` > 0, m per std) a sliver may hide between them.
fn needs_search(a: &(f64, Probe), b: &(f64, Probe), lipschitz: f64) -> bool {
    a.1.differs(&b.1) || (lipschitz > 0.0 && a.1.may_hide(&b.1, lipschitz * (b.0 - a.0)))
}

/// The union of two sets of intervals as disjoint intervals in order.
fn merge_cells(a: Vec<(f64, f64)>, b: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let mut all: Vec<(f64, f64)> = a.into_iter().chain(b).collect();
    all.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(all.len());
    for c in all {
        match out.last_mut() {
            Some(last) if c.0 <= last.1 => last.1 = last.1.max(c.1),
            _ => out.push(c),
        }
    }
    out
}

fn reason_index(why: FallReason) -> usize {
    FallReason::ALL
        .iter()
        .position(|r| *r == why)
        .expect("every reason is listed")
}

fn std_normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

enum End {
    /// The walker fell at this many draws, for this reason.
    Fall(u64, FallReason),
    /// Back in the kernel after this many draws.
    Return(u64),
    Censored,
}

/// One excursion's score, its fall-weighted draw sums and counters.
struct ExScore {
    y: f64,
    y_len: f64,
    /// The part of `y` from kicks outside the scan's cells (drawn by the defensive share or the
    /// blind tail: falls the scan did not find).
    y_outside: f64,
    returned: Option<u64>,
    /// The base path reached the step cap.
    capped: bool,
    /// The evaluations' and base path's falls by reason ([`FallReason::ALL`] order).
    reasons: [u64; 4],
    evaluations: u64,
    maps: u64,
    fit_w: f64,
    fit_n: u64,
    fit_sum: Vec<f64>,
    fit_sq: Vec<f64>,
}

struct Ctx<'a> {
    walker: &'a Walker,
    kernel: &'a Kernel,
    o: &'a KickCmcOptions,
    pre: &'a [SlopeProposal],
    after: &'a [SlopeProposal],
}

/// One step of an excursion.
enum Step {
    Fell(FallReason),
    Returned,
    /// The next pre-impact state and whether the excursion has left the kernel.
    Moved([f64; NXI], bool),
}

impl Ctx<'_> {
    /// One step from `x` onto a slope of `e` std (`left`: the excursion has left the kernel).
    fn advance(&self, x: &[f64; NXI], left: bool, e: f64, maps: &mut u64) -> Result<Step> {
        Ok(self.advance_marked(x, left, e, maps)?.0)
    }

    /// [`Ctx::advance`] with the step's [`ScuffMark`] and [`Margins`].
    fn advance_marked(
        &self,
        x: &[f64; NXI],
        left: bool,
        e: f64,
        maps: &mut u64,
    ) -> Result<(Step, ScuffMark, Margins)> {
        let (res, next) = self.walker.step_map(x, self.o.sigma * e)?;
        *maps += 1;
        let theta_c = self.walker.params().theta_c;
        let mark = ScuffMark::of(&res, &next, theta_c + self.o.early_window);
        let h = Margins::of(&res);
        if let Some(f) = res.fall {
            return Ok((Step::Fell(f.reason), mark, h));
        }
        let d = self.kernel.distance(&next);
        if d < self.kernel.d0 && (left || !self.o.require_exit) {
            return Ok((Step::Returned, mark, h));
        }
        Ok((Step::Moved(next, left || d >= self.kernel.d0), mark, h))
    }

    /// The deterministic walk of a scan from `x` on the slopes `draws` (then flat ground) to the
    /// end of the excursion or `limit` draws: whether it fell and its steps' marks.
    #[allow(clippy::too_many_arguments)]
    fn probe(
        &self,
        x: &[f64; NXI],
        mut left: bool,
        mut t: u64,
        draws: &[f64],
        limit: u64,
        maps: &mut u64,
    ) -> Result<Probe> {
        let mut x = *x;
        let mut marks = Vec::with_capacity(draws.len());
        let mut margins = Vec::with_capacity(draws.len());
        for &e in draws.iter().chain(std::iter::repeat(&0.0)) {
            if t >= limit {
                break;
            }
            t += 1;
            let (step, mark, margin) = self.advance_marked(&x, left, e, maps)?;
            marks.push(mark);
            margins.push(margin);
            match step {
                Step::Fell(_) => {
                    return Ok(Probe {
                        fell: true,
                        marks,
                        margins,
                    })
                }
                Step::Returned => break,
                Step::Moved(next, l) => (x, left) = (next, l),
            }
        }
        Ok(Probe {
            fell: false,
            marks,
            margins,
        })
    }

    /// Walk from `x` (pre-impact; `left`: the excursion has left the kernel; `t` draws made)
    /// on the slopes `draws`, then `more()`, until the excursion ends or `limit` draws.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        x: &[f64; NXI],
        mut left: bool,
        mut t: u64,
        draws: &[f64],
        mut more: impl FnMut() -> f64,
        limit: u64,
        maps: &mut u64,
    ) -> Result<End> {
        let mut x = *x;
        let mut j = 0usize;
        loop {
            if t >= limit {
                return Ok(End::Censored);
            }
            let e = if j < draws.len() { draws[j] } else { more() };
            j += 1;
            t += 1;
            match self.advance(&x, left, e, maps)? {
                Step::Fell(why) => return Ok(End::Fall(t - 1, why)),
                Step::Returned => return Ok(End::Return(t)),
                Step::Moved(next, l) => (x, left) = (next, l),
            }
        }
    }

    /// The fall cells of the kick from `x` with the slopes `draws[1..]` after it.
    fn scan(
        &self,
        x: &[f64; NXI],
        left: bool,
        t: u64,
        draws: &mut [f64],
        maps: &mut u64,
    ) -> Result<FallCells> {
        let o = self.o;
        let limit = (t + draws.len() as u64).min(o.max_excursion_steps);
        let mut seen: Vec<(f64, Probe)> = Vec::new();
        let mut probe_at = |k: f64, maps: &mut u64, seen: &mut Vec<(f64, Probe)>| -> Result<bool> {
            draws[0] = k;
            let pr = self.probe(x, left, t, draws, limit, maps)?;
            let fell = pr.fell;
            if o.edge_tol > 0.0 {
                seen.push((k, pr));
            }
            Ok(fell)
        };
        let hc = o.cell * COARSE as f64;
        let mut first = None;
        let mut g = o.level;
        while g <= o.k_max {
            if probe_at(g, maps, &mut seen)? {
                first = Some(g);
                break;
            }
            g += hc;
        }
        let mut cells: Vec<(f64, f64)> = Vec::new();
        if let Some(fc) = first {
            let mut g = (fc - hc).max(o.level);
            let mut prev = g == fc || probe_at(g, maps, &mut seen)?;
            let stop = (fc + o.span).min(o.k_max);
            while g < stop {
                let g2 = g + o.cell;
                let f2 = probe_at(g2, maps, &mut seen)?;
                if prev || f2 {
                    match cells.last_mut() {
                        Some(c) if c.1 == g => c.1 = g2,
                        _ => cells.push((g, g2)),
                    }
                }
                prev = f2;
                g = g2;
            }
            match cells.last_mut() {
                Some(c) if c.1 == g => c.1 = f64::INFINITY,
                _ => cells.push((g, f64::INFINITY)),
            }
        }
        if o.edge_tol > 0.0 {
            seen.sort_by(|a, b| a.0.total_cmp(&b.0));
            seen.dedup_by(|a, b| a.0 == b.0);
            let mut probe = |k: f64, maps: &mut u64| -> Result<Probe> {
                draws[0] = k;
                self.probe(x, left, t, draws, limit, maps)
            };
            let lipschitz = o.clearance_lipschitz * o.sigma;
            let mut found = Vec::new();
            for pair in seen.windows(2) {
                let (a, b) = (&pair[0], &pair[1]);
                if needs_search(a, b, lipschitz) {
                    let mut pr = |k| probe(k, maps);
                    bisect_edges(a, b, o.edge_tol, lipschitz, &mut pr, &mut found)?;
                }
            }
            cells = merge_cells(cells, found);
        }
        let lowest = cells.first().map_or(o.level, |c| c.0);
        Ok(FallCells::new(cells).with_tail((lowest - o.tail_depth).max(o.level), o.tail_share))
    }

    /// A kick evaluation from the base path's state `x` (`t` draws made, log weight `ln_w`)
    /// with the last `n_pre` precursors (module docs).
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &self,
        x: &[f64; NXI],
        left: bool,
        t: u64,
        ln_w: f64,
        n_pre: usize,
        rng: &mut ChaCha8Rng,
        out: &mut ExScore,
    ) -> Result<()> {
        let o = self.o;
        out.evaluations += 1;
        let np = self.pre.len();
        let mut pre = vec![0.0; np];
        let (mut x, mut left, mut t) = (*x, left, t);
        let mut ln_p = 0.0;
        for j in np - n_pre..np {
            let (p, lr) = self.pre[j].draw(rng);
            if p > o.level || t >= o.max_excursion_steps {
                return Ok(());
            }
            ln_p += lr;
            pre[j] = p;
            t += 1;
            match self.advance(&x, left, p, &mut out.maps)? {
                Step::Moved(next, l) => (x, left) = (next, l),
                // a fall or a return before the kick: not this evaluation's event
                _ => return Ok(()),
            }
        }
        let h = o.horizon as usize + 1;
        let mut draws = Vec::with_capacity(h.max(self.after.len() + 1));
        draws.push(0.0);
        let mut ln_u = 0.0;
        for a in self.after {
            let (u, lr) = a.draw(rng);
            ln_u += lr;
            draws.push(u);
        }
        while draws.len() < h {
            draws.push(std_normal(rng));
        }
        let cont_seed: u64 = rng.random();
        let cells = self.scan(&x, left, t, &mut draws[..h], &mut out.maps)?;
        let k = cells.draw(rng, o.defensive, o.level);
        let ln_k = cells.ln_ratio(k, o.defensive, o.level);
        draws[0] = k;
        let mut cont: ChaCha8Rng = rand::SeedableRng::seed_from_u64(cont_seed);
        let end = self.run(
            &x,
            left,
            t,
            &draws,
            move || std_normal(&mut cont),
            o.max_excursion_steps,
            &mut out.maps,
        )?;
        if let End::Fall(len, why) = end {
            out.reasons[reason_index(why)] += 1;
            let s = (ln_w + ln_p + ln_k + ln_u).exp();
            out.y += s;
            out.y_len += s * len as f64;
            if !cells.contains(k) {
                out.y_outside += s;
            }
            if n_pre == np {
                out.fit_w += s;
                out.fit_n += 1;
                let all = pre.iter().chain(&draws[1..=self.after.len()]);
                for (j, v) in all.enumerate() {
                    out.fit_sum[j] += s * v;
                    out.fit_sq[j] += s * v * v;
                }
            }
        }
        Ok(())
    }

    fn excursion(&self, start: &[f64; NXI], stream: Stream) -> Result<ExScore> {
        let o = self.o;
        let mut rng = stream.rng();
        let ln_keep = (-normal_sf(o.level)).ln_1p();
        let (mut x, mut t, mut ln_w) = (*start, 0u64, 0.0f64);
        let mut left = self.kernel.distance(start) >= self.kernel.d0;
        let nfit = self.pre.len() + self.after.len();
        let mut out = ExScore {
            y: 0.0,
            y_len: 0.0,
            y_outside: 0.0,
            returned: None,
            capped: true,
            reasons: [0; 4],
            evaluations: 0,
            maps: 0,
            fit_w: 0.0,
            fit_n: 0,
            fit_sum: vec![0.0; nfit],
            fit_sq: vec![0.0; nfit],
        };
        let np = self.pre.len();
        while t < o.max_excursion_steps {
            let lo = if t == 0 { 0 } else { np };
            for n_pre in lo..=np {
                self.evaluate(&x, left, t, ln_w, n_pre, &mut rng, &mut out)?;
            }
            // the base path's next draw: N(0, 1) truncated to e <= a
            let e = loop {
                let e = std_normal(&mut rng);
                if e <= o.level {
                    break e;
                }
            };
            ln_w += ln_keep;
            t += 1;
            match self.advance(&x, left, e, &mut out.maps)? {
                Step::Fell(why) => {
                    out.capped = false;
                    out.reasons[reason_index(why)] += 1;
                    out.y += ln_w.exp();
                    out.y_len += ln_w.exp() * (t - 1) as f64;
                    break;
                }
                Step::Returned => {
                    out.capped = false;
                    out.returned = Some(t);
                    break;
                }
                Step::Moved(next, l) => (x, left) = (next, l),
            }
        }
        crate::cancel::tick();
        Ok(out)
    }

    /// The lengths of the returning ones among [`KickCmcOptions::n_l_excursions`] plain
    /// excursions (every slope nominal) from the pool, excursion `i` from entry `i mod states`
    /// on stream `(seed, TAG_KICK_PLAIN, i)`.
    fn plain_returns(&self, pool: &EntrancePool) -> Result<Vec<u64>> {
        let o = self.o;
        crate::cancel::check()?;
        let ends: Vec<Option<u64>> = (0..o.n_l_excursions)
            .into_par_iter()
            .map(|i| -> Result<Option<u64>> {
                let start = pool.start(i);
                let mut rng = Stream::derive(o.seed, &[TAG_KICK_PLAIN, i]).rng();
                let left = self.kernel.distance(start) >= self.kernel.d0;
                let mut maps = 0;
                let end = self.run(
                    start,
                    left,
                    0,
                    &[],
                    || std_normal(&mut rng),
                    o.max_excursion_steps,
                    &mut maps,
                )?;
                Ok(match end {
                    End::Return(len) => Some(len),
                    _ => None,
                })
            })
            .collect::<Result<_>>()?;
        Ok(ends.into_iter().flatten().collect())
    }

    fn sample(
        &self,
        pool: &EntrancePool,
        n: u64,
        stream: impl Fn(u64) -> Stream + Sync,
    ) -> Result<Vec<ExScore>> {
        crate::cancel::check()?;
        (0..n)
            .into_par_iter()
            .map(|i| self.excursion(pool.start(i), stream(i)))
            .collect()
    }
}

/// One step of [`kick_steps`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KickStep {
    /// Duration of the single support (s).
    pub period: f64,
    /// Inter-leg angle `theta` (rad) at the heel strike that ends it (at the fall for a fall).
    pub theta: f64,
    /// Whether the walker fell during it.
    pub fell: bool,
    /// The swing toe's height (m) when `theta` passed `theta_c`
    /// ([`crate::walker::WalkerState::clearance_height`]).
    pub clearance_height: Option<f64>,
    /// The swing toe's first trough past `theta_c` (m;
    /// [`crate::walker::WalkerState::clearance_trough`]).
    pub clearance_trough: Option<f64>,
}

/// The steps from the pre-impact state `x` onto a kick of `kick` std and then the slopes
/// `after` (std) at texture `sigma` (rad), until a fall or the slopes run out: how the walker
/// meets a fall sliver (module docs; `cargo run --release --example kick_cmc -- profile`). A
/// sliver shows as a step far shorter than its neighbours' ending at `theta` just above
/// `theta_c`.
pub fn kick_steps(
    walker: &Walker,
    sigma: f64,
    x: &[f64; NXI],
    kick: f64,
    after: &[f64],
) -> Result<Vec<KickStep>> {
    let mut out = Vec::with_capacity(after.len() + 1);
    let mut x = *x;
    for e in std::iter::once(&kick).chain(after) {
        let (res, next) = walker.step_map(&x, sigma * e)?;
        let fell = res.fall.is_some();
        out.push(KickStep {
            period: res.period,
            theta: next[0],
            fell,
            clearance_height: res.clearance_height,
            clearance_trough: res.clearance_trough,
        });
        if fell {
            break;
        }
        x = next;
    }
    Ok(out)
}

/// The score-weighted means and stds of the precursor and after-kick draws of the falling
/// evaluations (the cross-entropy projection), scales clamped to [`FIT_SCALE`]; `None` with
/// fewer than [`MIN_FIT`] of them.
fn refit(scores: &[ExScore], n: usize) -> Option<Vec<SlopeProposal>> {
    let w: f64 = scores.iter().map(|s| s.fit_w).sum();
    let count: u64 = scores.iter().map(|s| s.fit_n).sum();
    if count < MIN_FIT || !(w > 0.0 && w.is_finite()) {
        return None;
    }
    Some(
        (0..n)
            .map(|j| {
                let m = scores.iter().map(|s| s.fit_sum[j]).sum::<f64>() / w;
                let q = scores.iter().map(|s| s.fit_sq[j]).sum::<f64>() / w;
                SlopeProposal {
                    mean: m,
                    scale: (q - m * m).max(0.0).sqrt().clamp(FIT_SCALE.0, FIT_SCALE.1),
                }
            })
            .collect(),
    )
}

/// The per-excursion fall probability by conditional Monte Carlo over the kick (module docs),
/// and the MFPT it gives. Deterministic in `o.seed` whatever the thread count.
pub fn kick_cmc(
    walker: &Walker,
    kernel: &Kernel,
    pool: &EntrancePool,
    o: &KickCmcOptions,
) -> Result<KickCmcRun> {
    o.check()?;
    let (mut pre, mut after) = (o.pre.clone(), o.after.clone());
    let mut pilot_maps = 0u64;
    for r in 0..o.pilot_rounds {
        let cx = Ctx {
            walker,
            kernel,
            o,
            pre: &pre,
            after: &after,
        };
        let s = cx.sample(pool, o.pilot, |i| {
            Stream::derive(o.seed, &[TAG_KICK_PILOT, r, i])
        })?;
        pilot_maps += s.iter().map(|x| x.maps).sum::<u64>();
        if let Some(fit) = refit(&s, pre.len() + after.len()) {
            let (p, a) = fit.split_at(pre.len());
            (pre, after) = (p.to_vec(), a.to_vec());
        }
    }
    let cx = Ctx {
        walker,
        kernel,
        o,
        pre: &pre,
        after: &after,
    };
    let scores = cx.sample(pool, o.excursions, |i| {
        Stream::derive(o.seed, &[TAG_KICK, i])
    })?;
    let y: Vec<f64> = scores.iter().map(|s| s.y).collect();
    let n = y.len() as f64;
    let s1: f64 = y.iter().sum();
    let s2: f64 = y.iter().map(|v| v * v).sum();
    let p_f = s1 / n;
    let positive: Vec<f64> = y.iter().copied().filter(|v| *v > 0.0).collect();
    let rets: Vec<u64> = scores.iter().filter_map(|s| s.returned).collect();
    let n_l_truncated = rets.iter().sum::<u64>() as f64 / rets.len().max(1) as f64;
    let plain = cx.plain_returns(pool)?;
    let lengths: Vec<f64> = plain.iter().map(|&l| l as f64).collect();
    let (n_l, var_l) = mean_var(&lengths);
    let mut fall_reasons = [0u64; 4];
    for sc in &scores {
        for (a, b) in fall_reasons.iter_mut().zip(sc.reasons) {
            *a += b;
        }
    }
    let n_f = scores.iter().map(|s| s.y_len).sum::<f64>() / s1;
    Ok(KickCmcRun {
        p_f,
        se: clustered_se(&y, pool.clusters(y.len())),
        n_l,
        n_f,
        mfpt: (1.0 - p_f) / p_f * n_l + n_f,
        ess: s1 * s1 / s2,
        pareto_k: pareto_k(&positive),
        positive: positive.len() as u64,
        evaluations: scores.iter().map(|s| s.evaluations).sum(),
        step_maps: scores.iter().map(|s| s.maps).sum(),
        pre,
        after,
        scores: y,
        fall_lengths: scores.iter().map(|s| s.y_len).collect(),
        n_l_truncated,
        se_n_l: (var_l / lengths.len() as f64).sqrt(),
        returns: plain.len() as u64,
        censored: scores.iter().filter(|s| s.capped).count() as u64,
        fall_reasons,
        pilot_step_maps: pilot_maps,
        outside_share: scores.iter().map(|s| s.y_outside).sum::<f64>() / s1,
    })
}

/// The MFPT of the walker `walker` (Model B with the paper PD: the proposals of
/// [`KickCmcOptions::model_b`] follow its fall path) from its limit cycle `xi_l` by renewal
/// over the kernel `kernel`, the per-excursion fall probability by [`kick_cmc`] on an entrance
/// pool built with `o.entrance`: `MFPT = r n_l + n_f` with the delta-method log-normal interval
/// of importance sampling. Diagnostics: those of [`super::importance`] where they mean the same
/// (`p_f`, `p_f_se`, `n_l`, `n_f`, `ess_falls`, `pareto_k`), and the scan's counters. Its
/// `ess_falls` and `pareto_k` are the weight diagnostics the blind tail makes informative: a
/// fall sliver the scans miss enters the sample as a heavy weight (docs/MODEL.md section 9).
/// `n_l` is that of [`KickCmcOptions::n_l_excursions`] plain excursions from the same pool.
pub fn mfpt_kick(
    walker: &Walker,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    o: &KickCmcOptions,
) -> Result<MfptResult> {
    o.check()?;
    let proc_ = WalkerProcess::new(walker, o.sigma)?;
    let run = EstimatorRun::start(
        &proc_,
        xi_l,
        o.seed,
        &[
            ("excursions", o.excursions, 2),
            ("max_excursion_steps", o.max_excursion_steps, 1),
        ],
    )?;
    let pool = EntrancePool::build(
        &proc_,
        xi_l,
        kernel,
        &o.entrance,
        o.seed,
        o.require_exit,
        o.max_excursion_steps,
    )?;
    let r = kick_cmc(walker, kernel, &pool, o)?;
    let s1: f64 = r.scores.iter().sum();
    let se_f = if s1 > 0.0 {
        let ss: f64 = r
            .scores
            .iter()
            .zip(&r.fall_lengths)
            .map(|(y, l)| (l - r.n_f * y).powi(2))
            .sum();
        ss.sqrt() / s1
    } else {
        0.0
    };
    let (estimate, ci95, ratio) =
        renewal_mfpt((r.p_f, r.se, 1.0), (r.n_l, r.se_n_l), (r.n_f, se_f));
    let diagnostics = BTreeMap::from([
        ("p_f".to_string(), r.p_f),
        ("p_f_se".into(), r.se),
        ("p_f_rel_se".into(), r.se / r.p_f),
        ("r".into(), ratio),
        ("n_l".into(), r.n_l),
        ("n_f".into(), r.n_f),
        ("n_l_se".into(), r.se_n_l),
        ("n_l_truncated".into(), r.n_l_truncated),
        ("returns".into(), r.returns as f64),
        ("ess_falls".into(), r.ess),
        ("outside_share".into(), r.outside_share),
        ("pareto_k".into(), r.pareto_k),
        ("positive_scores".into(), r.positive as f64),
        ("kick_evaluations".into(), r.evaluations as f64),
        ("step_maps".into(), (r.step_maps + r.pilot_step_maps) as f64),
        ("level_std".into(), o.level),
        ("cell".into(), o.cell),
        ("edge_tol".into(), o.edge_tol),
        ("tail_share".into(), o.tail_share),
        ("d0".into(), kernel.d0),
        ("entrance_states".into(), pool.len() as f64),
        ("entrance_generations".into(), pool.generations as f64),
    ]);
    let mut fall_reasons = empty_reasons();
    for (why, n) in FallReason::ALL.iter().zip(r.fall_reasons) {
        fall_reasons.insert(why.name().to_string(), n);
    }
    let tally = Tally {
        episodes: o.pilot_rounds * o.pilot + o.excursions + o.n_l_excursions,
        falls: r.fall_reasons.iter().sum(),
        censored: r.censored,
        total_steps: pool.steps + r.step_maps + r.pilot_step_maps,
        fall_reasons,
    };
    let notes = vec![
        format!(
            "kick: conditional Monte Carlo over the first slope above {:.2} std, {} pilot \
             rounds of {}, cells {} std, edge search {} std, blind tail {}/{} std",
            o.level, o.pilot_rounds, o.pilot, o.cell, o.edge_tol, o.tail_share, o.tail_depth
        ),
        "MFPT = r n_l + n_f; 95% CI log-normal, delta method".into(),
    ];
    Ok(run.finish("rare_kick", (estimate, ci95), tally, diagnostics, notes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The proposal of the kick is an importance sampler of the nominal law above the level:
    /// `E_q[w 1{k in B}] = Q(lo_B) - Q(hi_B)` for any interval `B`, inside the cells, outside
    /// them and across their edges, with and without a blind tail, by Monte Carlo against the
    /// closed form.
    #[test]
    fn kick_proposal_weights_recover_nominal_masses() {
        let level = 4.0;
        let plain = FallCells::new(vec![(5.0, 5.05), (5.6, 5.7), (6.3, f64::INFINITY)]);
        for cells in [plain.clone(), plain.with_tail(4.6, 0.15)] {
            masses_recovered(&cells, level);
        }
    }

    fn masses_recovered(cells: &FallCells, level: f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 400_000;
        let boxes = [
            (5.0, 5.05),
            (5.02, 5.65),
            (4.0, 5.0),
            (6.0, 6.6),
            (6.3, 40.0),
        ];
        let mut acc = [0.0f64; 5];
        let mut acc2 = [0.0f64; 5];
        for _ in 0..n {
            let k = cells.draw(&mut rng, 0.2, level);
            assert!(k > level);
            let w = cells.ln_ratio(k, 0.2, level).exp();
            for (b, (lo, hi)) in boxes.iter().enumerate() {
                if k >= *lo && k < *hi {
                    acc[b] += w;
                    acc2[b] += w * w;
                }
            }
        }
        for (b, (lo, hi)) in boxes.iter().enumerate() {
            let exact = normal_sf(*lo) - normal_sf(*hi);
            let mean = acc[b] / n as f64;
            let se = ((acc2[b] / n as f64 - mean * mean) / n as f64).sqrt();
            assert!(
                (mean - exact).abs() < 4.0 * se + 1e-3 * exact,
                "box {b}: {mean:e} +- {se:e} against {exact:e}"
            );
        }
    }

    /// The edge search finds a fall sliver far narrower than the scan's spacing when a mark
    /// changes at one of its edges, to within the tolerance, and nothing where the ends agree:
    /// a synthetic walk whose toe is above the ground at `theta_c` for kicks above 5.303 std,
    /// strikes early on `[5.303, 5.317)` and falls there and above 6.
    #[test]
    fn edge_search_brackets_a_narrow_sliver() {
        let probe = |k: f64| -> Result<Probe> {
            let early = (5.303..5.317).contains(&k);
            let mark = ScuffMark {
                toe_above_at_clearance: Some(k > 5.303),
                early_strike: early,
            };
            Ok(Probe {
                fell: early || k >= 6.0,
                marks: vec![ScuffMark::default(), mark],
                margins: vec![
                    Margins::default(),
                    Margins {
                        at_clearance: Some(k - 5.303),
                        trough: None,
                    },
                ],
            })
        };
        let tol = 1e-3;
        let (a, b) = ((5.2, probe(5.2).unwrap()), (5.6, probe(5.6).unwrap()));
        assert!(a.1.differs(&b.1));
        let mut found = Vec::new();
        let mut calls = 0;
        let mut counted = |k: f64| {
            calls += 1;
            probe(k)
        };
        bisect_edges(&a, &b, tol, 0.0, &mut counted, &mut found).unwrap();
        let cells = merge_cells(vec![(6.0, f64::INFINITY)], found);
        assert_eq!(cells.len(), 2, "{cells:?}");
        let (lo, hi) = cells[0];
        assert!(lo <= 5.303 && lo > 5.303 - tol, "{cells:?}");
        assert!(hi >= 5.317 && hi < 5.317 + tol, "{cells:?}");
        assert_eq!(cells[1], (6.0, f64::INFINITY));
        // two edges, each found in about log2(0.4 / tol) halvings
        assert!(calls <= 24, "{calls} probes");
        // ends that agree are not searched
        let (c, d) = ((5.4, probe(5.4).unwrap()), (5.6, probe(5.6).unwrap()));
        assert!(!c.1.differs(&d.1));
        assert!(!needs_search(&c, &d, 0.0));
    }

    /// The Lipschitz rule: a sliver whose two ends carry the same marks (the toe's height at
    /// `theta_c` rising through zero and falling back inside one interval, `h(k) = 0.004 -
    /// |k - 5.3|` m, above the ground on `(5.296, 5.304)`, striking early on `[5.296, 5.300)`)
    /// is invisible to the marks and found under a bound `L` of 1 m per std (the true slope),
    /// whose rule `|h_a| + |h_b| < L dk` holds between 5.2 and 5.6; a bound too small to allow a
    /// return to the ground (1e-3) does not search.
    #[test]
    fn lipschitz_rule_finds_a_sliver_the_marks_miss() {
        let probe = |k: f64| -> Result<Probe> {
            let h = 0.004 - (k - 5.3).abs();
            let early = (5.296..5.300).contains(&k);
            let mark = ScuffMark {
                toe_above_at_clearance: Some(h > 0.0),
                early_strike: early,
            };
            Ok(Probe {
                fell: early,
                marks: vec![mark],
                margins: vec![Margins {
                    at_clearance: Some(h),
                    trough: None,
                }],
            })
        };
        let (a, b) = ((5.2, probe(5.2).unwrap()), (5.6, probe(5.6).unwrap()));
        assert!(!a.1.differs(&b.1));
        assert!(!needs_search(&a, &b, 1e-3));
        assert!(needs_search(&a, &b, 1.0));
        assert_one_sliver(&a, &b, 1.0, probe, (5.296, 5.300));
    }

    /// The Lipschitz rule on the trough: the toe well above the ground at `theta_c` (1 m at
    /// every kick, a margin the rule cannot use), its first trough past `theta_c` at `|k - 5.3|
    /// - 0.002` m reaching the ground on `(5.298, 5.302)`, where it strikes early and falls. The
    /// marks agree at 5.2 and 5.6; the troughs there (0.098 and 0.298 m) let a margin of slope 1
    /// m per std come back within 0.4 std, so the rule searches and brackets the sliver, which a
    /// rule on the height at `theta_c` alone would not.
    #[test]
    fn lipschitz_rule_on_the_trough_finds_an_early_strike() {
        let probe = |k: f64| -> Result<Probe> {
            let trough = (k - 5.3).abs() - 0.002;
            let early = trough <= 0.0;
            Ok(Probe {
                fell: early,
                marks: vec![ScuffMark {
                    toe_above_at_clearance: Some(true),
                    early_strike: early,
                }],
                margins: vec![Margins {
                    at_clearance: Some(1.0),
                    trough: (!early).then_some(trough),
                }],
            })
        };
        let (a, b) = ((5.2, probe(5.2).unwrap()), (5.6, probe(5.6).unwrap()));
        assert!(!a.1.differs(&b.1));
        assert!(needs_search(&a, &b, 1.0));
        let blind = |p: Probe| Probe {
            margins: vec![Margins {
                trough: None,
                ..p.margins[0]
            }],
            ..p
        };
        let (a0, b0) = ((a.0, blind(a.1.clone())), (b.0, blind(b.1.clone())));
        assert!(!needs_search(&a0, &b0, 1.0));
        assert_one_sliver(&a, &b, 1.0, probe, (5.298, 5.302));
    }

    /// The edge search from `a` to `b` under the Lipschitz bound `lipschitz` (m per std), to a
    /// tolerance of 5e-4 std, finds exactly one fall cell, bracketing `sliver` to the tolerance.
    fn assert_one_sliver(
        a: &(f64, Probe),
        b: &(f64, Probe),
        lipschitz: f64,
        mut probe: impl FnMut(f64) -> Result<Probe>,
        sliver: (f64, f64),
    ) {
        let tol = 5e-4;
        let mut found = Vec::new();
        bisect_edges(a, b, tol, lipschitz, &mut probe, &mut found).unwrap();
        let cells = merge_cells(Vec::new(), found);
        assert_eq!(cells.len(), 1, "{cells:?}");
        let (lo, hi) = cells[0];
        assert!((sliver.0 - tol..=sliver.0).contains(&lo), "{cells:?}");
        assert!((sliver.1..sliver.1 + tol).contains(&hi), "{cells:?}");
    }

    /// Merged cells: overlapping and touching intervals joined, the rest kept, in order.
    #[test]
    fn cells_merge_by_hand() {
        let m = merge_cells(
            vec![(1.0, 2.0), (5.0, f64::INFINITY)],
            vec![(1.5, 2.5), (2.5, 3.0), (0.2, 0.3), (6.0, 7.0)],
        );
        assert_eq!(m, vec![(0.2, 0.3), (1.0, 3.0), (5.0, f64::INFINITY)]);
    }

    /// A slope proposal's log ratio is the log of `phi / q` with `q` its mixture density,
    /// evaluated by hand at a few points.
    #[test]
    fn slope_proposal_ratio_by_hand() {
        let p = SlopeProposal {
            mean: 2.0,
            scale: 0.5,
        };
        let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        for u in [-1.0, 0.0, 1.7, 2.0, 3.5] {
            let q = 0.9 * phi((u - 2.0) / 0.5) / 0.5 + 0.1 * phi(u);
            assert!((p.ln_ratio(u) - (phi(u) / q).ln()).abs() < 1e-12);
        }
    }
}
