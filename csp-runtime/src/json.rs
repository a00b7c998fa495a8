//! The JSON format of a policy.
//!
//! ```json
//! {
//!   "version": 1,
//!   "family": "cartpole-fl-ood",
//!   "observations": [{"name": "pole_angle", "low": -0.418, "high": 0.418},
//!                    {"name": "pole_velocity", "low": "-inf", "high": "inf"}],
//!   "action_bounds": [{"low": -1.0, "high": 1.0}],
//!   "z": [0.12, -0.5, 0.03, 0.9, -1.1],
//!   "task": [{"name": "pole_length", "value": 0.5}],
//!   "actions": [
//!     {"op": "linear", "weights": [0.83, 1.2], "bias": 0.0,
//!      "args": [{"var": 0}, {"op": "sin", "args": [{"var": 1}]}]}
//!   ]
//! }
//! ```
//!
//! | field | type | default when absent |
//! |---|---|---|
//! | `version` | the format version, `1` | required |
//! | `family` | string or `null` | `null` |
//! | `observations` | array of `{name, low, high}`; bounds are numbers or `"inf"`, `"-inf"` | required (may be `[]`); `name` `x<i>`, bounds infinite |
//! | `action_bounds` | array of `{low, high}`, one per action | all `[-1, 1]` |
//! | `z` | array of numbers or `null` | `null` |
//! | `task` | array of `{name, value}` | `[]` |
//! | `actions` | array of expressions, the pre-`tanh` formula of each action | required, non-empty |
//!
//! An expression is a number (a constant), `{"var": i}` (observation `x<i>`), or an object with
//! an `"op"`: `"linear"` with `weights`, `args` (as many) and `bias` (default 0); an operator
//! name of [`crate::ops`] (`"mul"`, `"div"`, `"exp"`, `"log"`, `"sin"`, `"cos"`, `"cond"`,
//! `"id"`) with its `args`; `"product"` or `"quotient"` (the exact `a*b`, `a/b`) with two
//! `args`. The tree is kept exactly as written (the JSON form is not canonicalised), so
//! `from_json(to_json(p)) == p` for every valid policy.
//!
//! Reading is one pass of serde_json straight into the policy, with no `serde_json::Value` in
//! between: each place of the format has a visitor that takes only what belongs there and
//! tracks the JSON path, so an error says where it is (`actions[2].args[0]`) and what was
//! expected there, and comes at the first problem in reading order (a syntax error after it
//! is not reported). Each key may appear once per object (a duplicate is an error naming the
//! key, not a silent overwrite) and unknown fields are errors (a typo must not silently drop
//! data). The limits that bound the document's size (nesting depth, expression nodes, weights,
//! list lengths, string lengths) are checked as each item is read, so an input past a limit is
//! refused before more than the limit is built: memory stays under
//! [`crate::limits::MAX_PARSE_MEMORY`] for every input. The semantic checks (variables in
//! range, finite constants, names, bounds) are [`crate::Policy::validate`]'s, once the policy is
//! read, which reports the same paths. Errors at the end of the input point just after its last
//! character, on its last line. Writing goes through serde's `Serialize`, with `f64`s printed by
//! serde_json in their shortest round-trip form (the `float_roundtrip` feature makes reading
//! them back exact); each list item and each action's expression is on one compact line.

use crate::error::{Counted, ErrorKind, PolicyError};
use crate::expr::Expr;
use crate::limits::{
    MAX_ACTIONS, MAX_DEPTH, MAX_JSON_LEN, MAX_JSON_STRING_LEN, MAX_NAME_LEN, MAX_NODES, MAX_OBS,
    MAX_TASK_PARAMS, MAX_Z,
};
use crate::ops::Op;
use crate::policy::{FORMAT_VERSION, Metadata, Policy};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::cell::{Cell, RefCell};
use core::fmt::Write;
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};

// ---------------------------------------------------------------------------------------------
// Paths

/// A JSON path as a linked list of segments on the stack: built for free while descending,
/// rendered only when an error happens.
#[derive(Clone, Copy)]
enum Path<'a> {
    Root,
    Field(&'a Path<'a>, &'a str),
    Index(&'a Path<'a>, usize),
}

impl Path<'_> {
    fn render(&self) -> String {
        let mut out = String::new();
        self.write(&mut out);
        out
    }

    fn write(&self, out: &mut String) {
        match self {
            Path::Root => {}
            Path::Field(parent, name) => {
                parent.write(out);
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(name);
            }
            Path::Index(parent, i) => {
                parent.write(out);
                let _ = write!(out, "[{i}]");
            }
        }
    }

    fn err(&self, kind: ErrorKind) -> PolicyError {
        PolicyError::new(kind, self.render())
    }
}

// ---------------------------------------------------------------------------------------------
// Reading

/// Parses the JSON format; see the module documentation.
pub(crate) fn from_json(text: &[u8]) -> Result<Policy, PolicyError> {
    if text.len() > MAX_JSON_LEN {
        return Err(PolicyError::new(
            ErrorKind::TooLong {
                len: text.len(),
                limit: MAX_JSON_LEN,
            },
            "",
        ));
    }
    if let Some((line, column)) = long_string(text) {
        let message = format!(
            "a string longer than {MAX_JSON_STRING_LEN} bytes (no field of the format takes one)"
        );
        return Err(PolicyError::new(
            ErrorKind::JsonSyntax {
                line,
                column,
                message,
            },
            "",
        ));
    }
    let ctx = Ctx::default();
    let mut de = serde_json::Deserializer::from_slice(text);
    let read = Read(PolicyReader { ctx: &ctx })
        .deserialize(&mut de)
        .and_then(|policy| de.end().map(|()| policy));
    let policy = read.map_err(|e| ctx.error.take().unwrap_or_else(|| syntax_error(text, &e)))?;
    policy.validate()?;
    Ok(policy)
}

