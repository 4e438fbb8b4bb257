//! The lexer and parser of the equation language (issue 22, item 2): numbers, names,
//! `+ - * / ^`, unary minus, parentheses, the functions `exp ln sqrt sin cos tanh` and the
//! constant `pi`. Nothing that branches (`abs`, `min`, `max`, comparisons) is accepted.
//!
//! Grammar (`^` binds tighter than unary minus and is right-associative, so `-x^2` is
//! `-(x^2)` and `2^3^2` is `2^(3^2)`):
//!
//! ```text
//! definition := name "=" expr
//! expr       := term (("+" | "-") term)*
//! term       := unary (("*" | "/") unary)*
//! unary      := "-" unary | power
//! power      := atom ("^" unary)?
//! atom       := number | name | function "(" expr ")" | "(" expr ")"
//! ```

use super::error::{EquationError, Where};

/// The functions of the language, in the order the error messages list them.
pub(crate) const FUNCTIONS: [&str; 6] = ["exp", "ln", "sqrt", "sin", "cos", "tanh"];

/// Names that branch and are refused with the reason (the proof needs branch-free plants).
pub(crate) const BRANCHING: [&str; 14] = [
    "abs",
    "min",
    "max",
    "sign",
    "signum",
    "floor",
    "ceil",
    "round",
    "trunc",
    "clamp",
    "if",
    "step",
    "heaviside",
    "mod",
];

/// A one-argument function of the language.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Func {
    Exp,
    Ln,
    Sqrt,
    Sin,
    Cos,
    Tanh,
}

impl Func {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "exp" => Self::Exp,
            "ln" => Self::Ln,
            "sqrt" => Self::Sqrt,
            "sin" => Self::Sin,
            "cos" => Self::Cos,
            "tanh" => Self::Tanh,
            _ => return None,
        })
    }
}

/// A binary arithmetic operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

/// An expression with the columns `[start, end)` (0-based, in characters) it was read from.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Expr {
    pub(crate) kind: ExprKind,
    pub(crate) start: usize,
    pub(crate) end: usize,
}

/// The kinds of expression.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum ExprKind {
    /// A number; `Some(k)` when it was written as an integer literal (digits only).
    Num(f64, Option<i32>),
    /// A name (state, input, exogenous input, parameter, definition or `pi`).
    Name(String),
    /// Unary minus.
    Neg(Box<Expr>),
    /// `a op b`.
    Bin(BinOp, Box<Expr>, Box<Expr>),
    /// `a ^ b`.
    Pow(Box<Expr>, Box<Expr>),
    /// `f(a)`.
    Call(Func, Box<Expr>),
}

impl Expr {
    /// The integer exponent `k` when this expression is an integer literal or minus one.
    pub(crate) fn integer_literal(&self) -> Option<i32> {
        match &self.kind {
            ExprKind::Num(_, k) => *k,
            ExprKind::Neg(inner) => inner.integer_literal().and_then(i32::checked_neg),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64, Option<i32>),
    Ident(String),
    Sym(char),
}

struct Lexed {
    toks: Vec<(Tok, usize, usize)>,
    len: usize,
}

fn lex(text: &str, at: &Where) -> Result<Lexed, EquationError> {
    let chars: Vec<char> = text.chars().collect();
    let mut toks = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit))
        {
            let start = i;
            let mut integer = true;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                integer &= chars[i] != '.';
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    integer = false;
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            let value: f64 = s.parse().map_err(|_| {
                at.parse_error(
                    text,
                    start,
                    format!("`{s}` is not a number (write e.g. 2.5 or 1e-3)"),
                )
            })?;
            if !value.is_finite() {
                return Err(at.parse_error(text, start, format!("`{s}` overflows a 64-bit float")));
            }
            let k = if integer { s.parse::<i32>().ok() } else { None };
            toks.push((Tok::Num(value, k), start, i));
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            toks.push((Tok::Ident(chars[start..i].iter().collect()), start, i));
        } else if "+-*/^()=,".contains(c) {
            if c == '=' && chars.get(i + 1) == Some(&'=') {
                return Err(at.branching(text, i, "the comparison `==`"));
            }
            toks.push((Tok::Sym(c), i, i + 1));
            i += 1;
        } else if "<>!?&|".contains(c) {
            let what = match (c, chars.get(i + 1)) {
                ('<' | '>' | '!', Some('=')) => format!("the comparison `{c}=`"),
                ('<' | '>', _) => format!("the comparison `{c}`"),
                ('&', Some('&')) | ('|', Some('|')) => format!("the logical operator `{c}{c}`"),
                _ => format!("`{c}`"),
            };
            return Err(at.branching(text, i, &what));
        } else {
            let hint = if c == '*' {
                ""
            } else {
                " (the operators are + - * / ^)"
            };
            return Err(at.parse_error(text, i, format!("unexpected character `{c}`{hint}")));
        }
    }
    Ok(Lexed {
        toks,
        len: chars.len(),
    })
}

