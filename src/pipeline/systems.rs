//! The dense system a solve chooses its level on: the normal equations of B (or of its leading
//! components, on the iterative path) beside the wall background's columns, each fold's for
//! block cross-validation where it runs, in the scene's span for a 2-D scene.

use std::sync::Arc;

use faer::Mat;

use super::orientation_check::{self, Alternatives};
use super::{cv_affordable, BackgroundChoice, ReconstructOptions};
use crate::basis::reduction::SceneSpan;
use crate::basis::Operator;
use crate::error::Result;
use crate::rig::Grid;
use crate::solve::{self, background, NoiseSpec, Normal, WallFolds};

/// The warning where `--background D` meets an open rig.
pub const NO_BACKGROUND_WITHOUT_OCCLUDER: &str = "the rig has no occluder: a wall background cannot be told from the scene's mean; estimating none";

/// The background columns of total degree `order` on the wall, each row scaled like B's
/// (`row_scale`: the square roots of the Poisson-Gaussian weights, None for white noise).
pub fn scaled_background(wall: &Grid, order: usize, row_scale: Option<&[f64]>) -> Mat<f64> {
    let mut cols = background::columns(wall, order);
    if let Some(s) = row_scale {
        for c in 0..cols.ncols() {
            for (n, sn) in s.iter().enumerate() {
                cols[(n, c)] *= sn;
            }
        }
    }
    cols
}

/// The system of `op` (prior variances `variances`) for the observation: with every background
/// candidate's columns and the folds where the level is cross-validated (`--noise auto` within
/// the budget, or `--noise cv`), the candidates cut to none where nothing can tell a background
/// from the scene (an open rig, with a warning where the user asked for one) and to
/// `UNCHOSEN_BACKGROUNDS` where `--background auto` has no folds to choose with. Returns the system, how the level will be chosen (for the progress
/// line) and, `with_orientations` and cross-validated, the observation's rearrangements for
/// the orientation check (`orientation_check::warning`).
pub fn dense_system(op: &Operator<'_>, observation: &[Vec<f64>], variances: &[f64], opts: &ReconstructOptions, row_scale: Option<&[f64]>, with_orientations: bool, warnings: &mut Vec<String>) -> Result<(solve::System, String, Option<Alternatives>)> {
    let wall = &op.transport.wall;
    let cv_wanted = matches!(opts.noise, NoiseSpec::Auto | NoiseSpec::CrossValidation);
    let mut candidates = opts.background.candidates();
    let mut folds = None;
    // A 2-D scene searches its level in the scene's span (r unknowns, not K).
    let span = cv_wanted.then(|| SceneSpan::of(op, variances)).flatten().map(Arc::new);
    let searched = span.as_ref().map_or(variances.len(), |s| s.rank());
    if cv_wanted && (opts.noise == NoiseSpec::CrossValidation || cv_affordable(searched, candidates.len())) {
        folds = WallFolds::new(wall);
    }
    let span = span.filter(|_| folds.is_some());
    // Without occluders nothing tells a background from the scene's mean: it stays out.
    if !op.transport.occluded {
        if opts.background != BackgroundChoice::Auto && opts.background != BackgroundChoice::None {
            warnings.push(NO_BACKGROUND_WITHOUT_OCCLUDER.into());
        }
        candidates = vec![None];
    } else if folds.is_none() && opts.background == BackgroundChoice::Auto {
        // Nothing cross-validates a choice: none or the room's light, a plane per channel, by
        // the information criterion (`solve::background::choose_by_bic`).
        candidates = crate::solve::background::unchosen_candidates(wall);
    }
    let nuisance = candidates.iter().flatten().copied().max().map(|o| scaled_background(wall, o, row_scale));
    // Where the level is cross-validated the orientation check runs too: the rearranged
    // observations ride along as extra channels of the same pass over the rows of B.
    let rearranged = (with_orientations && folds.is_some()).then(|| orientation_check::rearranged(wall, observation));
    let channels: std::borrow::Cow<[Vec<f64>]> = match &rearranged {
        Some((_, moved)) => observation.iter().chain(moved).cloned().collect::<Vec<_>>().into(),
        None => observation.into(),
    };
    let (mut normal, mut fold_normals) = solve::normal_equations_with(op, &channels, nuisance.as_ref(), folds.as_ref(), span.as_deref())?;
    let alternatives = rearranged.map(|(orientations, _)| {
        fold_normals.iter_mut().for_each(|f| drop(split_channels(f, observation.len())));
        let (bty, yty) = split_channels(&mut normal, observation.len());
        Alternatives::new(orientations, bty, yty)
    });
    let how = match (&folds, &span) {
        (Some(_), Some(sp)) => format!(" by block cross-validation in the scene's span ({} of {} unknowns)", sp.rank(), sp.components()),
        (Some(_), None) => " by block cross-validation".to_string(),
        _ => String::new(),
    };
    Ok((solve::System { normal, folds: fold_normals, wall_folds: folds, candidates, reduction: span }, how, alternatives))
}

/// Takes the channels from `c` on out of `normal` (B^T y's columns and y^T y), returning them.
fn split_channels(normal: &mut Normal, c: usize) -> (Mat<f64>, Vec<f64>) {
    let extra = normal.bty.subcols(c, normal.bty.ncols() - c).to_owned();
    normal.bty = normal.bty.subcols(0, c).to_owned();
    (extra, normal.yty.split_off(c))
}
