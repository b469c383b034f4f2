//! The level of the clean majority of a sample with a one-sided tail: an impulse frame's
//! visible wall cells are mostly fully lit, but some are partly shadowed (a thin stem, the
//! penumbra of an LCD cell's area) and read low by up to the threshold's half. A plain median
//! or mean of them is dragged down by that tail; the iterated trimmed median is not.

/// Robust standard deviations beyond which a value is left out.
pub const TRIM_SIGMAS: f64 = 3.0;

/// Rounds of trimming: the median and spread are taken again over the values kept, until none
/// more is left out (the first median is dragged down by the tail, so one round keeps some).
const TRIM_ROUNDS: usize = 10;

/// The median of `v` (the upper one of an even count); 0 for none.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = v.len() / 2;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Which of `values` belong to their clean majority: those within `TRIM_SIGMAS` robust
/// standard deviations (1.4826 x the median absolute deviation, at least `min_sigma`) of the
/// median of the values kept, iterated until the kept set stops changing. Fewer than 3 values
/// are all kept.
pub fn clean_majority(values: &[f64], min_sigma: f64) -> Vec<bool> {
    let mut keep = vec![true; values.len()];
    if values.len() < 3 {
        return keep;
    }
    for _ in 0..TRIM_ROUNDS {
        let kept: Vec<f64> = values.iter().zip(&keep).filter(|(_, k)| **k).map(|(v, _)| *v).collect();
        let centre = median(kept.clone());
        let sigma = (1.4826 * median(kept.iter().map(|v| (v - centre).abs()).collect())).max(min_sigma);
        let next: Vec<bool> = values.iter().map(|v| (v - centre).abs() <= TRIM_SIGMAS * sigma).collect();
        if next == keep || next.iter().filter(|k| **k).count() < 3 {
            break;
        }
        keep = next;
    }
    keep
}

/// The median of the clean majority of `values` (`clean_majority`); None when empty.
pub fn clean_level(values: &[f64], min_sigma: f64) -> Option<f64> {
    let keep = clean_majority(values, min_sigma);
    let kept: Vec<f64> = values.iter().zip(&keep).filter(|(_, k)| **k).map(|(v, _)| *v).collect();
    (!kept.is_empty()).then(|| median(kept))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level of 1 with 1 % noise and a third of the values partly shadowed (0.5 to 0.95): the
    /// plain median reads low, the clean level does not; the shadowed values are left out.
    #[test]
    fn a_one_sided_tail_does_not_drag_the_level_down() {
        let values: Vec<f64> = (0..300)
            .map(|i| {
                let noise = 0.01 * (((i * 37) % 21) as f64 - 10.0) / 10.0;
                if i % 3 == 0 { 0.5 + 0.45 * ((i * 13) % 30) as f64 / 30.0 } else { 1.0 + noise }
            })
            .collect();
        let plain = median(values.clone());
        let clean = clean_level(&values, 1e-3).unwrap();
        assert!(plain < 0.999 && (clean - 1.0).abs() < 2e-3, "plain {plain}, clean {clean}");
        let keep = clean_majority(&values, 1e-3);
        assert!(values.iter().zip(&keep).all(|(v, k)| *k == (*v > 0.98)), "kept the clean values only");
        assert_eq!(clean_majority(&[1.0, 0.0], 1e-3), vec![true, true]);
        assert_eq!(clean_level(&[], 1e-3), None);
    }
}
