//! Frames: what a parameter's text becomes at one frame of a sequence.
//!
//! A graph runs for a frame range (`--frames A..B`, half-open, or the file's own `frames`).
//! Before a node's parameters are parsed for frame `f`, their RON text is rewritten:
//! - `Expr("30 + 0.5 * frame")` becomes the expression's value at that frame (evalexpr), written
//!   as RON: a whole number without a decimal point (so it reads as an integer or a float), a
//!   float, `true`/`false`, a quoted string, or a tuple. The variables are `frame` (a float, so
//!   `frame / 2` does not divide as integers), `time` (seconds, `frame / fps`), `fps` and `pi`;
//!   besides evalexpr's own functions (`min`, `max`, `floor`, `round`, `ceil`, `if`, `math::*`),
//!   `sin`, `cos`, `tan`, `asin`, `acos`, `atan`, `sqrt`, `abs`, `exp`, `ln`, `pow`, `clamp`,
//!   `mix` and `smoothstep` are there under their short names.
//! - inside any string, `{frame}` becomes the frame number and `{frame:0N}` the frame number
//!   padded with zeros to N digits (`{frame:04}`: `0007`).
//!
//! - inside any string, `{job}` becomes the job's name when `regionink batch` runs the graph
//!   (`run --job NAME` for one job by hand); elsewhere it is an error.
//!
//! A parameter whose text mentions `frame` or `time` (an expression reading either, or a
//! `{frame}` in a string) *depends on the frame*; one that does not is the same text at every
//! frame, so its node's cache key is the same and it runs once for the whole range.

use std::fmt;

use evalexpr::{
    ContextWithMutableFunctions, ContextWithMutableVariables, DefaultNumericTypes, EvalexprError, Function,
    HashMapContext, Value,
};

pub use regionink_core::time::{DEFAULT_FPS, FrameTime};

/// A half-open range of frames, `start..end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame.
    pub start: i64,
    /// One past the last frame.
    pub end: i64,
}

/// The most frames one range holds.
pub const MAX_FRAMES: i64 = 1_000_000;

impl FrameRange {
    /// The one frame `frame`.
    pub fn single(frame: i64) -> Self {
        Self { start: frame, end: frame + 1 }
    }

    /// Parses `A..B` (half-open) or `N` (one frame).
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let number = |s: &str| {
            s.trim().parse::<i64>().map_err(|_| format!("`{s}` is not a frame number (a whole number, e.g. 0 or 12)"))
        };
        let range = match t.split_once("..") {
            Some((a, b)) => Self { start: number(a)?, end: number(b)? },
            None => Self::single(number(t)?),
        };
        if range.end <= range.start {
            return Err(format!("the range `{t}` holds no frame: `A..B` runs from A up to B, B excluded"));
        }
        if range.end - range.start > MAX_FRAMES {
            return Err(format!("the range `{t}` holds more than {MAX_FRAMES} frames"));
        }
        Ok(range)
    }

    /// The frames, in order.
    pub fn frames(&self) -> impl Iterator<Item = i64> + use<> {
        self.start..self.end
    }

    /// How many frames (a range holds at least one).
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }

    /// Whether `frame` is in the range.
    pub fn contains(&self, frame: i64) -> bool {
        (self.start..self.end).contains(&frame)
    }

    /// Whether the range holds one frame.
    pub fn is_single(&self) -> bool {
        self.end - self.start == 1
    }
}

impl fmt::Display for FrameRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

/// A problem with an expression or a frame pattern, at a byte span of the parameter's text.
#[derive(Clone, Debug, PartialEq)]
pub struct SubstituteError {
    /// Byte offset in the parameter's text.
    pub offset: usize,
    /// Byte length of the span.
    pub len: usize,
    /// What is wrong.
    pub message: String,
}

/// A parameter's text at one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Substituted {
    /// The RON text with every `Expr(...)` and `{frame}` replaced.
    pub text: String,
    /// Whether the text reads `frame` or `time` (its value may differ between frames).
    pub depends_on_frame: bool,
    /// Whether anything was replaced at all.
    pub changed: bool,
}

