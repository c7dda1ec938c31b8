//! Continuous APPLE: a critic F_φ(x, θ) ≈ e and an actor π_ψ(x), a tanh-squashed Gaussian over
//! the parameter box, trained as in SAC but without bootstrapping (feedback already is the value
//! of the pair):
//!
//!   critic:  min_φ  CE(F_φ(x, θ), level)  or  (F_φ(x, θ) − e)²   on the dataset's (x, θ, e)
//!   actor:   min_ψ  E_x E_{θ̃ ~ π_ψ(·|x)} [ α log π_ψ(θ̃|x) − F_φ(x, θ̃) ]   (reparameterised θ̃)
//!   α:       min_α  E[ −α (log π_ψ(θ̃|x) + H̄) ],   H̄ = −dim θ   (SAC's automatic temperature)
//!
//! θ lives in box coordinates a ∈ [−1, 1]^8; `appl_nav::params` maps it to the paper's ranges.

use crate::dataset::Batch;
use crate::discrete::adam;
use crate::head::Head;
use crate::nets::{Mlp, Vars, matrix};
use crate::observation::OBS_DIM;
use crate::optim::Adam;
use appl_nav::params::DIM;
use candle_core::{D, Device, Result, Tensor, Var};
use candle_nn::Optimizer;
use rand::Rng;
use rand_distr::StandardNormal;

const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;

/// The optimisers' settings.
#[derive(Clone, Copy, Debug)]
pub struct ContinuousRates {
    pub critic_lr: f64,
    pub actor_lr: f64,
    pub alpha_lr: f64,
    pub initial_alpha: f64,
}

/// Critic, actor and temperature, with their optimisers.
pub struct ContinuousApple {
    pub head: Head,
    pub vars: Vars,
    critic: Mlp,
    actor: Mlp,
    log_alpha: Var,
    critic_opt: Adam,
    actor_opt: Adam,
    alpha_opt: Adam,
    pub target_entropy: f64,
}

/// What one update measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContinuousStats {
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub alpha: f32,
    /// −E[log π], the policy's entropy estimate on the batch (nats).
    pub entropy: f32,
}

/// A frozen actor (and critic) for acting.
#[derive(Clone)]
pub struct ContinuousPolicy {
    pub head: Head,
    critic: Mlp,
    actor: Mlp,
}

struct ActorOut {
    action: Tensor,
    log_prob: Tensor,
}

fn actor_sample(actor: &Mlp, x: &Tensor, noise: &Tensor) -> Result<ActorOut> {
    let out = actor.forward(x)?;
    let mean = out.narrow(1, 0, DIM)?;
    let raw = out.narrow(1, DIM, DIM)?.tanh()?;
    // CleanRL's bounded log σ: LOG_STD_MIN + ½(MAX − MIN)(tanh + 1).
    let log_std = raw.affine(0.5 * (LOG_STD_MAX - LOG_STD_MIN), LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN))?;
    let u = (&mean + log_std.exp()?.mul(noise)?)?;
    let action = u.tanh()?;
    // log N(u; μ, σ) = −½ε² − log σ − ½ log 2π, then the tanh change of variables.
    let gauss = ((noise.sqr()? * -0.5)? - &log_std)?.affine(1.0, -0.5 * (2.0 * std::f64::consts::PI).ln())?;
    let squash = (action.sqr()?.affine(-1.0, 1.0 + 1e-6))?.log()?;
    let log_prob = (gauss - squash)?.sum(D::Minus1)?;
    Ok(ActorOut { action, log_prob })
}

fn mean_action(actor: &Mlp, x: &Tensor) -> Result<Tensor> {
    actor.forward(x)?.narrow(1, 0, DIM)?.tanh()
}

fn critic_expected(critic: &Mlp, head: &Head, x: &Tensor, a: &Tensor) -> Result<Tensor> {
    let out = critic.forward(&Tensor::cat(&[x, a], 1)?)?;
    head.expected(&out, 1)?.squeeze(1)
}

fn gaussian(n: usize, rng: &mut impl Rng) -> Result<Tensor> {
    let v: Vec<f32> = (0..n * DIM).map(|_| rng.sample(StandardNormal)).collect();
    matrix(v, n, DIM)
}