/// The line and column (1-based, in bytes) of the first string token longer than
/// [`MAX_JSON_STRING_LEN`] bytes as written, if any. serde_json unescapes a string with an
/// escape into a buffer as long as the string before it hands it over, which no limit checked
/// afterwards can bound; this scan finds such a string first. It sees strings as JSON defines
/// them (a `"` outside a string opens one, `\` escapes the next byte, `"` closes it), so it is
/// exact for valid JSON, and what it makes of invalid JSON serde_json reports anyway.
fn long_string(text: &[u8]) -> Option<(usize, usize)> {
    let (mut line, mut line_start) = (1, 0);
    let mut i = 0;
    while i < text.len() {
        match text[i] {
            b'\n' => {
                line += 1;
                line_start = i + 1;
            }
            b'"' => {
                let start = i;
                i += 1;
                while i < text.len() && text[i] != b'"' {
                    i += if text[i] == b'\\' { 2 } else { 1 };
                }
                // Both quotes included.
                if i.min(text.len()) + 1 - start > MAX_JSON_STRING_LEN + 2 {
                    return Some((line, start - line_start + 1));
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// serde_json's error as [`ErrorKind::JsonSyntax`]. One at the end of the input is placed
/// just after the last character of the last line that has one (serde_json puts it after a
/// final line break, in column 0, or after a last line of blanks).
fn syntax_error(text: &[u8], e: &serde_json::Error) -> PolicyError {
    let (line, column) = if e.classify() == serde_json::error::Category::Eof {
        end_position(text)
    } else {
        (e.line(), e.column().max(1))
    };
    PolicyError::new(
        ErrorKind::JsonSyntax {
            line,
            column,
            message: e.to_string(),
        },
        "",
    )
}

/// The 1-based line and column just after the end of `text`, on its last line: a final line
/// break (`\n` or `\r\n`) ends the last line rather than starting another. Columns count bytes,
/// like serde_json's.
pub(crate) fn end_position(text: &[u8]) -> (usize, usize) {
    let body = text.strip_suffix(b"\n").unwrap_or(text);
    let body = body.strip_suffix(b"\r").unwrap_or(body);
    let line = 1 + body.iter().filter(|&&b| b == b'\n').count();
    let last = body.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    (line, body.len() - last + 1)
}

/// What one read shares: the first error with its path (serde_json's own error can carry only
/// a message, so the typed error waits here and replaces it at the end), and the counts that
/// the limits on the whole document apply to, checked as each item is read so that nothing
/// past a limit is ever built.
#[derive(Default)]
struct Ctx {
    error: RefCell<Option<PolicyError>>,
    /// Expression nodes read so far, all formulas together.
    nodes: Cell<usize>,
    /// Weights of linear combinations read so far (each needs an argument node, so a valid
    /// policy has fewer than [`MAX_NODES`]).
    weights: Cell<usize>,
}

impl Ctx {
    /// Records `kind` at `path` (the first error wins) and returns the serde error that stops
    /// the read.
    fn fail<E: de::Error>(&self, path: &Path<'_>, kind: ErrorKind) -> E {
        let mut slot = self.error.borrow_mut();
        if slot.is_none() {
            *slot = Some(path.err(kind));
        }
        E::custom("see the recorded error")
    }

    /// Counts one more of `count` (a limit of `limit`), failing past the limit.
    fn count<E: de::Error>(
        &self,
        count: &Cell<usize>,
        limit: usize,
        path: &Path<'_>,
    ) -> Result<(), E> {
        count.set(count.get() + 1);
        if count.get() > limit {
            return Err(self.fail(
                path,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            ));
        }
        Ok(())
    }
}

/// A JSON number as serde_json reads it.
#[derive(Clone, Copy)]
enum Num {
    Unsigned(u64),
    Signed(i64),
    Float(f64),
}

impl Num {
    fn to_f64(self) -> f64 {
        match self {
            Num::Unsigned(v) => v as f64,
            Num::Signed(v) => v as f64,
            Num::Float(v) => v,
        }
    }

    fn to_u64(self) -> Option<u64> {
        match self {
            Num::Unsigned(v) => Some(v),
            Num::Signed(v) => u64::try_from(v).ok(),
            Num::Float(_) => None,
        }
    }
}

/// A string of the input, kept only up to [`MAX_NAME_LEN`] bytes (no valid name, operator or
/// bound is longer, and a longer one is only quoted in an error), so that no string of the
/// input is ever copied whole.
struct Short {
    text: String,
    /// Whether `text` is the whole string.
    whole: bool,
}

impl Short {
    fn new(s: &str) -> Self {
        if s.len() <= MAX_NAME_LEN {
            return Self {
                text: s.into(),
                whole: true,
            };
        }
        let mut end = MAX_NAME_LEN;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        Self {
            text: format!("{}...", &s[..end]),
            whole: false,
        }
    }
}

/// One JSON value read as streamed, by the visitor of what is expected at its place: each
/// method takes the value if it is of an accepted type, and the defaults refuse the others with
/// [`ErrorKind::WrongType`] at [`Accept::path`]. A container is read element by element and
/// refused as soon as its first token shows its type, so nothing that is not expected is ever
/// read into memory.
trait Accept<'de>: Sized {
    type Value;
    /// Where the value is read: the document (for error positions) and its JSON path.
    fn at(&self) -> (&Ctx, &Path<'_>);
    fn ctx(&self) -> &Ctx {
        self.at().0
    }
    fn path(&self) -> &Path<'_> {
        self.at().1
    }
    /// What is expected here, for [`ErrorKind::WrongType`].
    fn expected(&self) -> &'static str;
    /// Called before the value is read (for the limits on nesting and counts).
    fn start<E: de::Error>(&self) -> Result<(), E> {
        Ok(())
    }
    fn wrong<E: de::Error>(&self, found: &'static str) -> E {
        let expected = self.expected();
        self.ctx()
            .fail(self.path(), ErrorKind::WrongType { expected, found })
    }
    fn null<E: de::Error>(self) -> Result<Self::Value, E> {
        Err(self.wrong("null"))
    }
    fn boolean<E: de::Error>(self) -> Result<Self::Value, E> {
        Err(self.wrong("a boolean"))
    }
    fn number<E: de::Error>(self, _: Num) -> Result<Self::Value, E> {
        Err(self.wrong("a number"))
    }
    fn string<E: de::Error>(self, _: &str) -> Result<Self::Value, E> {
        Err(self.wrong("a string"))
    }
    fn array<A: SeqAccess<'de>>(self, _: A) -> Result<Self::Value, A::Error> {
        Err(self.wrong("an array"))
    }
    fn object<A: MapAccess<'de>>(self, _: A) -> Result<Self::Value, A::Error> {
        Err(self.wrong("an object"))
    }
}

/// An [`Accept`] as serde's seed and visitor.
struct Read<V>(V);

impl<'de, V: Accept<'de>> DeserializeSeed<'de> for Read<V> {
    type Value = V::Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<V::Value, D::Error> {
        self.0.start()?;
        d.deserialize_any(self)
    }
}

impl<'de, V: Accept<'de>> Visitor<'de> for Read<V> {
    type Value = V::Value;
    fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.0.expected())
    }
    fn visit_unit<E: de::Error>(self) -> Result<V::Value, E> {
        self.0.null()
    }
    fn visit_bool<E: de::Error>(self, _: bool) -> Result<V::Value, E> {
        self.0.boolean()
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<V::Value, E> {
        self.0.number(Num::Unsigned(v))
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<V::Value, E> {
        self.0.number(Num::Signed(v))
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<V::Value, E> {
        self.0.number(Num::Float(v))
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<V::Value, E> {
        self.0.string(v)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<V::Value, A::Error> {
        self.0.array(seq)
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<V::Value, A::Error> {
        self.0.object(map)
    }
}

/// An object's key, one of `keys`: its index there. Any other key is an
/// [`ErrorKind::UnknownField`] (a typo must not silently drop data).
struct Key<'c, 'p> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    keys: &'static [&'static str],
}

impl<'de> Accept<'de> for Key<'_, '_> {
    type Value = usize;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        "a key"
    }
    fn string<E: de::Error>(self, k: &str) -> Result<usize, E> {
        match self.keys.iter().position(|&known| known == k) {
            Some(i) => Ok(i),
            None => {
                let field = Short::new(k).text;
                let path = Path::Field(self.path, &field);
                Err(self.ctx.fail(
                    &path,
                    ErrorKind::UnknownField {
                        field: field.clone(),
                    },
                ))
            }
        }
    }
}

/// Reads the fields of an object whose keys are among `keys`, each once: `field(i, path, map)`
/// reads the value of `keys[i]` at its `path`.
fn fields<'de, A: MapAccess<'de>>(
    ctx: &Ctx,
    path: &Path<'_>,
    keys: &'static [&'static str],
    mut map: A,
    mut field: impl FnMut(usize, &Path<'_>, &mut A) -> Result<(), A::Error>,
) -> Result<(), A::Error> {
    let mut seen = 0u32;
    while let Some(i) = map.next_key_seed(Read(Key { ctx, path, keys }))? {
        let key = keys[i];
        let at = Path::Field(path, key);
        if seen & (1 << i) != 0 {
            return Err(ctx.fail(
                &at,
                ErrorKind::Duplicate {
                    what: format!("JSON key `{key}`"),
                },
            ));
        }
        seen |= 1 << i;
        field(i, &at, &mut map)?;
    }
    Ok(())
}

/// A scalar of one of the accepted types (`expected` names them).
struct Scalar<'c, 'p> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    expected: &'static str,
    /// Which types are accepted.
    accept: Scalars,
}

#[derive(Clone, Copy, PartialEq)]
enum Scalars {
    /// Any number.
    Number,
    /// A non-negative integer.
    Index,
    /// A string.
    Str,
    /// A string or `null`.
    StrOrNull,
    /// A number or a string (the bounds' `"inf"`).
    NumberOrStr,
}

/// What a [`Scalar`] read.
enum Value {
    Null,
    Number(f64),
    Index(u64),
    Str(Short),
}

impl<'de> Accept<'de> for Scalar<'_, '_> {
    type Value = Value;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        self.expected
    }
    fn null<E: de::Error>(self) -> Result<Value, E> {
        match self.accept {
            Scalars::StrOrNull => Ok(Value::Null),
            _ => Err(self.wrong("null")),
        }
    }
    fn number<E: de::Error>(self, v: Num) -> Result<Value, E> {
        match self.accept {
            Scalars::Number | Scalars::NumberOrStr => Ok(Value::Number(v.to_f64())),
            Scalars::Index => match v.to_u64() {
                Some(i) => Ok(Value::Index(i)),
                None => Err(self.wrong("a number")),
            },
            _ => Err(self.wrong("a number")),
        }
    }
    fn string<E: de::Error>(self, s: &str) -> Result<Value, E> {
        match self.accept {
            Scalars::Str | Scalars::StrOrNull | Scalars::NumberOrStr => {
                Ok(Value::Str(Short::new(s)))
            }
            _ => Err(self.wrong("a string")),
        }
    }
}