/// Whether `text` holds anything [`substitute`] would replace (a cheap scan, no evaluation).
pub fn mentions_frames(text: &str) -> bool {
    text.contains("Expr") || text.contains("{frame")
}

/// Rewrites a parameter's RON text for frame `at` (see the module documentation).
pub fn substitute(text: &str, at: &FrameTime) -> Result<Substituted, SubstituteError> {
    let mut out = Substituted { text: String::with_capacity(text.len()), depends_on_frame: false, changed: false };
    if !mentions_frames(text) {
        out.text.push_str(text);
        return Ok(out);
    }
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if let Some(end) = string_literal(text, i) {
            let literal = &text[i..end];
            let (replaced, uses) = frame_patterns(literal, at.frame).map_err(|(o, l, m)| SubstituteError {
                offset: i + o,
                len: l,
                message: m,
            })?;
            out.depends_on_frame |= uses;
            out.changed |= uses;
            out.text.push_str(&replaced);
            i = end;
            continue;
        }
        if text[i..].starts_with("Expr")
            && !preceded_by_identifier(bytes, i)
            && let Some(call) = expr_call(text, i)?
        {
            let value = evaluate(&call.expression, at).map_err(|message| SubstituteError {
                offset: call.literal_start,
                len: call.literal_end - call.literal_start,
                message,
            })?;
            out.depends_on_frame |= call.reads_frame;
            out.changed = true;
            out.text.push_str(&value);
            i = call.end;
            continue;
        }
        let c = text[i..].chars().next().expect("inside the text");
        out.text.push(c);
        i += c.len_utf8();
    }
    Ok(out)
}

fn preceded_by_identifier(bytes: &[u8], i: usize) -> bool {
    i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_')
}

/// The end of the string literal starting at `i` (`"..."` with escapes, or a raw `r#"..."#`).
fn string_literal(text: &str, i: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    if bytes[i] == b'"' {
        let mut j = i + 1;
        while j < bytes.len() {
            match bytes[j] {
                b'\\' => j += 2,
                b'"' => return Some(j + 1),
                _ => j += 1,
            }
        }
        return Some(bytes.len());
    }
    if bytes[i] == b'r' && !preceded_by_identifier(bytes, i) {
        let hashes = bytes[i + 1..].iter().take_while(|&&b| b == b'#').count();
        if bytes.get(i + 1 + hashes) == Some(&b'"') {
            let body = i + 2 + hashes;
            let close = format!("\"{}", "#".repeat(hashes));
            let end = text[body..].find(&close).map_or(bytes.len(), |k| body + k);
            return Some((end + close.len()).min(bytes.len()));
        }
    }
    None
}

/// The pattern `regionink batch` fills in with each job's name.
pub const JOB_PATTERN: &str = "{job}";

/// `text` (a parameter's RON text) with `{job}` filled in with `job` inside its string literals;
/// with no job, `Err` with the byte offset of the first `{job}` (only `batch` has jobs).
pub fn fill_job(text: &str, job: Option<&str>) -> Result<String, usize> {
    if !text.contains(JOB_PATTERN) {
        return Ok(text.to_string());
    }
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < text.len() {
        if let Some(end) = string_literal(text, i) {
            let literal = &text[i..end];
            match (literal.find(JOB_PATTERN), job) {
                (None, _) => out.push_str(literal),
                (Some(k), None) => return Err(i + k),
                (Some(_), Some(job)) => out.push_str(&literal.replace(JOB_PATTERN, job)),
            }
            i = end;
            continue;
        }
        let c = text[i..].chars().next().expect("inside the text");
        out.push(c);
        i += c.len_utf8();
    }
    Ok(out)
}

/// `pattern` with `{frame}` and `{frame:0N}` filled in for `frame` (a path pattern given on
/// the command line).
pub fn fill_frame(pattern: &str, frame: i64) -> Result<String, String> {
    frame_patterns(pattern, frame).map(|(text, _)| text).map_err(|(_, _, message)| message)
}

