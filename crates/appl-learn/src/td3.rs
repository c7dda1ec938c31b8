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

use crate::discrete::adam;
use crate::nets::{Mlp, Vars, matrix};
use crate::optim::Adam;
use candle_core::{Result, Tensor};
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
        })
    }

    /// One critic step, and every `policy_delay` steps an actor step and the target updates.
    pub fn update(&mut self, b: &Td3Batch, rng: &mut impl Rng) -> Result<Td3Stats> {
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
}
