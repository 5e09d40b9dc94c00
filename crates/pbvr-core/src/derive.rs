//! Derived fields (between load and prepare): a scene's `derived_fields`
//! block, `{"speed": "sqrt(velocity_X^2 + velocity_Y^2 + velocity_Z^2)"}`, turned
//! into new scalar fields of the mesh, evaluated once per point (or cell) in
//! parallel when the mesh or an expression changes. This module owns the
//! expression language (parsing with character positions for errors, and
//! evaluation in blocks of values), the order in which derived fields that use
//! each other are evaluated, and [`apply`], which adds them to a mesh.
//!
//! The language (docs/scene.md): numbers (`2`, `1.5e-3`), names of the mesh's
//! fields as `pbvr info` lists them (vector components as ParaView spells them:
//! `velocity_X`, `velocity_magnitude`; a name with other characters in back
//! quotes: `` `T (K)` ``), other derived fields, the constants `pi` and `e`
//! (a field of that name takes precedence), `+ - * / ^` with the usual
//! precedence (`^` binds tighter than a unary minus and groups to the right:
//! `-x^2` = −(x²), `2^3^2` = 2⁹), parentheses, and the functions `sqrt abs exp
//! ln log log10 log2 sin cos tan asin acos atan atan2 sinh cosh tanh floor ceil
//! round sign min max pow hypot clamp`. Arithmetic is in f64; the field is stored
//! in f32 like a loaded one. A value that is not a number (`sqrt(-1)`, `1/0`) is
//! counted non-finite, as in a file.
//!
//! No crate served (checked 2026-12): `evalexpr` computes `1/2` in integers (0) and
//! reports no position; `exmex` reports no position and takes every unknown name for
//! a variable; `fasteval` and `meval` are unmaintained since 2020. A scene's error
//! must say where it is (`derived_fields.q: at character 14: …`), so the parser is
//! ours (a Pratt parser, about 200 lines, tested below).

use crate::error::{Error, Result};
use crate::mesh::{Field, Location, Mesh};
use rayon::prelude::*;
use std::borrow::Cow;
use std::collections::BTreeMap;

/// A scene's derived fields: name → expression, in the scene's order (evaluation follows
/// their dependencies, not this order).
pub type DerivedFields = Vec<(String, String)>;

/// A parsed expression.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A number.
    Num(f64),
    /// A name (a field, a derived field or a constant), with its 1-based character position.
    Name(String, usize),
    /// −x.
    Neg(Box<Expr>),
    /// A binary operator (`+ - * / ^`) on two operands.
    Bin(char, Box<Expr>, Box<Expr>),
    /// A function of its arguments.
    Call(Func, Vec<Expr>),
}

/// The functions an expression may call.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum Func {
    Sqrt,
    Abs,
    Exp,
    Ln,
    Log10,
    Log2,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Atan2,
    Sinh,
    Cosh,
    Tanh,
    Floor,
    Ceil,
    Round,
    Sign,
    Min,
    Max,
    Pow,
    Hypot,
    Clamp,
}

/// Every function: its name, and its least and most arguments.
const FUNCS: &[(&str, Func, usize, usize)] = &[
    ("sqrt", Func::Sqrt, 1, 1),
    ("abs", Func::Abs, 1, 1),
    ("exp", Func::Exp, 1, 1),
    ("ln", Func::Ln, 1, 1),
    ("log", Func::Ln, 1, 1),
    ("log10", Func::Log10, 1, 1),
    ("log2", Func::Log2, 1, 1),
    ("sin", Func::Sin, 1, 1),
    ("cos", Func::Cos, 1, 1),
    ("tan", Func::Tan, 1, 1),
    ("asin", Func::Asin, 1, 1),
    ("acos", Func::Acos, 1, 1),
    ("atan", Func::Atan, 1, 1),
    ("atan2", Func::Atan2, 2, 2),
    ("sinh", Func::Sinh, 1, 1),
    ("cosh", Func::Cosh, 1, 1),
    ("tanh", Func::Tanh, 1, 1),
    ("floor", Func::Floor, 1, 1),
    ("ceil", Func::Ceil, 1, 1),
    ("round", Func::Round, 1, 1),
    ("sign", Func::Sign, 1, 1),
    ("min", Func::Min, 2, usize::MAX),
    ("max", Func::Max, 2, usize::MAX),
    ("pow", Func::Pow, 2, 2),
    ("hypot", Func::Hypot, 2, usize::MAX),
    ("clamp", Func::Clamp, 3, 3),
];