/// Replaces `{frame}` and `{frame:0N}` in a string literal's text. Returns the new text and
/// whether it held any.
fn frame_patterns(literal: &str, frame: i64) -> Result<(String, bool), (usize, usize, String)> {
    let mut out = String::with_capacity(literal.len());
    let mut rest = literal;
    let mut consumed = 0;
    let mut any = false;
    while let Some(k) = rest.find("{frame") {
        out.push_str(&rest[..k]);
        let after = &rest[k + "{frame".len()..];
        let Some(close) = after.find('}') else {
            return Err((
                consumed + k,
                rest.len() - k,
                "`{frame` is not closed: write `{frame}` or `{frame:04}`".into(),
            ));
        };
        let spec = &after[..close];
        let pattern_len = "{frame".len() + close + 1;
        let formatted = match spec {
            "" => frame.to_string(),
            s if s.starts_with(":0") && s.len() > 2 && s[2..].bytes().all(|b| b.is_ascii_digit()) => {
                let width: usize = s[2..].parse().unwrap_or(0);
                if width > 32 {
                    return Err((consumed + k, pattern_len, format!("`{{frame{s}}}` pads to more than 32 digits")));
                }
                if frame < 0 { format!("-{:0width$}", -frame) } else { format!("{frame:0width$}") }
            }
            s => {
                return Err((
                    consumed + k,
                    pattern_len,
                    format!(
                        "`{{frame{s}}}` is not a frame pattern: write `{{frame}}` or `{{frame:04}}` (zero-padded to 4 digits)"
                    ),
                ));
            }
        };
        out.push_str(&formatted);
        any = true;
        consumed += k + pattern_len;
        rest = &rest[k + pattern_len..];
    }
    out.push_str(rest);
    Ok((out, any))
}

struct ExprCall {
    expression: String,
    reads_frame: bool,
    literal_start: usize,
    literal_end: usize,
    end: usize,
}

/// `Expr ( "..." )` at `i`: the expression, whether it reads `frame` or `time`, and where it
/// ends. `None` when `Expr` is not followed by `(` (an enum variant of that name, say).
fn expr_call(text: &str, i: usize) -> Result<Option<ExprCall>, SubstituteError> {
    let bytes = text.as_bytes();
    let skip_space = |mut j: usize| {
        while j < bytes.len() && bytes[j].is_ascii_whitespace() {
            j += 1;
        }
        j
    };
    let open = skip_space(i + "Expr".len());
    if bytes.get(open) != Some(&b'(') {
        return Ok(None);
    }
    let at = skip_space(open + 1);
    let bad = |message: &str| SubstituteError { offset: i, len: (at + 1).min(text.len()) - i, message: message.into() };
    let Some(literal_end) = (at < bytes.len()).then(|| string_literal(text, at)).flatten() else {
        return Err(bad("`Expr` takes one string: `Expr(\"30 + 0.5 * frame\")`"));
    };
    let expression: String = ron::from_str(&text[at..literal_end]).map_err(|e| SubstituteError {
        offset: at,
        len: literal_end - at,
        message: format!("bad string: {}", e.code),
    })?;
    let close = skip_space(literal_end);
    if bytes.get(close) != Some(&b')') {
        return Err(SubstituteError {
            offset: i,
            len: literal_end - i,
            message: "`Expr(\"...\")` is not closed: one string, then `)`".into(),
        });
    }
    let tree = evalexpr::build_operator_tree::<DefaultNumericTypes>(&expression).map_err(|e| SubstituteError {
        offset: at,
        len: literal_end - at,
        message: format!("the expression `{expression}` does not parse: {e}"),
    })?;
    let reads_frame = tree.iter_variable_identifiers().any(|v| v == "frame" || v == "time");
    Ok(Some(ExprCall { expression, reads_frame, literal_start: at, literal_end, end: close + 1 }))
}

/// The value of `expression` at `at`, as RON text.
fn evaluate(expression: &str, at: &FrameTime) -> Result<String, String> {
    let context = expression_context(at).map_err(|e| e.to_string())?;
    let value = evalexpr::eval_with_context(expression, &context).map_err(|e| match e {
        EvalexprError::VariableIdentifierNotFound(name) => {
            format!("`{name}` is not known in `{expression}`: the variables are frame, time, fps and pi")
        }
        EvalexprError::FunctionIdentifierNotFound(name) => format!("there is no function `{name}` in `{expression}`"),
        e => format!("`{expression}` cannot be evaluated at frame {}: {e}", at.frame),
    })?;
    ron_text(&value).map_err(|why| format!("`{expression}` at frame {} {why}", at.frame))
}

