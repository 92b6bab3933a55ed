//! Tuning from the page: each node's parameters as controls (from the stage's [`ParamDoc`]s),
//! the page's overrides (in memory, like `--set`), Save (the overrides written into the graph
//! file in place, [`crate::graph::edit`]) and Revert.
//!
//! **What the page may set.** Never a path and never a program: a parameter is locked (shown,
//! not editable) when its node is an `exec` node or runs a program; when the stage declares it
//! as a file it writes (`#[param(writes = ..)]`, in the node's [`regionink_core::Effects`]);
//! when its name is or ends in `path`, `png`, `svg`, `file`, `dir` or `folder`, or its type
//! names a path (`PathBuf`, `Path`), which catches a written-file parameter left blank (a blank
//! one writes nothing, so it is not among the effects) and the files a node reads; and for a
//! node inside a group (`USE/INNER`), whose text lives in the group's file. Those stay
//! file-only. An allowed value then goes through the loader exactly as the file's own text
//! does (file, the command line's `--set`s, then the page's overrides, which replace a `--set`
//! of the same parameter) before it is kept; a refused value is reported to the page and not
//! kept, so the last good run stays shown.

use std::path::PathBuf;
use std::sync::Arc;

use regionink_core::{ParamDoc, Registry};
use serde::Serialize;

use super::Preview;
use crate::graph::edit::{ParamEdit, apply_edits};
use crate::graph::{FrameRange, Node, Override};
use crate::trust::Permissions;

/// One parameter of a node as the page's control shows it.
#[derive(Clone, Debug, Serialize)]
pub struct ParamControl {
    /// Parameter name.
    pub name: String,
    /// Its documentation (the field's `///` comment).
    pub doc: String,
    /// The field's Rust type as written (`f64`, `Option<u32>`, `StrokeModifier`...).
    pub ty: String,
    /// `[min, max]` when declared.
    pub range: Option<(f64, f64)>,
    /// Whether the node must set it.
    pub required: bool,
    /// The stage's default, RON text.
    pub default: Option<String>,
    /// The value the run used (file, `--set` or the page's override), RON text; `None`: the default.
    pub value: Option<String>,
    /// The page's pending override, when there is one.
    pub pending: Option<String>,
    /// Why the page may not set it, when it may not (see the module's rule).
    pub locked: Option<String>,
}

/// A pending override of the page.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct PageOverride {
    /// Node name.
    pub node: String,
    /// Parameter name.
    pub param: String,
    /// RON text.
    pub value: String,
}

/// What validating an override needs: the loader's inputs besides the page's overrides.
#[derive(Clone)]
pub struct Tuner {
    /// The graph file.
    pub graph_path: PathBuf,
    /// The stages.
    pub registry: Registry,
    /// The command line's `--set`s.
    pub cli: Vec<Override>,
    /// What the user allowed.
    pub permissions: Permissions,
    /// `--frames`.
    pub frames: Option<FrameRange>,
}

/// A parameter name that names a file.
fn names_a_file(name: &str, ty: &str) -> bool {
    let name = name.to_ascii_lowercase();
    ["path", "png", "svg", "file", "dir", "folder"].iter().any(|s| name == *s || name.ends_with(s))
        || ty.contains("Path")
}

/// Why the page may not set `doc` of `node`, or `None` when it may.
pub fn lock_reason(node: &Node, doc: &ParamDoc) -> Option<String> {
    if let Some((group, _)) = node.name.split_once('/') {
        return Some(format!("inside the group `{group}`: set it in the group's file"));
    }
    if node.stage.name() == "exec" || node.effects.runs.is_some() {
        return Some("a node that runs a program: its parameters are set in the graph file only".into());
    }
    if node.effects.writes.iter().any(|w| w.param == doc.name) || names_a_file(doc.name, doc.ty) {
        return Some("names a file: paths are set in the graph file only".into());
    }
    None
}

