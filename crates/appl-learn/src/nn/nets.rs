//! Multi-layer perceptrons on candle, with seeded initialisation (candle's own initialisers
//! draw from an unseeded generator, and every run must be a function of its seed).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, DType, Device, Layout, Result, Shape, Tensor, Var};
use rand::Rng;
use std::collections::HashMap;

/// The named trainable tensors of a model, in a fixed order.
#[derive(Clone, Default)]
pub struct Vars {
    pub named: Vec<(String, Var)>,
}

impl Vars {
    pub fn all(&self) -> Vec<Var> {
        self.named.iter().map(|(_, v)| v.clone()).collect()
    }

    pub fn with_prefix(&self, prefix: &str) -> Vec<Var> {
        self.named.iter().filter(|(n, _)| n.starts_with(prefix)).map(|(_, v)| v.clone()).collect()
    }

    /// The tensors by name, for saving.
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        self.named.iter().map(|(n, v)| (n.clone(), v.as_tensor().clone())).collect()
    }

    /// Copies saved tensors in; every name must be present with the same shape.
    pub fn load(&self, saved: &HashMap<String, Tensor>) -> std::result::Result<(), String> {
        for (name, var) in &self.named {
            let t = saved.get(name).ok_or_else(|| format!("tensor `{name}` is missing"))?;
            if t.dims() != var.dims() {
                return Err(format!("tensor `{name}` has shape {:?}, the model expects {:?}", t.dims(), var.dims()));
            }
            let t = t.to_dtype(DType::F32).map_err(|e| e.to_string())?;
            var.set(&t).map_err(|e| e.to_string())?;
        }
        if let Some(extra) = saved.keys().find(|k| !self.named.iter().any(|(n, _)| n == *k)) {
            return Err(format!("tensor `{extra}` does not belong to this model"));
        }
        Ok(())
    }

    /// An independent copy (new storage), so one copy can be read while the other trains.
    pub fn deep_copy(&self) -> Result<Vars> {
        let named = self
            .named
            .iter()
            .map(|(n, v)| Ok((n.clone(), Var::from_tensor(&v.as_tensor().copy()?)?)))
            .collect::<Result<_>>()?;
        Ok(Vars { named })
    }
}

/// x · Wᵀ for a first layer whose input needs no gradient (observations). candle's matmul
/// always computes the gradient of both operands; for the first layer that is a (batch × 721)
/// product nobody reads, about a third of the backward pass. Same forward kernel as `matmul`.
struct InputLinear;

impl CustomOp2 for InputLinear {
    fn name(&self) -> &'static str {
        "input-linear"
    }

    fn cpu_fwd(&self, x: &CpuStorage, xl: &Layout, w: &CpuStorage, wl: &Layout) -> Result<(CpuStorage, Shape)> {
        let (b, k) = xl.shape().dims2()?;
        let (n, kw) = wl.shape().dims2()?;
        if k != kw {
            candle_core::bail!("input-linear: input width {k}, weight width {kw}");
        }
        let out = x.matmul(w, (1, b, n, k), xl, &wl.transpose(0, 1)?)?;
        Ok((out, Shape::from((b, n))))
    }

    fn bwd(&self, x: &Tensor, _w: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        Ok((None, Some(grad.t()?.matmul(x)?)))
    }
}

/// Fully connected layers with ReLU between them (none after the last).
#[derive(Clone)]
pub struct Mlp {
    layers: Vec<(Tensor, Tensor)>,
    /// Whether gradients flow back into the input (the critic's θ̃ input needs them).
    input_grad: bool,
}

impl Mlp {
    /// `sizes` = [input, hidden…, output]. Weights and biases are drawn as PyTorch's `nn.Linear`
    /// does (uniform in ±1/√fan_in) from `rng`, and registered in `vars` under `prefix`.
    pub fn new(prefix: &str, sizes: &[usize], rng: &mut impl Rng, vars: &mut Vars) -> Result<Mlp> {
        let mut layers = Vec::new();
        for (i, w) in sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut draw = |n: usize| (0..n).map(|_| rng.random_range(-bound..bound)).collect::<Vec<f32>>();
            let weight = Var::from_tensor(&Tensor::from_vec(draw(fan_in * fan_out), (fan_out, fan_in), &Device::Cpu)?)?;
            let bias = Var::from_tensor(&Tensor::from_vec(draw(fan_out), fan_out, &Device::Cpu)?)?;
            layers.push((weight.as_tensor().clone(), bias.as_tensor().clone()));
            vars.named.push((format!("{prefix}.{i}.weight"), weight));
            vars.named.push((format!("{prefix}.{i}.bias"), bias));
        }
        Ok(Mlp { layers, input_grad: false })
    }

    /// Lets gradients flow into the input (for a critic whose input holds the actor's action).
    pub fn with_input_grad(mut self) -> Mlp {
        self.input_grad = true;
        self
    }

    /// The same network reading the tensors of `vars` (e.g. a deep copy) under `prefix`.
    pub fn rebind(&self, prefix: &str, vars: &Vars) -> Mlp {
        let get = |name: String| {
            vars.named.iter().find(|(n, _)| *n == name).map(|(_, v)| v.as_tensor().clone()).expect("same layout")
        };
        let layers = (0..self.layers.len())
            .map(|i| (get(format!("{prefix}.{i}.weight")), get(format!("{prefix}.{i}.bias"))))
            .collect();
        Mlp { layers, input_grad: self.input_grad }
    }

    /// The parameter tensors in `Vars` order: weight then bias, layer by layer.
    pub(crate) fn parameters(&self) -> impl Iterator<Item = &Tensor> {
        self.layers.iter().flat_map(|(w, b)| [w, b])
    }

    /// [input, hidden…, output].
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = vec![self.layers[0].0.dim(1).expect("2-D weight")];
        sizes.extend(self.layers.iter().map(|(w, _)| w.dim(0).expect("2-D weight")));
        sizes
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let xw = if i == 0 && !self.input_grad {
                h.contiguous()?.apply_op2(w, InputLinear)?
            } else {
                h.matmul(&w.t()?)?
            };
            h = xw.broadcast_add(b)?;
            if i + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}

/// A (rows × cols) f32 tensor from a flat vector.
pub fn matrix(data: Vec<f32>, rows: usize, cols: usize) -> Result<Tensor> {
    Tensor::from_vec(data, (rows, cols), &Device::Cpu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_input_layer_without_input_gradient_equals_matmul_forward_and_backward() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let mut vars = Vars::default();
        let fast = Mlp::new("n", &[37, 16, 5], &mut rng, &mut vars).unwrap();
        let reference = fast.clone().with_input_grad();
        let x = Tensor::randn(0f32, 1.0, (9, 37), &Device::Cpu).unwrap();
        let (yf, yr) = (fast.forward(&x).unwrap(), reference.forward(&x).unwrap());
        assert_eq!(yf.to_vec2::<f32>().unwrap(), yr.to_vec2::<f32>().unwrap());
        let (gf, gr) = (
            yf.sqr().unwrap().sum_all().unwrap().backward().unwrap(),
            yr.sqr().unwrap().sum_all().unwrap().backward().unwrap(),
        );
        for (name, v) in &vars.named {
            let (a, b) = (gf.get(v).unwrap(), gr.get(v).unwrap());
            let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(diff < 1e-5, "{name}: {diff}");
        }
        assert!(gf.get(&x).is_none() && gr.get(&x).is_some(), "only the reference computes dL/dx");
    }
}