fn scalar<'de, A: MapAccess<'de>>(
    ctx: &Ctx,
    path: &Path<'_>,
    map: &mut A,
    accept: Scalars,
    expected: &'static str,
) -> Result<Value, A::Error> {
    map.next_value_seed(Read(Scalar {
        ctx,
        path,
        expected,
        accept,
    }))
}

fn number<'de, A: MapAccess<'de>>(
    ctx: &Ctx,
    path: &Path<'_>,
    map: &mut A,
) -> Result<f64, A::Error> {
    match scalar(ctx, path, map, Scalars::Number, "a number")? {
        Value::Number(v) => Ok(v),
        _ => unreachable!("a number was asked for"),
    }
}

/// A name (of an observation, a task parameter, the family): a string no longer than a valid
/// name can be.
fn name<'de, A: MapAccess<'de>>(
    ctx: &Ctx,
    path: &Path<'_>,
    map: &mut A,
    null: bool,
) -> Result<Option<String>, A::Error> {
    let accept = if null {
        Scalars::StrOrNull
    } else {
        Scalars::Str
    };
    let expected = if null { "a string or null" } else { "a string" };
    match scalar(ctx, path, map, accept, expected)? {
        Value::Str(s) if s.whole => Ok(Some(s.text)),
        Value::Str(s) => Err(ctx.fail(path, ErrorKind::InvalidName { name: s.text })),
        _ => Ok(None),
    }
}

