//! Learned neck controllers exported from Stable-Baselines3: a multilayer perceptron with its
//! activations and VecNormalize observation statistics ([`Mlp`], the file format), compiled to
//! single precision for evaluation ([`MlpNet`]).

use serde::{Deserialize, Serialize};

use super::NeckPolicy;
use crate::error::{HeadstabError, Result};
use crate::fastmath::tanh_f32;

/// Activation functions of an exported MLP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// Identity.
    Identity,
    /// tanh.
    Tanh,
    /// max(0, x).
    Relu,
    /// x for x > 0, exp(x) - 1 otherwise.
    Elu,
    /// 1 / (1 + exp(-x)).
    Sigmoid,
}

impl Activation {
    /// Apply to every entry of `v` (single precision, as the trained network computes).
    #[inline(always)]
    fn apply_all(self, v: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Tanh => v.iter_mut().for_each(|x| *x = tanh_f32(*x)),
            Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Elu => v.iter_mut().for_each(|x| {
                if *x <= 0.0 {
                    *x = x.exp_m1()
                }
            }),
            Activation::Sigmoid => v.iter_mut().for_each(|x| *x = 1.0 / (1.0 + (-*x).exp())),
        }
    }
}

/// A dense layer `y = W x + b`, `W` row-major `out x in`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dense {
    /// Weights, `out` rows of `in` entries.
    pub weight: Vec<Vec<f64>>,
    /// Biases, `out` entries.
    pub bias: Vec<f64>,
}

/// VecNormalize observation statistics: `clip((obs - mean) / sqrt(var + epsilon), -clip, clip)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsNorm {
    /// Running mean.
    pub mean: Vec<f64>,
    /// Running variance.
    pub var: Vec<f64>,
    /// Clip of the normalized observation.
    pub clip: f64,
    /// Added to the variance.
    pub epsilon: f64,
}

/// A multilayer perceptron policy: hidden layers with `activation`, a last layer with
/// `output_activation` (identity for PPO/A2C means, tanh for SAC/TD3 squashed actions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mlp {
    /// Layers in order; the last one outputs the 2 actions.
    pub layers: Vec<Dense>,
    /// Activation after every layer but the last.
    pub activation: Activation,
    /// Activation after the last layer.
    pub output_activation: Activation,
    /// Optional observation normalization.
    pub obs_norm: Option<ObsNorm>,
}

