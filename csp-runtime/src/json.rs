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
//! Reading goes through [`serde_json::Value`] and a hand-written converter that tracks the JSON
//! path, so an error says where it is (`actions[2].args[0]`) and what was expected there; unknown
//! fields are errors (a typo must not silently drop data). The semantic checks (variables in
//! range, finite constants, names, bounds, limits) are [`crate::Policy::validate`]'s, which
//! reports the same paths. Writing goes through serde's `Serialize`, with `f64`s printed by
//! serde_json in their shortest round-trip form (the `float_roundtrip` feature makes reading
//! them back exact); each list item and each action's expression is on one compact line.

use crate::error::{Counted, ErrorKind, PolicyError};
use crate::expr::Expr;
use crate::limits::{MAX_ACTIONS, MAX_DEPTH, MAX_JSON_LEN};
use crate::ops::Op;
use crate::policy::{FORMAT_VERSION, Metadata, Policy};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt::Write;
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::{Map, Value};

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
    let value: Value = serde_json::from_slice(text).map_err(|e| {
        PolicyError::new(
            ErrorKind::JsonSyntax {
                line: e.line(),
                column: e.column(),
                message: e.to_string(),
            },
            "",
        )
    })?;
    let policy = decode_policy(&value)?;
    policy.validate()?;
    Ok(policy)
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

fn wrong_type(path: &Path<'_>, expected: &'static str, v: &Value) -> PolicyError {
    path.err(ErrorKind::WrongType {
        expected,
        found: type_name(v),
    })
}

fn object<'v>(
    v: &'v Value,
    path: &Path<'_>,
    allowed: &[&str],
) -> Result<&'v Map<String, Value>, PolicyError> {
    let Value::Object(map) = v else {
        return Err(wrong_type(path, "an object", v));
    };
    if let Some(k) = map.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(Path::Field(path, k).err(ErrorKind::UnknownField { field: k.clone() }));
    }
    Ok(map)
}

fn required<'v>(
    map: &'v Map<String, Value>,
    field: &'static str,
    path: &Path<'_>,
) -> Result<&'v Value, PolicyError> {
    map.get(field)
        .ok_or_else(|| path.err(ErrorKind::MissingField { field }))
}

fn array<'v>(v: &'v Value, path: &Path<'_>) -> Result<&'v [Value], PolicyError> {
    match v {
        Value::Array(a) => Ok(a),
        _ => Err(wrong_type(path, "an array", v)),
    }
}

fn number(v: &Value, path: &Path<'_>) -> Result<f64, PolicyError> {
    v.as_f64().ok_or_else(|| wrong_type(path, "a number", v))
}

/// A bound: a number, or the string `"inf"` / `"-inf"`.
fn bound(v: &Value, path: &Path<'_>) -> Result<f64, PolicyError> {
    match v {
        Value::String(s) if s == "inf" => Ok(f64::INFINITY),
        Value::String(s) if s == "-inf" => Ok(f64::NEG_INFINITY),
        _ => v
            .as_f64()
            .ok_or_else(|| wrong_type(path, "a number, \"inf\" or \"-inf\"", v)),
    }
}

fn string(v: &Value, path: &Path<'_>) -> Result<String, PolicyError> {
    match v {
        Value::String(s) => Ok(s.clone()),
        _ => Err(wrong_type(path, "a string", v)),
    }
}

fn decode_policy(v: &Value) -> Result<Policy, PolicyError> {
    let root = Path::Root;
    let map = object(
        v,
        &root,
        &[
            "version",
            "family",
            "observations",
            "action_bounds",
            "z",
            "task",
            "actions",
        ],
    )?;
    let version_path = Path::Field(&root, "version");
    let version = map
        .get("version")
        .ok_or_else(|| version_path.err(ErrorKind::MissingVersion))?;
    match version.as_u64() {
        Some(v) if v == u64::from(FORMAT_VERSION) => {}
        Some(v) => return Err(version_path.err(ErrorKind::UnsupportedVersion { found: v })),
        None => return Err(wrong_type(&version_path, "a non-negative integer", version)),
    }

    let mut meta = Metadata::default();
    match map.get("family") {
        None | Some(Value::Null) => {}
        Some(f) => meta.family = Some(string(f, &Path::Field(&root, "family"))?),
    }

    let obs_path = Path::Field(&root, "observations");
    for (i, o) in array(required(map, "observations", &root)?, &obs_path)?
        .iter()
        .enumerate()
    {
        let p = Path::Index(&obs_path, i);
        let o = object(o, &p, &["name", "low", "high"])?;
        let field = |k: &'static str| o.get(k).map(|v| (v, Path::Field(&p, k)));
        meta.obs_names.push(match field("name") {
            Some((v, fp)) => string(v, &fp)?,
            None => format!("x{i}"),
        });
        meta.obs_low.push(match field("low") {
            Some((v, fp)) => bound(v, &fp)?,
            None => f64::NEG_INFINITY,
        });
        meta.obs_high.push(match field("high") {
            Some((v, fp)) => bound(v, &fp)?,
            None => f64::INFINITY,
        });
    }

    let actions_path = Path::Field(&root, "actions");
    let actions_json = array(required(map, "actions", &root)?, &actions_path)?;
    if actions_json.is_empty() {
        return Err(actions_path.err(ErrorKind::EmptyPolicy));
    }
    if actions_json.len() > MAX_ACTIONS {
        return Err(actions_path.err(ErrorKind::TooMany {
            what: Counted::Actions,
            limit: MAX_ACTIONS,
        }));
    }
    let mut actions = Vec::with_capacity(actions_json.len());
    for (i, a) in actions_json.iter().enumerate() {
        actions.push(decode_expr(a, &Path::Index(&actions_path, i), 1)?);
    }

    match map.get("action_bounds") {
        None => {
            meta.action_low = alloc::vec![-1.0; actions.len()];
            meta.action_high = alloc::vec![1.0; actions.len()];
        }
        Some(b) => {
            let bp = Path::Field(&root, "action_bounds");
            let b = array(b, &bp)?;
            if b.len() != actions.len() {
                return Err(bp.err(ErrorKind::LengthMismatch {
                    what: "action_bounds",
                    expected: actions.len(),
                    found: b.len(),
                }));
            }
            for (i, lh) in b.iter().enumerate() {
                let p = Path::Index(&bp, i);
                let lh = object(lh, &p, &["low", "high"])?;
                meta.action_low
                    .push(number(required(lh, "low", &p)?, &Path::Field(&p, "low"))?);
                meta.action_high
                    .push(number(required(lh, "high", &p)?, &Path::Field(&p, "high"))?);
            }
        }
    }

    match map.get("z") {
        None | Some(Value::Null) => {}
        Some(z) => {
            let zp = Path::Field(&root, "z");
            let values = array(z, &zp)?
                .iter()
                .enumerate()
                .map(|(i, v)| number(v, &Path::Index(&zp, i)))
                .collect::<Result<Vec<_>, _>>()?;
            meta.z = Some(values);
        }
    }

    if let Some(t) = map.get("task") {
        let tp = Path::Field(&root, "task");
        for (i, kv) in array(t, &tp)?.iter().enumerate() {
            let p = Path::Index(&tp, i);
            let kv = object(kv, &p, &["name", "value"])?;
            let name = string(required(kv, "name", &p)?, &Path::Field(&p, "name"))?;
            let value = number(required(kv, "value", &p)?, &Path::Field(&p, "value"))?;
            meta.task.push((name, value));
        }
    }

    Ok(Policy { meta, actions })
}

