//! `penumbra reconstruct --sequence DIR`: every capture of a folder re-solved with one
//! calibration (`pipeline::sequence`), the chosen view over time written as an array and an
//! animation, with each frame's figures in `sequence.json`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::reconstruct::SolveArgs;
use crate::error::{Error, Result};
use crate::io::npy;
use super::arrays::ObservationFormat;
use crate::io::output::{write_atomic, OutputDir};
use crate::io::picture::{self, Picture};
use crate::pipeline::sequence::{self, SequenceSummary};
use crate::rig::Rig;
use crate::transport;
use crate::views;

/// Arguments of `reconstruct --sequence`.
#[derive(Debug, Clone)]
pub struct SequenceArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Folder of captures (.npy or .mat, one observation each, in file-name order).
    pub frames: PathBuf,
    /// How each capture's array becomes wall cells (variable, binning, orientation).
    pub format: ObservationFormat,
    /// Output folder.
    pub out: PathBuf,
    /// The solve's choices (the first frame's; the others are solved at its level).
    pub solve: SolveArgs,
    /// Frames re-solved together.
    pub batch: usize,
    /// Replace an existing output folder.
    pub force: bool,
}

/// `sequence.json`.
#[derive(Debug, Serialize)]
struct SequenceReport {
    command: &'static str,
    rig: String,
    /// The capture files, in order.
    files: Vec<String>,
    /// The wall cell whose view is written (wall-major index): the centre.
    view_cell: usize,
    /// Visibility and weights, seconds.
    transport_seconds: f64,
    /// Writing the views, seconds.
    output_seconds: f64,
    /// The whole run, seconds.
    total_seconds: f64,
    #[serde(flatten)]
    summary: SequenceSummary,
}

/// The capture files of `dir` (.npy and .mat, any case), sorted by name.
pub fn frame_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing the sequence's captures", e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("npy") || e.eq_ignore_ascii_case("mat")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(dir, "--sequence", "holds no captures (.npy or .mat files, one observation each)"));
    }
    Ok(files)
}

/// The captures of a folder, read as the solve asks for them (one batch at a time).
struct FileFrames<'a> {
    files: &'a [PathBuf],
    format: &'a ObservationFormat,
    wall: crate::rig::Grid,
}

impl sequence::FrameSource for FileFrames<'_> {
    fn frames(&self) -> usize {
        self.files.len()
    }

    fn load(&mut self, f: usize) -> Result<Vec<Vec<f64>>> {
        self.format.read(&self.files[f], &self.wall)
    }
}

/// Runs `reconstruct --sequence`.
pub fn run(args: &SequenceArgs) -> Result<PathBuf> {
    let p = super::progress("reconstruct");
    if args.solve.prior.is_constrained() {
        return Err(Error::invalid(&args.frames, "--sequence", format!("re-solves every frame with one linear operator: --prior {} is not available here (reconstruct a frame alone with --observation)", args.solve.prior.flag())));
    }
    if args.solve.ground_truth.is_some() {
        return Err(Error::invalid(&args.frames, "--sequence", "takes no --ground-truth (one light field cannot be every frame's truth)"));
    }
    let rig = Rig::load(&args.rig)?;
    let opts = args.solve.options(&rig)?;
    let files = frame_files(&args.frames)?;
    let wall = rig.wall_grid();
    // Every capture is read and checked (its shape, channels and finite values) before anything
    // is solved, so a bad one is named up front; then read again a batch at a time: a long
    // recording is never held whole.
    let mut source = FileFrames { files: &files, format: &args.format, wall };
    let mut channels = 0;
    for (i, f) in files.iter().enumerate() {
        let frame = sequence::FrameSource::load(&mut source, i)?;
        if i == 0 {
            channels = frame.len();
        } else if frame.len() != channels {
            return Err(Error::bad_array(f, format!("has {} channels, {} has {channels}; give captures of one camera", frame.len(), files[0].display())));
        }
    }
    let out = OutputDir::create(&args.out, args.force)?;
    let t0 = Instant::now();
    p("transport: visibility and weights");
    let transport = transport::compute(&rig)?;
    let transport_seconds = t0.elapsed().as_secs_f64();
    let scene = transport.scene;
    let cell = views::view_cells(&wall, 1)[0];
    // The centre view of every frame, per channel (F x C x M); one inverse FFT per channel.
    let mut shown: Vec<Vec<Vec<f64>>> = Vec::with_capacity(files.len());
    let mut output_seconds = 0.0;
    let mut sink = |_: usize, op: &crate::basis::Operator<'_>, coef: &[Vec<f64>]| -> Result<()> {
        let t = Instant::now();
        let (mut buf, mut scratch) = (Vec::new(), Vec::new());
        let view: Vec<Vec<f64>> = coef
            .iter()
            .map(|c| {
                let mut v = vec![0.0; scene.len()];
                op.view_into(cell, &op.complex_coefficients(c), &mut buf, &mut scratch, &mut v);
                v
            })
            .collect();
        for ch in &view {
            crate::pipeline::check_finite("synthesis", "a frame's view", ch)?;
        }
        shown.push(view);
        output_seconds += t.elapsed().as_secs_f64();
        Ok(())
    };
    let (_, summary) = sequence::solve_sequence(&transport, &mut source, &opts, args.batch, &p, &mut sink)?;
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    let t_write = Instant::now();
    let data = shown.iter().flat_map(|view| (0..scene.len()).flat_map(move |k| view.iter().map(move |ch| ch[k] as f32)));
    npy::write_f32(&out.file("sequence.npy"), &[shown.len(), scene.ny, scene.nx, channels], data)?;
    let white = picture::white_level(shown.iter().flatten().flatten().copied(), 0.995);
    let pictures: Vec<Picture> = shown.iter().map(|v| Picture::from_channels(scene.nx, scene.ny, &v.iter().map(|c| &c[..]).collect::<Vec<_>>())).collect();
    let zoom = picture::zoom_for(scene.nx, scene.ny, scene.dx, scene.dy, 256);
    picture::save_gif(&out.file("sequence.gif"), &pictures, white, zoom, 100)?;
    output_seconds += t_write.elapsed().as_secs_f64();
    let report = SequenceReport {
        command: "reconstruct --sequence",
        rig: format!("{} ({})", rig.name, args.rig.display()),
        files: files.iter().map(|f| f.display().to_string()).collect(),
        view_cell: cell,
        transport_seconds,
        output_seconds,
        total_seconds: t0.elapsed().as_secs_f64(),
        summary,
    };
    let text = serde_json::to_string_pretty(&report).expect("the report serialises");
    write_atomic(&out.file("sequence.json"), text.as_bytes())?;
    p(&format!(
        "{} frames, K = {}, {} solver: first {:.2} s, then {:.1} frames per second ({} at a time); total {:.2} s",
        report.files.len(), report.summary.components, report.summary.solver, report.summary.first_frame_seconds, report.summary.frames_per_second, report.summary.batch, report.total_seconds
    ));
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}
