//! SVG plots with plotters' SVG backend (no system font libraries: plotters' built-in
//! "naive" text layout estimates label sizes, and the SVG carries `<text>` elements
//! the viewer renders with its own fonts).
//!
//! Reusable pieces: [`line_plot`] (any number of [`Series`], solid or dashed),
//! [`heat_map`] (a value on a 2-parameter grid, continuous colour bar or discrete
//! classes, optional overlay curves such as a stability boundary) and [`bar_chart`]
//! (grouped horizontal bars with a threshold line). Every function writes through
//! [`write_atomic`] and has a `*_svg` twin returning the SVG text.
//!
//! Output is deterministic: coordinates are integer pixels and the document depends
//! only on the data.
//!
//! Dashed lines: plotters' own dashed series emits one element per dash. Instead a
//! dashed series is drawn as one polyline with a marker opacity that is rewritten
//! into `stroke-dasharray` afterwards, so a dashed trace of thousands of points stays
//! one `<polyline>`.

use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::write_atomic;
use crate::error::{Error, InputError};

/// An RGB colour.
pub type Rgb = (u8, u8, u8);
/// Black.
pub const BLACK_RGB: Rgb = (0, 0, 0);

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

/// One curve of a [`line_plot`] (or an overlay of a [`heat_map`]).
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
    /// Draw a small circle at each point as well.
    pub markers: bool,
}

impl Series {
    /// A solid black line of width 1.
    pub fn line(label: &str, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.to_string(), points, color: BLACK_RGB, dashed: false, width: 1, markers: false }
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
    /// With point markers.
    pub fn markers(mut self) -> Self {
        self.markers = true;
        self
    }

    fn style(&self) -> ShapeStyle {
        let (r, g, b) = self.color;
        let alpha = if self.dashed { DASH_ALPHA } else { 1.0 };
        ShapeStyle { color: RGBAColor(r, g, b, alpha), filled: false, stroke_width: self.width }
    }

