//! `penumbra reconstruct --session`: calibration, capture and solve in one go. The session's
//! working folders are `OUT/calibration` and `OUT/capture` (resumed when unfinished, reused when
//! finished); the light field goes to `OUT/reconstruction`. Wall cells without valid data in the
//! calibration or the capture are dropped exactly: their transport row and observation are set to
//! 0, so they add nothing to the normal equations.

use std::path::PathBuf;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::io::output::OutputDir;
use crate::session::Session;

/// Arguments of `reconstruct --session`.
#[derive(Debug, Clone)]
pub struct SessionReconstructArgs {
    /// The session manifest (or its folder).
    pub session: PathBuf,
    /// Replay this recorded session folder instead of driving the devices.
    pub replay: Option<PathBuf>,
    /// Output folder (holds calibration/, capture/, reconstruction/).
    pub out: PathBuf,
    /// The solve's choices.
    pub solve: super::reconstruct::SolveArgs,
    /// Replace an existing reconstruction folder.
    pub force: bool,
}

/// Runs `reconstruct --session`.
pub fn run(args: &SessionReconstructArgs) -> Result<PathBuf> {
    let p = super::progress("reconstruct");
    let session = Session::load(&args.session)?;
    let rig = &session.rig;
    let opts = args.solve.options(rig)?;
    // Only the montage views are read: the whole truth need not be held while solving.
    let montage = crate::views::view_cells(&rig.wall_grid(), crate::pipeline::MONTAGE_VIEWS);
    let truth = match &args.solve.ground_truth {
        Some(g) => Some(super::arrays::read_lightfield_views(g, &rig.wall_grid(), &rig.scene_grid(), &montage, crate::rig::is_scene_plane(opts.depth_range))?),
        None => None,
    };
    let target = args.out.join("reconstruction");
    if target.exists() && !args.force && std::fs::read_dir(&target).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(Error::OutputExists { path: target });
    }
    let t0 = Instant::now();
    let cal = super::calibrate::calibrate(&session, &args.out.join("calibration"), args.replay.as_deref(), false, &p)?;
    // Captures rectify with the corners the calibration corrected (mode "fit").
    let session = match cal.wall_corners {
        Some(corners) => Session { manifest: crate::session::Manifest { wall_corners: corners, ..session.manifest.clone() }, ..session.clone() },
        None => session.clone(),
    };
    let cap = super::capture::capture(&session, &args.out.join("capture"), args.replay.as_deref(), false, &p)?;
    let t_transport = t0.elapsed().as_secs_f64();
    let mut transport = cal.transport;
    let mut observation = cap.observation;
    // The wall's gain the flat-field frames showed, put back into the model (the impulse frames
    // were divided by it, so the measured transport is the gain-free wall's).
    if let Some(g) = &cal.wall_gain {
        transport = transport.scaled_rows(g);
    }
    let m = transport.n_scene();
    let mut dropped = 0;
    for n in 0..transport.n_wall() {
        if !(cal.wall_valid[n] && cap.wall_valid[n]) {
            dropped += 1;
            transport.weights[n * m..(n + 1) * m].fill(0.0);
            observation.iter_mut().for_each(|c| c[n] = 0.0);
        }
    }
    if let (Some((channels, _)), Some(g)) = (&truth, &args.solve.ground_truth)
        && *channels != observation.len()
    {
        return Err(Error::bad_array(g, format!("ground truth has {channels} channels, the capture has {}", observation.len())));
    }
    if dropped > 0 {
        p(&format!("dropping {dropped} wall cells without valid data"));
    }
    let out = OutputDir::create(&target, args.force)?;
    let truth = truth.map(|(_, t)| t);
    let label = format!("{} (session {})", rig.name, session.path.display());
    super::reconstruct::reconstruct_into(&out, "reconstruct --session", label, &transport, t_transport, &observation, &opts, &args.solve.views, truth.as_ref(), |_| {}, &p)?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}
