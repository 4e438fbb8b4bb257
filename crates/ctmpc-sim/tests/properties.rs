//! Property tests: parsers never panic on arbitrary input, and they read back what is
//! written; summary statistics are bounded by the data.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;

use ctmpc_sim::series::{parse_series, CsvSource};
use ctmpc_sim::{quantile, Scenario};
use proptest::prelude::*;

fn source(column: usize, header: bool) -> CsvSource {
    CsvSource {
        path: "p.csv".into(),
        column,
        name: None,
        header,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn csv_parser_never_panics(text in "[0-9a-z.,;\\t #\\n-]{0,200}", column in 0usize..4) {
        let _ = parse_series(&text, Path::new("p.csv"), &source(column, false));
        let _ = parse_series(&text, Path::new("p.csv"), &source(column, true));
    }

    #[test]
    fn csv_reads_back_what_was_written(
        rows in proptest::collection::vec((-1e6f64..1e6, -1e6f64..1e6), 1..40),
        sep in prop::sample::select(vec![",", ";", "\t", " "]),
    ) {
        let text: String = std::iter::once(format!("a{sep}b\n"))
            .chain(rows.iter().map(|(a, b)| format!("{a:e}{sep}{b:e}\n")))
            .collect();
        let col1 = parse_series(&text, Path::new("p.csv"), &source(1, true)).unwrap();
        prop_assert_eq!(col1, rows.iter().map(|r| r.1).collect::<Vec<_>>());
    }

    #[test]
    fn scenario_parser_never_panics(text in "[a-z_=\\[\\]{}\\n \"0-9.,]{0,300}") {
        let _ = Scenario::parse(&text, "p.toml", Path::new("."));
    }

    #[test]
    fn a_mutated_scenario_errs_with_a_line_inside_the_file(cut in 0usize..2000) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios");
        let text = std::fs::read_to_string(dir.join("lotka_volterra.toml")).unwrap();
        let cut = cut.min(text.len());
        if text.is_char_boundary(cut) {
            // Drop one character: either still valid, or an error whose line exists.
            let mut t = text.clone();
            if cut < t.len() {
                t.remove(cut);
            }
            if let Err(ctmpc_sim::SimError::Parse { line, column, .. }) =
                Scenario::parse(&t, "p.toml", Path::new("."))
            {
                prop_assert!(line >= 1 && line <= t.lines().count() + 1);
                prop_assert!(column >= 1);
            }
        }
    }

    #[test]
    fn quantiles_lie_within_the_data(v in proptest::collection::vec(-1e9f64..1e9, 1..50), q in 0.0f64..1.0) {
        let x = quantile(&v, q);
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        prop_assert!(x >= lo && x <= hi);
    }
}
