//! Training APPLI in simulation: the Default planner drives the training worlds, the context
//! rule ([`crate::baselines::appli::context`]) labels the scans where a person would have stepped in, and the
//! evidential classifier ([`crate::baselines::appli`]) learns to recognise those contexts from the scan.
//!
//! Episode `e` drives world `e mod n` with its own seed; episodes run `threads` at a time and
//! their labelled scans are merged in episode order, so the data (and the model) are a function
//! of the seed alone — the thread count changes only the speed. Worlds whose position in the
//! training list is ≡ `holdout_every − 1` (mod `holdout_every`) are held out: their scans are
//! never trained on and measure the classifier's accuracy on unseen places.

use crate::baselines::appli::context::{Context, ContextRule};
use crate::baselines::appli::{Augment, CENTRAL_BEAMS, Classifier, ClassifierConfig, central_features, fill_and_clip};
use crate::train::TrainError;
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, Navigator};
use appl_nav::params::ParamSet;
use appl_sim::odometry::world_to_frame;
use appl_sim::{Sim, SimConfig};
use appl_world::World;
use appl_world::geometry::Pose2;
use appl_world::seed::{derive, label, stream};
use rand::seq::SliceRandom;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;

/// Every setting of an APPLI run, saved beside the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AppliHyper {
    pub classifier: ClassifierConfig,
    pub augment: Augment,
    pub context_rule: ContextRule,
    /// Adam learning rate (the APPLI code: 3e-4).
    pub lr: f64,
    /// Minibatch size (the APPLI code: 32).
    pub batch_size: usize,
    /// Passes over the training scans.
    pub epochs: usize,
    /// λ_t = min(1, epoch / this).
    pub kl_anneal_epochs: usize,
    /// Below this confidence the default set is used (the APPLI code: 0.8).
    pub confidence_threshold: f32,
    /// The rule is asked every this many controller periods (5 → 4 Hz).
    pub label_every_ticks: u64,
    /// Every this-many-th training world is held out for the accuracy report (0: none).
    pub holdout_every: usize,
}

impl Default for AppliHyper {
    fn default() -> Self {
        AppliHyper {
            classifier: ClassifierConfig::default(),
            augment: Augment::default(),
            context_rule: ContextRule::default(),
            lr: 3e-4,
            batch_size: 32,
            epochs: 150,
            kl_anneal_epochs: 10,
            confidence_threshold: 0.8,
            label_every_ticks: 5,
            holdout_every: 5,
        }
    }
}

impl AppliHyper {
    pub fn validate(&self) -> Result<(), String> {
        self.classifier.validate()?;
        self.augment.validate()?;
        self.context_rule.validate()?;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("lr is {}, expected a finite number > 0", self.lr));
        }
        for (name, v) in
            [("batch_size", self.batch_size), ("epochs", self.epochs), ("kl_anneal_epochs", self.kl_anneal_epochs)]
        {
            if v == 0 {
                return Err(format!("{name} is 0, expected at least 1"));
            }
        }
        if self.label_every_ticks == 0 {
            return Err("label_every_ticks is 0, expected at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.confidence_threshold) {
            return Err(format!("confidence_threshold is {}, expected a number in [0, 1]", self.confidence_threshold));
        }
        if self.holdout_every == 1 {
            return Err("holdout_every is 1, which would hold out every world (0 holds out none)".into());
        }
        Ok(())
    }

    pub fn classifier(&self, seed: u64) -> candle_core::Result<Classifier> {
        let mut rng: Xoshiro256PlusPlus = stream(seed, &[label("init")]);
        Classifier::new(self.classifier.clone(), self.context_rule.contexts, self.lr, &mut rng)
    }

    fn held_out(&self, world: u32) -> bool {
        self.holdout_every > 1 && world as usize % self.holdout_every == self.holdout_every - 1
    }
}

/// One labelled scan.
#[derive(Clone, Debug, PartialEq)]
pub struct ContextSample {
    /// Position of its world in the training list.
    pub world: u32,
    /// The scan, non-finite runs filled and clipped, millimetres.
    pub ranges_mm: Vec<u16>,
    pub context: Context,
}

/// What collection reports at the end of each batch of episodes.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Collection {
    pub episodes: u64,
    /// Rule evaluations (labelled or not).
    pub looks: u64,
    pub labelled: u64,
    /// Labelled scans per class, in class order (one entry per context of the rule).
    pub per_class: Vec<u64>,
}

