//! Sampled time series of a simulation (MODEL.md "trajectories for analysis"): states, contact
//! force, joint torques, energy and power, recorded by [`Walker::integrate`] when asked.

use serde::{Deserialize, Serialize};

use crate::control::JointTorques;
use crate::model::{NQ, V2};
use crate::walker::{Walker, WalkerState};

/// Sampled time series of a simulation (MODEL.md "trajectories for analysis").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Record every `stride`-th integration step (>= 1) plus every heel strike.
    pub stride: usize,
    /// Time (s).
    pub t: Vec<f64>,
    /// Walking steps completed at the sample.
    pub step: Vec<u64>,
    /// Generalized coordinates.
    pub q: Vec<[f64; NQ]>,
    /// Generalized velocities.
    pub qd: Vec<[f64; NQ]>,
    /// Toe force (N).
    pub f_toe: Vec<f64>,
    /// Hip torque (N m).
    pub tau_hip: Vec<f64>,
    /// Trunk torque (N m).
    pub tau_t: Vec<f64>,
    /// Neck torque (N m).
    pub tau_n: Vec<f64>,
    /// Head torque (N m).
    pub tau_h: Vec<f64>,
    /// Mechanical energy = kinetic + gravitational, world frame (J).
    pub energy: Vec<f64>,
    /// Mechanical power d(energy)/dt = q' . Q (W).
    pub power: Vec<f64>,
    /// World position of the stance toe (m).
    pub stance_toe: Vec<V2>,
    /// Slope under the stance (rad).
    pub slope: Vec<f64>,
    #[serde(skip)]
    counter: usize,
}

impl Trajectory {
    /// An empty trajectory recording every `stride`-th step.
    pub fn new(stride: usize) -> Self {
        Trajectory {
            stride: stride.max(1),
            ..Default::default()
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Record `st` if it is due (every `stride`-th call) or `force`d (heel strikes).
    pub(crate) fn push(&mut self, w: &Walker, st: &WalkerState, force: bool) {
        self.counter += 1;
        if force || self.counter % self.stride.max(1) == 0 {
            self.record(w, st);
        }
    }

    /// Append one sample of `st` (outside the stride count: e.g. the post-impact start).
    pub fn record(&mut self, w: &Walker, st: &WalkerState) {
        let tq: JointTorques = w.dynamics.torques(&st.q, &st.qd);
        self.t.push(st.time);
        self.step.push(st.steps);
        self.q.push(st.q);
        self.qd.push(st.qd);
        self.f_toe.push(tq.f_toe);
        self.tau_hip.push(tq.tau_hip);
        self.tau_t.push(tq.tau_t);
        self.tau_n.push(tq.tau_n);
        self.tau_h.push(tq.tau_h);
        self.energy.push(w.mechanical_energy(st));
        self.power.push(w.dynamics.mechanical_power(&st.q, &st.qd));
        self.stance_toe.push(st.stance_toe);
        self.slope.push(st.slope);
    }
}