impl Mlp {
    /// Check shapes and values; `obs_dim` is the env's observation length and `action_dim` the
    /// action's.
    pub fn validate(&self, obs_dim: usize, action_dim: usize) -> Result<()> {
        if self.layers.is_empty() {
            return Err(HeadstabError::arg("layers", "at least one layer is needed"));
        }
        let mut width = obs_dim;
        for (i, l) in self.layers.iter().enumerate() {
            if l.weight.len() != l.bias.len() || l.weight.is_empty() {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i}: {} weight rows for {} biases",
                        l.weight.len(),
                        l.bias.len()
                    ),
                ));
            }
            if l.bias.len() > MAX_WIDTH {
                return Err(HeadstabError::arg(
                    "layers",
                    format!("layer {i} is {} wide; at most {MAX_WIDTH}", l.bias.len()),
                ));
            }
            if let Some(r) = l.weight.iter().position(|row| row.len() != width) {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i} row {r}: {} inputs, expected {width}",
                        l.weight[r].len()
                    ),
                ));
            }
            if l.weight
                .iter()
                .flatten()
                .chain(&l.bias)
                .any(|v| !(v.is_finite() && v.abs() <= MAX_WEIGHT))
            {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i} has non-finite values or values beyond {MAX_WEIGHT:e} in \
                         magnitude (the network runs in single precision)"
                    ),
                ));
            }
            width = l.bias.len();
        }
        if width != action_dim {
            return Err(HeadstabError::arg(
                "layers",
                format!("the last layer must output {action_dim} actions, got {width}"),
            ));
        }
        if let Some(n) = &self.obs_norm {
            if n.mean.len() != obs_dim || n.var.len() != obs_dim {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    format!("mean/var must have {obs_dim} entries"),
                ));
            }
            let finite = n.mean.iter().chain(&n.var).all(|v| v.is_finite());
            if !finite || n.var.iter().any(|v| *v < 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "non-finite or negative statistics",
                ));
            }
            if !(n.clip.is_finite() && n.clip > 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "clip must be finite and > 0",
                ));
            }
            if !(n.epsilon.is_finite() && n.epsilon >= 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "epsilon must be finite and >= 0",
                ));
            }
            if let Some(i) = n.var.iter().position(|v| v + n.epsilon <= 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    format!("var[{i}] + epsilon must be > 0 (the normalization divides by it)"),
                ));
            }
        }
        Ok(())
    }

    /// The network compiled for evaluation (single-precision column-major weights, no
    /// allocation per call).
    pub fn compile(&self) -> MlpNet {
        let (shift, scale, clip) = match &self.obs_norm {
            Some(n) => (
                n.mean.clone(),
                n.var.iter().map(|v| 1.0 / (v + n.epsilon).sqrt()).collect(),
                n.clip,
            ),
            None => (Vec::new(), Vec::new(), f64::INFINITY),
        };
        let layers = self
            .layers
            .iter()
            .map(|l| {
                let (rows, cols) = (l.bias.len(), l.weight[0].len());
                let mut w = vec![0.0f32; rows * cols];
                for (i, row) in l.weight.iter().enumerate() {
                    for (j, v) in row.iter().enumerate() {
                        w[j * rows + i] = *v as f32;
                    }
                }
                DenseF32 {
                    w,
                    b: l.bias.iter().map(|v| *v as f32).collect(),
                    rows,
                    cols,
                }
            })
            .collect();
        MlpNet {
            layers,
            activation: self.activation,
            output_activation: self.output_activation,
            shift,
            scale,
            clip,
        }
    }

    /// Network output for one observation.
    pub fn forward(&self, obs: &[f32]) -> Vec<f64> {
        let net = self.compile();
        let mut out = vec![0.0; self.layers.last().map_or(0, |l| l.bias.len())];
        net.act(obs, &mut out);
        out
    }
}

/// Largest magnitude of a weight, bias or normalization clip: far beyond any trained network,
/// and small enough that single-precision layers cannot overflow on clipped inputs.
pub const MAX_WEIGHT: f64 = 1e6;

/// Widest layer an exported MLP may have.
pub const MAX_WIDTH: usize = 1024;

#[derive(Debug, Clone, PartialEq)]
struct DenseF32 {
    /// Column-major `rows x cols` weights: column `j` is `w[j * rows..(j + 1) * rows]`.
    w: Vec<f32>,
    b: Vec<f32>,
    rows: usize,
    cols: usize,
}

/// An [`Mlp`] laid out for fast evaluation in single precision, as the trained network runs
/// (float32 weights and activations; `tanh` by [`tanh_f32`]): each layer is
/// `y = b + sum_j W[:, j] x_j`, accumulated column by column so that the loop over outputs
/// vectorizes. The observation normalization (VecNormalize) is computed in double precision,
/// then rounded to f32, as VecNormalize and SB3 do.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpNet {
    layers: Vec<DenseF32>,
    activation: Activation,
    output_activation: Activation,
    shift: Vec<f64>,
    scale: Vec<f64>,
    clip: f64,
}

thread_local! {
    /// Two layer buffers per thread (no allocation per evaluation).
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> =
        std::cell::RefCell::new((vec![0.0; MAX_WIDTH], vec![0.0; MAX_WIDTH]));
}

/// One layer `y = act(b + W x)`; the same arithmetic in every instruction set (no fused
/// multiply-add), so results do not depend on the CPU, only the speed does.
#[inline]
fn layer(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above)
            unsafe { layer_avx2(l, x, y, act) };
            return;
        }
    }
    layer_generic(l, x, y, act);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn layer_avx2(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    layer_generic(l, x, y, act);
}

