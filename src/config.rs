//! Config files: a TOML `[system]` table (a plant, [`SystemSpec`]), a
//! `[continuous]` table (a continuous-time plant sampled by the exact
//! zero-order hold, [`crate::continuous::ContinuousSpec`]) or a
//! `[trigger]` table (an abstract triggering problem, [`TriggerSpec`]),
//! parsed and validated into a [`Config`]. Parse errors carry the line and
//! column of their span.

use crate::error::{Error, Result};
use crate::model::{System, SystemSpec};
use crate::problem::{TriggerProblem, TriggerSpec};
use serde::Deserialize;

/// A parsed config file: a plant (`[system]`) or an abstract triggering
/// problem (`[trigger]`).
#[derive(Debug, Clone)]
pub enum Config {
    System(System),
    Trigger(TriggerProblem),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    system: Option<SystemSpec>,
    continuous: Option<crate::continuous::ContinuousSpec>,
    trigger: Option<TriggerSpec>,
}

/// Line and column (1-based) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

/// A TOML error as [`Error::Toml`], with the line and column of its span.
pub fn toml_error(text: &str, e: toml::de::Error) -> Error {
    let (line, column) = e.span().map_or((0, 0), |s| line_col(text, s.start));
    Error::Toml {
        message: e
            .message()
            .trim()
            .lines()
            .map(str::trim)
            .collect::<Vec<_>>()
            .join("; "),
        line,
        column,
    }
}

/// Parses a config from TOML text.
pub fn parse_config(text: &str) -> Result<Config> {
    let file: ConfigFile = toml::from_str(text).map_err(|e| toml_error(text, e))?;
    match (file.system, file.continuous, file.trigger) {
        (Some(s), None, None) => Ok(Config::System(s.check()?)),
        (None, Some(c), None) => Ok(Config::System(c.check()?)),
        (None, None, Some(t)) => Ok(Config::Trigger(t.check()?)),
        (None, None, None) => Err(Error::ConfigStructure(
            "no [system], [continuous] or [trigger] table found".into(),
        )),
        _ => Err(Error::ConfigStructure(
            "give one of a [system], a [continuous] or a [trigger] table, not several".into(),
        )),
    }
}

/// Parses a config that must hold a `[system]` table.
pub fn parse_system(text: &str) -> Result<System> {
    match parse_config(text)? {
        Config::System(s) => Ok(s),
        Config::Trigger(_) => Err(Error::ConfigStructure(
            "this command needs a [system] table (a plant), not a [trigger] problem".into(),
        )),
    }
}

/// Reads and parses a config file.
pub fn load_config(path: &std::path::Path) -> Result<Config> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::ReadConfig {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    parse_config(&text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }
}