/// Drives the Default set (`default_set`) through `worlds` until `budget` labelled scans are in.
#[allow(clippy::too_many_arguments)]
pub fn collect_contexts(
    hyper: &AppliHyper,
    worlds: &[World],
    sim: &SimConfig,
    nav: &NavConfig,
    default_set: &ParamSet,
    budget: usize,
    seed: u64,
    threads: usize,
    progress: &mut dyn FnMut(&Collection) -> ControlFlow<()>,
) -> Result<(Vec<ContextSample>, Collection), TrainError> {
    hyper.validate().map_err(TrainError::Config)?;
    if worlds.is_empty() {
        return Err(TrainError::Config("no training worlds".into()));
    }
    let threads = threads.max(1);
    let mut out = Vec::with_capacity(budget.min(1 << 20));
    let mut stats = Collection { per_class: vec![0; hyper.context_rule.contexts], ..Collection::default() };
    let mut next_episode = 0u64;
    while out.len() < budget {
        let batch: Vec<u64> = (next_episode..next_episode + threads as u64).collect();
        next_episode += threads as u64;
        let results: Vec<Result<(Vec<ContextSample>, u64), TrainError>> = std::thread::scope(|s| {
            let jobs: Vec<_> = batch
                .iter()
                .map(|&e| s.spawn(move || drive_and_label(hyper, worlds, sim, nav, default_set, seed, e)))
                .collect();
            jobs.into_iter().map(|j| j.join().expect("collector thread")).collect()
        });
        for r in results {
            let (samples, looks) = r?;
            // Episodes past the budget were driven only because they ran alongside: not counted,
            // so the statistics do not depend on the thread count either.
            if out.len() >= budget {
                break;
            }
            stats.episodes += 1;
            stats.looks += looks;
            for s in samples {
                if out.len() < budget {
                    stats.labelled += 1;
                    stats.per_class[s.context.index()] += 1;
                    out.push(s);
                }
            }
        }
        if progress(&stats).is_break() {
            break;
        }
    }
    Ok((out, stats))
}

fn drive_and_label(
    hyper: &AppliHyper,
    worlds: &[World],
    sim_cfg: &SimConfig,
    nav_cfg: &NavConfig,
    default_set: &ParamSet,
    seed: u64,
    episode: u64,
) -> Result<(Vec<ContextSample>, u64), TrainError> {
    let config = |e: &dyn std::fmt::Display| TrainError::Config(e.to_string());
    let w = (episode % worlds.len() as u64) as usize;
    let world = &worlds[w];
    let mut sim = Sim::new(sim_cfg.clone()).map_err(|e| config(&e))?;
    let mut nav = Navigator::new(nav_cfg.clone(), default_set, &sim_cfg.laser).map_err(|e| config(&e))?;
    let episode_seed = derive(seed, &[label("appli-episode"), episode]);
    let mut drive = Drive::start(world, &mut sim, &mut nav, episode_seed, "default", false);
    let clip = hyper.classifier.range_clip_m;
    let (mut samples, mut looks) = (Vec::new(), 0u64);
    loop {
        let pose = sim.pose();
        looks += 1;
        if let Some(context) = hyper.context_rule.label(world, [pose.x, pose.y, pose.yaw], &plan_ahead(&nav, &sim)) {
            let filled = fill_and_clip(drive.observation(&nav).ranges, clip);
            let ranges_mm = filled.iter().map(|&r| (r * 1000.0).round() as u16).collect();
            samples.push(ContextSample { world: w as u32, ranges_mm, context });
        }
        if drive.run_ticks(&mut sim, &mut nav, hyper.label_every_ticks) {
            break;
        }
    }
    Ok((samples, looks))
}

/// The global plan the robot follows (world frame), from its point nearest the robot on: a plan
/// starts where the robot was when it was made. The plan lives in `odom`; it is placed as the
/// robot intends it, each point where it lies relative to the robot's estimate, seen from the
/// robot's true pose — what a person watching the robot would see ahead of it. Placed through
/// the fixed `odom` origin instead, it would be off by the estimate's drift (up to 9 cm and
/// 0.016 rad in Default's drives, enough to relabel 14 % of the labelled looks: `cargo run
/// --release -p appl-learn --example odom_drift`). With the ideal physics the two agree (tested).
pub fn plan_ahead(nav: &Navigator, sim: &Sim) -> Vec<[f64; 2]> {
    let pose = sim.pose();
    let believed = sim.odometry().pose;
    let plan: Vec<[f64; 2]> = nav
        .move_base
        .latest_plan()
        .iter()
        .map(|p| {
            let r = world_to_frame(&believed, &Pose2::new(p[0], p[1], 0.0));
            pose.transform([r.x, r.y])
        })
        .collect();
    from_nearest(plan, &pose)
}