/// A parse error: the 1-based character position and what is wrong there.
#[derive(Clone, Debug, PartialEq)]
pub struct ParseError {
    /// 1-based character (not byte) position; one past the end for a missing end.
    pub at: usize,
    /// What is wrong.
    pub message: String,
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Op(char),
}

/// Splits `text` into tokens with their 1-based character positions.
fn tokens(text: &str) -> std::result::Result<Vec<(Tok, usize)>, ParseError> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let at = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || (c == '.' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit())) {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            let v = s.parse::<f64>().map_err(|_| ParseError { at, message: format!("'{s}' is not a number") })?;
            out.push((Tok::Num(v), at));
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Name(chars[start..i].iter().collect()), at));
        } else if c == '`' {
            let start = i + 1;
            let Some(len) = chars[start..].iter().position(|&q| q == '`') else {
                return Err(ParseError { at, message: "a back quote that is not closed".into() });
            };
            if len == 0 {
                return Err(ParseError { at, message: "an empty quoted name".into() });
            }
            out.push((Tok::Name(chars[start..start + len].iter().collect()), at));
            i = start + len + 1;
        } else if "+-*/^(),".contains(c) {
            out.push((Tok::Op(c), at));
            i += 1;
        } else {
            return Err(ParseError { at, message: format!("unexpected character '{c}'") });
        }
    }
    Ok(out)
}

/// Most tokens in an expression (a field's formula is far shorter; bounds the tree's depth,
/// which parsing and evaluation recurse through).
pub const MAX_TOKENS: usize = 1000;

/// Most levels of parentheses, calls and unary signs inside one another.
pub const MAX_NESTING: usize = 64;

