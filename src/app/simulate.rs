//! `penumbra simulate`: the ground-truth light field of a scene behind a rig's occluders, and the
//! noise-free and noisy observations at a target observation PSNR.

use std::path::PathBuf;
use std::time::Instant;

use crate::error::Result;
use crate::io::output::OutputDir;
use crate::io::{npy, picture};
use crate::pipeline::report::{peak_rss_bytes, Report};
use crate::pipeline::{white_of, write_lightfield_pictures, LightFieldWriter, Timings, ViewSelection};
use crate::rig::emitter::EmitterProfile;
use crate::rig::pose::Pose;
use crate::rig::Rig;
use crate::sim::camera::WallCamera;
use crate::sim::{self, LightField, Observation, Scene};
use crate::transport::{self, Transport};

/// Arguments of `simulate`.
#[derive(Debug, Clone)]
pub struct SimulateArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Scene file.
    pub scene: PathBuf,
    /// Observation PSNR, dB (infinite: noise-free).
    pub obs_psnr_db: f64,
    /// Noise seed.
    pub seed: u64,
    /// What the photographed wall adds to the ideal one (ambient, albedo, vignetting, blur,
    /// photon noise); the default is the ideal wall.
    pub camera: WallCamera,
    /// The display's true emission exponents (x, y), where they differ from the rig file's.
    pub emitter: Option<[f64; 2]>,
    /// The occluders' true pose relative to the rig file's.
    pub pose_error: Option<Pose>,
    /// Which views of the ground truth are written as arrays.
    pub views: ViewSelection,
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// Observation PSNR of the simulated flat-field frame (an average of many exposures), dB.
pub const FLAT_FIELD_PSNR_DB: f64 = 40.0;

/// Sub-samples per scene-cell axis for the ground truth's anti-aliasing.
pub const TRUTH_SUPERSAMPLE: usize = 3;

/// A simulated capture held in memory.
pub struct Simulated {
    /// Transport of the rig.
    pub transport: Transport,
    /// Ground truth.
    pub truth: LightField,
    /// Observations.
    pub observation: Observation,
    /// Seconds for transport and rendering.
    pub timings: Timings,
}

/// Simulates in memory: transport, ground truth, observation.
pub fn simulate_in_memory(rig: &Rig, scene: &Scene, obs_psnr_db: f64, seed: u64, progress: &dyn Fn(&str)) -> Result<Simulated> {
    simulate_with_camera(rig, scene, obs_psnr_db, seed, &WallCamera::default(), progress)
}

/// The observation `clean` (y = A l per channel) as `camera` photographs it, with the
/// observation PSNR's white read noise (of the photographed wall's range) and the camera's shot
/// noise. The ideal camera gives exactly `sim::with_noise`.
pub fn photographed(wall: &crate::rig::Grid, clean: Vec<Vec<f64>>, camera: &WallCamera, obs_psnr_db: f64, seed: u64) -> Observation {
    if camera.is_ideal() {
        return sim::with_noise(clean, obs_psnr_db, seed);
    }
    let exposed = camera.expose(wall, &clean, seed);
    let sigma = sim::noise_sigma(&exposed, obs_psnr_db);
    let noisy = camera.add_noise(&exposed, sigma, seed);
    Observation { clean: exposed, noisy, sigma }
}

/// The flat-field frame of a rig as `camera` photographs it: every scene cell lit at radiance
/// 1 in every channel, no ambient light, white noise at `FLAT_FIELD_PSNR_DB`.
pub fn flat_field(transport: &Transport, camera: &WallCamera, seed: u64) -> Vec<Vec<f64>> {
    let lit: Vec<f64> = (0..transport.n_wall()).map(|n| transport.row(n).iter().map(|&v| v as f64).sum()).collect();
    let cam = WallCamera { ambient: 0.0, peak_photons: None, ..*camera };
    // The same wall (texture seed) as the capture's; its own noise.
    let exposed = cam.expose(&transport.wall, &vec![lit; 3], seed);
    let sigma = sim::noise_sigma(&exposed, FLAT_FIELD_PSNR_DB);
    cam.add_noise(&exposed, sigma, seed ^ 0xf1a7)
}

/// Simulates in memory through a camera that departs from the ideal wall.
pub fn simulate_with_camera(rig: &Rig, scene: &Scene, obs_psnr_db: f64, seed: u64, camera: &WallCamera, progress: &dyn Fn(&str)) -> Result<Simulated> {
    let t0 = Instant::now();
    progress(&format!("transport: visibility of {} scene cells x {} wall cells", rig.scene_grid().len(), rig.wall_grid().len()));
    let transport = transport::compute(rig)?;
    let t_transport = t0.elapsed().as_secs_f64();
    progress(&format!("rendering the ground truth ({:.2} s so far)", t_transport));
    let truth = sim::render(scene, &transport.wall, &transport.scene, TRUTH_SUPERSAMPLE);
    let clean = truth.channels.iter().map(|ch| transport.apply(ch)).collect();
    let observation = photographed(&transport.wall, clean, camera, obs_psnr_db, seed);
    let timings = Timings { transport: t_transport, total: t0.elapsed().as_secs_f64(), ..Default::default() };
    Ok(Simulated { transport, truth, observation, timings })
}

