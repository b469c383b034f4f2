//! `penumbra fit-occluder`: the rigid pose of the rig's occluders from one capture (`fit`), written
//! as `fitted-rig.json` (the rig with `occluder_pose` set, mesh paths made absolute so it can be
//! used from anywhere), `pose.json` (the pose relative to the input rig, the score at the
//! optimum, an uncertainty per parameter and the score along each axis) and `score-curves.png`
//! (and `score-curves-rotation.png` when rotations are fitted). `reconstruct --fit-occluder`
//! runs the same fit before solving.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::fit::{self, PoseFit, PoseFitOptions};
use super::arrays::ObservationFormat;
use crate::io::output::{write_atomic, OutputDir};
use crate::io::plot::{save_line_plot_linear, Series};
use crate::pipeline::BackgroundChoice;
use crate::rig::pose::Pose;
use crate::rig::{Occluder, Rig};

/// Arguments of `fit-occluder`.
#[derive(Debug, Clone)]
pub struct FitOccluderArgs {
    /// Rig file.
    pub rig: PathBuf,
    /// Observation (.npy or .mat).
    pub observation: PathBuf,
    /// How its array becomes wall cells (variable, binning, orientation).
    pub format: ObservationFormat,
    /// What the fit searches and scores with.
    pub fit: FitChoice,
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// The user's choices for a pose fit (shared with `reconstruct --fit-occluder`).
#[derive(Debug, Clone, Default)]
pub struct FitChoice {
    /// Half-widths of the coarse grid along x, y, z, rig units (None: 5 % of the distance).
    pub search: Option<[f64; 3]>,
    /// Fit rotations too.
    pub rotate: bool,
    /// Depth range of the prior (the rig's when None).
    pub depth_range: Option<[f64; 2]>,
    /// Wall background (Auto when None).
    pub background: Option<BackgroundChoice>,
    /// What poses are scored by (the MAP objective when None).
    pub score: Option<crate::fit::PoseScore>,
}

impl FitChoice {
    /// The fit options on `rig`.
    pub fn options(&self, rig: &Rig) -> PoseFitOptions {
        let mut o = PoseFitOptions::for_rig(rig, self.rotate);
        if let Some(s) = self.search {
            o.search = s;
        }
        if let Some(d) = self.depth_range {
            o.depth_range = d;
        }
        if let Some(b) = self.background {
            o.background = b;
        }
        if let Some(k) = self.score {
            o.score = k;
        }
        o
    }
}

/// The rig with its mesh paths made absolute (so that a copy written elsewhere still finds them).
pub fn with_absolute_paths(rig: &Rig) -> Rig {
    let mut r = rig.clone();
    for occ in &mut r.occluders {
        if let Occluder::Mesh { obj, .. } = occ {
            if obj.is_relative() {
                let joined = rig.base_dir.join(&*obj);
                *obj = std::fs::canonicalize(&joined).unwrap_or(joined);
            }
        }
    }
    r
}

/// Fits the pose of `rig`'s occluders to `observation`, reporting progress; returns the fit and
/// the fitted rig.
pub fn fit(rig: &Rig, observation: &[Vec<f64>], choice: &FitChoice, progress: &dyn Fn(&str)) -> Result<(PoseFit, Rig)> {
    let mut fitted = fit::fit_pose(rig, observation, &choice.options(rig), progress)?;
    let s = |i: usize| fitted.sigma.get(i).copied().flatten().map_or("-".to_string(), |v| format!("{v:.4}"));
    progress(&format!(
        "pose: translate [{:+.4}, {:+.4}, {:+.4}] {} (sigma {}, {}, {}{}), rotate [{:+.2}, {:+.2}, {:+.2}] deg; score {:.2} (stated pose {:.2}); {} poses in {:.1} s ({:.3} s each)",
        fitted.translate[0], fitted.translate[1], fitted.translate[2], fitted.units, s(0), s(1), s(2),
        fitted.residual_correlation.map_or(String::new(), |c| format!("; x{:.1} for the residual's correlation {:.2}, {:.2}", c.variance_inflation.sqrt(), c.lag_one[0], c.lag_one[1])),
        fitted.rotate_deg[0], fitted.rotate_deg[1], fitted.rotate_deg[2], fitted.score, fitted.start_score,
        fitted.evaluations, fitted.seconds, fitted.seconds_per_evaluation
    ));
    for w in &fitted.warnings {
        progress(w);
    }
    if let Some(w) = beyond_search(&fitted.pose(), &fitted.units, &choice.options(rig)) {
        progress(&w);
        fitted.warnings.push(w);
    }
    let moved = rig.with_extra_pose(&fitted.pose());
    Ok((fitted, moved))
}

/// A warning when the fitted pose lies beyond the search's half-widths (the uncertainty the
/// user stated, or 5 % of the distance): a score that keeps improving that far is more often
/// absorbing model error than finding the occluder. Measured on the real case of
/// docs/real-data.md: the fit moved the mesh 8.4 cm (MAP score) or 4.8 cm (cv score) and the
/// reconstruction's correlation with the truth fell from 0.85 to 0.42 or 0.60.
pub fn beyond_search(pose: &Pose, units: &str, opts: &PoseFitOptions) -> Option<String> {
    let names = ["x", "y", "z"];
    let mut far: Vec<String> = (0..3).filter(|&i| pose.translate[i].abs() > opts.search[i]).map(|i| format!("{} {:+.4} {units} (searched +-{:.4})", names[i], pose.translate[i], opts.search[i])).collect();
    if opts.rotate {
        far.extend((0..3).filter(|&i| pose.rotate_deg[i].abs() > opts.rotate_search_deg).map(|i| format!("r{} {:+.2} deg (searched +-{:.1})", names[i], pose.rotate_deg[i], opts.rotate_search_deg)));
    }
    (!far.is_empty()).then(|| format!(
        "warning: the fitted pose lies beyond the search range ({}): the score may be absorbing model error (emitter, background, geometry) rather than finding the occluder; compare with a reconstruction at the stated pose, or calibrate the pose from a few impulse frames (docs/dataset.md, \"Calibration modes\")",
        far.join(", ")
    ))
}

/// Writes `fitted-rig.json`, `pose.json` and the score curves into `out`.
pub fn write_fit(out: &OutputDir, fitted: &PoseFit, moved: &Rig) -> Result<()> {
    let rig_text = serde_json::to_string_pretty(&with_absolute_paths(moved)).expect("rigs serialise");
    write_atomic(&out.file("fitted-rig.json"), rig_text.as_bytes())?;
    write_atomic(&out.file("pose.json"), serde_json::to_string_pretty(fitted).expect("fits serialise").as_bytes())?;
    let series = |range: std::ops::Range<usize>| -> Vec<Series> {
        fitted.curves.iter().skip(range.start).take(range.len()).map(|c| Series {
            label: c.parameter.clone(),
            points: c.offsets.iter().zip(&c.scores).filter(|(_, s)| s.is_finite()).map(|(o, s)| (*o, *s - fitted.score)).collect(),
        }).collect()
    };
    save_line_plot_linear(&out.file("score-curves.png"), "held-out score along each axis", &format!("offset from the fitted pose ({})", fitted.units), "score - score at the optimum", &series(0..3))?;
    if fitted.curves.len() > 3 {
        save_line_plot_linear(&out.file("score-curves-rotation.png"), "held-out score along each angle", "offset from the fitted pose (degrees)", "score - score at the optimum", &series(3..6))?;
    }
    Ok(())
}

/// Runs `fit-occluder`.
pub fn run(args: &FitOccluderArgs) -> Result<PathBuf> {
    let p = super::progress("fit-occluder");
    let rig = Rig::load(&args.rig)?;
    let observation = args.format.read(&args.observation, &rig.wall_grid())?;
    let out = OutputDir::create(&args.out, args.force)?;
    let (fitted, moved) = fit(&rig, &observation, &args.fit, &p)?;
    write_fit(&out, &fitted, &moved)?;
    let dir = out.commit()?;
    p(&format!("wrote {}", dir.display()));
    Ok(dir)
}

/// Parses `--search X,Y,Z` (or one value for all three axes).
pub fn parse_search(values: &[f64], origin: &Path) -> Result<[f64; 3]> {
    let v = match values {
        [a] => [*a; 3],
        [a, b, c] => [*a, *b, *c],
        _ => return Err(Error::invalid(origin, "--search", format!("expected X,Y,Z (or one value), got {} values", values.len()))),
    };
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(v)
    } else {
        Err(Error::invalid(origin, "--search", format!("half-widths must be positive lengths in rig units, got {v:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_beyond_the_search_range_is_warned_about() {
        let rig = crate::app::demo::demo_rig().unwrap();
        let opts = PoseFitOptions::for_rig(&rig, false);
        let h = opts.search[0];
        let inside = Pose { translate: [0.9 * h, -0.5 * h, 0.0], rotate_deg: [9.0, 0.0, 0.0] };
        assert_eq!(beyond_search(&inside, "inches", &opts), None, "rotations are not fitted here");
        let outside = Pose { translate: [0.0, -1.5 * h, 0.0], rotate_deg: [0.0; 3] };
        let w = beyond_search(&outside, "inches", &opts).unwrap();
        assert!(w.starts_with("warning: the fitted pose lies beyond the search range (y -") && w.contains("Calibration modes"), "{w}");
    }
}
