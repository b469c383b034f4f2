//! What the fits of one part of the model from one capture share (the camera's blur, the
//! display's profile): each candidate transport is scored by the block cross-validated held-out
//! error of its MAP reconstruction, with the prior's components, the wall folds and the
//! background columns fixed across candidates; and a golden-section step for one parameter.

use faer::Mat;

use crate::basis::Operator;
use crate::error::{Error, Result};
use crate::prior::{self, Basis, PriorParams};
use crate::rig::Rig;
use crate::solve::background::BackgroundChoice;
use crate::solve::{self, background, System, WallFolds};
use crate::transport::Transport;

/// The fixed parts of a held-out score of candidate transports for one capture.
pub struct HeldOut<'a> {
    basis: Basis,
    /// The prior variances of the basis's columns.
    pub variances: Vec<f64>,
    folds: WallFolds,
    nuisance: Option<Mat<f64>>,
    /// The background models to choose among (`BackgroundChoice::candidates`).
    pub candidates: Vec<Option<usize>>,
    observation: &'a [Vec<f64>],
}

impl<'a> HeldOut<'a> {
    /// The scorer of `observation` (`[channel][wall cell]`) on the grids of `t` with `components`
    /// real components of the rig's prior; `what` names the fit in the refusal of a wall too
    /// small to cut into folds.
    pub fn new(t: &Transport, rig: &Rig, observation: &'a [Vec<f64>], components: usize, background: BackgroundChoice, what: &str) -> Result<HeldOut<'a>> {
        let wall = t.wall;
        let folds = WallFolds::new(&wall).ok_or_else(|| Error::Refused(format!("a wall of {} x {} cells is too small to cut into cross-validation blocks; {what} cannot be fitted", wall.nx, wall.ny)))?;
        let basis = prior::select(&t.scene, &wall, &PriorParams::for_depths(rig.depth_range), components);
        let variances = basis.column_variances();
        let candidates = background.candidates();
        let nuisance = candidates.iter().flatten().copied().max().map(|o| background::columns(&wall, o));
        Ok(HeldOut { basis, variances, folds, nuisance, candidates, observation })
    }

    /// The cross-validated system of transport `t` with background `candidates`.
    pub fn system(&self, t: &Transport, candidates: Vec<Option<usize>>) -> Result<System> {
        let op = Operator::new(t, &self.basis);
        let (normal, fold_normals) = solve::normal_equations_with(&op, self.observation, self.nuisance.as_ref(), Some(&self.folds), None)?;
        Ok(System { normal, folds: fold_normals, wall_folds: None, candidates, reduction: None })
    }

    /// The background model block cross-validation chooses for transport `t`, with its
    /// candidate's figures; `what` names the fit in the refusal of a zero transfer.
    pub fn choose_background(&self, t: &Transport, what: &str) -> Result<solve::crossval::CvCandidate> {
        let (tried, chosen, _) = solve::choose_by_cross_validation(self.system(t, self.candidates.clone())?, &self.variances)?
            .ok_or_else(|| Error::Refused(format!("the transfer is zero (a fully opaque occluder?): there is no {what} to fit")))?;
        Ok(tried[chosen].clone())
    }

    /// The held-out figures of transport `t` at background `order` (its own best level), None
    /// where the transfer is zero.
    pub fn score(&self, t: &Transport, order: Option<usize>) -> Result<Option<solve::crossval::CvCandidate>> {
        Ok(solve::cross_validate(self.system(t, vec![order])?, &self.variances, order)?.map(|(c, _)| c))
    }

    /// Real components each evaluation uses.
    pub fn components(&self) -> usize {
        self.basis.n_real
    }
}

/// Golden-section search for the minimum of `f` on [lo, hi]: its two interior points, then
/// `steps` more, each narrowing the bracket by 0.618. Returns the best point evaluated and its
/// value (a one-parameter model fit: `blur`, `emitter`).
pub fn golden_section(mut lo: f64, mut hi: f64, steps: usize, f: &mut dyn FnMut(f64) -> Result<f64>) -> Result<(f64, f64)> {
    const G: f64 = 0.381_966_011_250_105;
    let (mut x1, mut x2) = (lo + G * (hi - lo), hi - G * (hi - lo));
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    let mut best = if f1 <= f2 { (x1, f1) } else { (x2, f2) };
    for _ in 0..steps {
        if f1 <= f2 {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = lo + G * (hi - lo);
            f1 = f(x1)?;
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = hi - G * (hi - lo);
            f2 = f(x2)?;
        }
        for c in [(x1, f1), (x2, f2)] {
            if c.1 < best.1 {
                best = c;
            }
        }
    }
    Ok(best)
}

