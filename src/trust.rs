//! Trust: what a graph file may do besides drawing, and who allowed it.
//!
//! A graph is a document people share (a look from a colleague, a jobs file on a farm), so
//! opening one must not run programs or overwrite files elsewhere. Validation asks every node
//! for its [`regionink_core::Effects`] and refuses, before anything runs:
//! - a node that runs a program (`exec`), unless `--allow-exec` was given or the graph's
//!   folder (or a parent) is trusted: listed one folder a line in the trust file
//!   ([`trust_file`], `$XDG_CONFIG_HOME/regionink/trusted`) or in `REGIONINK_TRUSTED`
//!   (`:`-separated);
//! - a file written by a path that comes from the graph file and resolves (after `..` and
//!   links) outside the graph's folder tree, unless `--allow-outside` was given. Paths on the
//!   command line (`--set`) are the user's own and allowed.
//!
//! This module owns [`Permissions`] (the user's answers) and the trust file; the checks
//! themselves live in graph validation, which knows where each parameter came from.

use std::path::{Path, PathBuf};

/// The environment variable listing trusted folders, `:`-separated.
pub const TRUSTED_ENV: &str = "REGIONINK_TRUSTED";

/// What the user allowed a graph to do beyond drawing inside its folder.
#[derive(Clone, Debug, Default)]
pub struct Permissions {
    /// `--allow-exec`: every `exec` node may run.
    pub allow_exec: bool,
    /// `--allow-outside`: a graph file may write anywhere.
    pub allow_outside: bool,
    /// Folders whose graphs may run programs (from the trust file and [`TRUSTED_ENV`]).
    pub trusted: Vec<TrustedFolder>,
}

/// A folder the user trusts, and where they said so.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrustedFolder {
    /// The folder, links resolved when it exists.
    pub path: PathBuf,
    /// `REGIONINK_TRUSTED` or `FILE:LINE` of the trust file.
    pub source: String,
}

/// Why a graph may run its programs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExecAllowed {
    /// `--allow-exec`.
    Flag,
    /// Its folder is inside a trusted one.
    Trusted(TrustedFolder),
}

impl std::fmt::Display for ExecAllowed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Flag => f.write_str("allowed by --allow-exec"),
            Self::Trusted(t) => write!(f, "allowed: {} is trusted ({})", t.path.display(), t.source),
        }
    }
}

impl Permissions {
    /// Nothing beyond the graph's folder and no programs: what a library caller gets unless it
    /// asks for more.
    pub fn none() -> Self {
        Self::default()
    }

    /// Everything allowed (for commands that only read a graph, such as `graph --dot`).
    pub fn everything() -> Self {
        Self { allow_exec: true, allow_outside: true, trusted: Vec::new() }
    }

    /// The user's permissions: the two flags, the trust file and [`TRUSTED_ENV`]. Returns
    /// warnings about lines of the trust file or entries of the variable that were ignored.
    pub fn from_environment(allow_exec: bool, allow_outside: bool) -> (Self, Vec<String>) {
        let mut warnings = Vec::new();
        let mut trusted = Vec::new();
        if let Some(file) = trust_file() {
            match std::fs::read_to_string(&file) {
                Ok(text) => trusted.extend(parse_trust_file(&file, &text, &mut warnings)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => warnings.push(format!("cannot read the trust file {}: {e}", file.display())),
            }
        }
        if let Some(list) = std::env::var_os(TRUSTED_ENV) {
            for entry in std::env::split_paths(&list) {
                if entry.as_os_str().is_empty() {
                    continue;
                }
                match trusted_folder(&entry) {
                    Some(path) => trusted.push(TrustedFolder { path, source: TRUSTED_ENV.into() }),
                    None => warnings
                        .push(format!("{TRUSTED_ENV}: `{}` is not an absolute folder; ignored", entry.display())),
                }
            }
        }
        (Self { allow_exec, allow_outside, trusted }, warnings)
    }

    /// Whether the graph in `graph_dir` may run programs, and why.
    pub fn exec_allowed(&self, graph_dir: &Path) -> Option<ExecAllowed> {
        if self.allow_exec {
            return Some(ExecAllowed::Flag);
        }
        let dir = std::fs::canonicalize(graph_dir).unwrap_or_else(|_| graph_dir.to_path_buf());
        self.trusted.iter().find(|t| dir.starts_with(&t.path)).cloned().map(ExecAllowed::Trusted)
    }
}

/// The trust file: `$XDG_CONFIG_HOME/regionink/trusted`, else `$HOME/.config/regionink/trusted`
/// (an `XDG_CONFIG_HOME` that is not absolute is ignored, as the XDG spec says).
pub fn trust_file() -> Option<PathBuf> {
    let config = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|home| PathBuf::from(home).join(".config")))?;
    Some(config.join("regionink").join("trusted"))
}

