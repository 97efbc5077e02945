//! Number and text formatting shared by the Markdown tables and the plots.

/// `x` with `digits` decimals, without the sign of a value that rounds to zero
/// (`-0.0000` is `0.0000`).
pub fn fixed(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// A number for the tables: `digits` decimals ([`fixed`]); `∞` for +∞, `–` for other
/// non-finite values.
pub fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        fixed(x, digits)
    } else if x > 0.0 {
        "∞".into()
    } else {
        "–".into()
    }
}

/// A tracking error (dimensionless) in % with sign and 3 decimals; `–` without a set-point.
pub(crate) fn percent(e: Option<f64>) -> String {
    e.map(|e| match format!("{:+.3}", 100.0 * e) {
        z if z == "-0.000" => "+0.000".to_string(),
        s => s,
    })
    .unwrap_or_else(|| "–".into())
}

/// Text made safe for a Markdown table cell.
pub(crate) fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}
