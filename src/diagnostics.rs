//! Located, human-readable problems: what is wrong, where (file, line, column and the line
//! itself), and what would fix it.
//!
//! Graph loading collects every [`Diagnostic`] it finds before any work starts; the CLI prints
//! them all at once and exits with code 2.

use std::fmt;
use std::path::{Path, PathBuf};

/// A graph or command-line file's text, for turning byte offsets into positions.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// The path as the user gave it.
    pub path: PathBuf,
    /// The whole text.
    pub text: String,
}

/// Where a problem is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    /// A place in a file: 1-based line and column (in characters), the line's text and the
    /// length of the marked part (in characters, at least 1).
    File { path: PathBuf, line: usize, col: usize, line_text: String, len: usize },
    /// A command-line argument, e.g. `--set camera.fov=abc`.
    CommandLine(String),
}

/// One problem.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// What is wrong, in one line.
    pub message: String,
    /// Where, when known.
    pub location: Option<Location>,
    /// Further lines: suggestions (`help: ...`) and context (`note: ...`).
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// A problem with no location.
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into(), location: None, notes: Vec::new() }
    }

    /// Sets the location.
    pub fn at(mut self, location: Option<Location>) -> Self {
        self.location = location;
        self
    }

    /// Adds a `help:` line.
    pub fn help(mut self, text: impl Into<String>) -> Self {
        self.notes.push(format!("help: {}", text.into()));
        self
    }

    /// Adds a `note:` line.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.notes.push(format!("note: {}", text.into()));
        self
    }
}

impl SourceFile {
    /// Reads a file.
    pub fn read(path: &Path) -> std::io::Result<Self> {
        let bytes = regionink_core::context::read_regular_file(path)?;
        let text = String::from_utf8(bytes)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))?;
        Ok(Self { path: path.to_path_buf(), text })
    }

    /// The location of the `len` bytes at byte `offset` (clamped to the text).
    pub fn locate(&self, offset: usize, len: usize) -> Location {
        let offset = floor_char_boundary(&self.text, offset.min(self.text.len()));
        let line_start = self.text[..offset].rfind('\n').map_or(0, |i| i + 1);
        let line_end = self.text[offset..].find('\n').map_or(self.text.len(), |i| offset + i);
        let line = self.text[..offset].matches('\n').count() + 1;
        let col = self.text[line_start..offset].chars().count() + 1;
        let end = floor_char_boundary(&self.text, (offset + len).min(line_end));
        let len = self.text[offset..end].chars().count().max(1);
        let line_text = self.text[line_start..line_end].trim_end_matches('\r').to_string();
        Location::File { path: self.path.clone(), line, col, line_text, len }
    }

    /// The location of a 1-based (line, column) position, as RON errors give them.
    pub fn locate_line_col(&self, line: usize, col: usize) -> Location {
        self.locate(self.offset_of_line_col(line, col), 1)
    }

    /// Byte offset of a 1-based (line, column-in-characters) position.
    pub fn offset_of_line_col(&self, line: usize, col: usize) -> usize {
        let mut offset = 0;
        for (i, l) in self.text.split_inclusive('\n').enumerate() {
            if i + 1 == line {
                let within: usize = l.chars().take(col.saturating_sub(1)).map(char::len_utf8).sum();
                return offset + within;
            }
            offset += l.len();
        }
        self.text.len()
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The most characters of a source line a diagnostic shows.
const SNIPPET_CHARS: usize = 120;

/// The part of `line` shown under a diagnostic: all of it when short, else a window of
/// [`SNIPPET_CHARS`] around the 0-based character column `col` with `…` where it was cut.
/// Returns the text, the column within it and the caret length.
fn snippet(line: &str, col: usize, len: usize) -> (String, usize, usize) {
    let total = line.chars().count();
    if total <= SNIPPET_CHARS {
        return (line.to_string(), col, len);
    }
    // A column may point just past the line's end (an error at the end of the input).
    let col = col.min(total);
    let start = col.saturating_sub(SNIPPET_CHARS / 2).min(total - SNIPPET_CHARS);
    let end = start + SNIPPET_CHARS;
    let mut shown: String = line.chars().skip(start).take(SNIPPET_CHARS).collect();
    let mut at = col - start;
    if start > 0 {
        shown.insert(0, '…');
        at += 1;
    }
    if end < total {
        shown.push('…');
    }
    (shown, at, len.min(end.saturating_sub(col)).max(1))
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "error: {}", self.message)?;
        match &self.location {
            Some(Location::File { path, line, col, line_text, len }) => {
                let gutter = line.to_string().len();
                writeln!(f, "{:gutter$}--> {}:{line}:{col}", "", path.display())?;
                writeln!(f, "{:gutter$} |", "")?;
                let (shown, at, len) = snippet(line_text, col.saturating_sub(1), *len);
                writeln!(f, "{line} | {shown}")?;
                let pad: String = shown.chars().take(at).map(|c| if c == '\t' { '\t' } else { ' ' }).collect();
                writeln!(f, "{:gutter$} | {pad}{}", "", "^".repeat(len))?;
                for note in &self.notes {
                    writeln!(f, "{:gutter$} = {note}", "")?;
                }
            }
            Some(Location::CommandLine(arg)) => {
                writeln!(f, "  --> command line: {arg}")?;
                for note in &self.notes {
                    writeln!(f, "   = {note}")?;
                }
            }
            None => {
                for note in &self.notes {
                    writeln!(f, "   = {note}")?;
                }
            }
        }
        Ok(())
    }
}

