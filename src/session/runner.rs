//! Taking a session's frames: a capture thread drives the display and camera and stores every
//! frame (atomically, then journaled) while worker threads decode and process the frames already
//! taken, connected by crossbeam channels so that capture never waits for processing. Frames in
//! the journal from an earlier, interrupted run are not captured again, only processed.
//!
//! Test hook: `PENUMBRA_ABORT_AFTER_FRAMES=N` aborts the process (no clean-up, like a kill) right
//! after the N-th frame this process captured has been journaled.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use crossbeam_channel::unbounded;

use crate::error::{Error, Result};
use crate::io::output::FolderLock;
use crate::session::frames::{self, FrameImage};
use crate::session::devices::{shown_for, Camera, Display, ExternalCommandCamera, ExternalCommandDisplay, ReplayCamera, ReplayDisplay};
use crate::session::journal::{Entry, Journal};
use crate::session::{fnv64, Session};

/// The environment variable of the abort test hook.
pub const ABORT_ENV: &str = "PENUMBRA_ABORT_AFTER_FRAMES";

static CAPTURED_HERE: AtomicUsize = AtomicUsize::new(0);

/// A session's working folder: `frames/` (every captured frame) and `journal.jsonl`, locked
/// (advisory, [`FolderLock`]) for as long as the store is open.
pub struct Store {
    /// The folder.
    pub dir: PathBuf,
    /// Its journal.
    pub journal: Journal,
    /// Held while the store is open: a second run on the folder is refused.
    _lock: FolderLock,
}

impl Store {
    /// Opens the working folder `dir` of `command` for `session`: resumes an unfinished run of the
    /// same manifest, starts a new one in an absent or empty folder, and refuses anything else
    /// (a finished run, another folder) unless `force`, which starts over. Another run holding
    /// the folder is refused ([`Error::Locked`]) before anything in it is read or changed. A
    /// journal's dropped last line is reported through `progress` (a `warning:` line).
    pub fn open(dir: &Path, session: &Session, command: &str, force: bool, progress: &dyn Fn(&str)) -> Result<Store> {
        let named = dir.components().next_back().is_some_and(|c| matches!(c, std::path::Component::Normal(_)));
        if !named {
            return Err(Error::invalid(dir, "--out", "name a new folder (not ., .. or /)"));
        }
        if dir.exists() && !dir.is_dir() {
            return Err(Error::invalid(dir, "--out", "exists and is not a folder; choose another --out"));
        }
        // The lock is on the folder itself, so the folder stays (only its contents go on --force).
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "creating the session folder", e))?;
        let lock = FolderLock::acquire(dir)?;
        let journal = dir.join("journal.jsonl");
        let list = |dir: &Path| std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing the session folder", e));
        if force {
            for entry in list(dir)?.flatten() {
                let p = entry.path();
                let gone = if entry.file_type().is_ok_and(|t| t.is_dir()) { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                gone.map_err(|e| Error::io(&p, "removing the old session's files (--force)", e))?;
            }
        } else if list(dir)?.next().is_some() && !journal.exists() {
            return Err(Error::OutputExists { path: dir.into() });
        }
        // The journal comes first: a folder killed before it exists is still empty.
        let journal = Journal::open(&journal, &session.fingerprint, command)?;
        if let Some(w) = &journal.warning {
            progress(&format!("warning: {w}"));
        }
        std::fs::create_dir_all(dir.join("frames")).map_err(|e| Error::io(dir, "creating the frames folder", e))?;
        // Products half-written by a killed run (write_atomic's temporary files) are stale.
        for entry in list(dir)?.flatten() {
            let p = entry.path();
            if p.is_file() && p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.starts_with("tmp-")) {
                let _ = std::fs::remove_file(&p);
            }
        }
        Ok(Store { dir: dir.into(), journal, _lock: lock })
    }

    /// Where frame `file` is stored.
    pub fn frame_path(&self, file: &Path) -> PathBuf {
        self.dir.join("frames").join(file)
    }
}

