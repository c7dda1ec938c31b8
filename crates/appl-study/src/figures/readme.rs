//! Finding, checking and rewriting the figure blocks of a Markdown file.
//!
//! A block is the text between `<!-- figure:NAME -->` and `<!-- /figure:NAME -->` (invisible
//! when rendered; on their own lines, or inside a line, but not at the start of a paragraph's
//! continuation line, where CommonMark would end the paragraph). The check compares the block
//! with the derived text, any run of whitespace counting as one space, so re-wrapping a
//! paragraph does not matter; a number that differs is reported as that figure's mismatch.

use super::{Block, FiguresError, Piece};
use std::fmt;
use std::ops::Range;

const OPEN: &str = "<!-- figure:";
const CLOSE: &str = "<!-- /figure:";
const END: &str = "-->";

/// One marked block of the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Marked {
    pub name: String,
    /// Byte range of the text between the markers.
    pub content: Range<usize>,
    /// 1-based line of the opening marker.
    pub line: usize,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset].matches('\n').count() + 1
}

/// The marked blocks of `text`, in order. Unclosed, unopened, nested or repeated markers are
/// errors naming the line.
pub fn marked_blocks(path: &str, text: &str) -> Result<Vec<Marked>, FiguresError> {
    let marker_error = |offset: usize, message: String| FiguresError::Marker {
        path: path.to_string(),
        line: line_of(text, offset),
        message,
    };
    let mut blocks: Vec<Marked> = Vec::new();
    let mut open: Option<(String, usize, usize)> = None;
    let mut at = 0;
    while let Some(found) = text[at..].find("<!-- ").map(|i| at + i) {
        let rest = &text[found..];
        let (is_close, prefix) = if rest.starts_with(OPEN) {
            (false, OPEN)
        } else if rest.starts_with(CLOSE) {
            (true, CLOSE)
        } else {
            at = found + 5;
            continue;
        };
        let end = rest.find(END).ok_or_else(|| marker_error(found, "figure marker without `-->`".into()))?;
        let name = rest[prefix.len()..end].trim().to_string();
        if name.is_empty() || name.contains(char::is_whitespace) {
            return Err(marker_error(found, format!("figure marker with a bad name `{name}`")));
        }
        let after = found + end + END.len();
        match (is_close, open.take()) {
            (false, None) => {
                if blocks.iter().any(|b| b.name == name) {
                    return Err(marker_error(found, format!("figure block `{name}` marked twice")));
                }
                open = Some((name, after, found));
            }
            (false, Some((outer, _, _))) => {
                return Err(marker_error(found, format!("figure block `{name}` opens inside `{outer}`")));
            }
            (true, Some((opened, start, marker))) if opened == name => {
                blocks.push(Marked { name, content: start..found, line: line_of(text, marker) });
            }
            (true, Some((opened, _, _))) => {
                return Err(marker_error(found, format!("`/figure:{name}` closes `{opened}`")));
            }
            (true, None) => return Err(marker_error(found, format!("`/figure:{name}` without an opening marker"))),
        }
        at = after;
    }
    if let Some((name, _, marker)) = open {
        return Err(marker_error(marker, format!("figure block `{name}` is never closed (`{CLOSE}{name} -->`)")));
    }
    Ok(blocks)
}

/// Text with whitespace runs collapsed to one space and trimmed, remembering where each byte
/// came from.
#[derive(Default)]
struct Normalized {
    text: String,
    /// Source offset of every byte of `text`.
    origin: Vec<usize>,
    pending_space: Option<usize>,
}

impl Normalized {
    fn of(s: &str, base: usize) -> Self {
        let mut n = Normalized::default();
        n.push(s, base);
        n
    }
    fn push(&mut self, s: &str, base: usize) {
        for (i, ch) in s.char_indices() {
            if ch.is_whitespace() {
                if !self.text.is_empty() && self.pending_space.is_none() {
                    self.pending_space = Some(base + i);
                }
                continue;
            }
            self.flush();
            let before = self.text.len();
            self.text.push(ch);
            self.origin.extend(std::iter::repeat_n(base + i, self.text.len() - before));
        }
    }
    /// Emits a pending space now, so that it belongs to what was pushed before.
    fn flush(&mut self) {
        if let Some(at) = self.pending_space.take() {
            self.text.push(' ');
            self.origin.push(at);
        }
    }
}

