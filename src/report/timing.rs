//! Timing kept out of the committed reports.
//!
//! The benchmark files (`benchmark.json`, `.csv`, `.md`) hold a few measured times
//! (controller update times, QP solve times, wall times) beside deterministic results.
//! Rewriting them on every `bench` would dirty a checkout although nothing but the
//! clock changed. So [`write_unless_only_timing`] leaves an existing file alone when it
//! equals the new text outside the timing fields, and the fresh times always go to
//! [`TIMING_NAME`] (git-ignored), one row per run.
//!
//! Timing fields are those of `tools/compare-reports.py`: a JSON key or CSV column named
//! `wall_seconds` or `setup_seconds` or ending in `_us`; in Markdown, the table columns whose header holds
//! `µs` and the lines mentioning both "wall" and "time".

use std::path::Path;

use crate::error::Error;
use crate::io::write_atomic;

/// File (relative to the output directory) with the timing columns of every benchmark row.
pub const TIMING_NAME: &str = "benchmark-timing.csv";

/// True for a timing key: `wall_seconds`, `setup_seconds` or any name ending in `_us`
/// (microseconds).
pub fn is_timing(key: &str) -> bool {
    key == "wall_seconds" || key == "setup_seconds" || key.ends_with("_us")
}

/// `text` with every timing field removed, by the file's extension (`json`, `csv`, `md`;
/// other files are compared as they are). A file that does not parse is returned as is
/// (so it compares unequal to a well-formed one and gets rewritten).
pub fn strip_timing(ext: &str, text: &str) -> String {
    match ext {
        "json" => strip_json(text).unwrap_or_else(|| text.to_string()),
        "csv" => strip_csv(text).unwrap_or_else(|| text.to_string()),
        "md" => strip_md(text),
        _ => text.to_string(),
    }
}

fn strip_json(text: &str) -> Option<String> {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !is_timing(k));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value = serde_json::from_str(text).ok()?;
    strip(&mut v);
    Some(v.to_string())
}

fn strip_csv(text: &str) -> Option<String> {
    let mut r = csv::ReaderBuilder::new().has_headers(false).from_reader(text.as_bytes());
    let mut keep: Option<Vec<bool>> = None;
    let mut out = String::new();
    for rec in r.records() {
        let rec = rec.ok()?;
        let keep = keep.get_or_insert_with(|| rec.iter().map(|h| !is_timing(h)).collect());
        let cells: Vec<&str> = rec.iter().zip(keep.iter()).filter(|(_, k)| **k).map(|(c, _)| c).collect();
        // Unit separator: cannot occur in the fields.
        out.push_str(&cells.join("\u{1f}"));
        out.push('\n');
    }
    Some(out)
}

fn strip_md(text: &str) -> String {
    let mut out = String::new();
    let mut cols: Vec<usize> = Vec::new();
    for line in text.lines() {
        let lower = line.to_lowercase();
        if lower.contains("wall") && lower.contains("time") {
            continue;
        }
        if line.starts_with('|') {
            let mut cells: Vec<&str> = line.split('|').collect();
            if cells.iter().any(|c| c.contains("µs")) {
                cols = (0..cells.len()).filter(|&i| cells[i].contains("µs")).collect();
            } else if !line.trim().chars().all(|c| "|-: ".contains(c)) {
                for &i in &cols {
                    if i < cells.len() {
                        cells[i] = "T";
                    }
                }
            }
            out.push_str(&cells.join("|"));
        } else {
            if line.trim().is_empty() {
                cols.clear();
            }
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

/// Writes `text` to `path` (atomically) unless the file exists and equals `text`
/// outside the timing fields ([`strip_timing`] by the file's extension). Returns
/// whether it wrote.
pub fn write_unless_only_timing(path: &Path, text: &str) -> Result<bool, Error> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    if let Ok(old) = std::fs::read_to_string(path) {
        if old == text || strip_timing(ext, &old) == strip_timing(ext, text) {
            return Ok(false);
        }
    }
    write_atomic(path, text.as_bytes())?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_timing_keys_are_ignored_but_values_are_not() {
        let a = r#"{"rows": [{"ssi": 0.5, "update_time_median_us": 0.2, "wall_seconds": 0.01}]}"#;
        let b = r#"{"rows": [{"ssi": 0.5, "update_time_median_us": 0.3, "wall_seconds": 0.02}]}"#;
        let c = r#"{"rows": [{"ssi": 0.6, "update_time_median_us": 0.2, "wall_seconds": 0.01}]}"#;
        assert_eq!(strip_timing("json", a), strip_timing("json", b));
        assert_ne!(strip_timing("json", a), strip_timing("json", c));
    }

    #[test]
    fn csv_timing_columns_are_ignored_with_quoted_fields() {
        let a = "scenario,reason,qp_solve_time_max_us,ssi\nx,\"a, b\",1.5,0.1\n";
        let b = "scenario,reason,qp_solve_time_max_us,ssi\nx,\"a, b\",9.5,0.1\n";
        let c = "scenario,reason,qp_solve_time_max_us,ssi\nx,\"a, c\",1.5,0.1\n";
        assert_eq!(strip_timing("csv", a), strip_timing("csv", b));
        assert_ne!(strip_timing("csv", a), strip_timing("csv", c));
    }

    #[test]
    fn md_microsecond_columns_and_wall_time_lines_are_ignored() {
        let a = "| c | ssi | update median (µs) |\n|---|---:|---:|\n| pid | 0.1 | 0.20 |\n\nTotal wall time: 3.1 s\n";
        let b = "| c | ssi | update median (µs) |\n|---|---:|---:|\n| pid | 0.1 | 0.27 |\n\nTotal wall time: 2.9 s\n";
        let c = "| c | ssi | update median (µs) |\n|---|---:|---:|\n| pid | 0.2 | 0.20 |\n\nTotal wall time: 3.1 s\n";
        assert_eq!(strip_timing("md", a), strip_timing("md", b));
        assert_ne!(strip_timing("md", a), strip_timing("md", c));
    }
}
