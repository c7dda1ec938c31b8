//! TD3 (Fujimoto, van Hoof, Meger 2018) with n-step returns, as APPLR uses it:
//!
//!   target:  ã = clip(π′(s′) + clip(N(0, σ̃), −c, c), −1, 1)
//!            y = R⁽ⁿ⁾ + γᵏ (1 − done) · min(Q′₁(s′, ã), Q′₂(s′, ã))
//!   critics: min Σ_i (Q_i(s, a) − y)²
//!   actor:   every `policy_delay` critic steps, max Q₁(s, π(s)), then every target moves
//!            θ′ ← τ θ + (1 − τ) θ′.
//!
//! Actions live in [−1, 1]^d (tanh output); the caller maps them to its box. Everything here is
//! plain computation on flat buffers; nothing knows about robots.

use crate::apple::continuous::concat_columns;
use crate::apple::discrete::adam;
use crate::nn::dense::{self, InputGrad, Params, Tape};
use crate::nn::nets::{Mlp, Vars, matrix};
use crate::nn::optim::Adam;
use crate::nn::simd::multiversion;
use candle_core::{CpuStorage, InplaceOp1, Layout, Result, Tensor};
use candle_nn::Optimizer;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// TD3's settings (defaults: the APPLR 2022 code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Td3Config {
    pub hidden: Vec<usize>,
    pub gamma: f64,
    pub n_step: usize,
    pub tau: f64,
    pub policy_noise: f64,
    pub noise_clip: f64,
    pub policy_delay: u64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub batch_size: usize,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            hidden: vec![512, 512],
            gamma: 0.95,
            n_step: 4,
            tau: 0.005,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            actor_lr: 1e-5,
            critic_lr: 2e-5,
            batch_size: 128,
        }
    }
}

impl Td3Config {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.hidden.is_empty() || self.hidden.iter().any(|&h| h == 0 || h > 65536) {
            return Err(format!("td3.hidden is {:?}, expected one or more layer widths in 1..=65536", self.hidden));
        }
        let unit = [("td3.gamma", self.gamma), ("td3.tau", self.tau)];
        for (name, v) in unit {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(format!("{name} is {v}, expected a number in (0, 1]"));
            }
        }
        for (name, v) in [("td3.policy_noise", self.policy_noise), ("td3.noise_clip", self.noise_clip)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} is {v}, expected a finite number ≥ 0"));
            }
        }
        for (name, v) in [("td3.actor_lr", self.actor_lr), ("td3.critic_lr", self.critic_lr)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} is {v}, expected a finite number > 0"));
            }
        }
        if self.n_step == 0 || self.n_step > 1000 {
            return Err(format!("td3.n_step is {}, expected 1..=1000", self.n_step));
        }
        if self.policy_delay == 0 || self.batch_size == 0 {
            return Err("td3.policy_delay and td3.batch_size must be at least 1".into());
        }
        Ok(())
    }
}

/// One stored n-step transition.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    /// R⁽ᵏ⁾ = Σ_{i<k} γⁱ r_{t+i}.
    pub ret: f32,
    pub next_obs: Vec<f32>,
    /// γᵏ, or 0 when the episode terminated within the k steps.
    pub discount: f32,
}

/// A transition as a checkpoint's replay chunk stores it: obs, action, return, next obs and
/// discount, all f32 little-endian; the header's sizes are the observation and action widths.
impl crate::chunks::ChunkRecord for Transition {
    const MAGIC: [u8; 8] = *b"appl-rb1";

    fn dims(&self) -> [u32; 2] {
        [self.obs.len() as u32, self.action.len() as u32]
    }

    fn record_len([obs, act]: [u32; 2]) -> usize {
        4 * (2 * obs as usize + act as usize + 2)
    }

