//! APPLI's context predictor (Wang et al., "APPLI: Adaptive Planner Parameter Learning From
//! Interventions", ICRA 2021), as in the authors' public classifier:
//!
//!   scan → clip at 5 m, fill non-finite runs by linear interpolation, keep the central 640 of 720
//!   beams, divide by 5 → Conv1D(32 filters, kernel 40, stride 5) → ReLU → flatten → dropout 0.2 →
//!   dense K → evidence e = softplus(logits), α = e + 1 (a Dirichlet over the K contexts).
//!
//! Prediction argmax α, confidence 1 − K / Σα. Loss (Sensoy et al. 2018, the expected
//! cross-entropy under the Dirichlet plus an annealed KL term that shrinks misleading evidence):
//!
//!   L = Σ_j y_j (ψ(S) − ψ(α_j)) + λ_t · KL(Dir(α̃) ‖ Dir(1)),  S = Σ_j α_j,  α̃ = y + (1 − y) ⊙ α,
//!   λ_t = min(1, epoch / kl_anneal_epochs).
//!
//! Deployment: confidence < 0.8 → the default set, else the predicted context's set.

pub mod context;
pub mod train;

use self::context::Context;
use crate::apple::discrete::adam;
use crate::nn::nets::{Vars, matrix};
use crate::nn::optim::Adam;
use crate::nn::special::{digamma_t, ln_gamma_t};
use candle_core::{D, Device, Result, Tensor, Var};
use candle_nn::Optimizer;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Beams of a full scan and of the classifier's central window.
pub const SCAN_BEAMS: usize = 720;
pub const CENTRAL_BEAMS: usize = 640;

/// The classifier's settings (from the APPLI code), saved with the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Ranges beyond this (m) count as this; inputs are range / clip.
    pub range_clip_m: f32,
    pub filters: usize,
    pub kernel: usize,
    pub stride: usize,
    pub dropout: f32,
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        ClassifierConfig { range_clip_m: 5.0, filters: 32, kernel: 40, stride: 5, dropout: 0.2 }
    }
}

impl ClassifierConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.range_clip_m.is_finite() && self.range_clip_m > 0.0 && self.range_clip_m <= 65.0) {
            return Err(format!("classifier.range_clip_m is {}, expected a number in (0, 65] m", self.range_clip_m));
        }
        if self.filters == 0 || self.filters > 4096 {
            return Err(format!("classifier.filters is {}, expected 1..=4096", self.filters));
        }
        if self.kernel == 0 || self.kernel > CENTRAL_BEAMS {
            return Err(format!("classifier.kernel is {}, expected 1..={CENTRAL_BEAMS}", self.kernel));
        }
        if self.stride == 0 || self.stride > CENTRAL_BEAMS {
            return Err(format!("classifier.stride is {}, expected 1..={CENTRAL_BEAMS}", self.stride));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(format!("classifier.dropout is {}, expected a number in [0, 1)", self.dropout));
        }
        Ok(())
    }

    /// Conv1D output positions.
    pub fn positions(&self) -> usize {
        (CENTRAL_BEAMS - self.kernel) / self.stride + 1
    }
}

/// Clips a raw scan at `clip` m, replacing non-finite runs by linear interpolation between their
/// finite neighbours (the end value at the scan's edges; `clip` if nothing is finite).
pub fn fill_and_clip(ranges: &[f32], clip: f32) -> Vec<f32> {
    let n = ranges.len();
    let finite: Vec<usize> = (0..n).filter(|&i| ranges[i].is_finite()).collect();
    if finite.is_empty() {
        return vec![clip; n];
    }
    let mut out = vec![0.0f32; n];
    let mut k = 0; // index into `finite` of the first finite beam at or after i
    for i in 0..n {
        while k < finite.len() && finite[k] < i {
            k += 1;
        }
        out[i] = if ranges[i].is_finite() {
            ranges[i]
        } else if k == 0 {
            ranges[finite[0]]
        } else if k == finite.len() {
            ranges[finite[k - 1]]
        } else {
            let (a, b) = (finite[k - 1], finite[k]);
            let f = (i - a) as f32 / (b - a) as f32;
            ranges[a] + f * (ranges[b] - ranges[a])
        };
        out[i] = out[i].clamp(0.0, clip);
    }
    out
}

