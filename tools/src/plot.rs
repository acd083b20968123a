//! A small line chart as PNG (the latency plot of `avi-ht bench`): percentile curves on a
//! "nines" axis (50, 90, 99, 99.9), log-scaled latency, a legend. Text is drawn with a built-in
//! 5x7 font, so there is no font file to find on a headset.

use std::path::Path;

use glam::DVec2;

use crate::viz::{PictureError, Rgb};

/// 5x7 glyphs, one byte per row, the low 5 bits left to right.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_lowercase() {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        'a' => [0, 0, 14, 1, 15, 17, 15],
        'b' => [16, 16, 22, 25, 17, 17, 30],
        'c' => [0, 0, 14, 16, 16, 17, 14],
        'd' => [1, 1, 13, 19, 17, 17, 15],
        'e' => [0, 0, 14, 17, 31, 16, 14],
        'f' => [6, 9, 8, 28, 8, 8, 8],
        'g' => [0, 15, 17, 17, 15, 1, 14],
        'h' => [16, 16, 22, 25, 17, 17, 17],
        'i' => [4, 0, 12, 4, 4, 4, 14],
        'j' => [2, 0, 6, 2, 2, 18, 12],
        'k' => [16, 16, 18, 20, 24, 20, 18],
        'l' => [12, 4, 4, 4, 4, 4, 14],
        'm' => [0, 0, 26, 21, 21, 17, 17],
        'n' => [0, 0, 22, 25, 17, 17, 17],
        'o' => [0, 0, 14, 17, 17, 17, 14],
        'p' => [0, 0, 30, 17, 30, 16, 16],
        'q' => [0, 0, 13, 19, 15, 1, 1],
        'r' => [0, 0, 22, 25, 16, 16, 16],
        's' => [0, 0, 14, 16, 14, 1, 30],
        't' => [8, 8, 28, 8, 8, 9, 6],
        'u' => [0, 0, 17, 17, 17, 19, 13],
        'v' => [0, 0, 17, 17, 17, 10, 4],
        'w' => [0, 0, 17, 17, 21, 21, 10],
        'x' => [0, 0, 17, 10, 4, 10, 17],
        'y' => [0, 0, 17, 17, 15, 1, 14],
        'z' => [0, 0, 31, 2, 4, 8, 31],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        ',' => [0, 0, 0, 0, 12, 4, 8],
        ':' => [0, 12, 12, 0, 12, 12, 0],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        '>' => [8, 4, 2, 1, 2, 4, 8],
        '(' => [2, 4, 8, 8, 8, 4, 2],
        ')' => [8, 4, 2, 2, 2, 4, 8],
        '/' => [0, 1, 2, 4, 8, 16, 0],
        '%' => [24, 25, 2, 4, 8, 19, 3],
        '=' => [0, 0, 31, 0, 31, 0, 0],
        '+' => [0, 4, 4, 31, 4, 4, 0],
        '_' => [0, 0, 0, 0, 0, 0, 31],
        _ => [0; 7],
    }
}

fn text(pic: &mut Rgb, x: i64, y: i64, s: &str, color: [u8; 3]) {
    for (k, c) in s.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..5 {
                if bits & (1 << (4 - col)) != 0 {
                    pic.put(x + 6 * k as i64 + col, y + row as i64, color);
                }
            }
        }
    }
}

/// One curve: latency (us) at each of `NINES`.
pub struct Series {
    pub label: String,
    pub values_us: Vec<f64>,
}

/// The percentiles the x axis shows.
pub const NINES: [(f64, &str); 5] = [(50.0, "p50"), (90.0, "p90"), (99.0, "p99"), (99.9, "p99.9"), (100.0, "max")];

const COLORS: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// Draws `series` (latency percentiles, log y axis) with `title` into a PNG at `path`.
pub fn percentile_chart(path: &Path, title: &str, series: &[Series]) -> Result<(), PictureError> {
    let (w, h) = (900usize, 470usize);
    let (left, right, top, bottom) = (70.0, 880.0, 40.0, 380.0);
    let mut pic = Rgb { width: w, height: h, data: vec![255; w * h * 3] };
    let all: Vec<f64> = series.iter().flat_map(|s| s.values_us.iter().copied()).filter(|v| *v > 0.0).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min).max(1.0);
    let hi = all.iter().copied().fold(0.0, f64::max).max(lo * 10.0);
    let (lo_dec, hi_dec) = (lo.log10().floor(), hi.log10().ceil());
    let y_of = |v: f64| bottom - (v.max(lo).log10() - lo_dec) / (hi_dec - lo_dec) * (bottom - top);
    let x_of = |i: usize| left + (right - left) * i as f64 / (NINES.len() - 1) as f64;
    let grey = [200, 200, 200];
    let black = [0, 0, 0];
    // Decades on y, with labels in us or ms.
    let mut d = lo_dec;
    while d <= hi_dec {
        let y = y_of(10f64.powf(d));
        pic.line(DVec2::new(left, y), DVec2::new(right, y), grey);
        let v = 10f64.powf(d);
        let label = if v >= 1000.0 { format!("{} ms", v / 1000.0) } else { format!("{v} us") };
        text(&mut pic, 4, y as i64 - 3, &label, black);
        d += 1.0;
    }
    for (i, (_, name)) in NINES.iter().enumerate() {
        let x = x_of(i);
        pic.line(DVec2::new(x, top), DVec2::new(x, bottom), grey);
        text(&mut pic, x as i64 - 3 * name.len() as i64, bottom as i64 + 8, name, black);
    }
    pic.line(DVec2::new(left, bottom), DVec2::new(right, bottom), black);
    pic.line(DVec2::new(left, top), DVec2::new(left, bottom), black);
    text(&mut pic, left as i64, 14, title, black);
    for (k, s) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let points: Vec<DVec2> = s.values_us.iter().enumerate().map(|(i, v)| DVec2::new(x_of(i), y_of(*v))).collect();
        for p in points.windows(2) {
            for off in [-1.0, 0.0, 1.0] {
                pic.line(p[0] + DVec2::new(0.0, off), p[1] + DVec2::new(0.0, off), color);
            }
        }
        for p in &points {
            pic.dot(*p, 3, color);
        }
        // Legend below the chart, two columns.
        let (lx, ly) = (left as i64 + (k as i64 % 2) * 420, bottom as i64 + 32 + (k as i64 / 2) * 14);
        for dy in 0..4 {
            pic.line(
                DVec2::new(lx as f64, (ly + 2 + dy) as f64),
                DVec2::new((lx + 18) as f64, (ly + 2 + dy) as f64),
                color,
            );
        }
        text(&mut pic, lx + 24, ly, &s.label, black);
    }
    pic.write_png(path)
}
