//! The operator set of the symbolic network: the single definition of its semantics.
//!
//! Training (csp-train's candle twins of these functions), export (csp-export's interval
//! arithmetic and printers) and deployment (this crate's evaluators) all use, or are tested
//! against, the functions and constants in this module. The operators are the *regularized*
//! ones of the CSP paper (appendix B.1): clamps bound what `mul` and `exp` compute and keep
//! `log` and `div` off their poles, and the penalty terms below push training away from the
//! region where a clamp binds.
//!
//! | op | arity | forward | penalty | finite arguments give | a NaN argument gives |
//! |---|---|---|---|---|---|
//! | mul | 2 | clamp(a,-100,100) * clamp(b,-100,100) | sum of max(x-100,0) + max(-100-x,0) | a value in [-1e4, 1e4] | NaN |
//! | div | 2 | 0 if b < 0.01 else a/b | max(0.01 - b, 0) | a finite value unless a/b overflows: `\|a\| > 0.01 * MAX` can (`div(1e307, 0.01)` is inf in `f64`) | NaN, except a NaN `a` with `b < 0.01`: 0 (the guard does not read `a`) |
//! | sin | 1 | sin(x) | 0 | a value in [-1, 1] | NaN |
//! | cos | 1 | cos(x) | 0 | a value in [-1, 1] | NaN |
//! | exp | 1 | exp(clamp(x,-10,4)) | max(x-4,0) + max(-10-x,0) | a value in [e^-10, e^4] | NaN |
//! | log | 1 | ln(max(x,0.001)) | max(0.001-x,0) | a value in [ln 0.001, ln MAX] | NaN |
//! | id  | 1 | x | 0 | x | NaN |
//! | cond| 3 | sigmoid(a)*b + (1-sigmoid(a))*c | 0 | a finite value when `\|b\|, \|c\| <= MAX / 2` (at most `max(\|b\|, \|c\|)`, to rounding) | NaN |
//!
//! (`MAX` is the evaluation type's largest finite value, `f64::MAX` or `f32::MAX`.) Clamps are
//! written so that NaN stays NaN (`f64::clamp` would too, but `max`/`min` would silently
//! replace it), and `div` compares `b < 0.01`, false for NaN, so a NaN denominator gives NaN.
//! A NaN observation therefore gives a NaN action unless the formula reads it only through
//! `div` numerators whose guard is binding. Infinite arguments: the clamps of `mul` and `exp`
//! bound them (`mul(inf, 1)` is 100), `sin` and `cos` of an infinity are NaN, `cond` gives an
//! infinite `b` or `c` itself (both weights are positive, see [`cond`]).
//!
//! What lies outside this table can overflow for huge finite values: a linear combination, an
//! exact product or quotient, the `div` of the table, and anything computed from an overflowed
//! value (`sin(inf)` is NaN, so `tanh(sin(div(1e307, 0.01)))` is NaN).

// The operators' arithmetic lives in csp-kernels (no allocation, so that generated controllers
// can link it alone); this module re-exports it beside the table of everything else known
// about each operator.
pub use csp_kernels::{
    DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP, Real, clamp, cond, cond_lanes, cos,
    div, exp, exp_lanes, log, mul, sigmoid, sin,
};

/// One operator of the symbolic network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Op {
    Mul,
    Div,
    Sin,
    Cos,
    Exp,
    Log,
    /// Identity: only in the optional plain (non-dense) structure.
    Id,
    Cond,
}

/// How an operator relates to the plain math function of its name; what printers and
/// statistics need to know of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// Its argument itself (`id`): printers drop the call.
    Identity,
    /// Exactly the math function (`sin`, `cos`): a plain library call.
    Plain,
    /// The function with a clamp or guard (`mul`, `div`, `exp`, `log`) that a printed formula
    /// must show wherever it can bind.
    Regularized,
    /// A formula of plain functions (`cond`: a sigmoid blend); printed as a call of its own.
    Composite,
}

/// What one evaluation of an operator costs, as the printed formula computes it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCost {
    /// `+ - * /`.
    pub arithmetic: usize,
    /// Calls of `sin cos exp log` (and `cond`'s `exp`).
    pub functions: usize,
    /// Comparisons of its clamps and guards.
    pub comparisons: usize,
}

