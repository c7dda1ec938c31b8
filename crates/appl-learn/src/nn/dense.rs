//! Hand-written forward and backward passes of the ReLU MLPs of [`crate::nn::nets::Mlp`], on plain
//! f32 buffers that are reused from update to update.
//!
//! candle's autodiff builds every update from a few dozen whole-tensor operations, each with a
//! fresh allocation, and computes gradients nobody reads (the critic's weights while the actor
//! learns, the observation columns of a critic's input). A 3-layer MLP's backward pass is short
//! enough to write out: per layer `dW = δᵀ·a`, `db = Σ_rows δ`, `δ_prev = (δ·W) ⊙ [z ≥ 0]`, the
//! products on the same `gemm` kernels candle's matmul calls, one thread. The forward pass
//! computes `a·Wᵀ` into a column-major buffer (gemm then need not repack W, about twice as fast
//! on 512-wide layers) and transposes back while adding `b` and applying ReLU; it is
//! bit-identical to [`crate::nn::nets::Mlp::forward`] (tested), and the backward pass agrees with
//! candle's autodiff to rounding (each learner tests its update against the autodiff reference).

use crate::nn::nets::Mlp;
use crate::nn::simd::multiversion;
use candle_core::{CpuStorage, Layout, Result, Storage, StorageRef};
use std::ops::Range;

/// `dst (m×n) = lhs (m×k) · rhs (k×n)`; each operand as (slice, row stride, column stride).
#[allow(clippy::too_many_arguments)]
fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_strides: (usize, usize),
    lhs: &[f32],
    lhs_strides: (usize, usize),
    rhs: &[f32],
    rhs_strides: (usize, usize),
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, (rs, cs): (usize, usize)| (rows - 1) * rs + (cols - 1) * cs;
    assert!(last(m, n, dst_strides) < dst.len(), "matmul: destination too short");
    if k == 0 {
        dst.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    assert!(last(m, k, lhs_strides) < lhs.len() && last(k, n, rhs_strides) < rhs.len(), "matmul: operand too short");
    // SAFETY: every index the kernel touches, (rows − 1)·rs + (cols − 1)·cs at most, lies in its
    // slice (checked above); `dst` does not alias the operands (a `&mut` borrow).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            dst_strides.1 as isize,
            dst_strides.0 as isize,
            false,
            lhs.as_ptr(),
            lhs_strides.1 as isize,
            lhs_strides.0 as isize,
            rhs.as_ptr(),
            rhs_strides.1 as isize,
            rhs_strides.0 as isize,
            0.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// FLOPs of one `m×k · k×n` product (a multiply and an add per term).
fn product_flops(m: usize, n: usize, k: usize) -> f64 {
    2.0 * (m * n * k) as f64
}

/// A contiguous f32 tensor's elements, read through its storage guard.
fn f32_slice<'g>(storage: &'g StorageRef<'_>, layout: &Layout) -> Result<&'g [f32]> {
    let Some((start, end)) = layout.contiguous_offsets() else {
        candle_core::bail!("dense: parameter tensor is not contiguous")
    };
    match &**storage {
        Storage::Cpu(CpuStorage::F32(v)) => Ok(&v[start..end]),
        _ => candle_core::bail!("dense: parameters must be f32 on the CPU"),
    }
}

/// Read access to an MLP's parameters while a pass runs (the optimiser writes them afterwards,
/// so the guards must be dropped before its step).
pub(crate) struct Params<'a> {
    guards: Vec<(StorageRef<'a>, &'a Layout)>,
    sizes: Vec<usize>,
}

/// One layer's parameters: `weight` is `outputs × inputs`, row-major.
#[derive(Clone, Copy)]
pub(crate) struct Layer<'a> {
    pub weight: &'a [f32],
    pub bias: &'a [f32],
    pub inputs: usize,
    pub outputs: usize,
}

impl<'a> Params<'a> {
    pub fn of(mlp: &'a Mlp) -> Params<'a> {
        let guards = mlp.parameters().map(|t| t.storage_and_layout()).collect();
        Params { guards, sizes: mlp.sizes() }
    }

    pub fn layers(&self) -> Result<Vec<Layer<'_>>> {
        (0..self.sizes.len() - 1)
            .map(|i| {
                let (w, wl) = &self.guards[2 * i];
                let (b, bl) = &self.guards[2 * i + 1];
                Ok(Layer {
                    weight: f32_slice(w, wl)?,
                    bias: f32_slice(b, bl)?,
                    inputs: self.sizes[i],
                    outputs: self.sizes[i + 1],
                })
            })
            .collect()
    }
}

/// Which part of ∂L/∂input a backward pass computes.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum InputGrad {
    None,
    /// ∂L/∂x for input columns `range` only (a critic's θ inputs), `rows × range.len()`.
    Columns(Range<usize>),
}

