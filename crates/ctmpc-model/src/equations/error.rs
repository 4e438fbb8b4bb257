//! The errors of the equation plants: every check of issue 22 item 4, each naming the
//! equation, the column and what to change.

/// Everything that can be wrong with a plant written as equations ([`EquationSpec`]).
///
/// The located variants (`Parse`, `Branching`, `UnknownName`, `UnknownFunction`,
/// `UsedBeforeDefined`, `NotAffine`, `Domain`) name the equation as its key and index
/// (`rhs[1]`, `define[0]`, `next[2]`), the 1-based column, and print the equation with a
/// caret under that column.
///
/// [`EquationSpec`]: super::EquationSpec
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EquationError {
    /// The text does not follow the grammar.
    #[error("{equation}, column {column}: {message}\n{}", caret(.text, *.column))]
    Parse {
        /// The equation (`rhs[1]`, `define[0]`, ...).
        equation: String,
        /// The 1-based column.
        column: usize,
        /// What is wrong and what to write instead.
        message: String,
        /// The equation's text.
        text: String,
    },
    /// A function or operator that branches.
    #[error(
        "{equation}, column {column}: {what} branches, and the proof needs branch-free plants \
         (its interval enclosures of f, B_u, B_nu and their derivatives hold only for smooth \
         straight-line code); write the plant without it, e.g. a smooth approximation such as \
         sqrt(x^2 + eps^2) for abs(x)\n{}",
        caret(.text, *.column)
    )]
    Branching {
        /// The equation.
        equation: String,
        /// The 1-based column.
        column: usize,
        /// What branches (`` `abs` ``, `` the comparison `<` ``).
        what: String,
        /// The equation's text.
        text: String,
    },
    /// A name that is no state, input, exogenous input, parameter, definition or `pi`.
    #[error(
        "{equation}, column {column}: unknown name `{name}`{}; names must be states, inputs, \
         exogenous inputs, parameters, earlier definitions or `pi`\n{}",
        nearest_hint(.nearest),
        caret(.text, *.column)
    )]
    UnknownName {
        /// The equation.
        equation: String,
        /// The 1-based column.
        column: usize,
        /// The unknown name.
        name: String,
        /// The nearest known name (edit distance), if any.
        nearest: Option<String>,
        /// The equation's text.
        text: String,
    },
    /// A call of a function the language does not have.
    #[error(
        "{equation}, column {column}: unknown function `{name}`{}; the functions are exp, ln, \
         sqrt, sin, cos, tanh (powers are written a^b)\n{}",
        nearest_hint(.nearest),
        caret(.text, *.column)
    )]
    UnknownFunction {
        /// The equation.
        equation: String,
        /// The 1-based column.
        column: usize,
        /// The unknown function.
        name: String,
        /// The nearest function name.
        nearest: Option<String>,
        /// The equation's text.
        text: String,
    },
    /// A definition used in an equation before (or in) its own definition.
    #[error(
        "{equation}, column {column}: `{name}` is defined later, in define[{defined_at}]; \
         definitions are read in order, so move define[{defined_at}] before this one\n{}",
        caret(.text, *.column)
    )]
    UsedBeforeDefined {
        /// The equation.
        equation: String,
        /// The 1-based column.
        column: usize,
        /// The definition's name.
        name: String,
        /// The index of the definition in `define`.
        defined_at: usize,
        /// The equation's text.
        text: String,
    },
    /// The same name twice among states, inputs, exogenous inputs, parameters and
    /// definitions, or a reserved name (`pi`, a function).
    #[error("the name `{name}` is used for {first} and for {second}; every name must be unique (rename one)")]
    DuplicateName {
        /// The name.
        name: String,
        /// Its first use (`a state`, `a parameter`, `the constant pi`, ...).
        first: String,
        /// Its second use.
        second: String,
    },
    /// A name that is not an identifier.
    #[error("{list}: `{name}` is not a valid name; use letters, digits and `_`, starting with a letter or `_`")]
    InvalidName {
        /// Which list (`states`, `inputs`, `exogenous`, `parameters`).
        list: &'static str,
        /// The name.
        name: String,
    },
    /// The number of equations is not the number of states.
    #[error("`{key}` has {got} equations but there are {states} states; write one equation per state, in the order of `states`")]
    EquationCount {
        /// `rhs` or `next`.
        key: &'static str,
        /// The number of equations.
        got: usize,
        /// The number of states.
        states: usize,
    },
    /// A state, input or exogenous input without a box.
    #[error("{kind} `{name}` has no box; add `{name} = [lo, hi]` to the box table")]
    MissingBox {
        /// `state`, `input` or `exogenous input`.
        kind: &'static str,
        /// Its name.
        name: String,
    },
    /// A box that is empty, not finite or not of the form `[lo, hi]`.
    #[error("the box of `{name}` is {got}: {reason}")]
    InvalidBox {
        /// The variable.
        name: String,
        /// The box as written.
        got: String,
        /// What to change.
        reason: &'static str,
    },
    /// A box entry for a name that is no state, input or exogenous input.
    #[error("the box has an entry `{name}`, which is no state, input or exogenous input{}; remove it or fix the name", nearest_hint(.nearest))]
    UnknownBoxEntry {
        /// The name.
        name: String,
        /// The nearest variable name.
        nearest: Option<String>,
    },
    /// A parameter that is not a finite number.
    #[error("parameter `{name}` = {value} is not a finite number; give it a finite value")]
    InvalidParameter {
        /// The parameter.
        name: String,
        /// Its value.
        value: f64,
    },
    /// The step is not affine in the inputs and exogenous inputs (eq. sys_dist_nom needs
    /// `x+ = f(x) + B_u(x) u + B_nu(x) nu`).
    #[error(
        "{equation} is not affine in ({}): {term}; {reason}. The plant must be \
         f(x) + B_u(x) u + B_nu(x) nu (control-affine), checked exactly on the expression \
         as written: expand products, and keep inputs and exogenous inputs out of \
         denominators, powers and functions\n{}",
        .variables.join(", "),
        caret(.text, *.column)
    )]
    NotAffine {
        /// The equation the offending term is written in.
        equation: String,
        /// The 1-based column of the term.
        column: usize,
        /// The inputs and exogenous inputs involved.
        variables: Vec<String>,
        /// The term as written.
        term: String,
        /// Why.
        reason: NotAffineReason,
        /// The equation's text.
        text: String,
    },
    /// An operation that can leave its domain somewhere on the box (interval evaluation
    /// of the whole box, so no point of the box is missed).
    #[error(
        "{equation}, column {column}: {} `{term}` lies in [{lo:e}, {hi:e}] on the box, \
         {}; shrink the box or rewrite the expression\n{}",
        .kind.what(),
        .kind.requirement(),
        caret(.text, *.column)
    )]
    Domain {
        /// The equation.
        equation: String,
        /// The 1-based column of the argument.
        column: usize,
        /// Which operation and what it requires.
        kind: DomainKind,
        /// The argument as written.
        term: String,
        /// Lower end of its enclosure on the box.
        lo: f64,
        /// Upper end of its enclosure on the box.
        hi: f64,
        /// The equation's text.
        text: String,
    },
    /// `time`, `dt`, `integrator`, `rhs` and `next` do not fit together.
    #[error("{0}")]
    Time(String),
    /// An integrator other than explicit Euler.
    #[error(
        "integrator `{0}` is not supported: only \"euler\" (x+ = x + dt*rhs) keeps the step \
         affine in (u, nu); a multi-stage method evaluates rhs at states that depend on u, \
         so x+ is not control-affine (eq. sys_dist_nom). Use integrator = \"euler\" with a \
         smaller dt, or write the discrete map yourself with time = \"discrete\" and `next`"
    )]
    Integrator(String),
    /// Nothing to build: no states, or an empty name.
    #[error("{0}")]
    Empty(String),
    /// The model needs more scratch values than an evaluation holds on the stack.
    #[error(
        "the model needs {needed} simultaneously live intermediate values, more than the {max} \
         an evaluation holds on the stack; split it into fewer states or simpler equations"
    )]
    TooLarge {
        /// Live values needed.
        needed: usize,
        /// The capacity.
        max: usize,
    },
    /// The model's shape is not the one asked for.
    #[error(
        "the equations have (n, m, p) = ({}, {}, {}) (states, inputs, exogenous inputs) \
         but a plant with ({}, {}, {}) was asked for; \
         use the shape of the file or change the file",
        .got.0, .got.1, .got.2, .expected.0, .expected.1, .expected.2
    )]
    Shape {
        /// The shape asked for.
        expected: (usize, usize, usize),
        /// The model's shape.
        got: (usize, usize, usize),
    },
    /// A slice passed to a shape-agnostic evaluation has the wrong length.
    #[error("{what}: expected {expected} values, got {got}; pass one value per {per}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// The length needed.
        expected: usize,
        /// The length passed.
        got: usize,
        /// What each value is for.
        per: &'static str,
    },
    /// The TOML text does not deserialise into an [`EquationSpec`](super::EquationSpec).
    #[error("equations table: {0}")]
    Toml(String),
}

