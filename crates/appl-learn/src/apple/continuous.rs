//! Continuous APPLE: a critic F_φ(x, θ) ≈ e and an actor π_ψ(x), a tanh-squashed Gaussian over
//! the parameter box, trained as in SAC but without bootstrapping (feedback already is the value
//! of the pair):
//!
//!   critic:  min_φ  CE(F_φ(x, θ), level)  or  (F_φ(x, θ) − e)²   on the dataset's (x, θ, e)
//!   actor:   min_ψ  E_x E_{θ̃ ~ π_ψ(·|x)} [ α log π_ψ(θ̃|x) − F_φ(x, θ̃) ]   (reparameterised θ̃)
//!   α:       min_α  E[ −α (log π_ψ(θ̃|x) + H̄) ],   H̄ = −dim θ   (SAC's automatic temperature)
//!
//! θ lives in box coordinates a ∈ [−1, 1]^8; `appl_nav::params` maps it to the paper's ranges.

use crate::apple::discrete::adam;
use crate::apple::head::Head;
use crate::dataset::Batch;
use crate::nn::dense::{self, InputGrad, Params, Tape};
use crate::nn::nets::{Mlp, Vars, matrix};
use crate::nn::optim::Adam;
use crate::observation::OBS_DIM;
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
    scratch: Scratch,
}

/// The hand-written update's buffers, reused from update to update.
#[derive(Default)]
struct Scratch {
    critic_tape: Tape,
    actor_tape: Tape,
    critic_grads: Vec<Vec<f32>>,
    actor_grads: Vec<Vec<f32>>,
    /// The critic's input rows [x | θ].
    critic_input: Vec<f32>,
    d_critic_out: Vec<f32>,
    /// ∂(−F)/∂θ̃ through the critic.
    d_action: Vec<f32>,
    noise: Vec<f32>,
    /// Per sample × dimension: log σ, σ, θ̃ = tanh(u), tanh of the raw log σ output.
    log_std: Vec<f32>,
    std: Vec<f32>,
    action: Vec<f32>,
    raw: Vec<f32>,
    log_prob: Vec<f32>,
    expected: Vec<f32>,
    d_actor_out: Vec<f32>,
    unused: Vec<f32>,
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
    matrix(gaussian_values(n, rng), n, DIM)
}

fn gaussian_values(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    (0..n * DIM).map(|_| rng.sample(StandardNormal)).collect()
}

fn alpha_of(log_alpha: &Var) -> Result<f32> {
    log_alpha.as_tensor().exp()?.squeeze(0)?.to_scalar()
}