/// What disagrees between a file and the derived figures.
#[derive(Clone, Debug, PartialEq)]
pub enum Mismatch {
    /// A figure's number (or phrase) differs.
    Figure { line: usize, figure: String, readme: String, derived: String, sources: Vec<String> },
    /// The words around the figures differ from the derived text, from `line` on.
    Text { line: usize, block: String, readme: String, derived: String },
    /// The file has no block for a derived one.
    MissingBlock { block: String },
    /// The file marks a block that is not derived.
    UnknownBlock { line: usize, block: String },
}

/// A mismatch with the file it was found in, for display.
pub struct InFile<'a> {
    pub path: &'a str,
    pub mismatch: &'a Mismatch,
}

fn excerpt(s: &str) -> String {
    const MAX: usize = 60;
    match s.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

impl fmt::Display for InFile<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let path = self.path;
        match self.mismatch {
            Mismatch::Figure { line, figure, readme, derived, sources } => write!(
                f,
                "{path}:{line}: figure {figure}: the file says `{readme}`, {} {} `{derived}`",
                sources.join(" and "),
                if sources.len() == 1 { "gives" } else { "give" }
            ),
            Mismatch::Text { line, block, readme, derived } => write!(
                f,
                "{path}:{line}: block {block}: the file reads `{}` where the derived text reads `{}`",
                excerpt(readme),
                excerpt(derived)
            ),
            Mismatch::MissingBlock { block } => {
                write!(f, "{path}: no `{OPEN}{block} -->` … `{CLOSE}{block} -->` block")
            }
            Mismatch::UnknownBlock { line, block } => {
                write!(f, "{path}:{line}: block `{block}` is not a figure block `appl figures` derives")
            }
        }
    }
}

/// The derived block's normalised text, split at its figures: `literals[i]` precedes
/// `figures[i]`, and the last literal ends the block.
struct Template<'b> {
    literals: Vec<String>,
    figures: Vec<&'b super::Figure>,
}

fn template(block: &Block) -> Template<'_> {
    let mut n = Normalized::default();
    let (mut literals, mut figures) = (Vec::new(), Vec::new());
    let mut literal_start = 0;
    for piece in &block.pieces {
        match piece {
            Piece::Text(t) => n.push(t, 0),
            Piece::Figure(fig) => {
                n.flush();
                literals.push(n.text[literal_start..].to_string());
                n.push(&fig.value, 0);
                literal_start = n.text.len();
                figures.push(fig);
            }
        }
    }
    literals.push(n.text[literal_start..].to_string());
    Template { literals, figures }
}

/// Compares one marked block with its derived text.
fn check_block(text: &str, marked: &Marked, block: &Block, out: &mut Vec<Mismatch>) {
    let readme = Normalized::of(&text[marked.content.clone()], marked.content.start);
    let line_at = |pos: usize| {
        let offset = readme.origin.get(pos).copied().unwrap_or(marked.content.end);
        line_of(text, offset)
    };
    let Template { literals, figures } = template(block);
    let r = readme.text.as_str();
    let mut pos = 0;
    let text_mismatch = |pos: usize, derived: &str| {
        let common =
            r[pos..].chars().zip(derived.chars()).take_while(|(a, b)| a == b).map(|(a, _)| a.len_utf8()).sum::<usize>();
        Mismatch::Text {
            line: line_at(pos + common),
            block: marked.name.clone(),
            readme: r[pos + common..].trim_start().to_string(),
            derived: derived[common..].trim_start().to_string(),
        }
    };
    for (i, literal) in literals.iter().enumerate() {
        if i > 0 {
            // The figure before this literal is whatever the file has up to the literal.
            let end = if literal.is_empty() { Some(r.len()) } else { r[pos..].find(literal.as_str()).map(|o| pos + o) };
            let Some(end) = end else {
                out.push(text_mismatch(pos, &format!("{}{literal}", figures[i - 1].value)));
                return;
            };
            let fig = figures[i - 1];
            let found = r[pos..end].trim();
            if found != fig.value.split_whitespace().collect::<Vec<_>>().join(" ") {
                out.push(Mismatch::Figure {
                    line: line_at(pos),
                    figure: format!("{}.{}", block.name, fig.name),
                    readme: found.to_string(),
                    derived: fig.value.clone(),
                    sources: fig.sources.clone(),
                });
            }
            pos = end;
        }
        if !r[pos..].starts_with(literal.as_str()) {
            out.push(text_mismatch(pos, literal));
            return;
        }
        pos += literal.len();
    }
    if pos < r.len() {
        out.push(text_mismatch(pos, ""));
    }
}

