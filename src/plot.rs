//! The one plot stack: SVG drawing with plotters' SVG backend, used by `analysis/`
//! (stability maps, sweep heat maps) and `report/` (benchmark and paper figures).
//! Pure drawing: series, grids, panels; no knowledge of scenarios or benchmarks. Every
//! function returns the SVG text; callers write it (atomically) where they want.
//!
//! - [`line_plot_svg`]: any number of [`Series`] (solid or dashed) on one axes;
//! - [`heat_map_svg`]: a value on a 2-parameter grid ([`HeatMap`]), continuous viridis
//!   colour bar or discrete classes, overlay curves (e.g. a stability boundary);
//! - [`small_multiples_svg`]: one panel per curve set, all on the same axes, with an
//!   optional shaded x-interval per panel ([`SmallMultiples`]);
//! - [`category_grid_svg`]: a table of coloured cells with text, rows x columns of
//!   names, one colour per class ([`CategoryGrid`]);
//! - [`stacked_plot_svg`]: panels on top of each other sharing the x axis, each with its
//!   own y axis ([`StackPanel`]), e.g. the speeds, torques and modes of one run.
//!
//! Dense curves: a series with more than [`ENVELOPE_DENSITY`] points per pixel column of
//! its plot (a fast oscillation, which as a polyline renders as a solid band) is drawn as
//! its envelope: per pixel column the min and max of its points (joined to the previous
//! column's last point, so steep edges stay connected), filled translucent and outlined,
//! so the reader sees the amplitude at every instant.
//!
//! Text: no font library is linked. plotters estimates label widths ("naive" layout)
//! and the SVG carries `<text>` elements the viewer renders with its own sans-serif
//! font; layouts here leave room for a wide font (0.62 em per character). plotters
//! writes `font-size` = requested size / 1.24: a size of 15 is a 12.1 px font.
//!
//! Output is deterministic: coordinates are integer pixels and the document depends
//! only on the data. Dashed lines: plotters' own dashed series emits one element per
//! dash; instead a dashed series is drawn as one polyline with a marker opacity that
//! is rewritten into `stroke-dasharray` afterwards, so a dashed trace of thousands of
//! points stays one `<polyline>`.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{Error, InputError};

/// An RGB colour.
pub type Rgb = (u8, u8, u8);
/// Black.
pub const BLACK_RGB: Rgb = (0, 0, 0);
/// Grey of "no data" cells (NaN values of a [`HeatGrid`]).
pub const NO_DATA: Rgb = (215, 215, 215);
/// Colour of +∞ cells of a continuous [`HeatGrid`] (a value that is undefined for a
/// reason the caller states, e.g. a finished run whose metric is infinite): reddish
/// purple of Okabe and Ito, outside viridis and distinct from [`NO_DATA`].
pub const INFINITE: Rgb = (204, 121, 167);

/// Opacity that marks a dashed line (rewritten into `stroke-dasharray`).
const DASH_ALPHA: f64 = 0.998;
const DASH_MARK: &str = "opacity=\"0.998\"";
const DASH_ATTR: &str = "opacity=\"1\" stroke-dasharray=\"7 4\"";
/// Default figure size, px.
pub const SIZE: (u32, u32) = (960, 560);
const FONT: &str = "sans-serif";

