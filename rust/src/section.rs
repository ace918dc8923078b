//! The paper's Poincare section: the 12-entry pre-impact state `xi` (MODEL.md section 7), the
//! conversion between it and a walker state, and the step-to-step map `S(xi, s)` that the limit
//! cycle, the limit kernel and the env engine are built on.

use crate::error::{HeadstabError, Result};
use crate::events::Fall;
use crate::model::{phi_at_heel_strike, Model, ALPHA, BETA, GAMMA, LP, PHI, THETA, V2};
use crate::walker::{Advance, ToeTrough, Walker, WalkerState};

/// Number of entries of the paper's pre-impact state.
pub const NXI: usize = 12;
/// Names of the pre-impact state entries, in the paper's order.
pub const SECTION_NAMES: [&str; NXI] = [
    "theta",
    "theta_dot",
    "phi_dot",
    "eta",
    "alpha",
    "alpha_dot",
    "gamma",
    "gamma_dot",
    "beta",
    "beta_dot",
    "lp_minus_lp0",
    "lp_dot",
];
/// Index of the slope eta in the section.
pub const XI_ETA: usize = 3;

/// Free components of the section for Newton (eta excluded; Model A also drops the tied angles).
pub fn free_components(model: Model) -> &'static [usize] {
    match model {
        Model::B => &[0, 1, 2, 4, 5, 6, 7, 8, 9, 10, 11],
        Model::A => &[0, 1, 2, 4, 5, 10, 11],
    }
}

impl Walker {
    /// Pre-impact state on the section `xi` (paper order), stance toe at the origin. phi follows
    /// from the heel-strike condition on the slope `xi[3]`.
    pub fn state_from_section(&self, xi: &[f64; NXI]) -> Result<WalkerState> {
        if xi.iter().any(|v| !v.is_finite()) {
            return Err(HeadstabError::arg("xi", "section state must be finite"));
        }
        let p = self.params();
        let lp = p.l_p0 + xi[10];
        let phi = phi_at_heel_strike(xi[0], lp, xi[XI_ETA], p).ok_or_else(|| {
            HeadstabError::arg("xi", "no stance angle puts the swing toe on the ground")
        })?;
        let mut q = [phi, lp, xi[0], xi[4], xi[6], xi[8]];
        let mut qd = [xi[2], xi[11], xi[1], xi[5], xi[7], xi[9]];
        self.model().tie(&mut q, &mut qd);
        Ok(WalkerState {
            q,
            qd,
            time: 0.0,
            step_time: 0.0,
            slope: xi[XI_ETA],
            stance_toe: [0.0, 0.0],
            steps: 0,
            toe_above: false,
            liftoff: false,
            max_extension: 0.0,
            h_adaptive: p.dt,
            err_prev: 1.0,
            clearance_height: None,
            toe_trough: ToeTrough::Waiting,
        })
    }

    /// The paper's 12-entry section vector of a state.
    pub fn section(&self, st: &WalkerState) -> [f64; NXI] {
        let (q, qd) = (&st.q, &st.qd);
        [
            q[THETA],
            qd[THETA],
            qd[PHI],
            st.slope,
            q[ALPHA],
            qd[ALPHA],
            q[GAMMA],
            qd[GAMMA],
            q[BETA],
            qd[BETA],
            q[LP] - self.params().l_p0,
            qd[LP],
        ]
    }

    /// The step-to-step map `S(xi, s)`: from the pre-impact state `xi`, apply the heel strike onto
    /// ground of slope `next_slope` and integrate to the next pre-impact state.
    pub fn step_map(
        &self,
        xi: &[f64; NXI],
        next_slope: f64,
    ) -> Result<(StepMapResult, [f64; NXI])> {
        let mut st = self.state_from_section(xi)?;
        self.heel_strike(&mut st, next_slope);
        st.time = 0.0;
        match self.integrate(&mut st, f64::INFINITY, None)? {
            Advance::PreImpact => {
                let out = self.section(&st);
                Ok((
                    StepMapResult {
                        period: st.step_time,
                        toe_displacement: self.toe_displacement(&st),
                        fall: None,
                        clearance_height: st.clearance_height,
                        clearance_trough: st.clearance_trough(),
                    },
                    out,
                ))
            }
            Advance::Fall(f) => Ok((
                StepMapResult {
                    period: st.step_time,
                    toe_displacement: [0.0, 0.0],
                    fall: Some(f),
                    clearance_height: st.clearance_height,
                    clearance_trough: st.clearance_trough(),
                },
                self.section(&st),
            )),
            Advance::TimeUp => unreachable!("infinite duration"),
        }
    }

    fn toe_displacement(&self, st: &WalkerState) -> V2 {
        crate::model::skeleton(&st.q, self.params()).swing_toe
    }
}

/// Side information of one step-to-step map evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMapResult {
    /// Duration of the single support (s).
    pub period: f64,
    /// Swing toe at the heel strike relative to the stance toe (m): the step vector.
    pub toe_displacement: V2,
    /// Set when the walker fell instead of reaching the section.
    pub fall: Option<Fall>,
    /// The swing toe's height (m) when `theta` passed `theta_c`
    /// ([`WalkerState::clearance_height`]).
    pub clearance_height: Option<f64>,
    /// The swing toe's first trough past `theta_c` (m; [`WalkerState::clearance_trough`]).
    pub clearance_trough: Option<f64>,
}