/// The classifier's inputs from a filled, clipped 720-beam scan: the central 640 beams / clip.
pub fn central_features(filled: &[f32], clip: f32, out: &mut [f32]) {
    let skip = (filled.len() - CENTRAL_BEAMS) / 2;
    for (o, &r) in out.iter_mut().zip(&filled[skip..skip + CENTRAL_BEAMS]) {
        *o = r / clip;
    }
}

/// The augmentations of the APPLI code, on a filled, clipped 720-beam scan in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Augment {
    pub flip_probability: f32,
    /// Uniform in ±this, degrees.
    pub rotation_deg: f32,
    /// Uniform per-beam noise in ±this, m.
    pub range_noise_m: f32,
    /// Uniform shift of the sensor in ±this per axis, m.
    pub translation_m: f32,
}

impl Default for Augment {
    fn default() -> Self {
        Augment { flip_probability: 0.5, rotation_deg: 10.0, range_noise_m: 0.05, translation_m: 0.10 }
    }
}

impl Augment {
    pub fn validate(&self) -> std::result::Result<(), String> {
        let fields = [
            ("augment.flip_probability", self.flip_probability, 1.0),
            ("augment.rotation_deg", self.rotation_deg, 45.0),
            ("augment.range_noise_m", self.range_noise_m, 1.0),
            ("augment.translation_m", self.translation_m, 1.0),
        ];
        for (name, v, max) in fields {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(format!("{name} is {v}, expected a number in [0, {max}]"));
            }
        }
        Ok(())
    }

    /// An augmented copy of `scan` (beams evenly spaced over `fov` rad, centred ahead). All four
    /// contexts are left–right symmetric, so a mirrored scan keeps its label.
    pub fn apply(&self, scan: &[f32], fov: f32, clip: f32, rng: &mut impl Rng) -> Vec<f32> {
        let n = scan.len();
        let inc = fov / (n - 1) as f32;
        let mut s: Vec<f32> = scan.to_vec();
        if rng.random::<f32>() < self.flip_probability {
            s.reverse();
        }
        if self.translation_m > 0.0 {
            // Move the sensor by (dx, dy): re-project every return and keep the nearest per beam;
            // beams that receive none keep their old range.
            let t = self.translation_m;
            let (dx, dy) = (rng.random_range(-t..=t), rng.random_range(-t..=t));
            let mut moved = vec![f32::INFINITY; n];
            for (i, &r) in s.iter().enumerate() {
                let a = -fov / 2.0 + i as f32 * inc;
                let (px, py) = (r * a.cos() - dx, r * a.sin() - dy);
                let b = ((py.atan2(px) + fov / 2.0) / inc).round();
                if b >= 0.0 && (b as usize) < n {
                    let k = b as usize;
                    moved[k] = moved[k].min(px.hypot(py));
                }
            }
            for (m, &old) in moved.iter_mut().zip(&s) {
                if !m.is_finite() {
                    *m = old;
                }
            }
            s = moved;
        }
        if self.rotation_deg > 0.0 {
            let max = self.rotation_deg.to_radians() / inc;
            let shift = rng.random_range(-max..=max).round() as isize;
            let src = s.clone();
            for (i, v) in s.iter_mut().enumerate() {
                *v = src[(i as isize + shift).clamp(0, n as isize - 1) as usize];
            }
        }
        if self.range_noise_m > 0.0 {
            let e = self.range_noise_m;
            for v in &mut s {
                *v += rng.random_range(-e..=e);
            }
        }
        for v in &mut s {
            *v = v.clamp(0.0, clip);
        }
        s
    }
}

/// The evidential classifier with its optimiser.
pub struct Classifier {
    pub config: ClassifierConfig,
    pub classes: usize,
    pub vars: Vars,
    conv_w: Tensor,
    conv_b: Tensor,
    dense_w: Tensor,
    dense_b: Tensor,
    opt: Option<Adam>,
}

/// The evidential reading of one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Evidence {
    /// α_j = softplus(logit_j) + 1.
    pub alpha: Vec<f32>,
    pub predicted: usize,
    /// 1 − K / Σα.
    pub confidence: f32,
}

impl Evidence {
    pub fn from_alpha(alpha: Vec<f32>) -> Evidence {
        let s: f32 = alpha.iter().sum();
        let predicted = (0..alpha.len()).fold(0, |b, j| if alpha[j] > alpha[b] { j } else { b });
        Evidence { confidence: 1.0 - alpha.len() as f32 / s, predicted, alpha }
    }
}

