//! `penumbra reproduce`: regenerates the paper's simulated experiments (Figs. 3/4 in flatland,
//! 5, 6 and 7) and writes `report.md` with the PNG figures it made and `reproduce.json` with the
//! same numbers for machines. `--scale small` (the CI scale) uses the demo's rig and K = 1000;
//! `--scale paper` the paper's rig (calibration/paper-rig.json) at K = 10,000.

pub mod complex_scene;
pub mod experiments;
pub mod flatland;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::error::Result;
use crate::io::output::{write_atomic, OutputDir};
use crate::pipeline::SolverChoice;
use experiments::{Fig5Row, Fig6Curve, Fig7Result, Settings};
use flatland::FlatlandResult;

/// Problem size of a reproduce run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// calibration/small-rig.json (wall 60 x 40, scene 14 x 14), K = 1000: about a minute.
    Small,
    /// calibration/paper-rig.json (wall 225 x 150, scene 30 x 30), K = 10,000: tens of minutes.
    Paper,
}

impl Scale {
    /// Parses "small" or "paper".
    pub fn parse(s: &str) -> Option<Scale> {
        match s {
            "small" => Some(Scale::Small),
            "paper" => Some(Scale::Paper),
            _ => None,
        }
    }

    /// The rig, K and solver of this scale.
    pub fn settings(self) -> Result<Settings> {
        Ok(match self {
            Scale::Small => Settings { rig: super::demo::demo_rig()?, components: 1000, solver: SolverChoice::Auto },
            Scale::Paper => Settings { rig: super::demo::paper_rig()?, components: 10_000, solver: SolverChoice::Auto },
        })
    }

    /// "small" or "paper".
    pub fn name(self) -> &'static str {
        match self {
            Scale::Small => "small",
            Scale::Paper => "paper",
        }
    }
}

/// Arguments of `reproduce`.
#[derive(Debug, Clone)]
pub struct ReproduceArgs {
    /// Problem size.
    pub scale: Scale,
    /// Folder of photos for Fig. 7 (default: ../shared/data/textures when it exists).
    pub textures: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// Observation PSNRs of Fig. 6, dB.
pub const FIG6_LEVELS: [f64; 6] = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0];

/// Everything a run measured (`reproduce.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scale of the run.
    pub scale: Scale,
    /// Rig name, wall and scene cells.
    pub rig: String,
    /// Real components K asked for.
    pub components: usize,
    /// Figs. 3/4.
    pub flatland: FlatlandResult,
    /// Fig. 5, one row per occluder.
    pub fig5: Vec<Fig5Row>,
    /// Fig. 6, one curve per swept occluder.
    pub fig6: Vec<Fig6Curve>,
    /// Fig. 7.
    pub fig7: Fig7Result,
    /// Seconds per figure: flatland, fig5+6, fig7, total.
    pub seconds: Timing,
}

/// Seconds per part of the run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timing {
    /// Figs. 3/4.
    pub flatland: f64,
    /// Figs. 5 and 6 (simulations and reconstructions).
    pub fig5_fig6: f64,
    /// Fig. 7.
    pub fig7: f64,
    /// Whole run.
    pub total: f64,
}

/// Runs `reproduce` and returns the output folder.
pub fn run(args: &ReproduceArgs) -> Result<PathBuf> {
    let p = super::progress("reproduce");
    let t0 = Instant::now();
    let set = args.scale.settings()?;
    crate::pipeline::check_memory(&set.rig, set.components, set.solver)?;
    let photos = complex_scene::find_textures(args.textures.as_deref());
    if let Some(given) = &args.textures {
        if photos.as_deref() != Some(given.as_path()) {
            return Err(crate::Error::invalid(given, "--textures", "must be a folder holding chelsea.png, brick.png and grass.png"));
        }
    }
    let out = OutputDir::create(&args.out, args.force)?;
    let mut timing = Timing::default();
    let rig = &set.rig;
    p(&format!("scale {}: rig {} (wall {} x {}, scene {} x {}), K = {}", args.scale.name(), rig.name, rig.wall.cells[0], rig.wall.cells[1], rig.scene.cells[0], rig.scene.cells[1], set.components));
    let t = Instant::now();
    let flat = flatland::run(&out, &flatland::setup_for(rig.scene.width, rig.wall.width, rig.distance, rig.depth_range))?;
    timing.flatland = t.elapsed().as_secs_f64();
    p(&format!("Figs. 3/4 flatland: {:.2} of the spectral energy on f_u = -s f_x, {:.3} on the mirrored line", flat.on_line_fraction, flat.mirror_fraction));
    let t = Instant::now();
    let scene = super::demo::demo_scene()?;
    let (fig5, fig6) = experiments::fig5_and_6(&out, &set, &scene, &FIG6_LEVELS, &p)?;
    timing.fig5_fig6 = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let fig7 = experiments::fig7(&out, &set, photos.as_deref(), &p)?;
    timing.fig7 = t.elapsed().as_secs_f64();
    timing.total = t0.elapsed().as_secs_f64();
    let summary = Summary {
        scale: args.scale,
        rig: format!("{} (wall {} x {}, scene {} x {})", rig.name, rig.wall.cells[0], rig.wall.cells[1], rig.scene.cells[0], rig.scene.cells[1]),
        components: set.components,
        flatland: flat,
        fig5,
        fig6,
        fig7,
        seconds: timing,
    };
    write_atomic(&out.file("reproduce.json"), serde_json::to_string_pretty(&summary).expect("summary serialises").as_bytes())?;
    write_atomic(&out.file("report.md"), markdown(&summary).as_bytes())?;
    let dir = out.commit()?;
    p(&format!("wrote {} (report.md) in {:.1} s", dir.display(), summary.seconds.total));
    Ok(dir)
}