/// Why a term is not control-affine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum NotAffineReason {
    /// A product of two factors that both hold inputs or exogenous inputs.
    Product,
    /// An input or exogenous input inside `exp`, `ln`, `sqrt`, `sin`, `cos` or `tanh`.
    InsideFunction,
    /// An integer power (other than 0 and 1) of an expression holding one.
    Power,
    /// One in a denominator.
    Denominator,
}

impl std::fmt::Display for NotAffineReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Product => "a product of inputs or exogenous inputs",
            Self::InsideFunction => "an input or exogenous input inside a function",
            Self::Power => "a power of an input or exogenous input",
            Self::Denominator => "an input or exogenous input in a denominator",
        })
    }
}

/// Which domain requirement an argument can break on the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DomainKind {
    /// A denominator whose enclosure contains 0.
    Denominator,
    /// The base of a negative integer power, containing 0.
    NegativePower,
    /// The argument of `ln`, reaching `<= 0`.
    Ln,
    /// The base of a real power `a^b = exp(b ln a)`, reaching `<= 0`.
    RealPower,
    /// The argument of `sqrt`, reaching `<= 0`.
    Sqrt,
    /// A value whose enclosure is not finite (it can overflow).
    Overflow,
}

impl DomainKind {
    /// What the argument is (`the denominator`, ...).
    pub fn what(self) -> &'static str {
        match self {
            Self::Denominator => "the denominator",
            Self::NegativePower => "the base of a negative power",
            Self::Ln => "the argument of ln",
            Self::RealPower => "the base of a real power",
            Self::Sqrt => "the argument of sqrt",
            Self::Overflow => "the value of",
        }
    }

    /// What it must satisfy.
    pub fn requirement(self) -> &'static str {
        match self {
            Self::Denominator => "which contains 0",
            Self::NegativePower => "which contains 0 (a division by 0)",
            Self::Ln => "but ln needs an argument > 0",
            Self::RealPower => "but a^b with an exponent that is not an integer literal is exp(b ln a) and needs a > 0 (write an integer literal such as x^2 for an integer power)",
            Self::Sqrt => "but sqrt needs an argument > 0 (at 0 its derivative, which the Jacobians and the proof need, is unbounded)",
            Self::Overflow => "which can overflow or is not a number",
        }
    }
}