/// softplus(x) = ln(1 + eˣ), written to stay finite for large |x|.
fn softplus(x: &Tensor) -> Result<Tensor> {
    // max(x, 0) + ln(1 + e^{−|x|})
    let relu = x.relu()?;
    let tail = x.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    relu + tail
}

/// The evidential loss of a batch: α (b × K), one-hot targets y (b × K), KL weight λ.
pub fn evidential_loss(alpha: &Tensor, y: &Tensor, kl_weight: f64) -> Result<Tensor> {
    let k = alpha.dim(D::Minus1)? as f64;
    let s = alpha.sum_keepdim(D::Minus1)?;
    let expected_ce = (y * digamma_t(&s)?.broadcast_sub(&digamma_t(alpha)?)?)?.sum(D::Minus1)?;
    let alpha_t = (y + ((y.affine(-1.0, 1.0))? * alpha)?)?;
    let s_t = alpha_t.sum_keepdim(D::Minus1)?;
    // KL(Dir(α̃) ‖ Dir(1)) = lnΓ(S̃) − lnΓ(K) − Σ lnΓ(α̃_j) + Σ (α̃_j − 1)(ψ(α̃_j) − ψ(S̃))
    let ln_gamma_k = statrs::function::gamma::ln_gamma(k);
    let kl = ((ln_gamma_t(&s_t)?.squeeze(D::Minus1)?.affine(1.0, -ln_gamma_k)?
        - ln_gamma_t(&alpha_t)?.sum(D::Minus1)?)?
        + (alpha_t.affine(1.0, -1.0)? * digamma_t(&alpha_t)?.broadcast_sub(&digamma_t(&s_t)?)?)?.sum(D::Minus1)?)?;
    (expected_ce + kl.affine(kl_weight, 0.0)?)?.mean_all()
}

impl Classifier {
    /// Weights drawn as PyTorch's Conv1d and Linear do (uniform in ±1/√fan_in).
    pub fn new(config: ClassifierConfig, classes: usize, lr: f64, rng: &mut impl Rng) -> Result<Classifier> {
        let mut vars = Vars::default();
        let mut param = |name: &str, shape: &[usize], fan_in: usize| -> Result<Tensor> {
            let bound = 1.0 / (fan_in as f32).sqrt();
            let n: usize = shape.iter().product();
            let v: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
            let var = Var::from_tensor(&Tensor::from_vec(v, shape, &Device::Cpu)?)?;
            vars.named.push((name.into(), var.clone()));
            Ok(var.as_tensor().clone())
        };
        let (f, k) = (config.filters, config.kernel);
        let flat = f * config.positions();
        let conv_w = param("appli.conv.weight", &[f, 1, k], k)?;
        let conv_b = param("appli.conv.bias", &[f], k)?;
        let dense_w = param("appli.dense.weight", &[classes, flat], flat)?;
        let dense_b = param("appli.dense.bias", &[classes], flat)?;
        let opt = Some(adam(vars.all(), lr)?);
        Ok(Classifier { config, classes, vars, conv_w, conv_b, dense_w, dense_b, opt })
    }

    /// α for a batch of central-window inputs (b × 640); `dropout_mask` (b × flat, already scaled
    /// by 1/(1 − p)) when training.
    pub fn alpha(&self, x: &Tensor, dropout_mask: Option<&Tensor>) -> Result<Tensor> {
        let b = x.dim(0)?;
        let h = x
            .reshape((b, 1, CENTRAL_BEAMS))?
            .conv1d(&self.conv_w, 0, self.config.stride, 1, 1)?
            .broadcast_add(&self.conv_b.reshape((self.config.filters, 1))?)?
            .relu()?
            .flatten_from(1)?;
        let h = match dropout_mask {
            Some(m) => (h * m)?,
            None => h,
        };
        let logits = h.matmul(&self.dense_w.t()?)?.broadcast_add(&self.dense_b)?;
        softplus(&logits)?.affine(1.0, 1.0)
    }

