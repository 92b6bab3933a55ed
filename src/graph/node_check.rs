//! One node's checks: its stage exists, each parameter parses where it is written (a bare
//! word from `--set` taken as a string), the stage's own checks pass, and what the node would do
//! beyond its outputs is allowed ([`check_effects`], see [`crate::trust`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use regionink_core::{DynStage, Effects, WriteScope};

use super::Override;
use super::file::{self, ParamOrigin, RawGraph, RawNode, RawParam};
use super::frames;
use super::validate::{Checked, Checks};
use crate::diagnostics::{Diagnostic, Location, SourceFile, nearest};

/// The stage's parameters with their default RON text, in declaration order.
pub fn default_params(stage: &dyn DynStage) -> Vec<(String, String)> {
    let text = stage.default_params_ron();
    let src = SourceFile { path: PathBuf::from("<defaults>"), text };
    file::parse_entries(&src.text).unwrap_or_default()
}

/// A listing of a stage's parameters for help text: `name = default  (doc)`.
pub fn params_listing(stage: &dyn DynStage) -> String {
    let docs = stage.param_docs();
    let lines: Vec<String> = default_params(stage)
        .iter()
        .map(|(name, default)| {
            let doc = docs.iter().find(|d| d.name == name);
            let req = if doc.is_some_and(|d| d.required) { " (required)" } else { "" };
            let text = doc.map_or("", |d| d.doc);
            format!("{name} = {default}{req}  {text}")
        })
        .collect();
    if lines.is_empty() {
        "it has no parameters".into()
    } else {
        format!("parameters of `{}`:\n  {}", stage.name(), lines.join("\n  "))
    }
}

fn compose(params: &[(&str, &str)]) -> String {
    let fields: Vec<String> = params.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    format!("({})", fields.join(", "))
}

fn param_location(raw: &RawGraph, p: &RawParam) -> Location {
    match &p.origin {
        ParamOrigin::File(off) => {
            let first_line = p.text.lines().next().unwrap_or("").len();
            raw.locate(*off, first_line.max(1))
        }
        ParamOrigin::CommandLine(arg) | ParamOrigin::Jobs(arg) => Location::CommandLine(arg.clone()),
    }
}