/// Several problems, printed one after another.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for d in &self.0 {
            writeln!(f, "{d}")?;
        }
        let n = self.0.len();
        write!(f, "{n} problem{} found", if n == 1 { "" } else { "s" })
    }
}

impl std::error::Error for Diagnostics {}

/// The names among `known` closest to `name`, for "did you mean" suggestions.
pub fn nearest<'a>(name: &str, known: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    known
        .into_iter()
        .map(|k| (strsim::damerau_levenshtein(name, k), k))
        .filter(|(d, k)| *d <= (k.len().max(name.len()) / 3).max(2))
        .min()
        .map(|(_, k)| k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_gives_line_col_and_line_text() {
        let src = SourceFile { path: "g.ron".into(), text: "(\n  a: 1,\n  bé: xyz,\n)".into() };
        let off = src.text.find("xyz").unwrap();
        match src.locate(off, 3) {
            Location::File { line, col, line_text, len, .. } => {
                assert_eq!((line, col, len), (3, 7, 3));
                assert_eq!(line_text, "  bé: xyz,");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(src.offset_of_line_col(3, 7), off);
    }

    #[test]
    fn a_long_line_is_shown_around_its_column() {
        let text = format!("(seed: {}!{})", "[".repeat(5000), "]".repeat(5000));
        let src = SourceFile { path: "g.ron".into(), text };
        let at = src.text.find('!').unwrap();
        let shown = Diagnostic::new("bad").at(Some(src.locate(at, 1))).to_string();
        let lines: Vec<&str> = shown.lines().collect();
        assert!(lines[1].ends_with("g.ron:1:5008"), "{shown}");
        let (code, caret) = (lines[3].strip_prefix("1 | ").unwrap(), lines[4].strip_prefix("  | ").unwrap());
        assert_eq!(code.chars().count(), SNIPPET_CHARS + 2, "{code}");
        assert!(code.starts_with("…[") && code.ends_with("]…"), "{code}");
        // The caret is under the `!`.
        assert_eq!(code.chars().nth(caret.chars().count() - 1), Some('!'), "{shown}");
        // A column past the end of a long line (an error at the end of the input).
        let (shown, at, len) = snippet(&"x".repeat(500), 900, 3);
        assert_eq!((shown.chars().count(), at, len), (SNIPPET_CHARS + 1, SNIPPET_CHARS + 1, 1));
        // A short line is shown whole.
        let short = SourceFile { path: "g.ron".into(), text: "(seed: x)".into() };
        let shown = Diagnostic::new("bad").at(Some(short.locate(7, 1))).to_string();
        assert!(shown.contains("1 | (seed: x)\n  |        ^\n"), "{shown}");
    }

    #[test]
    fn nearest_suggests_close_names_only() {
        let known = ["procedural", "load_mesh", "camera"];
        assert_eq!(nearest("procedral", known), Some("procedural"));
        assert_eq!(nearest("camra", known), Some("camera"));
        assert_eq!(nearest("zzzzzzzz", known), None);
    }
}
