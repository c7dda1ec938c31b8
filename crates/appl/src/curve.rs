//! Learning curves on disk: `curve.csv` (one row per round or epoch) and its drawing
//! `curve.png`/`.svg`, shared by every `appl train` method.

use crate::files::{with_atomic, write_atomic};
use anyhow::Result;
use appl_render::Chart;
use std::path::Path;

/// Column `y` against column `x` of CSV rows (unparsable cells are NaN, which charts skip).
pub fn column(rows: &[String], x: usize, y: usize) -> Vec<(f64, f64)> {
    rows.iter()
        .map(|r| {
            let v: Vec<f64> = r.split(',').map(|t| t.parse().unwrap_or(f64::NAN)).collect();
            (v[x], v[y])
        })
        .collect()
}

/// Moving mean over a window of a fifteenth of the points (per-round values are noisy).
pub fn smooth(pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let w = (pts.len() / 15).max(1);
    (0..pts.len())
        .map(|i| {
            let vals: Vec<f64> = pts[i.saturating_sub(w)..=i].iter().map(|p| p.1).filter(|v| v.is_finite()).collect();
            (pts[i].0, if vals.is_empty() { f64::NAN } else { vals.iter().sum::<f64>() / vals.len() as f64 })
        })
        .collect()
}

/// Draws `chart` as `dir/curve.png` and `dir/curve.svg`, atomically.
pub fn draw(dir: &Path, chart: &Chart) -> Result<()> {
    for ext in ["png", "svg"] {
        let path = dir.join(format!("curve.{ext}"));
        with_atomic(&path, |tmp| appl_render::chart_to_file(chart, tmp).map_err(Into::into))?;
    }
    Ok(())
}

/// Writes `dir/curve.csv` (`header` then `rows`) and draws `chart`.
pub fn write(dir: &Path, header: &str, rows: &[String], chart: &Chart) -> Result<()> {
    write_atomic(&dir.join("curve.csv"), format!("{header}\n{}\n", rows.join("\n")).as_bytes())?;
    draw(dir, chart)
}
