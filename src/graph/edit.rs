//! Editing a graph file's text in place: a parameter's value replaced where it is written, or
//! inserted into its node's `params: (...)` (a `params` added to the node when it has none).
//! Everything else — comments, order, spacing, other values — stays byte for byte, so the diff
//! of a one-value change is that one value's line. What the preview page's Save uses.
//!
//! The positions come from a fresh [`super::file::parse`] of the current text (each parameter's
//! value is located there); the small scanner here only finds a node declaration's `params` and
//! closing bracket, skipping strings, raw strings, characters and comments (`//`, nested `/* */`).

use super::file::{ParamOrigin, RawGraph, parse};
use crate::diagnostics::SourceFile;

/// One value to write: `node.param = value` (value as RON text).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamEdit {
    /// Node name as the graph file writes it.
    pub node: String,
    /// Parameter name.
    pub param: String,
    /// The new value, RON text.
    pub value: String,
}

/// `text` (the graph file at `path`) with every edit applied; the edits' errors otherwise.
pub fn apply_edits(path: &std::path::Path, text: &str, edits: &[ParamEdit]) -> Result<String, String> {
    let mut out = text.to_string();
    for e in edits {
        out = apply_one(path, &out, e)?;
    }
    Ok(out)
}

fn apply_one(path: &std::path::Path, text: &str, edit: &ParamEdit) -> Result<String, String> {
    if edit.node.contains('/') {
        return Err(format!(
            "`{}` is a node inside a group: its parameters are written in the group's file (or exposed \
             as the group's own parameters); edit that file",
            edit.node
        ));
    }
    if edit.value.trim().is_empty() {
        return Err(format!("`{}.{}`: an empty value cannot be written", edit.node, edit.param));
    }
    let (graph, _) = parse(SourceFile { path: path.to_path_buf(), text: text.to_string() }).map_err(|d| {
        format!("the graph file does not parse: {}", d.first().map_or(String::new(), |d| d.message.clone()))
    })?;
    // `parse` strips a byte-order mark; offsets are in the stripped text.
    let bom = if text.starts_with('\u{feff}') { '\u{feff}'.len_utf8() } else { 0 };
    let node = find_node(&graph, &edit.node)?;
    let body = &text[bom..];
    let mut out = String::with_capacity(text.len() + edit.value.len() + 16);
    out.push_str(&text[..bom]);
    if let Some(p) = node.params.iter().rev().find(|p| p.name == edit.param) {
        let ParamOrigin::File(at) = p.origin else {
            return Err(format!("`{}.{}` is not written in the file", edit.node, edit.param));
        };
        out.push_str(&body[..at]);
        out.push_str(&edit.value);
        out.push_str(&body[at + p.text.len()..]);
        return Ok(out);
    }
    let (at, insert) = insertion(body, node.decl_offset, &edit.param, &edit.value)
        .ok_or_else(|| format!("cannot find the declaration of node `{}` in the file's text", edit.node))?;
    out.push_str(&body[..at]);
    out.push_str(&insert);
    out.push_str(&body[at..]);
    Ok(out)
}

fn find_node<'a>(graph: &'a RawGraph, name: &str) -> Result<&'a super::file::RawNode, String> {
    graph
        .nodes
        .iter()
        .rev()
        .find(|n| n.name.value == name)
        .ok_or_else(|| format!("the graph file has no node `{name}` (it may have been renamed since)"))
}

/// Where to insert `param: value` into the node declared at `decl` (its `(`), and the text.
fn insertion(text: &str, decl: usize, param: &str, value: &str) -> Option<(usize, String)> {
    let close = matching_close(text, decl)?;
    // The `params` key at the declaration's top level, if any.
    let mut i = decl + 1;
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    while i < close {
        if let Some(next) = skip_trivia(text, i) {
            i = next;
            continue;
        }
        match bytes[i] {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ if depth == 0 && text[i..].starts_with("params") && !is_ident(bytes.get(i.wrapping_sub(1))) => {
                let after = i + "params".len();
                if !is_ident(bytes.get(after)) {
                    let colon = next_token(text, after)?;
                    if bytes[colon] == b':' {
                        let open = next_token(text, colon + 1)?;
                        if bytes[open] == b'(' {
                            let end = matching_close(text, open)?;
                            return Some(insert_into_list(text, open, end, &format!("{param}: {value}")));
                        }
                        return None;
                    }
                }
            }
            _ => {}
        }
        i += next_char_len(text, i);
    }
    Some(insert_into_list(text, decl, close, &format!("params: ({param}: {value})")))
}