/// The devices for a run: replaying `replay` (a recorded session folder) or live, as the
/// manifest's `camera` and `display` say.
pub fn devices(session: &Session, replay: Option<&Path>) -> Result<(Box<dyn Display>, Box<dyn Camera>)> {
    if let Some(dir) = replay {
        return Ok((Box::new(ReplayDisplay::default()), Box::new(ReplayCamera { dir: dir.into() })));
    }
    let m = &session.manifest;
    let camera: Box<dyn Camera> = match (m.camera.backend.as_str(), &m.camera.command) {
        ("command", Some(c)) => Box::new(ExternalCommandCamera { command: c.clone() }),
        ("command", None) => return Err(Error::invalid(&session.path, "camera.command", "backend \"command\" needs a command template with {path}")),
        ("nokhwa", _) => nokhwa_camera(session)?,
        (b, _) => return Err(Error::invalid(&session.path, "camera.backend", format!("\"{b}\" is a recorded session: pass --replay FOLDER to replay it, or set backend \"command\" or \"nokhwa\" for a live one"))),
    };
    let display: Box<dyn Display> = match &m.display {
        Some(d) if d.backend == "command" => match &d.command {
            Some(c) => Box::new(ExternalCommandDisplay { command: c.clone(), blank_command: d.blank_command.clone() }),
            None => return Err(Error::invalid(&session.path, "display.command", "backend \"command\" needs a command template with {row} {col}")),
        },
        Some(d) if d.backend == "window" => window_display(session, d)?,
        Some(d) => return Err(Error::invalid(&session.path, "display.backend", format!("\"{}\" cannot run live; use \"window\" or \"command\"", d.backend))),
        None => return Err(Error::invalid(&session.path, "display", "a live session needs a display (backend \"window\" or \"command\")")),
    };
    Ok((display, camera))
}

/// The window display the manifest asks for (cargo feature `window`).
#[cfg(feature = "window")]
fn window_display(session: &Session, spec: &crate::session::DisplaySpec) -> Result<Box<dyn Display>> {
    let grid = &session.manifest.impulse_grid;
    let opts = crate::session::window::WindowOptions::from_spec(spec, grid);
    Ok(Box::new(crate::session::window::WindowDisplay::open(&opts, grid)?))
}

/// Without the `window` feature the backend is refused with what to do.
#[cfg(not(feature = "window"))]
fn window_display(session: &Session, _spec: &crate::session::DisplaySpec) -> Result<Box<dyn Display>> {
    Err(Error::invalid(&session.path, "display.backend", "\"window\" needs penumbra built with `--features window`"))
}

/// The V4L2 camera the manifest asks for (cargo feature `camera`).
#[cfg(feature = "camera")]
fn nokhwa_camera(session: &Session) -> Result<Box<dyn Camera>> {
    let spec = &session.manifest.camera;
    let device = spec.device.as_deref().unwrap_or("0");
    Ok(Box::new(crate::session::webcam::NokhwaCamera::open(device, spec.resolution, spec.discard_frames)?))
}

/// Without the `camera` feature the backend is refused with what to do.
#[cfg(not(feature = "camera"))]
fn nokhwa_camera(session: &Session) -> Result<Box<dyn Camera>> {
    Err(Error::invalid(&session.path, "camera.backend", "\"nokhwa\" needs penumbra built with `--features camera`"))
}

/// Captures one frame into `dest` atomically (temporary name, fsync, rename) and journals it.
fn take(store: &mut Store, session: &Session, index: usize, display: &mut dyn Display, camera: &mut dyn Camera) -> Result<()> {
    let entry = &session.manifest.frames[index];
    let dest = store.frame_path(&entry.file);
    if let Some(parent) = dest.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, "creating the frames folder", e))?;
    }
    if let Some(what) = shown_for(entry, &session.manifest.impulse_grid, &session.rig.scene_grid()) {
        display.show(what)?;
    }
    let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Keep the extension: external cameras may choose the format by it.
    let tmp = dest.with_file_name(format!(".capturing-{name}"));
    let _ = std::fs::remove_file(&tmp);
    camera.capture(entry, &tmp)?;
    let bytes = crate::input::read(&tmp).map_err(|e| Error::io(&tmp, "reading the captured frame", e))?;
    if crate::io::output::disk_budget(bytes.len()) < bytes.len() {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&dest, "storing the captured frame", crate::io::output::disk_full()));
    }
    std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| Error::io(&tmp, "syncing the captured frame", e))?;
    std::fs::rename(&tmp, &dest).map_err(|e| Error::io(&dest, "moving the captured frame into place", e))?;
    // Make the rename durable before the journal says the frame exists.
    if let Some(parent) = dest.parent() {
        std::fs::File::open(parent).and_then(|d| d.sync_all()).map_err(|e| Error::io(parent, "syncing the frames folder", e))?;
    }
    store.journal.append(&Entry::Frame { index, file: entry.file.clone(), bytes: bytes.len() as u64, hash: fnv64(&bytes) })?;
    let n = CAPTURED_HERE.fetch_add(1, Ordering::SeqCst) + 1;
    if std::env::var(ABORT_ENV).ok().and_then(|v| v.parse::<usize>().ok()) == Some(n) {
        let _ = writeln!(std::io::stderr(), "[session] {ABORT_ENV}={n}: aborting after {n} captured frames");
        std::process::abort();
    }
    Ok(())
}

