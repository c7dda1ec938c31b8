//! Adam as one fused pass per tensor.
//!
//! candle's `AdamW` builds each step from about a dozen whole-tensor operations, each allocating
//! a fresh tensor; on APPLE's small networks that was ~40 % of an update. This is the same
//! arithmetic, in the same f32 order, in one loop over plain buffers (moments kept beside the
//! optimiser), so its steps equal candle's bit for bit (tested against `candle_nn::AdamW`).

use crate::nn::simd::multiversion;
use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, InplaceOp1, Layout, Result, Var};
use candle_nn::{Optimizer, ParamsAdamW};
use std::cell::RefCell;

pub struct Adam {
    vars: Vec<Var>,
    moments: Vec<(Vec<f32>, Vec<f32>)>,
    params: ParamsAdamW,
    step_t: usize,
}

impl Optimizer for Adam {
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
        let coefficients = self.next_coefficients();
        for (var, (m, v)) in self.vars.iter().zip(&mut self.moments) {
            let Some(g) = grads.get(var) else { continue };
            let g = g.flatten_all()?.to_vec1::<f32>()?;
            var.as_tensor().inplace_op1(&AdamUpdate { grad: &g, moments: RefCell::new((m, v)), coefficients })?;
        }
        Ok(())
    }
}

impl Adam {
    /// One step from gradients given as flat buffers, one per variable in the optimiser's order
    /// (the hand-written backward passes); the same arithmetic as [`Optimizer::step`].
    pub fn step_slices(&mut self, grads: &[&[f32]]) -> Result<()> {
        if grads.len() != self.vars.len() {
            candle_core::bail!("adam: {} gradients for {} variables", grads.len(), self.vars.len())
        }
        let coefficients = self.next_coefficients();
        for ((var, (m, v)), g) in self.vars.iter().zip(&mut self.moments).zip(grads) {
            if g.len() != m.len() {
                candle_core::bail!("adam: a gradient of {} values for a variable of {}", g.len(), m.len())
            }
            var.as_tensor().inplace_op1(&AdamUpdate { grad: g, moments: RefCell::new((m, v)), coefficients })?;
        }
        Ok(())
    }

    /// Its state for an exact resume: the step count, and each variable's first and second
    /// moments as tensors named `{prefix}.m.{i}` / `{prefix}.v.{i}` (i: the variable's index).
    pub fn export(
        &self,
        prefix: &str,
        into: &mut std::collections::HashMap<String, candle_core::Tensor>,
    ) -> Result<u64> {
        for (i, (var, (m, v))) in self.vars.iter().zip(&self.moments).enumerate() {
            let shape = var.as_tensor().shape();
            into.insert(
                format!("{prefix}.m.{i}"),
                candle_core::Tensor::from_slice(m, shape, &candle_core::Device::Cpu)?,
            );
            into.insert(
                format!("{prefix}.v.{i}"),
                candle_core::Tensor::from_slice(v, shape, &candle_core::Device::Cpu)?,
            );
        }
        Ok(self.step_t as u64)
    }

    /// Restores what [`Adam::export`] saved; a missing tensor or another shape names the tensor.
    pub fn import(
        &mut self,
        prefix: &str,
        from: &std::collections::HashMap<String, candle_core::Tensor>,
        step: u64,
    ) -> std::result::Result<(), String> {
        for (i, (var, (m, v))) in self.vars.iter().zip(&mut self.moments).enumerate() {
            for (kind, into) in [("m", &mut *m), ("v", &mut *v)] {
                let name = format!("{prefix}.{kind}.{i}");
                let t = from.get(&name).ok_or_else(|| format!("tensor `{name}` is missing"))?;
                if t.dims() != var.dims() {
                    return Err(format!("tensor `{name}` has shape {:?}, expected {:?}", t.dims(), var.dims()));
                }
                *into =
                    t.flatten_all().and_then(|t| t.to_vec1::<f32>()).map_err(|e| format!("tensor `{name}`: {e}"))?;
            }
        }
        self.step_t = usize::try_from(step).map_err(|_| format!("{prefix}: step count {step} is out of range"))?;
        Ok(())
    }

