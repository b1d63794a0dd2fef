//! The paper's tau-sweep figure ("Effect of tau values on Chamfer distance, distance from GT to
//! prediction, and distance from prediction to GT"): three curves against the pruning threshold,
//! drawn by hand into an [`image::RgbImage`] with a built-in 5x7 font, saved as PNG.

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use crate::chamfer::Chamfer;
use crate::driver::ShapeResult;

/// Mean Chamfer terms over the shapes evaluated at one tau.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TauPoint {
    pub tau: f64,
    /// Mean CD (`a_to_b + b_to_a`).
    pub cd: f64,
    /// Mean prediction -> GT.
    pub a_to_b: f64,
    /// Mean GT -> prediction.
    pub b_to_a: f64,
    /// Shapes averaged (finite values only).
    pub count: usize,
}

/// Averages per-shape measurements `(tau, chamfer)` per tau value (exact equality of tau), sorted by
/// tau. Non-finite measurements are skipped.
pub fn aggregate_tau_sweep(measurements: &[(f64, Chamfer)]) -> Vec<TauPoint> {
    let mut out: Vec<(f64, [f64; 3], usize)> = Vec::new();
    for (tau, c) in measurements {
        if !(c.cd.is_finite() && c.a_to_b.is_finite() && c.b_to_a.is_finite()) {
            continue;
        }
        let slot = match out.iter().position(|(t, _, _)| t == tau) {
            Some(i) => i,
            None => {
                out.push((*tau, [0.0; 3], 0));
                out.len() - 1
            }
        };
        let e = &mut out[slot];
        e.1[0] += c.cd;
        e.1[1] += c.a_to_b;
        e.1[2] += c.b_to_a;
        e.2 += 1;
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.into_iter()
        .map(|(tau, s, n)| TauPoint {
            tau,
            cd: s[0] / n as f64,
            a_to_b: s[1] / n as f64,
            b_to_a: s[2] / n as f64,
            count: n,
        })
        .collect()
}

/// Collects `(tau, chamfer)` from evaluated shapes whose column names a tau (see
/// [`parse_tau_column`]) and aggregates them.
pub fn tau_points_from_shapes(shapes: &[ShapeResult], tau_of_column: impl Fn(&str) -> Option<f64>) -> Vec<TauPoint> {
    let m: Vec<(f64, Chamfer)> = shapes
        .iter()
        .filter(|r| r.error.is_none())
        .filter_map(|r| Some((tau_of_column(&r.column)?, r.chamfer?)))
        .collect();
    aggregate_tau_sweep(&m)
}

/// Parses columns named like `"tau=0.1"` or `"tau 0.1"` (case-insensitive).
pub fn parse_tau_column(column: &str) -> Option<f64> {
    let c = column.trim().to_ascii_lowercase();
    let rest = c.strip_prefix("tau")?.trim_start_matches(['=', ' ', ':']);
    rest.trim().parse().ok()
}

/// Look of the tau-sweep plot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlotOptions {
    pub width: u32,
    pub height: u32,
    pub title: String,
    /// Values are multiplied by this before plotting (CD x1000 as in the paper's tables).
    pub scale: f64,
    pub y_label: String,
    pub x_label: String,
    /// Logarithmic tau axis; None: automatic (when max/min >= 10).
    pub log_x: Option<bool>,
    /// Legend labels of the CD, prediction->GT and GT->prediction curves.
    pub labels: [String; 3],
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width: 800,
            height: 500,
            title: "EFFECT OF TAU ON CHAMFER DISTANCE".into(),
            scale: 1000.0,
            y_label: "DISTANCE X1000".into(),
            x_label: "TAU".into(),
            log_x: None,
            labels: ["CD".into(), "PRED -> GT".into(), "GT -> PRED".into()],
        }
    }
}

