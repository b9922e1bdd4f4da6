//! Scene errors: every one names the file, the line (and column) and the key.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A scene that cannot be used, and where it goes wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneError {
    /// The file at fault (the scene, or a file it reads).
    pub path: PathBuf,
    /// 1-based line and column of the offending value (or table); `None` for
    /// errors about the file as a whole (it cannot be read).
    pub position: Option<(usize, usize)>,
    /// Dotted key path, e.g. `particle[2].radius`.
    pub key: Option<String>,
    /// What is wrong, and what is expected.
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some((line, column)) = self.position {
            write!(f, ":{line}:{column}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ": key `{key}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SceneError {}

/// The source text of a scene, to turn byte spans into lines and columns.
pub struct Source<'a> {
    pub path: &'a Path,
    pub text: &'a str,
}

impl Source<'_> {
    /// 1-based line and column of byte offset `at`.
    pub fn position(&self, at: usize) -> (usize, usize) {
        let at = at.min(self.text.len());
        let before = &self.text[..at];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, column)
    }

    pub fn error(
        &self,
        span: Option<Range<usize>>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> SceneError {
        SceneError {
            path: self.path.to_path_buf(),
            position: Some(span.map_or((1, 1), |s| self.position(s.start))),
            key: Some(key.into()),
            message: message.into(),
        }
    }

    /// Turns a TOML syntax or type error into a [`SceneError`], with the key
    /// path toml reports (or, failing that, the key written on the line).
    pub fn toml_error(&self, error: toml::de::Error) -> SceneError {
        let span = error.span();
        let mut bare = error.clone();
        bare.set_input(None);
        let rendered = bare.to_string();
        let key = rendered
            .lines()
            .find_map(|l| l.strip_prefix("in `").and_then(|k| k.strip_suffix('`')))
            .map(str::to_owned)
            .or_else(|| span.clone().and_then(|s| self.key_on_line(s.start)));
        // An unknown key is named in full: `particle.radiuss`, not `particle`.
        let unknown = error
            .message()
            .strip_prefix("unknown field `")
            .and_then(|m| m.split('`').next());
        let key = match (key, unknown) {
            (Some(table), Some(field)) => Some(format!("{table}.{field}")),
            (None, Some(field)) => Some(field.to_owned()),
            (key, None) => key,
        };
        SceneError {
            path: self.path.to_path_buf(),
            position: Some(span.map_or((1, 1), |s| self.position(s.start))),
            key,
            message: error.message().to_owned(),
        }
    }

    /// The `key` of a `key = value` line that contains byte offset `at`.
    fn key_on_line(&self, at: usize) -> Option<String> {
        let at = at.min(self.text.len());
        let start = self.text[..at].rfind('\n').map_or(0, |i| i + 1);
        let line = &self.text[start..at];
        let (key, _) = line.split_once('=')?;
        let key = key.trim();
        (!key.is_empty()).then(|| key.to_owned())
    }
}