pub(super) fn check_node(
    raw: &RawGraph,
    node: &RawNode,
    checks: &Checks,
    problems: &mut Vec<Diagnostic>,
) -> Option<Checked> {
    let Checks { registry, overrides, .. } = *checks;
    let name = &node.name.value;
    let stage_name = node.stage.as_ref()?;
    let Some(stage) = registry.get(&stage_name.value) else {
        let mut d = Diagnostic::new(format!("node `{name}`: unknown stage `{}`", stage_name.value))
            .at(Some(raw.locate(stage_name.offset, stage_name.len)));
        if let Some(near) = nearest(&stage_name.value, registry.names()) {
            d = d.help(format!("did you mean `{near}`?"));
        }
        problems.push(d.note(format!("known stages: {}", registry.names().join(", "))));
        return None;
    };
    let stage = stage.clone();
    let defaults = default_params(stage.as_ref());
    let docs = stage.param_docs();
    let before = problems.len();

    let mut params = node_params(raw, node, overrides, problems);
    let (written, depends_on_frame) = fill_in_frame(raw, name, &mut params, checks, problems);
    if problems.len() > before {
        return None;
    }
    // A value filled in for the frame is blamed as a whole, with what it read at that frame.
    let at_frame = |p: &RawParam, d: Diagnostic| match written.get(&p.name) {
        Some(text) => {
            let as_written = RawParam { text: text.clone(), ..p.clone() };
            d.at(Some(param_location(raw, &as_written)))
                .note(format!("at frame {} it reads `{}`", checks.frame.frame, p.text))
        }
        None => d,
    };

    let listing = params_listing(stage.as_ref());
    let mut accepted: Vec<(String, String)> = Vec::new();
    for p in &mut params {
        match parse_param(raw, name, stage.as_ref(), p, &defaults, &listing) {
            Ok(()) => accepted.push((p.name.clone(), p.text.clone())),
            Err(d) => problems.push(at_frame(p, d)),
        }
    }
    for d in docs.iter().filter(|d| d.required) {
        if !params.iter().any(|p| p.name == d.name) {
            problems.push(
                Diagnostic::new(format!("node `{name}`: missing required parameter `{}` ({})", d.name, d.doc))
                    .at(Some(raw.locate(node.name.offset, node.name.len)))
                    .note(listing.clone()),
            );
        }
    }
    // The values that parsed are checked further even when others did not, so that every
    // problem shows at once.
    let fields: Vec<(&str, &str)> = accepted.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let parsed = match stage.parse_params(&compose(&fields)) {
        Ok(p) => p,
        Err(e) => {
            problems.push(
                Diagnostic::new(format!("node `{name}`: parameters do not fit together: {}", e.code))
                    .at(Some(raw.locate(node.name.offset, node.name.len))),
            );
            return None;
        }
    };
    let missing = docs.iter().filter(|d| d.required && !params.iter().any(|p| p.name == d.name)).map(|d| d.name);
    let rejected: Vec<&str> = params
        .iter()
        .filter(|p| !accepted.iter().any(|(k, _)| k == &p.name))
        .map(|p| p.name.as_str())
        .chain(missing)
        .collect();
    for issue in stage.validate(&parsed).into_iter().filter(|i| !rejected.contains(&i.param.as_str())) {
        let given = params.iter().find(|p| p.name == issue.param);
        let loc = given.map_or_else(|| raw.locate(node.name.offset, node.name.len), |p| param_location(raw, p));
        let d = Diagnostic::new(format!("node `{name}`: parameter `{}` {}", issue.param, issue.message)).at(Some(loc));
        problems.push(match given {
            Some(p) => at_frame(p, d),
            None => d,
        });
    }
    if problems.len() > before {
        return None;
    }
    // A node the user has not allowed is still a well-formed node: its ports stay checked.
    let effects = stage.effects(&parsed);
    let write_scope = check_effects(raw, node, &params, &effects, checks, problems);
    let mut param_text: BTreeMap<String, String> = defaults.into_iter().collect();
    for (k, v) in accepted {
        param_text.insert(k, v);
    }
    // Shown as written: `Expr("...")`, `{frame}`.
    param_text.extend(written);
    let param_locations = params.iter().map(|p| (p.name.clone(), param_location(raw, p))).collect();
    Some(Checked {
        name: name.clone(),
        param_locations,
        input_ports: stage.inputs(&parsed),
        output_ports: stage.outputs(&parsed),
        stage,
        params: parsed,
        param_text,
        effects,
        write_scope,
        depends_on_frame,
    })
}

/// A bare word from `--set` (`--set png.path=out/f_{frame:04}.png`, taken as a string later)
/// has its `{frame}` outside any string literal: it is filled in as a whole.
fn bare_word_patterns(
    p: &RawParam,
    s: frames::Substituted,
    checks: &Checks,
) -> Result<frames::Substituted, frames::SubstituteError> {
    if !matches!(p.origin, ParamOrigin::CommandLine(_) | ParamOrigin::Jobs(_)) || !s.text.contains("{frame") {
        return Ok(s);
    }
    let text = frames::fill_frame(&s.text, checks.frame.frame).map_err(|message| frames::SubstituteError {
        offset: 0,
        len: s.text.len(),
        message,
    })?;
    Ok(frames::Substituted { text, depends_on_frame: true, changed: true })
}