/// Renders the plot (white background, three coloured curves with markers, axes, ticks, legend).
pub fn render_tau_sweep(points: &[TauPoint], opts: &PlotOptions) -> RgbImage {
    let (w, h) = (opts.width.max(200), opts.height.max(150));
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let (l, r, t, b) = (90i32, w as i32 - 30, 62i32, h as i32 - 70);
    let black = Rgb([0, 0, 0]);
    let grey = Rgb([225, 225, 225]);
    let colors = [Rgb([31, 90, 180]), Rgb([214, 39, 40]), Rgb([44, 160, 44])];

    text(&mut img, &opts.title, w as i32 / 2, 10, 2, black, Align::Center);

    let pts: Vec<&TauPoint> = points.iter().filter(|p| p.tau.is_finite()).collect();
    let series = |p: &TauPoint| [p.cd * opts.scale, p.a_to_b * opts.scale, p.b_to_a * opts.scale];
    let (tmin, tmax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), p| (a.min(p.tau), z.max(p.tau)));
    let log_x = opts.log_x.unwrap_or(tmin > 0.0 && tmax / tmin >= 10.0) && tmin > 0.0;
    let fx = |x: f64| if log_x { x.log10() } else { x };
    let (mut x0, mut x1) = if pts.is_empty() { (0.0, 1.0) } else { (fx(tmin), fx(tmax)) };
    if x1 - x0 <= 0.0 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    let pad = 0.05 * (x1 - x0);
    let (x0, x1) = (x0 - pad, x1 + pad);
    let vals: Vec<f64> = pts.iter().flat_map(|p| series(p)).filter(|v| v.is_finite()).collect();
    let (vmin, vmax) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), &v| (a.min(v), z.max(v)));
    let (vmin, vmax) = if vals.is_empty() { (0.0, 1.0) } else { (vmin, vmax) };
    let lo = if vmin >= 0.0 && vmin < 0.5 * vmax { 0.0 } else { vmin - 0.05 * (vmax - vmin).max(1e-12) };
    let hi = vmax + 0.08 * (vmax - lo).max(1e-12);
    let (yticks, ystep) = nice_ticks(lo, hi, 6);
    let (y0, y1) = (yticks.first().copied().unwrap_or(lo).min(lo), yticks.last().copied().unwrap_or(hi).max(hi));
    let px = |x: f64| l + ((fx(x) - x0) / (x1 - x0) * (r - l) as f64).round() as i32;
    let py = |y: f64| b - ((y - y0) / (y1 - y0) * (b - t) as f64).round() as i32;

    // Grid and y ticks.
    let ydec = decimals(ystep);
    for &y in &yticks {
        let yy = py(y);
        hline(&mut img, l + 1, r, yy, grey);
        hline(&mut img, l - 5, l, yy, black);
        text(&mut img, &format!("{:.*}", ydec, y), l - 9, yy - 7, 2, black, Align::Right);
    }
    // X ticks: the tau values themselves when few, else nice ticks; skip labels that would overlap.
    let xticks: Vec<f64> = if pts.len() <= 12 && !pts.is_empty() {
        pts.iter().map(|p| p.tau).collect()
    } else if log_x {
        let (a, z) = (x0.floor() as i32, x1.ceil() as i32);
        (a..=z).map(|e| 10f64.powi(e)).filter(|&v| fx(v) >= x0 && fx(v) <= x1).collect()
    } else {
        nice_ticks(x0, x1, 7).0
    };
    let mut last_right = i32::MIN;
    for &x in &xticks {
        let xx = px(x);
        vline(&mut img, xx, t, b - 1, grey);
        vline(&mut img, xx, b, b + 5, black);
        let label = fmt_sig(x);
        let wlab = text_width(&label, 2);
        if xx - wlab / 2 > last_right + 6 {
            text(&mut img, &label, xx, b + 10, 2, black, Align::Center);
            last_right = xx + wlab / 2;
        }
    }
    // Axes box.
    hline(&mut img, l, r, b, black);
    hline(&mut img, l, r, t, black);
    vline(&mut img, l, t, b, black);
    vline(&mut img, r, t, b, black);
    let xl = if log_x { format!("{} (LOG SCALE)", opts.x_label) } else { opts.x_label.clone() };
    text(&mut img, &xl, (l + r) / 2, b + 36, 2, black, Align::Center);
    text(&mut img, &opts.y_label, l, t - 20, 2, black, Align::Left);

    // Curves.
    for (k, col) in colors.iter().enumerate() {
        let xy: Vec<(i32, i32)> =
            pts.iter().filter(|p| series(p)[k].is_finite()).map(|p| (px(p.tau), py(series(p)[k]))).collect();
        for s in xy.windows(2) {
            thick_line(&mut img, s[0], s[1], *col);
        }
        for &(x, y) in &xy {
            marker(&mut img, x, y, k, *col);
        }
    }
    // Legend (top right inside the axes).
    let lw = opts.labels.iter().map(|s| text_width(s, 2)).max().unwrap_or(0) + 50;
    let (lx, ly) = (r - lw - 12, t + 10);
    fill_rect(&mut img, lx, ly, lw + 4, 3 * 22 + 8, Rgb([255, 255, 255]));
    rect(&mut img, lx, ly, lw + 4, 3 * 22 + 8, Rgb([160, 160, 160]));
    for (k, col) in colors.iter().enumerate() {
        let yy = ly + 14 + 22 * k as i32;
        thick_line(&mut img, (lx + 8, yy), (lx + 36, yy), *col);
        marker(&mut img, lx + 22, yy, k, *col);
        text(&mut img, &opts.labels[k], lx + 44, yy - 7, 2, black, Align::Left);
    }
    img
}