/// Interleaves per-channel rows into (Nv, Nu, C) order.
pub fn interleave(channels: &[Vec<f64>]) -> Vec<f64> {
    let n = channels[0].len();
    (0..n).flat_map(|i| channels.iter().map(move |c| c[i])).collect()
}

/// Writes the observation arrays and picture of the wall `w`.
pub fn write_observation(out: &OutputDir, w: &crate::rig::Grid, observation: &Observation) -> Result<()> {
    npy::write_f64(&out.file("observation.npy"), &[w.ny, w.nx, 3], &interleave(&observation.noisy))?;
    npy::write_f64(&out.file("observation-clean.npy"), &[w.ny, w.nx, 3], &interleave(&observation.clean))?;
    let refs: Vec<&[f64]> = observation.noisy.iter().map(|c| c.as_slice()).collect();
    let pic = picture::Picture::from_channels(w.nx, w.ny, &refs);
    let white = picture::white_level(observation.clean.iter().flatten().copied(), 0.999);
    pic.save_png(&out.file("observation.png"), white, picture::zoom_for(w.nx, w.ny, w.dx, w.dy, 480))
}

/// The set-up as it truly is, where the rig file is off: the occluders moved by `pose_error`
/// (relative to the rig's pose) and the display emitting cos^x along x and cos^y along y
/// (`emitter`) in place of the rig's profile.
pub fn true_rig(rig: &Rig, pose_error: Option<&Pose>, emitter: Option<[f64; 2]>) -> Rig {
    let mut truth = pose_error.map_or_else(|| rig.clone(), |p| rig.with_extra_pose(p));
    if let Some([x, y]) = emitter {
        truth.emitter = Some(EmitterProfile { exponent_x: x, exponent_y: y, table: None });
    }
    truth
}

/// Runs `simulate`: the ground truth is rendered a block of wall rows at a time, written to
/// `lightfield.npy` (or the `--views` chosen) as it goes and observed through the transport, so
/// that no light field is held whole.
pub fn run(args: &SimulateArgs) -> Result<PathBuf> {
    let p = super::progress("simulate");
    let rig = Rig::load(&args.rig)?;
    let scene = Scene::load(&args.scene)?;
    let wall = rig.wall_grid();
    let chosen = args.views.cells_on(&wall).map_err(|m| crate::error::Error::invalid("<command line>", "--views", m))?;
    crate::pipeline::check_simulation_memory(&rig, false, "give the rig coarser wall or scene cells")?;
    let out = OutputDir::create(&args.out, args.force)?;
    let truth_rig = true_rig(&rig, args.pose_error.as_ref(), args.emitter);
    let t0 = Instant::now();
    p(&format!("transport: visibility of {} scene cells x {} wall cells", truth_rig.scene_grid().len(), wall.len()));
    let transport = transport::compute(&truth_rig)?;
    let t_transport = t0.elapsed().as_secs_f64();
    p(&format!("rendering the ground truth and writing it ({:.2} s so far)", t_transport));
    // A scene on the scene plane (a = 0) seen through a rig whose prior is that plane has one
    // picture for every view: written as scene.npy, its 4-D light field (Nu x Nv copies) left
    // out. (At another single depth the views are shifted copies: the 4-D truth is kept.)
    let one_picture = crate::rig::is_scene_plane(rig.depth_range) && scene.lies_at_depth(0.0);
    let writer = LightFieldWriter::new(&out, "", transport.wall, transport.scene, 3, &args.views, &chosen, !one_picture, &[])?;
    let (clean, kept) = crate::views::stream::render_into(&scene, &transport, TRUTH_SUPERSAMPLE, writer)?;
    let observation = photographed(&transport.wall, clean, &args.camera, args.obs_psnr_db, args.seed);
    write_observation(&out, &transport.wall, &observation)?;
    if args.camera.has_gain() {
        let flat = flat_field(&transport, &args.camera, args.seed);
        npy::write_f64(&out.file("flat-field.npy"), &[wall.ny, wall.nx, 3], &interleave(&flat))?;
        p("wrote flat-field.npy: the wall under the whole display lit (reconstruct --flat-field)");
    }
    if one_picture {
        crate::pipeline::write_scene_products(&out, &kept, white_of(&kept))?;
        p("the scene lies on the scene plane, the rig's one depth: its truth is scene.npy (My, Mx, C), every view the same picture");
    } else {
        write_lightfield_pictures(&out, "", &kept, white_of(&kept))?;
    }
    let report = Report {
        command: "simulate".into(),
        rig: format!("{} ({})", rig.name, args.rig.display()),
        scene: Some(scene.name.clone()),
        depth_range: rig.depth_range,
        observation_psnr_db: Some(args.obs_psnr_db),
        simulated_noise_sigma: Some(observation.sigma),
        simulated_camera: (!args.camera.is_ideal()).then_some(args.camera),
        timings_s: Timings { transport: t_transport, total: t0.elapsed().as_secs_f64(), ..Default::default() },
        peak_rss_bytes: peak_rss_bytes(),
        solver: "none".into(),
        views_written: Some(args.views.describe_for(!one_picture)),
        ..Default::default()
    };
    super::write_report(&out, &report)?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}