/// A plan (world frame) from its point nearest `pose` on.
pub fn from_nearest(mut plan: Vec<[f64; 2]>, pose: &Pose2) -> Vec<[f64; 2]> {
    let nearest = (0..plan.len())
        .min_by(|&a, &b| {
            let d = |i: usize| (plan[i][0] - pose.x).hypot(plan[i][1] - pose.y);
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(0);
    plan.drain(..nearest);
    plan
}

/// One epoch's measurements.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AppliEpoch {
    pub epoch: usize,
    pub loss: f32,
    pub train_accuracy: f32,
    /// NaN when nothing is held out.
    pub holdout_accuracy: f32,
    pub holdout_confidence: f32,
    /// Held-out accuracy per class, in class order (NaN for a class with no held-out scans).
    pub holdout_per_class: Vec<f32>,
    /// Share of held-out scans whose confidence clears the threshold, and the accuracy on those.
    pub holdout_confident_share: f32,
    pub holdout_confident_accuracy: f32,
    pub train_scans: usize,
    pub holdout_scans: usize,
}

fn features(samples: &[&ContextSample], clip: f32) -> Vec<f32> {
    let mut x = vec![0.0f32; samples.len() * CENTRAL_BEAMS];
    for (s, out) in samples.iter().zip(x.chunks_mut(CENTRAL_BEAMS)) {
        let m: Vec<f32> = s.ranges_mm.iter().map(|&r| r as f32 / 1000.0).collect();
        central_features(&m, clip, out);
    }
    x
}

/// Accuracy, mean confidence, per-class accuracy and the confident share/accuracy of `c` on `set`.
fn evaluate(
    c: &Classifier,
    set: &[&ContextSample],
    threshold: f32,
) -> candle_core::Result<(f32, f32, Vec<f32>, f32, f32)> {
    if set.is_empty() {
        return Ok((f32::NAN, f32::NAN, vec![f32::NAN; c.classes], f32::NAN, f32::NAN));
    }
    let (mut right, mut conf, mut per, mut n_per) = (0usize, 0f32, vec![0usize; c.classes], vec![0usize; c.classes]);
    let (mut confident, mut confident_right) = (0usize, 0usize);
    for chunk in set.chunks(512) {
        let ev = c.evidence(&features(chunk, c.config.range_clip_m))?;
        for (s, e) in chunk.iter().zip(ev) {
            let k = s.context.index();
            let ok = e.predicted == k;
            right += ok as usize;
            conf += e.confidence;
            n_per[k] += 1;
            per[k] += ok as usize;
            if e.confidence >= threshold {
                confident += 1;
                confident_right += ok as usize;
            }
        }
    }
    let n = set.len() as f32;
    let per_class = per.iter().zip(&n_per).map(|(&p, &n)| if n > 0 { p as f32 / n as f32 } else { f32::NAN }).collect();
    let conf_acc = if confident > 0 { confident_right as f32 / confident as f32 } else { f32::NAN };
    Ok((right as f32 / n, conf / n, per_class, confident as f32 / n, conf_acc))
}

/// Trains the classifier on the non-held-out scans, reporting every epoch to `observer`.
pub fn fit_classifier(
    hyper: &AppliHyper,
    classifier: &mut Classifier,
    samples: &[ContextSample],
    seed: u64,
    observer: &mut dyn FnMut(&AppliEpoch) -> ControlFlow<()>,
) -> Result<Vec<AppliEpoch>, TrainError> {
    hyper.validate().map_err(TrainError::Config)?;
    let (train, holdout): (Vec<&ContextSample>, Vec<&ContextSample>) =
        samples.iter().partition(|s| !hyper.held_out(s.world));
    for &c in hyper.context_rule.classes() {
        if !train.iter().any(|s| s.context == c) {
            return Err(TrainError::Config(format!(
                "context class `{}` has no training scans ({} scans in all): collect more, or loosen context_rule",
                c.set_name(),
                samples.len()
            )));
        }
    }
    let mut rng: Xoshiro256PlusPlus = stream(seed, &[label("appli-fit")]);
    let clip = hyper.classifier.range_clip_m;
    let laser = appl_sim::LaserConfig::default();
    let fov = (laser.max_angle - laser.min_angle) as f32;
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut epochs = Vec::new();
    for epoch in 1..=hyper.epochs {
        let kl = (epoch as f64 / hyper.kl_anneal_epochs as f64).min(1.0);
        order.shuffle(&mut rng);
        let (mut loss_sum, mut batches) = (0f64, 0usize);
        for chunk in order.chunks(hyper.batch_size) {
            let mut x = vec![0.0f32; chunk.len() * CENTRAL_BEAMS];
            let mut labels = Vec::with_capacity(chunk.len());
            for (&i, out) in chunk.iter().zip(x.chunks_mut(CENTRAL_BEAMS)) {
                let m: Vec<f32> = train[i].ranges_mm.iter().map(|&r| r as f32 / 1000.0).collect();
                let aug = hyper.augment.apply(&m, fov, clip, &mut rng);
                central_features(&aug, clip, out);
                labels.push(train[i].context.index() as u32);
            }
            loss_sum += classifier.update(&x, &labels, kl, &mut rng)? as f64;
            batches += 1;
        }
        let (train_accuracy, ..) = evaluate(classifier, &train, hyper.confidence_threshold)?;
        let (holdout_accuracy, holdout_confidence, holdout_per_class, share, conf_acc) =
            evaluate(classifier, &holdout, hyper.confidence_threshold)?;
        let stats = AppliEpoch {
            epoch,
            loss: (loss_sum / batches.max(1) as f64) as f32,
            train_accuracy,
            holdout_accuracy,
            holdout_confidence,
            holdout_per_class,
            holdout_confident_share: share,
            holdout_confident_accuracy: conf_acc,
            train_scans: train.len(),
            holdout_scans: holdout.len(),
        };
        let stop = observer(&stats).is_break();
        epochs.push(stats);
        if stop {
            break;
        }
    }
    Ok(epochs)
}
