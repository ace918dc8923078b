//! Many independent episodes on rough terrain, in parallel with rayon, deterministic by seed.
//!
//! Episode `i` of a run seeded `seed` walks on [`RoughTerrain::new(sigma, seed, i)`], so its
//! result depends only on `(seed, i)`: never on the thread count or scheduling. Results come back
//! in episode order.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::events::Fall;
use crate::terrain::{RoughTerrain, SlopeSource};
use crate::walker::{Walker, NXI};

/// Outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Episode index (the terrain stream).
    pub episode: u64,
    /// Walking steps (heel strikes) before the fall or the cap.
    pub steps: u64,
    /// The fall, or `None` when the episode reached the cap (censored).
    pub fall: Option<Fall>,
    /// Simulated time (s).
    pub time: f64,
    /// Steps during which the stance toe force clamped to zero (lift-off diagnostic).
    pub liftoff_steps: u64,
}

/// Walk one episode from the pre-impact state `xi` (its first slope drawn at the heel strike
/// that starts it, MODEL.md section 9) until a fall or `max_steps` steps.
pub fn run_episode(
    walker: &Walker,
    xi: &[f64; NXI],
    sigma: f64,
    seed: u64,
    episode: u64,
    max_steps: u64,
) -> Result<EpisodeSummary> {
    let mut terrain = RoughTerrain::new(sigma, seed, episode);
    let first = terrain.next_slope();
    let mut st = walker.start_after_heel_strike(xi, first)?;
    let mut liftoff_steps = 0;
    let mut fall = None;
    while st.steps < max_steps {
        match walker.walk_step(&mut st, &mut terrain, None)? {
            Ok(r) => liftoff_steps += r.liftoff as u64,
            Err(f) => {
                fall = Some(f);
                break;
            }
        }
    }
    Ok(EpisodeSummary {
        episode,
        steps: st.steps,
        fall,
        time: st.time,
        liftoff_steps,
    })
}

/// Episodes `0..episodes` in parallel on the current rayon pool, in episode order.
pub fn run_episodes(
    walker: &Walker,
    xi: &[f64; NXI],
    sigma: f64,
    seed: u64,
    episodes: u64,
    max_steps: u64,
) -> Result<Vec<EpisodeSummary>> {
    (0..episodes)
        .into_par_iter()
        .map(|i| run_episode(walker, xi, sigma, seed, i, max_steps))
        .collect()
}
