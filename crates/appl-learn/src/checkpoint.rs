//! Checkpoints: `NAME.safetensors` (the weights) beside `NAME.json` (everything needed to
//! replay and deploy: method, library, parameter ranges, feedback levels, normalisation,
//! hyperparameters, seed, training counters, code version). Both files are written to a
//! temporary name and renamed, weights first; the JSON records the weights' length and FNV-1a
//! hash, so a truncated, corrupt or mismatched pair is refused with a clear error.

use crate::baselines::appli::context::Context;
use crate::baselines::appli::train::AppliHyper;
use crate::baselines::appli::{AppliPolicy, Classifier};
use crate::baselines::applr::td3::Td3;
use crate::baselines::applr::{ApplrHyper, ApplrPolicy};
use crate::nn::nets::Vars;
use crate::policy::{Deployed, Learner, Method, Policy};
use crate::train::{Hyper, Progress};
use appl_nav::params::{PARAMS, ParamSet};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format tag of the JSON card.
pub const FORMAT: &str = "appl-model/1";

/// A parameter's range as the model was trained with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeCard {
    pub name: String,
    pub min: f64,
    pub max: f64,
    pub integer: bool,
}

/// Each method's hyperparameters, as the card's `hyper` holds them.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum MethodHyper {
    Apple(Hyper),
    Appli(AppliHyper),
    Applr(ApplrHyper),
}

impl MethodHyper {
    pub fn validate(&self) -> Result<(), String> {
        match self {
            MethodHyper::Apple(h) => h.validate(),
            MethodHyper::Appli(h) => h.validate(),
            MethodHyper::Applr(h) => h.validate(),
        }
    }

    pub fn apple(&self) -> Option<&Hyper> {
        match self {
            MethodHyper::Apple(h) => Some(h),
            _ => None,
        }
    }
}

/// The JSON half of a checkpoint. Read in two stages: the raw card (with `hyper` left as JSON),
/// then `hyper` typed by `method`, so an error names the method's own fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawCard")]
pub struct ModelCard {
    pub format: String,
    /// The name runs report as their `method` (e.g. `apple-disc-l3`).
    pub name: String,
    pub method: Method,
    pub library: Vec<ParamSet>,
    pub param_ranges: Vec<RangeCard>,
    pub hyper: MethodHyper,
    pub seed: u64,
    pub threads: usize,
    /// The feedback budget the run was started with.
    pub budget: u64,
    /// Training worlds (spec text).
    pub worlds: String,
    /// The navigation tier the model was trained in (cards from before the fast tier existed
    /// were trained in the faithful one, and read as such).
    pub tier: appl_nav::move_base::Tier,
    /// The simulator's physics the model was trained in (cards from before the Jackal physics
    /// existed were trained with the ideal one, and read as such).
    pub physics: appl_sim::Physics,
    pub progress: Progress,
    /// Wall time spent training so far, s (informational).
    pub wall_s: f64,
    pub code_version: String,
    /// The weights file, relative to this card.
    pub weights: String,
    pub weights_bytes: u64,
    pub weights_fnv1a: String,
    /// What an exact resume reads (cards from before it existed have none: their resume goes on
    /// from the counters alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resume: Option<ResumeCard>,
}

impl ModelCard {
    /// A new model's card, before training: seed 0, one thread, no budget, worlds or progress,
    /// the default tier and physics, today's parameter ranges; saving fills in the weights.
    /// Callers set the rest with struct-update syntax.
    pub fn new(
        name: String,
        method: Method,
        library: Vec<ParamSet>,
        hyper: MethodHyper,
        code_version: String,
    ) -> ModelCard {
        ModelCard {
            format: String::new(),
            name,
            method,
            library,
            param_ranges: current_ranges(),
            hyper,
            seed: 0,
            threads: 1,
            budget: 0,
            worlds: String::new(),
            tier: appl_nav::move_base::Tier::default(),
            physics: appl_sim::Physics::default(),
            progress: Progress::default(),
            wall_s: 0.0,
            code_version,
            weights: String::new(),
            weights_bytes: 0,
            weights_fnv1a: String::new(),
            resume: None,
        }
    }
}

/// A file beside the card, with what it must hold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRef {
    /// Relative to the card's directory.
    pub file: String,
    pub bytes: u64,
    pub fnv1a: String,
    /// Samples in a dataset chunk (0 for other files).
    #[serde(default)]
    pub samples: u64,
}

