//! Online learning while a person teaches: each labelled half-second joins the dataset and F_φ
//! (and, for continuous APPLE, the actor) makes `updates_per_sample` updates for it. The
//! [`BackgroundLearner`] does the updates on its own thread and publishes a frozen policy for the
//! session to act with, so the stream never waits for the network; the [`InlineLearner`] does
//! them in `push` (tests, and anyone who wants a session that is a function of its inputs).

use appl_learn::Learner;
use appl_learn::checkpoint::{self, ModelCard};
use appl_learn::dataset::{Dataset, Sample};
use appl_learn::observation::BEAMS;
use appl_learn::policy::Policy;
use appl_learn::train::Hyper;
use appl_world::seed::{label, stream};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};

/// What the learner has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LearnerStatus {
    /// Labelled samples in the dataset.
    pub samples: usize,
    pub updates: u64,
    /// Mean loss of the last few updates (NaN before the first).
    pub loss: f32,
}

/// Takes labelled samples, learns from them, and hands out the latest frozen policy.
pub trait Learn: Send {
    fn push(&mut self, sample: Sample);
    /// Samples from an earlier part of the session (a resumed log): they join the dataset
    /// without owing updates, since the checkpoint already learned from them.
    fn preload(&mut self, samples: Vec<Sample>);
    /// The policy to act with now.
    fn policy(&self) -> Policy;
    fn status(&self) -> LearnerStatus;
    /// Checkpoints the model (the `appl train` format); `card.progress` is filled in.
    fn save(&mut self, card_file: &Path, card: ModelCard) -> Result<(), String>;
}

/// The learning itself, shared by both learners.
struct Trainer {
    learner: Learner,
    dataset: Dataset,
    hyper: Hyper,
    rng: Xoshiro256PlusPlus,
    owed: f64,
    status: LearnerStatus,
    recent_loss: f32,
}

impl Trainer {
    fn new(learner: Learner, hyper: Hyper, seed: u64) -> Trainer {
        Trainer {
            learner,
            dataset: Dataset::new(BEAMS, hyper.dataset_capacity.min(1 << 20)),
            rng: stream(seed, &[label("teach-learner")]),
            hyper,
            owed: 0.0,
            status: LearnerStatus { loss: f32::NAN, ..Default::default() },
            recent_loss: f32::NAN,
        }
    }

    fn add(&mut self, s: &Sample) {
        self.dataset.push(s);
        self.status.samples = self.dataset.len();
        self.owed += self.hyper.updates_per_sample;
    }

    fn preload(&mut self, samples: &[Sample]) {
        for s in samples {
            self.dataset.push(s);
        }
        self.status.samples = self.dataset.len();
    }

    /// One update if one is owed and the warm-up is over; whether it made one.
    fn step(&mut self) -> Result<bool, String> {
        if self.owed < 1.0 || self.dataset.len() < self.hyper.warmup_samples.max(1) {
            return Ok(false);
        }
        self.owed -= 1.0;
        let batch = self.dataset.batch(self.hyper.batch_size, &self.hyper.normalization, &mut self.rng);
        let s = self.learner.update(&batch, &mut self.rng).map_err(|e| e.to_string())?;
        self.recent_loss = if self.recent_loss.is_nan() { s.loss } else { 0.9 * self.recent_loss + 0.1 * s.loss };
        self.status.updates += 1;
        self.status.loss = self.recent_loss;
        Ok(true)
    }

    fn save(&self, card_file: &Path, mut card: ModelCard) -> Result<(), String> {
        card.progress.feedback = self.status.samples as u64;
        card.progress.updates = self.status.updates;
        checkpoint::save(card_file, &card, self.learner.vars()).map_err(|e| e.to_string())
    }
}

/// Updates in `push`, on the caller's thread.
pub struct InlineLearner {
    trainer: Trainer,
}

impl InlineLearner {
    pub fn new(learner: Learner, hyper: Hyper, seed: u64) -> InlineLearner {
        InlineLearner { trainer: Trainer::new(learner, hyper, seed) }
    }
}