struct Parser {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    end: usize,
    depth: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.0)
    }

    fn at(&self) -> usize {
        self.toks.get(self.pos).map(|t| t.1).unwrap_or(self.end)
    }

    fn err<T>(&self, message: impl Into<String>) -> std::result::Result<T, ParseError> {
        Err(ParseError { at: self.at(), message: message.into() })
    }

    fn found(&self) -> String {
        match self.peek() {
            None => "the end".into(),
            Some(Tok::Num(v)) => format!("the number {v}"),
            Some(Tok::Name(n)) => format!("'{n}'"),
            Some(Tok::Op(c)) => format!("'{c}'"),
        }
    }

    fn eat(&mut self, op: char) -> bool {
        if self.peek() == Some(&Tok::Op(op)) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    /// sum := product (('+' | '-') product)*
    fn sum(&mut self) -> std::result::Result<Expr, ParseError> {
        let mut e = self.product()?;
        loop {
            let op = match self.peek() {
                Some(Tok::Op(c @ ('+' | '-'))) => *c,
                _ => return Ok(e),
            };
            self.pos += 1;
            e = Expr::Bin(op, Box::new(e), Box::new(self.product()?));
        }
    }

    /// product := unary (('*' | '/') unary)*
    fn product(&mut self) -> std::result::Result<Expr, ParseError> {
        let mut e = self.unary()?;
        loop {
            let op = match self.peek() {
                Some(Tok::Op(c @ ('*' | '/'))) => *c,
                _ => return Ok(e),
            };
            self.pos += 1;
            e = Expr::Bin(op, Box::new(e), Box::new(self.unary()?));
        }
    }

    /// One level deeper (parentheses, a call, a unary sign), refused past [`MAX_NESTING`].
    fn deeper(&mut self) -> std::result::Result<(), ParseError> {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            return self.err(format!("nested more than {MAX_NESTING} levels deep"));
        }
        Ok(())
    }

    /// unary := ('-' | '+') unary | power
    fn unary(&mut self) -> std::result::Result<Expr, ParseError> {
        let neg = match self.peek() {
            Some(Tok::Op('-')) => true,
            Some(Tok::Op('+')) => false,
            _ => return self.power(),
        };
        self.pos += 1;
        self.deeper()?;
        let e = self.unary()?;
        self.depth -= 1;
        Ok(if neg { Expr::Neg(Box::new(e)) } else { e })
    }

    /// power := primary ('^' unary)?   (right-associative, above the unary minus)
    fn power(&mut self) -> std::result::Result<Expr, ParseError> {
        let base = self.primary()?;
        if self.eat('^') {
            return Ok(Expr::Bin('^', Box::new(base), Box::new(self.unary()?)));
        }
        Ok(base)
    }

    /// primary := number | name | name '(' args ')' | '(' sum ')'
    fn primary(&mut self) -> std::result::Result<Expr, ParseError> {
        let at = self.at();
        match self.peek().cloned() {
            Some(Tok::Num(v)) => {
                self.pos += 1;
                Ok(Expr::Num(v))
            }
            Some(Tok::Name(n)) => {
                self.pos += 1;
                if !self.eat('(') {
                    return Ok(Expr::Name(n, at));
                }
                let Some(&(_, f, lo, hi)) = FUNCS.iter().find(|f| f.0 == n) else {
                    let names: Vec<&str> = FUNCS.iter().map(|f| f.0).collect();
                    return Err(ParseError {
                        at,
                        message: format!("unknown function '{n}' (functions: {})", names.join(", ")),
                    });
                };
                let mut args = Vec::new();
                self.deeper()?;
                if !self.eat(')') {
                    loop {
                        args.push(self.sum()?);
                        if self.eat(')') {
                            break;
                        }
                        if !self.eat(',') {
                            return self.err(format!("expected ',' or ')' in the call of {n}, found {}", self.found()));
                        }
                    }
                }
                self.depth -= 1;
                if args.len() < lo || args.len() > hi {
                    let want = match (lo, hi) {
                        (l, h) if l == h => format!("{l}"),
                        (l, usize::MAX) => format!("at least {l}"),
                        (l, h) => format!("{l} to {h}"),
                    };
                    return Err(ParseError {
                        at,
                        message: format!("{n} takes {want} argument(s), given {}", args.len()),
                    });
                }
                Ok(Expr::Call(f, args))
            }
            Some(Tok::Op('(')) => {
                self.pos += 1;
                self.deeper()?;
                let e = self.sum()?;
                self.depth -= 1;
                if !self.eat(')') {
                    return self
                        .err(format!("expected ')' to close the '(' at character {at}, found {}", self.found()));
                }
                Ok(e)
            }
            _ => self.err(format!("expected a number, a name or '(', found {}", self.found())),
        }
    }
}

/// Parses an expression (see the module's documentation for the language).
pub fn parse(text: &str) -> std::result::Result<Expr, ParseError> {
    let toks = tokens(text)?;
    if let Some(&(_, at)) = toks.get(MAX_TOKENS) {
        return Err(ParseError { at, message: format!("more than {MAX_TOKENS} numbers, names and operators") });
    }
    let end = text.chars().count() + 1;
    let mut p = Parser { toks, pos: 0, end, depth: 0 };
    let e = p.sum()?;
    if p.pos < p.toks.len() {
        return p.err(format!("expected an operator or the end, found {}", p.found()));
    }
    Ok(e)
}

impl Expr {
    /// The names the expression reads, with their positions, in order of appearance.
    pub fn names(&self) -> Vec<(&str, usize)> {
        let mut out = Vec::new();
        self.collect(&mut out);
        out
    }

    fn collect<'a>(&'a self, out: &mut Vec<(&'a str, usize)>) {
        match self {
            Expr::Num(_) => {}
            Expr::Name(n, at) => out.push((n, *at)),
            Expr::Neg(a) => a.collect(out),
            Expr::Bin(_, a, b) => {
                a.collect(out);
                b.collect(out);
            }
            Expr::Call(_, args) => args.iter().for_each(|a| a.collect(out)),
        }
    }