    fn encode(&self, out: &mut Vec<u8>) {
        for v in self.obs.iter().chain(&self.action).chain([&self.ret]).chain(&self.next_obs).chain([&self.discount]) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn decode(record: &[u8], [obs, act]: [u32; 2]) -> std::result::Result<Transition, String> {
        let mut r = crate::chunks::Fields::new(record);
        let mut take = |n: u32| (0..n).map(|_| r.f32()).collect::<Vec<f32>>();
        let (o, a, ret, next, discount) = (take(obs), take(act), take(1), take(obs), take(1));
        Ok(Transition { obs: o, action: a, ret: ret[0], next_obs: next, discount: discount[0] })
    }
}

/// Turns a stream of one-step transitions into n-step ones.
#[derive(Clone, Debug)]
pub struct NStep {
    n: usize,
    gamma: f64,
    window: VecDeque<(Vec<f32>, Vec<f32>, f64)>,
}

impl NStep {
    pub fn new(n: usize, gamma: f64) -> NStep {
        NStep { n: n.max(1), gamma, window: VecDeque::new() }
    }

    /// Adds (s_t, a_t, r_t, s_{t+1}); `terminal` when s_{t+1} ends the episode. Returns the
    /// transitions that are now complete: the oldest once n steps are in, and on termination
    /// every pending one (with discount 0: nothing is bootstrapped past the end).
    pub fn push(
        &mut self,
        obs: Vec<f32>,
        action: Vec<f32>,
        reward: f64,
        next_obs: &[f32],
        terminal: bool,
    ) -> Vec<Transition> {
        self.window.push_back((obs, action, reward));
        let mut out = Vec::new();
        let emit = |w: &VecDeque<(Vec<f32>, Vec<f32>, f64)>, discount: f32| {
            let ret = w.iter().enumerate().map(|(i, s)| self.gamma.powi(i as i32) * s.2).sum::<f64>();
            Transition {
                obs: w[0].0.clone(),
                action: w[0].1.clone(),
                ret: ret as f32,
                next_obs: next_obs.to_vec(),
                discount,
            }
        };
        if terminal {
            while !self.window.is_empty() {
                out.push(emit(&self.window, 0.0));
                self.window.pop_front();
            }
        } else if self.window.len() == self.n {
            out.push(emit(&self.window, self.gamma.powi(self.n as i32) as f32));
            self.window.pop_front();
        }
        out
    }