    fn next_coefficients(&mut self) -> Coefficients {
        self.step_t += 1;
        let p = &self.params;
        // candle's scalar arithmetic on f32 tensors casts each factor to f32 first.
        Coefficients {
            b1: p.beta1 as f32,
            b2: p.beta2 as f32,
            one_b1: (1.0 - p.beta1) as f32,
            one_b2: (1.0 - p.beta2) as f32,
            scale_m: (1.0 / (1.0 - p.beta1.powi(self.step_t as i32))) as f32,
            scale_v: (1.0 / (1.0 - p.beta2.powi(self.step_t as i32))) as f32,
            decay: (1.0 - p.lr * p.weight_decay) as f32,
            eps: p.eps as f32,
            lr: p.lr as f32,
        }
    }
}

/// The f32 factors of one step.
#[derive(Clone, Copy)]
struct Coefficients {
    b1: f32,
    b2: f32,
    one_b1: f32,
    one_b2: f32,
    scale_m: f32,
    scale_v: f32,
    decay: f32,
    eps: f32,
    lr: f32,
}

/// One variable's step, applied in place to its storage (no copy out and back).
struct AdamUpdate<'a> {
    grad: &'a [f32],
    moments: RefCell<(&'a mut Vec<f32>, &'a mut Vec<f32>)>,
    coefficients: Coefficients,
}

impl InplaceOp1 for AdamUpdate<'_> {
    fn name(&self) -> &'static str {
        "fused-adam"
    }

    fn cpu_fwd(&self, storage: &mut CpuStorage, layout: &Layout) -> Result<()> {
        let (CpuStorage::F32(data), Some((start, end))) = (storage, layout.contiguous_offsets()) else {
            candle_core::bail!("fused-adam: variables must be contiguous f32")
        };
        let theta = &mut data[start..end];
        let (m, v) = &mut *self.moments.borrow_mut();
        if theta.len() != m.len() || self.grad.len() != m.len() {
            candle_core::bail!(
                "fused-adam: variable of {} values, moments {}, gradient {}",
                theta.len(),
                m.len(),
                self.grad.len()
            )
        }
        adam_kernel(theta, m, v, self.grad, self.coefficients);
        Ok(())
    }
}

multiversion! {
    fn adam_kernel(theta: &mut [f32], m: &mut [f32], v: &mut [f32], grad: &[f32], c: Coefficients) {
        let Coefficients { b1, b2, one_b1, one_b2, scale_m, scale_v, decay, eps, lr } = c;
        // Zipped slices: no bounds checks, so the loop vectorises.
        for (((t, m), v), &g) in theta.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(grad) {
            *m = *m * b1 + g * one_b1;
            *v = *v * b2 + (g * g) * one_b2;
            let adjusted = (*m * scale_m) / ((*v * scale_v).sqrt() + eps);
            *t = *t * decay - adjusted * lr;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Tensor};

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

    #[test]
    fn steps_from_flat_gradients_equal_steps_from_a_grad_store_bit_for_bit() {
        let dev = Device::Cpu;
        let init = [Tensor::randn(0f32, 1.0, (23, 7), &dev).unwrap(), Tensor::randn(0f32, 1.0, 7, &dev).unwrap()];
        let copy = |t: &Tensor| Var::from_tensor(&t.copy().unwrap()).unwrap();
        let (a, b): (Vec<Var>, Vec<Var>) = init.iter().map(|t| (copy(t), copy(t))).unzip();
        let params = ParamsAdamW { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
        let mut from_store = Adam::new(a.clone(), params.clone()).unwrap();
        let mut from_slices = Adam::new(b.clone(), params).unwrap();
        for step in 0..20 {
            let loss = |v: &[Var]| {
                let w = (v[0].as_tensor().sqr().unwrap() * (step as f64 + 1.0)).unwrap().sum_all().unwrap();
                (w + v[1].as_tensor().sin().unwrap().sum_all().unwrap()).unwrap()
            };
            from_store.backward_step(&loss(&a)).unwrap();
            let grads = loss(&b).backward().unwrap();
            let flat: Vec<Vec<f32>> =
                b.iter().map(|v| grads.get(v).unwrap().flatten_all().unwrap().to_vec1().unwrap()).collect();
            from_slices.step_slices(&flat.iter().map(Vec::as_slice).collect::<Vec<_>>()).unwrap();
            for (x, y) in a.iter().zip(&b) {
                let (x, y) = (
                    x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                    y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                );
                assert_eq!(x, y, "step {step}");
            }
        }
    }
}
