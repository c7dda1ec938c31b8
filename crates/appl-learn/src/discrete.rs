//! Discrete APPLE: F_φ(x) predicts the feedback for every set of a parameter library at once
//! (a DQN-like head), and the policy picks argmax_k E[F_φ(x)_k], with ε-greedy exploration while
//! learning.

use crate::dataset::Batch;
use crate::head::Head;
use crate::nets::{Mlp, Vars, matrix};
use crate::observation::OBS_DIM;
use crate::optim::Adam;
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
        Ok(DiscreteApple { sets, head, vars, net, opt })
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

    /// One gradient step on [`Self::loss`].
    pub fn update(&mut self, batch: &Batch) -> Result<f32> {
        let loss = self.loss(batch)?;
        self.opt.backward_step(&loss)?;
        loss.to_scalar::<f32>()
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
