//! `penumbra simulate-session`: a recorded lab session made by the simulator, in the dataset
//! format of docs/dataset.md. A camera photographs the wall in perspective (its corners land on a
//! non-rectangular quadrilateral), with room light, a saturated glint (masked by the manifest's
//! ignore region) and sensor noise; frames are 16-bit CFA DNG (RGGB, black 512, white 16383) or
//! 16-bit RGB PNG. Frames: 2 dark, one impulse per scene cell (the transport column of that cell,
//! i.e. the wall lit by that LCD cell alone), 5 backgrounds and 5 captures of the scene
//! (exposure 5 s). The photographed wall is rendered `--wall-supersample` times finer per axis
//! than the rig's wall grid (default 3), so the photos hold shadow edges inside wall cells as a
//! real wall does. `lightfield.npy` is the ground truth on the rig's grids in the units of the
//! processed capture (normalised sensor units per second), and `observation-ideal.npy` the rig
//! model's noise-free observation in the same units, so reconstructions can be scored.
//!
//! `--impulses corners` writes impulse frames of the four corner cells and the centre only and
//! asks for a few-impulse calibration (`"calibration": "fit"`); `--pose-error` photographs the
//! occluders moved from where the manifest's rig states them, `--emitter` a display whose
//! emission differs from the rig's profile; `--albedo`, `--vignetting` and `--blur` change every
//! photo as `sim::camera::WallCamera` does (a gain adds flat-field frames), `--ambient` adds
//! light to the captures that the backgrounds do not hold, and `--peak-photons` sets the
//! sensor's shot noise. Impulses are photographed with at least `PHOTO_SCENE_SUPERSAMPLE`^2
//! points per LCD cell.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::formats::dng::write_dng;
use crate::formats::raw::CfaFrame;
use crate::io::npy;
use crate::io::output::{write_atomic, OutputDir};
use crate::pipeline::{white_of, write_lightfield_products};
use crate::rig::Rig;
use crate::sim::camera::WallCamera;
use crate::session::homography::{Homography, Resampler};
use crate::rig::pose::Pose;
use crate::session::{CalibrationMode, CameraSpec, FrameEntry, ImpulseGrid, Manifest, RigRef, Role, ThresholdSpec, FORMAT};
use crate::sim::{self, LightField, Scene};
use crate::transport;

/// Frame file format of a simulated session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    /// 16-bit CFA DNG (read back through rawler).
    Dng,
    /// 16-bit RGB PNG.
    Png,
}

/// Arguments of `simulate-session`.
#[derive(Debug, Clone)]
pub struct SimulateSessionArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Scene file.
    pub scene: PathBuf,
    /// Output folder (the session).
    pub out: PathBuf,
    /// Frame format.
    pub format: FrameFormat,
    /// Sensor size [width, height], pixels.
    pub camera: [usize; 2],
    /// Noise seed.
    pub seed: u64,
    /// The photographed wall is rendered on a grid this many times finer per axis than the rig's
    /// (the real wall is continuous; 1 = exactly the rig's wall cells).
    pub wall_supersample: usize,
    /// Which scene cells get an impulse frame.
    pub impulses: ImpulseSet,
    /// The occluders' true pose relative to the rig file's: the photos are taken with them
    /// moved, the manifest states the rig as it is (a tape-measure error to calibrate away).
    pub pose_error: Option<Pose>,
    /// What the photographed wall departs from the model's by: its albedo texture and the
    /// lens's vignetting and blur (in the rig's wall cells) in every photo (with a gain, the
    /// session also holds flat-field frames); ambient light in the captures that the
    /// backgrounds do not hold (the room's light changed between them); the photons counted at
    /// the captures' peak (None: `DEFAULT_PEAK_PHOTONS`).
    pub photo: WallCamera,
    /// The display's true emission exponents [x, y] in every photo (None: the rig's profile);
    /// the manifest states the rig as it is.
    pub emitter: Option<[f64; 2]>,
    /// Replace an existing output folder.
    pub force: bool,
}