    /// Runs of consecutive finite points inside the box (others break the line).
    fn segments(&self, x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
        let mut out = Vec::new();
        let mut cur = Vec::new();
        let inside =
            |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
        for p in &self.points {
            if inside(p) {
                cur.push(*p);
            } else if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }
}

fn plot_err(path: &str, e: impl std::fmt::Display) -> Error {
    Error::Io { path: path.to_string(), source: std::io::Error::other(format!("plot: {e}")) }
}

fn finish(svg: String) -> String {
    svg.replace(DASH_MARK, DASH_ATTR)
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

/// Writes a line plot of `series` to `path` (SVG). Axis ranges cover every finite
/// point (y padded by 5%). Series with an empty label have no legend entry; a series
/// with no points only adds its legend entry (e.g. "surface speed (dashed)").
pub fn line_plot(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series]) -> Result<(), Error> {
    let svg = line_plot_svg(title, x_label, y_label, series, SIZE)?;
    write_atomic(path, svg.as_bytes())
}

/// [`line_plot`] into a string, at `size` px.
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
    let pe = |e: &dyn std::fmt::Display| plot_err(title, e);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| pe(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 18))
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(|e| pe(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .light_line_style(RGBColor(238, 238, 238))
            .label_style((FONT, 13))
            .draw()
            .map_err(|e| pe(&e))?;
        draw_series(&mut chart, series, xr, yr).map_err(|e| pe(&e))?;
        if series.iter().any(|s| !s.label.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .draw()
                .map_err(|e| pe(&e))?;
        }
        root.present().map_err(|e| pe(&e))?;
    }
    Ok(finish(buf))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_series(
    chart: &mut Chart<'_, '_>,
    series: &[Series],
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    for s in series {
        let style = s.style();
        let segs = s.segments(xr, yr);
        let anno = chart.draw_series(segs.iter().map(|seg| PathElement::new(seg.clone(), style)))?;
        if !s.label.is_empty() {
            anno.label(s.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        if s.markers {
            let (r, g, b) = s.color;
            chart.draw_series(
                segs.iter().flatten().map(|&p| Circle::new(p, 2, ShapeStyle::from(RGBColor(r, g, b)).filled())),
            )?;
        }
    }
    Ok(())
}

/// A value on a 2-parameter grid for [`heat_map`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeatGrid {
    /// Cell centres along x (increasing), nx.
    pub x: Vec<f64>,
    /// Cell centres along y (increasing), ny.
    pub y: Vec<f64>,
    /// Values, row-major in y: `values[j * nx + i]` at `(x[i], y[j])`. NaN: no data (grey).
    pub values: Vec<f64>,
    /// Name of the value (colour-bar title).
    pub value_label: String,
    /// Colour range; `None`: the finite values' min and max.
    pub range: Option<(f64, f64)>,
    /// Discrete classes instead of a continuous scale: value `k` (rounded) is drawn
    /// in `classes[k].1` and the legend lists `classes[k].0`. Empty: continuous
    /// viridis scale with a colour bar.
    pub classes: Vec<(String, Rgb)>,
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

/// Writes a heat map of `grid` to `path` (SVG): one filled cell per grid point,
/// a colour bar (or a class legend), and `overlay` curves (e.g. a stability boundary
/// or an equilibrium locus) clipped to the grid.
pub fn heat_map(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    grid: &HeatGrid,
    overlay: &[Series],
) -> Result<(), Error> {
    let svg = heat_map_svg(title, x_label, y_label, grid, overlay, (SIZE.0 + 100, SIZE.1 + 80))
        .map_err(|e| relabel(e, path))?;
    write_atomic(path, svg.as_bytes())
}

fn relabel(e: Error, path: &Path) -> Error {
    match e {
        Error::Input(mut i) => {
            i.file = path.display().to_string();
            Error::Input(i)
        }
        other => other,
    }
}

/// [`heat_map`] into a string, at `size` px.
pub fn heat_map_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    grid: &HeatGrid,
    overlay: &[Series],
    size: (u32, u32),
) -> Result<String, Error> {
    let (nx, ny) = (grid.x.len(), grid.y.len());
    if nx == 0 || ny == 0 || grid.values.len() != nx * ny {
        return Err(InputError::file(
            title,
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
        if !v.is_finite() {
            return (215, 215, 215);
        }
        if grid.classes.is_empty() {
            viridis((v - vlo) / (vhi - vlo))
        } else {
            let k = v.round();
            if k >= 0.0 && (k as usize) < grid.classes.len() {
                grid.classes[k as usize].1
            } else {
                (215, 215, 215)
            }
        }
    };
    let pe = |e: &dyn std::fmt::Display| plot_err(title, e);
    let side_w = 150u32.min(size.0 / 3);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| pe(&e))?;
        let (main, side) = root.split_horizontally(size.0 - side_w);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, (FONT, 18))
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(|e| pe(&e))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 13))
            .draw()
            .map_err(|e| pe(&e))?;
        chart
            .draw_series((0..ny).flat_map(|j| (0..nx).map(move |i| (i, j))).map(|(i, j)| {
                let (r, g, b) = color_of(grid.values[j * nx + i]);
                Rectangle::new([(ex[i], ey[j]), (ex[i + 1], ey[j + 1])], RGBColor(r, g, b).filled())
            }))
            .map_err(|e| pe(&e))?;
        draw_series(&mut chart, overlay, xr, yr).map_err(|e| pe(&e))?;
        if overlay.iter().any(|s| !s.label.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .draw()
                .map_err(|e| pe(&e))?;
        }
        // Re-draw the frame over the cells.
        let _ = chart.plotting_area().draw(&Rectangle::new([(xr.0, yr.0), (xr.1, yr.1)], BLACK.stroke_width(1)));

        if grid.classes.is_empty() {
            let mut bar = ChartBuilder::on(&side)
                .margin_top(46)
                .margin_bottom(59)
                .margin_left(10)
                .margin_right(4)
                .set_label_area_size(LabelAreaPosition::Right, 70)
                .caption(&grid.value_label, (FONT, 13))
                .build_cartesian_2d(0.0..1.0, vlo..vhi)
                .map_err(|e| pe(&e))?;
            bar.configure_mesh().disable_mesh().disable_x_axis().label_style((FONT, 12)).draw().map_err(|e| pe(&e))?;
            let n = 64;
            bar.draw_series((0..n).map(|k| {
                let a = vlo + (vhi - vlo) * k as f64 / n as f64;
                let b = vlo + (vhi - vlo) * (k + 1) as f64 / n as f64;
                let (r, g, bl) = viridis((k as f64 + 0.5) / n as f64);
                Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
            }))
            .map_err(|e| pe(&e))?;
        } else {
            let style = TextStyle::from((FONT, 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
            side.draw(&Text::new(grid.value_label.clone(), (8, 40), style.clone())).map_err(|e| pe(&e))?;
            for (k, (label, (r, g, b))) in grid.classes.iter().enumerate() {
                let y = 66 + 22 * k as i32;
                side.draw(&Rectangle::new([(8, y - 7), (22, y + 7)], RGBColor(*r, *g, *b).filled()))
                    .map_err(|e| pe(&e))?;
                side.draw(&Text::new(label.clone(), (28, y), style.clone())).map_err(|e| pe(&e))?;
            }
        }
        root.present().map_err(|e| pe(&e))?;
    }
    Ok(finish(buf))
}

/// One series (colour) of a [`BarChart`]: one value per group.
#[derive(Debug, Clone, PartialEq)]
pub struct BarSeries {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: Rgb,
    /// One value per group; `None`: no bar ("n/a" is written instead).
    pub values: Vec<Option<f64>>,
}

/// A grouped horizontal bar chart: one group (row) per category, one bar per series.
#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    /// Title.
    pub title: String,
    /// Name of the value axis.
    pub value_label: String,
    /// Group names, top to bottom.
    pub groups: Vec<String>,
    /// Series, one bar per group each.
    pub series: Vec<BarSeries>,
    /// A reference value drawn as a dashed vertical line, with its legend text.
    pub threshold: Option<(f64, String)>,
    /// Axis maximum; `None`: a little above the largest finite value (and the
    /// threshold). Larger or infinite values are clipped, drawn pale and marked
    /// "▶" / "∞".
    pub value_max: Option<f64>,
    /// Logarithmic value axis starting at this floor (> 0); values below it get no
    /// visible bar and the mark "≈0". `None`: linear axis from 0.
    pub log_floor: Option<f64>,
}