    /// Evaluates the expression in f64 on a block of values: `input(name)` is the block of
    /// that name's values (every name must be bound), `n` the block's length.
    pub fn eval_block<'a>(&self, n: usize, input: &dyn Fn(&str) -> &'a [f32]) -> Vec<f64> {
        match self {
            Expr::Num(v) => vec![*v; n],
            Expr::Name(name, _) => input(name)[..n].iter().map(|&v| v as f64).collect(),
            Expr::Neg(a) => {
                let mut v = a.eval_block(n, input);
                v.iter_mut().for_each(|x| *x = -*x);
                v
            }
            Expr::Bin(op, a, b) => {
                let mut x = a.eval_block(n, input);
                let y = b.eval_block(n, input);
                let f: fn(f64, f64) -> f64 = match op {
                    '+' => |a, b| a + b,
                    '-' => |a, b| a - b,
                    '*' => |a, b| a * b,
                    '/' => |a, b| a / b,
                    _ => pow,
                };
                x.iter_mut().zip(&y).for_each(|(a, &b)| *a = f(*a, b));
                x
            }
            Expr::Call(func, args) => {
                let mut vals: Vec<Vec<f64>> = args.iter().map(|a| a.eval_block(n, input)).collect();
                let mut x = vals.remove(0);
                let f1: Option<fn(f64) -> f64> = match func {
                    Func::Sqrt => Some(f64::sqrt),
                    Func::Abs => Some(f64::abs),
                    Func::Exp => Some(f64::exp),
                    Func::Ln => Some(f64::ln),
                    Func::Log10 => Some(f64::log10),
                    Func::Log2 => Some(f64::log2),
                    Func::Sin => Some(f64::sin),
                    Func::Cos => Some(f64::cos),
                    Func::Tan => Some(f64::tan),
                    Func::Asin => Some(f64::asin),
                    Func::Acos => Some(f64::acos),
                    Func::Atan => Some(f64::atan),
                    Func::Sinh => Some(f64::sinh),
                    Func::Cosh => Some(f64::cosh),
                    Func::Tanh => Some(f64::tanh),
                    Func::Floor => Some(f64::floor),
                    Func::Ceil => Some(f64::ceil),
                    Func::Round => Some(f64::round),
                    Func::Sign => Some(|v: f64| {
                        if v > 0.0 {
                            1.0
                        } else if v < 0.0 {
                            -1.0
                        } else {
                            v
                        }
                    }),
                    _ => None,
                };
                if let Some(f) = f1 {
                    x.iter_mut().for_each(|a| *a = f(*a));
                    return x;
                }
                let f2: fn(f64, f64) -> f64 = match func {
                    Func::Atan2 => f64::atan2,
                    Func::Pow => pow,
                    Func::Min => nan_min,
                    Func::Max => nan_max,
                    Func::Hypot => f64::hypot,
                    Func::Clamp => {
                        let (lo, hi) = (&vals[0], &vals[1]);
                        for i in 0..n {
                            x[i] = nan_min(nan_max(x[i], lo[i]), hi[i]);
                        }
                        return x;
                    }
                    _ => unreachable!("every one-argument function is matched above"),
                };
                for y in &vals {
                    x.iter_mut().zip(y).for_each(|(a, &b)| *a = f2(*a, b));
                }
                x
            }
        }
    }
}

/// x^y, with an integer exponent computed by `powi` (exact for small integers, like a
/// calculator's `x^2`).
fn pow(x: f64, y: f64) -> f64 {
    if y == y.trunc() && y.abs() <= 64.0 {
        x.powi(y as i32)
    } else {
        x.powf(y)
    }
}

/// min that propagates NaN (f64::min drops it: a NaN in a field must stay visible).
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// max that propagates NaN.
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// The scene key of derived field `name` (what errors name).
fn key(name: &str) -> String {
    format!("derived_fields.{name}")
}

/// An error of derived field `name`: `scene: derived_fields.NAME: MESSAGE`.
pub fn derived_err(name: &str, message: impl Into<String>) -> Error {
    Error::Derived { key: key(name), message: message.into() }
}

/// Checks a derived field's name: not empty, and not a loaded field's.
fn check_name(mesh: &Mesh, name: &str) -> Result<()> {
    if name.trim().is_empty() {
        return Err(Error::scene("derived_fields", "a derived field needs a name"));
    }
    if mesh.fields.iter().any(|f| f.name == name && f.expression.is_none()) {
        return Err(derived_err(name, "the mesh already has a field of this name (choose another)"));
    }
    Ok(())
}

