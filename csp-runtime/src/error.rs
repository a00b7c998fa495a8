//! The errors of the runtime: where a problem is, and what was expected there.
//!
//! One [`ErrorKind`] describes *what* is wrong, whichever format the policy came in; the two
//! wrappers say *where*: [`ParseError`] with the line and column of the text format,
//! [`PolicyError`] with the JSON path (`actions[2].args[0]`) of the JSON format, which is also the
//! path [`crate::Policy::validate`] reports for a policy built in code. [`EvalError`] is what the
//! checked evaluation ([`crate::Program::act_checked`]) reports about observations and actions.
//!
//! Kinds carry typed fields so a caller can match on them; [`ErrorKind`] is `#[non_exhaustive]`
//! so new kinds are not a breaking change.

use alloc::string::String;
use core::fmt;

/// What a limit counts, in [`ErrorKind::TooMany`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Counted {
    /// Action dimensions (formulas); limit [`crate::limits::MAX_ACTIONS`].
    Actions,
    /// Observation variables; limit [`crate::limits::MAX_OBS`].
    Observations,
    /// Expression nodes of the whole policy; limit [`crate::limits::MAX_NODES`].
    Nodes,
    /// Values of the task context `z`; limit [`crate::limits::MAX_Z`].
    ContextValues,
    /// Named task parameters; limit [`crate::limits::MAX_TASK_PARAMS`].
    TaskParameters,
}

impl Counted {
    fn noun(self) -> &'static str {
        match self {
            Counted::Actions => "actions",
            Counted::Observations => "observations",
            Counted::Nodes => "expression nodes",
            Counted::ContextValues => "values in z",
            Counted::TaskParameters => "task parameters",
        }
    }
}

/// What is wrong with a policy, in either format.
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq)]
pub enum ErrorKind {
    /// Text: a token other than the one expected. `found` is `None` at the end of the line.
    Expected {
        expected: &'static str,
        found: Option<char>,
    },
    /// A function that is not an operator of [`crate::ops`] (e.g. `tan`).
    UnknownFunction { name: String },
    /// `tanh` used inside a formula: it is only the output transform around a whole formula.
    MisplacedTanh,
    /// A formula that is not wrapped in the output transform `tanh(...)`.
    MissingTanh,
    /// A call with the wrong number of arguments.
    WrongArity {
        function: &'static str,
        expected: usize,
        found: usize,
    },
    /// A name that is neither `x<index>` nor a known function (e.g. `y3`).
    UnknownVariable { name: String },
    /// `x<index>` with `index >= obs_dim`.
    VariableOutOfRange { index: usize, obs_dim: usize },
    /// A number that does not parse (`1.2.3`, `1e`, `2x0`).
    InvalidNumber { text: String },
    /// A number or constant that is not finite (`1e999`, or `1e300*1e300` once folded); `what`
    /// says which value.
    NotFinite { what: &'static str },
    /// A finite constant (a number, weight, bias or action bound) that the evaluation type
    /// `float` cannot hold: it would round to infinity there (`1e39` in `f32`).
    OutOfRange { value: f64, float: &'static str },
    /// Nesting deeper than `limit` ([`crate::limits::MAX_DEPTH`]).
    TooDeep { limit: usize },
    /// An input longer than `limit` bytes.
    TooLong { len: usize, limit: usize },
    /// More than `limit` of `what`.
    TooMany { what: Counted, limit: usize },
    /// A policy without any formula.
    EmptyPolicy,
    /// The policy does not start with its format version.
    MissingVersion,
    /// A format version this runtime does not read.
    UnsupportedVersion { found: u64 },
    /// A statement or name given twice (`family`, `task k`, an observation name).
    Duplicate { what: String },
    /// Numbered items must come in order: `x0`, `x1`, ... and `a0`, `a1`, ...
    OutOfOrder { expected: String, found: String },
    /// A metadata line after the first formula (metadata comes first).
    MetadataAfterFormula,
    /// Bounds with `low > high` (or NaN), or action bounds that are not finite with `low < high`.
    InvalidBounds { low: f64, high: f64 },
    /// A name outside the allowed alphabet `[A-Za-z_][A-Za-z0-9_.-]*` (families may also start
    /// with a digit), the keyword `in`, or longer than [`crate::limits::MAX_NAME_LEN`].
    InvalidName { name: String },
    /// Bounds given for action `a<action>`, which has no formula.
    BoundsWithoutFormula { action: usize },
    /// Parallel metadata lists of different lengths (a policy built in code).
    LengthMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    /// JSON that does not parse; `line` and `column` are serde_json's.
    JsonSyntax {
        line: usize,
        column: usize,
        message: String,
    },
    /// A JSON value of the wrong type.
    WrongType {
        expected: &'static str,
        found: &'static str,
    },
    /// A required JSON field is absent.
    MissingField { field: &'static str },
    /// A JSON field this format does not have (a typo, usually).
    UnknownField { field: String },
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ErrorKind::Expected { expected, found } => match found {
                Some(c) => write!(f, "expected {expected}, found `{}`", c.escape_debug()),
                None => write!(f, "expected {expected}, found the end of the line"),
            },
            ErrorKind::UnknownFunction { name } => write!(
                f,
                "unknown function `{name}` (expected one of mul, div, exp, log, sin, cos, cond, id)"
            ),
            ErrorKind::MisplacedTanh => write!(
                f,
                "`tanh` is only the output transform around a whole formula, not an operator"
            ),
            ErrorKind::MissingTanh => write!(
                f,
                "expected `tanh(` (the output transform) around the whole formula"
            ),
            ErrorKind::WrongArity {
                function,
                expected,
                found,
            } => write!(
                f,
                "`{function}` takes {expected} argument{}, found {found}",
                if *expected == 1 { "" } else { "s" }
            ),
            ErrorKind::UnknownVariable { name } => write!(
                f,
                "unknown variable `{name}` (observations are x0, x1, ...)"
            ),
            ErrorKind::VariableOutOfRange { index, obs_dim: 0 } => write!(
                f,
                "variable x{index} is beyond the observation size 0 (the policy declares no \
                 observations)"
            ),
            ErrorKind::VariableOutOfRange { index, obs_dim } => write!(
                f,
                "variable x{index} is beyond the observation size {obs_dim} (x0 .. x{})",
                obs_dim - 1
            ),
            ErrorKind::InvalidNumber { text } => write!(
                f,
                "`{text}` is not a number (expected digits, an optional fraction and exponent, \
                 like 12, 0.5, 1.5e-3)"
            ),
            ErrorKind::NotFinite { what } => write!(f, "{what} is not a finite number"),
            ErrorKind::OutOfRange { value, float } => {
                write!(f, "the constant {value:e} is outside the range of {float}")
            }
            ErrorKind::TooDeep { limit } => write!(f, "nested deeper than the limit of {limit}"),
            ErrorKind::TooLong { len, limit } => {
                write!(
                    f,
                    "input of {len} bytes is longer than the limit of {limit}"
                )
            }
            ErrorKind::TooMany { what, limit } => {
                write!(f, "more {} than the limit of {limit}", what.noun())
            }
            ErrorKind::EmptyPolicy => write!(f, "the policy has no formula (expected `a0 = ...`)"),
            ErrorKind::MissingVersion => write!(
                f,
                "expected the format version first (`version: 1` in text, \"version\": 1 in JSON)"
            ),
            ErrorKind::UnsupportedVersion { found } => write!(
                f,
                "format version {found} is not supported (this runtime reads version {})",
                crate::policy::FORMAT_VERSION
            ),
            ErrorKind::Duplicate { what } => write!(f, "{what} is given twice"),
            ErrorKind::OutOfOrder { expected, found } => {
                write!(f, "expected {expected} next, found {found}")
            }
            ErrorKind::MetadataAfterFormula => write!(
                f,
                "metadata must come before the first formula (`a0 = ...`)"
            ),
            ErrorKind::InvalidBounds { low, high } => write!(
                f,
                "invalid bounds [{low}, {high}] (expected low <= high; action bounds finite with \
                 low < high)"
            ),
            ErrorKind::InvalidName { name } => write!(
                f,
                "invalid name `{}` (expected letters, digits, `_`, `.`, `-`, not starting with a \
                 digit, at most {} bytes, not `in`)",
                name.escape_debug(),
                crate::limits::MAX_NAME_LEN
            ),
            ErrorKind::BoundsWithoutFormula { action } => {
                write!(f, "bounds for action a{action}, which has no formula")
            }
            ErrorKind::LengthMismatch {
                what,
                expected,
                found,
            } => write!(f, "{what} has {found} entries, expected {expected}"),
            ErrorKind::JsonSyntax {
                line,
                column,
                message,
            } => write!(f, "invalid JSON at line {line}, column {column}: {message}"),
            ErrorKind::WrongType { expected, found } => {
                write!(f, "expected {expected}, found {found}")
            }
            ErrorKind::MissingField { field } => write!(f, "missing field `{field}`"),
            ErrorKind::UnknownField { field } => write!(f, "unknown field `{field}`"),
        }
    }
}

/// An error in the text format, at a 1-based line and column (columns count characters).
#[derive(Clone, Debug, PartialEq)]
pub struct ParseError {
    pub kind: ErrorKind,
    pub line: usize,
    pub column: usize,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "line {}, column {}: {}",
            self.line, self.column, self.kind
        )
    }
}

