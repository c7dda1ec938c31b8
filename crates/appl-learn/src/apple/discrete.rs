//! Discrete APPLE: F_φ(x) predicts the feedback for every set of a parameter library at once
//! (a DQN-like head), and the policy picks argmax_k E[F_φ(x)_k], with ε-greedy exploration while
//! learning.

use crate::apple::head::Head;
use crate::dataset::Batch;
use crate::nn::dense::{self, InputGrad, Params, Tape};
use crate::nn::nets::{Mlp, Vars, matrix};
use crate::nn::optim::Adam;
use crate::observation::OBS_DIM;
use candle_core::{Device, Result, Tensor};
use candle_nn::{Optimizer, ParamsAdamW};
use rand::Rng;

/// F_φ for a K-set library, with its optimiser.
pub struct DiscreteApple {
    pub sets: usize,
    pub head: Head,
    pub vars: Vars,
    net: Mlp,
    opt: Adam,
    scratch: Scratch,
}

/// The hand-written update's buffers, reused from update to update.
#[derive(Default)]
struct Scratch {
    tape: Tape,
    grads: Vec<Vec<f32>>,
    d_out: Vec<f32>,
    chosen: Vec<f32>,
    d_chosen: Vec<f32>,
    unused: Vec<f32>,
}

/// A frozen copy of F_φ that collectors read while the learner trains.
#[derive(Clone)]
pub struct DiscretePolicy {
    pub sets: usize,
    pub head: Head,
    net: Mlp,
}

pub(crate) fn adam(vars: Vec<candle_core::Var>, lr: f64) -> Result<Adam> {
    Adam::new(vars, ParamsAdamW { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 })
}

impl DiscreteApple {
    /// MLP OBS_DIM → hidden… → K · width.
    pub fn new(sets: usize, head: Head, hidden: &[usize], lr: f64, rng: &mut impl Rng) -> Result<Self> {
        let mut vars = Vars::default();
        let sizes: Vec<usize> =
            std::iter::once(OBS_DIM).chain(hidden.iter().copied()).chain([sets * head.width()]).collect();
        let net = Mlp::new("feedback", &sizes, rng, &mut vars)?;
        let opt = adam(vars.all(), lr)?;
        let scratch = Scratch { grads: dense::zero_grads(&net), ..Default::default() };
        Ok(DiscreteApple { sets, head, vars, net, opt, scratch })
    }

    /// The supervised loss of the *chosen* set's predictions on a batch (the other heads get
    /// no gradient: their feedback was not observed).
    pub fn loss(&self, batch: &Batch) -> Result<Tensor> {
        let (b, w) = (batch.size, self.head.width());
        let x = matrix(batch.x.clone(), b, OBS_DIM)?;
        let out = self.net.forward(&x)?.reshape((b, self.sets, w))?;
        let set = Tensor::from_slice(&batch.set, (b, 1, 1), &Device::Cpu)?.broadcast_as((b, 1, w))?.contiguous()?;
        let chosen = out.gather(&set, 1)?.reshape((b, w))?;
        self.head.loss(&chosen, batch)
    }

    /// One gradient step on [`Self::loss`], with the hand-written passes of `dense` (the same
    /// step as [`Self::update_autodiff`] to rounding, tested); returns the loss.
    pub(crate) fn optimizers(&self) -> Vec<(&'static str, &Adam)> {
        vec![("feedback", &self.opt)]
    }

    /// Its optimiser, named for [`crate::policy::LearnerState`].
    pub(crate) fn optimizers_mut(&mut self) -> Vec<(&'static str, &mut Adam)> {
        vec![("feedback", &mut self.opt)]
    }

    pub fn update(&mut self, batch: &Batch) -> Result<f32> {
        let (b, w, sets) = (batch.size, self.head.width(), self.sets);
        let s = &mut self.scratch;
        let loss = {
            let params = Params::of(&self.net);
            let layers = params.layers()?;
            s.tape.forward(&layers, &batch.x, b);
            let out = s.tape.output();
            s.chosen.clear();
            for (row, &set) in out.chunks_exact(sets * w).zip(&batch.set) {
                s.chosen.extend_from_slice(&row[set as usize * w..][..w]);
            }
            s.d_chosen.resize(b * w, 0.0);
            let loss = self.head.loss_and_grad(&s.chosen, batch, &mut s.d_chosen);
            // The other sets' heads get no gradient.
            s.d_out.clear();
            s.d_out.resize(b * sets * w, 0.0);
            for ((row, &set), d) in s.d_out.chunks_exact_mut(sets * w).zip(&batch.set).zip(s.d_chosen.chunks_exact(w)) {
                row[set as usize * w..][..w].copy_from_slice(d);
            }
            s.tape.backward(&layers, &batch.x, &s.d_out, Some(&mut s.grads), &InputGrad::None, &mut s.unused);
            loss
        };
        self.opt.step_slices(&s.grads.iter().map(Vec::as_slice).collect::<Vec<_>>())?;
        Ok(loss)
    }

