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
        let at = span.clone().map_or(0, |s| s.start);
        let key = rendered
            .lines()
            .find_map(|l| l.strip_prefix("in `").and_then(|k| k.strip_suffix('`')))
            .map(|k| self.indexed(k, at))
            .or_else(|| {
                // toml names no key (a duplicate key, a syntax error): the
                // key written on the line, inside the table it stands in.
                let key = self.key_on_line(at)?;
                Some(match self.table_at(at) {
                    Some(table) => format!("{table}.{key}"),
                    None => key,
                })
            });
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

    /// `key` as toml reports it (`particle.radius`) with the index of the
    /// array-of-tables entry that offset `at` lies in (`particle[2].radius`).
    fn indexed(&self, key: &str, at: usize) -> String {
        let (head, rest) = key.split_once('.').unwrap_or((key, ""));
        match self.table_at(at) {
            Some(table) if table.starts_with(&format!("{head}[")) && !head.contains('[') => {
                if rest.is_empty() {
                    table
                } else {
                    format!("{table}.{rest}")
                }
            }
            _ => key.to_owned(),
        }
    }

    /// The table that byte offset `at` lies in, from the last header before
    /// it: `fluid`, or `particle[2]` for the third `[[particle]]`.
    fn table_at(&self, at: usize) -> Option<String> {
        let at = at.min(self.text.len());
        let line_end = self.text[at..]
            .find('\n')
            .map_or(self.text.len(), |i| at + i);
        let before = &self.text[..line_end];
        let header = before.lines().rev().find_map(|l| {
            let l = l.trim();
            l.strip_prefix("[[")
                .and_then(|h| h.strip_suffix("]]"))
                .map(|h| (h.trim(), true))
                .or_else(|| {
                    l.strip_prefix('[')
                        .and_then(|h| h.strip_suffix(']'))
                        .map(|h| (h.trim(), false))
                })
        })?;
        match header {
            (name, true) => {
                let count = before
                    .lines()
                    .filter(|l| {
                        l.trim()
                            .strip_prefix("[[")
                            .and_then(|h| h.strip_suffix("]]"))
                            .is_some_and(|h| h.trim() == name)
                    })
                    .count();
                Some(format!("{name}[{}]", count.saturating_sub(1)))
            }
            (name, false) => Some(name.to_owned()),
        }
    }

    /// The `key` of a `key = value` line that contains byte offset `at`.
    fn key_on_line(&self, at: usize) -> Option<String> {
        let at = at.min(self.text.len());
        let start = self.text[..at].rfind('\n').map_or(0, |i| i + 1);
        let end = self.text[at..]
            .find('\n')
            .map_or(self.text.len(), |i| at + i);
        let line = &self.text[start..end];
        let (key, _) = line.split_once('=')?;
        let key = key.trim();
        (!key.is_empty()).then(|| key.to_owned())
    }
}