fn ron_text(value: &Value) -> Result<String, String> {
    match value {
        Value::Int(i) => Ok(i.to_string()),
        Value::Float(f) if !f.is_finite() => Err(format!("is {f}, not a finite number")),
        Value::Float(f) if f.fract() == 0.0 && f.abs() < 1e15 => Ok(format!("{}", *f as i64)),
        Value::Float(f) => Ok(format!("{f:?}")),
        Value::Boolean(b) => Ok(b.to_string()),
        Value::String(s) => ron::to_string(s).map_err(|e| e.to_string()),
        Value::Tuple(items) => {
            let parts = items.iter().map(ron_text).collect::<Result<Vec<_>, _>>()?;
            Ok(format!("({})", parts.join(", ")))
        }
        Value::Empty => Err("has no value".into()),
    }
}

type Ctx = HashMapContext<DefaultNumericTypes>;

fn expression_context(at: &FrameTime) -> Result<Ctx, EvalexprError<DefaultNumericTypes>> {
    let mut ctx = Ctx::new();
    ctx.set_value("frame".into(), Value::Float(at.frame as f64))?;
    ctx.set_value("time".into(), Value::Float(at.time()))?;
    ctx.set_value("fps".into(), Value::Float(at.fps))?;
    ctx.set_value("pi".into(), Value::Float(std::f64::consts::PI))?;
    type Unary = fn(f64) -> f64;
    let unary: [(&str, Unary); 10] = [
        ("sin", f64::sin),
        ("cos", f64::cos),
        ("tan", f64::tan),
        ("asin", f64::asin),
        ("acos", f64::acos),
        ("atan", f64::atan),
        ("sqrt", f64::sqrt),
        ("abs", f64::abs),
        ("exp", f64::exp),
        ("ln", f64::ln),
    ];
    for (name, f) in unary {
        ctx.set_function(name.into(), Function::new(move |a: &Value| Ok(Value::Float(f(a.as_number()?)))))?;
    }
    ctx.set_function(
        "pow".into(),
        Function::new(|a: &Value| {
            let t = a.as_fixed_len_tuple(2)?;
            Ok(Value::Float(t[0].as_number()?.powf(t[1].as_number()?)))
        }),
    )?;
    ctx.set_function(
        "clamp".into(),
        Function::new(|a: &Value| {
            let t = a.as_fixed_len_tuple(3)?;
            let (x, lo, hi) = (t[0].as_number()?, t[1].as_number()?, t[2].as_number()?);
            Ok(Value::Float(x.max(lo).min(hi)))
        }),
    )?;
    ctx.set_function(
        "mix".into(),
        Function::new(|a: &Value| {
            let t = a.as_fixed_len_tuple(3)?;
            let (x, y, s) = (t[0].as_number()?, t[1].as_number()?, t[2].as_number()?);
            Ok(Value::Float(x + (y - x) * s))
        }),
    )?;
    ctx.set_function(
        "smoothstep".into(),
        Function::new(|a: &Value| {
            let t = a.as_fixed_len_tuple(3)?;
            let (e0, e1, x) = (t[0].as_number()?, t[1].as_number()?, t[2].as_number()?);
            let s = if e1 == e0 { f64::from(u8::from(x >= e1)) } else { ((x - e0) / (e1 - e0)).clamp(0.0, 1.0) };
            Ok(Value::Float(s * s * (3.0 - 2.0 * s)))
        }),
    )?;
    Ok(ctx)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(frame: i64) -> FrameTime {
        FrameTime::new(frame, 24.0)
    }

    #[test]
    fn expressions_become_ron_numbers_at_each_frame() {
        let s = substitute("Expr(\"30 + 0.5 * frame\")", &at(3)).unwrap();
        assert_eq!(s.text, "31.5");
        assert!(s.depends_on_frame && s.changed);
        // A whole value reads as an integer or a float alike.
        assert_eq!(substitute("Expr(\"30 + 0.5 * frame\")", &at(4)).unwrap().text, "32");
        // `frame` is a float: no integer division.
        assert_eq!(substitute("Expr(\"frame / 2\")", &at(3)).unwrap().text, "1.5");
        assert_eq!(substitute("Expr(\"time\")", &at(12)).unwrap().text, "0.5");
        assert_eq!(substitute("Expr(\"sin(pi / 2) * 10\")", &at(0)).unwrap().text, "10");
        assert_eq!(substitute("Expr(\"frame > 2\")", &at(3)).unwrap().text, "true");
        assert_eq!(substitute("Expr(\"clamp(frame, 0, 5)\")", &at(9)).unwrap().text, "5");
        // Nested in a value, beside other text, with space inside the call.
        let s = substitute("[Width(Expr( \"2 + frame\" )), Colour((1, 2, 3))]", &at(1)).unwrap();
        assert_eq!(s.text, "[Width(3), Colour((1, 2, 3))]");
        // Reading only fps does not depend on the frame.
        let s = substitute("Expr(\"fps * 2\")", &at(5)).unwrap();
        assert_eq!(s.text, "48");
        assert!(!s.depends_on_frame && s.changed);
    }

    #[test]
    fn frame_patterns_fill_strings_only() {
        let s = substitute("\"out/lines_{frame:04}.png\"", &at(7)).unwrap();
        assert_eq!(s.text, "\"out/lines_0007.png\"");
        assert!(s.depends_on_frame);
        assert_eq!(substitute("\"f{frame}\"", &at(12)).unwrap().text, "\"f12\"");
        assert_eq!(substitute("r#\"a/{frame:02}\"#", &at(3)).unwrap().text, "r#\"a/03\"#");
        assert_eq!(substitute("\"{frame:03}\"", &at(-2)).unwrap().text, "\"-002\"");
        // A string that holds `Expr(...)` is only a string.
        let s = substitute("\"Expr(\\\"frame\\\")\"", &at(3)).unwrap();
        assert_eq!(s.text, "\"Expr(\\\"frame\\\")\"");
        assert!(!s.changed);
        // An enum variant called `Expr` with no call is left alone.
        assert_eq!(substitute("MyExpr(1)", &at(3)).unwrap().text, "MyExpr(1)");
        assert_eq!(substitute("(a: 1.0, b: 2)", &at(3)).unwrap().text, "(a: 1.0, b: 2)");
    }

    #[test]
    fn bad_expressions_name_their_span() {
        let text = "(x: Expr(\"1 + (frame\"))";
        let e = substitute(text, &at(0)).unwrap_err();
        assert_eq!(&text[e.offset..e.offset + e.len], "\"1 + (frame\"");
        assert!(e.message.contains("does not parse"), "{}", e.message);
        let e = substitute("Expr(\"frames + 1\")", &at(0)).unwrap_err();
        assert!(e.message.contains("`frames` is not known"), "{}", e.message);
        let e = substitute("Expr(\"1 / (frame - 2.0)\")", &at(2)).unwrap_err();
        assert!(e.message.contains("not a finite number"), "{}", e.message);
        let e = substitute("Expr(3)", &at(0)).unwrap_err();
        assert!(e.message.contains("one string"), "{}", e.message);
        let e = substitute("\"a_{frame:4}.png\"", &at(0)).unwrap_err();
        assert!(e.message.contains("{frame:04}"), "{}", e.message);
        let e = substitute("\"a_{frame.png\"", &at(0)).unwrap_err();
        assert!(e.message.contains("not closed"), "{}", e.message);
    }

    #[test]
    fn ranges_are_half_open() {
        assert_eq!(FrameRange::parse("0..12").unwrap().len(), 12);
        assert_eq!(FrameRange::parse("5").unwrap(), FrameRange { start: 5, end: 6 });
        assert_eq!(FrameRange::parse("-3..0").unwrap().frames().collect::<Vec<_>>(), vec![-3, -2, -1]);
        assert!(FrameRange::parse("4..4").unwrap_err().contains("holds no frame"));
        assert!(FrameRange::parse("a..3").unwrap_err().contains("not a frame number"));
    }
}
