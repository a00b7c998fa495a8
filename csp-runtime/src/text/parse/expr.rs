//! Formulas: recursive descent over the grammar's precedence levels into canonical trees,
//! with the depth and work limits.

use super::number::number;
use super::{Fail, Failure, expect_char, expected, fail};
use crate::canon::LinearBuilder;
use crate::error::{Counted, ErrorKind};
use crate::expr::Expr;
use crate::limits::{MAX_DEPTH, MAX_NODES};
use crate::ops::Op;
use crate::text::lex::{ident, numbered_index, ws};
use alloc::boxed::Box;
use alloc::vec::Vec;

/// Most terms copied while scaling and merging linear combinations of one formula: keeps
/// adversarial inputs like `(x0 + ... + x9999)*0.5*2*0.5*2...` linear-time.
const MAX_WORK: usize = 1 << 24;

/// An expression being built, with its depth: exact for what the printer writes, an upper
/// bound when folding collapses a written node (`1*(x0)`), so computing it never needs a walk.
///
/// A node is 64 bytes, and each level of the grammar that takes one out of a callee's
/// `Result` and puts it into its own copies it, reading back right away what was just
/// written field by field (a stall on store forwarding); so a level that adds nothing to a
/// node returns the callee's `Result` as it is (`unary` without a sign, `sum` of one term).
pub(super) struct Node {
    e: Expr,
    /// `None`: the node is `e`. `Some(w)`: it is `w*e`, the one-term combination
    /// `Expr::Linear { terms: vec![(w, e)], bias: 0.0 }` that [`Expr::times`] makes of a
    /// constant `w` (not 0 or 1) and an `e` that is neither a constant nor a combination, not
    /// yet allocated: most such products (`0.5*x3`, `1.2*sin(...)`) are terms of a sum, whose
    /// builder would only copy the term out of the combination and free it. Anything else
    /// takes [`Node::into_expr`].
    weight: Option<f64>,
    depth: usize,
}

impl Node {
    pub(super) fn new(e: Expr, depth: usize) -> Self {
        Node {
            e,
            weight: None,
            depth,
        }
    }

    pub(super) fn leaf(e: Expr) -> Self {
        Node::new(e, 1)
    }

    /// Whether the node is a weight not yet applied (see [`Node::weight`]).
    pub(super) fn is_scaled(&self) -> bool {
        self.weight.is_some()
    }

    pub(super) fn is_linear(&self) -> bool {
        self.is_scaled() || matches!(self.e, Expr::Linear { .. })
    }

    pub(super) fn is_const(&self) -> bool {
        self.constant().is_some()
    }

    /// The value of a constant node.
    pub(super) fn constant(&self) -> Option<f64> {
        match self.e {
            Expr::Const(c) if !self.is_scaled() => Some(c),
            _ => None,
        }
    }

    /// The number of terms if the node is a linear combination, or 0.
    pub(super) fn term_count(&self) -> usize {
        match &self.e {
            _ if self.is_scaled() => 1,
            Expr::Linear { terms, .. } => terms.len(),
            _ => 0,
        }
    }

    /// The expression, with a pending weight applied.
    pub(super) fn into_expr(self) -> Expr {
        match self.weight {
            Some(w) => Expr::Linear {
                terms: alloc::vec![(w, self.e)],
                bias: 0.0,
            },
            None => self.e,
        }
    }

    /// Adds the node (or its negation) to a sum.
    pub(super) fn add_to(self, sum: &mut LinearBuilder, negative: bool) {
        match self.weight {
            Some(w) => sum.add_term(w, self.e, negative),
            None => sum.add(self.e, negative),
        }
    }
}

/// `a * b` as [`Expr::times`] builds it, with a one-term result left as a pending weight
/// (see [`Node::weight`]); the depth is left to the caller. The weight is taken straight from
/// the nodes, not by way of `Expr::times`, so the common `0.5*x3` moves `x3` once.
fn times(a: Node, b: Node) -> Node {
    let (w, e) = match (a.constant(), b.constant()) {
        (Some(w), None) if !b.is_scaled() && b.e.scales_into_one_term(w) => (w, b.e),
        (None, Some(w)) if !a.is_scaled() && a.e.scales_into_one_term(w) => (w, a.e),
        _ => return Node::new(Expr::times(a.into_expr(), b.into_expr()), 0),
    };
    Node {
        e,
        weight: Some(w),
        depth: 0,
    }
}