/// A checkpoint's resume state: the training loop's state at the round boundary it was saved
/// at, the learner's (weights and optimiser moments, which can differ from the saved model's:
/// see `train::Round::resume_learner`), and the dataset as append-only chunks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumeCard {
    /// A safetensors file of the learner's state.
    pub learner: FileRef,
    /// Each optimiser's step count.
    pub optimizer_steps: std::collections::BTreeMap<String, u64>,
    /// The dataset's samples in the order they were pushed, chunk after chunk.
    pub chunks: Vec<FileRef>,
    /// The training loop's state (`train::RoundState` for APPLE).
    pub round: serde_json::Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCard {
    format: String,
    name: String,
    method: Method,
    library: Vec<ParamSet>,
    param_ranges: Vec<RangeCard>,
    hyper: serde_json::Value,
    seed: u64,
    threads: usize,
    budget: u64,
    worlds: String,
    #[serde(default)]
    tier: appl_nav::move_base::Tier,
    #[serde(default = "ideal_physics")]
    physics: appl_sim::Physics,
    progress: Progress,
    wall_s: f64,
    code_version: String,
    weights: String,
    weights_bytes: u64,
    weights_fnv1a: String,
    #[serde(default)]
    resume: Option<ResumeCard>,
}

fn ideal_physics() -> appl_sim::Physics {
    appl_sim::Physics::Ideal
}

impl TryFrom<RawCard> for ModelCard {
    type Error = String;
    fn try_from(r: RawCard) -> Result<ModelCard, String> {
        let typed = |e: serde_json::Error| format!("hyper (for {}): {e}", r.method);
        let hyper = match r.method {
            Method::Discrete | Method::Continuous => {
                MethodHyper::Apple(serde_json::from_value(r.hyper.clone()).map_err(typed)?)
            }
            Method::Appli => MethodHyper::Appli(serde_json::from_value(r.hyper.clone()).map_err(typed)?),
            Method::Applr => MethodHyper::Applr(serde_json::from_value(r.hyper.clone()).map_err(typed)?),
        };
        Ok(ModelCard {
            format: r.format,
            name: r.name,
            method: r.method,
            library: r.library,
            param_ranges: r.param_ranges,
            hyper,
            seed: r.seed,
            threads: r.threads,
            budget: r.budget,
            worlds: r.worlds,
            tier: r.tier,
            physics: r.physics,
            progress: r.progress,
            wall_s: r.wall_s,
            code_version: r.code_version,
            weights: r.weights,
            weights_bytes: r.weights_bytes,
            weights_fnv1a: r.weights_fnv1a,
            resume: r.resume,
        })
    }
}

/// A trained model of any method.
pub enum Model {
    Apple(Learner),
    Appli(Box<Classifier>),
    Applr(Box<Td3>),
}

impl Model {
    pub fn vars(&self) -> &Vars {
        match self {
            Model::Apple(l) => l.vars(),
            Model::Appli(c) => &c.vars,
            Model::Applr(t) => &t.vars,
        }
    }
}

/// The library indices APPLI's classes select (θ2…θ7 of the library, or θ2…θ5 for a four-context
/// rule), and a check that the library has them.
pub fn appli_class_sets(library: &[ParamSet], classes: &[Context]) -> Result<Vec<usize>, String> {
    let sets: Vec<usize> = classes.iter().map(|c| c.index() + 1).collect();
    if library.len() < sets.len() + 1 {
        return Err(format!(
            "APPLI needs a library of at least {} sets (the default, then {}), this one has {}",
            sets.len() + 1,
            classes.iter().map(|c| c.set_name()).collect::<Vec<_>>().join(", "),
            library.len()
        ));
    }
    Ok(sets)
}

/// Why a checkpoint cannot be written or read. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{file}: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: not a model card: {message}")]
    Card { file: PathBuf, message: String },
    #[error("{file}: {message}")]
    Weights { file: PathBuf, message: String },
    #[error("{file}: {message}")]
    Mismatch { file: PathBuf, message: String },
}

fn fnv1a(bytes: &[u8]) -> String {
    let mut h = Fnv1a::default();
    h.update(bytes);
    h.hex()
}

/// FNV-1a, 64 bits, fed piece by piece.
#[derive(Clone, Copy)]
pub(crate) struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    pub(crate) fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }

    pub(crate) fn hex(self) -> String {
        format!("{:016x}", self.0)
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io { file: path.to_path_buf(), source };
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    let written = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        // A write cut short (a full disk) leaves nothing behind to hold the space.
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(io)
}

/// The card path for a model path given as `DIR`, `DIR/NAME.json` or `DIR/NAME`.
pub fn card_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("model.json")
    } else if path.extension().is_some_and(|e| e == "json") {
        path.to_path_buf()
    } else {
        path.with_extension("json")
    }
}

/// The parameter ranges in force now.
pub fn current_ranges() -> Vec<RangeCard> {
    PARAMS.iter().map(|p| RangeCard { name: p.name.into(), min: p.min, max: p.max, integer: p.integer }).collect()
}