impl Learn for InlineLearner {
    fn push(&mut self, sample: Sample) {
        self.trainer.add(&sample);
        while let Ok(true) = self.trainer.step() {}
    }
    fn preload(&mut self, samples: Vec<Sample>) {
        self.trainer.preload(&samples);
    }
    fn policy(&self) -> Policy {
        self.trainer.learner.policy().expect("copying weights on the CPU does not fail")
    }
    fn status(&self) -> LearnerStatus {
        self.trainer.status
    }
    fn save(&mut self, card_file: &Path, card: ModelCard) -> Result<(), String> {
        self.trainer.save(card_file, card)
    }
}

enum Request {
    Sample(Box<Sample>),
    Preload(Vec<Sample>),
    Save { file: PathBuf, card: Box<ModelCard>, reply: Sender<Result<(), String>> },
}

struct Published {
    policy: Policy,
    status: LearnerStatus,
    error: Option<String>,
}

/// Updates on a thread of its own; publishes a frozen policy after every few updates.
pub struct BackgroundLearner {
    requests: Sender<Request>,
    published: Arc<Mutex<Published>>,
    samples: usize,
}

/// Updates between two published policies (the session sees a model at most this stale).
const PUBLISH_EVERY: u64 = 4;

impl BackgroundLearner {
    pub fn new(learner: Learner, hyper: Hyper, seed: u64) -> BackgroundLearner {
        let mut trainer = Trainer::new(learner, hyper, seed);
        let published = Arc::new(Mutex::new(Published {
            policy: trainer.learner.policy().expect("copying weights on the CPU does not fail"),
            status: trainer.status,
            error: None,
        }));
        let (requests, rx) = channel();
        let shared = published.clone();
        std::thread::Builder::new()
            .name("teach-learner".into())
            .spawn(move || Self::serve(&mut trainer, &rx, &shared))
            .expect("spawning the learner thread");
        BackgroundLearner { requests, published, samples: 0 }
    }

