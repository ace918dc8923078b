//! The limit kernel: an ellipsoid `(xi - m)^T C (xi - m) < d0` around the limit cycle on chosen
//! section components, `C` the Moore-Penrose pseudo-inverse of a covariance from a documented,
//! reproducible source.
//!
//! Covariance sources:
//! - [`Kernel::lyapunov`]: the stationary covariance of the linearised step-to-step map under
//!   slope noise of std `sigma_k`. The Markov state is `z = (xi_free - xi_l_free, eta)`: the map
//!   depends on the slope eta of the step just walked (it fixes the stance angle at the heel
//!   strike), so `z' = A z + B s` with `A = [[J, c], [0, 0]]`, `B = [b; 1]`, `J` the limit
//!   cycle's Jacobian on the free components, `c = dS/d eta` and `b = dS/ds` by central
//!   differences (step 1e-5 rad) of `Walker::step_map`. `Sigma = A Sigma A^T + B B^T sigma_k^2`
//!   is solved by Smith's doubling. Linear in `sigma_k^2`: with `d0` fixed, the kernel is the
//!   ellipsoid `d_sigma < q = d0 (sigma_k / sigma)^2` in the stationary-covariance units of the
//!   actual texture `sigma`, which is what [`walker_kernel`] parametrises (`d0 = 1000` as in
//!   MODEL.md, `sigma_k = sigma sqrt(q / 1000)`).
//! - [`Kernel::from_samples`]: the sample covariance of given states (for example pre-impact
//!   states under small slope noise from a fixed seed), as in the paper.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};
use crate::limit_cycle::LimitCycle;
use crate::section::{free_components, NXI, XI_ETA};
use crate::walker::Walker;

/// The default kernel size in stationary Mahalanobis units (see [`walker_kernel`]).
pub const DEFAULT_Q: f64 = 4.0;
/// Default relative eigenvalue cut of the whitened covariance (see [`Kernel::new`]).
pub const DEFAULT_RANK_TOL: f64 = 1e-3;

/// An ellipsoidal neighbourhood of the limit cycle on the section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Kernel {
    /// Section components used (paper order indices).
    pub indices: Vec<usize>,
    /// Centre on those components.
    pub mean: Vec<f64>,
    /// Pseudo-inverse of the covariance (row-major, `indices.len()` square).
    pub c: Vec<Vec<f64>>,
    /// Threshold: inside when the distance is `< d0`.
    pub d0: f64,
    /// Where the covariance came from.
    pub source: String,
}

impl Kernel {
    /// A kernel from a covariance `cov` (square, on `indices`), centre `mean`, threshold `d0`:
    /// `C` is the pseudo-inverse of `cov` after whitening by the component std, keeping the
    /// eigen-directions of the correlation matrix above `rank_tol` times the largest
    /// (`rank_tol = 0`: the plain Moore-Penrose pseudo-inverse, cut at 1e-12).
    pub fn new(
        indices: Vec<usize>,
        mean: Vec<f64>,
        cov: &[Vec<f64>],
        d0: f64,
        rank_tol: f64,
        source: impl Into<String>,
    ) -> Result<Self> {
        let n = indices.len();
        if n == 0 || indices.iter().any(|&i| i >= NXI) {
            return Err(HeadstabError::arg(
                "indices",
                "need 1..12 section indices < 12",
            ));
        }
        if mean.len() != n || cov.len() != n || cov.iter().any(|r| r.len() != n) {
            return Err(HeadstabError::arg("cov", "shape must match indices"));
        }
        if !(d0.is_finite() && d0 > 0.0) {
            return Err(HeadstabError::arg(
                "d0",
                format!("must be finite and > 0, got {d0}"),
            ));
        }
        if cov
            .iter()
            .flatten()
            .chain(mean.iter())
            .any(|v| !v.is_finite())
        {
            return Err(HeadstabError::arg("cov", "must be finite"));
        }
        let m = DMatrix::from_fn(n, n, |i, j| cov[i][j]);
        if m.amax() == 0.0 {
            return Err(HeadstabError::arg("cov", "covariance is zero"));
        }
        if !(rank_tol.is_finite() && (0.0..1.0).contains(&rank_tol)) {
            return Err(HeadstabError::arg("rank_tol", "must be in [0, 1)"));
        }
        // Whiten by the component std, then keep the correlation eigen-directions above
        // rank_tol * the largest: the distance ignores nearly-degenerate directions, where the
        // linearised covariance is far smaller than the nonlinear spread of the states.
        let sd: Vec<f64> = (0..n).map(|i| m[(i, i)].max(0.0).sqrt()).collect();
        let inv_sd: Vec<f64> = sd
            .iter()
            .map(|&s| if s > 0.0 { 1.0 / s } else { 0.0 })
            .collect();
        let r = DMatrix::from_fn(n, n, |i, j| m[(i, j)] * inv_sd[i] * inv_sd[j]);
        let eig = r.symmetric_eigen();
        let lmax = eig.eigenvalues.max();
        let mut p = DMatrix::<f64>::zeros(n, n);
        let mut rank = 0;
        for k in 0..n {
            let l = eig.eigenvalues[k];
            if l > rank_tol.max(1e-12) * lmax {
                rank += 1;
                let v = eig.eigenvectors.column(k);
                p += (v * v.transpose()) / l;
            }
        }
        let p = DMatrix::from_fn(n, n, |i, j| p[(i, j)] * inv_sd[i] * inv_sd[j]);
        let c = (0..n)
            .map(|i| (0..n).map(|j| p[(i, j)]).collect())
            .collect();
        let source = format!(
            "{} [rank {rank} of {n}, rank_tol {rank_tol:e}]",
            source.into()
        );
        Ok(Kernel {
            indices,
            mean,
            c,
            d0,
            source,
        })
    }

