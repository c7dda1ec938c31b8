//! appl from Python. The Rust core — the Gymnasium environment's episodes ([`env`]), trained
//! models ([`model`]), APPLE trained from caller-supplied feedback ([`trainer`]), one-shot
//! episodes and worlds ([`api`]) — builds and is tested without Python; the PyO3 bindings
//! (`python.rs`, feature `python`, which maturin turns on) only convert arguments and results,
//! release the GIL around the work, and turn every error (and any panic) into a Python exception
//! naming the argument at fault. The Python package itself (Gymnasium registration, the env
//! classes) is under `python/appl/`.

pub mod api;
pub mod env;
pub mod error;
pub mod model;
pub mod trainer;

#[cfg(feature = "python")]
mod python;

pub use error::FieldError;