fn nearest_hint(nearest: &Option<String>) -> String {
    nearest
        .as_ref()
        .map_or_else(String::new, |n| format!(" (did you mean `{n}`?)"))
}

/// The equation's text and a caret under the 1-based `column`.
fn caret(text: &str, column: usize) -> String {
    format!("    {text}\n    {}^", " ".repeat(column.saturating_sub(1)))
}

/// Where an equation comes from (its label `rhs[1]`, `define[0]`, ...), for the located
/// errors.
#[derive(Debug, Clone)]
pub(crate) struct Where {
    pub(crate) label: String,
}

impl Where {
    pub(crate) fn parse_error(&self, text: &str, col: usize, message: String) -> EquationError {
        EquationError::Parse {
            equation: self.label.clone(),
            column: col + 1,
            message,
            text: text.to_string(),
        }
    }

    pub(crate) fn branching(&self, text: &str, col: usize, what: &str) -> EquationError {
        EquationError::Branching {
            equation: self.label.clone(),
            column: col + 1,
            what: what.to_string(),
            text: text.to_string(),
        }
    }

    pub(crate) fn unknown_function(&self, text: &str, col: usize, name: &str) -> EquationError {
        EquationError::UnknownFunction {
            equation: self.label.clone(),
            column: col + 1,
            name: name.to_string(),
            nearest: super::names::nearest(name, super::parse::FUNCTIONS.iter().copied()),
            text: text.to_string(),
        }
    }
}