/// Renders and writes a PNG.
pub fn plot_tau_sweep(points: &[TauPoint], path: &Path, opts: &PlotOptions) -> Result<(), image::ImageError> {
    render_tau_sweep(points, opts).save_with_format(path, image::ImageFormat::Png)
}

fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let span = (hi - lo).abs().max(1e-12);
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step =
        [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| span / s <= target as f64).unwrap_or(10.0 * mag);
    let start = (lo / step).floor() * step;
    let mut v = Vec::new();
    let mut k = 0;
    loop {
        let x = start + k as f64 * step;
        if x > hi + 1e-9 * step || k > 100 {
            break;
        }
        if x >= lo - 1e-9 * step {
            v.push(if x.abs() < 1e-12 * step { 0.0 } else { x });
        }
        k += 1;
    }
    (v, step)
}

fn decimals(step: f64) -> usize {
    let d = -(step.log10().floor());
    let d = if d > 0.0 { d as usize } else { 0 };
    // 2.5 steps need one more digit.
    if ((step / 10f64.powi(-(d as i32))) - (step / 10f64.powi(-(d as i32))).round()).abs() > 1e-6 {
        d + 1
    } else {
        d
    }
}

fn fmt_sig(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let d = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{:.*}", d, x);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn put(img: &mut RgbImage, x: i32, y: i32, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn hline(img: &mut RgbImage, x0: i32, x1: i32, y: i32, c: Rgb<u8>) {
    for x in x0.min(x1)..=x0.max(x1) {
        put(img, x, y, c);
    }
}

fn vline(img: &mut RgbImage, x: i32, y0: i32, y1: i32, c: Rgb<u8>) {
    for y in y0.min(y1)..=y0.max(y1) {
        put(img, x, y, c);
    }
}

fn fill_rect(img: &mut RgbImage, x: i32, y: i32, w: i32, h: i32, c: Rgb<u8>) {
    for yy in y..y + h {
        hline(img, x, x + w - 1, yy, c);
    }
}

fn rect(img: &mut RgbImage, x: i32, y: i32, w: i32, h: i32, c: Rgb<u8>) {
    hline(img, x, x + w - 1, y, c);
    hline(img, x, x + w - 1, y + h - 1, c);
    vline(img, x, y, y + h - 1, c);
    vline(img, x + w - 1, y, y + h - 1, c);
}

/// Bresenham with a 3x3 pen.
fn thick_line(img: &mut RgbImage, (mut x0, mut y0): (i32, i32), (x1, y1): (i32, i32), c: Rgb<u8>) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    loop {
        for oy in -1..=1 {
            for ox in -1..=1 {
                put(img, x0 + ox, y0 + oy, c);
            }
        }
        if x0 == x1 && y0 == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x0 += sx;
        }
        if e2 <= dx {
            err += dx;
            y0 += sy;
        }
    }
}