/// The Markdown report.
pub fn markdown(s: &Summary) -> String {
    let mut m = String::new();
    let f = &s.flatland;
    let _ = writeln!(m, "# The paper's simulated experiments, reproduced\n");
    let _ = writeln!(m, "Scale `{}`: rig {}, K = {} real components, observation PSNR 20 dB unless stated, noise level chosen as `--noise auto` chooses it (block cross-validation over the wall where the dense search is affordable, the marginal likelihood otherwise), gamma = 2, depth range [{}, {}]. Total run time {:.1} s.\n",
        s.scale.name(), s.rig, s.components, f.setup.depth_range[0], f.setup.depth_range[1], s.seconds.total);
    let _ = writeln!(m, "PSNRs compare reconstructed views with the ground truth, the peak being the truth's range over the views compared. \"Slice views\" are the views from three wall cells on the middle wall row (left, centre and right sixths); \"montage\" is the mean over the 3 x 3 grid of views that `penumbra reconstruct` reports.\n");
    let _ = writeln!(m, "## Figs. 3/4: the light field of a textured line and its spectrum (flatland)\n");
    let _ = writeln!(m, "A line with a 1/f^2 texture at depth a = {} (D = {}, scene {} wide, wall {} wide, 128 x 128 samples), seen through {} occluding segments ({:.0}% of the rays blocked). The light field is x across, u up.\n",
        f.setup.depth, f.setup.distance, f.setup.scene_width, f.setup.wall_width, f.setup.segments.len(), 100.0 * f.blocked_fraction);
    let _ = writeln!(m, "| light field l(x, u) | visibility v(x, u) | occluded v l |\n|---|---|---|\n| ![](fig3-lightfield.png) | ![](fig3-visibility.png) | ![](fig3-occluded.png) |\n");
    let _ = writeln!(m, "| spectrum of l | spectrum of v l |\n|---|---|\n| ![](fig4-spectrum.png) | ![](fig4-occluded-spectrum.png) |\n");
    let _ = writeln!(m, "Spectra: f_x across, f_u up, log power over 6 decades. Red dots: f_u = -s f_x with s = a/(1+a) = {:.4}; blue dots: the prior's wedge, s from {:.4} to {:.4}.\n",
        f.slope, f.setup.depth_range[0] / (1.0 + f.setup.depth_range[0]), f.setup.depth_range[1] / (1.0 + f.setup.depth_range[1]));
    let _ = writeln!(m, "| measure | value |\n|---|---|");
    let _ = writeln!(m, "| energy within 2 bins of f_u = -s f_x (columns where the line and its mirror are > 4 bins apart) | {:.3} |\n| energy within 2 bins of the mirrored line f_u = +s f_x (same columns) | {:.4} |", f.on_line_fraction, f.mirror_fraction);
    let _ = writeln!(m, "| energy inside the prior's wedge (abs(k_x) >= 3), unoccluded | {:.3} |\n| energy inside the prior's wedge (abs(k_x) >= 3), occluded | {:.3} |\n", f.wedge_fraction, f.occluded_wedge_fraction);
    let _ = writeln!(m, "The unoccluded light field lives on the line (the dimensionality gap the prior keeps); the occluder's visibility multiplies it and spreads its spectrum out of the wedge, which is what lets the wall's 2-D observation encode 4-D information. Run time {:.2} s.\n", s.seconds.flatland);
    let _ = writeln!(m, "## Fig. 5: the two-squares scene behind each occluder\n");
    let _ = writeln!(m, "Green square at a = 0, red square at a = 0.3 (fixtures/two-squares.scene.json). Top row: ground truth; one row per occluder with the PSNR under each view.\n\n![Fig. 5](fig5.png)\n");
    let _ = writeln!(m, "| panel | occluder | rays visible | left (dB) | centre (dB) | right (dB) | montage mean (dB) | solver | time (s) |\n|---|---|---|---|---|---|---|---|---|");
    for r in &s.fig5 {
        let v = &r.recovered;
        let _ = writeln!(m, "| ({}) | {} | {:.1}% | {:.2} | {:.2} | {:.2} | {:.2} | {} | {:.1} |", r.panel, r.label, 100.0 * r.visible_fraction, v.slice_psnr_db[0], v.slice_psnr_db[1], v.slice_psnr_db[2], v.montage_psnr_db, v.solver, v.seconds);
    }
    let _ = writeln!(m, "\nFigs. 5 and 6 together: {:.1} s.\n", s.seconds.fig5_fig6);
    let _ = writeln!(m, "## Fig. 6: reconstruction PSNR against observation PSNR\n\n![Fig. 6](fig6.png)\n");
    let mut head = String::from("| observation PSNR (dB) |");
    let mut rule = String::from("|---|");
    for c in &s.fig6 {
        let _ = write!(head, " ({}) {} (dB) |", c.panel, c.label);
        rule.push_str("---|");
    }
    let _ = writeln!(m, "{head}\n{rule}");
    let levels = s.fig6.first().map(|c| c.points.len()).unwrap_or(0);
    for i in 0..levels {
        let _ = write!(m, "| {} |", s.fig6[0].points[i].obs_psnr_db);
        for c in &s.fig6 {
            let _ = write!(m, " {:.2} |", c.points[i].psnr_db);
        }
        m.push('\n');
    }
    let _ = writeln!(m, "\nMontage-mean view PSNR. Cleaner observations must never reconstruct worse: the noise level is chosen from the data, so truncation to K components acts as a noise floor instead of being over-fitted.\n");
    m.push_str(&predicted_section(s));
    let g = &s.fig7;
    let _ = writeln!(m, "## Fig. 7: a more complex hidden scene behind the plants\n");
    let _ = writeln!(m, "{} textured planes: a photo cut into three strips at depths 0.1, 0.2 and 0.3 (a folded subject), a foreground patch at a = 0 and a background at a = 0.5; textures: {}. The scene file is `fig7.scene.json` in this folder (`penumbra simulate --scene` takes it).\n", g.planes, g.source.note);
    let v = &g.recovered;
    let _ = writeln!(m, "![Fig. 7](fig7.png)\n\n| left (dB) | centre (dB) | right (dB) | montage mean (dB) | time (s) |\n|---|---|---|---|---|\n| {:.2} | {:.2} | {:.2} | {:.2} | {:.1} |\n", v.slice_psnr_db[0], v.slice_psnr_db[1], v.slice_psnr_db[2], v.montage_psnr_db, s.seconds.fig7);
    let _ = writeln!(m, "## Run time\n\n| part | seconds |\n|---|---|\n| Figs. 3/4 | {:.2} |\n| Figs. 5 and 6 | {:.1} |\n| Fig. 7 | {:.1} |\n| total | {:.1} |", s.seconds.flatland, s.seconds.fig5_fig6, s.seconds.fig7, s.seconds.total);
    m
}