/// An error in the JSON format or in a policy built in code, at a JSON path such as
/// `actions[2].args[0]` (empty for the document itself).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyError {
    pub kind: ErrorKind,
    pub path: String,
}

impl PolicyError {
    pub(crate) fn new(kind: ErrorKind, path: impl Into<String>) -> Self {
        Self {
            kind,
            path: path.into(),
        }
    }
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.kind)
        } else {
            write!(f, "at {}: {}", self.path, self.kind)
        }
    }
}

/// What the checked evaluation found wrong with one call.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EvalError {
    /// The observation slice does not have the policy's observation size (times the batch size).
    ObsLength { expected: usize, found: usize },
    /// The action slice does not have the policy's action size (times the batch size).
    ActionLength { expected: usize, found: usize },
    /// Observation `index` of batch row `row` (0 for a single state) is NaN or infinite.
    NonFiniteObservation {
        row: usize,
        index: usize,
        value: f64,
    },
    /// Action `index` of batch row `row` came out NaN (finite observations of magnitude near
    /// `f64::MAX` can overflow a linear combination or an exact product or quotient).
    NonFiniteAction { row: usize, index: usize },
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::ObsLength { expected, found } => {
                write!(
                    f,
                    "observation slice of {found} values, expected {expected}"
                )
            }
            EvalError::ActionLength { expected, found } => {
                write!(f, "action slice of {found} values, expected {expected}")
            }
            EvalError::NonFiniteObservation { row, index, value } => {
                write!(f, "observation x{index} of row {row} is {value}")
            }
            EvalError::NonFiniteAction { row, index } => {
                write!(f, "action a{index} of row {row} is not finite")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParseError {}
#[cfg(feature = "std")]
impl std::error::Error for PolicyError {}
#[cfg(feature = "std")]
impl std::error::Error for EvalError {}