/// One expression node at `depth` (the root is 1).
fn decode_expr(v: &Value, path: &Path<'_>, depth: usize) -> Result<Expr, PolicyError> {
    const EXPECTED: &str = "an expression (a number, {\"var\": i} or {\"op\": ...})";
    if depth > MAX_DEPTH {
        return Err(path.err(ErrorKind::TooDeep { limit: MAX_DEPTH }));
    }
    let map = match v {
        Value::Number(_) => return number(v, path).map(Expr::Const),
        Value::Object(map) => map,
        _ => return Err(wrong_type(path, EXPECTED, v)),
    };
    if let Some(index) = map.get("var") {
        object(v, path, &["var"])?;
        let ip = Path::Field(path, "var");
        let i = index
            .as_u64()
            .ok_or_else(|| wrong_type(&ip, "a non-negative integer", index))?;
        return Ok(Expr::Var(usize::try_from(i).unwrap_or(usize::MAX)));
    }
    let Some(op_value) = map.get("op") else {
        return Err(wrong_type(path, EXPECTED, v));
    };
    let op_path = Path::Field(path, "op");
    let op = string(op_value, &op_path)?;
    let args_path = Path::Field(path, "args");
    let decode_args = |map: &Map<String, Value>| -> Result<Vec<Expr>, PolicyError> {
        array(required(map, "args", path)?, &args_path)?
            .iter()
            .enumerate()
            .map(|(k, a)| decode_expr(a, &Path::Index(&args_path, k), depth + 1))
            .collect()
    };
    let exact_pair = |map: &Map<String, Value>, name: &'static str| {
        object(v, path, &["op", "args"])?;
        let args = decode_args(map)?;
        match <[Expr; 2]>::try_from(args) {
            Ok([a, b]) => Ok((Box::new(a), Box::new(b))),
            Err(args) => Err(args_path.err(ErrorKind::WrongArity {
                function: name,
                expected: 2,
                found: args.len(),
            })),
        }
    };
    match op.as_str() {
        "linear" => {
            object(v, path, &["op", "weights", "args", "bias"])?;
            let wp = Path::Field(path, "weights");
            let weights = array(required(map, "weights", path)?, &wp)?
                .iter()
                .enumerate()
                .map(|(k, w)| number(w, &Path::Index(&wp, k)))
                .collect::<Result<Vec<_>, _>>()?;
            let args = decode_args(map)?;
            if args.len() != weights.len() {
                return Err(args_path.err(ErrorKind::LengthMismatch {
                    what: "args",
                    expected: weights.len(),
                    found: args.len(),
                }));
            }
            let bias = match map.get("bias") {
                Some(b) => number(b, &Path::Field(path, "bias"))?,
                None => 0.0,
            };
            Ok(Expr::Linear {
                terms: weights.into_iter().zip(args).collect(),
                bias,
            })
        }
        "product" => exact_pair(map, "product").map(|(a, b)| Expr::Product(a, b)),
        "quotient" => exact_pair(map, "quotient").map(|(a, b)| Expr::Quotient(a, b)),
        "tanh" => Err(op_path.err(ErrorKind::MisplacedTanh)),
        name => {
            let op = Op::from_name(name)
                .ok_or_else(|| op_path.err(ErrorKind::UnknownFunction { name: name.into() }))?;
            object(v, path, &["op", "args"])?;
            let args = decode_args(map)?;
            if args.len() != op.arity() {
                return Err(args_path.err(ErrorKind::WrongArity {
                    function: op.name(),
                    expected: op.arity(),
                    found: args.len(),
                }));
            }
            Ok(Expr::Call(op, args))
        }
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
