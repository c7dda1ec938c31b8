//! Checkpoints: `NAME.safetensors` (the weights) beside `NAME.json` (everything needed to
//! replay and deploy: method, library, parameter ranges, feedback levels, normalisation,
//! hyperparameters, seed, training counters, code version). Both files are written to a
//! temporary name and renamed, weights first; the JSON records the weights' length and FNV-1a
//! hash, so a truncated, corrupt or mismatched pair is refused with a clear error.

use crate::policy::{Learner, Method, Policy};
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

/// The JSON half of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    pub format: String,
    /// The name runs report as their `method` (e.g. `apple-disc-l3`).
    pub name: String,
    pub method: Method,
    pub library: Vec<ParamSet>,
    pub param_ranges: Vec<RangeCard>,
    pub hyper: Hyper,
    pub seed: u64,
    pub threads: usize,
    /// The feedback budget the run was started with.
    pub budget: u64,
    /// Training worlds (spec text).
    pub worlds: String,
    pub progress: Progress,
    /// Wall time spent training so far, s (informational).
    pub wall_s: f64,
    pub code_version: String,
    /// The weights file, relative to this card.
    pub weights: String,
    pub weights_bytes: u64,
    pub weights_fnv1a: String,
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
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    format!("{h:016x}")
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io { file: path.to_path_buf(), source };
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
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

/// Saves `learner` as `card_file` (JSON) plus its weights beside it. `card.weights*` are filled in.
pub fn save(card_file: &Path, card: &ModelCard, learner: &Learner) -> Result<(), CheckpointError> {
    let weights_file = card_file.with_extension("safetensors");
    let tensors = learner.vars().tensors();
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

fn safetensors_bytes(tensors: &std::collections::HashMap<String, candle_core::Tensor>) -> candle_core::Result<Vec<u8>> {
    // Sorted names make the file a function of the weights alone.
    let mut named: Vec<(&String, &candle_core::Tensor)> = tensors.iter().collect();
    named.sort_by(|a, b| a.0.cmp(b.0));
    safetensors::tensor::serialize(named, None).map_err(|e| candle_core::Error::Msg(e.to_string()))
}

/// A loaded model: its card, the learner with the saved weights, and its frozen policy.
pub struct Loaded {
    pub card: ModelCard,
    pub learner: Learner,
    pub policy: Policy,
}

/// Reads and checks a checkpoint (`DIR`, `DIR/NAME.json` or `DIR/NAME`).
pub fn load(path: &Path) -> Result<Loaded, CheckpointError> {
    let card_file = card_path(path);
    let text = std::fs::read(&card_file).map_err(|source| CheckpointError::Io { file: card_file.clone(), source })?;
    let card: ModelCard = serde_json::from_slice(&text)
        .map_err(|e| CheckpointError::Card { file: card_file.clone(), message: e.to_string() })?;
    let mismatch = |message: String| CheckpointError::Mismatch { file: card_file.clone(), message };
    if card.format != FORMAT {
        return Err(mismatch(format!("format `{}`, this build reads `{FORMAT}`", card.format)));
    }
    card.hyper.validate().map_err(|m| mismatch(format!("hyper: {m}")))?;
    if card.hyper.method != card.method {
        return Err(mismatch(format!("method {} but hyper.method {}", card.method, card.hyper.method)));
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
    let learner = card.hyper.learner(card.library.len(), card.seed).map_err(|e| weights_err(e.to_string()))?;
    learner.vars().load(&tensors).map_err(weights_err)?;
    let policy = learner.policy().map_err(|e| weights_err(e.to_string()))?;
    Ok(Loaded { card, learner, policy })
}
