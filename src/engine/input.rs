//! What the tracking front door reads: a scenario of the arm cameras
//! (SPEC 1.6) or a placement table of any sensor (SPEC 4.6, told apart by
//! its `"kind": "tables"`), from a file or from JSON text.

use super::tracking::Engine;
use crate::backend::BackendChoice;
use crate::error::{Error, Result};
use crate::placement::{Tables, file};
use crate::progress::Progress;
use crate::scenario::Scenario;
use std::path::Path;

/// A scenario or a placement table.
#[derive(Debug, Clone)]
pub enum Input {
    /// A tracking scenario (SPEC 1.6).
    Scenario(Scenario),
    /// A placement table (SPEC 4.6).
    Tables(Tables),
}

impl Input {
    /// Parses and checks JSON text of either kind.
    pub fn from_json(text: &str) -> Result<Input> {
        if file::is_tables(text) {
            file::from_json(text).map(Input::Tables)
        } else {
            Scenario::from_json(text).map(Input::Scenario)
        }
    }

    /// Reads and checks a file of either kind.
    pub fn load(path: impl AsRef<Path>) -> Result<Input> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Input::from_json(&text)
    }
}

impl Engine {
    /// Prepares a scenario or a table ([`Engine::new_with`],
    /// [`Engine::from_tables`]).
    pub fn from_input(input: Input, choice: BackendChoice, progress: &dyn Progress) -> Result<Engine> {
        match input {
            Input::Scenario(s) => Engine::new_with(&s, choice, progress),
            Input::Tables(t) => Engine::from_tables(t, choice),
        }
    }
}
