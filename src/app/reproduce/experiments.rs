//! The simulated experiments of the paper's Figs. 5, 6 and 7: a scene behind an occluder,
//! observed at a given observation PSNR, reconstructed, and compared with the ground truth view by
//! view. Each figure is a labelled grid of views (PNG) and numbers for the report.

use std::time::Instant;

use serde::Serialize;

use crate::app::simulate::simulate_in_memory;
use crate::error::Result;
use crate::io::figure::{self, Cell, Row};
use crate::io::output::OutputDir;
use crate::io::picture::{self, Picture};
use crate::pipeline::{reconstruct, ReconstructOptions, SolverChoice, MONTAGE_VIEWS};
use crate::rig::{Grid, Occluder, Rig};
use crate::sim::{self, LightField, Scene};
use crate::solve::NoiseSpec;
use crate::transport::Transport;
use crate::views::{self, ReferenceViews};

/// Observation PSNR of Figs. 5 and 7, dB (the paper's setting).
pub const OBS_PSNR_DB: f64 = 20.0;
/// Noise seed of every simulated observation.
pub const SEED: u64 = 1;

/// One occluder of Fig. 5: the paper's panel letter, a label and the rig's occluder list.
#[derive(Debug, Clone)]
pub struct Case {
    /// Panel of the paper's Fig. 5 ("a" is the open rig here: no occluder).
    pub panel: &'static str,
    /// What it is.
    pub label: &'static str,
    /// The occluders (JSON, as in a rig file).
    pub occluders: &'static str,
}