    /// The reference step: [`Self::loss`] through candle's autodiff.
    pub fn update_autodiff(&mut self, batch: &Batch) -> Result<f32> {
        let loss = self.loss(batch)?;
        self.opt.backward_step(&loss)?;
        loss.to_scalar::<f32>()
    }

    /// Floating-point operations of one [`Self::update`] on a batch of `rows` (the matrix
    /// products, a multiply and an add per term; the elementwise work is a few hundredth of it).
    pub fn flops_per_update(&self, rows: usize) -> f64 {
        let sizes = self.net.sizes();
        dense::forward_flops(&sizes, rows) + dense::backward_flops(&sizes, rows, true, 0)
    }

    /// A frozen copy for acting.
    pub fn policy(&self) -> Result<DiscretePolicy> {
        let vars = self.vars.deep_copy()?;
        Ok(DiscretePolicy { sets: self.sets, head: self.head.clone(), net: self.net.rebind("feedback", &vars) })
    }

    /// Acting with the live weights (tests and small experiments).
    pub fn live_policy(&self) -> DiscretePolicy {
        DiscretePolicy { sets: self.sets, head: self.head.clone(), net: self.net.clone() }
    }
}

impl DiscretePolicy {
    /// E[F_φ(x)] for each of n observations: n × K, row-major.
    pub fn expected_feedback(&self, x: &[f32]) -> Result<Vec<f32>> {
        let n = x.len() / OBS_DIM;
        let out = self.net.forward(&matrix(x.to_vec(), n, OBS_DIM)?)?;
        self.head.expected(&out, self.sets)?.flatten_all()?.to_vec1()
    }

    /// argmax_k E[F_φ(x)_k] (the first on ties).
    pub fn greedy(&self, x: &[f32]) -> Result<usize> {
        Ok(argmax(&self.expected_feedback(x)?))
    }

    /// ε-greedy: a uniformly random set with probability ε, else the greedy one. The random
    /// numbers are drawn either way, so the stream does not depend on the network.
    pub fn act(&self, x: &[f32], epsilon: f32, rng: &mut impl Rng) -> Result<usize> {
        let explore = rng.random::<f32>() < epsilon;
        let random = rng.random_range(0..self.sets);
        if explore { Ok(random) } else { self.greedy(x) }
    }
}

pub(crate) fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dataset::random_batch;
    use crate::feedback::{FeedbackScale, Levels};
    use rand::SeedableRng;

    /// Largest |a − b| over every parameter, relative to the parameter's scale.
    pub(crate) fn weight_gap(a: &Vars, b: &Vars) -> f32 {
        a.named
            .iter()
            .zip(&b.named)
            .map(|((_, x), (_, y))| {
                let (x, y) = (
                    x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                    y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                );
                let scale = x.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max) / scale
            })
            .fold(0.0, f32::max)
    }

    #[test]
    fn the_hand_written_update_follows_the_autodiff_reference() {
        for levels in [Levels::Discrete(3), Levels::Continuous] {
            let head = Head::new(levels, FeedbackScale::default()).unwrap();
            let init = |seed| rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut fast = DiscreteApple::new(7, head.clone(), &[32, 16], 1e-3, &mut init(1)).unwrap();
            let mut reference = DiscreteApple::new(7, head, &[32, 16], 1e-3, &mut init(1)).unwrap();
            let mut rng = init(2);
            for step in 0..40 {
                let batch = random_batch(24, 7, 3, &mut rng);
                let (a, b) = (fast.update(&batch).unwrap(), reference.update_autodiff(&batch).unwrap());
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{levels:?} step {step}: loss {a} vs {b}");
            }
            let gap = weight_gap(&fast.vars, &reference.vars);
            assert!(gap < 1e-4, "{levels:?}: weights {gap} apart after 40 steps");
        }
    }
}