/// A bound: a number, or the string `"inf"` / `"-inf"`.
fn bound<'de, A: MapAccess<'de>>(ctx: &Ctx, path: &Path<'_>, map: &mut A) -> Result<f64, A::Error> {
    const EXPECTED: &str = "a number, \"inf\" or \"-inf\"";
    match scalar(ctx, path, map, Scalars::NumberOrStr, EXPECTED)? {
        Value::Number(v) => Ok(v),
        Value::Str(s) if s.text == "inf" => Ok(f64::INFINITY),
        Value::Str(s) if s.text == "-inf" => Ok(f64::NEG_INFINITY),
        _ => Err(ctx.fail(
            path,
            ErrorKind::WrongType {
                expected: EXPECTED,
                found: "a string",
            },
        )),
    }
}

/// Reads the elements of an array, one [`Accept`] per element.
trait Elements<'de> {
    type Item;
    /// Reads the next element (at `path`), or `None` at the end of the array.
    fn next<A: SeqAccess<'de>>(
        &mut self,
        seq: &mut A,
        path: &Path<'_>,
    ) -> Result<Option<Self::Item>, A::Error>;
}

/// An array of at most `limit` elements read by `E` (more are refused with `too_many`, at
/// the array, as soon as one more element starts).
struct Array<'c, 'p, E> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    limit: usize,
    too_many: Counted,
    elements: E,
}

impl<'de, E: Elements<'de>> Accept<'de> for Array<'_, '_, E> {
    type Value = Vec<E::Item>;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        "an array"
    }
    fn array<A: SeqAccess<'de>>(mut self, mut seq: A) -> Result<Vec<E::Item>, A::Error> {
        let mut items = Vec::new();
        loop {
            let at = Path::Index(self.path, items.len());
            if items.len() == self.limit {
                let too_many = ErrorKind::TooMany {
                    what: self.too_many,
                    limit: self.limit,
                };
                return match seq.next_element_seed(Refuse {
                    ctx: self.ctx,
                    path: self.path,
                    kind: too_many,
                })? {
                    Some(never) => match never {},
                    None => Ok(items),
                };
            }
            match self.elements.next(&mut seq, &at)? {
                Some(item) => items.push(item),
                None => return Ok(items),
            }
        }
    }
}

/// A seed that refuses any value with `kind` at `path`, before reading it.
struct Refuse<'c, 'p> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    kind: ErrorKind,
}

impl<'de> DeserializeSeed<'de> for Refuse<'_, '_> {
    type Value = core::convert::Infallible;
    fn deserialize<D: Deserializer<'de>>(self, _: D) -> Result<Self::Value, D::Error> {
        Err(self.ctx.fail(self.path, self.kind))
    }
}

/// Numbers, each counted as a weight when `weights` (see [`Ctx::weights`]).
struct Numbers<'c> {
    ctx: &'c Ctx,
    weights: bool,
}

impl<'de> Elements<'de> for Numbers<'_> {
    type Item = f64;
    fn next<A: SeqAccess<'de>>(
        &mut self,
        seq: &mut A,
        path: &Path<'_>,
    ) -> Result<Option<f64>, A::Error> {
        let read = seq.next_element_seed(Read(Scalar {
            ctx: self.ctx,
            path,
            expected: "a number",
            accept: Scalars::Number,
        }))?;
        match read {
            Some(Value::Number(v)) => {
                if self.weights {
                    self.ctx.count(&self.ctx.weights, MAX_NODES, path)?;
                }
                Ok(Some(v))
            }
            None => Ok(None),
            Some(_) => unreachable!("a number was asked for"),
        }
    }
}