    /// Squared Mahalanobis distance of the section state `xi` from the centre.
    pub fn distance(&self, xi: &[f64; NXI]) -> f64 {
        let n = self.indices.len();
        let mut z = [0.0; NXI];
        for k in 0..n {
            z[k] = xi[self.indices[k]] - self.mean[k];
        }
        let mut d = 0.0;
        for i in 0..n {
            let mut row = 0.0;
            for j in 0..n {
                row += self.c[i][j] * z[j];
            }
            d += z[i] * row;
        }
        d
    }

    /// The kernel of the same shape for a texture `factor` times this one's (`factor > 0`): the
    /// covariance times `factor^2`, so `C / factor^2`, with the same centre and threshold. For
    /// [`walker_kernel`] this is exact (the Lyapunov covariance is linear in `sigma^2`); the
    /// sigma ladder of [`super::importance::SigmaLadder`] builds its rungs' kernels so.
    pub fn rescaled(&self, factor: f64) -> Result<Kernel> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(HeadstabError::arg(
                "factor",
                format!("must be finite and > 0, got {factor}"),
            ));
        }
        let s = 1.0 / (factor * factor);
        Ok(Kernel {
            c: self
                .c
                .iter()
                .map(|r| r.iter().map(|v| v * s).collect())
                .collect(),
            source: format!("{} x texture {factor}", self.source),
            ..self.clone()
        })
    }

    /// Whether `xi` is inside the kernel.
    pub fn contains(&self, xi: &[f64; NXI]) -> bool {
        self.distance(xi) < self.d0
    }

    /// Kernel from the sample covariance of `samples` (pre-impact states) on `indices`.
    pub fn from_samples(
        samples: &[[f64; NXI]],
        indices: Vec<usize>,
        d0: f64,
        source: impl Into<String>,
    ) -> Result<Self> {
        if samples.len() < 2 {
            return Err(HeadstabError::arg("samples", "need at least 2 states"));
        }
        let n = indices.len();
        let ns = samples.len() as f64;
        let mean: Vec<f64> = indices
            .iter()
            .map(|&i| samples.iter().map(|s| s[i]).sum::<f64>() / ns)
            .collect();
        let mut cov = vec![vec![0.0; n]; n];
        for s in samples {
            for a in 0..n {
                for b in 0..n {
                    cov[a][b] += (s[indices[a]] - mean[a]) * (s[indices[b]] - mean[b]) / (ns - 1.0);
                }
            }
        }
        Kernel::new(indices, mean, &cov, d0, 0.0, source)
    }

    /// Kernel from the stationary covariance of the linearised step-to-step map of `walker`
    /// around `cycle` under slope noise of std `sigma_k` (module docs), threshold `d0`.
    pub fn lyapunov(
        walker: &Walker,
        cycle: &LimitCycle,
        sigma_k: f64,
        d0: f64,
        rank_tol: f64,
    ) -> Result<Self> {
        if !(sigma_k.is_finite() && sigma_k > 0.0) {
            return Err(HeadstabError::arg(
                "sigma_k",
                format!("must be > 0, got {sigma_k}"),
            ));
        }
        let unit = linearized_covariance(walker, cycle)?;
        let mut indices: Vec<usize> = free_components(walker.model()).to_vec();
        indices.push(XI_ETA);
        let mean: Vec<f64> = indices.iter().map(|&i| cycle.xi[i]).collect();
        let s2 = sigma_k * sigma_k;
        let cov: Vec<Vec<f64>> = unit
            .iter()
            .map(|r| r.iter().map(|v| v * s2).collect())
            .collect();
        Kernel::new(
            indices,
            mean,
            &cov,
            d0,
            rank_tol,
            format!(
                "lyapunov: stationary covariance of the linearised step map (J from limit_cycle, \
                 b = dS/ds, c = dS/deta by central differences h = 1e-5) under slope noise \
                 sigma_k = {sigma_k:.6e}, d0 = {d0}"
            ),
        )
    }
}

