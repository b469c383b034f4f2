//! The scene plane's angular emission profile: how the radiance an LCD cell sends towards a wall
//! point falls off with the direction. LCDs are strongly directional and differently along their
//! rows and columns (a published model: cos^18 of the vertical angle times cos of the
//! horizontal one), so the profile is anisotropic:
//!   E(dx, dy) = cos^px(theta_x) * cos^py(theta_y) * T(theta)
//! with theta_x = atan(|dx| / D), theta_y = atan(|dy| / D) the angles in the two planes through
//! the scene plane's normal, theta the angle from the normal, and T a tabulated profile
//! (linear in the angle between its points, 1 where no table is given). It multiplies the
//! Lambertian cos^2(theta) / r^2 of the transport; the rig's older `emitter_directivity` p adds
//! cos^p(theta). `calibrate` measures px and py from impulse frames (`session::emitter_fit`).

use serde::{Deserialize, Serialize};

/// A tabulated profile over the angle from the scene plane's normal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AngularTable {
    /// Angles from the normal, degrees, increasing, within [0, 90].
    pub angles_deg: Vec<f64>,
    /// Relative radiance at each angle (>= 0); held constant beyond the last angle.
    pub values: Vec<f64>,
}

/// The anisotropic emission profile of the scene plane (rig field `emitter`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EmitterProfile {
    /// Exponent px of cos(theta_x), the angle along the scene's x axis (its rows).
    #[serde(default)]
    pub exponent_x: f64,
    /// Exponent py of cos(theta_y), the angle along the scene's y axis (its columns).
    #[serde(default)]
    pub exponent_y: f64,
    /// A tabulated profile over the angle from the normal, multiplying the exponents' factor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<AngularTable>,
}

/// Largest exponent accepted (cos^64 of 10 degrees is 0.37: far beyond any display measured).
pub const MAX_EXPONENT: f64 = 64.0;
/// Smallest exponent accepted: a display brighter off its normal than a Lambertian emitter
/// (measured fits come out slightly negative along some axes).
pub const MIN_EXPONENT: f64 = -8.0;

impl EmitterProfile {
    /// The profile's factor for a ray whose lateral offset from scene point to wall point is
    /// (dx, dy) across the distance d between the planes.
    pub fn factor(&self, dx: f64, dy: f64, d: f64) -> f64 {
        let d2 = d * d;
        let mut f = 1.0;
        if self.exponent_x != 0.0 {
            f *= (d2 / (d2 + dx * dx)).powf(self.exponent_x / 2.0);
        }
        if self.exponent_y != 0.0 {
            f *= (d2 / (d2 + dy * dy)).powf(self.exponent_y / 2.0);
        }
        if let Some(t) = &self.table {
            let theta = ((dx * dx + dy * dy).sqrt() / d).atan().to_degrees();
            f *= t.at(theta);
        }
        f
    }

    /// True when the profile is uniform (no factor at all).
    pub fn is_uniform(&self) -> bool {
        self.exponent_x == 0.0 && self.exponent_y == 0.0 && self.table.is_none()
    }

    /// What is wrong with the profile, if anything.
    pub fn check(&self) -> Result<(), String> {
        for (name, p) in [("exponent_x", self.exponent_x), ("exponent_y", self.exponent_y)] {
            if !(p.is_finite() && (MIN_EXPONENT..=MAX_EXPONENT).contains(&p)) {
                return Err(format!("{name} must be between {MIN_EXPONENT} and {MAX_EXPONENT}, got {p}"));
            }
        }
        if let Some(t) = &self.table {
            if t.angles_deg.len() < 2 || t.angles_deg.len() != t.values.len() {
                return Err(format!("table needs at least 2 angles and one value per angle (got {} angles, {} values)", t.angles_deg.len(), t.values.len()));
            }
            if !t.angles_deg.iter().all(|a| a.is_finite() && (0.0..=90.0).contains(a)) || !t.angles_deg.windows(2).all(|w| w[0] < w[1]) {
                return Err("table.angles_deg must increase strictly within [0, 90] degrees".into());
            }
            if !t.values.iter().all(|v| v.is_finite() && *v >= 0.0) || t.values.iter().all(|v| *v == 0.0) {
                return Err("table.values must be finite, >= 0 and not all 0".into());
            }
        }
        Ok(())
    }
}

impl AngularTable {
    /// The profile at `theta_deg`, linear between the tabulated angles, constant outside them.
    pub fn at(&self, theta_deg: f64) -> f64 {
        let (a, v) = (&self.angles_deg, &self.values);
        if theta_deg <= a[0] {
            return v[0];
        }
        match a.iter().position(|&x| x >= theta_deg) {
            Some(i) => v[i - 1] + (v[i] - v[i - 1]) * (theta_deg - a[i - 1]) / (a[i] - a[i - 1]),
            None => v[v.len() - 1],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_follows_each_axis_and_the_table() {
        let p = EmitterProfile { exponent_x: 1.0, exponent_y: 18.0, table: None };
        // 45 degrees along x: cos = 1/sqrt 2; along y the same offset gives (1/sqrt 2)^18 = 1/512.
        assert!((p.factor(1.0, 0.0, 1.0) - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((p.factor(0.0, 1.0, 1.0) - 1.0 / 512.0).abs() < 1e-12);
        assert_eq!(p.factor(0.0, 0.0, 2.0), 1.0);
        let t = EmitterProfile { table: Some(AngularTable { angles_deg: vec![0.0, 60.0], values: vec![1.0, 0.4] }), ..Default::default() };
        // 45 degrees from the normal: 1 - 0.6 * 45 / 60 = 0.55.
        assert!((t.factor(1.0, 0.0, 1.0) - 0.55).abs() < 1e-9);
        assert_eq!(t.table.as_ref().unwrap().at(80.0), 0.4);
        assert!(t.check().is_ok() && p.check().is_ok());
        let bad = EmitterProfile { table: Some(AngularTable { angles_deg: vec![10.0, 5.0], values: vec![1.0, 1.0] }), ..Default::default() };
        assert!(bad.check().unwrap_err().contains("increase"));
        assert!(EmitterProfile { exponent_y: -9.0, ..Default::default() }.check().is_err());
    }
}
