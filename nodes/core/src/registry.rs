//! `Registry`: the stages an engine knows, by name.
//!
//! Each stage crate exposes `pub fn register(registry: &mut Registry)`; a third-party crate does
//! the same from its own `main`. There are no global constructors.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::{DynStage, Stage};

/// Stages by name.
#[derive(Clone, Default)]
pub struct Registry {
    stages: BTreeMap<String, Arc<dyn DynStage>>,
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a stage, replacing any earlier stage of the same name (a plugin may override a
    /// built-in on purpose); returns the replaced one.
    pub fn register<S: Stage>(&mut self, stage: S) -> Option<Arc<dyn DynStage>> {
        let name = Stage::name(&stage).to_string();
        self.stages.insert(name, Arc::new(stage))
    }

    /// The stage called `name`.
    pub fn get(&self, name: &str) -> Option<&Arc<dyn DynStage>> {
        self.stages.get(name)
    }

    /// Every stage name, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.stages.keys().map(String::as_str).collect()
    }

    /// Every stage, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn DynStage>> {
        self.stages.values()
    }

    /// Breaches of the parameter contract every stage crate tests: the defaults written as RON
    /// parse back, every documented parameter appears in them, and an unknown field is refused.
    pub fn parameter_contract_problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        for stage in self.iter() {
            let name = stage.name();
            let defaults = stage.default_params_ron();
            if let Err(e) = stage.parse_params(&defaults) {
                out.push(format!("{name}: its defaults {defaults} do not parse: {e:?}"));
            }
            for doc in stage.param_docs() {
                if !defaults.contains(&format!("{}:", doc.name)) {
                    out.push(format!("{name}: documented parameter `{}` is not in its defaults {defaults}", doc.name));
                }
            }
            if stage.parse_params("(no_such_field: 1)").is_ok() {
                out.push(format!("{name}: an unknown parameter is accepted"));
            }
        }
        out
    }

    /// What every stage crate's registration test checks: the stage names `register` adds
    /// (sorted), and its stages' problems — the parameter contract, and defaults that fail
    /// `validate` (but for the stages in `defaults_may_fail`, which need a parameter set).
    pub fn check_registration(register: fn(&mut Registry), defaults_may_fail: &[&str]) -> (Vec<String>, Vec<String>) {
        let mut registry = Registry::new();
        register(&mut registry);
        let mut problems = registry.parameter_contract_problems();
        for stage in registry.iter().filter(|s| !defaults_may_fail.contains(&s.name())) {
            if let Ok(parsed) = stage.parse_params(&stage.default_params_ron()) {
                let issues = stage.validate(&parsed);
                if !issues.is_empty() {
                    problems.push(format!("{}: its defaults do not validate: {issues:?}", stage.name()));
                }
            }
        }
        (registry.names().into_iter().map(String::from).collect(), problems)
    }
}
