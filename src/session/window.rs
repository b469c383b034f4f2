//! The LCD as a window (cargo feature `window`): a borderless window covering one X11 monitor
//! (chosen by index from the manifest), black, with the impulse cell's LCD pixels lit white.
//! Where no monitor geometry is available (an X server without RandR 1.5) or the manifest asks
//! for no fullscreen, a window of the manifest's `window_size` is opened at the screen's origin.
//!
//! It speaks the X11 protocol directly through `x11rb` (pure Rust, no system libraries): the
//! window is override-redirect (no window-manager decorations, no WM placement), drawing is two
//! core requests (clear, fill rectangle), and every `show` waits for the server's round trip, so
//! the frame is on screen when it returns (plus the manifest's `settle_ms` for the panel itself).

use std::time::{Duration, Instant};

use x11rb::connection::Connection;
use x11rb::protocol::randr::ConnectionExt as _;
use x11rb::protocol::xproto::{
    ConfigureWindowAux, ConnectionExt as _, CreateGCAux, CreateWindowAux, EventMask, Rectangle, StackMode, Window, WindowClass,
};
use x11rb::protocol::Event;
use x11rb::rust_connection::RustConnection;
use x11rb::wrapper::ConnectionExt as _;

use crate::error::{Error, Result};
use crate::session::devices::{Display, Shown};
use crate::session::{DisplaySpec, ImpulseGrid};

/// How long to wait for the window to be mapped before giving up.
const MAP_TIMEOUT: Duration = Duration::from_secs(5);

/// Where and how the window is opened (from the manifest's `display`, plus the X display name).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WindowOptions {
    /// The X display to connect to (None: `$DISPLAY`).
    pub x_display: Option<String>,
    /// Index of the monitor to cover (RandR order).
    pub monitor: usize,
    /// Cover the whole monitor (otherwise, or when monitors cannot be listed, `window_size`).
    pub fullscreen: bool,
    /// Window size [width, height] when not fullscreen.
    pub window_size: [usize; 2],
    /// Extra wait after each change, for the panel's response, milliseconds.
    pub settle_ms: u64,
}

impl WindowOptions {
    /// The options a manifest's display section asks for, on `$DISPLAY`; the window size
    /// defaults to the LCD size of the impulse grid.
    pub fn from_spec(spec: &DisplaySpec, grid: &ImpulseGrid) -> WindowOptions {
        WindowOptions {
            x_display: None,
            monitor: spec.monitor,
            fullscreen: spec.fullscreen,
            window_size: spec.window_size.unwrap_or(grid.lcd),
            settle_ms: spec.settle_ms,
        }
    }
}

/// A connected, mapped window showing the LCD pattern.
pub struct WindowDisplay {
    conn: RustConnection,
    window: Window,
    gc: u32,
    /// The window's geometry on the X screen [x, y, width, height].
    geometry: [i32; 4],
    /// How the window was placed: "monitor N (name)" or "window".
    placement: String,
    current: Shown,
    settle: Duration,
}

impl std::fmt::Debug for WindowDisplay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WindowDisplay").field("window", &self.window).field("geometry", &self.geometry).field("placement", &self.placement).finish()
    }
}

fn x_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Device { device: "X11 display".into(), message: format!("{what}: {e}") }
}

fn to_u16(v: usize, what: &str) -> Result<u16> {
    u16::try_from(v).map_err(|_| Error::Device { device: "X11 display".into(), message: format!("{what} {v} exceeds X11's 65535 pixel limit") })
}

impl WindowDisplay {
    /// Opens the window (blank) for an LCD of `grid.lcd` pixels. Fails with a clear error when
    /// the X display cannot be reached, the monitor does not exist, or the window would not
    /// hold the whole LCD.
    pub fn open(opts: &WindowOptions, grid: &ImpulseGrid) -> Result<WindowDisplay> {
        let name = opts.x_display.clone().or_else(|| std::env::var("DISPLAY").ok()).unwrap_or_default();
        let shown = if name.is_empty() { "$DISPLAY (unset)".to_string() } else { name.clone() };
        let (conn, screen_num) = x11rb::connect(opts.x_display.as_deref())
            .map_err(|e| Error::Device { device: format!("X11 display {shown}"), message: format!("cannot connect: {e} (is an X server running? set DISPLAY)") })?;
        let screen = conn.setup().roots.get(screen_num).cloned().ok_or_else(|| x_err("connecting", "the server has no such screen"))?;
        let monitors = monitors(&conn, screen.root);
        let (geometry, placement) = match (&monitors, opts.fullscreen) {
            (Some(list), true) => {
                let Some((mname, g)) = list.get(opts.monitor) else {
                    let names: Vec<String> = list.iter().enumerate().map(|(i, (n, g))| format!("{i}: {n} {}x{}+{}+{}", g[2], g[3], g[0], g[1])).collect();
                    return Err(Error::Device {
                        device: format!("X11 display {shown}"),
                        message: format!("no monitor {} (the server has {}: {})", opts.monitor, list.len(), names.join(", ")),
                    });
                };
                (*g, format!("monitor {} ({mname})", opts.monitor))
            }
            _ => ([0, 0, opts.window_size[0] as i32, opts.window_size[1] as i32], "window".to_string()),
        };
        if (geometry[2] as usize) < grid.lcd[0] || (geometry[3] as usize) < grid.lcd[1] {
            return Err(Error::Device {
                device: format!("X11 display {shown}"),
                message: format!(
                    "the {placement} is {}x{} pixels but the impulse grid's LCD is {}x{}; choose the LCD's monitor or set display.window_size",
                    geometry[2], geometry[3], grid.lcd[0], grid.lcd[1]
                ),
            });
        }
        let (w, h) = (to_u16(geometry[2] as usize, "window width")?, to_u16(geometry[3] as usize, "window height")?);
        let window = conn.generate_id().map_err(|e| x_err("allocating a window id", e))?;
        let aux = CreateWindowAux::new()
            .background_pixel(screen.black_pixel)
            .override_redirect(1)
            .event_mask(EventMask::EXPOSURE | EventMask::STRUCTURE_NOTIFY);
        conn.create_window(x11rb::COPY_DEPTH_FROM_PARENT, window, screen.root, geometry[0] as i16, geometry[1] as i16, w, h, 0, WindowClass::INPUT_OUTPUT, 0, &aux)
            .map_err(|e| x_err("creating the window", e))?;
        let title = b"penumbra LCD";
        let _ = conn.change_property8(x11rb::protocol::xproto::PropMode::REPLACE, window, x11rb::protocol::xproto::AtomEnum::WM_NAME, x11rb::protocol::xproto::AtomEnum::STRING, title);
        let gc = conn.generate_id().map_err(|e| x_err("allocating a graphics context", e))?;
        conn.create_gc(gc, window, &CreateGCAux::new().foreground(screen.white_pixel).graphics_exposures(0)).map_err(|e| x_err("creating a graphics context", e))?;
        conn.map_window(window).map_err(|e| x_err("mapping the window", e))?;
        conn.configure_window(window, &ConfigureWindowAux::new().stack_mode(StackMode::ABOVE)).map_err(|e| x_err("raising the window", e))?;
        conn.flush().map_err(|e| x_err("flushing", e))?;
        let mut d = WindowDisplay { conn, window, gc, geometry, placement, current: Shown::Blank, settle: Duration::from_millis(opts.settle_ms) };
        d.wait_mapped()?;
        d.redraw()?;
        Ok(d)
    }