/// The impulse frames of a simulated session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImpulseSet {
    /// One per scene cell (per-cell calibration).
    All,
    /// The four corner cells and the centre one; the manifest asks for `"calibration": "fit"`.
    Corners,
}

impl ImpulseSet {
    /// The scene cells (m = row * Mx + col) that get a frame, in row-major order.
    pub fn cells(&self, scene: &crate::rig::Grid) -> Vec<usize> {
        match self {
            ImpulseSet::All => (0..scene.len()).collect(),
            ImpulseSet::Corners => {
                let (nx, ny) = (scene.nx, scene.ny);
                let mut cells = vec![0, nx - 1, (ny / 2) * nx + nx / 2, (ny - 1) * nx, ny * nx - 1];
                cells.sort_unstable();
                cells.dedup();
                cells
            }
        }
    }
}

/// Photons counted where a capture peaks when `--peak-photons` is not given: the sensor's
/// shot noise, variance 1e-4 v in normalised units at the captures' peak of 0.6.
pub const DEFAULT_PEAK_PHOTONS: f64 = 6000.0;
/// Where the captures peak, as a fraction of the sensor's range (impulses peak at half of it).
const CAPTURE_PEAK: f64 = 0.6;
/// How far above `CAPTURE_PEAK` a capture may reach with its ambient light and wall gain before
/// its exposure is shortened (0.6 x 1.4 plus the room's light stays below the sensor's range).
const CAPTURE_HEADROOM: f64 = 1.4;
/// Variance of the sensor's read noise, normalised units squared.
const READ_VARIANCE: f64 = 4e-6;

/// Flat-field frames a session with a wall gain holds.
const FLATS: usize = 2;
/// Sub-samples per scene-cell axis of the photographed impulses at least: a real LCD cell is
/// an area, whatever the rig's model samples.
pub const PHOTO_SCENE_SUPERSAMPLE: usize = 4;

/// Where the wall's corners land, as fractions of the sensor size: a camera looking at the wall
/// from below and to the left.
pub const CORNER_FRACTIONS: [[f64; 2]; 4] = [[0.14, 0.86], [0.84, 0.92], [0.88, 0.10], [0.10, 0.16]];
/// Exposure of backgrounds and captures, seconds.
pub const CAPTURE_EXPOSURE_S: f64 = 5.0;
/// Captures (and backgrounds) per session.
pub const CAPTURES: usize = 5;
/// Dark frames per session.
pub const DARKS: usize = 2;
/// Pedestal of PNG frames (normalised units): what a black level is in RAW files.
pub const PNG_PEDESTAL: f64 = 0.01;
const BLACK: f64 = 512.0;
const WHITE: f64 = 16383.0;

/// The simulated camera: sensor size, homography, renderer and the room's light.
struct SimCamera {
    width: usize,
    height: usize,
    render: Resampler,
    glint: [f64; 3],
    /// Shot noise: variance per normalised unit of signal.
    shot_per_unit: f64,
}

impl SimCamera {
    /// Room light at a sensor pixel (normalised units), plus the glint.
    fn ambient(&self, p: usize) -> [f64; 3] {
        let (x, y) = ((p % self.width) as f64, (p / self.width) as f64);
        let a = 0.03 * (0.6 + 0.4 * x / self.width as f64) * (0.8 + 0.2 * y / self.height as f64);
        let (dx, dy) = (x + 0.5 - self.glint[0], y + 0.5 - self.glint[1]);
        if dx * dx + dy * dy < self.glint[2] * self.glint[2] {
            return [1.5; 3];
        }
        [a, 0.9 * a, 0.8 * a]
    }

