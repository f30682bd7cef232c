//! One loader for every configuration file (scenarios, the planner file, mode libraries,
//! covariance-steering problems, sweeps) and one error type for all of them.
//!
//! A file type implements [`ConfigFile`]: what its text deserialises into ([`ConfigFile::Raw`],
//! serde with `deny_unknown_fields`) and how that is validated into the type the engine uses
//! ([`ConfigFile::validate`]). [`parse`] and [`read`] do the rest, the same way for every file:
//!
//! 1. the text must be TOML ([`ConfigError::Syntax`], with the line);
//! 2. it must deserialise into `Raw` ([`ConfigError::Field`]: the dotted field serde stopped
//!    at, and why: an unknown field, a missing one, a wrong type);
//! 3. `validate` names the first field whose value is not allowed ([`FieldError`]: the field,
//!    the value and what is allowed).
//!
//! Every error is one line that starts with the file's name, so a command can print it as it
//! is: ``scenario.toml: field `initial.ego_speed` = [-7, 10]: must satisfy 0 <= low <= high``.

use serde::de::DeserializeOwned;
use std::fmt;
use std::path::{Path, PathBuf};

/// A closed set of named choices that files and command lines name (scenarios, planners,
/// evaluator backends): the names, a line of help for each, and the lookup by name.
pub trait Choice: Copy + Sized + 'static {
    /// Every choice, in the order help lists them.
    const CHOICES: &'static [Self];

    /// The name files and command lines use.
    fn name(self) -> &'static str;

    /// One line saying what the choice is.
    fn about(self) -> &'static str;

    /// The choice named `name`, if there is one.
    fn from_name(name: &str) -> Option<Self> {
        Self::CHOICES.iter().copied().find(|c| c.name() == name)
    }

    /// The names, for messages: `"merge", "intersection"`.
    fn names() -> String {
        Self::CHOICES
            .iter()
            .map(|c| format!("\"{}\"", c.name()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A field whose value is not allowed, independent of the file it came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// The dotted field (`ours.alpha`, `intent[0] (aggressive).prior`, `(top level)`).
    pub field: String,
    /// The value as written, where there is one to show.
    pub value: Option<String>,
    /// What is allowed, or what is wrong with it.
    pub allowed: String,
}

impl FieldError {
    /// `field` = `value`: `allowed`.
    pub fn new(
        field: impl Into<String>,
        value: impl fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: Some(value.to_string()),
            allowed: allowed.into(),
        }
    }

    /// `field`: `message`, with no value to show (a missing or empty field, a wrong type).
    pub fn message(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            value: None,
            allowed: message.into(),
        }
    }

    /// The same error one table down: `alpha` within `ours` is `ours.alpha`.
    pub fn within(mut self, table: &str) -> Self {
        self.field = format!("{table}.{}", self.field);
        self
    }

    /// The error as found in the file `source_name`.
    pub fn in_file(self, source_name: impl Into<String>) -> ConfigError {
        ConfigError::Field {
            source_name: source_name.into(),
            error: self,
        }
    }
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.value {
            Some(v) => write!(f, "field `{}` = {v}: {}", self.field, self.allowed),
            None => write!(f, "field `{}`: {}", self.field, self.allowed),
        }
    }
}

impl std::error::Error for FieldError {}

/// Why a configuration file was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{source_name}: cannot read: {message}")]
    Io {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: not valid TOML (line {line}): {message}")]
    Syntax {
        source_name: String,
        line: usize,
        message: String,
    },
    /// A field that is unknown, missing, of the wrong type or out of range.
    #[error("{}{error}", prefix(.source_name))]
    Field {
        /// Empty when the values did not come from a file.
        source_name: String,
        error: FieldError,
    },
}

fn prefix(source_name: &str) -> String {
    if source_name.is_empty() {
        String::new()
    } else {
        format!("{source_name}: ")
    }
}

/// Where a file's text came from: its name in errors, and the folder its relative paths (a
/// sweep's `planner_config`, a planner file's `modes`) are resolved against.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    pub name: String,
    pub dir: PathBuf,
}

impl Source {
    /// Text named `name`, with relative paths resolved against the working directory.
    pub fn named(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            dir: PathBuf::from("."),
        }
    }

    /// The file at `path`.
    pub fn file(path: &Path) -> Self {
        Self {
            name: path.display().to_string(),
            dir: path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .to_path_buf(),
        }
    }

    /// The file's stem (`alpha_lambda` for `experiments/sweeps/alpha_lambda.toml`).
    pub fn stem(&self) -> String {
        Path::new(&self.name)
            .file_stem()
            .map_or_else(|| self.name.clone(), |s| s.to_string_lossy().into_owned())
    }
}

/// A configuration file type.
pub trait ConfigFile: Sized {
    /// What the text deserialises into (serde, unknown fields rejected).
    type Raw: DeserializeOwned;

    /// Checks the deserialised values and builds the type the engine uses; the error names the
    /// first field that is not allowed.
    fn validate(raw: Self::Raw, source: &Source) -> Result<Self, FieldError>;
}

/// Parses and validates the text of a `T` file.
pub fn parse<T: ConfigFile>(text: &str, source: &Source) -> Result<T, ConfigError> {
    let table = parse_table(text, &source.name)?;
    let raw: T::Raw =
        deserialize(toml::Value::Table(table)).map_err(|e| e.in_file(&source.name))?;
    T::validate(raw, source).map_err(|e| e.in_file(&source.name))
}

/// Parses and validates text named `source_name` (relative paths from the working directory).
pub fn parse_named<T: ConfigFile>(text: &str, source_name: &str) -> Result<T, ConfigError> {
    parse(text, &Source::named(source_name))
}

/// Reads, parses and validates the `T` file at `path`.
pub fn read<T: ConfigFile>(path: &Path) -> Result<T, ConfigError> {
    let source = Source::file(path);
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        source_name: source.name.clone(),
        message: e.to_string(),
    })?;
    parse(&text, &source)
}

/// The text as a TOML table; a syntax error names its line.
pub fn parse_table(text: &str, source_name: &str) -> Result<toml::Table, ConfigError> {
    text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1))
            .unwrap_or(1);
        ConfigError::Syntax {
            source_name: source_name.to_string(),
            line,
            message: e.message().replace('\n', " "),
        }
    })
}

/// Deserialises a TOML value into `T`; the error names the dotted field serde stopped at.
pub fn deserialize<T: DeserializeOwned>(value: toml::Value) -> Result<T, FieldError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let message = e.into_inner().to_string().replace('\n', " ");
        // toml appends " in `field`"; the field is named already.
        let message = message.trim_end();
        let suffix = format!(" in `{path}`");
        let message = message.strip_suffix(suffix.as_str()).unwrap_or(message);
        FieldError::message(
            if path == "." {
                "(top level)".to_string()
            } else {
                path
            },
            message,
        )
    })
}