/// The activations of one forward pass, kept for its backward pass, and the backward pass's
/// scratch. Buffers grow to the largest batch seen and are reused.
#[derive(Default)]
pub(crate) struct Tape {
    rows: usize,
    /// z_i = a_{i−1}·W_iᵀ + b_i for each layer; the last is the network's output.
    pre: Vec<Vec<f32>>,
    /// a_i = relu(z_i) for each hidden layer (the next layer's input).
    post: Vec<Vec<f32>>,
    /// ∂L/∂z_i.
    delta: Vec<Vec<f32>>,
    /// A layer's z, column-major, as the product writes it.
    transposed: Vec<f32>,
}

fn sized(buf: &mut Vec<f32>, len: usize) -> &mut [f32] {
    buf.resize(len, 0.0);
    &mut buf[..len]
}

/// Per-parameter gradients in `Mlp` order (weight then bias, layer by layer).
pub(crate) fn zero_grads(mlp: &Mlp) -> Vec<Vec<f32>> {
    mlp.parameters().map(|t| vec![0.0; t.elem_count()]).collect()
}

impl Tape {
    /// The network's output of the last forward pass, `rows × outputs`.
    pub fn output(&self) -> &[f32] {
        self.pre.last().map_or(&[], |v| v.as_slice())
    }

    /// Forward pass over `rows` inputs `x` (`rows × layers[0].inputs`, row-major).
    pub fn forward(&mut self, layers: &[Layer], x: &[f32], rows: usize) {
        let depth = layers.len();
        self.rows = rows;
        self.pre.resize_with(depth, Vec::new);
        self.post.resize_with(depth - 1, Vec::new);
        self.delta.resize_with(depth, Vec::new);
        for (i, l) in layers.iter().enumerate() {
            let (done, rest) = self.post.split_at_mut(i.min(depth - 1));
            let input: &[f32] = if i == 0 { x } else { &done[i - 1] };
            // gemm runs this product about twice as fast with a column-major destination (no
            // packing of W); the transpose back to row-major rides on the bias + ReLU pass.
            let zt = sized(&mut self.transposed, rows * l.outputs);
            matmul(rows, l.outputs, l.inputs, zt, (1, rows), input, (l.inputs, 1), l.weight, (1, l.inputs));
            let z = sized(&mut self.pre[i], rows * l.outputs);
            let a: &mut [f32] = if i + 1 < depth { sized(&mut rest[0], rows * l.outputs) } else { &mut [] };
            transpose_add_bias_relu(zt, rows, l.bias, z, a);
        }
    }

    /// Backward pass of the last forward pass from `d_output` = ∂L/∂output. With `grads`, writes
    /// ∂L/∂W_i and ∂L/∂b_i (overwriting); `d_input` gets the requested part of ∂L/∂x.
    pub fn backward(
        &mut self,
        layers: &[Layer],
        x: &[f32],
        d_output: &[f32],
        mut grads: Option<&mut [Vec<f32>]>,
        input_grad: &InputGrad,
        d_input: &mut Vec<f32>,
    ) {
        let rows = self.rows;
        let depth = layers.len();
        sized(&mut self.delta[depth - 1], rows * layers[depth - 1].outputs).copy_from_slice(d_output);
        for i in (0..depth).rev() {
            let l = &layers[i];
            let input: &[f32] = if i == 0 { x } else { &self.post[i - 1] };
            let (below, here) = self.delta.split_at_mut(i);
            let delta = &here[0][..rows * l.outputs];
            if let Some(g) = grads.as_deref_mut() {
                let (dw, db) = g[2 * i..2 * i + 2].split_at_mut(1);
                // ∂L/∂W = δᵀ·a (outputs × inputs).
                matmul(
                    l.outputs,
                    l.inputs,
                    rows,
                    &mut dw[0],
                    (l.inputs, 1),
                    delta,
                    (1, l.outputs),
                    input,
                    (l.inputs, 1),
                );
                column_sums(delta, &mut db[0]);
            }
            if i > 0 {
                // ∂L/∂z_{i−1} = (δ·W) ⊙ [z_{i−1} ≥ 0] (candle's ReLU passes the gradient at 0).
                let prev = sized(&mut below[i - 1], rows * l.inputs);
                matmul(rows, l.inputs, l.outputs, prev, (l.inputs, 1), delta, (l.outputs, 1), l.weight, (l.inputs, 1));
                relu_mask(prev, &self.pre[i - 1]);
            } else if let InputGrad::Columns(cols) = input_grad {
                let dx = sized(d_input, rows * cols.len());
                let w = &l.weight[cols.start..];
                matmul(rows, cols.len(), l.outputs, dx, (cols.len(), 1), delta, (l.outputs, 1), w, (l.inputs, 1));
            }
        }
    }
}

multiversion! {
    /// z = zt (column-major, `rows` per column) + b per row, row-major; then, unless `a` is
    /// empty, a = max(z, 0) (candle's ReLU). In tiles, so both sides stay in cache.
    fn transpose_add_bias_relu(zt: &[f32], rows: usize, bias: &[f32], z: &mut [f32], a: &mut [f32]) {
        const TILE: usize = 16;
        let cols = bias.len();
        for r0 in (0..rows).step_by(TILE) {
            for c0 in (0..cols).step_by(TILE) {
                for r in r0..(r0 + TILE).min(rows) {
                    for c in c0..(c0 + TILE).min(cols) {
                        z[r * cols + c] = zt[c * rows + r] + bias[c];
                    }
                }
            }
        }
        for (a, &z) in a.iter_mut().zip(z.iter()) {
            *a = z.max(0.0);
        }
    }
}