    fn serve(trainer: &mut Trainer, rx: &Receiver<Request>, shared: &Mutex<Published>) {
        let publish = |t: &Trainer, error: Option<String>| {
            let policy = t.learner.policy().expect("copying weights on the CPU does not fail");
            let mut p = shared.lock().unwrap_or_else(|e| e.into_inner());
            p.policy = policy;
            p.status = t.status;
            if error.is_some() {
                p.error = error;
            }
        };
        let mut since_publish = 0;
        loop {
            // Block only when there is nothing to learn.
            let request = if trainer.owed >= 1.0 && trainer.dataset.len() >= trainer.hyper.warmup_samples.max(1) {
                match rx.try_recv() {
                    Ok(r) => Some(r),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            } else {
                if since_publish > 0 {
                    publish(trainer, None);
                    since_publish = 0;
                }
                match rx.recv() {
                    Ok(r) => Some(r),
                    Err(_) => return,
                }
            };
            match request {
                Some(Request::Sample(s)) => {
                    trainer.add(&s);
                    shared.lock().unwrap_or_else(|e| e.into_inner()).status.samples = trainer.status.samples;
                }
                Some(Request::Preload(samples)) => {
                    trainer.preload(&samples);
                    shared.lock().unwrap_or_else(|e| e.into_inner()).status.samples = trainer.status.samples;
                }
                Some(Request::Save { file, card, reply }) => {
                    let _ = reply.send(trainer.save(&file, *card));
                }
                None => match trainer.step() {
                    Ok(_) => {
                        since_publish += 1;
                        if since_publish >= PUBLISH_EVERY {
                            publish(trainer, None);
                            since_publish = 0;
                        }
                    }
                    Err(e) => {
                        // A failed update stops learning but not the session; the page shows it.
                        trainer.owed = 0.0;
                        publish(trainer, Some(e));
                    }
                },
            }
        }
    }

    /// The last error of the learner thread, if an update failed.
    pub fn error(&self) -> Option<String> {
        self.published.lock().unwrap_or_else(|e| e.into_inner()).error.clone()
    }
}

impl Learn for BackgroundLearner {
    fn push(&mut self, sample: Sample) {
        self.samples += 1;
        let _ = self.requests.send(Request::Sample(Box::new(sample)));
    }
    fn preload(&mut self, samples: Vec<Sample>) {
        self.samples += samples.len();
        let _ = self.requests.send(Request::Preload(samples));
    }
    fn policy(&self) -> Policy {
        self.published.lock().unwrap_or_else(|e| e.into_inner()).policy.clone()
    }
    fn status(&self) -> LearnerStatus {
        let s = self.published.lock().unwrap_or_else(|e| e.into_inner()).status;
        LearnerStatus { samples: s.samples.max(self.samples), ..s }
    }
    fn save(&mut self, card_file: &Path, card: ModelCard) -> Result<(), String> {
        let (reply, answer) = channel();
        self.requests
            .send(Request::Save { file: card_file.to_path_buf(), card: Box::new(card), reply })
            .map_err(|_| "the learner thread has stopped".to_string())?;
        answer.recv().map_err(|_| "the learner thread has stopped".to_string())?
    }
}

/// The learner's settings for teaching, in the browser or on a robot: the paper's networks with
/// two feedback levels (bad, good), and a dataset of hundreds rather than millions, so more
/// updates per label and a short warm-up.
pub fn teach_hyper(method: appl_learn::policy::Method) -> Hyper {
    Hyper {
        batch_size: 32,
        updates_per_sample: 16.0,
        warmup_samples: 8,
        dataset_capacity: 100_000,
        ..Hyper::paper(method, appl_learn::feedback::Levels::Discrete(2))
    }
}

/// Why a session's learner could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    #[error("{}: {source}", .path.display())]
    Checkpoint { path: PathBuf, source: checkpoint::CheckpointError },
    #[error("{} is not an APPLE model", .0.display())]
    NotApple(PathBuf),
    #[error("{}: its method or library differs from the session log's", .0.display())]
    Mismatch(PathBuf),
    #[error("cannot build the learner: {0}")]
    Build(String),
}

/// The background learner of a session being resumed from `dir`: its checkpoint (`model.json`)
/// with the log's `samples` preloaded, or a fresh learner that learns them again where there is
/// no checkpoint yet (stopped before the first save) or it was cut short while saving (weights
/// written, card not). The second value says why, in the latter case.
pub fn restore(
    dir: &Path,
    header: &crate::log::Header,
    samples: Vec<Sample>,
    hyper: Hyper,
) -> Result<(BackgroundLearner, Option<String>), RestoreError> {
    let card_file = dir.join("model.json");
    let (loaded, note) = match checkpoint::load(&card_file) {
        Ok(loaded) => (Some(loaded), None),
        Err(e @ checkpoint::CheckpointError::Weights { .. }) if card_file.exists() => (
            None,
            Some(format!(
                "{e}; the checkpoint was cut short (a crash while saving), so the model is learned again from the log's {} samples",
                samples.len()
            )),
        ),
        Err(_) if !card_file.exists() => (None, None),
        Err(source) => return Err(RestoreError::Checkpoint { path: card_file, source }),
    };
    let learner = if let Some(loaded) = loaded {
        let checkpoint::Model::Apple(l) = loaded.model else { return Err(RestoreError::NotApple(card_file)) };
        if loaded.card.method != header.method || loaded.card.library != header.library {
            return Err(RestoreError::Mismatch(card_file));
        }
        let mut b = BackgroundLearner::new(l, hyper, header.seed);
        b.preload(samples);
        b
    } else {
        let fresh = hyper.learner(header.library.len(), header.seed).map_err(|e| RestoreError::Build(e.to_string()))?;
        let mut b = BackgroundLearner::new(fresh, hyper, header.seed);
        for s in samples {
            b.push(s);
        }
        b
    };
    Ok((learner, note))
}