/// Everything known about one operator apart from its evaluation ([`Op::apply`]) and penalty
/// ([`Op::penalty`]): one row of the operator table [`Op::info`].
#[derive(Clone, Copy, Debug)]
pub struct OpInfo {
    /// The name in the text format, in architecture descriptions and in generated code's
    /// helper names (`csp_mul_f64`, `csp_rt_mul_f64`).
    pub name: &'static str,
    /// Number of inputs.
    pub arity: usize,
    pub form: Form,
    pub cost: OpCost,
    /// LaTeX: (spelling where the operator equals the plain function on the domain, spelling
    /// where its regularization can bind). Empty for the identity.
    pub latex: (&'static str, &'static str),
}

const fn cost(arithmetic: usize, functions: usize, comparisons: usize) -> OpCost {
    OpCost {
        arithmetic,
        functions,
        comparisons,
    }
}

/// The operator table, in [`Op::ALL`]'s order.
const TABLE: [OpInfo; 8] = [
    OpInfo {
        name: "mul",
        arity: 2,
        form: Form::Regularized,
        // the product; two clamps of two comparisons each
        cost: cost(1, 0, 4),
        latex: (r"\operatorname{mul}", r"\operatorname{mul}"),
    },
    OpInfo {
        name: "div",
        arity: 2,
        form: Form::Regularized,
        cost: cost(1, 0, 1),
        latex: (r"\operatorname{div}", r"\operatorname{div}"),
    },
    OpInfo {
        name: "sin",
        arity: 1,
        form: Form::Plain,
        cost: cost(0, 1, 0),
        latex: (r"\sin", r"\sin"),
    },
    OpInfo {
        name: "cos",
        arity: 1,
        form: Form::Plain,
        cost: cost(0, 1, 0),
        latex: (r"\cos", r"\cos"),
    },
    OpInfo {
        name: "exp",
        arity: 1,
        form: Form::Regularized,
        cost: cost(0, 1, 2),
        latex: (r"\exp", r"\operatorname{cexp}"),
    },
    OpInfo {
        name: "log",
        arity: 1,
        form: Form::Regularized,
        cost: cost(0, 1, 1),
        latex: (r"\ln", r"\operatorname{clog}"),
    },
    OpInfo {
        name: "id",
        arity: 1,
        form: Form::Identity,
        cost: cost(0, 0, 0),
        latex: ("", ""),
    },
    OpInfo {
        name: "cond",
        arity: 3,
        form: Form::Composite,
        // sigmoid: neg, exp, add, div; blend: 2 mul, sub, add
        cost: cost(7, 1, 0),
        latex: (r"\operatorname{cond}", r"\operatorname{cond}"),
    },
];

impl Op {
    /// Every operator, in table order.
    pub const ALL: [Op; 8] = [
        Op::Mul,
        Op::Div,
        Op::Sin,
        Op::Cos,
        Op::Exp,
        Op::Log,
        Op::Id,
        Op::Cond,
    ];

    /// The operator's row of the operator table.
    pub const fn info(self) -> &'static OpInfo {
        &TABLE[self as usize]
    }

    /// Number of inputs the operator reads.
    pub const fn arity(self) -> usize {
        self.info().arity
    }

    /// The operator's name, as written in the text format and in architecture descriptions.
    pub const fn name(self) -> &'static str {
        self.info().name
    }

    /// Whether the operator's clamp or guard is visible in a printed formula
    /// ([`Form::Regularized`]).
    pub fn is_regularized(self) -> bool {
        self.info().form == Form::Regularized
    }

    /// The operator with this name, if any.
    pub fn from_name(name: &str) -> Option<Op> {
        Op::ALL.into_iter().find(|op| op.name() == name)
    }

    /// Applies the operator to `args` (exactly `arity()` values; extra ones are ignored).
    ///
    /// # Panics
    /// If `args` holds fewer than `arity()` values.
    #[inline(always)]
    pub fn apply<T: Real>(self, args: &[T]) -> T {
        match self {
            Op::Mul => mul(args[0], args[1]),
            Op::Div => div(args[0], args[1]),
            Op::Sin => args[0].sin(),
            Op::Cos => args[0].cos(),
            Op::Exp => exp(args[0]),
            Op::Log => log(args[0]),
            Op::Id => args[0],
            Op::Cond => cond(args[0], args[1], args[2]),
        }
    }

    /// The training penalty on this operator's inputs (zero where no clamp binds).
    pub fn penalty(self, args: &[f64]) -> f64 {
        let relu = |v: f64| if v > 0.0 { v } else { 0.0 };
        match self {
            Op::Mul => args[..2]
                .iter()
                .map(|&x| relu(x - MUL_CLAMP) + relu(-MUL_CLAMP - x))
                .sum(),
            Op::Div => relu(DIV_MIN_DENOMINATOR - args[1]),
            Op::Exp => relu(args[0] - EXP_MAX) + relu(EXP_MIN - args[0]),
            Op::Log => relu(LOG_MIN - args[0]),
            Op::Sin | Op::Cos | Op::Id | Op::Cond => 0.0,
        }
    }
}