/// Writes a grouped horizontal bar chart to `path` (SVG).
pub fn bar_chart(path: &Path, chart: &BarChart) -> Result<(), Error> {
    let svg = bar_chart_svg(chart)?;
    write_atomic(path, svg.as_bytes())
}

/// [`bar_chart`] into a string; the height grows with the number of bars.
pub fn bar_chart_svg(c: &BarChart) -> Result<String, Error> {
    let n = c.groups.len().max(1);
    let m = c.series.len().max(1);
    let width = 960u32;
    let row_px = (m as u32 * 11 + 12).max(26);
    // Legend above the chart: items laid out left to right, wrapped (text widths
    // estimated at 7 px per character: no font metrics are available).
    let mut items: Vec<(String, Option<Rgb>)> = c.series.iter().map(|s| (s.label.clone(), Some(s.color))).collect();
    if let Some((_, label)) = &c.threshold {
        items.push((label.clone(), None));
    }
    let mut placed = Vec::new();
    let (mut x, mut line) = (14i32, 0i32);
    for (label, color) in items {
        let w = 30 + 7 * label.chars().count() as i32 + 14;
        if x + w > width as i32 - 14 && x > 14 {
            x = 14;
            line += 1;
        }
        placed.push((x, line, label, color));
        x += w;
    }
    let legend_h = 12 + 18 * (line as u32 + 1);
    let size = (width, 130 + legend_h + n as u32 * row_px);
    let finite = || {
        c.series
            .iter()
            .flat_map(|s| s.values.iter().flatten().copied())
            .filter(|v| v.is_finite())
            .chain(c.threshold.as_ref().map(|t| t.0))
    };
    let top = finite().fold(0.0_f64, f64::max);
    let pe = |e: &dyn std::fmt::Display| plot_err(&c.title, e);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| pe(&e))?;
        let body = root.titled(&c.title, (FONT, 17)).map_err(|e| pe(&e))?;
        let (legend, area) = body.split_vertically(legend_h);
        let text = TextStyle::from((FONT, 12).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        for (x, line, label, color) in placed {
            let y = 12 + 18 * line;
            match color {
                Some((r, g, b)) => legend
                    .draw(&Rectangle::new([(x, y - 5), (x + 22, y + 5)], RGBColor(r, g, b).filled()))
                    .map_err(|e| pe(&e))?,
                None => legend
                    .draw(&PathElement::new(
                        vec![(x, y), (x + 22, y)],
                        ShapeStyle { color: RGBAColor(0, 0, 0, DASH_ALPHA), filled: false, stroke_width: 1 },
                    ))
                    .map_err(|e| pe(&e))?,
            }
            legend.draw(&Text::new(label, (x + 28, y), text.clone())).map_err(|e| pe(&e))?;
        }
        match c.log_floor.filter(|f| f.is_finite() && *f > 0.0) {
            Some(floor) => {
                let vmax = c.value_max.unwrap_or(top * 1.6).max(floor * 10.0);
                draw_bars(&area, c, (floor..vmax).log_scale(), floor, vmax).map_err(|e| pe(&e))?;
            }
            None => {
                let vmax = c.value_max.unwrap_or(top * 1.1);
                let vmax = if vmax.is_finite() && vmax > 0.0 { vmax } else { 1.0 };
                draw_bars(&area, c, 0.0..vmax, 0.0, vmax).map_err(|e| pe(&e))?;
            }
        }
        root.present().map_err(|e| pe(&e))?;
    }
    Ok(finish(buf))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// The bars of [`bar_chart_svg`] on a value axis `x` from `lo` to `vmax`.