    /// One noisy frame: `wall` (per wall cell RGB, normalised units) photographed with the room's
    /// light, times `exposure`, written to `path`.
    fn frame(&self, wall: &[[f64; 3]], exposure: f64, seed: u64, format: FrameFormat, path: &Path) -> Result<()> {
        let clean = self.render.render(wall, [0.0; 3]);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let shot = self.shot_per_unit;
        let mut noisy = |v: f64| {
            let z: f64 = StandardNormal.sample(&mut rng);
            v + (READ_VARIANCE + shot * v.max(0.0)).sqrt() * z
        };
        match format {
            FrameFormat::Dng => {
                let data = (0..self.width * self.height)
                    .map(|p| {
                        let (x, y) = (p % self.width, p / self.width);
                        let c = [[0, 1], [1, 2]][y % 2][x % 2];
                        let v = noisy(exposure * (clean[p][c] + self.ambient(p)[c]));
                        (BLACK + v * (WHITE - BLACK)).round().clamp(0.0, WHITE) as u16
                    })
                    .collect();
                let frame = CfaFrame { width: self.width, height: self.height, data, cfa: [[0, 1], [3, 2]], black_level: [BLACK; 4], white_level: WHITE, camera: "penumbra simulator".into() };
                Ok(write_dng(path, &frame)?)
            }
            FrameFormat::Png => {
                let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(self.width as u32, self.height as u32, |x, y| {
                    let p = y as usize * self.width + x as usize;
                    image::Rgb(std::array::from_fn(|c| (noisy(PNG_PEDESTAL + exposure * (clean[p][c] + self.ambient(p)[c])) * 65535.0).round().clamp(0.0, 65535.0) as u16))
                });
                let mut bytes = Vec::new();
                img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| Error::bad_array(path, format!("cannot encode PNG: {e}")))?;
                write_atomic(path, &bytes)
            }
        }
    }
}