/// Where an entry goes in the list `open..=close` (after its last entry, before any trailing
/// comma's following whitespace) and the text to put there.
fn insert_into_list(text: &str, open: usize, close: usize, entry: &str) -> (usize, String) {
    // The end of the last token before `close`.
    let mut last = None;
    let mut i = open + 1;
    while i < close {
        if let Some(next) = skip_trivia(text, i) {
            let rest = &text[i..];
            // A string is a token; spaces and comments are not.
            if !(rest.starts_with(|c: char| c.is_ascii_whitespace())
                || rest.starts_with("//")
                || rest.starts_with("/*"))
            {
                last = Some((i, next));
            }
            i = next;
            continue;
        }
        let start = i;
        i = skip_token(text, i, close);
        last = Some((start, i));
    }
    match last {
        None => (open + 1, entry.to_string()),
        Some((start, end)) if &text[start..end] == "," => (end, format!(" {entry},")),
        Some((_, end)) => (end, format!(", {entry}")),
    }
}

/// Past one token starting at `i` (a string, a bracketed group, or one character).
fn skip_token(text: &str, i: usize, limit: usize) -> usize {
    match text.as_bytes()[i] {
        b'(' | b'[' | b'{' => matching_close(text, i).map_or(limit, |c| c + 1),
        _ => i + next_char_len(text, i),
    }
}

fn is_ident(b: Option<&u8>) -> bool {
    b.is_some_and(|b| b.is_ascii_alphanumeric() || *b == b'_')
}

fn next_char_len(text: &str, i: usize) -> usize {
    text[i..].chars().next().map_or(1, char::len_utf8)
}

/// The offset of the next character at or after `i` that is neither space nor comment.
fn next_token(text: &str, mut i: usize) -> Option<usize> {
    while i < text.len() {
        let b = text.as_bytes()[i];
        if b.is_ascii_whitespace() {
            i += 1;
        } else if text[i..].starts_with("//") || text[i..].starts_with("/*") {
            i = skip_trivia(text, i)?;
        } else {
            return Some(i);
        }
    }
    None
}

/// When a space, comment, string, raw string or character starts at `i`: the offset past it.
fn skip_trivia(text: &str, i: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let rest = &text[i..];
    if bytes[i].is_ascii_whitespace() {
        return Some(i + 1);
    }
    if rest.starts_with("//") {
        return Some(rest.find('\n').map_or(text.len(), |n| i + n + 1));
    }
    if rest.starts_with("/*") {
        let mut depth = 0usize;
        let mut j = i;
        while j < text.len() {
            if text[j..].starts_with("/*") {
                depth += 1;
                j += 2;
            } else if text[j..].starts_with("*/") {
                depth -= 1;
                j += 2;
                if depth == 0 {
                    return Some(j);
                }
            } else {
                j += next_char_len(text, j);
            }
        }
        return Some(text.len());
    }
    if bytes[i] == b'"' || (bytes[i] == b'b' && bytes.get(i + 1) == Some(&b'"')) {
        let mut j = if bytes[i] == b'"' { i + 1 } else { i + 2 };
        while j < text.len() {
            match bytes[j] {
                b'\\' => j += 2,
                b'"' => return Some(j + 1),
                _ => j += 1,
            }
        }
        return Some(text.len());
    }
    // Raw strings: r"..", r#".."#, br#".."#.
    let r = if rest.starts_with("br") { i + 1 } else { i };
    if bytes[r] == b'r' && !is_ident(bytes.get(i.wrapping_sub(1))) {
        let hashes = text[r + 1..].bytes().take_while(|&b| b == b'#').count();
        if bytes.get(r + 1 + hashes) == Some(&b'"') {
            let close = format!("\"{}", "#".repeat(hashes));
            let from = r + 2 + hashes;
            return Some(text[from..].find(&close).map_or(text.len(), |n| from + n + close.len()));
        }
    }
    if bytes[i] == b'\'' {
        // A character literal: 'a', '\n', '\''.
        let mut j = i + 1;
        if bytes.get(j) == Some(&b'\\') {
            j += 2;
        } else {
            j += next_char_len(text, j.min(text.len() - 1));
        }
        if bytes.get(j) == Some(&b'\'') {
            return Some(j + 1);
        }
    }
    None
}

