//! Line plots as PNG (the error-against-run-time report, Fig. 6, score curves) drawn with
//! `plotters` into an RGB buffer: axes with ticks and a mesh, labels, title and legend in the
//! embedded DejaVu Sans of [`super::text`], one coloured polyline with markers per series. The x
//! axis is logarithmic (run times span decades) in [`save_line_plot`] and linear in
//! [`save_line_plot_linear`] (e.g. dB against dB).

use std::ops::Range;
use std::path::Path;

use image::{Rgb, RgbImage};
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::text;
use crate::error::{Error, Result};

/// One curve: a label and its (x, y) points, joined in the order given (e.g. increasing K).
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x > 0 for the log axis).
    pub points: Vec<(f64, f64)>,
}

/// Width of every plot, pixels.
pub const WIDTH: u32 = 960;
/// Height of every plot, pixels.
pub const HEIGHT: u32 = 600;
/// Width of the legend strip at the right.
const RIGHT: u32 = 230;
/// Height of the title strip at the top.
const TOP: u32 = 40;
const COLOURS: [[u8; 3]; 6] = [[0, 0, 0], [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189]];

/// A tick label: two decimals at most with trailing zeros cut, `-0` printed as `0`, and an
/// exponent for very small or large values.
fn format_tick(v: f64) -> String {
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

/// The axis ranges covering every usable point: x in data units (decades rounded out on a log
/// axis), y padded by a tenth of its span (at least 0.5).
fn ranges(series: &[Series], log_x: bool) -> (Range<f64>, Range<f64>) {
    let fx = |x: f64| if log_x { x.log10() } else { x };
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in series.iter().flat_map(|s| s.points.iter()).filter(|p| usable(p, log_x)) {
        (x0, x1, y0, y1) = (x0.min(fx(x)), x1.max(fx(x)), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let x = if log_x {
        let (a, b) = (x0.floor().min(x1 - 1.0), x1.ceil().max(x0 + 1.0));
        10f64.powf(a)..10f64.powf(b)
    } else {
        let m = ((x1 - x0) * 0.05).max(0.5);
        x0 - m..x1 + m
    };
    let pad = ((y1 - y0) * 0.1).max(0.5);
    (x, y0 - pad..y1 + pad)
}

fn usable(p: &(f64, f64), log_x: bool) -> bool {
    (!log_x || p.0 > 0.0) && p.0.is_finite() && p.1.is_finite()
}

fn draw_plot(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], log_x: bool) -> Result<()> {
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
    let (x, y) = ranges(series, log_x);
    let drawn = {
        let root = BitMapBackend::with_buffer(img.as_mut(), (WIDTH, HEIGHT)).into_drawing_area();
        let labels = Labels { title, x_label, y_label };
        let r = if log_x { chart(&root, x.log_scale(), y, &labels, series, log_x) } else { chart(&root, x, y, &labels, series, log_x) };
        r.and_then(|()| root.present().map_err(|e| e.to_string()))
    };
    drawn.map_err(|e| Error::bad_array(path, format!("cannot draw the plot: {e}")))?;
    super::picture::save(path, &img)
}

struct Labels<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
}

/// Title strip, chart with mesh and axis labels, and the legend strip at the right.
fn chart<XR>(root: &DrawingArea<BitMapBackend<'_>, Shift>, x: XR, y: Range<f64>, labels: &Labels, series: &[Series], log_x: bool) -> std::result::Result<(), String>
where
    XR: AsRangedCoord<Value = f64>,
    XR::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let black = RGBColor(0, 0, 0);
    let (head, body) = root.split_vertically(TOP);
    head.draw(&Text::new(labels.title.to_string(), (80, 12), text::style(18.0, black))).map_err(e)?;
    let (plot, legend) = body.split_horizontally(WIDTH - RIGHT);
    let mut c = ChartBuilder::on(&plot).margin_left(8).margin_right(10).margin_bottom(10).x_label_area_size(48).y_label_area_size(70).build_cartesian_2d(x, y).map_err(e)?;
    c.configure_mesh()
        .x_desc(labels.x_label)
        .y_desc(labels.y_label)
        .label_style(text::style(13.0, black).pos(Default::default()))
        .axis_desc_style(text::style(14.0, black).pos(Default::default()))
        .x_label_formatter(&|v| format_tick(*v))
        .y_label_formatter(&|v| format_tick(*v))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()
        .map_err(e)?;
    for (i, s) in series.iter().enumerate() {
        let [r, g, b] = COLOURS[i % COLOURS.len()];
        let colour = RGBColor(r, g, b);
        let p: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| usable(p, log_x)).collect();
        c.draw_series(LineSeries::new(p.iter().copied(), colour.stroke_width(2))).map_err(e)?;
        c.draw_series(p.iter().map(|&q| Circle::new(q, 4, colour.filled()))).map_err(e)?;
        let ly = 10 + 22 * i as i32;
        legend.draw(&PathElement::new(vec![(16, ly + 7), (40, ly + 7)], colour.stroke_width(2))).map_err(e)?;
        legend.draw(&Circle::new((28, ly + 7), 4, colour.filled())).map_err(e)?;
        legend.draw(&Text::new(s.label.clone(), (48, ly), text::style(14.0, black))).map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_print_round() {
        assert_eq!(format_tick(-0.0), "0");
        assert_eq!(format_tick(2.50), "2.5");
        assert_eq!(format_tick(20.0), "20");
        assert_eq!(format_tick(0.001), "1e-3");
        let (x, y) = ranges(&[Series { label: "a".into(), points: vec![(0.5, 18.0), (5.0, 20.0)] }], true);
        assert!((x.start - 0.1).abs() < 1e-12 && (x.end - 10.0).abs() < 1e-12, "decades rounded out: {x:?}");
        assert!((y.start - 17.5).abs() < 1e-12 && (y.end - 20.5).abs() < 1e-12, "{y:?}");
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

    #[test]
    fn a_plot_png_has_its_size_text_in_the_title_and_ink_in_the_plot_area() {
        let dir = std::env::temp_dir().join(format!("penumbra-plot-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.png");
        let s = vec![Series { label: "dense".into(), points: vec![(0.3, 15.0), (3.0, 19.0), (30.0, 21.0)] }];
        save_line_plot(&path, "Error against run time", "seconds", "view PSNR (dB)", &s).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        let not_white = |x0: u32, x1: u32, y0: u32, y1: u32| (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255]).count();
        // The title strip holds only the title: anti-aliased glyphs, dark and grey pixels.
        let title = not_white(0, WIDTH, 0, TOP);
        assert!(title > 150, "title text rendered: {title} pixels");
        let greys = (0..TOP).flat_map(|y| (0..WIDTH).map(move |x| (x, y))).filter(|&(x, y)| {
            let p = img.get_pixel(x, y).0[0];
            p > 30 && p < 225
        });
        assert!(greys.count() > 20, "anti-aliased edges: a real font, not a bitmap one");
        // Inside the plot area, away from the axes: the series in its colour.
        let blue = (TOP + 20..HEIGHT - 80).flat_map(|y| (100..WIDTH - RIGHT - 20).map(move |x| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0 == COLOURS[0]).count();
        assert!(blue > 200, "series drawn in the plot area: {blue}");
        // The legend strip holds the label text next to its marker.
        assert!(not_white(WIDTH - RIGHT + 48, WIDTH, TOP, TOP + 40) > 50, "legend label rendered");
        // Tick labels under the x axis.
        assert!(not_white(70, WIDTH - RIGHT, HEIGHT - 58, HEIGHT - 30) > 100, "x tick labels and axis text");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