/// Expressions at `depth`.
struct Exprs<'c> {
    ctx: &'c Ctx,
    depth: usize,
}

impl<'de> Elements<'de> for Exprs<'_> {
    type Item = Expr;
    fn next<A: SeqAccess<'de>>(
        &mut self,
        seq: &mut A,
        path: &Path<'_>,
    ) -> Result<Option<Expr>, A::Error> {
        seq.next_element_seed(Read(ExprReader {
            ctx: self.ctx,
            path,
            depth: self.depth,
        }))
    }
}

/// Objects, each read by `O`.
struct Objects<'c, O> {
    ctx: &'c Ctx,
    object: O,
}

impl<'de, O: Object> Elements<'de> for Objects<'_, O> {
    type Item = O::Item;
    fn next<A: SeqAccess<'de>>(
        &mut self,
        seq: &mut A,
        path: &Path<'_>,
    ) -> Result<Option<O::Item>, A::Error> {
        seq.next_element_seed(Read(ObjectReader {
            ctx: self.ctx,
            path,
            object: &mut self.object,
        }))
    }
}

/// The fields of one kind of object in a list (an observation, a bound, a task parameter).
trait Object {
    type Item;
    const KEYS: &'static [&'static str];
    /// The item before any field is read; `index` is its place in the list.
    fn start(&mut self, index: usize) -> Self::Item;
    /// Reads field `KEYS[i]`, at `path`, into `item`.
    fn field<'de, A: MapAccess<'de>>(
        &mut self,
        ctx: &Ctx,
        item: &mut Self::Item,
        i: usize,
        path: &Path<'_>,
        map: &mut A,
    ) -> Result<(), A::Error>;
    /// What is wrong with the item once all its fields are read (a required one missing).
    fn finish(&mut self, item: &Self::Item) -> Option<ErrorKind>;
}

/// One object of a list, at `path`, read by `O`.
struct ObjectReader<'c, 'p, 'o, O> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    object: &'o mut O,
}

impl<'de, O: Object> Accept<'de> for ObjectReader<'_, '_, '_, O> {
    type Value = O::Item;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        "an object"
    }
    fn object<A: MapAccess<'de>>(self, map: A) -> Result<O::Item, A::Error> {
        let (ctx, path, object) = (self.ctx, self.path, self.object);
        let index = match path {
            Path::Index(_, i) => *i,
            _ => 0,
        };
        let mut item = object.start(index);
        fields(ctx, path, O::KEYS, map, |i, at, map| {
            object.field(ctx, &mut item, i, at, map)
        })?;
        match object.finish(&item) {
            Some(kind) => Err(ctx.fail(path, kind)),
            None => Ok(item),
        }
    }
}

/// An observation: `{name, low, high}`, each optional.
struct ObsFields;

impl Object for ObsFields {
    type Item = (String, f64, f64);
    const KEYS: &'static [&'static str] = &["name", "low", "high"];
    fn start(&mut self, index: usize) -> Self::Item {
        (format!("x{index}"), f64::NEG_INFINITY, f64::INFINITY)
    }
    fn field<'de, A: MapAccess<'de>>(
        &mut self,
        ctx: &Ctx,
        item: &mut Self::Item,
        i: usize,
        path: &Path<'_>,
        map: &mut A,
    ) -> Result<(), A::Error> {
        match i {
            0 => item.0 = name(ctx, path, map, false)?.unwrap_or_default(),
            1 => item.1 = bound(ctx, path, map)?,
            _ => item.2 = bound(ctx, path, map)?,
        }
        Ok(())
    }
    fn finish(&mut self, _: &Self::Item) -> Option<ErrorKind> {
        None
    }
}

/// An action's bounds: `{low, high}`, both required.
struct BoundFields;

impl Object for BoundFields {
    type Item = [Option<f64>; 2];
    const KEYS: &'static [&'static str] = &["low", "high"];
    fn start(&mut self, _: usize) -> Self::Item {
        [None; 2]
    }
    fn field<'de, A: MapAccess<'de>>(
        &mut self,
        ctx: &Ctx,
        item: &mut Self::Item,
        i: usize,
        path: &Path<'_>,
        map: &mut A,
    ) -> Result<(), A::Error> {
        item[i] = Some(number(ctx, path, map)?);
        Ok(())
    }
    fn finish(&mut self, item: &Self::Item) -> Option<ErrorKind> {
        let i = item.iter().position(Option::is_none)?;
        Some(ErrorKind::MissingField {
            field: Self::KEYS[i],
        })
    }
}

/// A task parameter: `{name, value}`, both required.
struct TaskFields;

impl Object for TaskFields {
    type Item = (Option<String>, Option<f64>);
    const KEYS: &'static [&'static str] = &["name", "value"];
    fn start(&mut self, _: usize) -> Self::Item {
        (None, None)
    }
    fn field<'de, A: MapAccess<'de>>(
        &mut self,
        ctx: &Ctx,
        item: &mut Self::Item,
        i: usize,
        path: &Path<'_>,
        map: &mut A,
    ) -> Result<(), A::Error> {
        match i {
            0 => item.0 = name(ctx, path, map, false)?,
            _ => item.1 = Some(number(ctx, path, map)?),
        }
        Ok(())
    }
    fn finish(&mut self, item: &Self::Item) -> Option<ErrorKind> {
        let field = match item {
            (None, _) => "name",
            (_, None) => "value",
            _ => return None,
        };
        Some(ErrorKind::MissingField { field })
    }
}

