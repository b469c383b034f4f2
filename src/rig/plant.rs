//! A procedural "plant" occluder: stems from a common base to many leaves at seeded random
//! positions, orientations and depths. It gives a complex, broadband occluder like the paper's
//! Fig. 5(f) without shipping a mesh.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::mesh::Triangle;
use super::vec3::cross;

/// Parameters of a plant, rig units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Centre of the foliage (x, y, z).
    pub center: [f64; 3],
    /// Lateral half-extent of the foliage.
    pub radius: f64,
    /// Half-extent of the foliage in z (leaves lie within center.z +- depth).
    pub depth: f64,
    /// Number of leaves.
    pub leaves: usize,
    /// Leaf length (the long axis of each elliptical leaf).
    pub leaf_length: f64,
    /// Leaf width.
    pub leaf_width: f64,
    /// Width of the stem ribbons; 0 leaves the stems out.
    #[serde(default)]
    pub stem_width: f64,
    /// Random seed: the same seed grows the same plant.
    #[serde(default)]
    pub seed: u64,
}

/// Vertices per leaf outline (the leaf is a fan of this many triangles).
const LEAF_SEGMENTS: usize = 8;

/// Grows the plant: returns its triangles.
pub fn grow(spec: &PlantSpec) -> Result<Vec<Triangle>, String> {
    for (name, v) in [("radius", spec.radius), ("leaf_length", spec.leaf_length), ("leaf_width", spec.leaf_width)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("plant {name} must be positive, got {v}"));
        }
    }
    if !(spec.depth.is_finite() && spec.depth >= 0.0 && spec.stem_width.is_finite() && spec.stem_width >= 0.0) {
        return Err("plant depth and stem_width must be finite and >= 0".into());
    }
    if spec.leaves == 0 || spec.leaves > 20_000 {
        return Err(format!("plant leaves must be between 1 and 20000, got {}", spec.leaves));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let c = spec.center;
    let half = spec.leaf_length / 2.0;
    // Leaf centres keep the whole leaf inside the depth slab.
    let z_room = (spec.depth - half).max(0.0);
    let base = [c[0], c[1], c[2] - spec.depth.min(z_room + half * 0.5)];
    let mut tris = Vec::with_capacity(spec.leaves * (LEAF_SEGMENTS + 2));
    for _ in 0..spec.leaves {
        // Uniform in the lateral disc, uniform in depth.
        let (r, phi) = (spec.radius * rng.random::<f64>().sqrt(), std::f64::consts::TAU * rng.random::<f64>());
        let centre = [c[0] + r * phi.cos(), c[1] + r * phi.sin(), c[2] + z_room * (2.0 * rng.random::<f64>() - 1.0)];
        // Random leaf frame: long axis e1 limited in tilt so that the leaf stays in the slab.
        let tilt = if half > 0.0 { (z_room.min(spec.depth) / half).min(1.0).asin().min(1.2) } else { 0.0 };
        let (az, el) = (std::f64::consts::TAU * rng.random::<f64>(), tilt * (2.0 * rng.random::<f64>() - 1.0) * 0.5);
        let e1 = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        let twist = std::f64::consts::PI * (rng.random::<f64>() - 0.5) * 0.8;
        let side = normalize(cross(e1, [0.0, 0.0, 1.0]));
        let up = cross(side, e1);
        let e2 = [side[0] * twist.cos() + up[0] * twist.sin(), side[1] * twist.cos() + up[1] * twist.sin(), side[2] * twist.cos() + up[2] * twist.sin()];
        let outline: Vec<[f64; 3]> = (0..LEAF_SEGMENTS)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / LEAF_SEGMENTS as f64;
                let (a, b) = (half * t.cos(), spec.leaf_width / 2.0 * t.sin());
                std::array::from_fn(|i| centre[i] + a * e1[i] + b * e2[i])
            })
            .collect();
        for k in 0..LEAF_SEGMENTS {
            tris.push(Triangle([centre, outline[k], outline[(k + 1) % LEAF_SEGMENTS]]));
        }
        if spec.stem_width > 0.0 {
            let tip: [f64; 3] = std::array::from_fn(|i| centre[i] - half * e1[i]);
            let dir = [tip[0] - base[0], tip[1] - base[1], tip[2] - base[2]];
            let mut w = cross(dir, [0.0, 0.0, 1.0]);
            if w[0] == 0.0 && w[1] == 0.0 {
                w = [1.0, 0.0, 0.0];
            }
            let w = normalize(w).map(|v| v * spec.stem_width / 2.0);
            let q = |p: [f64; 3], s: f64| -> [f64; 3] { std::array::from_fn(|i| p[i] + s * w[i]) };
            tris.push(Triangle([q(base, -1.0), q(base, 1.0), q(tip, 1.0)]));
            tris.push(Triangle([q(base, -1.0), q(tip, 1.0), q(tip, -1.0)]));
        }
    }
    Ok(tris)
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n == 0.0 { [1.0, 0.0, 0.0] } else { a.map(|v| v / n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(seed: u64) -> PlantSpec {
        PlantSpec { center: [0.0, 0.0, 10.0], radius: 3.0, depth: 2.0, leaves: 40, leaf_length: 1.2, leaf_width: 0.5, stem_width: 0.05, seed }
    }

    #[test]
    fn plants_are_seeded_and_stay_in_their_slab() {
        let a = grow(&spec(7)).unwrap();
        assert_eq!(a, grow(&spec(7)).unwrap());
        assert_ne!(a, grow(&spec(8)).unwrap());
        assert_eq!(a.len(), 40 * (LEAF_SEGMENTS + 2));
        for t in &a {
            let (lo, hi) = t.z_span();
            assert!(lo >= 8.0 - 1e-9 && hi <= 12.0 + 1e-9, "{lo} {hi}");
        }
        // Leaves point in many directions: the long axes are not all parallel.
        let dirs: Vec<f64> = a.chunks(LEAF_SEGMENTS + 2).map(|l| (l[0].0[1][1] - l[0].0[0][1]).atan2(l[0].0[1][0] - l[0].0[0][0])).collect();
        let spread = dirs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - dirs.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(spread > 3.0, "azimuth spread {spread}");
    }

    #[test]
    fn bad_plants_are_refused() {
        assert!(grow(&PlantSpec { leaves: 0, ..spec(1) }).is_err());
        assert!(grow(&PlantSpec { leaf_width: -1.0, ..spec(1) }).is_err());
    }
}