    /// Forgets a window cut short without termination (an episode abandoned mid-way).
    pub fn clear(&mut self) {
        self.window.clear();
    }
}

/// A ring buffer of transitions in flat arrays.
pub struct Replay {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    ret: Vec<f32>,
    next_obs: Vec<f32>,
    discount: Vec<f32>,
}

/// A minibatch of transitions.
pub struct Td3Batch {
    pub size: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub ret: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub discount: Vec<f32>,
}

impl Replay {
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Replay {
        let capacity = capacity.max(1);
        Replay {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            obs: Vec::new(),
            action: Vec::new(),
            ret: Vec::new(),
            next_obs: Vec::new(),
            discount: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores `t`; a transition with a non-finite number is refused (it would poison every
    /// later update), naming what was wrong.
    pub fn push(&mut self, t: &Transition) -> std::result::Result<(), String> {
        if t.obs.len() != self.obs_dim || t.next_obs.len() != self.obs_dim || t.action.len() != self.act_dim {
            return Err(format!(
                "transition of widths obs {} / next {} / action {}, the buffer holds {} / {} / {}",
                t.obs.len(),
                t.next_obs.len(),
                t.action.len(),
                self.obs_dim,
                self.obs_dim,
                self.act_dim
            ));
        }
        let bad =
            |name: &str, v: &[f32]| v.iter().position(|x| !x.is_finite()).map(|i| format!("{name}[{i}] is {}", v[i]));
        if let Some(m) = bad("obs", &t.obs)
            .or_else(|| bad("next_obs", &t.next_obs))
            .or_else(|| bad("action", &t.action))
            .or_else(|| bad("return", &[t.ret]))
            .or_else(|| bad("discount", &[t.discount]))
        {
            return Err(format!("a transition with a non-finite value: {m}"));
        }
        if self.len < self.capacity {
            self.obs.extend_from_slice(&t.obs);
            self.action.extend_from_slice(&t.action);
            self.ret.push(t.ret);
            self.next_obs.extend_from_slice(&t.next_obs);
            self.discount.push(t.discount);
            self.len += 1;
        } else {
            let i = self.next;
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[i * o..(i + 1) * o].copy_from_slice(&t.obs);
            self.action[i * a..(i + 1) * a].copy_from_slice(&t.action);
            self.ret[i] = t.ret;
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(&t.next_obs);
            self.discount[i] = t.discount;
        }
        self.next = (self.next + 1) % self.capacity;
        Ok(())
    }

    /// `size` transitions drawn uniformly with replacement.
    pub fn batch(&self, size: usize, rng: &mut impl Rng) -> Td3Batch {
        let (o, a) = (self.obs_dim, self.act_dim);
        let mut b = Td3Batch {
            size,
            obs: Vec::with_capacity(size * o),
            action: Vec::with_capacity(size * a),
            ret: Vec::with_capacity(size),
            next_obs: Vec::with_capacity(size * o),
            discount: Vec::with_capacity(size),
        };
        for _ in 0..size {
            let i = rng.random_range(0..self.len);
            b.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            b.action.extend_from_slice(&self.action[i * a..(i + 1) * a]);
            b.ret.push(self.ret[i]);
            b.next_obs.extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            b.discount.push(self.discount[i]);
        }
        b
    }
}

/// Actor, twin critics, their targets and optimisers.
pub struct Td3 {
    pub config: Td3Config,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Every tensor, targets included (a checkpoint resumes exactly).
    pub vars: Vars,
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
    target_actor: Mlp,
    target_q1: Mlp,
    target_q2: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    /// Critic steps taken.
    pub steps: u64,
    scratch: Scratch,
}

/// The hand-written update's buffers, reused from update to update.
#[derive(Default)]
struct Scratch {
    tapes: [Tape; 3],
    q1_grads: Vec<Vec<f32>>,
    q2_grads: Vec<Vec<f32>>,
    actor_grads: Vec<Vec<f32>>,
    /// Critic input rows [s | a].
    input: Vec<f32>,
    action: Vec<f32>,
    target: Vec<f32>,
    d_q1: Vec<f32>,
    d_q2: Vec<f32>,
    d_action: Vec<f32>,
    unused: Vec<f32>,
}

/// What one update measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Td3Stats {
    pub critic_loss: f32,
    /// NaN on steps without an actor update.
    pub actor_loss: f32,
    pub q_mean: f32,
}

/// The deployed actor.
#[derive(Clone)]
pub struct Td3Actor {
    pub obs_dim: usize,
    pub act_dim: usize,
    actor: Mlp,
}

impl Td3Actor {
    /// π(s) ∈ [−1, 1]^d for one observation.
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>> {
        self.actor.forward(&matrix(obs.to_vec(), 1, self.obs_dim)?)?.tanh()?.flatten_all()?.to_vec1()
    }
}

fn mse(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)?.sqr()?.mean_all()
}

impl Td3 {
    /// Networks drawn from `rng`; each target starts equal to its network.
    pub fn new(config: Td3Config, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Result<Td3> {
        let mut vars = Vars::default();
        let sizes = |input: usize, output: usize| -> Vec<usize> {
            std::iter::once(input).chain(config.hidden.iter().copied()).chain([output]).collect()
        };
        let actor = Mlp::new("actor", &sizes(obs_dim, act_dim), rng, &mut vars)?;
        // Q₁ also scores the actor's action, so gradients must reach its input.
        let q1 = Mlp::new("q1", &sizes(obs_dim + act_dim, 1), rng, &mut vars)?.with_input_grad();
        let q2 = Mlp::new("q2", &sizes(obs_dim + act_dim, 1), rng, &mut vars)?;
        let actor_opt = adam(vars.with_prefix("actor."), config.actor_lr)?;
        let mut critic_vars = vars.with_prefix("q1.");
        critic_vars.extend(vars.with_prefix("q2."));
        let critic_opt = adam(critic_vars, config.critic_lr)?;
        // Targets: copies under their own names.
        let copies: Vec<(String, candle_core::Var)> = vars
            .named
            .iter()
            .map(|(n, v)| Ok((format!("target_{n}"), candle_core::Var::from_tensor(&v.as_tensor().copy()?)?)))
            .collect::<Result<_>>()?;
        vars.named.extend(copies);
        let target_actor = actor.rebind("target_actor", &vars);
        let target_q1 = q1.rebind("target_q1", &vars);
        let target_q2 = q2.rebind("target_q2", &vars);
        let scratch = Scratch {
            q1_grads: dense::zero_grads(&q1),
            q2_grads: dense::zero_grads(&q2),
            actor_grads: dense::zero_grads(&actor),
            ..Default::default()
        };
        Ok(Td3 {
            config,
            obs_dim,
            act_dim,
            vars,
            actor,
            q1,
            q2,
            target_actor,
            target_q1,
            target_q2,
            actor_opt,
            critic_opt,
            steps: 0,
            scratch,
        })
    }

    /// One critic step, and every `policy_delay` steps an actor step and the target updates,
    /// with the hand-written passes of `dense` (the same steps as [`Self::update_autodiff`] to
    /// rounding, and the same random numbers, tested).
    /// A copy of everything its next update depends on (weights and targets, both optimisers'
    /// moments, the critic step count that schedules the delayed actor updates).
    pub fn state(&self) -> Result<crate::policy::LearnerState> {
        let mut tensors = std::collections::HashMap::new();
        for (name, var) in &self.vars.named {
            tensors.insert(format!("weights.{name}"), var.as_tensor().copy()?);
        }
        let mut steps = std::collections::BTreeMap::new();
        steps.insert("actor".to_string(), self.actor_opt.export("adam.actor", &mut tensors)?);
        steps.insert("critic".to_string(), self.critic_opt.export("adam.critic", &mut tensors)?);
        steps.insert("critic_steps".to_string(), self.steps);
        Ok(crate::policy::LearnerState { tensors, steps })
    }

    /// Continues from [`Td3::state`] of an agent of the same shape.
    pub fn restore(&mut self, state: &crate::policy::LearnerState) -> std::result::Result<(), String> {
        let weights: std::collections::HashMap<String, Tensor> = state
            .tensors
            .iter()
            .filter_map(|(n, t)| n.strip_prefix("weights.").map(|n| (n.to_string(), t.clone())))
            .collect();
        self.vars.load(&weights)?;
        let step =
            |name: &str| state.steps.get(name).copied().ok_or_else(|| format!("the step count `{name}` is missing"));
        self.actor_opt.import("adam.actor", &state.tensors, step("actor")?)?;
        self.critic_opt.import("adam.critic", &state.tensors, step("critic")?)?;
        self.steps = step("critic_steps")?;
        Ok(())
    }

    pub fn update(&mut self, b: &Td3Batch, rng: &mut impl Rng) -> Result<Td3Stats> {
        let c = &self.config;
        let (n, obs, act) = (b.size, self.obs_dim, self.act_dim);
        let inv_n = 1.0 / n as f32;
        let s = &mut self.scratch;
        let [t0, t1, t2] = &mut s.tapes;

        // y = R + γᵏ (1 − done) min(Q′₁, Q′₂)(s′, clip(π′(s′) + clipped noise)).
        {
            let params = Params::of(&self.target_actor);
            t0.forward(&params.layers()?, &b.next_obs, n);
        }
        s.action.clear();
        for &mu in t0.output() {
            let e: f64 = rng.sample(StandardNormal);
            let noise = (e * c.policy_noise).clamp(-c.noise_clip, c.noise_clip) as f32;
            s.action.push((mu.tanh() + noise).clamp(-1.0, 1.0));
        }
        concat_columns(&b.next_obs, obs, &s.action, act, &mut s.input);
        for (net, tape) in [(&self.target_q1, &mut *t1), (&self.target_q2, &mut *t2)] {
            let params = Params::of(net);
            tape.forward(&params.layers()?, &s.input, n);
        }
        s.target.clear();
        for (((&q1, &q2), &r), &d) in t1.output().iter().zip(t2.output()).zip(&b.ret).zip(&b.discount) {
            s.target.push(r + d * q1.min(q2));
        }

        // Critics: Σ_i mean (Q_i(s, a) − y)².
        concat_columns(&b.obs, obs, &b.action, act, &mut s.input);
        let (mut critic_loss, mut q_sum) = (0.0f32, 0.0f32);
        for (net, tape, d_q, grads, first) in [
            (&self.q1, &mut *t1, &mut s.d_q1, &mut s.q1_grads, true),
            (&self.q2, &mut *t2, &mut s.d_q2, &mut s.q2_grads, false),
        ] {
            let params = Params::of(net);
            let layers = params.layers()?;
            tape.forward(&layers, &s.input, n);
            d_q.clear();
            let mut sum_sq = 0.0f32;
            for (&q, &y) in tape.output().iter().zip(&s.target) {
                let e = q - y;
                sum_sq += e * e;
                d_q.push(2.0 * e * inv_n);
                if first {
                    q_sum += q;
                }
            }
            critic_loss += sum_sq * inv_n;
            tape.backward(&layers, &s.input, d_q, Some(grads.as_mut_slice()), &InputGrad::None, &mut s.unused);
        }
        let critic_grads: Vec<&[f32]> = s.q1_grads.iter().chain(&s.q2_grads).map(Vec::as_slice).collect();
        self.critic_opt.step_slices(&critic_grads)?;
        self.steps += 1;
        let mut stats = Td3Stats { critic_loss, actor_loss: f32::NAN, q_mean: q_sum * inv_n };

        if self.steps.is_multiple_of(c.policy_delay) {
            // Actor: max Q₁(s, π(s)) through the updated Q₁; only the action columns of ∂Q₁/∂input.
            let actor_params = Params::of(&self.actor);
            let actor_layers = actor_params.layers()?;
            t0.forward(&actor_layers, &b.obs, n);
            s.action.clear();
            s.action.extend(t0.output().iter().map(|v| v.tanh()));
            concat_columns(&b.obs, obs, &s.action, act, &mut s.input);
            {
                let params = Params::of(&self.q1);
                let layers = params.layers()?;
                t1.forward(&layers, &s.input, n);
                stats.actor_loss = -(t1.output().iter().sum::<f32>() * inv_n);
                s.d_q1.clear();
                s.d_q1.resize(n, -inv_n);
                let columns = InputGrad::Columns(obs..obs + act);
                t1.backward(&layers, &s.input, &s.d_q1, None, &columns, &mut s.d_action);
            }
            for (d, &a) in s.d_action.iter_mut().zip(&s.action) {
                *d *= 1.0 - a * a;
            }
            let grads = Some(s.actor_grads.as_mut_slice());
            t0.backward(&actor_layers, &b.obs, &s.d_action, grads, &InputGrad::None, &mut s.unused);
            drop(actor_layers);
            drop(actor_params);
            self.actor_opt.step_slices(&s.actor_grads.iter().map(Vec::as_slice).collect::<Vec<_>>())?;
            self.soft_update_in_place()?;
        }
        Ok(stats)
    }

    /// Floating-point operations of one [`Self::update`] on a batch of `rows`, averaged over
    /// the `policy_delay` steps of a cycle (the matrix products, a multiply and an add per term):
    /// the target actor and both target critics forward; both critics forward and backward
    /// without ∂L/∂input; then, once a cycle, the actor forward and backward and Q₁ forward
    /// with a backward pass to the action columns only.
    pub fn flops_per_update(&self, rows: usize) -> f64 {
        let (actor, critic) = (self.actor.sizes(), self.q1.sizes());
        let critic_step = dense::forward_flops(&actor, rows)
            + 4.0 * dense::forward_flops(&critic, rows)
            + 2.0 * dense::backward_flops(&critic, rows, true, 0);
        let actor_step = dense::forward_flops(&actor, rows)
            + dense::backward_flops(&actor, rows, true, 0)
            + dense::forward_flops(&critic, rows)
            + dense::backward_flops(&critic, rows, false, self.act_dim);
        critic_step + actor_step / self.config.policy_delay as f64
    }

    /// θ′ ← τ θ + (1 − τ) θ′ for every target, written into the targets' storage.
    fn soft_update_in_place(&self) -> Result<()> {
        let tau = self.config.tau;
        for (name, target) in self.vars.named.iter().filter(|(n, _)| n.starts_with("target_")) {
            let source = &self.vars.named.iter().find(|(n, _)| *n == name["target_".len()..]).expect("paired").1;
            let (storage, layout) = source.storage_and_layout();
            let (candle_core::Storage::Cpu(CpuStorage::F32(data)), Some((start, end))) =
                (&*storage, layout.contiguous_offsets())
            else {
                candle_core::bail!("td3: parameters must be contiguous f32 on the CPU")
            };
            target.as_tensor().inplace_op1(&SoftUpdate { source: &data[start..end], tau })?;
        }
        Ok(())
    }

    /// The reference step, through candle's autodiff.
    pub fn update_autodiff(&mut self, b: &Td3Batch, rng: &mut impl Rng) -> Result<Td3Stats> {
        let c = &self.config;
        let n = b.size;
        let s = matrix(b.obs.clone(), n, self.obs_dim)?;
        let a = matrix(b.action.clone(), n, self.act_dim)?;
        let s2 = matrix(b.next_obs.clone(), n, self.obs_dim)?;
        let r = matrix(b.ret.clone(), n, 1)?;
        let d = matrix(b.discount.clone(), n, 1)?;
        let noise: Vec<f32> = (0..n * self.act_dim)
            .map(|_| {
                let e: f64 = rng.sample(StandardNormal);
                (e * c.policy_noise).clamp(-c.noise_clip, c.noise_clip) as f32
            })
            .collect();
        let a2 = (self.target_actor.forward(&s2)?.tanh()? + matrix(noise, n, self.act_dim)?)?.clamp(-1f32, 1f32)?;
        let sa2 = Tensor::cat(&[&s2, &a2], 1)?;
        let q_next = self.target_q1.forward(&sa2)?.minimum(&self.target_q2.forward(&sa2)?)?;
        let y = (r + d.mul(&q_next)?)?.detach();
        let sa = Tensor::cat(&[&s, &a], 1)?;
        let q1 = self.q1.forward(&sa)?;
        let critic_loss = (mse(&q1, &y)? + mse(&self.q2.forward(&sa)?, &y)?)?;
        self.critic_opt.backward_step(&critic_loss)?;
        self.steps += 1;
        let mut stats = Td3Stats {
            critic_loss: critic_loss.to_scalar()?,
            actor_loss: f32::NAN,
            q_mean: q1.mean_all()?.to_scalar()?,
        };
        if self.steps.is_multiple_of(c.policy_delay) {
            let pi = self.actor.forward(&s)?.tanh()?;
            let actor_loss = self.q1.forward(&Tensor::cat(&[&s, &pi], 1)?)?.mean_all()?.neg()?;
            // The actor optimiser holds only π's tensors: the critics stay put.
            self.actor_opt.backward_step(&actor_loss)?;
            stats.actor_loss = actor_loss.to_scalar()?;
            self.soft_update()?;
        }
        Ok(stats)
    }

    fn soft_update(&self) -> Result<()> {
        let tau = self.config.tau;
        for (name, target) in self.vars.named.iter().filter(|(n, _)| n.starts_with("target_")) {
            let source = &self.vars.named.iter().find(|(n, _)| *n == name["target_".len()..]).expect("paired").1;
            let mixed = ((source.as_tensor() * tau)? + (target.as_tensor() * (1.0 - tau))?)?;
            target.set(&mixed)?;
        }
        Ok(())
    }

    /// A frozen copy of the actor.
    pub fn actor(&self) -> Result<Td3Actor> {
        let vars = self.vars.deep_copy()?;
        Ok(Td3Actor { obs_dim: self.obs_dim, act_dim: self.act_dim, actor: self.actor.rebind("actor", &vars) })
    }
}

/// θ′ ← τ θ + (1 − τ) θ′ in place, in the f32 steps of candle's `(θ * τ) + (θ′ * (1 − τ))`
/// (each product is an affine map `x · m + 0`), so it equals [`Td3::soft_update`] bit for bit.
struct SoftUpdate<'a> {
    source: &'a [f32],
    tau: f64,
}

impl InplaceOp1 for SoftUpdate<'_> {
    fn name(&self) -> &'static str {
        "soft-update"
    }