/// An array read by `elements` as the value of the current field, at most `limit` long.
fn list<'de, A: MapAccess<'de>, E: Elements<'de>>(
    ctx: &Ctx,
    path: &Path<'_>,
    map: &mut A,
    limit: usize,
    too_many: Counted,
    elements: E,
) -> Result<Vec<E::Item>, A::Error> {
    map.next_value_seed(Read(Array {
        ctx,
        path,
        limit,
        too_many,
        elements,
    }))
}

/// `z`: an array of numbers, or `null`.
struct Context<'c, 'p> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
}

impl<'de> Accept<'de> for Context<'_, '_> {
    type Value = Option<Vec<f64>>;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        "an array"
    }
    fn null<E: de::Error>(self) -> Result<Self::Value, E> {
        Ok(None)
    }
    fn array<A: SeqAccess<'de>>(self, seq: A) -> Result<Self::Value, A::Error> {
        let numbers = Array {
            ctx: self.ctx,
            path: self.path,
            limit: MAX_Z,
            too_many: Counted::ContextValues,
            elements: Numbers {
                ctx: self.ctx,
                weights: false,
            },
        };
        numbers.array(seq).map(Some)
    }
}

/// The document: the policy object.
struct PolicyReader<'c> {
    ctx: &'c Ctx,
}

impl<'de> Accept<'de> for PolicyReader<'_> {
    type Value = Policy;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, &Path::Root)
    }
    fn expected(&self) -> &'static str {
        "an object"
    }
    fn object<A: MapAccess<'de>>(self, map: A) -> Result<Policy, A::Error> {
        const KEYS: &[&str] = &[
            "version",
            "family",
            "observations",
            "action_bounds",
            "z",
            "task",
            "actions",
        ];
        let ctx = self.ctx;
        let root = Path::Root;
        let mut meta = Metadata::default();
        let (mut version, mut observations, mut bounds, mut actions) = (false, false, None, None);
        fields(ctx, &root, KEYS, map, |i, at, map| {
            match KEYS[i] {
                "version" => {
                    let v = scalar(ctx, at, map, Scalars::Index, "a non-negative integer")?;
                    match v {
                        Value::Index(v) if v == u64::from(FORMAT_VERSION) => version = true,
                        Value::Index(v) => {
                            return Err(ctx.fail(at, ErrorKind::UnsupportedVersion { found: v }));
                        }
                        _ => unreachable!("an index was asked for"),
                    }
                }
                "family" => meta.family = name(ctx, at, map, true)?,
                "observations" => {
                    let obs = list(
                        ctx,
                        at,
                        map,
                        MAX_OBS,
                        Counted::Observations,
                        Objects {
                            ctx,
                            object: ObsFields,
                        },
                    )?;
                    for (name, low, high) in obs {
                        meta.obs_names.push(name);
                        meta.obs_low.push(low);
                        meta.obs_high.push(high);
                    }
                    observations = true;
                }
                "action_bounds" => {
                    let b = list(
                        ctx,
                        at,
                        map,
                        MAX_ACTIONS,
                        Counted::Actions,
                        Objects {
                            ctx,
                            object: BoundFields,
                        },
                    )?;
                    bounds = Some(b);
                }
                "z" => meta.z = map.next_value_seed(Read(Context { ctx, path: at }))?,
                "task" => {
                    let task = list(
                        ctx,
                        at,
                        map,
                        MAX_TASK_PARAMS,
                        Counted::TaskParameters,
                        Objects {
                            ctx,
                            object: TaskFields,
                        },
                    )?;
                    meta.task = task
                        .into_iter()
                        .map(|(k, v)| (k.unwrap_or_default(), v.unwrap_or_default()))
                        .collect();
                }
                _ => {
                    let a = list(
                        ctx,
                        at,
                        map,
                        MAX_ACTIONS,
                        Counted::Actions,
                        Exprs { ctx, depth: 1 },
                    )?;
                    actions = Some(a);
                }
            }
            Ok(())
        })?;
        let field = |k: &'static str| Path::Field(&root, k);
        if !version {
            return Err(ctx.fail(&field("version"), ErrorKind::MissingVersion));
        }
        if !observations {
            return Err(ctx.fail(
                &root,
                ErrorKind::MissingField {
                    field: "observations",
                },
            ));
        }
        let Some(actions) = actions else {
            return Err(ctx.fail(&root, ErrorKind::MissingField { field: "actions" }));
        };
        if actions.is_empty() {
            return Err(ctx.fail(&field("actions"), ErrorKind::EmptyPolicy));
        }
        match bounds {
            None => {
                meta.action_low = alloc::vec![-1.0; actions.len()];
                meta.action_high = alloc::vec![1.0; actions.len()];
            }
            Some(b) if b.len() != actions.len() => {
                return Err(ctx.fail(
                    &field("action_bounds"),
                    ErrorKind::LengthMismatch {
                        what: "action_bounds",
                        expected: actions.len(),
                        found: b.len(),
                    },
                ));
            }
            Some(b) => {
                for [low, high] in b {
                    meta.action_low.push(low.unwrap_or_default());
                    meta.action_high.push(high.unwrap_or_default());
                }
            }
        }
        Ok(Policy { meta, actions })
    }
}