/// The report's section comparing the posterior's predicted view PSNR (what a lab run without
/// ground truth reports) with the measured one, over Figs. 5 and 6.
fn predicted_section(s: &Summary) -> String {
    let mut m = String::from("## Error bars: the posterior's predicted view PSNR against the measured one\n\n| case | measured (dB) | predicted (dB) | predicted - measured (dB) |\n|---|---|---|---|\n");
    let mut pairs = Vec::new();
    let fig5 = s.fig5.iter().map(|r| (format!("Fig. 5({}) {}", r.panel, r.label), r.recovered.montage_psnr_db, r.recovered.predicted_psnr_db));
    let fig6 = s.fig6.iter().flat_map(|c| c.points.iter().map(move |p| (format!("Fig. 6({}) {} at {} dB", c.panel, c.label, p.obs_psnr_db), p.psnr_db, p.predicted_psnr_db)));
    for (case, measured, predicted) in fig5.chain(fig6) {
        let Some(predicted) = predicted else { continue };
        let _ = writeln!(m, "| {case} | {measured:.2} | {predicted:.2} | {:+.2} |", predicted - measured);
        pairs.push(predicted - measured);
    }
    let within = pairs.iter().filter(|d| d.abs() <= 1.0).count();
    let withheld = s.fig5.iter().filter(|r| r.recovered.predicted_psnr_db.is_none()).count();
    let _ = writeln!(m, "\n{within} of {} within 1 dB{}. The prediction is the posterior's expected squared error over the montage views: it knows the noise and the prior, not what truncating to K components leaves out (docs/guide.md, \"Error bars\").\n", pairs.len(), if withheld > 0 { format!(" ({withheld} withheld: a rig without an occluder recovers the mean alone, and its posterior models none of the rest)") } else { String::new() });
    m
}