/// The controls of `node`, with the page's `overrides`.
pub fn controls(node: &Node, overrides: &[PageOverride]) -> Vec<ParamControl> {
    let defaults = crate::graph::file::parse_entries(&node.stage.default_params_ron()).unwrap_or_default();
    node.stage
        .param_docs()
        .iter()
        .map(|doc| ParamControl {
            name: doc.name.to_string(),
            doc: doc.doc.to_string(),
            ty: doc.ty.to_string(),
            range: doc.range,
            required: doc.required,
            default: defaults.iter().find(|(k, _)| k == doc.name).map(|(_, v)| v.clone()),
            value: node.param_text.get(doc.name).cloned(),
            pending: overrides.iter().find(|o| o.node == node.name && o.param == doc.name).map(|o| o.value.clone()),
            locked: lock_reason(node, doc),
        })
        .collect()
}

/// The overrides the loader gets: the command line's, those the page replaces left out, then
/// the page's.
pub fn merged(cli: &[Override], page: &[PageOverride]) -> Vec<Override> {
    let mut out: Vec<Override> =
        cli.iter().filter(|o| !page.iter().any(|p| p.node == o.node && p.param == o.param)).cloned().collect();
    out.extend(page.iter().map(|p| Override {
        node: p.node.clone(),
        param: p.param.clone(),
        value: p.value.clone(),
        arg: format!("the preview page's {}.{}={}", p.node, p.param, p.value),
        // Held to the graph's folder like the file's own text (paths are refused before this).
        from_jobs_file: true,
    }));
    out
}

fn file_hash(path: &std::path::Path) -> Option<[u8; 32]> {
    std::fs::read(path).ok().map(|b| *blake3::hash(&b).as_bytes())
}

impl Preview {
    /// Lets the page tune: what validating its overrides needs, and how to wake the watch loop.
    pub fn enable_tuning(&self, tuner: Tuner, wake: Arc<dyn Fn() + Send + Sync>) {
        let mut inner = self.lock();
        inner.tuner = Some(tuner);
        inner.wake = Some(wake);
    }

    /// The overrides the watch loop loads the graph with (the command line's and the page's).
    pub fn overrides(&self, cli: &[Override]) -> Vec<Override> {
        merged(cli, &self.lock().state.overrides)
    }

    /// Sets (`Some`) or removes (`None`) the page's override of `node.param`: refused when the
    /// page may not set it or the graph does not load with it; kept and the watch loop woken
    /// otherwise.
    pub fn set_override(&self, node: &str, param: &str, value: Option<&str>) -> Result<(), String> {
        let (tuner, candidate) = {
            let inner = self.lock();
            let tuner = inner.tuner.clone().ok_or("this preview does not take overrides")?;
            let n = inner
                .state
                .nodes
                .iter()
                .find(|n| n.name == node)
                .ok_or_else(|| format!("the graph has no node `{node}`"))?;
            let c = n
                .controls
                .iter()
                .find(|c| c.name == param)
                .ok_or_else(|| format!("node `{node}` ({}) has no parameter `{param}`", n.stage))?;
            if let Some(why) = &c.locked {
                return Err(format!("`{node}.{param}` cannot be set from the page: {why}"));
            }
            let mut candidate: Vec<PageOverride> =
                inner.state.overrides.iter().filter(|o| !(o.node == node && o.param == param)).cloned().collect();
            match value.map(str::trim) {
                Some(v) if !v.is_empty() && v != "null" => {
                    candidate.push(PageOverride { node: node.into(), param: param.into(), value: v.into() })
                }
                _ => {}
            }
            (tuner, candidate)
        };
        // The same loader as the file's, outside the lock (it reads the file).
        let loaded = crate::graph::load_sequence(
            &tuner.graph_path,
            &tuner.registry,
            &merged(&tuner.cli, &candidate),
            &tuner.permissions,
            tuner.frames,
        );
        if let Err(diagnostics) = loaded {
            let error = diagnostics.to_string();
            self.update(|inner| inner.state.override_error = Some(error.clone()));
            return Err(error);
        }
        let wake = {
            let mut inner = self.lock();
            if inner.state.overrides.is_empty() && !candidate.is_empty() {
                inner.pending_base = file_hash(&tuner.graph_path);
            }
            if candidate.is_empty() {
                inner.pending_base = None;
                inner.state.file_changed_while_pending = false;
            }
            inner.wake.clone()
        };
        self.update(|inner| {
            inner.state.override_error = None;
            inner.state.overrides = candidate;
            refresh_pending(inner);
        });
        if let Some(wake) = wake {
            wake();
        }
        Ok(())
    }