struct Parser<'a> {
    lexed: Lexed,
    pos: usize,
    text: &'a str,
    at: &'a Where,
}

/// Deepest nesting of parentheses, unary minus and powers accepted (keeps the recursive
/// parser and the recursive passes after it far from the stack limit).
const MAX_DEPTH: usize = 200;

impl<'a> Parser<'a> {
    fn peek(&self) -> Option<&Tok> {
        self.lexed.toks.get(self.pos).map(|t| &t.0)
    }

    fn col(&self) -> usize {
        self.lexed
            .toks
            .get(self.pos)
            .map_or(self.lexed.len, |t| t.1)
    }

    fn last_end(&self) -> usize {
        self.pos
            .checked_sub(1)
            .and_then(|p| self.lexed.toks.get(p))
            .map_or(0, |t| t.2)
    }

    fn err(&self, message: String) -> EquationError {
        self.at.parse_error(self.text, self.col(), message)
    }

    fn describe(&self) -> String {
        match self.peek() {
            None => "the end of the equation".into(),
            Some(Tok::Num(..)) => "a number".into(),
            Some(Tok::Ident(s)) => format!("`{s}`"),
            Some(Tok::Sym(c)) => format!("`{c}`"),
        }
    }

    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(&Tok::Sym(c)) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn expr(&mut self, depth: usize) -> Result<Expr, EquationError> {
        let mut lhs = self.term(depth)?;
        loop {
            let op = match self.peek() {
                Some(Tok::Sym('+')) => BinOp::Add,
                Some(Tok::Sym('-')) => BinOp::Sub,
                _ => return Ok(lhs),
            };
            self.pos += 1;
            let rhs = self.term(depth)?;
            lhs = bin(op, lhs, rhs);
        }
    }

    fn term(&mut self, depth: usize) -> Result<Expr, EquationError> {
        let mut lhs = self.unary(depth)?;
        loop {
            let op = match self.peek() {
                Some(Tok::Sym('*')) => BinOp::Mul,
                Some(Tok::Sym('/')) => BinOp::Div,
                _ => return Ok(lhs),
            };
            self.pos += 1;
            let rhs = self.unary(depth)?;
            lhs = bin(op, lhs, rhs);
        }
    }

    fn deeper(&self, depth: usize) -> Result<usize, EquationError> {
        if depth >= MAX_DEPTH {
            return Err(self.err(format!(
                "nested deeper than {MAX_DEPTH} levels; split the expression with `define`"
            )));
        }
        Ok(depth + 1)
    }

    fn unary(&mut self, depth: usize) -> Result<Expr, EquationError> {
        let start = self.col();
        if self.eat('-') {
            let inner = self.unary(self.deeper(depth)?)?;
            let end = inner.end;
            return Ok(Expr {
                kind: ExprKind::Neg(Box::new(inner)),
                start,
                end,
            });
        }
        self.power(depth)
    }

    fn power(&mut self, depth: usize) -> Result<Expr, EquationError> {
        let base = self.atom(depth)?;
        if !self.eat('^') {
            return Ok(base);
        }
        // The exponent is a `unary`: `x^-2` and `2^3^2 = 2^(3^2)`.
        let exponent = self.unary(self.deeper(depth)?)?;
        let (start, end) = (base.start, exponent.end);
        Ok(Expr {
            kind: ExprKind::Pow(Box::new(base), Box::new(exponent)),
            start,
            end,
        })
    }

