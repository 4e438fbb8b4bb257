//! Where a parse error is: the line, the column and the key, in words.

use crate::SimError;

/// 1-based line and column of a byte offset in `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

/// Turn a TOML error at the dotted `key` into [`SimError::Parse`] with the line of the
/// key, in the words of [`super::keys::phrase`]. For errors found inside a buffered
/// (tagged) table, the reader only knows the table's span; when the message names the key
/// (`unknown field `x``), the key's own line within that span is found and reported
/// instead.
pub(crate) fn parse_error(text: &str, path: &str, key: &str, err: &toml::de::Error) -> SimError {
    let message = err.message().trim().replace('\n', "; ");
    let (mut start, end) = err.span().map_or((0, 0), |s| (s.start, s.end));
    if let Some(key) = message
        .strip_prefix("unknown field `")
        .and_then(|r| r.split('`').next())
    {
        if let Some(region) = text.get(start..end.min(text.len())) {
            let mut offset = 0;
            for l in region.split_inclusive('\n') {
                if let Some(pos) = find_key(l, key) {
                    start += offset + pos;
                    break;
                }
                offset += l.len();
            }
        }
    }
    let (line, column) = line_col(text, start);
    // The reader has no words for some faults (a control character in a comment).
    let message = if message.is_empty() {
        super::keys::unexpected(text, start)
    } else {
        message
    };
    // Errors of the reader itself come without a serde path: read the key from the text.
    let serde_level = [
        "missing field",
        "unknown field",
        "unknown variant",
        "duplicate",
    ]
    .iter()
    .any(|p| message.starts_with(p));
    let found;
    let key = if key.is_empty() && !serde_level {
        found = super::keys::key_at(text, start).unwrap_or_default();
        found.as_str()
    } else {
        key
    };
    SimError::Parse {
        path: path.to_string(),
        line,
        column,
        message: super::keys::phrase(key, &message),
    }
}

/// The byte position of `key` used as a key (`key = ...`, also inside an inline table) in
/// one line, if any.
pub(crate) fn find_key(line: &str, key: &str) -> Option<usize> {
    if line.trim_start().starts_with('#') || key.is_empty() {
        return None;
    }
    let mut from = 0;
    while let Some(rel) = line.get(from..).and_then(|l| l.find(key)) {
        let pos = from + rel;
        let before_ok = line[..pos]
            .chars()
            .next_back()
            .is_none_or(|c| c.is_whitespace() || c == '{' || c == ',' || c == '.');
        let after_ok = line[pos + key.len()..].trim_start().starts_with('=');
        if before_ok && after_ok {
            return Some(pos);
        }
        from = pos + key.len();
    }
    None
}
