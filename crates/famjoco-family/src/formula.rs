//! Formulas of derived features: arithmetic over a point's context features.
//!
//! A derived feature (an actuator limit that must follow the physics so that every
//! point stays solvable) is declared in the family file as a formula, so the rule is
//! readable where the family is defined. The language is deliberately small: numbers,
//! feature names, `+ - * / ^`, parentheses, unary minus, and `min(a, b, …)`,
//! `max(a, b, …)`, `sqrt(x)`, `abs(x)`. `^` binds tighter than unary minus and is
//! right-associative (`-x^2` is `-(x^2)`, `2^3^2` is `2^9`), as in mathematics.

use std::fmt;

/// A parsed formula.
#[derive(Debug, Clone, PartialEq)]
pub struct Formula {
    text: String,
    expr: Expr,
}

#[derive(Debug, Clone, PartialEq)]
enum Expr {
    Num(f64),
    /// Index of a context feature.
    Var(usize),
    Neg(Box<Expr>),
    Bin(Box<Expr>, char, Box<Expr>),
    Call(Func, Vec<Expr>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Func {
    Min,
    Max,
    Sqrt,
    Abs,
}

impl fmt::Display for Formula {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl Formula {
    /// Parse `text`; names must be among `features` (their index is the context's).
    pub fn parse(text: &str, features: &[&str]) -> Result<Formula, String> {
        let tokens = tokenize(text)?;
        let mut p = Parser { tokens: &tokens, at: 0, features };
        let expr = p.sum()?;
        if p.at != tokens.len() {
            return Err(format!("unexpected `{}` after a complete expression", tokens[p.at]));
        }
        Ok(Formula { text: text.to_string(), expr })
    }

    /// The formula's value at a context (one value per feature, in feature order).
    pub fn eval(&self, context: &[f64]) -> f64 {
        eval(&self.expr, context)
    }
}

fn eval(e: &Expr, c: &[f64]) -> f64 {
    match e {
        Expr::Num(v) => *v,
        Expr::Var(k) => c[*k],
        Expr::Neg(a) => -eval(a, c),
        Expr::Bin(a, op, b) => {
            let (a, b) = (eval(a, c), eval(b, c));
            match op {
                '+' => a + b,
                '-' => a - b,
                '*' => a * b,
                '/' => a / b,
                _ => a.powf(b),
            }
        }
        Expr::Call(f, args) => {
            let mut v = args.iter().map(|a| eval(a, c));
            match f {
                Func::Min => v.fold(f64::INFINITY, f64::min),
                Func::Max => v.fold(f64::NEG_INFINITY, f64::max),
                Func::Sqrt => v.next().unwrap_or(f64::NAN).sqrt(),
                Func::Abs => v.next().unwrap_or(f64::NAN).abs(),
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(char),
}

impl fmt::Display for Tok {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Tok::Num(v) => write!(f, "{v}"),
            Tok::Name(n) => f.write_str(n),
            Tok::Sym(c) => write!(f, "{c}"),
        }
    }
}

fn tokenize(s: &str) -> Result<Vec<Tok>, String> {
    let mut out = Vec::new();
    let cs: Vec<char> = s.chars().collect();
    let mut i = 0;
    while i < cs.len() {
        let c = cs[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || c == '.' {
            let j0 = i;
            while i < cs.len() && (cs[i].is_ascii_digit() || cs[i] == '.' || cs[i] == 'e' || cs[i] == 'E') {
                // An exponent may carry a sign: 1e-3.
                if (cs[i] == 'e' || cs[i] == 'E') && i + 1 < cs.len() && (cs[i + 1] == '-' || cs[i + 1] == '+') {
                    i += 1;
                }
                i += 1;
            }
            let t: String = cs[j0..i].iter().collect();
            out.push(Tok::Num(t.parse().map_err(|_| format!("`{t}` is not a number"))?));
        } else if c.is_alphabetic() || c == '_' {
            let j0 = i;
            while i < cs.len() && (cs[i].is_alphanumeric() || cs[i] == '_') {
                i += 1;
            }
            out.push(Tok::Name(cs[j0..i].iter().collect()));
        } else if "+-*/^(),".contains(c) {
            out.push(Tok::Sym(c));
            i += 1;
        } else {
            return Err(format!("unexpected character `{c}`"));
        }
    }
    if out.is_empty() {
        return Err("the formula is empty".into());
    }
    Ok(out)
}

struct Parser<'a> {
    tokens: &'a [Tok],
    at: usize,
    features: &'a [&'a str],
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.tokens.get(self.at)
    }
    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(&Tok::Sym(c)) {
            self.at += 1;
            true
        } else {
            false
        }
    }
    fn sum(&mut self) -> Result<Expr, String> {
        let mut e = self.product()?;
        loop {
            let op = if self.eat('+') {
                '+'
            } else if self.eat('-') {
                '-'
            } else {
                return Ok(e);
            };
            e = Expr::Bin(Box::new(e), op, Box::new(self.product()?));
        }
    }
    fn product(&mut self) -> Result<Expr, String> {
        let mut e = self.unary()?;
        loop {
            let op = if self.eat('*') {
                '*'
            } else if self.eat('/') {
                '/'
            } else {
                return Ok(e);
            };
            e = Expr::Bin(Box::new(e), op, Box::new(self.unary()?));
        }
    }
    fn unary(&mut self) -> Result<Expr, String> {
        if self.eat('-') {
            return Ok(Expr::Neg(Box::new(self.unary()?)));
        }
        self.power()
    }
    fn power(&mut self) -> Result<Expr, String> {
        let base = self.atom()?;
        if self.eat('^') {
            return Ok(Expr::Bin(Box::new(base), '^', Box::new(self.unary()?)));
        }
        Ok(base)
    }
    fn atom(&mut self) -> Result<Expr, String> {
        let t = self.peek().cloned().ok_or("the formula ends too early")?;
        self.at += 1;
        match t {
            Tok::Num(v) => Ok(Expr::Num(v)),
            Tok::Sym('(') => {
                let e = self.sum()?;
                if !self.eat(')') {
                    return Err("a `(` is never closed".into());
                }
                Ok(e)
            }
            Tok::Name(n) if self.peek() == Some(&Tok::Sym('(')) => {
                let f = match n.as_str() {
                    "min" => Func::Min,
                    "max" => Func::Max,
                    "sqrt" => Func::Sqrt,
                    "abs" => Func::Abs,
                    _ => return Err(format!("unknown function `{n}` (known: min, max, sqrt, abs)")),
                };
                self.at += 1;
                let mut args = vec![self.sum()?];
                while self.eat(',') {
                    args.push(self.sum()?);
                }
                if !self.eat(')') {
                    return Err(format!("`{n}(` is never closed"));
                }
                let want_one = matches!(f, Func::Sqrt | Func::Abs);
                if want_one && args.len() != 1 {
                    return Err(format!("`{n}` takes one argument, got {}", args.len()));
                }
                Ok(Expr::Call(f, args))
            }
            Tok::Name(n) => match self.features.iter().position(|f| *f == n) {
                Some(k) => Ok(Expr::Var(k)),
                None => Err(format!("unknown name `{n}` (the family's features: {})", self.features.join(", "))),
            },
            Tok::Sym(c) => Err(format!("unexpected `{c}`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(text: &str, c: &[f64]) -> f64 {
        Formula::parse(text, &["mass", "length", "gravity"]).unwrap().eval(c)
    }

    #[test]
    fn arithmetic_precedence_and_functions() {
        let c = [2.0, 3.0, 10.0];
        assert_eq!(at("1 + 2 * 3", &c), 7.0);
        assert_eq!(at("(1 + 2) * 3", &c), 9.0);
        assert_eq!(at("-length^2", &c), -9.0);
        assert_eq!(at("2^3^2", &c), 512.0);
        assert_eq!(at("12 / 2 / 3", &c), 2.0);
        assert_eq!(at("10 - 2 - 3", &c), 5.0);
        assert_eq!(at("2 * max(1, mass * length^2)", &c), 36.0);
        assert_eq!(at("min(4, mass, 7)", &c), 2.0);
        assert_eq!(at("sqrt(gravity / 10 / 0.25)", &c), 2.0);
        assert_eq!(at("abs(-1.5e-1)", &c), 0.15);
    }

    #[test]
    fn errors_name_the_problem() {
        let e = |t: &str| Formula::parse(t, &["mass"]).unwrap_err();
        assert_eq!(e("mass * lenght"), "unknown name `lenght` (the family's features: mass)");
        assert_eq!(e("log(mass)"), "unknown function `log` (known: min, max, sqrt, abs)");
        assert_eq!(e("(mass + 1"), "a `(` is never closed");
        assert_eq!(e("mass 2"), "unexpected `2` after a complete expression");
        assert_eq!(e("mass * "), "the formula ends too early");
        assert_eq!(e("sqrt(1, 2)"), "`sqrt` takes one argument, got 2");
        assert_eq!(e("mass % 2"), "unexpected character `%`");
        assert_eq!(e(" "), "the formula is empty");
    }
}
