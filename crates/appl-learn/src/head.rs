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
}

impl Head {
    pub fn new(levels: Levels, scale: FeedbackScale) -> Result<Head> {
        let centres = match levels.count() {
            Some(l) => {
                let c: Vec<f32> = (0..l).map(|i| scale.level_value(i, l)).collect();
                Some(Tensor::from_vec(c, l, &Device::Cpu)?)
            }
            None => None,
        };
        Ok(Head { levels, scale, centres })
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
}