/// Parses every expression of `derived` and returns them in an order where each comes
/// after the derived fields it reads (an error names a cycle's key).
fn ordered(derived: &DerivedFields) -> Result<Vec<(&str, Expr)>> {
    let mut parsed: BTreeMap<&str, Expr> = BTreeMap::new();
    for (name, text) in derived {
        let e = parse(text).map_err(|p| derived_err(name, format!("at character {}: {}", p.at, p.message)))?;
        if parsed.insert(name.as_str(), e).is_some() {
            return Err(derived_err(name, "given twice"));
        }
    }
    let mut out = Vec::new();
    // 0: not visited, 1: on the path, 2: done.
    let mut state: BTreeMap<&str, u8> = BTreeMap::new();
    fn visit<'a>(
        name: &'a str,
        parsed: &BTreeMap<&'a str, Expr>,
        state: &mut BTreeMap<&'a str, u8>,
        out: &mut Vec<(&'a str, Expr)>,
        path: &mut Vec<&'a str>,
    ) -> Result<()> {
        match state.get(name) {
            Some(2) => return Ok(()),
            Some(1) => {
                let start = path.iter().position(|&p| p == name).unwrap_or(0);
                let mut cycle: Vec<&str> = path[start..].to_vec();
                cycle.push(name);
                return Err(derived_err(name, format!("refers to itself: {}", cycle.join(" -> "))));
            }
            _ => {}
        }
        state.insert(name, 1);
        path.push(name);
        let e = &parsed[name];
        for (n, _) in e.names() {
            if let Some((&dep, _)) = parsed.get_key_value(n) {
                visit(dep, parsed, state, out, path)?;
            }
        }
        path.pop();
        state.insert(name, 2);
        out.push((name, e.clone()));
        Ok(())
    }
    let names: Vec<&str> = derived.iter().map(|(n, _)| n.as_str()).collect();
    for name in names {
        visit(name, &parsed, &mut state, &mut out, &mut Vec::new())?;
    }
    Ok(out)
}

/// Values per block of an evaluation (each thread evaluates whole blocks).
const BLOCK: usize = 1024;

/// The constants an expression may name where no field has the name.
const CONSTANTS: [(&str, f64); 2] = [("pi", std::f64::consts::PI), ("e", std::f64::consts::E)];

impl Expr {
    /// The expression with every name that `is_constant` accepts replaced by its value.
    fn with_constants(self, is_constant: &dyn Fn(&str) -> Option<f64>) -> Expr {
        match self {
            Expr::Name(n, at) => match is_constant(&n) {
                Some(v) => Expr::Num(v),
                None => Expr::Name(n, at),
            },
            Expr::Neg(a) => Expr::Neg(Box::new(a.with_constants(is_constant))),
            Expr::Bin(op, a, b) => {
                Expr::Bin(op, Box::new(a.with_constants(is_constant)), Box::new(b.with_constants(is_constant)))
            }
            Expr::Call(f, args) => Expr::Call(f, args.into_iter().map(|a| a.with_constants(is_constant)).collect()),
            num => num,
        }
    }
}