    /// Drops every override of the page (the file's values come back).
    pub fn revert(&self) {
        let wake = self.lock().wake.clone();
        self.update(drop_overrides);
        if let Some(wake) = wake {
            wake();
        }
    }

    /// Writes the page's overrides into the graph file, each in its own text (atomically), then
    /// drops them. Refused, unless `force`, when the file changed since the first override.
    pub fn save(&self, force: bool) -> Result<usize, String> {
        let (tuner, overrides, base) = {
            let inner = self.lock();
            let tuner = inner.tuner.clone().ok_or("this preview does not take overrides")?;
            (tuner, inner.state.overrides.clone(), inner.pending_base)
        };
        if overrides.is_empty() {
            return Ok(0);
        }
        let path = &tuner.graph_path;
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        if !force && base.is_some_and(|b| b != *blake3::hash(&bytes).as_bytes()) {
            return Err(format!(
                "{} changed on disk since the first pending change: Save anyway to write the page's values \
                 into the new text, or Revert",
                path.display()
            ));
        }
        let text = String::from_utf8(bytes).map_err(|_| format!("{} is not UTF-8", path.display()))?;
        let edits: Vec<ParamEdit> = overrides
            .iter()
            .map(|o| ParamEdit { node: o.node.clone(), param: o.param.clone(), value: o.value.clone() })
            .collect();
        let new = apply_edits(path, &text, &edits)?;
        regionink_core::context::write_atomic(path, new.as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        let n = overrides.len();
        // The file has them now; the watcher's reload finds everything cached.
        self.update(drop_overrides);
        Ok(n)
    }

    /// The watcher saw the graph file change: with overrides pending, the page says so.
    pub fn graph_file_changed(&self) {
        if self.lock().state.overrides.is_empty() {
            return;
        }
        self.update(|inner| inner.state.file_changed_while_pending = true);
    }
}

/// Drops every page override and what hangs on them (their error, the changed-file flag).
fn drop_overrides(inner: &mut super::Inner) {
    inner.state.overrides.clear();
    inner.state.override_error = None;
    inner.state.file_changed_while_pending = false;
    inner.pending_base = None;
    refresh_pending(inner);
}

/// The controls' `pending` marks, from the page's overrides.
fn refresh_pending(inner: &mut super::Inner) {
    let overrides = inner.state.overrides.clone();
    for n in &mut inner.state.nodes {
        for c in &mut n.controls {
            c.pending = overrides.iter().find(|o| o.node == n.name && o.param == c.name).map(|o| o.value.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_parameters_are_recognized_by_name_and_type() {
        for (name, ty) in
            [("path", "String"), ("svg", "String"), ("png", "String"), ("out_path", "String"), ("x", "PathBuf")]
        {
            assert!(names_a_file(name, ty), "{name}: {ty}");
        }
        for (name, ty) in [("tau", "f64"), ("alpha", "f64"), ("strokes", "Vec<StrokeModifier>"), ("pathology", "u8")] {
            assert!(!names_a_file(name, ty), "{name}: {ty}");
        }
    }

    #[test]
    fn page_overrides_replace_a_command_line_one() {
        let cli = vec![Override::parse("t.tau=0.5").unwrap(), Override::parse("t.seed=2").unwrap()];
        let page = vec![PageOverride { node: "t".into(), param: "tau".into(), value: "0.2".into() }];
        let m = merged(&cli, &page);
        assert_eq!(m.len(), 2);
        assert_eq!((m[0].param.as_str(), m[0].value.as_str()), ("seed", "2"));
        assert_eq!((m[1].param.as_str(), m[1].value.as_str()), ("tau", "0.2"));
        assert!(m[1].from_jobs_file);
    }
}