/// Saves the model's `vars` as `card_file` (JSON) plus its weights beside it. `card.weights*`
/// are filled in.
pub fn save(card_file: &Path, card: &ModelCard, vars: &Vars) -> Result<(), CheckpointError> {
    let weights_file = card_file.with_extension("safetensors");
    let tensors = vars.tensors();
    let bytes = safetensors_bytes(&tensors)
        .map_err(|e| CheckpointError::Weights { file: weights_file.clone(), message: e.to_string() })?;
    write_atomic(&weights_file, &bytes)?;
    let mut card = card.clone();
    card.format = FORMAT.into();
    card.weights = weights_file.file_name().expect("a file name").to_string_lossy().into_owned();
    card.weights_bytes = bytes.len() as u64;
    card.weights_fnv1a = fnv1a(&bytes);
    let json = serde_json::to_vec_pretty(&card).expect("a card serialises");
    write_atomic(card_file, &json)
}

/// [`save`], plus what an exact resume needs: the learner's state as `resume-TAG.safetensors`
/// beside the card, the dataset chunks written so far (sealed by [`ChunkWriter::seal`]) and the
/// loop's `round` state. The card is written last: it is the commit point, so a kill at any
/// moment leaves the previous checkpoint or this one. Resume files the new card does not name
/// are removed afterwards.
pub fn save_resumable(
    card_file: &Path,
    card: &ModelCard,
    vars: &Vars,
    learner: &crate::policy::LearnerState,
    tag: u64,
    chunks: &[FileRef],
    round: serde_json::Value,
) -> Result<(), CheckpointError> {
    let dir = card_file.parent().unwrap_or(Path::new("."));
    let name = format!("resume-{tag:08}.safetensors");
    let file = dir.join(&name);
    let bytes = safetensors_bytes(&learner.tensors)
        .map_err(|e| CheckpointError::Weights { file: file.clone(), message: e.to_string() })?;
    write_atomic(&file, &bytes)?;
    let mut card = card.clone();
    card.resume = Some(ResumeCard {
        learner: FileRef { file: name.clone(), bytes: bytes.len() as u64, fnv1a: fnv1a(&bytes), samples: 0 },
        optimizer_steps: learner.steps.clone(),
        chunks: chunks.to_vec(),
        round,
    });
    save(card_file, &card, vars)?;
    // Older learner states are no longer named by any card.
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with("resume-") && n.ends_with(".safetensors") && n != name {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}

/// What [`read_resume`] gives: the learner's state and the records of the chunks (dataset samples
/// or replay transitions), read chunk by chunk as they are consumed; each chunk's length and hash
/// are checked when it ends.
pub struct ResumeFiles<T> {
    pub learner: crate::policy::LearnerState,
    pub records: crate::chunks::Chunks<T>,
}

/// Reads the resume files a card names (`card_file` is the card's path).
pub fn read_resume<T: crate::chunks::ChunkRecord>(
    card_file: &Path,
    resume: &ResumeCard,
) -> Result<ResumeFiles<T>, CheckpointError> {
    let dir = card_file.parent().unwrap_or(Path::new(".")).to_path_buf();
    let file = dir.join(&resume.learner.file);
    let bytes = std::fs::read(&file).map_err(|source| CheckpointError::Io { file: file.clone(), source })?;
    check_ref(&file, &resume.learner, bytes.len() as u64, &fnv1a(&bytes))?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu).map_err(|e| {
        CheckpointError::Weights { file: file.clone(), message: format!("not a safetensors file: {e}") }
    })?;
    Ok(ResumeFiles {
        learner: crate::policy::LearnerState { tensors, steps: resume.optimizer_steps.clone() },
        records: crate::chunks::Chunks::open(&dir, &resume.chunks),
    })
}

pub(crate) fn check_ref(file: &Path, r: &FileRef, bytes: u64, hash: &str) -> Result<(), CheckpointError> {
    if bytes != r.bytes || hash != r.fnv1a {
        return Err(CheckpointError::Mismatch {
            file: file.to_path_buf(),
            message: format!(
                "{bytes} bytes with hash {hash}, but the card expects {} bytes with hash {} (truncated, corrupt or from another save)",
                r.bytes, r.fnv1a
            ),
        });
    }
    Ok(())
}

fn safetensors_bytes(tensors: &std::collections::HashMap<String, candle_core::Tensor>) -> candle_core::Result<Vec<u8>> {
    // Sorted names make the file a function of the weights alone.
    let mut named: Vec<(&String, &candle_core::Tensor)> = tensors.iter().collect();
    named.sort_by(|a, b| a.0.cmp(b.0));
    safetensors::tensor::serialize(named, None).map_err(|e| candle_core::Error::Msg(e.to_string()))
}

/// A loaded model: its card, the model with the saved weights, and its frozen policy.
pub struct Loaded {
    pub card: ModelCard,
    pub model: Model,
    pub policy: Policy,
}