    fn cpu_fwd(&self, storage: &mut CpuStorage, layout: &Layout) -> Result<()> {
        let (CpuStorage::F32(data), Some((start, end))) = (storage, layout.contiguous_offsets()) else {
            candle_core::bail!("soft-update: targets must be contiguous f32")
        };
        let target = &mut data[start..end];
        if target.len() != self.source.len() {
            candle_core::bail!("soft-update: {} source values for {} target values", self.source.len(), target.len())
        }
        polyak(target, self.source, self.tau as f32, (1.0 - self.tau) as f32);
        Ok(())
    }
}

multiversion! {
    fn polyak(target: &mut [f32], source: &[f32], tau: f32, keep: f32) {
        for (t, &s) in target.iter_mut().zip(source) {
            *t = (s * tau + 0.0) + (*t * keep + 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_step_returns_of_a_hand_made_trajectory() {
        // γ = 0.5, n = 2, rewards 1, 2, 3, 4 then termination.
        let mut ns = NStep::new(2, 0.5);
        let o = |i: f32| vec![i];
        assert!(ns.push(o(0.0), vec![0.0], 1.0, &o(1.0), false).is_empty());
        let t = ns.push(o(1.0), vec![1.0], 2.0, &o(2.0), false);
        assert_eq!(t.len(), 1);
        assert_eq!((t[0].obs[0], t[0].ret, t[0].next_obs[0], t[0].discount), (0.0, 1.0 + 0.5 * 2.0, 2.0, 0.25));
        let t = ns.push(o(2.0), vec![2.0], 3.0, &o(3.0), false);
        assert_eq!((t[0].obs[0], t[0].ret, t[0].next_obs[0], t[0].discount), (1.0, 2.0 + 0.5 * 3.0, 3.0, 0.25));
        // Termination flushes the window: s2 → (3 + ½·4, done), s3 → (4, done).
        let t = ns.push(o(3.0), vec![3.0], 4.0, &o(4.0), true);
        assert_eq!(t.len(), 2);
        assert_eq!((t[0].obs[0], t[0].ret, t[0].discount), (2.0, 3.0 + 0.5 * 4.0, 0.0));
        assert_eq!((t[1].obs[0], t[1].ret, t[1].discount), (3.0, 4.0, 0.0));
        assert!(ns.push(o(9.0), vec![0.0], 1.0, &o(9.0), false).is_empty(), "a new episode starts empty");
    }

    #[test]
    fn a_transition_with_nan_is_refused_by_name() {
        let mut r = Replay::new(2, 1, 10);
        let t =
            Transition { obs: vec![0.0, f32::NAN], action: vec![0.0], ret: 1.0, next_obs: vec![0.0; 2], discount: 0.9 };
        let e = r.push(&t).unwrap_err();
        assert!(e.contains("obs[1] is NaN"), "{e}");
        assert!(r.is_empty());
        let t = Transition { obs: vec![0.0; 2], ..t };
        assert!(r.push(&t).is_ok());
    }

    #[test]
    fn the_hand_written_update_follows_the_autodiff_reference() {
        use crate::apple::discrete::tests::weight_gap;
        use rand::SeedableRng;
        let config = Td3Config {
            hidden: vec![32, 24],
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            tau: 0.05,
            batch_size: 16,
            ..Td3Config::default()
        };
        let init = |seed| rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        let (obs, act) = (20, 3);
        let mut fast = Td3::new(config.clone(), obs, act, &mut init(1)).unwrap();
        let mut reference = Td3::new(config, obs, act, &mut init(1)).unwrap();
        let mut replay = Replay::new(obs, act, 200);
        let mut data = init(2);
        for _ in 0..200 {
            let t = Transition {
                obs: (0..obs).map(|_| data.random_range(-0.5..0.5)).collect(),
                action: (0..act).map(|_| data.random_range(-1.0..1.0)).collect(),
                ret: data.random_range(-1.0..1.0),
                next_obs: (0..obs).map(|_| data.random_range(-0.5..0.5)).collect(),
                discount: if data.random_bool(0.1) { 0.0 } else { 0.95f32.powi(4) },
            };
            replay.push(&t).unwrap();
        }
        let (mut rng_fast, mut rng_reference) = (init(3), init(3));
        for step in 0..40 {
            let batch = replay.batch(16, &mut data);
            let a = fast.update(&batch, &mut rng_fast).unwrap();
            let b = reference.update_autodiff(&batch, &mut rng_reference).unwrap();
            let close = |x: f32, y: f32| (x - y).abs() <= 1e-4 * y.abs().max(1.0) || (x.is_nan() && y.is_nan());
            assert!(
                close(a.critic_loss, b.critic_loss) && close(a.actor_loss, b.actor_loss) && close(a.q_mean, b.q_mean),
                "step {step}: {a:?} vs {b:?}"
            );
        }
        assert_eq!(rng_fast.random::<u64>(), rng_reference.random::<u64>(), "the same random numbers drawn");
        let gap = weight_gap(&fast.vars, &reference.vars);
        assert!(gap < 1e-4, "weights (targets included) {gap} apart after 40 steps");
    }

    #[test]
    fn the_in_place_soft_update_equals_the_tensor_one_bit_for_bit() {
        use rand::SeedableRng;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let config = Td3Config { hidden: vec![16], tau: 0.005, ..Td3Config::default() };
        let a = Td3::new(config.clone(), 9, 2, &mut rng).unwrap();
        // Move the online networks away from their targets first.
        for (name, v) in a.vars.named.iter().filter(|(n, _)| !n.starts_with("target_")) {
            let moved =
                (v.as_tensor() + Tensor::randn(0f32, 1.0, v.shape(), &candle_core::Device::Cpu).unwrap()).unwrap();
            v.set(&moved).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let b_vars = a.vars.deep_copy().unwrap();
        let b = Td3 { vars: b_vars, ..Td3::new(config, 9, 2, &mut rng).unwrap() };
        a.soft_update_in_place().unwrap();
        b.soft_update().unwrap();
        for ((name, x), (_, y)) in a.vars.named.iter().zip(&b.vars.named) {
            let (x, y) = (
                x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            );
            assert_eq!(x, y, "{name}");
        }
    }
}