/// Every disagreement between the figure blocks of `text` and `blocks`.
pub fn check(path: &str, text: &str, blocks: &[Block]) -> Result<Vec<Mismatch>, FiguresError> {
    let marked = marked_blocks(path, text)?;
    let mut out = Vec::new();
    for m in &marked {
        match blocks.iter().find(|b| b.name == m.name) {
            Some(b) => check_block(text, m, b, &mut out),
            None => out.push(Mismatch::UnknownBlock { line: m.line, block: m.name.clone() }),
        }
    }
    for b in blocks.iter().filter(|b| !marked.iter().any(|m| m.name == b.name)) {
        out.push(Mismatch::MissingBlock { block: b.name.to_string() });
    }
    Ok(out)
}

/// `text` with every figure block replaced by its derived text, and the names of the blocks
/// that changed. Every derived block must be marked and every marked block derived.
pub fn rewrite(path: &str, text: &str, blocks: &[Block]) -> Result<(String, Vec<String>), FiguresError> {
    let marked = marked_blocks(path, text)?;
    let mut problems: Vec<Mismatch> = Vec::new();
    for m in marked.iter().filter(|m| !blocks.iter().any(|b| b.name == m.name)) {
        problems.push(Mismatch::UnknownBlock { line: m.line, block: m.name.clone() });
    }
    for b in blocks.iter().filter(|b| !marked.iter().any(|m| m.name == b.name)) {
        problems.push(Mismatch::MissingBlock { block: b.name.to_string() });
    }
    if !problems.is_empty() {
        let lines: Vec<String> = problems.iter().map(|m| InFile { path, mismatch: m }.to_string()).collect();
        return Err(FiguresError::Data {
            path: path.to_string(),
            message: format!("cannot rewrite: {}", lines.join("; ")),
        });
    }
    let (mut out, mut changed, mut copied) = (String::with_capacity(text.len()), Vec::new(), 0);
    for m in &marked {
        let block = blocks.iter().find(|b| b.name == m.name).expect("checked above");
        let derived = block.render();
        if text[m.content.clone()] != derived {
            changed.push(m.name.clone());
        }
        out.push_str(&text[copied..m.content.start]);
        out.push_str(&derived);
        copied = m.content.end;
    }
    out.push_str(&text[copied..]);
    Ok((out, changed))
}

#[cfg(test)]
mod tests {
    use super::super::{Block, Figure, Piece};
    use super::*;

    fn block() -> Block {
        let fig = |name: &str, value: &str| {
            Piece::Figure(Figure { name: name.into(), value: value.into(), sources: vec!["runs.jsonl".into()] })
        };
        Block {
            name: "demo",
            pieces: vec![
                Piece::Text("success **".into()),
                fig("success", "84.9"),
                Piece::Text(" %**, collision 0.0 %".into()),
                fig("note", ""),
                Piece::Text(",\nmean time ".into()),
                fig("time", "26.38"),
                Piece::Text(" s.".into()),
            ],
        }
    }

    fn readme(body: &str) -> String {
        format!("# Title\n\nintro\n<!-- figure:demo -->\n{body}\n<!-- /figure:demo -->\nafter\n")
    }

    #[test]
    fn agreeing_blocks_pass_whatever_the_wrapping() {
        let text = readme("success **84.9 %**, collision 0.0 %, mean\ntime   26.38 s.");
        assert_eq!(check("R.md", &text, &[block()]).unwrap(), vec![]);
    }

