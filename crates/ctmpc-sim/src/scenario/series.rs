//! Recorded disturbance series from CSV files.
//!
//! The format is deliberately small: one record per line, fields separated by commas,
//! semicolons, tabs or spaces; blank lines and lines starting with `#` are skipped; an
//! optional header line names the columns. A one-column file is simply one value per line.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::SimError;

/// Where a recorded series comes from: a column of a CSV file.
///
/// ```toml
/// csv = { path = "nu.csv", column = 1, header = true }
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvSource {
    /// The file; a relative path is taken relative to the scenario file's folder.
    pub path: PathBuf,
    /// The 0-based column to read (default 0). Ignored when `name` is given.
    #[serde(default)]
    pub column: usize,
    /// The column's name in the header line (implies `header = true`).
    #[serde(default)]
    pub name: Option<String>,
    /// Whether the first non-comment line is a header (default `false`).
    #[serde(default)]
    pub header: bool,
}

impl CsvSource {
    /// Read the series, resolving a relative path against `base` (the scenario's folder).
    ///
    /// # Errors
    /// [`SimError::Io`] when the file cannot be read, [`SimError::Csv`] naming the line of a
    /// malformed value or a missing column.
    pub fn read(&self, base: &Path) -> Result<Vec<f64>, SimError> {
        let path = if self.path.is_absolute() {
            self.path.clone()
        } else {
            base.join(&self.path)
        };
        let text = std::fs::read_to_string(&path).map_err(|e| SimError::io("read", &path, e))?;
        parse_series(&text, &path, self)
    }
}

/// Split one CSV line into fields (commas, semicolons, tabs or runs of spaces).
fn fields(line: &str) -> Vec<&str> {
    if line.contains([',', ';', '\t']) {
        line.split([',', ';', '\t']).map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// Parse a series from CSV text (see the module doc for the format). `path` is only used
/// in error messages.
///
/// # Errors
/// [`SimError::Csv`] naming the 1-based line of a value that is not a finite number, a line
/// with too few columns, or a header without the requested column name; also when the file
/// holds no value at all.
pub fn parse_series(text: &str, path: &Path, source: &CsvSource) -> Result<Vec<f64>, SimError> {
    let csv_err = |line: usize, reason: String| SimError::Csv {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut column = source.column;
    let mut expect_header = source.header || source.name.is_some();
    let mut values = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f = fields(line);
        if expect_header {
            expect_header = false;
            if let Some(name) = &source.name {
                column = f.iter().position(|h| h == name).ok_or_else(|| {
                    csv_err(
                        line_no,
                        format!(
                            "header has no column named `{name}` (columns: {})",
                            f.join(", ")
                        ),
                    )
                })?;
            }
            continue;
        }
        let Some(field) = f.get(column) else {
            return Err(csv_err(
                line_no,
                format!(
                    "has {} column(s) but column {column} (0-based) was asked for",
                    f.len()
                ),
            ));
        };
        let v: f64 = field.parse().map_err(|_| {
            csv_err(
                line_no,
                format!("`{field}` in column {column} is not a number"),
            )
        })?;
        if !v.is_finite() {
            return Err(csv_err(
                line_no,
                format!("`{field}` in column {column} is not a finite number"),
            ));
        }
        values.push(v);
    }
    if values.is_empty() {
        return Err(csv_err(0, "holds no values".into()));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src(column: usize, header: bool, name: Option<&str>) -> CsvSource {
        CsvSource {
            path: "x.csv".into(),
            column,
            name: name.map(String::from),
            header,
        }
    }

    #[test]
    fn one_value_per_line_with_comments() {
        let v = parse_series(
            "# nu\n0.1\n\n-2e-1\n 3 \n",
            Path::new("x.csv"),
            &src(0, false, None),
        )
        .unwrap();
        assert_eq!(v, vec![0.1, -0.2, 3.0]);
    }

    #[test]
    fn columns_by_index_and_name() {
        let text = "k,nu,other\n0,0.5,9\n1;0.25;9\n2\t0.125\t9\n";
        let by_name = parse_series(text, Path::new("x.csv"), &src(0, false, Some("nu"))).unwrap();
        assert_eq!(by_name, vec![0.5, 0.25, 0.125]);
        let by_index = parse_series(text, Path::new("x.csv"), &src(2, true, None)).unwrap();
        assert_eq!(by_index, vec![9.0, 9.0, 9.0]);
    }

    #[test]
    fn malformed_line_is_named() {
        let err =
            parse_series("0.1\n0.2\nabc\n", Path::new("nu.csv"), &src(0, false, None)).unwrap_err();
        match &err {
            SimError::Csv { line, reason, .. } => {
                assert_eq!(*line, 3);
                assert!(reason.contains("abc"), "{reason}");
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(err.to_string().starts_with("nu.csv:3:"), "{err}");
    }

    #[test]
    fn missing_column_and_nan_and_empty() {
        let e = parse_series("1,2\n3\n", Path::new("a.csv"), &src(1, false, None)).unwrap_err();
        assert!(matches!(e, SimError::Csv { line: 2, .. }), "{e}");
        let e = parse_series("1\nNaN\n", Path::new("a.csv"), &src(0, false, None)).unwrap_err();
        assert!(matches!(e, SimError::Csv { line: 2, .. }), "{e}");
        let e = parse_series("# only\n", Path::new("a.csv"), &src(0, false, None)).unwrap_err();
        assert!(e.to_string().contains("no values"), "{e}");
        let e =
            parse_series("a,b\n1,2\n", Path::new("a.csv"), &src(0, false, Some("nu"))).unwrap_err();
        assert!(matches!(e, SimError::Csv { line: 1, .. }), "{e}");
    }
}
