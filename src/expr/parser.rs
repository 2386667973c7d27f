//! Recursive-descent parser: tokens to one syntax tree per residual (see the grammar in
//! [`super`]). Names stay unresolved here; [`super::compile`] resolves them.

use super::lexer::{Tok, Token};
use super::ExprError;

/// A syntax tree node with the byte span it was parsed from.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub kind: NodeKind,
    pub offset: usize,
    pub len: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub enum NodeKind {
    Number(f64),
    Name(String),
    Neg(Box<Node>),
    Binary(BinOp, Box<Node>, Box<Node>),
    /// A function call; `name_len` is the length of the function name at `offset`.
    Call {
        name: String,
        name_len: usize,
        args: Vec<Node>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

/// Parses a whole residual list. `src_len` places "end of input" errors.
pub fn parse(tokens: &[Token], src_len: usize) -> Result<Vec<Node>, ExprError> {
    let mut p = Parser {
        tokens,
        pos: 0,
        src_len,
        depth: 0,
    };
    let mut out = Vec::new();
    loop {
        while p.eat(&Tok::Sep) {}
        if p.peek().is_none() {
            break;
        }
        out.push(p.expr()?);
        match p.peek() {
            None | Some(Tok::Sep) => {}
            Some(_) => return Err(p.unexpected("an operator, `;` or a new line")),
        }
    }
    if out.is_empty() {
        return Err(ExprError::new(0, src_len, "no residuals"));
    }
    Ok(out)
}

struct Parser<'a> {
    tokens: &'a [Token],
    pos: usize,
    src_len: usize,
    /// Nesting of `unary` calls, bounded so hostile input cannot overflow the stack.
    depth: usize,
}

/// Deepest nesting the parser accepts (far beyond any energy a person writes).
const MAX_NESTING: usize = 200;

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.tokens.get(self.pos).map(|t| &t.tok)
    }

    fn eat(&mut self, tok: &Tok) -> bool {
        if self.peek() == Some(tok) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    /// "expected X, found Y" at the current token (or at the end of input).
    fn unexpected(&self, expected: &str) -> ExprError {
        match self.tokens.get(self.pos) {
            Some(t) => ExprError::new(
                t.offset,
                t.len,
                format!("expected {expected}, found {}", t.tok.describe()),
            ),
            None => ExprError::new(
                self.src_len,
                0,
                format!("expected {expected}, found end of input"),
            ),
        }
    }

    /// expr := product (('+' | '-') product)*
    fn expr(&mut self) -> Result<Node, ExprError> {
        let mut lhs = self.product()?;
        loop {
            let op = match self.peek() {
                Some(Tok::Plus) => BinOp::Add,
                Some(Tok::Minus) => BinOp::Sub,
                _ => return Ok(lhs),
            };
            self.pos += 1;
            let rhs = self.product()?;
            lhs = binary(op, lhs, rhs);
        }
    }

    /// product := unary (('*' | '/') unary)*
    fn product(&mut self) -> Result<Node, ExprError> {
        let mut lhs = self.unary()?;
        loop {
            let op = match self.peek() {
                Some(Tok::Star) => BinOp::Mul,
                Some(Tok::Slash) => BinOp::Div,
                _ => return Ok(lhs),
            };
            self.pos += 1;
            let rhs = self.unary()?;
            lhs = binary(op, lhs, rhs);
        }
    }

    /// unary := ('-' | '+') unary | power
    fn unary(&mut self) -> Result<Node, ExprError> {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            return Err(self.unexpected("a less deeply nested expression"));
        }
        let node = self.unary_inner();
        self.depth -= 1;
        node
    }

    fn unary_inner(&mut self) -> Result<Node, ExprError> {
        let start = self.tokens.get(self.pos).map(|t| t.offset);
        if self.eat(&Tok::Minus) {
            let inner = self.unary()?;
            let offset = start.unwrap_or(inner.offset);
            let len = inner.offset + inner.len - offset;
            return Ok(Node {
                kind: NodeKind::Neg(Box::new(inner)),
                offset,
                len,
            });
        }
        if self.eat(&Tok::Plus) {
            return self.unary();
        }
        self.power()
    }

    /// power := atom ('^' unary)?   (right-associative; -x^2 = -(x^2))
    fn power(&mut self) -> Result<Node, ExprError> {
        let base = self.atom()?;
        if self.eat(&Tok::Caret) {
            let exp = self.unary()?;
            return Ok(binary(BinOp::Pow, base, exp));
        }
        Ok(base)
    }

    /// atom := number | name | name '(' args ')' | '(' expr ')'
    fn atom(&mut self) -> Result<Node, ExprError> {
        let Some(t) = self.tokens.get(self.pos).cloned() else {
            return Err(self.unexpected("a number, a name or `(`"));
        };
        match t.tok {
            Tok::Number(x) => {
                self.pos += 1;
                Ok(Node {
                    kind: NodeKind::Number(x),
                    offset: t.offset,
                    len: t.len,
                })
            }
            Tok::Name(name) => {
                self.pos += 1;
                if !self.eat(&Tok::LParen) {
                    return Ok(Node {
                        kind: NodeKind::Name(name),
                        offset: t.offset,
                        len: t.len,
                    });
                }
                let mut args = Vec::new();
                if !self.eat(&Tok::RParen) {
                    loop {
                        args.push(self.expr()?);
                        if self.eat(&Tok::Comma) {
                            continue;
                        }
                        if self.eat(&Tok::RParen) {
                            break;
                        }
                        return Err(self.unexpected("`,` or `)`"));
                    }
                }
                let end = self.tokens[self.pos - 1].offset + 1;
                Ok(Node {
                    kind: NodeKind::Call {
                        name,
                        name_len: t.len,
                        args,
                    },
                    offset: t.offset,
                    len: end - t.offset,
                })
            }
            Tok::LParen => {
                self.pos += 1;
                let inner = self.expr()?;
                if !self.eat(&Tok::RParen) {
                    return Err(self.unexpected("`)`"));
                }
                let end = self.tokens[self.pos - 1].offset + 1;
                // Keep the inner node, widened to the parentheses for error spans.
                Ok(Node {
                    offset: t.offset,
                    len: end - t.offset,
                    ..inner
                })
            }
            _ => Err(self.unexpected("a number, a name or `(`")),
        }
    }
}

fn binary(op: BinOp, lhs: Node, rhs: Node) -> Node {
    let offset = lhs.offset;
    let len = rhs.offset + rhs.len - offset;
    Node {
        kind: NodeKind::Binary(op, Box::new(lhs), Box::new(rhs)),
        offset,
        len,
    }
}
