//! Tokens of the residual language, each with its byte span in the source.

use super::ExprError;

#[derive(Debug, Clone, PartialEq)]
pub enum Tok {
    Number(f64),
    Name(String),
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    Comma,
    /// `;` or a newline that ends a residual.
    Sep,
}

impl Tok {
    /// How the token is named in "expected ..., found ..." messages.
    pub fn describe(&self) -> String {
        match self {
            Tok::Number(x) => format!("number {x}"),
            Tok::Name(n) => format!("`{n}`"),
            Tok::Plus => "`+`".into(),
            Tok::Minus => "`-`".into(),
            Tok::Star => "`*`".into(),
            Tok::Slash => "`/`".into(),
            Tok::Caret => "`^`".into(),
            Tok::LParen => "`(`".into(),
            Tok::RParen => "`)`".into(),
            Tok::Comma => "`,`".into(),
            Tok::Sep => "end of residual".into(),
        }
    }
}

/// A token and its byte span.
#[derive(Debug, Clone, PartialEq)]
pub struct Token {
    pub tok: Tok,
    pub offset: usize,
    pub len: usize,
}

/// Splits `src` into tokens. A newline separates residuals only outside parentheses and
/// after a complete operand, so a long residual may continue on the next line after an
/// operator, a comma or inside parentheses. `#` starts a comment up to the end of line.
pub fn lex(src: &str) -> Result<Vec<Token>, ExprError> {
    let bytes = src.as_bytes();
    let mut out: Vec<Token> = Vec::new();
    let mut depth = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        let single = |tok| Token {
            tok,
            offset: start,
            len: 1,
        };
        match c {
            b'\n' => {
                let continues = depth > 0
                    || matches!(
                        out.last().map(|t| &t.tok),
                        None | Some(
                            Tok::Plus
                                | Tok::Minus
                                | Tok::Star
                                | Tok::Slash
                                | Tok::Caret
                                | Tok::LParen
                                | Tok::Comma
                                | Tok::Sep
                        )
                    );
                if !continues {
                    out.push(single(Tok::Sep));
                }
                i += 1;
            }
            b' ' | b'\t' | b'\r' => i += 1,
            b'#' => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b';' => {
                out.push(single(Tok::Sep));
                i += 1;
            }
            b'+' | b'-' | b'*' | b'/' | b'^' | b'(' | b')' | b',' => {
                let tok = match c {
                    b'+' => Tok::Plus,
                    b'-' => Tok::Minus,
                    b'*' => Tok::Star,
                    b'/' => Tok::Slash,
                    b'^' => Tok::Caret,
                    b'(' => {
                        depth += 1;
                        Tok::LParen
                    }
                    b')' => {
                        depth = depth.saturating_sub(1);
                        Tok::RParen
                    }
                    _ => Tok::Comma,
                };
                out.push(single(tok));
                i += 1;
            }
            b'0'..=b'9' | b'.' => {
                i = number_end(bytes, i);
                let text = &src[start..i];
                let x: f64 = text.parse().map_err(|_| {
                    ExprError::new(start, i - start, format!("malformed number `{text}`"))
                })?;
                out.push(Token {
                    tok: Tok::Number(x),
                    offset: start,
                    len: i - start,
                });
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                i = name_end(bytes, i);
                if bytes[i - 1] == b'.' {
                    return Err(ExprError::new(
                        start,
                        i - start,
                        "a name cannot end with `.`",
                    ));
                }
                out.push(Token {
                    tok: Tok::Name(src[start..i].to_string()),
                    offset: start,
                    len: i - start,
                });
            }
            _ => {
                let ch = src[i..].chars().next().unwrap_or('?');
                return Err(ExprError::new(
                    i,
                    ch.len_utf8(),
                    format!("unexpected character `{ch}`"),
                ));
            }
        }
    }
    Ok(out)
}

/// End of a number starting at `i`: digits, an optional fraction, an optional exponent.
fn number_end(b: &[u8], mut i: usize) -> usize {
    let digits = |b: &[u8], mut i: usize| {
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    i = digits(b, i);
    if i < b.len() && b[i] == b'.' {
        i = digits(b, i + 1);
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
            j += 1;
        }
        // Only an exponent when digits follow: `2e` stays a malformed number below.
        if j < b.len() && b[j].is_ascii_digit() {
            return digits(b, j);
        }
        return j;
    }
    i
}

/// End of a name: identifier characters and dots (`u_j.x`).
fn name_end(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'.') {
        i += 1;
    }
    i
}
