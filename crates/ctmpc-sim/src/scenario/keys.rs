//! Scenario values that do not deserialise, named by their dotted key.
//!
//! The TOML reader knows where a wrong value is (its span) but not which key it belongs to:
//! `invalid type: string "five", expected usize`. Deserialising through
//! `serde_path_to_error` records the path of keys that led to the error, so the message
//! becomes `controller.horizon: expected a positive integer, got "five"`, and the span
//! still gives the file's line and column.

use serde::de::DeserializeOwned;
use serde_path_to_error::Segment;

/// Keys whose validation requires at least 1: a type error on them says "a positive
/// integer" rather than "a non-negative integer".
const POSITIVE_KEYS: &[&str] = &[
    "steps",
    "controller.horizon",
    "controller.max_iterations",
    "controller.sqp.stall_count",
    "controller.geodesic.max_iterations",
];

/// Deserialise `text`; on error, the dotted key that led to it (empty at the top level) and
/// the reader's error.
pub(crate) fn from_str<T: DeserializeOwned>(text: &str) -> Result<T, (String, toml::de::Error)> {
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| (dotted(e.path()), e.into_inner()))
}

/// `a.b[2].c`; a segment serde could not name ends the path.
fn dotted(path: &serde_path_to_error::Path) -> String {
    let mut out = String::new();
    for segment in path {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => break,
        }
    }
    out
}

/// The reader's message in the words of a scenario file, prefixed with the key:
/// `invalid type: string "five", expected usize` at `controller.horizon` becomes
/// `` `controller.horizon`: expected a positive integer, got "five" ``. Messages that are not
/// type errors keep their words (they name the key already: unknown or missing fields,
/// unknown variants) and gain the table they are in.
pub(crate) fn phrase(key: &str, message: &str) -> String {
    let typed = message
        .strip_prefix("invalid type: ")
        .or_else(|| message.strip_prefix("invalid value: "))
        .and_then(|rest| rest.split_once(", expected "));
    let Some((got, expected)) = typed else {
        // An unknown field's path ends in the field itself: name the table it is in.
        let key = message
            .strip_prefix("unknown field `")
            .and_then(|r| r.split('`').next())
            .and_then(|field| {
                key.strip_suffix(field)
                    .map(|t| t.strip_suffix('.').unwrap_or(t))
            })
            .unwrap_or(key);
        return if key.is_empty() {
            message.to_string()
        } else {
            format!("`{key}`: {message}")
        };
    };
    let expected = expected_words(key, expected.trim());
    let got = got_words(got.trim());
    if key.is_empty() {
        format!("expected {expected}, got {got}")
    } else {
        format!("`{key}`: expected {expected}, got {got}")
    }
}

/// serde's name of the expected type in the words of a scenario file.
fn expected_words(key: &str, expected: &str) -> String {
    match expected {
        "usize" | "u64" | "u32" | "u16" | "u8" => {
            if POSITIVE_KEYS.contains(&key) {
                "a positive integer".into()
            } else {
                "a non-negative integer".into()
            }
        }
        "isize" | "i64" | "i32" | "i16" | "i8" => "an integer".into(),
        "f64" | "f32" => "a number".into(),
        "a sequence" => "an array".into(),
        "a map" => "a table".into(),
        other if other.starts_with("struct ") => "a table".into(),
        other => other.into(),
    }
}

/// serde's description of the value found: `string "five"` -> `"five"`,
/// `` integer `-3` `` -> `-3`.
fn got_words(got: &str) -> String {
    for prefix in ["string ", "integer ", "floating point ", "boolean "] {
        if let Some(v) = got.strip_prefix(prefix) {
            return v.trim_matches('`').to_string();
        }
    }
    match got {
        "sequence" => "an array".into(),
        "map" => "a table".into(),
        other => other.into(),
    }
}

/// A message for a reader error without one: what stands at byte `at` of `text`.
pub(crate) fn unexpected(text: &str, at: usize) -> String {
    let c = text.get(at..).and_then(|t| t.chars().next());
    match c {
        Some(c) if c.is_control() => format!(
            "a control character (U+{:04X}) is not allowed here; delete it",
            u32::from(c)
        ),
        Some(c) => format!("`{c}` is not valid TOML here; fix or delete it"),
        None => "the file ends where a value or key is expected; complete it".into(),
    }
}

/// The dotted key of the value at byte `at`, read from the text, for errors of the reader
/// itself (`number too large to fit in target type`), which come without a serde path: the
/// key before the last `=` on the line (inside an inline table, after the line's own key),
/// under the last table header above (`[[...]]` headers counted for the index).
pub(crate) fn key_at(text: &str, at: usize) -> Option<String> {
    let at = at.min(text.len());
    let start = text.get(..at)?.rfind('\n').map_or(0, |p| p + 1);
    let line_end = text.get(at..)?.find('\n').map_or(text.len(), |p| at + p);
    let line = text.get(start..line_end)?;
    let col = at - start;
    let ident = |s: &str| -> Option<String> {
        let s = s.trim_end();
        // After the last character that cannot be in a bare key (any width: the text may
        // hold any UTF-8).
        let begin = s
            .char_indices()
            .rev()
            .find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.'))
            .map_or(0, |(p, c)| p + c.len_utf8());
        let k = &s[begin..];
        (!k.is_empty()).then(|| k.to_string())
    };
    let before = line.get(..col)?;
    let eq = before.rfind('=')?;
    let inner = ident(&before[..eq])?;
    let first = line.find('=').and_then(|e| ident(&line[..e]));
    let mut key = match first {
        Some(f) if f != inner => format!("{f}.{inner}"),
        _ => inner,
    };
    // The table: the last header above, with its index for an array of tables.
    let above = &text[..start];
    let header = above
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['));
    if let Some(h) = header {
        let array = h.starts_with("[[");
        let name = h
            .trim_start_matches('[')
            .split(']')
            .next()
            .unwrap_or("")
            .trim();
        if !name.is_empty() {
            let table = if array {
                let index = above
                    .lines()
                    .filter(|l| l.trim() == h)
                    .count()
                    .saturating_sub(1);
                format!("{name}[{index}]")
            } else {
                name.to_string()
            };
            key = format!("{table}.{key}");
        }
    }
    Some(key)
}
