//! The fall-path recorder of importance sampling: the heaviest falls of the final sample, draw
//! by draw, so that a researcher can see which paths carry the fall probability `p_f`.
//!
//! Importance sampling estimates `p_f = E_q[W F]`: a fall's likelihood-ratio weight `W` is its
//! share of the estimate. When a few falls carry most of it (heavy-tailed weights, `pareto_k`
//! near or above 0.7), the proposal under-samples their path, and the estimate's interval cannot
//! be trusted. The recorder keeps the `k` falls of largest `W`
//! ([`super::importance::IsOptions::record_falls`]), each with its standardised slope draws (the
//! slope is `sigma e`, rad), the log likelihood ratio of every draw (their sum is `ln W`), the
//! kernel distance of the pre-impact state each slope was drawn in (under the state tilt, the
//! only proposal that records the states), and its share `W / sum W F` of the pooled estimate.
//! What it shows at Model B sigma 0.0075 (docs/MODEL.md section 9): the heaviest falls go
//! through one to three downhill slopes of 1-2 std, a 6.5-7 std kick and about +2 std two steps
//! later; the proposal's median fall is a direct kick of about 9 std, e^17 lighter.

use serde::{Deserialize, Serialize};

use super::kernel::Kernel;
use crate::section::NXI;

/// One recorded fall of the final sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FallPath {
    /// The replicate that drew it (0-based).
    pub replicate: u64,
    /// `ln W`, its likelihood-ratio weight.
    pub log_weight: f64,
    /// `W / sum W F` over the final sample of every replicate: its share of the pooled `p_f`.
    pub weight_share: f64,
    /// Walking steps of the excursion, from its entrance state to the fall.
    pub steps: u64,
    /// How it fell ([`crate::FallReason::name`]).
    pub reason: String,
    /// The standardised slope draws, in order (slope = `sigma e`, rad; uphill positive).
    pub draws: Vec<f64>,
    /// `ln N(e; 0, 1) - ln q(e)` of each draw under the measure it was drawn from (they sum to
    /// `log_weight`).
    pub log_ratios: Vec<f64>,
    /// Kernel distance of the pre-impact state each draw was made in, in kernel thresholds
    /// (below 1 inside the kernel); empty when the proposal did not record the states (only the
    /// state tilt does).
    pub kernel_distance: Vec<f64>,
}

/// The `capacity` heaviest falls seen so far (by `log_weight`, heaviest first; ties keep the
/// earlier one, so the result is deterministic whatever the thread count).
#[derive(Debug, Clone, Default)]
pub(crate) struct FallRecorder {
    capacity: usize,
    /// The replicate whose falls these are.
    replicate: u64,
    paths: Vec<FallPath>,
}

impl FallRecorder {
    /// Keep at most `capacity` falls of `replicate` (0: record nothing).
    pub(crate) fn new(capacity: u64, replicate: u64) -> Self {
        FallRecorder {
            capacity: capacity as usize,
            replicate,
            paths: Vec::new(),
        }
    }

    /// Whether anything is recorded at all.
    pub(crate) fn active(&self) -> bool {
        self.capacity > 0
    }

    /// Offer a fall: `states` are the pre-impact states of the draws (or empty).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn offer(
        &mut self,
        log_weight: f64,
        steps: u64,
        reason: &str,
        draws: &[f64],
        log_ratios: &[f64],
        states: &[[f64; NXI]],
        kernel: &Kernel,
    ) {
        if !self.admits(log_weight) {
            return;
        }
        self.insert(FallPath {
            replicate: self.replicate,
            log_weight,
            weight_share: f64::NAN,
            steps,
            reason: reason.to_string(),
            draws: draws.to_vec(),
            log_ratios: log_ratios.to_vec(),
            kernel_distance: states
                .iter()
                .map(|x| kernel.distance(x) / kernel.d0)
                .collect(),
        });
    }

    /// Whether a fall of weight `log_weight` would be kept (room left, or heavier than the
    /// lightest kept; a tie keeps the earlier).
    fn admits(&self, log_weight: f64) -> bool {
        self.active()
            && (self.paths.len() < self.capacity
                || self
                    .paths
                    .last()
                    .is_some_and(|last| last.log_weight < log_weight))
    }

    /// Insert `path` in weight order (after the equally heavy ones) and keep the capacity.
    fn insert(&mut self, path: FallPath) {
        let at = self
            .paths
            .partition_point(|p| p.log_weight >= path.log_weight);
        self.paths.insert(at, path);
        self.paths.truncate(self.capacity);
    }

    /// The recorded falls of several recorders (replicates, in order), heaviest first, at most
    /// the capacity of the first, each with its share of `total` (`sum W F` of the final
    /// samples).
    pub(crate) fn merged(recorders: &[&FallRecorder], total: f64) -> Vec<FallPath> {
        let Some(first) = recorders.first() else {
            return Vec::new();
        };
        let mut all = FallRecorder::new(first.capacity as u64, 0);
        for p in recorders.iter().flat_map(|r| &r.paths) {
            if all.admits(p.log_weight) {
                all.insert(p.clone());
            }
        }
        for p in &mut all.paths {
            p.weight_share = if total > 0.0 {
                (p.log_weight - total.ln()).exp()
            } else {
                f64::NAN
            };
        }
        all.paths
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kernel() -> Kernel {
        let mut xs = [[0.0; NXI]; 4];
        for (i, x) in xs.iter_mut().enumerate() {
            x[0] = i as f64;
            x[1] = (i * i) as f64;
        }
        Kernel::from_samples(&xs, vec![0, 1], 4.0, "test").unwrap()
    }

    /// Against a sort by hand: the recorder keeps the k heaviest of any order of offers, the
    /// merge keeps the k heaviest of the union, and the shares are `W / total`.
    #[test]
    fn keeps_the_heaviest_falls_in_order_and_their_shares() {
        let k = kernel();
        let lw = [-3.0, -1.0, -7.0, -0.5, -2.0, -9.0, -1.5];
        let mut a = FallRecorder::new(3, 0);
        let mut b = FallRecorder::new(3, 1);
        for (i, &w) in lw.iter().enumerate() {
            let r = if i % 2 == 0 { &mut a } else { &mut b };
            r.offer(w, 5, "trunk", &[w], &[w], &[], &k);
        }
        let mut sorted = lw.to_vec();
        sorted.sort_by(|x, y| y.partial_cmp(x).unwrap());
        let got: Vec<f64> = a.paths.iter().map(|p| p.log_weight).collect();
        let mut want_a: Vec<f64> = lw.iter().step_by(2).cloned().collect();
        want_a.sort_by(|x, y| y.partial_cmp(x).unwrap());
        assert_eq!(got, want_a[..3].to_vec());
        let total: f64 = lw.iter().map(|w| w.exp()).sum();
        let m = FallRecorder::merged(&[&a, &b], total);
        assert_eq!(
            m.iter().map(|p| p.log_weight).collect::<Vec<_>>(),
            sorted[..3].to_vec()
        );
        for p in &m {
            assert!((p.weight_share - p.log_weight.exp() / total).abs() < 1e-15);
            assert_eq!(
                p.replicate,
                (lw.iter().position(|&w| w == p.log_weight).unwrap() % 2) as u64
            );
        }
        assert!(!FallRecorder::new(0, 0).active());
    }
}