    /// One Adam step on a batch with labels `labels` (class indices) and KL weight λ.
    pub fn update(&mut self, x: &[f32], labels: &[u32], kl_weight: f64, rng: &mut impl Rng) -> Result<f32> {
        let b = labels.len();
        let xt = matrix(x.to_vec(), b, CENTRAL_BEAMS)?;
        let flat = self.config.filters * self.config.positions();
        let p = self.config.dropout;
        let mask = (p > 0.0)
            .then(|| {
                let keep = 1.0 / (1.0 - p);
                let v: Vec<f32> = (0..b * flat).map(|_| if rng.random::<f32>() < p { 0.0 } else { keep }).collect();
                matrix(v, b, flat)
            })
            .transpose()?;
        let alpha = self.alpha(&xt, mask.as_ref())?;
        let mut onehot = vec![0.0f32; b * self.classes];
        for (i, &l) in labels.iter().enumerate() {
            onehot[i * self.classes + l as usize] = 1.0;
        }
        let loss = evidential_loss(&alpha, &matrix(onehot, b, self.classes)?, kl_weight)?;
        self.opt.as_mut().expect("a trainable classifier").backward_step(&loss)?;
        loss.to_scalar()
    }

    /// Evidence for each of n inputs (no dropout).
    pub fn evidence(&self, x: &[f32]) -> Result<Vec<Evidence>> {
        let n = x.len() / CENTRAL_BEAMS;
        let alpha = self.alpha(&matrix(x.to_vec(), n, CENTRAL_BEAMS)?, None)?.to_vec2::<f32>()?;
        Ok(alpha.into_iter().map(Evidence::from_alpha).collect())
    }

    /// A frozen copy (no optimiser) for deployment.
    pub fn frozen(&self) -> Result<Classifier> {
        let vars = self.vars.deep_copy()?;
        let get = |name: &str| vars.named.iter().find(|(n, _)| n == name).expect("same layout").1.as_tensor().clone();
        Ok(Classifier {
            config: self.config.clone(),
            classes: self.classes,
            conv_w: get("appli.conv.weight"),
            conv_b: get("appli.conv.bias"),
            dense_w: get("appli.dense.weight"),
            dense_b: get("appli.dense.bias"),
            vars,
            opt: None,
        })
    }
}

/// APPLI deployed: the classifier, its confidence gate, and the library sets the contexts select.
#[derive(Clone)]
pub struct AppliPolicy {
    classifier: std::sync::Arc<Classifier>,
    pub threshold: f32,
    /// Library index per class, and the default set's index.
    pub class_sets: Vec<usize>,
    pub default_set: usize,
}

impl AppliPolicy {
    pub fn new(classifier: Classifier, threshold: f32, class_sets: Vec<usize>, default_set: usize) -> AppliPolicy {
        AppliPolicy { classifier: std::sync::Arc::new(classifier), threshold, class_sets, default_set }
    }

    /// The evidence for a raw scan.
    pub fn evidence(&self, ranges: &[f32]) -> Result<Evidence> {
        let clip = self.classifier.config.range_clip_m;
        let filled = fill_and_clip(ranges, clip);
        let mut x = vec![0.0f32; CENTRAL_BEAMS];
        central_features(&filled, clip, &mut x);
        Ok(self.classifier.evidence(&x)?.remove(0))
    }

    /// The library index to use for a raw scan.
    pub fn choose(&self, ranges: &[f32]) -> Result<usize> {
        let e = self.evidence(ranges)?;
        Ok(if e.confidence < self.threshold { self.default_set } else { self.class_sets[e.predicted] })
    }
}

