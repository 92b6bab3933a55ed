//! Located, human-readable problems: what is wrong, where (file, line, column and the line
//! itself), and what would fix it.
//!
//! Graph loading collects every [`Diagnostic`] it finds before any work starts; the CLI prints
//! them all at once and exits with code 2: rendered by `annotate-snippets` (in colour when asked
//! for), or as one JSON object a line for editors ([`Diagnostic::to_json`]).

use std::fmt;
use std::path::{Path, PathBuf};

use annotate_snippets::{AnnotationKind, Element, Group, Level, Origin, Renderer, Snippet};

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
    /// Where, when known (boxed: a problem travels in `Result`s, and most are small).
    pub location: Option<Box<Location>>,
    /// What is at that place, when it needs saying (empty: nothing).
    pub label: String,
    /// Other places the problem involves (every node on a cycle), each with what it is there.
    pub also: Vec<(Location, String)>,
    /// Further lines: suggestions (`help: ...`) and context (`note: ...`).
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// A problem with no location.
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into(), location: None, label: String::new(), also: Vec::new(), notes: Vec::new() }
    }

    /// Sets the location.
    pub fn at(mut self, location: Option<Location>) -> Self {
        self.location = location.map(Box::new);
        self
    }

    /// Says what is at its location.
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }

    /// Adds another place the problem involves.
    pub fn also_at(mut self, location: Location, label: impl Into<String>) -> Self {
        self.also.push((location, label.into()));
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

/// One place as an annotate-snippets element: a file's line with its span marked, or the
/// command-line argument.
fn place<'a>(location: &'a Location, label: &'a str, primary: bool) -> Element<'a> {
    match location {
        Location::File { path, line, col, line_text, len } => {
            let start: usize = line_text.chars().take(col.saturating_sub(1)).map(char::len_utf8).sum();
            let end: usize = start + line_text[start..].chars().take(*len).map(char::len_utf8).sum::<usize>();
            let kind = if primary { AnnotationKind::Primary } else { AnnotationKind::Context };
            let label = (!label.is_empty()).then_some(label);
            Snippet::source(line_text.as_str())
                .line_start(*line)
                .path(path.to_string_lossy())
                .annotation(kind.span(start..end.max(start)).label(label))
                .into()
        }
        Location::CommandLine(arg) => Origin::path(format!("command line: {arg}")).into(),
    }
}

impl Diagnostic {
    /// The problem rendered for a terminal, in colour or not.
    pub fn render(&self, colour: bool) -> String {
        let renderer = if colour { Renderer::styled() } else { Renderer::plain() };
        let mut group = Group::with_title(Level::ERROR.primary_title(&self.message));
        if let Some(location) = self.location.as_deref() {
            group = group.element(place(location, &self.label, true));
        }
        for (location, label) in &self.also {
            group = group.element(place(location, label, false));
        }
        for note in &self.notes {
            group = group.element(match note.split_once(": ") {
                Some(("help", text)) => Level::HELP.message(text),
                Some(("note", text)) => Level::NOTE.message(text),
                _ => Level::NOTE.message(note.as_str()),
            });
        }
        renderer.render(&[group])
    }

    /// The problem as one JSON object, for editors: `severity`, `message`, `file`, `line`,
    /// `column` (1-based, in characters; absent when it is not in a file), `command_line` when it
    /// is in an argument, `notes`, and the other places it involves as `related`.
    pub fn to_json(&self) -> serde_json::Value {
        fn place(location: &Location, message: &str) -> serde_json::Value {
            match location {
                Location::File { path, line, col, len, .. } => serde_json::json!({
                    "file": path.display().to_string(), "line": line, "column": col, "length": len, "message": message,
                }),
                Location::CommandLine(arg) => serde_json::json!({ "command_line": arg, "message": message }),
            }
        }
        let mut out = serde_json::json!({ "severity": "error", "message": self.message, "notes": self.notes });
        if let Some(location) = self.location.as_deref()
            && let (serde_json::Value::Object(o), serde_json::Value::Object(at)) =
                (&mut out, place(location, &self.message))
        {
            o.extend(at.into_iter().filter(|(k, _)| k != "message"));
        }
        out["related"] = self.also.iter().map(|(l, m)| place(l, m)).collect();
        out
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.render(false))
    }
}

/// Several problems, printed one after another.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl Diagnostics {
    /// Every problem rendered for a terminal, then how many there were.
    pub fn render(&self, colour: bool) -> String {
        let mut out = String::new();
        for d in &self.0 {
            out.push_str(&d.render(colour));
            out.push_str("\n\n");
        }
        let n = self.0.len();
        out.push_str(&format!("{n} problem{} found", if n == 1 { "" } else { "s" }));
        out
    }

    /// One JSON object a line, one per problem.
    pub fn to_json_lines(&self) -> String {
        self.0.iter().map(|d| d.to_json().to_string()).collect::<Vec<_>>().join("\n")
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.render(false))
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
        // The 10,000-character line is cut to a window around the column, the caret under `!`.
        let code = lines[3].strip_prefix("1 | ").unwrap();
        let caret = lines[4].strip_prefix("  | ").unwrap();
        assert!(code.chars().count() < 200, "{code}");
        assert!(code.contains('!') && code.contains("..."), "{code}");
        assert_eq!(code.chars().nth(caret.chars().count() - 1), Some('!'), "{shown}");
        // A short line is shown whole.
        let short = SourceFile { path: "g.ron".into(), text: "(seed: x)".into() };
        let shown = Diagnostic::new("bad").at(Some(short.locate(7, 1))).to_string();
        assert!(shown.contains("1 | (seed: x)\n  |        ^\n"), "{shown}");
    }

    #[test]
    fn every_place_of_a_problem_is_shown_and_given_to_editors_as_json() {
        let src = SourceFile { path: "g.ron".into(), text: "(\n  a: b,\n  b: a,\n)".into() };
        let d = Diagnostic::new("cycle between nodes `a`, `b`")
            .at(Some(src.locate(4, 1)))
            .label("reads `b`")
            .also_at(src.locate(12, 1), "reads `a`")
            .help("remove one of the connections");
        let text = d.to_string();
        assert!(text.contains("2 |   a: b,\n  |   ^ reads `b`"), "{text}");
        assert!(text.contains("::: g.ron:3:3") && text.contains("- reads `a`"), "{text}");
        assert!(text.contains("= help: remove one of the connections"), "{text}");
        assert!(!text.contains('\u{1b}'), "no colour unless asked for");
        assert!(d.render(true).contains('\u{1b}'), "colour when asked for");
        let json = d.to_json();
        assert_eq!(
            (json["file"].as_str(), json["line"].as_u64(), json["column"].as_u64()),
            (Some("g.ron"), Some(2), Some(3))
        );
        assert_eq!(json["message"], "cycle between nodes `a`, `b`");
        assert_eq!(json["related"][0]["line"], 3);
        let on_command_line = Diagnostic::new("bad").at(Some(Location::CommandLine("--set a.b=c".into())));
        assert!(on_command_line.to_string().contains("--> command line: --set a.b=c"));
        assert_eq!(on_command_line.to_json()["command_line"], "--set a.b=c");
    }

    #[test]
    fn nearest_suggests_close_names_only() {
        let known = ["procedural", "load_mesh", "camera"];
        assert_eq!(nearest("procedral", known), Some("procedural"));
        assert_eq!(nearest("camra", known), Some("camera"));
        assert_eq!(nearest("zzzzzzzz", known), None);
    }
}