/// One expression node at `depth` (the root is 1).
struct ExprReader<'c, 'p> {
    ctx: &'c Ctx,
    path: &'p Path<'p>,
    depth: usize,
}

/// What the `op` of an expression object names.
#[derive(Clone, Copy, PartialEq)]
enum Node {
    Linear,
    Product,
    Quotient,
    Call(Op),
}

impl<'de> Accept<'de> for ExprReader<'_, '_> {
    type Value = Expr;
    fn at(&self) -> (&Ctx, &Path<'_>) {
        (self.ctx, self.path)
    }
    fn expected(&self) -> &'static str {
        "an expression (a number, {\"var\": i} or {\"op\": ...})"
    }
    fn start<E: de::Error>(&self) -> Result<(), E> {
        if self.depth > MAX_DEPTH {
            return Err(self
                .ctx
                .fail(self.path, ErrorKind::TooDeep { limit: MAX_DEPTH }));
        }
        self.ctx.count(&self.ctx.nodes, MAX_NODES, self.path)
    }
    fn number<E: de::Error>(self, v: Num) -> Result<Expr, E> {
        Ok(Expr::Const(v.to_f64()))
    }
    fn object<A: MapAccess<'de>>(self, map: A) -> Result<Expr, A::Error> {
        const KEYS: &[&str] = &["var", "op", "args", "weights", "bias"];
        let (ctx, path) = (self.ctx, self.path);
        let mut var = None;
        let mut node = None;
        let mut args = None;
        let mut weights = None;
        let mut bias = None;
        fields(ctx, path, KEYS, map, |i, at, map| {
            match i {
                0 => match scalar(ctx, at, map, Scalars::Index, "a non-negative integer")? {
                    Value::Index(v) => var = Some(usize::try_from(v).unwrap_or(usize::MAX)),
                    _ => unreachable!("an index was asked for"),
                },
                1 => node = Some(op(ctx, at, map)?),
                2 => {
                    let exprs = Exprs {
                        ctx,
                        depth: self.depth + 1,
                    };
                    args = Some(list(ctx, at, map, usize::MAX, Counted::Nodes, exprs)?);
                }
                3 => {
                    let numbers = Numbers { ctx, weights: true };
                    weights = Some(list(ctx, at, map, usize::MAX, Counted::Nodes, numbers)?);
                }
                _ => bias = Some(number(ctx, at, map)?),
            }
            Ok(())
        })?;
        // Fields that the kind of node does not have, in the order of `KEYS`.
        let present = [
            var.is_some(),
            node.is_some(),
            args.is_some(),
            weights.is_some(),
            bias.is_some(),
        ];
        let unknown = |allowed: &[usize]| -> Result<(), A::Error> {
            match (0..KEYS.len()).find(|i| present[*i] && !allowed.contains(i)) {
                Some(i) => Err(ctx.fail(
                    &Path::Field(path, KEYS[i]),
                    ErrorKind::UnknownField {
                        field: KEYS[i].into(),
                    },
                )),
                None => Ok(()),
            }
        };
        if let Some(v) = var {
            unknown(&[0])?;
            return Ok(Expr::Var(v));
        }
        let Some(node) = node else {
            return Err(self.wrong("an object"));
        };
        let args_path = Path::Field(path, "args");
        let arity = |function: &'static str, expected: usize, args: Vec<Expr>| {
            if args.len() == expected {
                Ok(args)
            } else {
                Err(ctx.fail(
                    &args_path,
                    ErrorKind::WrongArity {
                        function,
                        expected,
                        found: args.len(),
                    },
                ))
            }
        };
        let required = |field: &'static str| ctx.fail(path, ErrorKind::MissingField { field });
        if node == Node::Linear {
            unknown(&[1, 2, 3, 4])?;
            let weights = weights.ok_or_else(|| required("weights"))?;
            let args = args.ok_or_else(|| required("args"))?;
            if args.len() != weights.len() {
                return Err(ctx.fail(
                    &args_path,
                    ErrorKind::LengthMismatch {
                        what: "args",
                        expected: weights.len(),
                        found: args.len(),
                    },
                ));
            }
            return Ok(Expr::Linear {
                terms: weights.into_iter().zip(args).collect(),
                bias: bias.unwrap_or(0.0),
            });
        }
        unknown(&[1, 2])?;
        let args = args.ok_or_else(|| required("args"))?;
        let pair =
            |name: &'static str, args: Vec<Expr>| -> Result<(Box<Expr>, Box<Expr>), A::Error> {
                let [a, b] = <[Expr; 2]>::try_from(arity(name, 2, args)?)
                    .unwrap_or_else(|_| unreachable!("two arguments were checked"));
                Ok((Box::new(a), Box::new(b)))
            };
        Ok(match node {
            Node::Product => pair("product", args).map(|(a, b)| Expr::Product(a, b))?,
            Node::Quotient => pair("quotient", args).map(|(a, b)| Expr::Quotient(a, b))?,
            Node::Call(op) => Expr::Call(op, arity(op.name(), op.arity(), args)?),
            Node::Linear => unreachable!("read above"),
        })
    }
}