/// The names of `classes` in class order (for cards and reports).
pub fn class_names(classes: &[Context]) -> Vec<String> {
    classes.iter().map(|c| c.set_name().to_string()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// logit whose softplus is `e`.
    fn logit_for(e: f64) -> f64 {
        (e.exp() - 1.0).ln()
    }

    #[test]
    fn evidential_loss_and_confidence_match_hand_computed_values() {
        // Evidence (1, 0) → α = (2, 1), S = 3, label class 0:
        //   expected CE = ψ(3) − ψ(2) = 1/2;  α̃ = (1, 1) → KL = 0.
        // Label class 1: expected CE = ψ(3) − ψ(1) = 1 + 1/2;  α̃ = (2, 1) →
        //   KL = lnΓ(3) − lnΓ(2) − lnΓ(2) − lnΓ(1) + (1)(ψ(2) − ψ(3)) = ln 2 − 1/2.
        let alpha = softplus(&Tensor::new(&[[logit_for(1.0) as f32, -30.0]], &Device::Cpu).unwrap())
            .unwrap()
            .affine(1.0, 1.0)
            .unwrap();
        let a = alpha.to_vec2::<f32>().unwrap();
        assert!((a[0][0] - 2.0).abs() < 1e-6 && (a[0][1] - 1.0).abs() < 1e-6, "{a:?}");
        let y0 = Tensor::new(&[[1f32, 0.0]], &Device::Cpu).unwrap();
        let y1 = Tensor::new(&[[0f32, 1.0]], &Device::Cpu).unwrap();
        let l0 = evidential_loss(&alpha, &y0, 1.0).unwrap().to_scalar::<f32>().unwrap();
        let l1 = evidential_loss(&alpha, &y1, 1.0).unwrap().to_scalar::<f32>().unwrap();
        let l1_no_kl = evidential_loss(&alpha, &y1, 0.0).unwrap().to_scalar::<f32>().unwrap();
        assert!((l0 - 0.5).abs() < 1e-5, "{l0}");
        assert!((l1_no_kl - 1.5).abs() < 1e-5, "{l1_no_kl}");
        assert!((l1 - (1.5 + 2f32.ln() - 0.5)).abs() < 1e-5, "{l1}");
        // Confidence 1 − K/S: (2, 1) → 1 − 2/3; no evidence → 0; lots → near 1.
        let e = Evidence::from_alpha(vec![2.0, 1.0]);
        assert_eq!(e.predicted, 0);
        assert!((e.confidence - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(Evidence::from_alpha(vec![1.0; 4]).confidence, 0.0);
        assert!(Evidence::from_alpha(vec![97.0, 1.0, 1.0, 1.0]).confidence > 0.95);
    }

    #[test]
    fn evidential_loss_gradient_matches_finite_differences() {
        let logits = Var::new(&[[0.3f32, -0.7, 1.2], [2.0, 0.1, -1.0]], &Device::Cpu).unwrap();
        let y = Tensor::new(&[[0f32, 0.0, 1.0], [1.0, 0.0, 0.0]], &Device::Cpu).unwrap();
        let loss = |l: &Tensor| evidential_loss(&softplus(l).unwrap().affine(1.0, 1.0).unwrap(), &y, 0.6).unwrap();
        let grads = loss(logits.as_tensor()).backward().unwrap();
        let g = grads.get(&logits).unwrap().to_vec2::<f32>().unwrap();
        let base = logits.as_tensor().to_vec2::<f32>().unwrap();
        for i in 0..2 {
            for j in 0..3 {
                let at = |d: f32| {
                    let mut v = base.clone();
                    v[i][j] += d;
                    loss(&Tensor::new(v, &Device::Cpu).unwrap()).to_scalar::<f32>().unwrap()
                };
                let fd = (at(1e-2) - at(-1e-2)) / 2e-2;
                assert!((fd - g[i][j]).abs() < 2e-3, "[{i}][{j}] fd {fd} vs {}", g[i][j]);
            }
        }
    }

    #[test]
    fn non_finite_runs_are_interpolated_and_ranges_clipped() {
        let inf = f32::INFINITY;
        let out = fill_and_clip(&[inf, 1.0, inf, inf, 4.0, 9.0, f32::NAN], 5.0);
        assert_eq!(out, vec![1.0, 1.0, 2.0, 3.0, 4.0, 5.0, 5.0]);
        assert_eq!(fill_and_clip(&[inf; 3], 5.0), vec![5.0; 3]);
    }

    #[test]
    fn augmentation_without_randomness_is_the_identity_and_flip_mirrors() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
        let scan: Vec<f32> = (0..720).map(|i| 0.5 + (i as f32) / 200.0).collect();
        let none = Augment { flip_probability: 0.0, rotation_deg: 0.0, range_noise_m: 0.0, translation_m: 0.0 };
        assert_eq!(none.apply(&scan, 4.71238, 5.0, &mut rng), scan);
        let flip = Augment { flip_probability: 1.0, ..none };
        let mirrored = flip.apply(&scan, 4.71238, 5.0, &mut rng);
        assert_eq!(mirrored.first(), scan.last());
        // A small translation moves every range by at most √2 · 0.1 m.
        let shift = Augment { translation_m: 0.1, ..none };
        let moved = shift.apply(&vec![2.0; 720], 4.71238, 5.0, &mut rng);
        assert!(moved.iter().all(|&r| (r - 2.0).abs() <= 0.1415), "{:?}", &moved[..5]);
    }
}
