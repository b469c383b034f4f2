//! The LCD window display under Xvfb (cargo feature `window`): opens the window, lights an
//! impulse cell, takes a screenshot of the root window (X11 GetImage) and checks that the lit
//! rectangle is where the impulse grid puts it; blanking leaves the screen dark. Skips (passes,
//! saying why) when Xvfb is not installed.
#![cfg(feature = "window")]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use penumbra::session::devices::{Display, Shown};
use penumbra::session::window::{WindowDisplay, WindowOptions};
use penumbra::session::ImpulseGrid;
use x11rb::connection::Connection;
use x11rb::protocol::xproto::{ConnectionExt, ImageFormat};

const SCREEN: [usize; 2] = [800, 600];

/// An Xvfb server, killed when dropped.
struct Xvfb {
    child: Child,
    display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts Xvfb on a free display number (it picks one and writes it to stdout), or None with a
/// note when Xvfb is not installed.
fn xvfb() -> Option<Xvfb> {
    let screen = format!("{}x{}x24", SCREEN[0], SCREEN[1]);
    let spawned = Command::new("Xvfb").args(["-displayfd", "1", "-screen", "0", &screen, "-nolisten", "tcp", "-noreset"]).stdout(Stdio::piped()).stderr(Stdio::null()).spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) => {
            eprintln!("SKIP: Xvfb is not installed or cannot start ({e}); on Debian: apt-get install xvfb");
            return None;
        }
    };
    let mut line = String::new();
    let read = BufReader::new(child.stdout.take().expect("piped")).read_line(&mut line);
    if read.is_err() || line.trim().is_empty() {
        let _ = child.kill();
        let _ = child.wait();
        eprintln!("SKIP: Xvfb started but reported no display number");
        return None;
    }
    Some(Xvfb { child, display: format!(":{}", line.trim()) })
}

fn grid() -> ImpulseGrid {
    ImpulseGrid { lcd: [640, 480], origin: [40, 30], pitch: [50, 40], cell: [30, 20] }
}

/// The root window's pixels as grey levels (max of R, G, B), row-major.
fn screenshot(display: &str) -> Vec<u8> {
    let (conn, n) = x11rb::connect(Some(display)).expect("connect for the screenshot");
    let root = conn.setup().roots[n].root;
    let img = conn.get_image(ImageFormat::Z_PIXMAP, root, 0, 0, SCREEN[0] as u16, SCREEN[1] as u16, !0).unwrap().reply().unwrap();
    assert_eq!(img.depth, 24);
    let bpp = img.data.len() / (SCREEN[0] * SCREEN[1]);
    assert_eq!(bpp, 4, "expected 32 bits per pixel at depth 24");
    img.data.chunks_exact(4).map(|p| p[0].max(p[1]).max(p[2])).collect()
}

/// Bounding box [x, y, w, h] of pixels brighter than half, and how many there are.
fn lit_box(pix: &[u8]) -> Option<([usize; 4], usize)> {
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (usize::MAX, usize::MAX, 0, 0, 0);
    for (i, &v) in pix.iter().enumerate() {
        if v > 128 {
            let (x, y) = (i % SCREEN[0], i / SCREEN[0]);
            (x0, y0, x1, y1, n) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y), n + 1);
        }
    }
    (n > 0).then(|| ([x0, y0, x1 - x0 + 1, y1 - y0 + 1], n))
}

fn assert_near(found: [usize; 4], expected: [usize; 4]) {
    for k in 0..4 {
        assert!(found[k].abs_diff(expected[k]) <= 1, "lit rectangle {found:?} is not within 1 px of {expected:?}");
    }
}

/// Lights `cells` one after another on a window opened with `opts`; checks each screenshot
/// against the grid moved by the window's origin, then blanks and checks the screen is dark.
fn check(x: &Xvfb, opts: WindowOptions, cells: &[(usize, usize)]) -> String {
    let g = grid();
    let mut d = WindowDisplay::open(&opts, &g).expect("open the window display");
    let [ox, oy, ..] = d.geometry();
    for &(row, col) in cells {
        let rect = g.rect(row, col);
        d.show(Shown::Cell { row, col, rect }).unwrap();
        let expected = [rect[0] + ox as usize, rect[1] + oy as usize, rect[2], rect[3]];
        let (found, n) = lit_box(&screenshot(&x.display)).expect("something is lit");
        println!("{}: cell ({row}, {col}): lit rectangle found {found:?}, expected {expected:?} ({n} lit pixels)", d.placement());
        assert_near(found, expected);
        assert!(n.abs_diff(rect[2] * rect[3]) <= rect[2] + rect[3] + 1, "{n} lit pixels, expected {}", rect[2] * rect[3]);
    }
    d.show(Shown::Blank).unwrap();
    let pix = screenshot(&x.display);
    let max = pix.iter().copied().max().unwrap_or(0);
    println!("{}: blank: brightest pixel {max}", d.placement());
    assert!(max < 16, "blank screen has a pixel at {max}");
    d.placement().to_string()
}

#[test]
fn window_lights_the_impulse_cell_under_xvfb() {
    let Some(x) = xvfb() else { return };
    let opts = WindowOptions { x_display: Some(x.display.clone()), monitor: 0, fullscreen: true, window_size: grid().lcd, settle_ms: 0 };
    let placement = check(&x, opts.clone(), &[(2, 3), (0, 0), (7, 11)]);
    println!("fullscreen placement: {placement}");

    // Not fullscreen: a window of the given size at the screen's origin.
    let windowed = WindowOptions { fullscreen: false, ..opts.clone() };
    assert_eq!(check(&x, windowed, &[(5, 1)]), "window");

    // A monitor that does not exist, or a window smaller than the LCD: clear errors.
    if placement.starts_with("monitor") {
        let err = WindowDisplay::open(&WindowOptions { monitor: 5, ..opts.clone() }, &grid()).unwrap_err().to_string();
        assert!(err.contains("no monitor 5"), "{err}");
    }
    let err = WindowDisplay::open(&WindowOptions { fullscreen: false, window_size: [320, 240], ..opts.clone() }, &grid()).unwrap_err().to_string();
    assert!(err.contains("640x480"), "{err}");
    let err = WindowDisplay::open(&WindowOptions { x_display: Some(":4242".into()), ..opts }, &grid()).unwrap_err().to_string();
    assert!(err.contains(":4242") && err.contains("cannot connect"), "{err}");
}