impl ContinuousApple {
    pub fn new(head: Head, hidden: &[usize], rates: ContinuousRates, rng: &mut impl Rng) -> Result<Self> {
        let mut vars = Vars::default();
        let critic_sizes: Vec<usize> =
            std::iter::once(OBS_DIM + DIM).chain(hidden.iter().copied()).chain([head.width()]).collect();
        // The actor's gradient flows through the critic's θ̃ input.
        let critic = Mlp::new("critic", &critic_sizes, rng, &mut vars)?.with_input_grad();
        let actor_sizes: Vec<usize> = std::iter::once(OBS_DIM).chain(hidden.iter().copied()).chain([2 * DIM]).collect();
        let actor = Mlp::new("actor", &actor_sizes, rng, &mut vars)?;
        let log_alpha = Var::from_tensor(&Tensor::new(&[rates.initial_alpha.ln() as f32], &Device::Cpu)?)?;
        vars.named.push(("log_alpha".into(), log_alpha.clone()));
        Ok(ContinuousApple {
            critic_opt: adam(vars.with_prefix("critic."), rates.critic_lr)?,
            actor_opt: adam(vars.with_prefix("actor."), rates.actor_lr)?,
            alpha_opt: adam(vec![log_alpha.clone()], rates.alpha_lr)?,
            head,
            vars,
            critic,
            actor,
            log_alpha,
            target_entropy: -(DIM as f64),
        })
    }

    pub fn alpha(&self) -> Result<f32> {
        self.log_alpha.as_tensor().exp()?.squeeze(0)?.to_scalar()
    }

    /// One step for each of critic, actor and α on a batch.
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Result<ContinuousStats> {
        let b = batch.size;
        let x = matrix(batch.x.clone(), b, OBS_DIM)?;
        let theta = matrix(batch.theta.clone(), b, DIM)?;
        let critic_out = self.critic.forward(&Tensor::cat(&[&x, &theta], 1)?)?;
        let critic_loss = self.head.loss(&critic_out, batch)?;
        self.critic_opt.backward_step(&critic_loss)?;

        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let s = actor_sample(&self.actor, &x, &gaussian(b, rng)?)?;
        let f = critic_expected(&self.critic, &self.head, &x, &s.action)?;
        let actor_loss = (s.log_prob.broadcast_mul(&alpha)? - f)?.mean_all()?;
        // Only ψ moves here: the actor optimiser holds no critic tensors.
        self.actor_opt.backward_step(&actor_loss)?;

        let log_prob = s.log_prob.detach();
        let alpha_loss = (self.log_alpha.as_tensor().broadcast_mul(&log_prob.affine(1.0, self.target_entropy)?)?
            * -1.0)?
            .mean_all()?;
        self.alpha_opt.backward_step(&alpha_loss)?;
        Ok(ContinuousStats {
            critic_loss: critic_loss.to_scalar()?,
            actor_loss: actor_loss.to_scalar()?,
            alpha: self.alpha()?,
            entropy: -log_prob.mean_all()?.to_scalar::<f32>()?,
        })
    }

    pub fn policy(&self) -> Result<ContinuousPolicy> {
        let vars = self.vars.deep_copy()?;
        Ok(ContinuousPolicy {
            head: self.head.clone(),
            critic: self.critic.rebind("critic", &vars),
            actor: self.actor.rebind("actor", &vars),
        })
    }

    pub fn live_policy(&self) -> ContinuousPolicy {
        ContinuousPolicy { head: self.head.clone(), critic: self.critic.clone(), actor: self.actor.clone() }
    }
}

impl ContinuousPolicy {
    /// θ̃ ~ π(·|x) when exploring, else the deterministic mean action tanh(μ(x)); box coordinates.
    pub fn act(&self, x: &[f32], explore: bool, rng: &mut impl Rng) -> Result<[f32; DIM]> {
        let xt = matrix(x.to_vec(), 1, OBS_DIM)?;
        let a = if explore {
            actor_sample(&self.actor, &xt, &gaussian(1, rng)?)?.action
        } else {
            mean_action(&self.actor, &xt)?
        };
        let v = a.flatten_all()?.to_vec1::<f32>()?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    /// The critic's expected feedback for θ (box coordinates) in each of n observations.
    pub fn expected_feedback(&self, x: &[f32], theta: &[f32]) -> Result<Vec<f32>> {
        let n = x.len() / OBS_DIM;
        critic_expected(&self.critic, &self.head, &matrix(x.to_vec(), n, OBS_DIM)?, &matrix(theta.to_vec(), n, DIM)?)?
            .to_vec1()
    }
}