#[inline(always)]
fn layer_generic(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    y.copy_from_slice(&l.b);
    for (col, xj) in l.w.chunks_exact(l.rows).zip(x) {
        for (yi, wi) in y.iter_mut().zip(col) {
            *yi += wi * xj;
        }
    }
    act.apply_all(y);
}

impl NeckPolicy for MlpNet {
    fn act(&self, obs: &[f32], out: &mut [f64]) {
        SCRATCH.with(|s| {
            let (a, b) = &mut *s.borrow_mut();
            self.forward_into(obs, a, b, out);
        });
    }
}

impl MlpNet {
    fn forward_into(&self, obs: &[f32], a: &mut [f32], b: &mut [f32], out: &mut [f64]) {
        for (i, v) in obs.iter().enumerate() {
            a[i] = if self.shift.is_empty() {
                *v
            } else {
                ((*v as f64 - self.shift[i]) * self.scale[i]).clamp(-self.clip, self.clip) as f32
            };
        }
        let last = self.layers.len() - 1;
        let (mut src, mut dst) = (a, b);
        let mut width = obs.len();
        for (k, l) in self.layers.iter().enumerate() {
            debug_assert_eq!(l.cols, width);
            let act = if k == last {
                self.output_activation
            } else {
                self.activation
            };
            layer(l, &src[..l.cols], &mut dst[..l.rows], act);
            width = l.rows;
            std::mem::swap(&mut src, &mut dst);
        }
        for (o, v) in out.iter_mut().zip(&src[..width]) {
            *o = *v as f64;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::PolicyFile;

    #[test]
    fn mlp_validates_shapes_and_computes() {
        let mlp = Mlp {
            layers: vec![
                Dense {
                    weight: vec![vec![0.1; 14], vec![-0.2; 14], vec![0.05; 14]],
                    bias: vec![0.0, 0.1, -0.1],
                },
                Dense {
                    weight: vec![vec![1.0, 0.5, -1.0], vec![0.0, 2.0, 1.0]],
                    bias: vec![0.3, -0.3],
                },
            ],
            activation: Activation::Tanh,
            output_activation: Activation::Identity,
            obs_norm: None,
        };
        mlp.validate(14, 2).unwrap();
        assert!(mlp.validate(15, 2).is_err());
        assert!(mlp.validate(14, 4).is_err());
        // single precision: a few f32 ulps from the double-precision hand computation
        let obs = [1.0f32; 14];
        let h = [1.4f64.tanh(), (-2.8f64 + 0.1).tanh(), (0.7f64 - 0.1).tanh()];
        let y = mlp.forward(&obs);
        assert!((y[0] - (h[0] + 0.5 * h[1] - h[2] + 0.3)).abs() < 2e-6);
        assert!((y[1] - (2.0 * h[1] + h[2] - 0.3)).abs() < 2e-6);
        // observation normalization: (x - mean) / sqrt(var + eps), clipped
        let mut normed = mlp.clone();
        normed.obs_norm = Some(ObsNorm {
            mean: vec![0.5; 14],
            var: vec![3.0; 14],
            clip: 0.25,
            epsilon: 1.0,
        });
        let z = 0.25f64; // (1 - 0.5) / 2 = 0.25, at the clip
        let h = [
            (14.0 * 0.1 * z).tanh(),
            (-14.0 * 0.2 * z + 0.1).tanh(),
            (14.0 * 0.05 * z - 0.1).tanh(),
        ];
        let y = normed.forward(&obs);
        assert!((y[0] - (h[0] + 0.5 * h[1] - h[2] + 0.3)).abs() < 2e-6);
        let bad = PolicyFile::from_json(r#"{"format": "x"}"#);
        assert!(bad.is_err());
    }
}