fn draw_bars<X>(
    area: &Area<'_>,
    c: &BarChart,
    x: X,
    lo: f64,
    vmax: f64,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let n = c.groups.len().max(1);
    let m = c.series.len().max(1);
    let nf = n as f64;
    let longest = c.groups.iter().map(|g| g.chars().count()).max().unwrap_or(4) as u32;
    let label_w = (longest * 7 + 20).clamp(60, 360);
    let mut chart = ChartBuilder::on(area)
        .margin(14)
        .margin_top(4)
        .x_label_area_size(45)
        .y_label_area_size(label_w)
        .build_cartesian_2d(x, 0.0..nf)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .y_labels(0)
        .x_desc(c.value_label.as_str())
        .label_style((FONT, 12))
        .draw()?;
    // Group names left of the axis, centred on their rows (drawn in pixels: the
    // category axis has no numeric ticks). Thin separators between groups.
    let name_style = TextStyle::from((FONT, 12).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
    for (g, name) in c.groups.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(lo, nf - g as f64 - 0.5));
        area.draw(&Text::new(
            name.clone(),
            (px - 8 - area.get_base_pixel().0, py - area.get_base_pixel().1),
            name_style.clone(),
        ))?;
    }
    chart.draw_series((1..n).map(|g| {
        PathElement::new(vec![(lo, g as f64), (vmax, g as f64)], ShapeStyle::from(RGBColor(220, 220, 220)))
    }))?;
    let h = 0.8 / m as f64;
    let note = TextStyle::from((FONT, 10).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let note_r = TextStyle::from((FONT, 12).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
    for (k, s) in c.series.iter().enumerate() {
        let (r, g, b) = s.color;
        let bar_y = |gi: usize| {
            let top = nf - gi as f64 - 0.1 - h * k as f64;
            (top - h, top)
        };
        chart.draw_series(s.values.iter().enumerate().filter_map(|(gi, v)| {
            let v = (*v)?;
            let (y0, y1) = bar_y(gi);
            if v.is_nan() || v <= lo {
                return None;
            }
            let clipped = v > vmax;
            let color = if clipped { RGBColor(r, g, b).mix(0.35) } else { RGBColor(r, g, b).mix(1.0) };
            Some(Rectangle::new([(lo, y0), (v.min(vmax), y1)], color.filled()))
        }))?;
        chart.draw_series(s.values.iter().enumerate().filter_map(|(gi, v)| {
            let (y0, y1) = bar_y(gi);
            let ym = (y0 + y1) / 2.0;
            match v {
                None => Some(Text::new("n/a".to_string(), (lo, ym), note.clone())),
                Some(x) if x.is_nan() || *x <= lo => Some(Text::new("≈0".to_string(), (lo, ym), note.clone())),
                Some(x) if x.is_infinite() => Some(Text::new("∞".to_string(), (vmax, ym), note_r.clone())),
                Some(x) if *x > vmax => Some(Text::new("▶".to_string(), (vmax, ym), note_r.clone())),
                _ => None,
            }
        }))?;
    }
    if let Some((t, _)) = &c.threshold {
        if *t > lo && *t <= vmax {
            let style = ShapeStyle { color: RGBAColor(0, 0, 0, DASH_ALPHA), filled: false, stroke_width: 1 };
            chart.draw_series(std::iter::once(PathElement::new(vec![(*t, 0.0), (*t, nf)], style)))?;
        }
    }
    Ok(())
}
