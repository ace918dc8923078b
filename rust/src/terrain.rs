//! Rough terrain (MODEL.md section 4): the ground under each step is a line through the stance toe
//! whose slope (rad, uphill > 0) is drawn at every heel strike from N(0, sigma^2).
//!
//! Each episode owns one random stream, derived from `(seed, episode)` as a ChaCha8 key and stream
//! number, so an episode's slopes never depend on which thread ran it or on the other episodes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Where the slopes of successive steps come from.
pub trait SlopeSource {
    /// Slope (rad) of the ground starting at the next stance toe.
    fn next_slope(&mut self) -> f64;
}

/// Seeded Gaussian slopes of texture `sigma` (rad), one stream per `(seed, episode)`.
#[derive(Debug, Clone)]
pub struct RoughTerrain {
    sigma: f64,
    rng: ChaCha8Rng,
}

impl RoughTerrain {
    /// Terrain of standard deviation `sigma` (rad) for episode `episode` of a run seeded `seed`.
    pub fn new(sigma: f64, seed: u64, episode: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(episode);
        RoughTerrain { sigma, rng }
    }

    /// Flat ground (every slope zero).
    pub fn flat() -> Self {
        RoughTerrain::new(0.0, 0, 0)
    }

    /// Texture (rad).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl SlopeSource for RoughTerrain {
    fn next_slope(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        self.sigma * z
    }
}

/// A prescribed slope sequence (then zeros), for step maps and reproducible tests.
#[derive(Debug, Clone, Default)]
pub struct SlopeSequence {
    slopes: Vec<f64>,
    next: usize,
}

impl SlopeSequence {
    /// Slopes used in order; once exhausted the ground is flat.
    pub fn new(slopes: Vec<f64>) -> Self {
        SlopeSequence { slopes, next: 0 }
    }
}

impl SlopeSource for SlopeSequence {
    fn next_slope(&mut self) -> f64 {
        let s = self.slopes.get(self.next).copied().unwrap_or(0.0);
        self.next += 1;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = RoughTerrain::new(0.02, 7, 3);
        let mut b = RoughTerrain::new(0.02, 7, 3);
        let mut c = RoughTerrain::new(0.02, 7, 4);
        let xa: Vec<f64> = (0..50).map(|_| a.next_slope()).collect();
        let xb: Vec<f64> = (0..50).map(|_| b.next_slope()).collect();
        let xc: Vec<f64> = (0..50).map(|_| c.next_slope()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn texture_has_the_requested_std() {
        let mut t = RoughTerrain::new(0.03, 1, 0);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| t.next_slope()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 3e-4);
        assert!((var.sqrt() - 0.03).abs() < 3e-4);
        assert_eq!(RoughTerrain::flat().next_slope(), 0.0);
    }
}
