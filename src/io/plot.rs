//! Line plots as PNG (the error-against-run-time report): axes with ticks, labelled with the
//! 8 x 8 bitmap font of `font8x8` (no system font needed), one coloured polyline with markers
//! per series and a legend. The x axis is logarithmic (run times span decades) in
//! [`save_line_plot`] and linear in [`save_line_plot_linear`] (e.g. dB against dB).

use std::path::Path;

use font8x8::{UnicodeFonts, BASIC_FONTS};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;

use crate::error::Result;

/// One curve: a label and its (x, y) points, joined in the order given (e.g. increasing K).
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x > 0 for the log axis).
    pub points: Vec<(f64, f64)>,
}

const WIDTH: u32 = 960;
const HEIGHT: u32 = 600;
const LEFT: f32 = 80.0;
const RIGHT: f32 = 230.0;
const TOP: f32 = 40.0;
const BOTTOM: f32 = 60.0;
const COLOURS: [[u8; 3]; 6] = [[0, 0, 0], [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189]];

/// Draws `text` with its top-left corner at (x, y), each font pixel `scale` pixels.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, scale: i32, colour: Rgb<u8>) {
    for (ci, ch) in text.chars().enumerate() {
        let Some(glyph) = BASIC_FONTS.get(ch) else { continue };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            let (px, py) = (x + (ci as i32 * 8 + col) * scale + dx, y + row as i32 * scale + dy);
                            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                                img.put_pixel(px as u32, py as u32, colour);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// "Nice" tick values covering [lo, hi] (about five).
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * span {
        out.push(t);
        t += step;
    }
    out
}

fn format_tick(v: f64) -> String {
    // Ticks computed as ceil(lo / step) * step can be -0.0: print it as 0.
    let v = if v == 0.0 { 0.0 } else { v };
    if v == 0.0 || (v.abs() >= 0.01 && v.abs() < 1e5) {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// Draws the series into a PNG at `path`: x on a log10 axis, y linear.
pub fn save_line_plot(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series]) -> Result<()> {
    draw_plot(path, title, x_label, y_label, series, true)
}

/// Draws the series into a PNG at `path` with both axes linear.
pub fn save_line_plot_linear(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series]) -> Result<()> {
    draw_plot(path, title, x_label, y_label, series, false)
}

fn draw_plot(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], log_x: bool) -> Result<()> {
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
    let fx = |x: f64| if log_x { x.log10() } else { x };
    let usable = |p: &(f64, f64)| (!log_x || p.0 > 0.0) && p.0.is_finite() && p.1.is_finite();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in series.iter().flat_map(|s| s.points.iter()).filter(|p| usable(p)) {
        (x0, x1, y0, y1) = (x0.min(fx(x)), x1.max(fx(x)), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let (x0, x1) = if log_x {
        (x0.floor().min(x1 - 1.0), x1.ceil().max(x0 + 1.0))
    } else {
        let m = ((x1 - x0) * 0.05).max(0.5);
        (x0 - m, x1 + m)
    };
    let pad = ((y1 - y0) * 0.1).max(0.5);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let (pw, ph) = (WIDTH as f32 - LEFT - RIGHT, HEIGHT as f32 - TOP - BOTTOM);
    let to_px = |x: f64, y: f64| -> (f32, f32) { (LEFT + ((fx(x) - x0) / (x1 - x0)) as f32 * pw, TOP + ph - ((y - y0) / (y1 - y0)) as f32 * ph) };
    let (black, grey) = (Rgb([0, 0, 0]), Rgb([220, 220, 220]));
    // Grid and ticks: decades (and 2, 5 within them) on a log x axis, nice values otherwise.
    let x_ticks: Vec<f64> = if log_x {
        ((x0 as i32)..=(x1 as i32))
            .flat_map(|e| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(e)))
            .filter(|v| v.log10() >= x0 - 1e-9 && v.log10() <= x1 + 1e-9)
            .collect()
    } else {
        ticks(x0, x1)
    };
    for v in x_ticks {
        let (px, _) = to_px(v, y0);
        draw_line_segment_mut(&mut img, (px, TOP), (px, TOP + ph), grey);
        draw_text(&mut img, px as i32 - 4 * format_tick(v).len() as i32, (TOP + ph) as i32 + 6, &format_tick(v), 1, black);
    }
    let x_left = if log_x { 10f64.powf(x0) } else { x0 };
    for v in ticks(y0, y1) {
        let (_, py) = to_px(x_left, v);
        draw_line_segment_mut(&mut img, (LEFT, py), (LEFT + pw, py), grey);
        let t = format_tick(v);
        draw_text(&mut img, LEFT as i32 - 8 * t.len() as i32 - 6, py as i32 - 4, &t, 1, black);
    }
    draw_hollow_rect_mut(&mut img, Rect::at(LEFT as i32, TOP as i32).of_size(pw as u32, ph as u32), black);
    draw_text(&mut img, LEFT as i32, 12, title, 1, black);
    draw_text(&mut img, (LEFT + pw / 2.0) as i32 - 4 * x_label.len() as i32, HEIGHT as i32 - 24, x_label, 1, black);
    draw_text(&mut img, 4, TOP as i32 - 16, y_label, 1, black);
    for (i, s) in series.iter().enumerate() {
        let c = Rgb(COLOURS[i % COLOURS.len()]);
        let p: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| usable(p)).collect();
        for w in p.windows(2) {
            draw_line_segment_mut(&mut img, to_px(w[0].0, w[0].1), to_px(w[1].0, w[1].1), c);
        }
        for &(x, y) in &p {
            let (px, py) = to_px(x, y);
            draw_filled_circle_mut(&mut img, (px as i32, py as i32), 4, c);
        }
        let ly = TOP as i32 + 10 + 20 * i as i32;
        let lx = (LEFT + pw) as i32 + 16;
        draw_line_segment_mut(&mut img, (lx as f32, ly as f32 + 4.0), (lx as f32 + 24.0, ly as f32 + 4.0), c);
        draw_filled_circle_mut(&mut img, (lx + 12, ly + 4), 4, c);
        draw_text(&mut img, lx + 32, ly, &s.label, 1, black);
    }
    super::picture::save(path, &img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(13.2, 21.7);
        assert!(t.first().unwrap() >= &13.2 && t.last().unwrap() <= &21.7 && t.len() >= 4);
        assert_eq!(format_tick(-0.0), "0");
        assert_eq!(format_tick(ticks(-2.5, 52.5)[0]), "0");
    }

    #[test]
    fn a_plot_draws_each_series_in_its_colour() {
        let dir = std::env::temp_dir().join(format!("penumbra-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.png");
        let s = vec![Series { label: "dense".into(), points: vec![(0.5, 18.0), (5.0, 20.0)] }, Series { label: "cg".into(), points: vec![(0.2, 17.0), (2.0, 19.5)] }];
        save_line_plot(&path, "t", "x", "y", &s).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(COLOURS[1]) > 50, "second series drawn");
        assert!(count(COLOURS[0]) > 50);
        // Linear x: zero and negative x are drawn too.
        let lin = dir.join("lin.png");
        let s = vec![Series { label: "a".into(), points: vec![(0.0, 12.0)] }, Series { label: "e".into(), points: vec![(0.0, 10.0), (50.0, 20.0)] }];
        save_line_plot_linear(&lin, "t", "x", "y", &s).unwrap();
        let img = image::open(&lin).unwrap().to_rgb8();
        // The legend and markers alone hold fewer than 200 pixels; the line across the plot more.
        assert!(img.pixels().filter(|p| p.0 == COLOURS[1]).count() > 400, "the line from x = 0 is drawn");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
