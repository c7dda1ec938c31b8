//! The output of a feedback predictor F_φ: a categorical over L feedback levels (trained with
//! cross-entropy) or a scalar (trained with MSE), and the expected feedback it implies.

use crate::dataset::Batch;
use crate::feedback::{FeedbackScale, Levels};
use candle_core::{D, Device, Result, Tensor};

/// How one prediction of F_φ is read.
#[derive(Clone, Debug)]
pub struct Head {
    pub levels: Levels,
    pub scale: FeedbackScale,
    /// The value each level stands for (L entries; empty for continuous feedback).
    centres: Option<Tensor>,
    /// The same values on the host, for the hand-written passes.
    centre_values: Vec<f32>,
}

impl Head {
    pub fn new(levels: Levels, scale: FeedbackScale) -> Result<Head> {
        if levels.count().is_some() && !scale.is_resolved() {
            candle_core::bail!("scale.scheme is quantile but its edges are not fitted yet (Hyper::resolve_bins)");
        }
        let centre_values: Vec<f32> = match levels.count() {
            Some(l) => (0..l).map(|i| scale.level_value(i, l)).collect(),
            None => Vec::new(),
        };
        let centres = match levels.count() {
            Some(l) => Some(Tensor::from_vec(centre_values.clone(), l, &Device::Cpu)?),
            None => None,
        };
        Ok(Head { levels, scale, centres, centre_values })
    }

    /// Network outputs per prediction: L logits, or 1 value.
    pub fn width(&self) -> usize {
        self.levels.count().unwrap_or(1)
    }

    /// Expected feedback from raw outputs `(n, m · width)` → `(n, m)`:
    /// Σ_ℓ softmax(logits)_ℓ · centre_ℓ for levels, the value itself for continuous feedback.
    pub fn expected(&self, out: &Tensor, m: usize) -> Result<Tensor> {
        let n = out.dim(0)?;
        match &self.centres {
            Some(c) => {
                let p = candle_nn::ops::softmax(&out.reshape((n, m, self.width()))?, D::Minus1)?;
                p.broadcast_mul(&c.reshape((1, 1, self.width()))?)?.sum(D::Minus1)
            }
            None => out.reshape((n, m)),
        }
    }

    /// The supervised loss of chosen predictions `(b, width)` against the batch's feedback.
    pub fn loss(&self, chosen: &Tensor, batch: &Batch) -> Result<Tensor> {
        match self.levels.count() {
            Some(_) => {
                let target = Tensor::from_slice(&batch.level, batch.size, &Device::Cpu)?;
                candle_nn::loss::cross_entropy(chosen, &target)
            }
            None => {
                let target = Tensor::from_slice(&batch.value, (batch.size, 1), &Device::Cpu)?;
                candle_nn::loss::mse(chosen, &target)
            }
        }
    }

    /// [`Self::loss`] and its gradient on plain buffers: `chosen` is `rows × width` (row-major),
    /// `d_chosen` gets ∂loss/∂chosen. Cross-entropy through a max-shifted log-softmax, MSE
    /// against the feedback value, both averaged over the rows (as candle's losses).
    pub(crate) fn loss_and_grad(&self, chosen: &[f32], batch: &Batch, d_chosen: &mut [f32]) -> f32 {
        let rows = batch.size;
        let inv_rows = 1.0 / rows as f32;
        match self.levels.count() {
            Some(width) => {
                let mut log_likelihood = 0.0f32;
                for ((logits, grad), &target) in
                    chosen.chunks_exact(width).zip(d_chosen.chunks_exact_mut(width)).zip(&batch.level)
                {
                    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let sum_exp: f32 = logits.iter().map(|&z| (z - max).exp()).sum();
                    log_likelihood += (logits[target as usize] - max) - sum_exp.ln();
                    for (l, (g, &z)) in grad.iter_mut().zip(logits).enumerate() {
                        let p = (z - max).exp() / sum_exp;
                        *g = (p - if l == target as usize { 1.0 } else { 0.0 }) * inv_rows;
                    }
                }
                log_likelihood * -inv_rows
            }
            None => {
                let mut sum_sq = 0.0f32;
                for ((g, &c), &v) in d_chosen.iter_mut().zip(chosen).zip(&batch.value) {
                    let e = c - v;
                    sum_sq += e * e;
                    *g = 2.0 * e * inv_rows;
                }
                sum_sq * inv_rows
            }
        }
    }

    /// [`Self::expected`] of one prediction per row (`out` is `rows × width`) on plain buffers,
    /// with its Jacobian: `values[r]` = E[F], `d_out[r·width + ℓ]` = ∂E[F]_r/∂out_{r,ℓ}
    /// (p_ℓ (c_ℓ − E[F]) for levels, 1 for a scalar).
    pub(crate) fn expected_and_jacobian(&self, out: &[f32], values: &mut Vec<f32>, d_out: &mut Vec<f32>) {
        let width = self.width();
        values.clear();
        d_out.clear();
        match self.levels.count() {
            Some(_) => {
                let centres = &self.centre_values;
                for logits in out.chunks_exact(width) {
                    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let first = d_out.len();
                    d_out.extend(logits.iter().map(|&z| (z - max).exp()));
                    let sum: f32 = d_out[first..].iter().sum();
                    let mut value = 0.0;
                    for (p, c) in d_out[first..].iter_mut().zip(centres) {
                        *p /= sum;
                        value += *p * c;
                    }
                    for (p, c) in d_out[first..].iter_mut().zip(centres) {
                        *p *= c - value;
                    }
                    values.push(value);
                }
            }
            None => {
                values.extend_from_slice(out);
                d_out.resize(out.len(), 1.0);
            }
        }
    }
}