/// The recursive-descent expression parser of one formula.
pub(super) struct ExprParser<'a> {
    /// The unparsed rest of the line. Each function below parses from here and leaves it after
    /// what it read: a cursor rather than a rest returned with every node, which keeps the
    /// results that move up through the levels of the grammar small (see [`Node`]).
    pub(super) rest: &'a str,
    pub(super) obs_dim: usize,
    /// Current nesting of parentheses and calls.
    pub(super) nest: usize,
    /// Terms copied so far (see [`MAX_WORK`]).
    pub(super) work: usize,
    /// How many more variables and calls the formula may write: the policy's nodes left under
    /// [`MAX_NODES`]. Every written variable and call is a node of the tree unless folding drops
    /// it (`0*x0`), so this refuses a formula past the limit while it is read, before a sum of
    /// a million terms or a call of a million arguments is built (the memory ceiling of
    /// [`crate::limits::MAX_PARSE_MEMORY`]).
    pub(super) written: usize,
    /// The first semantic error of the formula (an unknown name, a variable beyond the
    /// observation size, a call with the wrong arity), kept while parsing goes on: a syntax
    /// error anywhere in the formula is the more useful report, because fixing the name first
    /// would only reveal it (see [`ExprParser::finish`]).
    pub(super) deferred: Option<Fail<'a>>,
}

impl<'a> ExprParser<'a> {
    /// Records a semantic error at `at` (the first one wins) and returns the operand that stands
    /// in for the bad one, so that parsing can check the rest of the formula's syntax. The
    /// stand-in is a variable, never a constant: it folds into nothing, so it cannot cause an
    /// error of its own.
    pub(super) fn defer(&mut self, at: &'a str, kind: ErrorKind) -> Node {
        if self.deferred.is_none() {
            self.deferred = Some(Fail(Box::new(Failure { at, kind })));
        }
        Node::leaf(Expr::Var(0))
    }

    /// The outcome of a formula parsed up to `result`: a syntax error (a token or number that
    /// does not parse) is reported first; otherwise the first semantic error, which comes
    /// before anything else that stopped the parser (a limit, a constant that overflows).
    pub(super) fn finish<T>(&mut self, result: Result<T, Fail<'a>>) -> Result<T, Fail<'a>> {
        match (result, self.deferred.take()) {
            (Err(f), _)
                if matches!(
                    f.0.kind,
                    ErrorKind::Expected { .. } | ErrorKind::InvalidNumber { .. }
                ) =>
            {
                Err(f)
            }
            (_, Some(d)) => Err(d),
            (result, None) => result,
        }
    }

    /// `EXPR = TERM { ("+" | "-") TERM }`
    pub(super) fn sum(&mut self) -> Result<Node, Fail<'a>> {
        let start = ws(self.rest);
        self.rest = start;
        let first = self.term();
        let t = ws(self.rest);
        if first.is_err() || !matches!(t.as_bytes().first(), Some(b'+' | b'-')) {
            // A single term is the sum, returned as it is (see [`Node`]).
            return first;
        }
        let first = first?;
        self.charge(&first, t)?;
        let mut deepest = term_depth(&first);
        let mut builder = LinearBuilder::new();
        first.add_to(&mut builder, false);
        loop {
            let t = ws(self.rest);
            let negative = match t.as_bytes().first() {
                Some(b'+') => false,
                Some(b'-') => true,
                _ => break,
            };
            self.rest = &t[1..];
            let next = self.term()?;
            self.charge(&next, t)?;
            deepest = deepest.max(term_depth(&next));
            next.add_to(&mut builder, negative);
        }
        let n = Node::new(builder.finish(), 0);
        check_finite_constant(&n.e, start)?;
        check_finite_weights(&n, start)?;
        let depth = match n.e {
            Expr::Const(_) => 1,
            Expr::Linear { .. } => deepest + 1,
            _ => deepest,
        };
        check_depth(depth, start)?;
        Ok(Node { depth, ..n })
    }