/// Ten distinguishable colours (Tableau 10), cycled.
pub fn palette(k: usize) -> Rgb {
    const P: [Rgb; 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    P[k % P.len()]
}

/// Viridis colour map, `t` in [0, 1] (clamped; NaN gives the low end).
pub fn viridis(t: f64) -> Rgb {
    const V: [Rgb; 9] = [
        (68, 1, 84),
        (71, 45, 123),
        (59, 82, 139),
        (44, 114, 142),
        (33, 145, 140),
        (40, 174, 128),
        (94, 201, 98),
        (173, 220, 48),
        (253, 231, 37),
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (V.len() - 1) as f64;
    let i = (x.floor() as usize).min(V.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    (mix(V[i].0, V[i + 1].0), mix(V[i].1, V[i + 1].1), mix(V[i].2, V[i + 1].2))
}

/// Black or white, whichever reads better on `bg`.
pub fn text_on(bg: Rgb) -> Rgb {
    let lum = 0.299 * bg.0 as f64 + 0.587 * bg.1 as f64 + 0.114 * bg.2 as f64;
    if lum < 140.0 {
        (255, 255, 255)
    } else {
        BLACK_RGB
    }
}

/// A name made safe for a file name: letters, digits, `-`, `_`, `.` kept, others `_`.
pub fn file_safe(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    if s.is_empty() || s.starts_with('.') {
        format!("_{s}")
    } else {
        s
    }
}

/// Tick label: `0`, up to 4 decimals without trailing zeros, or 3-digit scientific
/// notation outside [1e-3, 1e6].
pub fn fmt_tick(x: f64) -> String {
    if x == 0.0 || x.abs() < 1e-12 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e6).contains(&a) {
        format!("{x:.2e}")
    } else {
        let s = format!("{x:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Estimated width of `text` at plotters size `size`, px (0.62 em per character of
/// the rendered font, which is size / 1.24 px).
fn text_w(text: &str, size: u32) -> i32 {
    (text.chars().count() as f64 * 0.62 * size as f64 / 1.24).ceil() as i32
}

/// The points (x_i, y_i) of two equally long columns (e.g. time and a speed).
pub fn xy(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().copied().zip(y.iter().copied()).collect()
}

/// One curve of a plot (or an overlay of a [`HeatMap`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; empty: no legend entry.
    pub label: String,
    /// Points (x, y). Non-finite points break the line.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: Rgb,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// Stroke width, px.
    pub width: u32,
}

impl Series {
    /// A solid black line of width 1.
    pub fn line(label: &str, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.to_string(), points, color: BLACK_RGB, dashed: false, width: 1 }
    }
    /// With colour `c`.
    pub fn color(mut self, c: Rgb) -> Self {
        self.color = c;
        self
    }
    /// Dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
    /// With stroke width `w` px.
    pub fn width(mut self, w: u32) -> Self {
        self.width = w.max(1);
        self
    }

    fn style(&self) -> ShapeStyle {
        let (r, g, b) = self.color;
        let alpha = if self.dashed { DASH_ALPHA } else { 1.0 };
        ShapeStyle { color: RGBAColor(r, g, b, alpha), filled: false, stroke_width: self.width }
    }

    /// The polyline pieces inside the box: segments between consecutive finite points
    /// clipped to the box (Liang-Barsky), so a curve leaving the plot ends exactly on
    /// its edge; a non-finite point or a segment wholly outside breaks the line.
    fn segments(&self, bx: (f64, f64), by: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
        let flush = |cur: &mut Vec<(f64, f64)>, out: &mut Vec<Vec<(f64, f64)>>| {
            if !cur.is_empty() {
                out.push(std::mem::take(cur));
            }
        };
        for w in self.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            if !(finite(&a) && finite(&b)) {
                flush(&mut cur, &mut out);
                continue;
            }
            match clip_segment(a, b, bx, by) {
                Some((ca, cb)) => {
                    if cur.last() != Some(&ca) {
                        flush(&mut cur, &mut out);
                        cur.push(ca);
                    }
                    cur.push(cb);
                    if cb != b {
                        flush(&mut cur, &mut out);
                    }
                }
                None => flush(&mut cur, &mut out),
            }
        }
        flush(&mut cur, &mut out);
        out
    }
}

/// Liang-Barsky clipping of the segment a-b to the box [bx.0, bx.1] x [by.0, by.1].
fn clip_segment(a: (f64, f64), b: (f64, f64), bx: (f64, f64), by: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - bx.0), (dx, bx.1 - a.0), (-dy, a.1 - by.0), (dy, by.1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

fn plot_err(title: &str, e: impl std::fmt::Display) -> Error {
    Error::Io { path: format!("plot `{title}`"), source: std::io::Error::other(e.to_string()) }
}

/// Draws with `f` on a white SVG canvas of `size` px and returns the document (dash
/// markers rewritten); a drawing error names the plot `title`.
fn render(size: (u32, u32), title: &str, f: impl FnOnce(&Area<'_>) -> DrawResult) -> Result<String, Error> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).and_then(|_| f(&root)).and_then(|_| root.present()).map_err(|e| plot_err(title, e))?;
    }
    Ok(buf.replace(DASH_MARK, DASH_ATTR))
}

/// Range of finite values with padding; degenerate or empty ranges are widened.
fn span(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if lo == 0.0 { 0.5 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * pad;
    (lo - d, hi + d)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

fn text_style(size: u32, color: Rgb, h: HPos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, size).into_font(),
        color: RGBColor(color.0, color.1, color.2).to_backend_color(),
        pos: Pos::new(h, VPos::Center),
    }
}

/// Centred title (and subtitle) lines at the top of `area`.
fn draw_header(area: &Area<'_>, title: &str, subtitle: &str) -> DrawResult {
    let w = area.dim_in_pixel().0 as i32;
    area.draw(&Text::new(title.to_string(), (w / 2, 16), text_style(19, BLACK_RGB, HPos::Center)))?;
    if !subtitle.is_empty() {
        area.draw(&Text::new(subtitle.to_string(), (w / 2, 36), text_style(14, (68, 68, 68), HPos::Center)))?;
    }
    Ok(())
}

/// A legend sample of `s` (a short line) with its label at pixel (x, y) of `area`;
/// returns the x after the entry.
fn legend_entry(area: &Area<'_>, s: &Series, (x, y): (i32, i32)) -> Result<i32, DrawingAreaErrorKind<std::io::Error>> {
    area.draw(&PathElement::new(vec![(x, y), (x + 26, y)], s.style()))?;
    area.draw(&Text::new(s.label.clone(), (x + 32, y), text_style(14, BLACK_RGB, HPos::Left)))?;
    Ok(x + 32 + text_w(&s.label, 14) + 22)
}

/// Points per pixel column above which a series is drawn as its min/max envelope.
pub const ENVELOPE_DENSITY: usize = 3;

/// Fill opacity of an envelope (not [`DASH_ALPHA`]).
const ENVELOPE_ALPHA: f64 = 0.3;

/// The min/max envelope of `points` over `columns` pixel columns of the box: (column
/// centre x, min y, max y) for every column holding a point, each range extended to the
/// previous column's last point; y clamped to the box. `None` when the series is not
/// denser than [`ENVELOPE_DENSITY`] points per column.
pub fn envelope(points: &[(f64, f64)], columns: usize, bx: (f64, f64), by: (f64, f64)) -> Option<Vec<(f64, f64, f64)>> {
    let columns = columns.max(1);
    let inside: Vec<(f64, f64)> =
        points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite() && p.0 >= bx.0 && p.0 <= bx.1).collect();
    if inside.len() <= ENVELOPE_DENSITY * columns || bx.1 <= bx.0 {
        return None;
    }
    let dx = (bx.1 - bx.0) / columns as f64;
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    let (mut col, mut lo, mut hi) = (usize::MAX, 0.0f64, 0.0f64);
    let mut prev_last: Option<f64> = None;
    let mut last = 0.0;
    let flush = |out: &mut Vec<(f64, f64, f64)>, col: usize, lo: f64, hi: f64| {
        if col != usize::MAX {
            out.push((bx.0 + (col as f64 + 0.5) * dx, lo.clamp(by.0, by.1), hi.clamp(by.0, by.1)));
        }
    };
    for &(x, y) in &inside {
        let c = (((x - bx.0) / dx) as usize).min(columns - 1);
        if c != col {
            flush(&mut out, col, lo, hi);
            if col != usize::MAX {
                prev_last = Some(last);
            }
            col = c;
            lo = prev_last.map_or(y, |p| p.min(y));
            hi = prev_last.map_or(y, |p| p.max(y));
        }
        lo = lo.min(y);
        hi = hi.max(y);
        last = y;
    }
    flush(&mut out, col, lo, hi);
    Some(out)
}

/// Draws `series` clipped to the box `xr` x `yr` (dense ones as their [`envelope`]);
/// with `legend` = Some(font size, px), the labelled ones in a legend box at the upper right.
fn draw_series<'b: 'a, 'a>(
    chart: &mut Chart<'a, 'b>,
    series: &[Series],
    (xr, yr): ((f64, f64), (f64, f64)),
    legend: Option<u32>,
) -> DrawResult {
    let columns = chart.plotting_area().dim_in_pixel().0 as usize;
    for s in series {
        let style = s.style();
        if let Some(env) = envelope(&s.points, columns, xr, yr) {
            let (r, g, b) = s.color;
            let upper: Vec<(f64, f64)> = env.iter().map(|e| (e.0, e.2)).collect();
            let lower: Vec<(f64, f64)> = env.iter().map(|e| (e.0, e.1)).collect();
            let mut ring = upper.clone();
            ring.extend(lower.iter().rev());
            let fill = RGBAColor(r, g, b, if s.dashed { ENVELOPE_ALPHA / 2.0 } else { ENVELOPE_ALPHA }).filled();
            chart.draw_series(std::iter::once(Polygon::new(ring, fill)))?;
            let anno = chart.draw_series([upper, lower].into_iter().map(|line| PathElement::new(line, style)))?;
            if legend.is_some() && !s.label.is_empty() {
                anno.label(s.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
            continue;
        }
        let segs = s.segments(xr, yr);
        let anno =
            chart.draw_series(segs.into_iter().filter(|s| s.len() > 1).map(|seg| PathElement::new(seg, style)))?;
        if legend.is_some() && !s.label.is_empty() {
            anno.label(s.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
    }
    if let Some(font) = legend.filter(|_| series.iter().any(|s| !s.label.is_empty())) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, font))
            .draw()?;
    }
    Ok(())
}

/// A line plot of `series` at `size` px. Axis ranges cover every finite point (y
/// padded by 5%). Series with an empty label have no legend entry; a series with no
/// points only adds its legend entry (e.g. "surface speed (dashed)").
pub fn line_plot_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    size: (u32, u32),
) -> Result<String, Error> {
    let pts = || series.iter().flat_map(|s| s.points.iter());
    let xr = span(pts().filter(|p| p.1.is_finite()).map(|p| p.0), 0.0);
    let yr = span(pts().filter(|p| p.0.is_finite()).map(|p| p.1), 0.05);
    render(size, title, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 19))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(74)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&|v| fmt_tick(*v))
            .y_label_formatter(&|v| fmt_tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .draw()?;
        draw_series(&mut chart, series, (xr, yr), Some(14))
    })
}