    fn atom(&mut self, depth: usize) -> Result<Expr, EquationError> {
        let start = self.col();
        match self.peek().cloned() {
            Some(Tok::Num(v, k)) => {
                self.pos += 1;
                Ok(Expr {
                    kind: ExprKind::Num(v, k),
                    start,
                    end: self.last_end(),
                })
            }
            Some(Tok::Sym('(')) => {
                self.pos += 1;
                let inner = self.expr(self.deeper(depth)?)?;
                if !self.eat(')') {
                    return Err(self.err(format!(
                        "expected `)` to close the `(` of column {}, found {}",
                        start + 1,
                        self.describe()
                    )));
                }
                Ok(Expr {
                    start,
                    end: self.last_end(),
                    ..inner
                })
            }
            Some(Tok::Ident(name)) => {
                self.pos += 1;
                let call = self.peek() == Some(&Tok::Sym('('));
                if BRANCHING.contains(&name.as_str()) {
                    return Err(self.at.branching(self.text, start, &format!("`{name}`")));
                }
                let func = Func::from_name(&name);
                match (func, call) {
                    (Some(f), true) => {
                        self.pos += 1;
                        let arg = self.expr(self.deeper(depth)?)?;
                        if self.peek() == Some(&Tok::Sym(',')) {
                            return Err(self.err(format!("`{name}` takes one argument")));
                        }
                        if !self.eat(')') {
                            return Err(self.err(format!(
                                "expected `)` to close `{name}(`, found {}",
                                self.describe()
                            )));
                        }
                        Ok(Expr {
                            kind: ExprKind::Call(f, Box::new(arg)),
                            start,
                            end: self.last_end(),
                        })
                    }
                    (Some(_), false) => Err(self.at.parse_error(
                        self.text,
                        start,
                        format!("`{name}` is a function: write {name}(...)"),
                    )),
                    (None, true) => Err(self.at.unknown_function(self.text, start, &name)),
                    (None, false) => Ok(Expr {
                        kind: ExprKind::Name(name),
                        start,
                        end: self.last_end(),
                    }),
                }
            }
            _ => Err(self.err(format!(
                "expected a number, a name or `(`, found {}",
                self.describe()
            ))),
        }
    }

    fn finish(&self) -> Result<(), EquationError> {
        match self.peek() {
            None => Ok(()),
            Some(Tok::Sym('=')) => Err(self.err(
                "unexpected `=`: an equation here is an expression; definitions `name = ...` go in `define`".into(),
            )),
            Some(Tok::Sym(')')) => Err(self.err("unmatched `)`".into())),
            Some(Tok::Sym(',')) => Err(self.err("unexpected `,`: functions take one argument".into())),
            _ => Err(self.err(format!("expected an operator (+ - * / ^) before {}", self.describe()))),
        }
    }
}

fn bin(op: BinOp, lhs: Expr, rhs: Expr) -> Expr {
    let (start, end) = (lhs.start, rhs.end);
    Expr {
        kind: ExprKind::Bin(op, Box::new(lhs), Box::new(rhs)),
        start,
        end,
    }
}

/// Parse one expression (an entry of `rhs` or `next`).
pub(crate) fn parse_expr(text: &str, at: &Where) -> Result<Expr, EquationError> {
    let lexed = lex(text, at)?;
    let mut p = Parser {
        lexed,
        pos: 0,
        text,
        at,
    };
    if p.peek().is_none() {
        return Err(p.err("the equation is empty; write an expression".into()));
    }
    let e = p.expr(0)?;
    p.finish()?;
    Ok(e)
}

/// Parse one definition `name = expr` (an entry of `define`): the name, its column and
/// the expression.
pub(crate) fn parse_definition(
    text: &str,
    at: &Where,
) -> Result<(String, usize, Expr), EquationError> {
    let lexed = lex(text, at)?;
    let mut p = Parser {
        lexed,
        pos: 0,
        text,
        at,
    };
    let (name, col) = match p.peek().cloned() {
        Some(Tok::Ident(name)) => (name, p.col()),
        _ => {
            return Err(p.err(format!(
                "a definition reads `name = expression`; found {} where the name goes",
                p.describe()
            )))
        }
    };
    p.pos += 1;
    if !p.eat('=') {
        return Err(p.err(format!(
            "expected `=` after the name `{name}`, found {}",
            p.describe()
        )));
    }
    if p.peek().is_none() {
        return Err(p.err(format!("`{name} =` needs an expression after `=`")));
    }
    let e = p.expr(0)?;
    p.finish()?;
    Ok((name, col, e))
}