impl Loaded {
    /// Ready to drive, continuous APPLE in `mode`.
    pub fn deployed(&self, mode: crate::policy::Deployment) -> Deployed {
        Deployed {
            mode,
            name: self.card.name.clone(),
            method: self.card.method,
            policy: self.policy.clone(),
            library: self.card.library.clone(),
            normalization: self.card.hyper.apple().map(|h| h.normalization).unwrap_or_default(),
        }
    }
}

/// Reads and checks a checkpoint (`DIR`, `DIR/NAME.json` or `DIR/NAME`).
pub fn load(path: &Path) -> Result<Loaded, CheckpointError> {
    let (card_file, card) = read_card(path)?;
    let weights_file = card_file.with_file_name(&card.weights);
    let bytes =
        std::fs::read(&weights_file).map_err(|source| CheckpointError::Io { file: weights_file.clone(), source })?;
    let weights_err = |message: String| CheckpointError::Weights { file: weights_file.clone(), message };
    if bytes.len() as u64 != card.weights_bytes || fnv1a(&bytes) != card.weights_fnv1a {
        return Err(weights_err(format!(
            "{} bytes with hash {}, but the card expects {} bytes with hash {} (truncated, corrupt or from another save)",
            bytes.len(),
            fnv1a(&bytes),
            card.weights_bytes,
            card.weights_fnv1a
        )));
    }
    let tensors = candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu)
        .map_err(|e| weights_err(format!("not a safetensors file: {e}")))?;
    let built = build(&card).map_err(|e| weights_err(e.to_string()))?;
    built.vars().load(&tensors).map_err(weights_err)?;
    let policy = policy_of(&card, &built).map_err(weights_err)?;
    Ok(Loaded { card, model: built, policy })
}

/// Reads and checks a checkpoint's card alone; returns the card file's path with it.
pub fn read_card(path: &Path) -> Result<(PathBuf, ModelCard), CheckpointError> {
    let card_file = card_path(path);
    let text = std::fs::read(&card_file).map_err(|source| CheckpointError::Io { file: card_file.clone(), source })?;
    let card: ModelCard = serde_json::from_slice(&text)
        .map_err(|e| CheckpointError::Card { file: card_file.clone(), message: e.to_string() })?;
    let mismatch = |message: String| CheckpointError::Mismatch { file: card_file.clone(), message };
    if card.format != FORMAT {
        return Err(mismatch(format!("format `{}`, this build reads `{FORMAT}`", card.format)));
    }
    card.hyper.validate().map_err(|m| mismatch(format!("hyper: {m}")))?;
    if let MethodHyper::Apple(h) = &card.hyper
        && !h.scale.is_resolved()
    {
        return Err(mismatch("hyper.scale: quantile bins without their fitted edges".into()));
    }
    if let MethodHyper::Apple(h) = &card.hyper
        && h.method != card.method
    {
        return Err(mismatch(format!("method {} but hyper.method {}", card.method, h.method)));
    }
    if card.library.is_empty() {
        return Err(mismatch("the library is empty".into()));
    }
    for set in &card.library {
        set.validate().map_err(|e| mismatch(format!("library set `{}`: {e}", set.name)))?;
    }
    if card.param_ranges != current_ranges() {
        return Err(mismatch(
            "parameter ranges differ from this build's (the model was trained on another box)".into(),
        ));
    }
    Ok((card_file, card))
}

/// A model of the card's method and shape (weights drawn from its seed, to be overwritten).
pub fn build(card: &ModelCard) -> candle_core::Result<Model> {
    Ok(match &card.hyper {
        MethodHyper::Apple(h) => Model::Apple(h.learner(card.library.len(), card.seed)?),
        MethodHyper::Appli(h) => Model::Appli(Box::new(h.classifier(card.seed)?)),
        MethodHyper::Applr(h) => Model::Applr(Box::new(h.agent(card.seed)?)),
    })
}

/// The frozen policy of a trained model.
pub fn policy_of(card: &ModelCard, model: &Model) -> Result<Policy, String> {
    Ok(match (model, &card.hyper) {
        (Model::Apple(l), _) => l.policy().map_err(|e| e.to_string())?,
        (Model::Appli(c), MethodHyper::Appli(h)) => {
            let sets = appli_class_sets(&card.library, h.context_rule.classes())?;
            Policy::Appli(AppliPolicy::new(c.frozen().map_err(|e| e.to_string())?, h.confidence_threshold, sets, 0))
        }
        (Model::Applr(t), MethodHyper::Applr(h)) => {
            Policy::Applr(ApplrPolicy { actor: t.actor().map_err(|e| e.to_string())?, hyper: h.clone() })
        }
        _ => return Err(format!("the model does not match method {}", card.method)),
    })
}