// ---------------------------------------------------------------------------------
// Heat map on a numeric grid.

/// A value on a 2-parameter grid.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatGrid {
    /// Cell centres along x (increasing), nx.
    pub x: Vec<f64>,
    /// Cell centres along y (increasing), ny.
    pub y: Vec<f64>,
    /// Values, row-major in y: `values[j * nx + i]` at `(x[i], y[j])`. NaN: no data
    /// ([`NO_DATA`] grey); +∞ on a continuous scale: [`INFINITE`].
    pub values: Vec<f64>,
    /// Name of the value (colour-bar or legend title).
    pub value_label: String,
    /// Colour range; `None`: the finite values' min and max.
    pub range: Option<(f64, f64)>,
    /// Discrete classes instead of a continuous scale: value `k` (rounded) is drawn
    /// in `classes[k].1` and the legend lists `classes[k].0`. Empty: continuous
    /// viridis scale with a colour bar.
    pub classes: Vec<(String, Rgb)>,
}

/// A [`HeatGrid`] with its title, axes and overlays, for [`heat_map_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    /// Title (first line).
    pub title: String,
    /// Second line under the title; empty: none.
    pub subtitle: String,
    /// x axis name.
    pub x_label: String,
    /// y axis name.
    pub y_label: String,
    /// The cells.
    pub grid: HeatGrid,
    /// Curves drawn over the cells (clipped to the grid); labelled ones are listed in
    /// the footer legend.
    pub overlay: Vec<Series>,
    /// Footer lines (small grey text).
    pub notes: Vec<String>,
    /// Figure size, px.
    pub size: (u32, u32),
}