/// The default walker kernel at texture `sigma`: [`Kernel::lyapunov`] with `d0 = 1000`
/// (MODEL.md) and `sigma_k = sigma * sqrt(q / 1000)`, i.e. the ellipsoid of squared
/// Mahalanobis radius `q` in the linearised stationary covariance at `sigma`.
pub fn walker_kernel(
    walker: &Walker,
    cycle: &LimitCycle,
    sigma: f64,
    q: f64,
    rank_tol: f64,
) -> Result<Kernel> {
    crate::terrain::check_rough_sigma(sigma, "the limit kernel")?;
    if !(q.is_finite() && q > 0.0) {
        return Err(HeadstabError::arg(
            "q",
            format!("must be finite and > 0, got {q}"),
        ));
    }
    let mut k = Kernel::lyapunov(walker, cycle, sigma * (q / 1000.0).sqrt(), 1000.0, rank_tol)?;
    k.source = format!("{} (q = {q} at sigma = {sigma})", k.source);
    Ok(k)
}

/// Stationary covariance at unit slope noise of `z = (xi_free, eta)` (module docs), row-major.
pub fn linearized_covariance(walker: &Walker, cycle: &LimitCycle) -> Result<Vec<Vec<f64>>> {
    let free = free_components(walker.model());
    let m = free.len();
    if cycle.jacobian.len() != m || cycle.jacobian.iter().any(|r| r.len() != m) {
        return Err(HeadstabError::arg(
            "cycle",
            "jacobian shape does not match the model",
        ));
    }
    let h = 1e-5;
    let eval = |xi: &[f64; NXI], s: f64| -> Result<[f64; NXI]> {
        let (res, out) = walker.step_map(xi, s)?;
        if let Some(f) = res.fall {
            return Err(HeadstabError::UnexpectedFall {
                during: "in a finite-difference probe of the step map".into(),
                reason: f.reason,
            });
        }
        Ok(out)
    };
    let xl = cycle.xi;
    let (sp, sm) = (eval(&xl, h)?, eval(&xl, -h)?);
    let mut xe_p = xl;
    xe_p[XI_ETA] += h;
    let mut xe_m = xl;
    xe_m[XI_ETA] -= h;
    let (ep, em) = (eval(&xe_p, 0.0)?, eval(&xe_m, 0.0)?);
    let n = m + 1;
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DMatrix::<f64>::zeros(n, 1);
    for (r, &i) in free.iter().enumerate() {
        for c in 0..m {
            a[(r, c)] = cycle.jacobian[r][c];
        }
        a[(r, m)] = (ep[i] - em[i]) / (2.0 * h);
        b[(r, 0)] = (sp[i] - sm[i]) / (2.0 * h);
    }
    b[(m, 0)] = 1.0;
    // Smith's doubling: Sigma = sum_k A^k Q A^kT.
    let mut sig = &b * b.transpose();
    let mut ak = a.clone();
    for _ in 0..60 {
        let next = &sig + &ak * &sig * ak.transpose();
        let change = (&next - &sig).amax();
        sig = next;
        ak = &ak * &ak;
        if change <= 1e-15 * sig.amax() || ak.amax() < 1e-300 {
            break;
        }
    }
    if ak.amax() > 1e-6 {
        return Err(HeadstabError::NotContracting(format!(
            "the Lyapunov iteration's transition power still has entries of {:.1e}",
            ak.amax()
        )));
    }
    Ok((0..n)
        .map(|i| (0..n).map(|j| sig[(i, j)]).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernel at twice the texture, from `rescaled`, is the one built from four times the
    /// covariance: a state twice as far from the centre has the same distance.
    #[test]
    fn rescaled_is_the_kernel_of_the_scaled_covariance() {
        let cov = vec![vec![0.5, 0.2], vec![0.2, 0.3]];
        let k = Kernel::new(vec![1, 4], vec![0.1, -0.2], &cov, 4.0, 0.0, "test").unwrap();
        let cov4: Vec<Vec<f64>> = cov
            .iter()
            .map(|r| r.iter().map(|v| 4.0 * v).collect())
            .collect();
        let k4 = Kernel::new(vec![1, 4], vec![0.1, -0.2], &cov4, 4.0, 0.0, "test").unwrap();
        let r = k.rescaled(2.0).unwrap();
        let mut x = [0.0; NXI];
        x[1] = 0.1 + 0.6;
        x[4] = -0.2 - 0.4;
        let mut x2 = [0.0; NXI];
        x2[1] = 0.1 + 1.2;
        x2[4] = -0.2 - 0.8;
        assert!((r.distance(&x) - k4.distance(&x)).abs() < 1e-12);
        assert!((r.distance(&x2) - k.distance(&x)).abs() < 1e-12);
        assert_eq!((r.d0, &r.mean, &r.indices), (k.d0, &k.mean, &k.indices));
        assert!(k.rescaled(0.0).is_err() && k.rescaled(f64::INFINITY).is_err());
    }

    #[test]
    fn from_samples_is_the_sample_mahalanobis_distance() {
        // Four states on components 0 and 3 (the others ignored): mean (1, 2), sample covariance
        // [[2/3, 2/3], [2/3, 4/3]] (n - 1 = 3), inverse [[3, -1.5], [-1.5, 1.5]].
        let pts = [(0.0, 1.0), (2.0, 3.0), (1.0, 3.0), (1.0, 1.0)];
        let samples: Vec<[f64; NXI]> = pts
            .iter()
            .map(|&(a, b)| {
                let mut s = [7.0; NXI];
                s[0] = a;
                s[3] = b;
                s
            })
            .collect();
        let k = Kernel::from_samples(&samples, vec![0, 3], 2.5, "four states").unwrap();
        assert_eq!(k.indices, vec![0, 3]);
        assert!((k.mean[0] - 1.0).abs() < 1e-15 && (k.mean[1] - 2.0).abs() < 1e-15);
        let expect = [[3.0, -1.5], [-1.5, 1.5]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((k.c[i][j] - expect[i][j]).abs() < 1e-12, "{:?}", k.c);
            }
        }
        // (dx, dy) = (1, 0.5): 3 - 1.5 + 0.375 = 1.875 < 2.5; (1, -1): 3 + 3 + 1.5 = 7.5.
        let mut x = [0.0; NXI];
        x[0] = 2.0;
        x[3] = 2.5;
        assert!((k.distance(&x) - 1.875).abs() < 1e-12);
        assert!(k.contains(&x));
        x[3] = 1.0;
        assert!((k.distance(&x) - 7.5).abs() < 1e-12);
        assert!(!k.contains(&x));
        assert!(k.source.starts_with("four states [rank 2 of 2"));
        match Kernel::from_samples(&samples[..1], vec![0], 1.0, "one") {
            Err(HeadstabError::InvalidArgument { name, .. }) => assert_eq!(name, "samples"),
            other => panic!("{other:?}"),
        }
    }
}
