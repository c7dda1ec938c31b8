//! `appl figures`: the README's published figures, re-derived from the committed result files;
//! `--check` fails naming every figure a Markdown file gets wrong, `--write` rewrites them.

use crate::files::write_atomic;
use anyhow::{Context, Result, bail};
use appl_study::figures::{self, InFile};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct FiguresArgs {
    /// The directory of committed result files the figures come from.
    #[arg(long, default_value = "docs/results")]
    pub results: PathBuf,
    /// Compare the figure blocks of this Markdown file with the derived figures; exits non-zero
    /// naming each disagreement (the file's value and the derived one).
    #[arg(long, value_name = "README.md", conflicts_with = "write")]
    pub check: Option<PathBuf>,
    /// Rewrite the figure blocks of this Markdown file with the derived text.
    #[arg(long, value_name = "README.md")]
    pub write: Option<PathBuf>,
}

pub fn run(args: &FiguresArgs) -> Result<()> {
    let blocks = figures::derive(&args.results)?;
    let name_width = blocks.iter().flat_map(|b| b.figures().map(move |f| b.name.len() + 1 + f.name.len())).max();
    let value_width = blocks.iter().flat_map(|b| b.figures().map(|f| f.value.trim().chars().count())).max();
    for b in &blocks {
        for f in b.figures() {
            let name = format!("{}.{}", b.name, f.name);
            let value = if f.value.trim().is_empty() { "(none)" } else { f.value.trim() };
            println!(
                "{name:<nw$}  {value:<vw$}  {}",
                f.sources.join(" + "),
                nw = name_width.unwrap_or(0),
                vw = value_width.unwrap_or(0)
            );
        }
    }
    let count = blocks.iter().map(|b| b.figures().count()).sum::<usize>();
    if let Some(path) = &args.check {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {shown}"))?;
        let mismatches = figures::check(&shown, &text, &blocks)?;
        if !mismatches.is_empty() {
            let lines: Vec<String> =
                mismatches.iter().map(|m| format!("  {}", InFile { path: &shown, mismatch: m })).collect();
            bail!(
                "{shown} disagrees with {} in {} place(s):\n{}",
                args.results.display(),
                mismatches.len(),
                lines.join("\n")
            );
        }
        println!("{shown} agrees with {}: {} blocks, {count} figures", args.results.display(), blocks.len());
    }
    if let Some(path) = &args.write {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {shown}"))?;
        let (rewritten, changed) = figures::rewrite(&shown, &text, &blocks)?;
        if changed.is_empty() {
            println!("{shown} already agrees with {}: nothing to write", args.results.display());
        } else {
            write_atomic(path, rewritten.as_bytes())?;
            println!("{shown}: rewrote {}", changed.join(", "));
        }
    }
    Ok(())
}