/// The `op` of an expression object.
fn op<'de, A: MapAccess<'de>>(ctx: &Ctx, path: &Path<'_>, map: &mut A) -> Result<Node, A::Error> {
    let Value::Str(name) = scalar(ctx, path, map, Scalars::Str, "a string")? else {
        unreachable!("a string was asked for");
    };
    match name.text.as_str() {
        "linear" => Ok(Node::Linear),
        "product" => Ok(Node::Product),
        "quotient" => Ok(Node::Quotient),
        "tanh" => Err(ctx.fail(path, ErrorKind::MisplacedTanh)),
        other => match Op::from_name(other) {
            Some(op) if name.whole => Ok(Node::Call(op)),
            _ => Err(ctx.fail(path, ErrorKind::UnknownFunction { name: name.text })),
        },
    }
}

// ---------------------------------------------------------------------------------------------
// Writing

/// Writes the JSON format: one line per observation, bound, parameter and action, each
/// expression compact on its line (pretty-printing nested expressions would make the size grow
/// with the square of the depth; this way a policy within [`crate::limits::MAX_NODES`] always
/// fits [`MAX_JSON_LEN`]).
pub(crate) fn to_json(p: &Policy) -> String {
    let m = &p.meta;
    let mut out = String::from("{\n");
    let _ = write!(out, "  \"version\": {FORMAT_VERSION}");
    if let Some(family) = &m.family {
        out.push_str(",\n  \"family\": ");
        push_compact(&mut out, &family.as_str());
    }
    let observations = (0..m.obs_names.len()).map(|i| Observation {
        name: &m.obs_names[i],
        low: Bound(m.obs_low.get(i).copied().unwrap_or(f64::NEG_INFINITY)),
        high: Bound(m.obs_high.get(i).copied().unwrap_or(f64::INFINITY)),
    });
    push_list(&mut out, "observations", observations);
    let bounds = (0..p.actions.len()).map(|i| ActionBounds {
        low: m.action_low.get(i).copied().unwrap_or(-1.0),
        high: m.action_high.get(i).copied().unwrap_or(1.0),
    });
    push_list(&mut out, "action_bounds", bounds);
    if let Some(z) = &m.z {
        out.push_str(",\n  \"z\": ");
        push_compact(&mut out, z);
    }
    let task = m.task.iter().map(|(name, value)| TaskParam {
        name,
        value: *value,
    });
    push_list(&mut out, "task", task);
    push_list(&mut out, "actions", p.actions.iter().map(JsonExpr));
    out.push_str("\n}\n");
    out
}

/// `,\n  "key": [\n    item,\n    item\n  ]`
fn push_list<T: Serialize>(out: &mut String, key: &str, items: impl Iterator<Item = T>) {
    let _ = write!(out, ",\n  \"{key}\": [");
    let mut any = false;
    for (k, item) in items.enumerate() {
        out.push_str(if k == 0 { "\n    " } else { ",\n    " });
        push_compact(out, &item);
        any = true;
    }
    out.push_str(if any { "\n  ]" } else { "]" });
}

fn push_compact<T: Serialize + ?Sized>(out: &mut String, value: &T) {
    // Serializing plain data into a String cannot fail (non-finite floats become `null`).
    if let Ok(s) = serde_json::to_string(value) {
        out.push_str(&s);
    }
}

#[derive(Serialize)]
struct Observation<'a> {
    name: &'a str,
    low: Bound,
    high: Bound,
}

#[derive(Serialize)]
struct ActionBounds {
    low: f64,
    high: f64,
}

#[derive(Serialize)]
struct TaskParam<'a> {
    name: &'a str,
    value: f64,
}

/// A bound: infinite ones as the strings `"inf"`, `"-inf"` (JSON has no infinity).
struct Bound(f64);

impl Serialize for Bound {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            f64::INFINITY => s.serialize_str("inf"),
            f64::NEG_INFINITY => s.serialize_str("-inf"),
            v => s.serialize_f64(v),
        }
    }
}

/// An expression node in the JSON shape of the module documentation.
struct JsonExpr<'a>(&'a Expr);

impl Serialize for JsonExpr<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Expr::Const(c) => s.serialize_f64(*c),
            Expr::Var(i) => {
                let mut m = s.serialize_map(Some(1))?;
                m.serialize_entry("var", i)?;
                m.end()
            }
            Expr::Linear { terms, bias } => {
                let mut m = s.serialize_map(Some(4))?;
                m.serialize_entry("op", "linear")?;
                m.serialize_entry("weights", &Weights(terms))?;
                m.serialize_entry("args", &Args(terms.iter().map(|(_, e)| e)))?;
                m.serialize_entry("bias", bias)?;
                m.end()
            }
            Expr::Call(op, args) => {
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("op", op.name())?;
                m.serialize_entry("args", &Args(args.iter()))?;
                m.end()
            }
            Expr::Product(a, b) | Expr::Quotient(a, b) => {
                let name = if matches!(self.0, Expr::Product(..)) {
                    "product"
                } else {
                    "quotient"
                };
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("op", name)?;
                m.serialize_entry("args", &Args([&**a, &**b].into_iter()))?;
                m.end()
            }
        }
    }
}

struct Weights<'a>(&'a [(f64, Expr)]);

impl Serialize for Weights<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for (w, _) in self.0 {
            seq.serialize_element(w)?;
        }
        seq.end()
    }
}

/// Serializes an iterator of sub-expressions as an array (cloned, since `serialize` takes
/// `&self`).
struct Args<I>(I);

impl<'a, I: Iterator<Item = &'a Expr> + Clone> Serialize for Args<I> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(None)?;
        for e in self.0.clone() {
            seq.serialize_element(&JsonExpr(e))?;
        }
        seq.end()
    }
}