impl core::fmt::Display for Op {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_in_the_order_of_all() {
        for (i, op) in Op::ALL.into_iter().enumerate() {
            assert_eq!(op as usize, i);
            assert_eq!(Op::from_name(op.name()), Some(op));
        }
    }

    #[test]
    fn clamps_bind_where_the_paper_says() {
        assert_eq!(mul(200.0, 0.5), 50.0);
        assert_eq!(mul(-300.0f64, -300.0), 10_000.0);
        assert_eq!(div(1.0, 0.005), 0.0);
        assert_eq!(div(1.0, -2.0), 0.0);
        assert_eq!(div(1.0, 0.01), 100.0);
        assert_eq!(exp(10.0f64), crate::kernels::exp(4.0));
        assert_eq!(exp(-50.0f64), crate::kernels::exp(-10.0));
        assert_eq!(exp(10.0f32), crate::kernels::expf(4.0));
        assert_eq!(log(-1.0f64), libm::log(0.001));
        assert_eq!(cond(0.0, 2.0, 4.0), 3.0);
    }

    #[test]
    fn nan_propagates_through_every_operator() {
        for op in Op::ALL {
            let args = [f64::NAN; 3];
            assert!(op.apply(&args).is_nan(), "{op} swallowed a NaN");
        }
    }

    /// The columns "finite arguments give" and "a NaN argument gives" of the module's table.
    #[test]
    fn the_tables_finite_and_nan_columns_hold() {
        let half = f64::MAX / 2.0;
        let grid = [
            0.0, -0.0, 1e-300, 0.005, 0.01, 1.0, -1.0, 1e10, -1e10, 1e300, -1e300, half, -half,
        ];
        for &a in &grid {
            assert!((-1.0..=1.0).contains(&libm::sin(a)) && (-1.0..=1.0).contains(&libm::cos(a)));
            let e = exp(a);
            assert!(crate::kernels::exp(EXP_MIN) <= e && e <= crate::kernels::exp(EXP_MAX));
            assert!(log(a).is_finite());
            for &b in &grid {
                assert!(mul(a, b).abs() <= 1e4, "mul({a}, {b})");
                if a.abs() <= 0.01 * f64::MAX {
                    assert!(div(a, b).is_finite(), "div({a}, {b})");
                }
                for &c in &grid {
                    assert!(cond(a, b, c).is_finite(), "cond({a}, {b}, {c})");
                }
            }
        }
        // What the table excepts.
        assert_eq!(div(1e307, 0.01), f64::INFINITY);
        assert!(crate::Real::tanh(libm::sin(div(1e307, 0.01))).is_nan());
        assert_eq!(div(f64::NAN, 0.0), 0.0);
        assert!(div(1.0, f64::NAN).is_nan());
        for op in Op::ALL {
            for k in 0..op.arity() {
                let mut args = [0.5; 3];
                args[k] = f64::NAN;
                assert!(op.apply(&args).is_nan(), "{op} with NaN argument {k}");
            }
        }
    }

    #[test]
    fn penalties_vanish_inside_the_allowed_region() {
        assert_eq!(Op::Mul.penalty(&[99.0, -99.0]), 0.0);
        assert_eq!(Op::Mul.penalty(&[101.0, -102.0]), 3.0);
        assert_eq!(Op::Div.penalty(&[5.0, 0.0]), 0.01);
        assert_eq!(Op::Exp.penalty(&[5.0]), 1.0);
        assert_eq!(Op::Exp.penalty(&[-12.0]), 2.0);
        assert!((Op::Log.penalty(&[-1.0]) - 1.001).abs() < 1e-12);
    }

    #[test]
    fn names_round_trip() {
        for op in Op::ALL {
            assert_eq!(Op::from_name(op.name()), Some(op));
        }
        assert_eq!(Op::from_name("tan"), None);
    }
}