/// Runs `simulate-session`.
pub fn run(args: &SimulateSessionArgs) -> Result<PathBuf> {
    let p = super::progress("simulate-session");
    let [width, height] = args.camera;
    if !(16..=8192).contains(&width) || !(16..=8192).contains(&height) || width % 2 == 1 || height % 2 == 1 {
        return Err(Error::invalid("<command line>", "--camera", format!("sensor {width}x{height}: need even sizes between 16 and 8192")));
    }
    let rig = Rig::load(&args.rig)?;
    let scene = Scene::load(&args.scene)?;
    crate::pipeline::check_simulation_memory(&rig, true, "give the rig coarser wall or scene cells")?;
    let out = OutputDir::create(&args.out, args.force)?;
    let (wall, grid) = (rig.wall_grid(), rig.scene_grid());
    let s = args.wall_supersample;
    if !(1..=8).contains(&s) {
        return Err(Error::invalid("<command line>", "--wall-supersample", "expected 1 to 8"));
    }
    // The world photographed: the occluders where they really are, the LCD cells and the wall
    // sampled finely.
    let world = super::simulate::true_rig(&rig, args.pose_error.as_ref(), args.emitter);
    let mut fine_rig = world.clone();
    fine_rig.wall.cells = [rig.wall.cells[0] * s, rig.wall.cells[1] * s];
    fine_rig.visibility_supersample = rig.visibility_supersample.max(PHOTO_SCENE_SUPERSAMPLE);
    crate::pipeline::check_simulation_memory(&fine_rig, true, "use a smaller --wall-supersample or give the rig coarser wall or scene cells")?;
    let fine_wall = fine_rig.wall_grid();
    p(&format!("transport: {} scene cells x {} wall cells ({s} x {s} finer than the rig's for the photographs)", grid.len(), fine_wall.len()));
    // The photographed wall (fine) and the model's (the rig's grid: ground truth, ideal observation).
    let t = transport::compute(&fine_rig)?;
    let truth_fine = sim::render(&scene, &fine_wall, &grid, super::simulate::TRUTH_SUPERSAMPLE);
    let clean: Vec<Vec<f64>> = truth_fine.channels.iter().map(|ch| t.apply(ch)).collect();
    let (truth, model_clean) = if s == 1 {
        (truth_fine, clean.clone())
    } else {
        let truth = sim::render(&scene, &wall, &grid, super::simulate::TRUTH_SUPERSAMPLE);
        let tc = transport::compute(&world)?;
        let y = truth.channels.iter().map(|ch| tc.apply(ch)).collect();
        (truth, y)
    };

    let corners = CORNER_FRACTIONS.map(|[fx, fy]| [fx * width as f64, fy * height as f64]);
    let h = Homography::from_wall_corners(&fine_wall, &corners).map_err(|m| Error::invalid("<simulator>", "wall_corners", m))?;
    let glint = [corners[3][0] + 0.02 * width as f64, corners[3][1] - 0.01 * height as f64, 0.025 * width as f64];
    let ignore = vec![[glint[0] - 1.5 * glint[2], glint[1] - 1.5 * glint[2], glint[0] + 1.5 * glint[2], glint[1] + 1.5 * glint[2]]];
    let shot_per_unit = CAPTURE_PEAK / args.photo.peak_photons.unwrap_or(DEFAULT_PEAK_PHOTONS);
    let cam = SimCamera { width, height, render: Resampler::new(&h, width, height, 1.0, &fine_wall, &[]), glint, shot_per_unit };

    // Exposure scales: impulses peak at half the sensor range, captures at 60% of it.
    let w_max = t.weights.iter().fold(0.0f64, |a, &b| a.max(b as f64));
    let y_max = clean.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
    if !(w_max > 0.0 && y_max > 0.0) {
        return Err(Error::Refused("the scene is black or the rig hides every scene cell from the whole wall; nothing to photograph".into()));
    }
    let k_impulse = 0.5 / w_max;
    let mut k_capture = CAPTURE_PEAK / (CAPTURE_EXPOSURE_S * y_max);

    // The wall's albedo, the lens's blur (in fine cells) and vignetting in every photo; the
    // ambient light in the captures only (`with_ambient`).
    let camera = WallCamera { blur_cells: args.photo.blur_cells * s as f64, peak_photons: None, ..args.photo };
    let expose = |img: Vec<[f64; 3]>, with_ambient: bool| -> Vec<[f64; 3]> {
        let cam = WallCamera { ambient: if with_ambient { camera.ambient } else { 0.0 }, ..camera };
        if cam.is_ideal() {
            return img;
        }
        let channels: Vec<Vec<f64>> = (0..3).map(|c| img.iter().map(|p| p[c]).collect()).collect();
        let seen = cam.expose(&fine_wall, &channels, args.seed);
        (0..img.len()).map(|n| std::array::from_fn(|c| seen[c][n])).collect()
    };
    let photographed = |img: Vec<[f64; 3]>| expose(img, false);
    let mut frames = Vec::new();
    let mut entry = |role: Role, file: String, exposure_s: Option<f64>| {
        frames.push(FrameEntry { role, file: file.into(), exposure_s, variable: None });
        frames.len() as u64
    };
    let dark = vec![[0.0; 3]; fine_wall.len()];
    std::fs::create_dir_all(out.file("impulse")).map_err(|e| Error::io(out.file("impulse"), "creating", e))?;
    let ext = match args.format {
        FrameFormat::Dng => "dng",
        FrameFormat::Png => "png",
    };
    let seed = |k: u64| args.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(k);
    for d in 0..DARKS {
        let f = format!("dark-{d}.{ext}");
        let k = entry(Role::Dark, f.clone(), None);
        cam.frame(&dark, 1.0, seed(k), args.format, &out.file(&f))?;
    }
    let lit = args.impulses.cells(&grid);
    p(&format!("impulse frames: {} of {} scene cells, camera {width}x{height}", lit.len(), grid.len()));
    let m = grid.len();
    for &cell in &lit {
        let (row, col) = (cell / grid.nx, cell % grid.nx);
        let img = photographed((0..fine_wall.len()).map(|n| [k_impulse * t.weights[n * m + cell] as f64; 3]).collect());
        let f = format!("impulse/r{row:03}-c{col:03}.{ext}");
        let k = entry(Role::Impulse { row, col }, f.clone(), None);
        cam.frame(&img, 1.0, seed(k), args.format, &out.file(&f))?;
    }
    if camera.has_gain() {
        // The whole display lit: the wall's gain against the model's prediction.
        let lit: Vec<f64> = (0..fine_wall.len()).map(|n| t.row(n).iter().map(|&v| v as f64).sum()).collect();
        let k_flat = 0.5 / lit.iter().fold(0.0f64, |a, &b| a.max(b));
        let img = photographed(lit.iter().map(|v| [k_flat * v; 3]).collect());
        for i in 0..FLATS {
            let f = format!("flat-{i}.{ext}");
            let k = entry(Role::FlatField, f.clone(), None);
            cam.frame(&img, 1.0, seed(k), args.format, &out.file(&f))?;
        }
    }
    let mut scene_img = expose((0..fine_wall.len()).map(|n| std::array::from_fn(|c| k_capture * clean[c][n])).collect(), true);
    // Ambient light and the wall's gain may raise the captures above the clean peak: beyond
    // `CAPTURE_HEADROOM` of it the exposure is shortened so that nothing clips.
    let peak = scene_img.iter().flatten().fold(0.0f64, |a, &b| a.max(b)) * CAPTURE_EXPOSURE_S;
    if peak > CAPTURE_HEADROOM * CAPTURE_PEAK {
        let shorter = CAPTURE_HEADROOM * CAPTURE_PEAK / peak;
        k_capture *= shorter;
        scene_img.iter_mut().for_each(|p| p.iter_mut().for_each(|v| *v *= shorter));
    }
    for (role, name, img) in [(Role::Background, "background", &dark), (Role::Capture, "capture", &scene_img)] {
        for i in 0..CAPTURES {
            let f = format!("{name}-{i}.{ext}");
            let k = entry(role, f.clone(), Some(CAPTURE_EXPOSURE_S));
            cam.frame(img, CAPTURE_EXPOSURE_S, seed(k), args.format, &out.file(&f))?;
        }
    }

    let lcd_cell = 8;
    let manifest = Manifest {
        format: FORMAT.into(),
        rig: RigRef::Inline(Box::new(serde_json::to_value(&rig).expect("rigs serialise"))),
        camera: CameraSpec { backend: "simulator".into(), command: None, device: None, resolution: None, discard_frames: 2, exposure_s: Some(CAPTURE_EXPOSURE_S), frames_per_position: CAPTURES },
        display: None,
        wall_corners: corners,
        impulse_grid: ImpulseGrid { lcd: [grid.nx * lcd_cell, grid.ny * lcd_cell], origin: [0, 0], pitch: [lcd_cell, lcd_cell], cell: [lcd_cell, lcd_cell] },
        ignore,
        threshold: ThresholdSpec::default(),
        calibration: match args.impulses {
            ImpulseSet::All => CalibrationMode::PerCell,
            ImpulseSet::Corners => CalibrationMode::Fit,
        },
        fit_rotation: args.pose_error.is_some_and(|p| p.rotate_deg != [0.0; 3]),
        fit_corners: false,
        apply_flat_field: true,
        frames,
    };
    write_atomic(&out.file("session.json"), serde_json::to_string_pretty(&manifest).expect("manifests serialise").as_bytes())?;
    let scaled = LightField { wall, scene: grid, channels: truth.channels.iter().map(|c| c.iter().map(|v| v * k_capture).collect()).collect() };
    write_lightfield_products(&out, "", &scaled, white_of(&scaled))?;
    let ideal: Vec<Vec<f64>> = model_clean.iter().map(|c| c.iter().map(|v| v * k_capture).collect()).collect();
    npy::write_f64(&out.file("observation-ideal.npy"), &[wall.ny, wall.nx, 3], &super::simulate::interleave(&ideal))?;
    let dir = out.commit()?;
    p(&format!("wrote {} ({} frames)", dir.display(), manifest.frames.len()));
    Ok(dir)
}