/// Marker shapes: 0 filled circle, 1 filled square, 2 filled triangle (distinct in greyscale prints).
fn marker(img: &mut RgbImage, x: i32, y: i32, kind: usize, c: Rgb<u8>) {
    for oy in -5i32..=5 {
        for ox in -5i32..=5 {
            let inside = match kind {
                0 => ox * ox + oy * oy <= 25,
                1 => ox.abs() <= 4 && oy.abs() <= 4,
                _ => (-5..=4).contains(&oy) && 2 * ox.abs() <= oy + 5,
            };
            if inside {
                put(img, x + ox, y + oy, c);
            }
        }
    }
}

#[derive(Clone, Copy)]
enum Align {
    Left,
    Center,
    Right,
}

fn text_width(s: &str, scale: i32) -> i32 {
    let n = s.chars().count() as i32;
    if n == 0 {
        0
    } else {
        n * 6 * scale - scale
    }
}

/// Draws `s` with its top at `y`; `x` is the left edge, centre or right edge per `align`.
fn text(img: &mut RgbImage, s: &str, x: i32, y: i32, scale: i32, c: Rgb<u8>, align: Align) {
    let wd = text_width(s, scale);
    let mut cx = match align {
        Align::Left => x,
        Align::Center => x - wd / 2,
        Align::Right => x - wd,
    };
    for ch in s.chars() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, cx + col * scale + sx, y + row as i32 * scale + sy, c);
                        }
                    }
                }
            }
        }
        cx += 6 * scale;
    }
}

/// 5x7 glyphs, one `u8` per row, bit 4 = leftmost column. Lowercase letters use the capitals.
fn glyph(ch: char) -> [u8; 7] {
    match ch.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        '<' => [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        ' ' => [0; 7],
        _ => [0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregate_and_render() {
        let c = |ab: f64, ba: f64| Chamfer { a_to_b: ab, b_to_a: ba, cd: ab + ba };
        let m = vec![
            (0.2, c(0.004, 0.001)),
            (0.05, c(0.001, 0.004)),
            (0.1, c(0.002, 0.002)),
            (0.1, c(0.002, 0.004)),
            (0.1, c(f64::NAN, 0.0)),
        ];
        let pts = aggregate_tau_sweep(&m);
        assert_eq!(pts.iter().map(|p| p.tau).collect::<Vec<_>>(), vec![0.05, 0.1, 0.2]);
        assert_eq!(pts[1].count, 2);
        assert!((pts[1].b_to_a - 0.003).abs() < 1e-15);
        let img = render_tau_sweep(&pts, &PlotOptions::default());
        assert_eq!(img.dimensions(), (800, 500));
        let red = img.pixels().filter(|p| p.0 == [214, 39, 40]).count();
        let blue = img.pixels().filter(|p| p.0 == [31, 90, 180]).count();
        assert!(red > 200 && blue > 200, "{red} {blue}");
        let dir = std::env::temp_dir().join(format!("tmnet-eval-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tau.png");
        plot_tau_sweep(&pts, &path, &PlotOptions::default()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).ok();
        // Degenerate inputs do not panic.
        render_tau_sweep(&[], &PlotOptions::default());
        render_tau_sweep(&pts[..1], &PlotOptions::default());
    }

    #[test]
    fn ticks_and_labels() {
        let (t, s) = nice_ticks(0.0, 7.3, 6);
        assert_eq!(s, 2.0);
        assert_eq!(t, vec![0.0, 2.0, 4.0, 6.0]);
        assert_eq!(fmt_sig(0.05), "0.05");
        assert_eq!(fmt_sig(0.125), "0.125");
        assert_eq!(fmt_sig(2.0), "2");
        assert_eq!(decimals(0.25), 2);
        assert_eq!(decimals(0.5), 1);
        assert_eq!(parse_tau_column("tau=0.1"), Some(0.1));
        assert_eq!(parse_tau_column("TAU 0.05"), Some(0.05));
        assert_eq!(parse_tau_column("baseline"), None);
    }
}
