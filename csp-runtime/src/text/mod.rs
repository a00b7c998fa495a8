//! The human-writable text format of a policy.
//!
//! A policy is a sequence of lines: the format version first, then metadata, then one formula
//! per action dimension. `#` starts a comment that runs to the end of the line; blank lines are
//! ignored; spaces and tabs may separate any two tokens; `\r\n` line ends are accepted.
//!
//! ```text
//! # cart-pole, exported for one task
//! version: 1
//! family: cartpole-fl-ood
//! obs x0: cart_position in [-4.8, 4.8]
//! obs x1: cart_velocity in [-inf, inf]
//! obs x2: pole_angle in [-0.418, 0.418]
//! obs x3: pole_velocity
//! action a0: in [-1, 1]
//! z: [0.12, -0.5, 0.03, 0.9, -1.1]
//! task pole_length: 0.5
//! a0 = tanh(0.83*x2 + 1.2*sin(0.4*x3 - 0.1))
//! ```
//!
//! # Statements
//!
//! | line | meaning | default when absent |
//! |---|---|---|
//! | `version: 1` | format version; must be the first statement | required |
//! | `family: NAME` | task family | none |
//! | `obs xI: [NAME] [in [LO, HI]]` | observation `xI`: display name and bounds; one line per observation, in order `x0`, `x1`, ... | name `xI`, bounds `[-inf, inf]` |
//! | `action aI: in [LO, HI]` | bounds of action `aI`, in order, finite with `LO < HI` | `[-1, 1]` |
//! | `z: [V, V, ...]` | the task context the policy was generated from | none |
//! | `task NAME: V` | a task parameter (e.g. `pole_length`) | none |
//! | `aI = tanh(EXPR)` | the formula of action `aI`, in order `a0`, `a1`, ... | at least one required |
//!
//! Metadata lines come before the first formula. The number of `obs` lines is the observation
//! size: a formula may only use `x0` .. `x{n-1}`. Bounds may be `inf`, `-inf`; everything else
//! must be finite. Names are `[A-Za-z_][A-Za-z0-9_.-]*` (a family may also start with a digit),
//! at most [`crate::limits::MAX_NAME_LEN`] bytes, and not `in`.
//!
//! # Formulas
//!
//! The right-hand side is always `tanh(EXPR)`: `tanh` is the output transform (the action is
//! `low + (tanh(EXPR) + 1) / 2 * (high - low)`), not an operator, and may appear nowhere else.
//!
//! ```text
//! EXPR    = TERM { ("+" | "-") TERM }
//! TERM    = UNARY { ("*" | "/") UNARY }
//! UNARY   = { "-" } PRIMARY
//! PRIMARY = NUMBER | "x" DIGITS | FUNC "(" EXPR { "," EXPR } ")" | "(" EXPR ")"
//! NUMBER  = DIGITS [ "." DIGITS ] [ ("e" | "E") [ "+" | "-" ] DIGITS ]
//! FUNC    = "mul" | "div" | "exp" | "log" | "sin" | "cos" | "cond" | "id"
//! ```
//!
//! Operators bind as usual (`*` and `/` before `+` and `-`, all left-associative, unary minus
//! tightest). What each piece means:
//!
//! - `mul(a, b)`, `div(a, b)`, `exp(a)`, `log(a)`, `sin(a)`, `cos(a)`, `cond(a, b, c)`, `id(a)`
//!   are the *regularized* operators of [`crate::ops`], clamps included ([`crate::Expr::Call`]).
//! - `a * b` and `a / b` between two non-constant operands are the *exact* product and quotient
//!   ([`crate::Expr::Product`], [`crate::Expr::Quotient`]), which the exporter writes where it has
//!   proved that no clamp binds.
//! - A number times an expression, and sums, are the linear combination of the network
//!   ([`crate::Expr::Linear`]); `e / 2` stays an exact quotient.
//!
//! Constant arithmetic is folded while parsing (`2*3` is `6`), nested linear combinations are
//! merged, and written-out sums keep the order of their non-constant terms, their constants
//! summed into the bias that the evaluators add first (`x0 + x1 + 1` is `(1 + x0) + x1`): the
//! parser builds the canonical form of [`crate::canon`]. The printer writes every canonical tree so that it parses back to the same
//! tree, with numbers in the shortest form that reads back to the same `f64` (an exponent below
//! 1e-5 and from 1e16 on).
//!
//! # Errors and limits
//!
//! Every error is a [`crate::ParseError`] with a 1-based line and column and a typed
//! [`crate::ErrorKind`]; one about what is missing at the end (the version, a formula) points
//! just after the last character of the last line. The limits of [`crate::limits`] apply:
//! input length, nesting depth (parentheses and calls, and the depth of the tree built), number
//! of actions, observations and nodes, the nodes counted as the variables and calls a formula
//! writes while it is read (so that nothing past the limit is built).

mod lex;
mod parse;
mod print;

pub(crate) use parse::parse_policy;
pub(crate) use print::write_policy;
pub use print::{
    INFIX, Precedence, PrecedenceTable, format_number, is_scientific, operand, precedence,
    shortest, write_expr, writes_bias,
};