/// Rows `[a_r | b_r]` of two row-major matrices of `a_cols` and `b_cols` columns.
pub(crate) fn concat_columns(a: &[f32], a_cols: usize, b: &[f32], b_cols: usize, out: &mut Vec<f32>) {
    out.clear();
    for (ra, rb) in a.chunks_exact(a_cols).zip(b.chunks_exact(b_cols)) {
        out.extend_from_slice(ra);
        out.extend_from_slice(rb);
    }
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
        let scratch = Scratch {
            critic_grads: dense::zero_grads(&critic),
            actor_grads: dense::zero_grads(&actor),
            ..Default::default()
        };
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
            scratch,
        })
    }

    pub fn alpha(&self) -> Result<f32> {
        alpha_of(&self.log_alpha)
    }

    /// One step for each of critic, actor and α on a batch, with the hand-written passes of
    /// `dense` (the same steps as [`Self::update_autodiff`] to rounding, and the same random
    /// numbers, tested).
    pub(crate) fn optimizers(&self) -> Vec<(&'static str, &Adam)> {
        vec![("critic", &self.critic_opt), ("actor", &self.actor_opt), ("alpha", &self.alpha_opt)]
    }

    /// Its optimisers, named for [`crate::policy::LearnerState`].
    pub(crate) fn optimizers_mut(&mut self) -> Vec<(&'static str, &mut Adam)> {
        vec![("critic", &mut self.critic_opt), ("actor", &mut self.actor_opt), ("alpha", &mut self.alpha_opt)]
    }

    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Result<ContinuousStats> {
        let b = batch.size;
        let inv_b = 1.0 / b as f32;
        let s = &mut self.scratch;

        // Critic: the supervised loss on the applied θ; ∂L/∂x is not needed.
        concat_columns(&batch.x, OBS_DIM, &batch.theta, DIM, &mut s.critic_input);
        let critic_loss = {
            let params = Params::of(&self.critic);
            let layers = params.layers()?;
            s.critic_tape.forward(&layers, &s.critic_input, b);
            s.d_critic_out.resize(b * self.head.width(), 0.0);
            let loss = self.head.loss_and_grad(s.critic_tape.output(), batch, &mut s.d_critic_out);
            let grads = Some(s.critic_grads.as_mut_slice());
            s.critic_tape.backward(&layers, &s.critic_input, &s.d_critic_out, grads, &InputGrad::None, &mut s.unused);
            loss
        };
        self.critic_opt.step_slices(&s.critic_grads.iter().map(Vec::as_slice).collect::<Vec<_>>())?;

        // Actor: θ̃ = tanh(μ + σ ε), loss mean(α log π(θ̃) − F(x, θ̃)) with the critic just updated.
        let alpha = alpha_of(&self.log_alpha)?;
        s.noise = gaussian_values(b, rng);
        let actor_params = Params::of(&self.actor);
        let actor_layers = actor_params.layers()?;
        s.actor_tape.forward(&actor_layers, &batch.x, b);
        let (half_range, centre) = (0.5 * (LOG_STD_MAX - LOG_STD_MIN), LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN));
        let (half_range, centre) = (half_range as f32, centre as f32);
        let log_norm = (-0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
        let squash_eps = (1.0 + 1e-6) as f32;
        for v in [&mut s.raw, &mut s.log_std, &mut s.std, &mut s.action] {
            v.clear();
        }
        s.log_prob.clear();
        for (out, eps) in s.actor_tape.output().chunks_exact(2 * DIM).zip(s.noise.chunks_exact(DIM)) {
            let mut log_prob = 0.0f32;
            for j in 0..DIM {
                let raw = out[DIM + j].tanh();
                let log_std = raw * half_range + centre;
                let std = log_std.exp();
                let action = (out[j] + std * eps[j]).tanh();
                let gauss = ((eps[j] * eps[j]) * -0.5 - log_std) + log_norm;
                let squash = (squash_eps - action * action).ln();
                log_prob += gauss - squash;
                s.raw.push(raw);
                s.log_std.push(log_std);
                s.std.push(std);
                s.action.push(action);
            }
            s.log_prob.push(log_prob);
        }
        concat_columns(&batch.x, OBS_DIM, &s.action, DIM, &mut s.critic_input);
        {
            let params = Params::of(&self.critic);
            let layers = params.layers()?;
            s.critic_tape.forward(&layers, &s.critic_input, b);
            self.head.expected_and_jacobian(s.critic_tape.output(), &mut s.expected, &mut s.d_critic_out);
            // ∂L/∂F = −1/b for every sample; only θ̃'s columns of ∂L/∂input are needed.
            s.d_critic_out.iter_mut().for_each(|d| *d *= -inv_b);
            let columns = InputGrad::Columns(OBS_DIM..OBS_DIM + DIM);
            s.critic_tape.backward(&layers, &s.critic_input, &s.d_critic_out, None, &columns, &mut s.d_action);
        }
        let mut actor_loss = 0.0f32;
        for (&lp, &f) in s.log_prob.iter().zip(&s.expected) {
            actor_loss += lp * alpha - f;
        }
        let actor_loss = actor_loss * inv_b;
        // Back through the squashed Gaussian: ∂L/∂log π = α/b for every sample.
        let d_log_prob = alpha * inv_b;
        s.d_actor_out.resize(b * 2 * DIM, 0.0);
        for (r, d_out) in s.d_actor_out.chunks_exact_mut(2 * DIM).enumerate() {
            for j in 0..DIM {
                let k = r * DIM + j;
                let (action, std, raw) = (s.action[k], s.std[k], s.raw[k]);
                // log π ∋ −log(1 + 1e-6 − θ̃²): ∂/∂θ̃ = 2θ̃ / (1 + 1e-6 − θ̃²).
                let squash_arg = squash_eps - action * action;
                let d_action = s.d_action[k] + d_log_prob * 2.0 * action / squash_arg;
                let d_u = d_action * (1.0 - action * action);
                // u = μ + σ ε, σ = exp(log σ); log π ∋ −log σ.
                let d_log_std = d_u * s.noise[k] * std - d_log_prob;
                d_out[j] = d_u;
                d_out[DIM + j] = d_log_std * half_range * (1.0 - raw * raw);
            }
        }
        let grads = Some(s.actor_grads.as_mut_slice());
        s.actor_tape.backward(&actor_layers, &batch.x, &s.d_actor_out, grads, &InputGrad::None, &mut s.unused);
        drop(actor_layers);
        drop(actor_params);
        self.actor_opt.step_slices(&s.actor_grads.iter().map(Vec::as_slice).collect::<Vec<_>>())?;

        // α: ∂/∂log α of mean(−log α (log π + H̄)).
        let target = self.target_entropy as f32;
        let d_log_alpha: f32 = s.log_prob.iter().map(|&lp| -inv_b * (lp + target)).sum();
        self.alpha_opt.step_slices(&[&[d_log_alpha]])?;
        Ok(ContinuousStats {
            critic_loss,
            actor_loss,
            alpha: alpha_of(&self.log_alpha)?,
            entropy: -(s.log_prob.iter().sum::<f32>() * inv_b),
        })
    }

    /// The reference steps, through candle's autodiff.
    pub fn update_autodiff(&mut self, batch: &Batch, rng: &mut impl Rng) -> Result<ContinuousStats> {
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

    /// Floating-point operations of one [`Self::update`] on a batch of `rows` (the matrix
    /// products, a multiply and an add per term): the critic's forward and backward pass
    /// without ∂L/∂x, the actor's forward and backward pass, and the critic's forward pass on
    /// θ̃ with a backward pass through its hidden layers to θ̃'s columns only.
    pub fn flops_per_update(&self, rows: usize) -> f64 {
        let (critic, actor) = (self.critic.sizes(), self.actor.sizes());
        let critic_step = dense::forward_flops(&critic, rows) + dense::backward_flops(&critic, rows, true, 0);
        let actor_step = dense::forward_flops(&actor, rows)
            + dense::backward_flops(&actor, rows, true, 0)
            + dense::forward_flops(&critic, rows)
            + dense::backward_flops(&critic, rows, false, DIM);
        critic_step + actor_step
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::apple::discrete::tests::weight_gap;
    use crate::dataset::random_batch;
    use crate::feedback::{FeedbackScale, Levels};
    use rand::SeedableRng;

    #[test]
    fn the_hand_written_update_follows_the_autodiff_reference() {
        let rates = ContinuousRates { critic_lr: 1e-3, actor_lr: 3e-4, alpha_lr: 3e-3, initial_alpha: 0.05 };
        for levels in [Levels::Discrete(3), Levels::Continuous] {
            let head = Head::new(levels, FeedbackScale::default()).unwrap();
            let init = |seed| rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut fast = ContinuousApple::new(head.clone(), &[32, 16], rates, &mut init(1)).unwrap();
            let mut reference = ContinuousApple::new(head, &[32, 16], rates, &mut init(1)).unwrap();
            let (mut data, mut rng_fast, mut rng_reference) = (init(2), init(3), init(3));
            for step in 0..40 {
                let batch = random_batch(24, 1, 3, &mut data);
                let a = fast.update(&batch, &mut rng_fast).unwrap();
                let b = reference.update_autodiff(&batch, &mut rng_reference).unwrap();
                let close = |x: f32, y: f32| (x - y).abs() <= 1e-4 * y.abs().max(1.0);
                assert!(
                    close(a.critic_loss, b.critic_loss)
                        && close(a.actor_loss, b.actor_loss)
                        && close(a.alpha, b.alpha)
                        && close(a.entropy, b.entropy),
                    "{levels:?} step {step}: {a:?} vs {b:?}"
                );
            }
            assert_eq!(rng_fast.random::<u64>(), rng_reference.random::<u64>(), "the same random numbers drawn");
            let gap = weight_gap(&fast.vars, &reference.vars);
            assert!(gap < 1e-4, "{levels:?}: weights {gap} apart after 40 steps");
        }
    }
}