/// Checks that a journaled frame is still there, unchanged in size.
fn check_stored(store: &Store, index: usize) -> Result<PathBuf> {
    let Some(Entry::Frame { file, bytes, .. }) = store.journal.frames.get(&index) else { unreachable!("only journaled frames are checked") };
    let path = store.frame_path(file);
    match std::fs::metadata(&path) {
        Ok(m) if m.len() == *bytes => Ok(path),
        _ => Err(Error::bad_array(&path, format!("the journal records this frame ({bytes} bytes) but the file is missing or changed; pass --force to start the session over"))),
    }
}

/// A frame in the session folder, as processing sees it.
#[derive(Debug, Clone)]
pub struct StoredFrame {
    /// The file in the session folder's `frames/`.
    pub stored: PathBuf,
    /// What messages about the frame name: the user's file it is a copy of (a replay), else
    /// the stored file itself (a live capture's original).
    pub shown: PathBuf,
    /// The .mat variable the manifest names for the frame.
    pub variable: Option<String>,
}

impl StoredFrame {
    /// Decodes the stored frame ([`frames::load_named`]); errors name [`StoredFrame::shown`].
    pub fn load(&self) -> Result<FrameImage> {
        frames::load_named(&self.stored, &self.shown, self.variable.as_deref())
    }
}

/// Takes (or reuses from the journal) the frames `indices` and processes each with `process`
/// (manifest index, stored frame) on worker threads. Returns the results in `indices` order.
#[allow(clippy::too_many_arguments)]
pub fn run_frames<T: Send>(
    session: &Session,
    store: &mut Store,
    indices: &[usize],
    display: &mut dyn Display,
    camera: &mut dyn Camera,
    process: &(dyn Fn(usize, &StoredFrame) -> Result<T> + Sync),
    label: &str,
    progress: &dyn Fn(&str),
) -> Result<Vec<T>> {
    let total = indices.len();
    let stop = AtomicBool::new(false);
    let (work_tx, work_rx) = unbounded::<(usize, StoredFrame)>();
    let shown: Vec<Option<PathBuf>> = indices.iter().map(|&i| camera.source(&session.manifest.frames[i])).collect();
    let (done_tx, done_rx) = unbounded::<(usize, Result<T>)>();
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 4);
    let already = indices.iter().filter(|i| store.journal.frames.contains_key(i)).count();
    if already > 0 {
        progress(&format!("{label}: {already} of {total} frames are in the journal already; capturing the other {}", total - already));
    }
    std::thread::scope(|s| {
        let stop = &stop;
        let capture = s.spawn(move || -> Result<()> {
            for (k, &i) in indices.iter().enumerate() {
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                if !store.journal.frames.contains_key(&i) {
                    take(store, session, i, display, camera)?;
                }
                let stored = check_stored(store, i)?;
                let shown = shown[k].clone().unwrap_or_else(|| stored.clone());
                let variable = session.manifest.frames[i].variable.clone();
                if work_tx.send((k, StoredFrame { stored, shown, variable })).is_err() {
                    break;
                }
            }
            Ok(())
        });
        for _ in 0..workers {
            let (rx, tx) = (work_rx.clone(), done_tx.clone());
            s.spawn(move || {
                for (k, frame) in rx.iter() {
                    if stop.load(Ordering::SeqCst) {
                        break;
                    }
                    if tx.send((k, process(indices[k], &frame))).is_err() {
                        break;
                    }
                }
            });
        }
        drop((work_rx, done_tx));
        let mut out: Vec<Option<T>> = (0..total).map(|_| None).collect();
        let mut done = 0;
        let mut counter = crate::progress::Counter::new(label, total, progress);
        let mut failure = None;
        for (k, r) in done_rx.iter() {
            match r {
                Ok(v) => out[k] = Some(v),
                Err(e) => {
                    stop.store(true, Ordering::SeqCst);
                    failure.get_or_insert(e);
                    continue;
                }
            }
            done += 1;
            counter.set(done);
        }
        let captured = capture.join().map_err(|_| Error::Refused("the capture thread stopped unexpectedly".into()))?;
        captured?;
        if let Some(e) = failure {
            return Err(e);
        }
        Ok(out.into_iter().map(|v| v.expect("every frame was processed")).collect())
    })
}