    #[test]
    fn a_different_number_is_that_figure_with_both_values_and_its_line() {
        let text = readme("success **84.9 %**, collision 0.0 %,\nmean time 27.00 s.");
        let found = check("R.md", &text, &[block()]).unwrap();
        assert_eq!(
            found,
            vec![Mismatch::Figure {
                line: 6,
                figure: "demo.time".into(),
                readme: "27.00".into(),
                derived: "26.38".into(),
                sources: vec!["runs.jsonl".into()],
            }]
        );
        let shown = InFile { path: "R.md", mismatch: &found[0] }.to_string();
        assert_eq!(shown, "R.md:6: figure demo.time: the file says `27.00`, runs.jsonl gives `26.38`");
    }

    #[test]
    fn an_empty_figure_that_the_file_fills_is_a_mismatch() {
        let text = readme("success **84.9 %**, collision 0.0 % (one run), mean time 26.38 s.");
        let found = check("R.md", &text, &[block()]).unwrap();
        assert!(
            matches!(&found[..], [Mismatch::Figure { figure, readme, .. }] if figure == "demo.note" && readme == "(one run)"),
            "{found:?}"
        );
    }

    #[test]
    fn changed_wording_is_a_text_mismatch_where_it_starts() {
        let text = readme("success **84.9 %**, collisions 0.0 %, mean time 26.38 s.");
        let found = check("R.md", &text, &[block()]).unwrap();
        match &found[..] {
            [Mismatch::Text { line: 5, block, readme, derived }] => {
                assert_eq!(block, "demo");
                assert!(readme.starts_with("s 0.0 %") && derived.starts_with("0.0 %"), "{readme:?} / {derived:?}");
            }
            other => panic!("{other:?}"),
        }
        let extra = readme("success **84.9 %**, collision 0.0 %, mean time 26.38 s. And more.");
        assert!(
            matches!(&check("R.md", &extra, &[block()]).unwrap()[..], [Mismatch::Text { readme, .. }] if readme == "And more.")
        );
    }

    #[test]
    fn missing_unknown_and_malformed_blocks_are_reported() {
        let found = check("R.md", "no markers", &[block()]).unwrap();
        assert_eq!(found, vec![Mismatch::MissingBlock { block: "demo".into() }]);
        let text = "<!-- figure:other -->x<!-- /figure:other -->";
        assert_eq!(check("R.md", text, &[]).unwrap(), vec![Mismatch::UnknownBlock { line: 1, block: "other".into() }]);
        for (bad, says) in [
            ("a\n<!-- figure:demo -->\nb", "line 2: figure block `demo` is never closed"),
            ("<!-- /figure:demo -->", "without an opening marker"),
            ("<!-- figure:a -->\n<!-- figure:b -->", "line 2: figure block `b` opens inside `a`"),
            ("<!-- figure:a --><!-- /figure:b -->", "`/figure:b` closes `a`"),
            ("<!-- figure:a --><!-- /figure:a --><!-- figure:a --><!-- /figure:a -->", "marked twice"),
        ] {
            let e = check("R.md", bad, &[]).unwrap_err().to_string();
            assert!(e.starts_with("R.md") && e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn rewriting_replaces_only_the_blocks_and_is_idempotent() {
        let text = readme("success **80.0 %**, collision 0.0 %, mean time 26.38 s.");
        let (out, changed) = rewrite("R.md", &text, &[block()]).unwrap();
        assert_eq!(changed, vec!["demo".to_string()]);
        let derived = "success **84.9 %**, collision 0.0 %,\nmean time 26.38 s.";
        assert_eq!(out, format!("# Title\n\nintro\n<!-- figure:demo -->{derived}<!-- /figure:demo -->\nafter\n"));
        assert_eq!(check("R.md", &out, &[block()]).unwrap(), vec![]);
        let (again, changed) = rewrite("R.md", &out, &[block()]).unwrap();
        assert_eq!((again, changed), (out, vec![]));
        assert!(
            rewrite("R.md", "no markers", &[block()]).unwrap_err().to_string().contains("no `<!-- figure:demo -->`")
        );
    }
}