/// The offset of the bracket closing the one at `open`.
fn matching_close(text: &str, open: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut i = open;
    while i < text.len() {
        if let Some(next) = skip_trivia(text, i) {
            i = next;
            continue;
        }
        match bytes[i] {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i);
                }
            }
            _ => {}
        }
        i += next_char_len(text, i);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edit(text: &str, node: &str, param: &str, value: &str) -> Result<String, String> {
        let e = ParamEdit { node: node.into(), param: param.into(), value: value.into() };
        apply_edits(std::path::Path::new("t.ron"), text, &[e])
    }

    /// The lines of `a` and `b` that differ.
    fn changed_lines(a: &str, b: &str) -> Vec<(String, String)> {
        assert_eq!(a.lines().count(), b.lines().count(), "{b}");
        a.lines().zip(b.lines()).filter(|(x, y)| x != y).map(|(x, y)| (x.to_string(), y.to_string())).collect()
    }

    const GRAPH: &str = r#"(
    version: 1,
    // The model (a comment with (parens) and "quotes").
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)), /* block (comment) */
        "threshold": (
            stage: "threshold",
            inputs: (map: "prefilter"),
            params: (tau: 0.1, /* not tau: 9 */ colour_seed: 1),
        ),
        "note": (stage: "write_png", params: (path: "a)b(c.png", )),
        "bare": (stage: "camera", inputs: (scene: "scene")),
        "empty": (stage: "camera", params: ()),
    },
)"#;

    #[test]
    fn a_value_is_replaced_in_place_and_nothing_else_changes() {
        let out = edit(GRAPH, "threshold", "tau", "0.25").unwrap();
        assert_eq!(
            changed_lines(GRAPH, &out),
            [(
                "            params: (tau: 0.1, /* not tau: 9 */ colour_seed: 1),".to_string(),
                "            params: (tau: 0.25, /* not tau: 9 */ colour_seed: 1),".to_string()
            )]
        );
        let out = edit(GRAPH, "threshold", "colour_seed", "Expr(\"frame\")").unwrap();
        assert!(out.contains("/* not tau: 9 */ colour_seed: Expr(\"frame\")),"), "{out}");
    }

    #[test]
    fn a_missing_parameter_is_inserted_into_the_nodes_params() {
        let out = edit(GRAPH, "scene", "detail", "3").unwrap();
        let lines = changed_lines(GRAPH, &out);
        assert_eq!(lines.len(), 1);
        assert!(lines[0].1.contains(r#"params: (seed: 1, detail: 3)), /* block (comment) */"#), "{out}");
        // After a trailing comma, inside parens in strings.
        let out = edit(GRAPH, "note", "scale", "2").unwrap();
        assert!(out.contains(r#"params: (path: "a)b(c.png", scale: 2, )),"#), "{out}");
        let out = edit(GRAPH, "empty", "width", "64").unwrap();
        assert!(out.contains(r#""empty": (stage: "camera", params: (width: 64)),"#), "{out}");
    }

    #[test]
    fn a_node_without_params_gets_them() {
        let out = edit(GRAPH, "bare", "width", "64").unwrap();
        assert!(out.contains(r#""bare": (stage: "camera", inputs: (scene: "scene"), params: (width: 64))"#), "{out}");
        assert_eq!(changed_lines(GRAPH, &out).len(), 1);
        // The result still parses, with the value where it should be.
        let (g, problems) = parse(SourceFile { path: "t.ron".into(), text: out }).unwrap();
        assert!(problems.is_empty(), "{problems:?}");
        let bare = g.nodes.iter().find(|n| n.name.value == "bare").unwrap();
        assert_eq!(bare.params[0].text, "64");
    }

    #[test]
    fn raw_strings_and_comments_with_brackets_are_skipped() {
        let text = "(version: 1, nodes: {\n  \"x\": (stage: \"exec\", // a ) here\n    params: (command: r#\"a \"(\" b\"#)),\n})";
        let out = edit(text, "x", "timeout", "5").unwrap();
        assert!(out.contains("params: (command: r#\"a \"(\" b\"#, timeout: 5)),"), "{out}");
        assert!(out.contains("// a ) here"));
    }

    #[test]
    fn group_nodes_and_unknown_nodes_are_refused() {
        let e = edit(GRAPH, "look/stylize", "width", "2").unwrap_err();
        assert!(e.contains("inside a group"), "{e}");
        let e = edit(GRAPH, "nope", "width", "2").unwrap_err();
        assert!(e.contains("no node `nope`"), "{e}");
        let e = edit(GRAPH, "scene", "seed", " ").unwrap_err();
        assert!(e.contains("empty value"), "{e}");
    }
}