/// Fills each parameter's `Expr(...)` and `{frame}` in for the frame being checked (see
/// [`super::frames`]). Returns the texts as written of the parameters it changed, and whether
/// any of them reads the frame.
fn fill_in_frame(
    raw: &RawGraph,
    name: &str,
    params: &mut [RawParam],
    checks: &Checks,
    problems: &mut Vec<Diagnostic>,
) -> (BTreeMap<String, String>, bool) {
    let mut written = BTreeMap::new();
    let mut depends_on_frame = false;
    for p in params.iter_mut().filter(|p| frames::mentions_frames(&p.text)) {
        match frames::substitute(&p.text, &checks.frame).and_then(|s| bare_word_patterns(p, s, checks)) {
            Ok(s) => {
                depends_on_frame |= s.depends_on_frame;
                if s.changed {
                    written.insert(p.name.clone(), std::mem::replace(&mut p.text, s.text));
                }
            }
            Err(e) => {
                let location = match &p.origin {
                    ParamOrigin::File(off) => raw.locate(off + e.offset, e.len.max(1)),
                    ParamOrigin::CommandLine(arg) | ParamOrigin::Jobs(arg) => Location::CommandLine(arg.clone()),
                };
                problems.push(
                    Diagnostic::new(format!("node `{name}`: parameter `{}`: {}", p.name, e.message))
                        .at(Some(location))
                        .help("an expression is `Expr(\"30 + 0.5 * frame\")` over frame, time, fps and pi; a path takes `{frame}` or `{frame:04}`"),
                );
            }
        }
    }
    (written, depends_on_frame)
}

/// A node's parameters as written, then overridden by `--set` (a parameter set twice in the
/// file is a problem).
fn node_params(
    raw: &RawGraph,
    node: &RawNode,
    overrides: &[Override],
    problems: &mut Vec<Diagnostic>,
) -> Vec<RawParam> {
    let name = &node.name.value;
    let mut params: Vec<RawParam> = Vec::new();
    for p in &node.params {
        if params.iter().any(|q| q.name == p.name) {
            problems.push(
                Diagnostic::new(format!("node `{name}`: parameter `{}` is set twice", p.name))
                    .at(Some(param_location(raw, p))),
            );
            continue;
        }
        params.push(p.clone());
    }
    for o in overrides.iter().filter(|o| &o.node == name) {
        let text = o.value.clone();
        let over = RawParam {
            name: o.param.clone(),
            name_offset: None,
            text,
            origin: if o.from_jobs_file {
                ParamOrigin::Jobs(o.arg.clone())
            } else {
                ParamOrigin::CommandLine(o.arg.clone())
            },
        };
        match params.iter_mut().find(|q| q.name == o.param) {
            Some(q) => *q = over,
            None => params.push(over),
        }
    }

    params
}

/// Parses one parameter alone (the others keep their defaults), so each bad value is named
/// where it is written. A bare word given with `--set` that only parses as a string is taken as
/// one (`p.text` is then its quoted form).
fn parse_param(
    raw: &RawGraph,
    name: &str,
    stage: &dyn DynStage,
    p: &mut RawParam,
    defaults: &[(String, String)],
    listing: &str,
) -> Result<(), Diagnostic> {
    let known: Vec<&str> = defaults.iter().map(|(k, _)| k.as_str()).collect();
    let docs = stage.param_docs();
    let loc = match (&p.origin, p.name_offset) {
        (ParamOrigin::File(_), Some(off)) => raw.locate(off, p.name.len()),
        _ => param_location(raw, p),
    };
    if !known.contains(&p.name.as_str()) {
        let mut d = Diagnostic::new(format!("node `{name}`: stage `{}` has no parameter `{}`", stage.name(), p.name))
            .at(Some(loc));
        if let Some(near) = nearest(&p.name, known.iter().copied()) {
            d = d.help(format!("did you mean `{near}`?"));
        }
        return Err(d.note(listing.to_string()));
    }
    // Parse the field alone (the others keep their defaults) so each bad value is named.
    let alone = compose(&[(p.name.as_str(), p.text.as_str())]);
    let mut result = stage.parse_params(&alone);
    if result.is_err() && matches!(p.origin, ParamOrigin::CommandLine(_) | ParamOrigin::Jobs(_)) {
        // A bare `--set model.path=dir/file.obj` means a string.
        let quoted = ron::to_string(&p.text).unwrap_or_default();
        if stage.parse_params(&compose(&[(p.name.as_str(), quoted.as_str())])).is_ok() {
            p.text = quoted;
            result = Ok(stage.parse_params(&compose(&[(p.name.as_str(), p.text.as_str())])).expect("just parsed"));
        }
    }
    if let Err(e) = result {
        let prefix = 1 + p.name.len() + 2;
        let local = SourceFile { path: PathBuf::new(), text: alone.clone() };
        let at = local
            .offset_of_line_col(e.span.start.line, e.span.start.col)
            .saturating_sub(prefix)
            .min(p.text.len().saturating_sub(1));
        let location = match &p.origin {
            ParamOrigin::File(off) => {
                raw.locate(off + at, (p.text.len() - at).min(p.text.lines().next().unwrap_or("").len().max(1)))
            }
            ParamOrigin::CommandLine(arg) | ParamOrigin::Jobs(arg) => Location::CommandLine(arg.clone()),
        };
        let default = defaults.iter().find(|(k, _)| k == &p.name).map(|(_, v)| v.as_str()).unwrap_or("?");
        let doc = docs.iter().find(|d| d.name == p.name).map_or("", |d| d.doc);
        return Err(Diagnostic::new(format!("node `{name}`: parameter `{}` has a bad value: {}", p.name, e.code))
            .at(Some(location))
            .note(format!("`{}` defaults to `{default}`: {doc}", p.name)));
    }
    Ok(())
}