/// Evaluates `e` (the expression of derived field `name`), reading its fields through
/// `lookup` (a mesh's fields as [`Mesh::field`] finds them, or fields evaluated just before):
/// a point field when any field it reads is one (cell fields it reads are then averaged to
/// the points, as [`Mesh::cell_to_point`] does), a cell field when all are cell fields, a
/// point field of one value when it reads none.
fn evaluate<'m>(
    mesh: &Mesh,
    lookup: &dyn Fn(&str) -> Result<Cow<'m, Field>>,
    name: &str,
    text: &str,
    e: &Expr,
) -> Result<Field> {
    let mut inputs: BTreeMap<&str, Cow<'m, Field>> = BTreeMap::new();
    for (n, at) in e.names() {
        if inputs.contains_key(n) {
            continue;
        }
        let f = match lookup(n) {
            Ok(f) => f,
            Err(_) if CONSTANTS.iter().any(|c| c.0 == n) => continue,
            Err(Error::MissingField { available, .. }) => {
                return Err(derived_err(
                    name,
                    format!("at character {at}: no field named '{n}' (available: {available}; constants: pi, e)"),
                ))
            }
            Err(other) => return Err(other),
        };
        if f.components != 1 {
            return Err(derived_err(
                name,
                format!(
                    "at character {at}: '{n}' has {} components; use one of them ({n}_X, …) or {n}_magnitude",
                    f.components
                ),
            ));
        }
        inputs.insert(n, f);
    }
    // Constants (names no field has) become numbers once, not a column per block.
    let e = e.clone().with_constants(&|n| match inputs.contains_key(n) {
        true => None,
        false => CONSTANTS.iter().find(|c| c.0 == n).map(|c| c.1),
    });
    let location = if inputs.is_empty() || inputs.values().any(|f| f.location == Location::Point) {
        Location::Point
    } else {
        Location::Cell
    };
    let tuples = match location {
        Location::Point => mesh.points.len(),
        Location::Cell => mesh.tets.len(),
    };
    for f in inputs.values_mut() {
        if f.location != location {
            *f = Cow::Owned(mesh.cell_to_point(f));
        }
    }
    let mut values = vec![0.0f64; tuples];
    values.par_chunks_mut(BLOCK).enumerate().for_each(|(b, out)| {
        let lo = b * BLOCK;
        let n = out.len();
        // Every name left is an input (the others were found or made constants above).
        let input = |name: &str| &inputs[name].values[lo..lo + n];
        out.copy_from_slice(&e.eval_block(n, &input));
    });
    let mut f = Field::from_f64(name, location, 1, &values);
    f.expression = Some(text.to_string());
    Ok(f)
}

/// Adds the derived fields of `derived` to `mesh` (replacing derived fields of earlier
/// calls; one whose expression and inputs are unchanged is kept, not evaluated again).
/// Errors name the scene key (`derived_fields.NAME`) and, for a bad expression, the
/// character; on an error the mesh is left as it was.
///
/// Every new field is evaluated before the mesh changes, so a replaced field's values are
/// freed only after their replacement exists: a new field never takes the address of the
/// values it replaces (caches keyed by a field's address, as the frame's plan is, then always
/// see a new field).
pub fn apply(mesh: &mut Mesh, derived: &DerivedFields) -> Result<()> {
    for (name, _) in derived {
        check_name(mesh, name)?;
    }
    let order = ordered(derived)?;
    let text_of = |n: &str| derived.iter().find(|(d, _)| d == n).map_or("", |(_, t)| t.as_str());
    let mut fresh: Vec<Field> = Vec::new();
    let mut kept: Vec<&str> = Vec::new();
    for (name, e) in &order {
        let text = text_of(name);
        let input_changed = e.names().iter().any(|(n, _)| fresh.iter().any(|f| f.name == *n));
        let same = mesh.fields.iter().any(|f| f.name == *name && f.expression.as_deref() == Some(text));
        if same && !input_changed {
            kept.push(name);
            continue;
        }
        // A name is a loaded field, a derived field kept or evaluated just before (the
        // order puts them first), never a derived field of an earlier call that is going.
        let m: &Mesh = mesh;
        let (fresh_now, kept_now) = (&fresh, &kept);
        let lookup = |n: &str| -> Result<Cow<'_, Field>> {
            if let Some(f) = fresh_now.iter().find(|f| f.name == n) {
                return Ok(Cow::Borrowed(f));
            }
            let f = m.field(n)?;
            if f.expression.is_some() && !kept_now.contains(&n) {
                return Err(Error::MissingField { name: n.to_string(), available: field_names(m, kept_now) });
            }
            Ok(f)
        };
        let f = evaluate(mesh, &lookup, name, text, e)?;
        fresh.push(f);
    }
    mesh.fields.retain(|f| f.expression.is_none() || kept.contains(&f.name.as_str()));
    mesh.fields.extend(fresh);
    Ok(())
}

/// The names of `mesh`'s loaded fields and of its derived fields in `kept`, for an error.
fn field_names(mesh: &Mesh, kept: &[&str]) -> String {
    let names: Vec<&str> = mesh
        .fields
        .iter()
        .filter(|f| f.expression.is_none() || kept.contains(&f.name.as_str()))
        .map(|f| f.name.as_str())
        .collect();
    names.join(", ")
}