/// The occluders of Fig. 5, sized for a wall of 36 x 24 in at D = 45 in (both built-in rigs).
pub const CASES: [Case; 6] = [
    Case { panel: "a", label: "no occluder", occluders: "[]" },
    Case { panel: "b", label: "pinspeck", occluders: r#"[{"type":"pinspeck","center":[0,0,22.5],"radius":2.5}]"# },
    Case { panel: "c", label: "sphere", occluders: r#"[{"type":"sphere","center":[0,0,22.5],"radius":2.5}]"# },
    Case { panel: "d", label: "two pinspecks", occluders: r#"[{"type":"pinspeck","center":[-3,1.5,15],"radius":2},{"type":"pinspeck","center":[3,-1.5,30],"radius":2}]"# },
    Case { panel: "e", label: "multiple spheres", occluders: r#"[{"type":"sphere_cloud","count":25,"radius":1.0,"min":[-8,-6,15],"max":[8,6,30],"seed":3}]"# },
    Case {
        panel: "f",
        label: "multiple plants",
        occluders: r#"[{"type":"plant","center":[-5,3,16],"radius":6,"depth":4,"leaves":40,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":11},
                       {"type":"plant","center":[5,3,22],"radius":6,"depth":4,"leaves":40,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":12},
                       {"type":"plant","center":[-5,-3,28],"radius":6,"depth":4,"leaves":40,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":13},
                       {"type":"plant","center":[5,-3,20],"radius":6,"depth":4,"leaves":40,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":14}]"#,
    },
];

/// Panels whose reconstruction PSNR is swept against the observation PSNR (Fig. 6).
pub const FIG6_PANELS: [&str; 2] = ["e", "f"];

/// What the experiments share: the rig, K and the solver.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The rig (its occluders are replaced per case).
    pub rig: Rig,
    /// Real components K.
    pub components: usize,
    /// Solver choice.
    pub solver: SolverChoice,
}

/// A reconstruction's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct Recovered {
    /// PSNR of the three slice views (left, centre, right on the middle wall row), dB.
    pub slice_psnr_db: [f64; 3],
    /// Mean PSNR of the 3 x 3 montage views (what `reconstruct` reports), dB.
    pub montage_psnr_db: f64,
    /// The posterior's own prediction of `montage_psnr_db` (report.json's `predicted_psnr_db`:
    /// what a lab run without ground truth reports), dB; None where no error bars were computed
    /// or the prediction was withheld (a basis of the mean alone, `UncertaintyReport::withheld`).
    pub predicted_psnr_db: Option<f64>,
    /// Solver used.
    pub solver: String,
    /// Seconds for the reconstruction (basis, solve, synthesis, error bars).
    pub seconds: f64,
}

/// Fig. 5's numbers for one occluder.
#[derive(Debug, Clone, Serialize)]
pub struct Fig5Row {
    /// Panel letter.
    pub panel: String,
    /// Occluder label.
    pub label: String,
    /// Fraction of (scene cell, wall cell) rays the occluder leaves visible.
    pub visible_fraction: f64,
    /// The reconstruction at 20 dB.
    pub recovered: Recovered,
}

/// One point of Fig. 6.
#[derive(Debug, Clone, Serialize)]
pub struct Fig6Point {
    /// Observation PSNR, dB.
    pub obs_psnr_db: f64,
    /// Mean montage-view PSNR of the reconstruction, dB.
    pub psnr_db: f64,
    /// The posterior's prediction of it, dB (`Recovered::predicted_psnr_db`).
    pub predicted_psnr_db: Option<f64>,
}

/// Fig. 6's curve for one occluder.
#[derive(Debug, Clone, Serialize)]
pub struct Fig6Curve {
    /// Panel letter.
    pub panel: String,
    /// Occluder label.
    pub label: String,
    /// Points in increasing observation PSNR.
    pub points: Vec<Fig6Point>,
}

/// Wall cells of the three slice views: left, centre and right sixths of the middle wall row.
pub fn slice_cells(wall: &Grid) -> [usize; 3] {
    let row = wall.ny / 2 * wall.nx;
    [row + wall.nx / 6, row + wall.nx / 2, row + (5 * wall.nx) / 6]
}

/// The rig of one case.
pub fn rig_of(base: &Rig, case: &Case) -> Result<Rig> {
    let mut rig = base.clone();
    rig.occluders = serde_json::from_str::<Vec<Occluder>>(case.occluders).map_err(|e| crate::Error::invalid("<reproduce>", format!("occluders of panel {}", case.panel), e.to_string()))?;
    rig.validate(std::path::Path::new("<reproduce>"))?;
    Ok(rig)
}

/// Reconstructs from one observation and compares with the truth.
fn recover(set: &Settings, transport: &Transport, truth: &LightField, observation: &[Vec<f64>]) -> Result<(LightField, Recovered)> {
    let t0 = Instant::now();
    let opts = ReconstructOptions { solver: set.solver, error_bars: true, ..ReconstructOptions::new(set.components, set.rig.depth_range, NoiseSpec::Auto, 2.0) };
    let rec = reconstruct(transport, observation, &opts, &|_| {})?;
    let slice = ReferenceViews::of(truth, &slice_cells(&transport.wall)).psnr_db(&rec.lightfield);
    let montage = ReferenceViews::of(truth, &views::view_cells(&transport.wall, MONTAGE_VIEWS)).psnr_db(&rec.lightfield);
    let recovered = Recovered {
        slice_psnr_db: [slice[0], slice[1], slice[2]],
        montage_psnr_db: montage.iter().sum::<f64>() / montage.len() as f64,
        predicted_psnr_db: rec.uncertainty.as_ref().and_then(|u| u.report.predicted_psnr_db),
        solver: rec.solution.solver.clone(),
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok((rec.lightfield, recovered))
}

fn slice_pictures(lf: &LightField) -> Vec<Picture> {
    slice_cells(&lf.wall).iter().map(|&n| views::view_picture(lf, n)).collect()
}

fn row(label: String, pictures: Vec<Picture>, captions: Vec<String>) -> Row {
    Row { label, cells: pictures.into_iter().zip(captions).map(|(picture, caption)| Cell { picture, caption }).collect() }
}

/// Figs. 5 and 6: every case at 20 dB (fig5.png), and the Fig. 6 sweep for its panels
/// (fig6.png). `progress` gets one line per reconstruction.
pub fn fig5_and_6(out: &OutputDir, set: &Settings, scene: &Scene, fig6_levels: &[f64], progress: &dyn Fn(&str)) -> Result<(Vec<Fig5Row>, Vec<Fig6Curve>)> {
    let (mut rows, mut curves, mut grid_rows) = (Vec::new(), Vec::new(), Vec::new());
    let mut white = 1.0;
    for case in &CASES {
        let rig = rig_of(&set.rig, case)?;
        let s = simulate_in_memory(&rig, scene, OBS_PSNR_DB, SEED, &|_| {})?;
        if grid_rows.is_empty() {
            white = ReferenceViews::of(&s.truth, &slice_cells(&s.transport.wall)).white();
            grid_rows.push(row("ground truth".into(), slice_pictures(&s.truth), vec![String::new(); 3]));
        }
        let (lf, recovered) = recover(set, &s.transport, &s.truth, &s.observation.noisy)?;
        progress(&format!("Fig. 5({}) {}: slice views {:.2} / {:.2} / {:.2} dB, montage mean {:.2} dB ({:.1} s)", case.panel, case.label, recovered.slice_psnr_db[0], recovered.slice_psnr_db[1], recovered.slice_psnr_db[2], recovered.montage_psnr_db, recovered.seconds));
        let captions = recovered.slice_psnr_db.iter().map(|p| format!("{p:.2} dB")).collect();
        grid_rows.push(row(format!("({}) {}", case.panel, case.label), slice_pictures(&lf), captions));
        rows.push(Fig5Row { panel: case.panel.into(), label: case.label.into(), visible_fraction: s.transport.visible_fraction(), recovered });
        drop(lf);
        if FIG6_PANELS.contains(&case.panel) {
            let mut points = Vec::new();
            for &db in fig6_levels {
                let obs = sim::observe(&s.transport, &s.truth, db, SEED);
                let (_, r) = recover(set, &s.transport, &s.truth, &obs.noisy)?;
                progress(&format!("Fig. 6({}) obs PSNR {db} dB: {:.2} dB ({:.1} s)", case.panel, r.montage_psnr_db, r.seconds));
                points.push(Fig6Point { obs_psnr_db: db, psnr_db: r.montage_psnr_db, predicted_psnr_db: r.predicted_psnr_db });
            }
            curves.push(Fig6Curve { panel: case.panel.into(), label: case.label.into(), points });
        }
    }
    let zoom = picture::zoom_for(set.rig.scene.cells[0], set.rig.scene.cells[1], set.rig.scene_grid().dx, set.rig.scene_grid().dy, 150);
    picture::save(&out.file("fig5.png"), &figure::grid(&["left", "centre", "right"], &grid_rows, white, zoom))?;
    let series: Vec<_> = curves
        .iter()
        .map(|c| crate::io::plot::Series { label: format!("({}) {}", c.panel, c.label), points: c.points.iter().map(|p| (p.obs_psnr_db, p.psnr_db)).collect() })
        .collect();
    crate::io::plot::save_line_plot_linear(&out.file("fig6.png"), "Fig. 6: reconstruction against observation PSNR", "observation PSNR (dB)", "reconstruction PSNR (dB)", &series)?;
    Ok((rows, curves))
}

/// Fig. 7's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct Fig7Result {
    /// The reconstruction at 20 dB behind the plants.
    pub recovered: Recovered,
    /// Planes in the scene.
    pub planes: usize,
    /// Where the textures came from.
    pub source: super::complex_scene::SceneSource,
}

/// Fig. 7: the complex scene behind the multiple plants (fig7.png: truth and reconstruction).
pub fn fig7(out: &OutputDir, set: &Settings, photos: Option<&std::path::Path>, progress: &dyn Fn(&str)) -> Result<Fig7Result> {
    let plants = CASES.iter().find(|c| c.panel == "f").expect("panel f is listed");
    let rig = rig_of(&set.rig, plants)?;
    let (scene, source) = super::complex_scene::build(out, &rig, photos)?;
    let s = simulate_in_memory(&rig, &scene, OBS_PSNR_DB, SEED, &|_| {})?;
    let (lf, recovered) = recover(set, &s.transport, &s.truth, &s.observation.noisy)?;
    progress(&format!("Fig. 7 complex scene: slice views {:.2} / {:.2} / {:.2} dB, montage mean {:.2} dB ({:.1} s)", recovered.slice_psnr_db[0], recovered.slice_psnr_db[1], recovered.slice_psnr_db[2], recovered.montage_psnr_db, recovered.seconds));
    let white = ReferenceViews::of(&s.truth, &slice_cells(&s.transport.wall)).white();
    let captions = recovered.slice_psnr_db.iter().map(|p| format!("{p:.2} dB")).collect();
    let rows = [row("ground truth".into(), slice_pictures(&s.truth), vec![String::new(); 3]), row("reconstruction".into(), slice_pictures(&lf), captions)];
    let zoom = picture::zoom_for(rig.scene.cells[0], rig.scene.cells[1], rig.scene_grid().dx, rig.scene_grid().dy, 200);
    picture::save(&out.file("fig7.png"), &figure::grid(&["left", "centre", "right"], &rows, white, zoom))?;
    Ok(Fig7Result { recovered, planes: scene.planes.len(), source })
}