/// Refuses what the user has not allowed of a node's effects (see [`crate::trust`]): a program
/// it runs, a file a path from the graph file writes outside the graph's folder. Returns where
/// the node may write.
fn check_effects(
    raw: &RawGraph,
    node: &RawNode,
    params: &[RawParam],
    effects: &Effects,
    checks: &Checks,
    problems: &mut Vec<Diagnostic>,
) -> WriteScope {
    let name = &node.name.value;
    if let Some(command) = &effects.runs
        && checks.permissions.exec_allowed(checks.base_dir).is_none()
    {
        let folder = std::fs::canonicalize(checks.base_dir).unwrap_or_else(|_| checks.base_dir.to_path_buf());
        let file = crate::trust::trust_file().map_or_else(|| "the trust file".to_string(), |f| f.display().to_string());
        problems.push(
            Diagnostic::new(format!("node `{name}` would run a program, and running programs was not allowed"))
                .at(Some(raw.locate(node.name.offset, node.name.len)))
                .note(format!("it runs: {command}"))
                .help(format!(
                    "if you trust this graph, pass --allow-exec, or trust its folder: `regionink trust {}` \
                     (adds it to {file}) or {}={}",
                    folder.display(),
                    crate::trust::TRUSTED_ENV,
                    folder.display()
                )),
        );
    }
    if checks.permissions.allow_outside {
        return WriteScope::Anywhere;
    }
    let home = WriteScope::within(checks.base_dir, &[]);
    let mut own = Vec::new();
    for file in &effects.writes {
        let path = if Path::new(&file.path).is_absolute() {
            PathBuf::from(&file.path)
        } else {
            checks.base_dir.join(&file.path)
        };
        let given = params.iter().find(|p| p.name == file.param);
        if given.is_some_and(|p| matches!(p.origin, ParamOrigin::CommandLine(_))) {
            own.push(path);
            continue;
        }
        if let Err(why) = home.check(&path) {
            let location =
                given.map_or_else(|| raw.locate(node.name.offset, node.name.len), |p| param_location(raw, p));
            problems.push(
                Diagnostic::new(format!(
                    "node `{name}`: parameter `{}` would write `{}`: it {why}",
                    file.param, file.path
                ))
                .at(Some(location))
                .help(if given.is_some_and(|p| matches!(p.origin, ParamOrigin::Jobs(_))) {
                    "a jobs file writes only inside the graph's folder unless you allow it: pass --allow-outside"
                        .to_string()
                } else {
                    format!(
                        "a graph file writes only inside its own folder unless you allow it: pass --allow-outside, \
                         or give the path yourself: --set {name}.{}={}",
                        file.param, file.path
                    )
                }),
            );
        }
    }
    WriteScope::within(checks.base_dir, &own)
}