    /// `TERM = UNARY { ("*" | "/") UNARY }`
    pub(super) fn term(&mut self) -> Result<Node, Fail<'a>> {
        let mut acc = self.unary()?;
        loop {
            let t = ws(self.rest);
            let divide = match t.as_bytes().first() {
                Some(b'*') => false,
                Some(b'/') => true,
                _ => break,
            };
            self.rest = &t[1..];
            let rhs = self.unary()?;
            self.charge(&acc, t)?;
            self.charge(&rhs, t)?;
            // Which operand a constant scales, if one does: decided before the move.
            let acc_const = acc.is_const();
            let (da, la) = (acc.depth, acc.is_linear());
            let (db, lb) = (rhs.depth, rhs.is_linear());
            let product = if divide {
                Node::new(Expr::over(acc.into_expr(), rhs.into_expr()), 0)
            } else {
                times(acc, rhs)
            };
            check_finite_constant(&product.e, t)?;
            check_finite_weights(&product, t)?;
            let depth = match product.e {
                // `w*e`: the operand `e` (not a combination) wrapped in a combination.
                _ if product.is_scaled() => 1 + if acc_const { db } else { da },
                Expr::Const(_) => 1,
                Expr::Product(..) | Expr::Quotient(..) => 1 + da.max(db),
                _ => {
                    // A constant scaled the other operand: a linear combination keeps its
                    // shape, anything else is wrapped in one.
                    let (d, linear) = if acc_const { (db, lb) } else { (da, la) };
                    if product.is_linear() && !linear {
                        d + 1
                    } else {
                        d
                    }
                }
            };
            check_depth(depth, t)?;
            acc = Node { depth, ..product };
        }
        Ok(acc)
    }

    /// `UNARY = { "-" } PRIMARY`, as a loop: an even number of signs cancels exactly.
    pub(super) fn unary(&mut self) -> Result<Node, Fail<'a>> {
        let start = ws(self.rest);
        let mut s = start;
        let mut negative = false;
        while let Some(rest) = s.strip_prefix('-') {
            negative = !negative;
            s = ws(rest);
        }
        self.rest = s;
        let n = self.primary();
        if !negative {
            // Returned as it is, not taken out and put back: see [`Node`].
            return n;
        }
        let n = n?;
        self.charge(&n, start)?;
        let (d, linear) = (n.depth, n.is_linear());
        let e = n.into_expr().negated();
        let depth = match e {
            Expr::Const(_) => 1,
            Expr::Linear { .. } if !linear => d + 1,
            _ => d,
        };
        check_depth(depth, start)?;
        Ok(Node::new(e, depth))
    }

    /// `PRIMARY = NUMBER | "x" DIGITS | FUNC "(" EXPR { "," EXPR } ")" | "(" EXPR ")"`, from
    /// the cursor, where [`ExprParser::unary`] left it after the blanks.
    pub(super) fn primary(&mut self) -> Result<Node, Fail<'a>> {
        let s = self.rest;
        let Some(&first) = s.as_bytes().first() else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        if first == b'(' {
            self.enter(s)?;
            self.rest = &s[1..];
            let n = self.sum()?;
            self.rest = expect_char(self.rest, b')', "`)`")?;
            self.nest -= 1;
            return Ok(n);
        }
        if first.is_ascii_digit() || first == b'.' {
            let (rest, v) = number(s)?;
            self.rest = rest;
            return Ok(Node::leaf(Expr::Const(v)));
        }
        let Some((rest, word)) = ident(s) else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        let after = ws(rest);
        if let Some(args_start) = after.strip_prefix('(') {
            self.rest = args_start;
            return self.call(s, word, after);
        }
        if word == "tanh" || Op::from_name(word).is_some() {
            return expected(after, "`(` after the function name");
        }
        self.rest = rest;
        let index = match numbered_index(word, b'x') {
            Some(Some(index)) if index < self.obs_dim => {
                self.write(s)?;
                return Ok(Node::leaf(Expr::Var(index)));
            }
            Some(Some(index)) => ErrorKind::VariableOutOfRange {
                index,
                obs_dim: self.obs_dim,
            },
            _ => ErrorKind::UnknownVariable { name: word.into() },
        };
        Ok(self.defer(s, index))
    }

    /// `FUNC "(" EXPR { "," EXPR } ")"`; `s` is at the name, `paren` at `(`, the cursor after
    /// it.
    pub(super) fn call(
        &mut self,
        s: &'a str,
        word: &str,
        paren: &'a str,
    ) -> Result<Node, Fail<'a>> {
        let op = match Op::from_name(word) {
            Some(op) => Some(op),
            None if word == "tanh" => {
                self.defer(s, ErrorKind::MisplacedTanh);
                None
            }
            None => {
                self.defer(s, ErrorKind::UnknownFunction { name: word.into() });
                None
            }
        };
        self.write(s)?;
        self.enter(paren)?;
        // Arguments past the operator's arity are parsed for their syntax and counted, not kept.
        let arity = op.map_or(0, Op::arity);
        let mut args = Vec::with_capacity(arity);
        let mut found = 0;
        let mut deepest = 0;
        loop {
            let arg = self.sum()?;
            deepest = deepest.max(arg.depth);
            found += 1;
            if args.len() < arity {
                args.push(arg.into_expr());
            }
            let after = ws(self.rest);
            if let Some(a) = after.strip_prefix(',') {
                self.rest = a;
            } else if let Some(a) = after.strip_prefix(')') {
                self.rest = a;
                break;
            } else {
                return expected(after, "`,` or `)`");
            }
        }
        self.nest -= 1;
        let Some(op) = op else {
            // Already deferred: the arguments were parsed for their syntax only.
            return Ok(Node::leaf(Expr::Var(0)));
        };
        if found != op.arity() {
            let kind = ErrorKind::WrongArity {
                function: op.name(),
                expected: op.arity(),
                found,
            };
            return Ok(self.defer(s, kind));
        }
        check_depth(deepest + 1, s)?;
        Ok(Node::new(Expr::call(op, args), deepest + 1))
    }

    /// Counts one written variable or call, at `at`, against [`ExprParser::written`].
    pub(super) fn write(&mut self, at: &'a str) -> Result<(), Fail<'a>> {
        if self.written == 0 {
            return fail(
                at,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            );
        }
        self.written -= 1;
        Ok(())
    }

    /// One level deeper into parentheses or a call.
    pub(super) fn enter(&mut self, at: &'a str) -> Result<(), Fail<'a>> {
        self.nest += 1;
        if self.nest > MAX_DEPTH {
            return fail(at, ErrorKind::TooDeep { limit: MAX_DEPTH });
        }
        Ok(())
    }

    /// Counts the terms a scale or merge of `n` will copy.
    pub(super) fn charge(&mut self, n: &Node, at: &'a str) -> Result<(), Fail<'a>> {
        self.work += n.term_count();
        if self.work > MAX_WORK {
            return fail(
                at,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            );
        }
        Ok(())
    }
}

/// The depth a summand contributes to the sum it is added to: a linear combination is merged
/// (its terms become the sum's), a constant goes to the bias.
fn term_depth(n: &Node) -> usize {
    if n.is_const() {
        0
    } else if n.is_linear() {
        n.depth - 1
    } else {
        n.depth
    }
}

fn check_depth(depth: usize, at: &str) -> Result<(), Fail<'_>> {
    if depth > MAX_DEPTH {
        return fail(at, ErrorKind::TooDeep { limit: MAX_DEPTH });
    }
    Ok(())
}

/// Folding `1e300*1e300` or `1e308 + 1e308` overflows.
fn check_finite_constant<'a>(e: &Expr, at: &'a str) -> Result<(), Fail<'a>> {
    if let Expr::Const(c) = e
        && !c.is_finite()
    {
        return fail(
            at,
            ErrorKind::NotFinite {
                what: "the folded constant",
            },
        );
    }
    Ok(())
}

/// Scaling by a constant can overflow a weight or bias (`1e300*(1e300*x0 + 1)`).
fn check_finite_weights<'a>(n: &Node, at: &'a str) -> Result<(), Fail<'a>> {
    let finite = match &n.e {
        _ if n.is_scaled() => n.weight.is_some_and(f64::is_finite),
        Expr::Linear { terms, bias } => {
            bias.is_finite() && terms.iter().all(|(w, _)| w.is_finite())
        }
        _ => true,
    };
    if !finite {
        return fail(
            at,
            ErrorKind::NotFinite {
                what: "a weight after folding constants",
            },
        );
    }
    Ok(())
}
