//! Number and text formatting shared by the Markdown tables and the plots.

/// A number for the tables: `digits` decimals; `∞` for +∞, `–` for other non-finite values.
pub(crate) fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else if x > 0.0 {
        "∞".into()
    } else {
        "–".into()
    }
}

/// A tracking error (dimensionless) in % with sign and 3 decimals; `–` without a set-point.
pub(crate) fn percent(e: Option<f64>) -> String {
    e.map(|e| format!("{:+.3}", 100.0 * e)).unwrap_or_else(|| "–".into())
}

/// Text made safe for a Markdown table cell.
pub(crate) fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}