/// Cell edges from centres (midpoints; half a spacing beyond the ends).
fn edges(c: &[f64]) -> Vec<f64> {
    match c.len() {
        0 => vec![],
        1 => {
            let d = if c[0] == 0.0 { 0.5 } else { 0.05 * c[0].abs() };
            vec![c[0] - d, c[0] + d]
        }
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(c[0] - (c[1] - c[0]) / 2.0);
            for i in 0..n - 1 {
                e.push((c[i] + c[i + 1]) / 2.0);
            }
            e.push(c[n - 1] + (c[n - 1] - c[n - 2]) / 2.0);
            e
        }
    }
}

/// The heat map as SVG: one filled cell per grid point (runs of equal colour along y
/// merged into one rectangle, so class maps of 10^6 points stay small), a colour bar
/// (or a class legend) on the right, overlay curves clipped to the grid, and a footer
/// with the overlay legend and the notes. A value count other than nx·ny is an
/// [`InputError`].
pub fn heat_map_svg(h: &HeatMap) -> Result<String, Error> {
    let grid = &h.grid;
    let (nx, ny) = (grid.x.len(), grid.y.len());
    if nx == 0 || ny == 0 || grid.values.len() != nx * ny {
        return Err(InputError::file(
            h.title.clone(),
            format!("heat map: {} values for a {nx} x {ny} grid (need nx·ny > 0)", grid.values.len()),
        )
        .into());
    }
    let (ex, ey) = (edges(&grid.x), edges(&grid.y));
    let xr = (ex[0], ex[nx]);
    let yr = (ey[0], ey[ny]);
    let (vlo, vhi) = grid.range.unwrap_or_else(|| span(grid.values.iter().copied(), 0.0));
    let vhi = if vhi > vlo { vhi } else { vlo + 1.0 };
    let color_of = |v: f64| -> Rgb {
        if v == f64::INFINITY && grid.classes.is_empty() {
            return INFINITE;
        }
        if !v.is_finite() {
            return NO_DATA;
        }
        if grid.classes.is_empty() {
            viridis((v - vlo) / (vhi - vlo))
        } else {
            let k = v.round();
            if k >= 0.0 && (k as usize) < grid.classes.len() {
                grid.classes[k as usize].1
            } else {
                NO_DATA
            }
        }
    };
    let labelled: Vec<&Series> = h.overlay.iter().filter(|s| !s.label.is_empty()).collect();
    let footer_lines = usize::from(!labelled.is_empty()) + h.notes.len();
    let size = h.size;
    let side_w = 190u32.min(size.0 / 3);
    let footer_h = 8 + 19 * footer_lines as u32;
    render(size, &h.title, |root| {
        let (head, rest) = root.split_vertically(if h.subtitle.is_empty() { 34 } else { 52 });
        draw_header(&head, &h.title, &h.subtitle)?;
        let (body, foot) = rest.split_vertically(rest.dim_in_pixel().1.saturating_sub(footer_h));
        let (main, side) = body.split_horizontally(size.0 - side_w);
        let mut chart = ChartBuilder::on(&main)
            .margin(10)
            .margin_right(16)
            .x_label_area_size(48)
            .y_label_area_size(84)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(h.x_label.as_str())
            .y_desc(h.y_label.as_str())
            .x_label_formatter(&|v| fmt_tick(*v))
            .y_label_formatter(&|v| fmt_tick(*v))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .draw()?;
        let mut cells = Vec::new();
        for i in 0..nx {
            let mut j = 0;
            while j < ny {
                let c = color_of(grid.values[j * nx + i]);
                let mut k = j + 1;
                while k < ny && color_of(grid.values[k * nx + i]) == c {
                    k += 1;
                }
                cells.push(Rectangle::new([(ex[i], ey[j]), (ex[i + 1], ey[k])], RGBColor(c.0, c.1, c.2).filled()));
                j = k;
            }
        }
        chart.draw_series(cells)?;
        draw_series(&mut chart, &h.overlay, (xr, yr), None)?; // its legend is in the footer
                                                              // The frame over the cells.
        chart.plotting_area().draw(&Rectangle::new([(xr.0, yr.0), (xr.1, yr.1)], BLACK.stroke_width(1)))?;

        let top = 10;
        let style = text_style(14, BLACK_RGB, HPos::Left);
        side.draw(&Text::new(grid.value_label.clone(), (4, top + 6), style.clone()))?;
        if grid.classes.is_empty() {
            let (bar_area, _) = side.margin(top as u32 + 22, 48 + 10 + 22, 4, 0).split_horizontally(26 + 76);
            let mut bar = ChartBuilder::on(&bar_area)
                .margin_top(0)
                .margin_bottom(0)
                .set_label_area_size(LabelAreaPosition::Right, 76)
                .build_cartesian_2d(0.0..1.0, vlo..vhi)?;
            bar.configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .set_all_tick_mark_size(5)
                .y_label_formatter(&|v| fmt_tick(*v))
                .label_style((FONT, 13))
                .draw()?;
            let n = 64;
            bar.draw_series((0..n).map(|k| {
                let a = vlo + (vhi - vlo) * k as f64 / n as f64;
                let b = vlo + (vhi - vlo) * (k + 1) as f64 / n as f64;
                let (r, g, bl) = viridis((k as f64 + 0.5) / n as f64);
                Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
            }))?;
        } else {
            // Only the classes that occur (no legend entry without a cell).
            let used = grid
                .classes
                .iter()
                .enumerate()
                .filter(|(k, _)| grid.values.iter().any(|v| v.is_finite() && v.round() == *k as f64));
            for (k, (_, (label, (r, g, b)))) in used.enumerate() {
                let y = top + 32 + 24 * k as i32;
                side.draw(&Rectangle::new([(4, y - 8), (20, y + 8)], RGBColor(*r, *g, *b).filled()))?;
                side.draw(&Rectangle::new([(4, y - 8), (20, y + 8)], BLACK.stroke_width(1)))?;
                side.draw(&Text::new(label.clone(), (27, y), style.clone()))?;
            }
        }

        let mut y = 12;
        if !labelled.is_empty() {
            let mut x = 10;
            for s in &labelled {
                x = legend_entry(&foot, s, (x, y))?;
            }
            y += 19;
        }
        for n in &h.notes {
            foot.draw(&Text::new(n.clone(), (10, y), text_style(13, (68, 68, 68), HPos::Left)))?;
            y += 19;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------
// Small multiples.

/// One panel of [`SmallMultiples`].
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Panel title (one line).
    pub title: String,
    /// Curves (their labels are not shown: the figure legend explains the styles).
    pub series: Vec<Series>,
    /// x interval shaded light grey behind the curves (e.g. a metrics window).
    pub shade: Option<(f64, f64)>,
    /// Text shown in the middle of the panel (e.g. "n/a" when there is no curve).
    pub note: String,
}

/// A grid of panels sharing one x range and one y range, for [`small_multiples_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct SmallMultiples {
    /// Figure title.
    pub title: String,
    /// x axis name (under the bottom row).
    pub x_label: String,
    /// y axis name (left of the left column).
    pub y_label: String,
    /// Panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row (>= 1).
    pub columns: usize,
    /// Figure legend above the panels: a sample of each series style with its label
    /// (points ignored).
    pub legend: Vec<Series>,
    /// Legend text of the shaded interval; empty: no entry.
    pub shade_label: String,
    /// A line of small text under the x label (e.g. what has no panel); empty: none.
    pub footer: String,
    /// Figure width, px; the height follows from the rows.
    pub width: u32,
    /// Height of one panel, px.
    pub panel_height: u32,
}

/// Small multiples as SVG: every panel on the same axes (the finite points of all
/// panels, y padded by 5%), the legend on top.
pub fn small_multiples_svg(sm: &SmallMultiples) -> Result<String, Error> {
    let cols = sm.columns.max(1);
    let rows = sm.panels.len().div_ceil(cols).max(1);
    let pts = || sm.panels.iter().flat_map(|p| p.series.iter().flat_map(|s| s.points.iter()));
    let xr = span(pts().filter(|p| p.1.is_finite()).map(|p| p.0), 0.0);
    let yr = span(pts().filter(|p| p.0.is_finite()).map(|p| p.1), 0.05);
    let (head_h, left_w) = (66u32, 24u32);
    let foot_h = if sm.footer.is_empty() { 30 } else { 50 };
    let size = (sm.width, head_h + rows as u32 * sm.panel_height + foot_h);
    render(size, &sm.title, |root| {
        let (head, rest) = root.split_vertically(head_h);
        draw_header(&head, &sm.title, "")?;
        // Legend line.
        let mut x = 12;
        for s in &sm.legend {
            x = legend_entry(&head, s, (x, 48))?;
        }
        if !sm.shade_label.is_empty() {
            head.draw(&Rectangle::new([(x, 41), (x + 26, 55)], RGBColor(226, 226, 226).filled()))?;
            head.draw(&Text::new(sm.shade_label.clone(), (x + 32, 48), text_style(14, BLACK_RGB, HPos::Left)))?;
        }
        let (grid_area, foot) = rest.split_vertically(rows as u32 * sm.panel_height);
        let (ylab, panels_area) = grid_area.split_horizontally(left_w);
        let (yw, yh) = ylab.dim_in_pixel();
        let rot = TextStyle::from((FONT, 15).into_font().transform(FontTransform::Rotate270))
            .pos(Pos::new(HPos::Center, VPos::Center));
        ylab.draw(&Text::new(sm.y_label.clone(), (yw as i32 / 2, yh as i32 / 2), rot))?;
        let fw = foot.dim_in_pixel().0 as i32;
        foot.draw(&Text::new(sm.x_label.clone(), (fw / 2, 10), text_style(15, BLACK_RGB, HPos::Center)))?;
        if !sm.footer.is_empty() {
            foot.draw(&Text::new(sm.footer.clone(), (12, 34), text_style(14, (68, 68, 68), HPos::Left)))?;
        }
        let cells = panels_area.split_evenly((rows, cols));
        for (p, area) in sm.panels.iter().zip(cells.iter()) {
            let mut chart = ChartBuilder::on(area)
                .caption(p.title.as_str(), (FONT, 15))
                .margin(6)
                .margin_right(22)
                .x_label_area_size(26)
                .y_label_area_size(52)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
            chart
                .configure_mesh()
                .x_labels(6)
                .y_labels(5)
                .max_light_lines(0)
                .bold_line_style(RGBColor(236, 236, 236))
                .x_label_formatter(&|v| fmt_tick(*v))
                .y_label_formatter(&|v| fmt_tick(*v))
                .label_style((FONT, 14))
                .draw()?;
            if let Some((a, b)) = p.shade {
                let (a, b) = (a.max(xr.0), b.min(xr.1));
                if b > a {
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(a, yr.0), (b, yr.1)],
                        RGBColor(226, 226, 226).mix(0.7).filled(),
                    )))?;
                }
            }
            draw_series(&mut chart, &p.series, (xr, yr), None)?;
            if !p.note.is_empty() {
                let pa = chart.plotting_area();
                let (w, h) = pa.dim_in_pixel();
                let base = pa.get_base_pixel();
                let ab = area.get_base_pixel();
                let centre = (base.0 - ab.0 + w as i32 / 2, base.1 - ab.1 + h as i32 / 2);
                area.draw(&Text::new(p.note.clone(), centre, text_style(15, (90, 90, 90), HPos::Center)))?;
            }
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------
// Stacked panels with a shared x axis.

/// One panel of [`stacked_plot_svg`]: its own y axis and curves.
#[derive(Debug, Clone, PartialEq)]
pub struct StackPanel {
    /// y axis name.
    pub y_label: String,
    /// Curves; labelled ones are listed in the panel's legend.
    pub series: Vec<Series>,
}

/// Panels stacked vertically, sharing the x range of all their finite points (each y
/// range its own, padded by 5%), the x label under the bottom panel; `size` is the
/// whole figure.
pub fn stacked_plot_svg(title: &str, x_label: &str, panels: &[StackPanel], size: (u32, u32)) -> Result<String, Error> {
    let pts = || panels.iter().flat_map(|p| p.series.iter().flat_map(|s| s.points.iter()));
    let xr = span(pts().filter(|p| p.1.is_finite()).map(|p| p.0), 0.0);
    render(size, title, |root| {
        let (head, body) = root.split_vertically(34);
        draw_header(&head, title, "")?;
        let areas = body.split_evenly((panels.len().max(1), 1));
        for (k, (p, area)) in panels.iter().zip(areas.iter()).enumerate() {
            let yr = span(p.series.iter().flat_map(|s| s.points.iter()).filter(|q| q.0.is_finite()).map(|q| q.1), 0.05);
            let bottom = k + 1 == panels.len();
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .margin_right(18)
                .x_label_area_size(if bottom { 44 } else { 22 })
                .y_label_area_size(74)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(p.y_label.as_str())
                .x_label_formatter(&|v| fmt_tick(*v))
                .y_label_formatter(&|v| fmt_tick(*v))
                .light_line_style(RGBColor(238, 238, 238))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14));
            if bottom {
                mesh.x_desc(x_label);
            }
            mesh.draw()?;
            draw_series(&mut chart, &p.series, (xr, yr), Some(13))?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------
// Category grid (a coloured table).

/// One cell of a [`CategoryGrid`].
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Index into [`CategoryGrid::classes`] (its colour); out of range: no-data grey.
    pub class: usize,
    /// Text in the cell (short).
    pub text: String,
}

/// Rows x columns of named cells, each coloured by its class, for [`category_grid_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct CategoryGrid {
    /// Title.
    pub title: String,
    /// Second line; empty: none.
    pub subtitle: String,
    /// Row names, top to bottom.
    pub rows: Vec<String>,
    /// Column names, left to right.
    pub columns: Vec<String>,
    /// Cells, row-major: `cells[r * columns.len() + c]`.
    pub cells: Vec<Cell>,
    /// Classes: legend text and colour.
    pub classes: Vec<(String, Rgb)>,
}

/// The grid as SVG: column names on top, row names on the left, the class legend
/// under the title. Cell and label sizes follow from the longest names (estimated
/// at 0.62 em per character). A cell count other than rows·columns is an [`InputError`].
pub fn category_grid_svg(g: &CategoryGrid) -> Result<String, Error> {
    let (nr, nc) = (g.rows.len(), g.columns.len());
    if g.cells.len() != nr * nc {
        return Err(InputError::file(
            g.title.clone(),
            format!("category grid: {} cells for {nr} rows x {nc} columns", g.cells.len()),
        )
        .into());
    }
    const LABEL: u32 = 14;
    const CELL_TEXT: u32 = 14;
    let max_w = |v: &mut dyn Iterator<Item = &String>, size| v.map(|s| text_w(s, size)).max().unwrap_or(0);
    let text_cell = (max_w(&mut g.cells.iter().map(|c| &c.text), CELL_TEXT) + 14).max(64);
    // Column names wider than the cell text are broken after the hyphen nearest their
    // middle (`mpc-downhole` -> `mpc-` / `downhole`).
    let split = |name: &str| -> Vec<String> {
        match name.match_indices('-').min_by_key(|(i, _)| i.abs_diff(name.len() / 2)) {
            Some((i, _)) if i + 1 < name.len() => vec![name[..=i].to_string(), name[i + 1..].to_string()],
            _ => vec![name.to_string()],
        }
    };
    // The narrowest width that holds every name, broken where needed; names that fit
    // stay on one line.
    let need = g.columns.iter().flat_map(|n| split(n)).map(|p| text_w(&p, LABEL) + 10).max().unwrap_or(0);
    let width0 = text_cell.max(need);
    let heads: Vec<Vec<String>> =
        g.columns.iter().map(|n| if text_w(n, LABEL) + 10 > width0 { split(n) } else { vec![n.clone()] }).collect();
    let cell_w = text_cell.max(max_w(&mut heads.iter().flatten(), LABEL) + 10);
    let head_lines = heads.iter().map(Vec::len).max().unwrap_or(1) as i32;
    let cell_h = 24;
    let row_label_w = max_w(&mut g.rows.iter(), LABEL) + 20;
    // Legend entries, wrapped to the table width.
    let table_w = row_label_w + cell_w * nc as i32;
    let width = (table_w + 30).max(560);
    let mut placed = Vec::new();
    let (mut x, mut line) = (12, 0);
    for (label, color) in &g.classes {
        let w = 22 + 6 + text_w(label, LABEL) + 22;
        if x + w > width - 12 && x > 12 {
            x = 12;
            line += 1;
        }
        placed.push((x, line, label.clone(), *color));
        x += w;
    }
    let head_h = if g.subtitle.is_empty() { 34 } else { 52 };
    let legend_h = 10 + 24 * (line + 1);
    let col_head_h = 10 + 18 * head_lines;
    let top = head_h + legend_h + col_head_h;
    let height = top + cell_h * nr as i32 + 14;
    render((width as u32, height as u32), &g.title, |root| {
        draw_header(root, &g.title, &g.subtitle)?;
        let label = text_style(LABEL, BLACK_RGB, HPos::Left);
        for (x, line, text, (r, gg, b)) in placed {
            let y = head_h + 12 + 24 * line;
            root.draw(&Rectangle::new([(x, y - 8), (x + 22, y + 8)], RGBColor(r, gg, b).filled()))?;
            root.draw(&Rectangle::new([(x, y - 8), (x + 22, y + 8)], BLACK.stroke_width(1)))?;
            root.draw(&Text::new(text, (x + 28, y), label.clone()))?;
        }
        let x0 = 12 + row_label_w;
        let col_style = text_style(LABEL, BLACK_RGB, HPos::Center);
        for (c, lines) in heads.iter().enumerate() {
            let xc = x0 + cell_w * c as i32 + cell_w / 2;
            let y_last = top - 14;
            for (k, line) in lines.iter().enumerate() {
                let y = y_last - 18 * (lines.len() - 1 - k) as i32;
                root.draw(&Text::new(line.clone(), (xc, y), col_style.clone()))?;
            }
        }
        let row_style = text_style(LABEL, BLACK_RGB, HPos::Right);
        for (r, name) in g.rows.iter().enumerate() {
            let y = top + cell_h * r as i32;
            root.draw(&Text::new(name.clone(), (x0 - 8, y + cell_h / 2), row_style.clone()))?;
            for c in 0..nc {
                let cell = &g.cells[r * nc + c];
                let bg = g.classes.get(cell.class).map(|k| k.1).unwrap_or(NO_DATA);
                let x = x0 + cell_w * c as i32;
                root.draw(&Rectangle::new([(x, y), (x + cell_w, y + cell_h)], RGBColor(bg.0, bg.1, bg.2).filled()))?;
                root.draw(&Rectangle::new([(x, y), (x + cell_w, y + cell_h)], WHITE.stroke_width(1)))?;
                if !cell.text.is_empty() {
                    let st = text_style(CELL_TEXT, text_on(bg), HPos::Center);
                    root.draw(&Text::new(cell.text.clone(), (x + cell_w / 2, y + cell_h / 2), st))?;
                }
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dense_oscillation_becomes_its_envelope() {
        // sin(2π·200 t) over 1 s at 10^4 points on 100 columns: every column spans the
        // whole amplitude [-1, 1] (two periods per column).
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| {
                let t = i as f64 / 9_999.0;
                (t, (2.0 * std::f64::consts::PI * 200.0 * t).sin())
            })
            .collect();
        let env = envelope(&pts, 100, (0.0, 1.0), (-2.0, 2.0)).expect("dense");
        assert_eq!(env.len(), 100);
        for (x, lo, hi) in &env {
            assert!(*lo < -0.99 && *hi > 0.99, "column at {x}: [{lo}, {hi}]");
        }
        // A slow sine at the same density: each column is a short piece of the curve.
        let slow: Vec<(f64, f64)> = pts.iter().map(|&(t, _)| (t, (2.0 * std::f64::consts::PI * t).sin())).collect();
        let env = envelope(&slow, 100, (0.0, 1.0), (-2.0, 2.0)).unwrap();
        let widest = env.iter().map(|e| e.2 - e.1).fold(0.0, f64::max);
        assert!(widest <= 2.0 * std::f64::consts::PI / 100.0 + 1e-9, "{widest}");
        // Sparse: drawn as a line.
        assert!(envelope(&pts[..250], 100, (0.0, 1.0), (-2.0, 2.0)).is_none());
    }

    #[test]
    fn clipping_ends_on_the_edge() {
        let s = Series::line("", vec![(0.0, 0.0), (2.0, 2.0), (3.0, 0.0)]);
        let segs = s.segments((0.0, 1.0), (0.0, 1.0));
        assert_eq!(segs, vec![vec![(0.0, 0.0), (1.0, 1.0)]]);
        let s = Series::line("", vec![(0.0, 0.5), (f64::NAN, 0.5), (0.5, 0.5), (0.7, 0.5)]);
        assert_eq!(s.segments((0.0, 1.0), (0.0, 1.0)), vec![vec![(0.5, 0.5), (0.7, 0.5)]]);
    }
}