    /// The window's geometry on the X screen [x, y, width, height].
    pub fn geometry(&self) -> [i32; 4] {
        self.geometry
    }

    /// How the window was placed ("monitor N (name)" or "window").
    pub fn placement(&self) -> &str {
        &self.placement
    }

    /// Waits (up to [`MAP_TIMEOUT`]) for the first Expose: drawing before it is lost.
    fn wait_mapped(&mut self) -> Result<()> {
        let t0 = Instant::now();
        loop {
            match self.conn.poll_for_event().map_err(|e| x_err("waiting for the window", e))? {
                Some(Event::Expose(_)) => return Ok(()),
                Some(_) => {}
                None if t0.elapsed() > MAP_TIMEOUT => {
                    return Err(x_err("mapping the window", format!("not shown within {} s", MAP_TIMEOUT.as_secs())));
                }
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    }

    /// Draws `self.current` and waits for the server to have done it.
    fn redraw(&mut self) -> Result<()> {
        let c = &self.conn;
        c.clear_area(false, self.window, 0, 0, 0, 0).map_err(|e| x_err("blanking", e))?;
        if let Shown::Cell { rect, .. } | Shown::All { rect } = self.current {
            let r = Rectangle {
                x: i16::try_from(rect[0]).map_err(|_| x_err("lighting a cell", "x beyond 32767"))?,
                y: i16::try_from(rect[1]).map_err(|_| x_err("lighting a cell", "y beyond 32767"))?,
                width: to_u16(rect[2], "cell width")?,
                height: to_u16(rect[3], "cell height")?,
            };
            c.poly_fill_rectangle(self.window, self.gc, &[r]).map_err(|e| x_err("lighting a cell", e))?;
        }
        // A round trip: the server has executed everything before it.
        c.get_input_focus().map_err(|e| x_err("syncing", e))?.reply().map_err(|e| x_err("syncing", e))?;
        Ok(())
    }
}

/// The RandR 1.5 monitors (name, [x, y, w, h]) of the screen, or None if the server has none.
fn monitors(conn: &RustConnection, root: Window) -> Option<Vec<(String, [i32; 4])>> {
    let reply = conn.randr_get_monitors(root, true).ok()?.reply().ok()?;
    let list: Vec<(String, [i32; 4])> = reply
        .monitors
        .iter()
        .map(|m| {
            let name = conn.get_atom_name(m.name).ok().and_then(|c| c.reply().ok()).map(|r| String::from_utf8_lossy(&r.name).into_owned()).unwrap_or_default();
            (name, [m.x as i32, m.y as i32, m.width as i32, m.height as i32])
        })
        .collect();
    (!list.is_empty()).then_some(list)
}

impl Display for WindowDisplay {
    fn show(&mut self, what: Shown) -> Result<()> {
        // Drain events (a later Expose means the server lost our drawing: it is redrawn below).
        while let Some(_ev) = self.conn.poll_for_event().map_err(|e| x_err("reading events", e))? {}
        let lit = match what {
            Shown::Cell { rect, row, col } => Some((rect, format!("cell ({row}, {col})"))),
            Shown::All { rect } => Some((rect, "the whole impulse grid".to_string())),
            Shown::Blank => None,
        };
        if let Some((rect, what)) = lit {
            let g = self.geometry;
            if rect[0] + rect[2] > g[2] as usize || rect[1] + rect[3] > g[3] as usize {
                return Err(x_err("lighting a cell", format!("{what} at {rect:?} lies outside the {}x{} window", g[2], g[3])));
            }
        }
        self.current = what;
        self.redraw()?;
        if !self.settle.is_zero() {
            std::thread::sleep(self.settle);
        }
        Ok(())
    }
}

impl Drop for WindowDisplay {
    fn drop(&mut self) {
        let _ = self.conn.destroy_window(self.window);
        let _ = self.conn.flush();
    }
}