/// An absolute folder of the trust list, `~/` expanded, links resolved when it exists.
fn trusted_folder(entry: &Path) -> Option<PathBuf> {
    let path = match entry.strip_prefix("~") {
        Ok(rest) => PathBuf::from(std::env::var_os("HOME")?).join(rest),
        Err(_) => entry.to_path_buf(),
    };
    path.is_absolute().then(|| std::fs::canonicalize(&path).unwrap_or(path))
}

/// The folders of a trust file: one a line; blank lines and `#` comments skipped.
fn parse_trust_file(file: &Path, text: &str, warnings: &mut Vec<String>) -> Vec<TrustedFolder> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let entry = line.trim();
        if entry.is_empty() || entry.starts_with('#') {
            continue;
        }
        let source = format!("{}:{}", file.display(), i + 1);
        match trusted_folder(Path::new(entry)) {
            Some(path) => out.push(TrustedFolder { path, source }),
            None => warnings.push(format!("{source}: `{entry}` is not an absolute folder; ignored")),
        }
    }
    out
}

/// Adds `folder` to the trust file (creating it), atomically; returns the file and whether the
/// folder was new there.
pub fn add_trusted(folder: &Path) -> Result<(PathBuf, bool), String> {
    let file = trust_file().ok_or("neither XDG_CONFIG_HOME nor HOME is set: there is no trust file")?;
    let real = std::fs::canonicalize(folder).map_err(|e| format!("{}: {e}", folder.display()))?;
    if !real.is_dir() {
        return Err(format!("{} is not a folder", folder.display()));
    }
    let text = match std::fs::read_to_string(&file) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(format!("cannot read {}: {e}", file.display())),
    };
    let mut ignored = Vec::new();
    if parse_trust_file(&file, &text, &mut ignored).iter().any(|t| t.path == real) {
        return Ok((file, false));
    }
    let line = real
        .to_str()
        .ok_or_else(|| format!("{} is not UTF-8: it cannot be a line of the trust file", real.display()))?;
    let mut new = text;
    if !new.is_empty() && !new.ends_with('\n') {
        new.push('\n');
    }
    new.push_str(line);
    new.push('\n');
    regionink_core::context::write_atomic(&file, new.as_bytes())
        .map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    Ok((file, true))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trust_file_lines_are_absolute_folders_and_the_rest_is_ignored_with_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let real = std::fs::canonicalize(dir.path()).unwrap();
        let text = format!("# studio looks\n\n  {}  \nrelative/looks\n", dir.path().display());
        let mut warnings = Vec::new();
        let folders = parse_trust_file(Path::new("trusted"), &text, &mut warnings);
        assert_eq!(folders, [TrustedFolder { path: real.clone(), source: "trusted:3".into() }]);
        assert_eq!(warnings, ["trusted:4: `relative/looks` is not an absolute folder; ignored"]);

        let permissions = Permissions { trusted: folders, ..Permissions::none() };
        std::fs::create_dir_all(dir.path().join("shots/a")).unwrap();
        assert!(matches!(permissions.exec_allowed(&dir.path().join("shots/a")), Some(ExecAllowed::Trusted(_))));
        assert_eq!(permissions.exec_allowed(Path::new("/")), None);
        // A folder whose name merely starts like the trusted one is not inside it.
        let sibling = PathBuf::from(format!("{}-other", real.display()));
        assert_eq!(permissions.exec_allowed(&sibling), None);
        assert_eq!(
            Permissions { allow_exec: true, ..Permissions::none() }.exec_allowed(&sibling),
            Some(ExecAllowed::Flag)
        );
    }
}