/// Whether `mesh` holds every derived field of `derived` with its expression and no other
/// derived field ([`apply`] would change nothing).
pub fn is_applied(mesh: &Mesh, derived: &DerivedFields) -> bool {
    let has = |n: &str, t: &str| mesh.fields.iter().any(|f| f.name == n && f.expression.as_deref() == Some(t));
    derived.iter().all(|(n, t)| has(n, t))
        && mesh.fields.iter().filter(|f| f.expression.is_some()).count() == derived.len()
}

/// [`apply`] to a shared mesh: nothing when it holds the fields already ([`is_applied`]),
/// else on a copy when another holder shares it (the others keep the mesh as it was).
pub fn apply_shared(mesh: &mut std::sync::Arc<Mesh>, derived: &DerivedFields) -> Result<()> {
    if !is_applied(mesh, derived) {
        apply(std::sync::Arc::make_mut(mesh), derived)?;
    }
    Ok(())
}

/// Parses `NAME=EXPR` (`pbvr info --derive`, `pbvr render --derive`).
pub fn parse_assignment(text: &str) -> Result<(String, String)> {
    let Some((name, expr)) = text.split_once('=') else {
        return Err(Error::scene("derived_fields", format!("'{text}': write NAME=EXPRESSION")));
    };
    let name = name.trim();
    if name.is_empty() {
        return Err(Error::scene("derived_fields", format!("'{text}': the name before '=' is empty")));
    }
    Ok((name.to_string(), expr.trim().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(text: &str) -> f64 {
        parse(text).unwrap().eval_block(1, &|_| unreachable!())[0]
    }

    #[test]
    fn precedence_and_associativity() {
        assert_eq!(eval("1 + 2 * 3"), 7.0);
        assert_eq!(eval("(1 + 2) * 3"), 9.0);
        assert_eq!(eval("-2^2"), -4.0);
        assert_eq!(eval("2^3^2"), 512.0);
        assert_eq!(eval("2^-1"), 0.5);
        assert_eq!(eval("8 / 4 / 2"), 1.0);
        assert_eq!(eval("1 - 2 - 3"), -4.0);
        assert_eq!(eval("1/2"), 0.5);
        assert_eq!(eval("1.5e3 + .5"), 1500.5);
        assert_eq!(eval("max(1, 5, 3) + min(4, 2)"), 7.0);
        assert_eq!(eval("clamp(7, 0, 5) + hypot(3, 4) + atan2(0, 1)"), 10.0);
        assert!(eval("sqrt(-1)").is_nan());
        assert!(eval("max(1, sqrt(-1))").is_nan());
    }

    #[test]
    fn errors_say_where() {
        let cases = [
            ("1 + ", 5, "expected a number"),
            ("(1 + 2", 7, "expected ')'"),
            ("1 + 2)", 6, "expected an operator"),
            ("foo(1)", 1, "unknown function 'foo'"),
            ("pow(1)", 1, "pow takes 2 argument"),
            ("1 $ 2", 3, "unexpected character '$'"),
            ("2 3", 3, "expected an operator"),
            ("`abc", 1, "not closed"),
            ("1 * * 2", 5, "expected a number"),
            ("ä + *", 5, "expected a number"),
        ];
        let deep = format!("{}1{}", "(".repeat(100), ")".repeat(100));
        assert!(parse(&deep).unwrap_err().message.contains("nested more than"));
        assert!(parse(&"-".repeat(100)).unwrap_err().message.contains("nested more than"));
        assert!(parse(&vec!["1"; 600].join("+")).unwrap_err().message.contains("more than 1000"));
        assert_eq!(eval(&format!("{}1{}", "(".repeat(60), ")".repeat(60))), 1.0);
        for (text, at, msg) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!(e.at, at, "{text}: {e:?}");
            assert!(e.message.contains(msg), "{text}: {e:?}");
        }
    }

    #[test]
    fn names_in_order_with_positions() {
        let e = parse("a + `b c` * sqrt(a_X)").unwrap();
        assert_eq!(e.names(), vec![("a", 1), ("b c", 5), ("a_X", 18)]);
    }
}