multiversion! {
    /// db = Σ_rows δ, each column summed in row order.
    fn column_sums(delta: &[f32], db: &mut [f32]) {
        db.iter_mut().for_each(|v| *v = 0.0);
        for row in delta.chunks_exact(db.len()) {
            for (d, v) in db.iter_mut().zip(row) {
                *d += v;
            }
        }
    }
}

multiversion! {
    /// δ ⊙ [z ≥ 0]: candle's ReLU passes the gradient at exactly 0.
    fn relu_mask(delta: &mut [f32], z: &[f32]) {
        for (d, &z) in delta.iter_mut().zip(z) {
            *d = if z < 0.0 { 0.0 } else { *d };
        }
    }
}

/// FLOPs of a forward pass over `rows` inputs (the products; bias and ReLU are O(rows·width)).
pub(crate) fn forward_flops(sizes: &[usize], rows: usize) -> f64 {
    sizes.windows(2).map(|w| product_flops(rows, w[1], w[0])).sum()
}

/// FLOPs of [`Tape::backward`]: with `params`, ∂L/∂W for every layer; ∂L/∂a for every hidden
/// layer; and ∂L/∂x for `input_columns` input columns.
pub(crate) fn backward_flops(sizes: &[usize], rows: usize, params: bool, input_columns: usize) -> f64 {
    let weights: f64 = if params { sizes.windows(2).map(|w| product_flops(w[1], w[0], rows)).sum() } else { 0.0 };
    let hidden: f64 = sizes.windows(2).skip(1).map(|w| product_flops(rows, w[0], w[1])).sum();
    weights + hidden + product_flops(rows, input_columns, sizes[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::nets::Vars;
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    #[test]
    fn hand_written_passes_equal_candles_forward_and_autodiff() {
        // A small odd-sized network, and the continuous critic's shape at the training batch.
        check_against_candle(13, &[37, 24, 16, 5], 30..37);
        check_against_candle(128, &[729, 128, 128, 3], 721..729);
    }

    fn check_against_candle(rows: usize, sizes: &[usize], columns: Range<usize>) {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let mut vars = Vars::default();
        let outputs = *sizes.last().unwrap();
        let mlp = Mlp::new("n", sizes, &mut rng, &mut vars).unwrap().with_input_grad();
        let x: Vec<f32> = (0..rows * sizes[0]).map(|_| rng.random_range(-1.0..1.0)).collect();
        let xt = Var::from_tensor(&Tensor::from_vec(x.clone(), (rows, sizes[0]), &Device::Cpu).unwrap()).unwrap();
        let y = mlp.forward(xt.as_tensor()).unwrap();
        // L = Σ y ⊙ c for a fixed c, so ∂L/∂y = c.
        let c: Vec<f32> = (0..rows * outputs).map(|_| rng.random_range(-1.0..1.0)).collect();
        let c_tensor = Tensor::from_vec(c.clone(), (rows, outputs), &Device::Cpu).unwrap();
        let loss = (&y * c_tensor).unwrap().sum_all().unwrap();
        let reference = loss.backward().unwrap();

        let params = Params::of(&mlp);
        let layers = params.layers().unwrap();
        let mut tape = Tape::default();
        tape.forward(&layers, &x, rows);
        assert_eq!(
            tape.output(),
            y.flatten_all().unwrap().to_vec1::<f32>().unwrap().as_slice(),
            "forward bit-identical"
        );
        let mut grads = zero_grads(&mlp);
        let mut dx = Vec::new();
        tape.backward(&layers, &x, &c, Some(&mut grads), &InputGrad::Columns(columns.clone()), &mut dx);
        for ((name, var), g) in vars.named.iter().zip(&grads) {
            let r = reference.get(var).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            assert!(max_diff(g, &r) < 1e-5, "{name}: {}", max_diff(g, &r));
        }
        let rx = reference.get(&xt).unwrap().narrow(1, columns.start, columns.len()).unwrap();
        let rx = rx.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(max_diff(&dx, &rx) < 1e-5, "dx: {}", max_diff(&dx, &rx));
    }

    #[test]
    fn flop_counts_add_up_the_products() {
        // 2·rows·(721·128 + 128·128 + 128·21) forward.
        assert_eq!(
            forward_flops(&[721, 128, 128, 21], 128),
            2.0 * 128.0 * (721.0 * 128.0 + 128.0 * 128.0 + 128.0 * 21.0)
        );
        // Weights (= forward), hidden inputs (128·128 + 128·21), 8 input columns.
        let b = backward_flops(&[729, 128, 128, 3], 128, true, 8);
        assert_eq!(
            b,
            2.0 * 128.0 * ((729.0 * 128.0 + 128.0 * 128.0 + 128.0 * 3.0) + (128.0 * 128.0 + 128.0 * 3.0) + 8.0 * 128.0)
        );
    }

    use candle_core::Var;
}
