//! Adam as one fused pass per tensor.
//!
//! candle's `AdamW` builds each step from about a dozen whole-tensor operations, each allocating
//! a fresh tensor; on APPLE's small networks that was ~40 % of an update. This is the same
//! arithmetic, in the same f32 order, in one loop over plain buffers (moments kept beside the
//! optimiser), so its steps equal candle's bit for bit (tested against `candle_nn::AdamW`).

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use candle_nn::ParamsAdamW;

pub struct Adam {
    vars: Vec<Var>,
    moments: Vec<(Vec<f32>, Vec<f32>)>,
    params: ParamsAdamW,
    step_t: usize,
}

impl candle_nn::Optimizer for Adam {
    type Config = ParamsAdamW;

    fn new(vars: Vec<Var>, params: ParamsAdamW) -> Result<Self> {
        let moments = vars.iter().map(|v| (vec![0.0; v.elem_count()], vec![0.0; v.elem_count()])).collect();
        Ok(Adam { vars, moments, params, step_t: 0 })
    }

    fn learning_rate(&self) -> f64 {
        self.params.lr
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr;
    }

    fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step_t += 1;
        let p = &self.params;
        // candle's scalar arithmetic on f32 tensors casts each factor to f32 first.
        let (b1, b2) = (p.beta1 as f32, p.beta2 as f32);
        let (one_b1, one_b2) = ((1.0 - p.beta1) as f32, (1.0 - p.beta2) as f32);
        let scale_m = (1.0 / (1.0 - p.beta1.powi(self.step_t as i32))) as f32;
        let scale_v = (1.0 / (1.0 - p.beta2.powi(self.step_t as i32))) as f32;
        let decay = (1.0 - p.lr * p.weight_decay) as f32;
        let (eps, lr) = (p.eps as f32, p.lr as f32);
        for (var, (m, v)) in self.vars.iter().zip(&mut self.moments) {
            let Some(g) = grads.get(var) else { continue };
            let g = g.flatten_all()?.to_vec1::<f32>()?;
            let mut theta = var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            // Zipped slices: no bounds checks, so the loop vectorises.
            for (((t, m), v), &g) in theta.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(&g) {
                *m = *m * b1 + g * one_b1;
                *v = *v * b2 + (g * g) * one_b2;
                let adjusted = (*m * scale_m) / ((*v * scale_v).sqrt() + eps);
                *t = *t * decay - adjusted * lr;
            }
            var.set(&Tensor::from_vec(theta, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::Optimizer;

    #[test]
    fn fused_adam_steps_equal_candles_adamw_bit_for_bit() {
        let dev = Device::Cpu;
        let init = Tensor::randn(0f32, 1.0, (37, 11), &dev).unwrap();
        let (a, b) = (Var::from_tensor(&init).unwrap(), Var::from_tensor(&init.copy().unwrap()).unwrap());
        let params = ParamsAdamW { lr: 3e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
        let mut ours = Adam::new(vec![a.clone()], params.clone()).unwrap();
        let mut theirs = candle_nn::AdamW::new(vec![b.clone()], params).unwrap();
        let target = Tensor::randn(0f32, 1.0, (37, 11), &dev).unwrap();
        for _ in 0..25 {
            let la = (a.as_tensor() - &target).unwrap().sqr().unwrap().sum_all().unwrap();
            let lb = (b.as_tensor() - &target).unwrap().sqr().unwrap().sum_all().unwrap();
            ours.backward_step(&la).unwrap();
            theirs.backward_step(&lb).unwrap();
            let (va, vb) = (
                a.as_tensor().to_dtype(DType::F32).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                b.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            );
            assert_eq!(va, vb);
        }
    }
}
