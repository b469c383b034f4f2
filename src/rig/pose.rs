//! The rigid pose of a rig's occluders taken together: a rotation about their centroid, then a
//! translation. A real occluder is never exactly where the tape measure put it; `fit-occluder`
//! estimates this pose from a capture and writes it into the rig as `occluder_pose`.
//!
//! `p_posed = R(rotate_deg) (p - c) + c + translate`, with c the centroid of the unposed
//! primitives (the mean of their vertices and centres: a triangle's three vertices, a ball's,
//! disc's or box's centre, a screen's extent centre) and R the rotation about rig x, then y,
//! then z (`mesh::rotation`). A rotated pinspeck becomes a fan of triangles and a rotated box
//! its twelve faces' triangles (an opaque solid hides what its surface hides); a pinhole screen
//! can be moved but not rotated.

use serde::{Deserialize, Serialize};

use super::mesh::{rotation, Triangle};
use super::occluder::Shape;

/// Triangles that stand for a rotated disc (its shadow's area is then within 0.2 % of the disc's).
const DISC_SEGMENTS: usize = 64;

/// A rigid motion of all occluders together (rig units and degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Translation (x, y, z), rig units, applied after the rotation.
    #[serde(default)]
    pub translate: [f64; 3],
    /// Rotation in degrees about rig x, then y, then z, about the occluders' centroid.
    #[serde(default)]
    pub rotate_deg: [f64; 3],
}

impl Pose {
    /// The pose of the parameters (tx, ty, tz, rx, ry, rz); the angles default to zero when only
    /// three are given.
    pub fn from_params(p: &[f64]) -> Pose {
        let at = |i: usize| p.get(i).copied().unwrap_or(0.0);
        Pose { translate: [at(0), at(1), at(2)], rotate_deg: [at(3), at(4), at(5)] }
    }

    /// True when the pose moves nothing.
    pub fn is_identity(&self) -> bool {
        self.translate == [0.0; 3] && self.rotate_deg == [0.0; 3]
    }

    /// Checks that every number is finite.
    pub fn check(&self) -> Result<(), String> {
        if self.translate.iter().chain(&self.rotate_deg).all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("translate and rotate_deg must be finite".into())
        }
    }

    /// `self` applied after `first`: both rotate about the same centroid (a rotation about the
    /// centroid leaves it in place), so the rotations multiply and the translations add.
    pub fn after(&self, first: &Pose) -> Pose {
        let r = mul(rotation(self.rotate_deg), rotation(first.rotate_deg));
        Pose { translate: std::array::from_fn(|i| self.translate[i] + first.translate[i]), rotate_deg: euler_deg(&r) }
    }

    /// The posed primitives (see the module's notes). Refuses to rotate a pinhole screen.
    pub fn apply(&self, shapes: Vec<Shape>) -> Result<Vec<Shape>, String> {
        if self.is_identity() {
            return Ok(shapes);
        }
        let c = centroid(&shapes);
        let r = rotation(self.rotate_deg);
        let rotated = self.rotate_deg != [0.0; 3];
        let t = self.translate;
        let map = |p: [f64; 3]| -> [f64; 3] {
            let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
            std::array::from_fn(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] + c[i] + t[i])
        };
        let mut out = Vec::with_capacity(shapes.len());
        for s in shapes {
            match s {
                Shape::Ball(p, radius) => out.push(Shape::Ball(map(p), radius)),
                Shape::Tri(tri) => out.push(Shape::Tri(Triangle(tri.0.map(map)))),
                Shape::Convex(poly) => out.push(Shape::Convex(poly.mapped(map))),
                Shape::Disc(p, radius) if !rotated => out.push(Shape::Disc(map(p), radius)),
                Shape::Disc(p, radius) => {
                    let rim = |k: usize| {
                        let a = std::f64::consts::TAU * k as f64 / DISC_SEGMENTS as f64;
                        map([p[0] + radius * a.cos(), p[1] + radius * a.sin(), p[2]])
                    };
                    out.extend((0..DISC_SEGMENTS).map(|k| Shape::Tri(Triangle([map(p), rim(k), rim(k + 1)]))));
                }
                Shape::Aabb(lo, hi) if !rotated => out.push(Shape::Aabb(map(lo), map(hi))),
                Shape::Aabb(lo, hi) => {
                    let v = |k: usize| map([if k & 1 == 0 { lo[0] } else { hi[0] }, if k & 2 == 0 { lo[1] } else { hi[1] }, if k & 4 == 0 { lo[2] } else { hi[2] }]);
                    // Each face as two triangles of its four corners (corner bits: x 1, y 2, z 4).
                    for face in [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]] {
                        out.push(Shape::Tri(Triangle([v(face[0]), v(face[1]), v(face[2])])));
                        out.push(Shape::Tri(Triangle([v(face[0]), v(face[2]), v(face[3])])));
                    }
                }
                Shape::Screen { .. } if rotated => return Err("a pinhole screen cannot be rotated (occluder_pose.rotate_deg must be 0 for a rig with one); fit the translation only".into()),
                Shape::Screen { z, holes, extent } => out.push(Shape::Screen {
                    z: z + t[2],
                    holes: holes.into_iter().map(|h| super::occluder::Hole { center: [h.center[0] + t[0], h.center[1] + t[1]], ..h }).collect(),
                    extent: extent.map(|e| [e[0] + t[0], e[1] + t[0], e[2] + t[1], e[3] + t[1]]),
                }),
            }
        }
        Ok(out)
    }
}

/// The centroid the rotation turns about: the mean of the primitives' vertices and centres.
pub fn centroid(shapes: &[Shape]) -> [f64; 3] {
    let (mut sum, mut n) = ([0.0f64; 3], 0usize);
    let mut add = |p: [f64; 3]| {
        (0..3).for_each(|k| sum[k] += p[k]);
        n += 1;
    };
    for s in shapes {
        match s {
            Shape::Ball(p, _) | Shape::Disc(p, _) => add(*p),
            Shape::Aabb(lo, hi) => add(std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]))),
            Shape::Tri(t) => t.0.iter().for_each(|&p| add(p)),
            Shape::Convex(poly) => poly.0.iter().for_each(|&p| add(p)),
            Shape::Screen { z, extent, .. } => add(extent.map_or([0.0, 0.0, *z], |e| [0.5 * (e[0] + e[1]), 0.5 * (e[2] + e[3]), *z])),
        }
    }
    sum.map(|v| v / n.max(1) as f64)
}

fn mul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// The angles (degrees, about x, then y, then z) of a rotation matrix R = Rz Ry Rx.
pub fn euler_deg(r: &[[f64; 3]; 3]) -> [f64; 3] {
    let ry = (-r[2][0]).clamp(-1.0, 1.0).asin();
    let (rx, rz) = if r[2][0].abs() < 1.0 - 1e-12 {
        (r[2][1].atan2(r[2][2]), r[1][0].atan2(r[0][0]))
    } else {
        // Gimbal lock: only rx - rz (or rx + rz) is defined; put it all in rx.
        ((-r[1][2]).atan2(r[1][1]), 0.0)
    };
    [rx.to_degrees(), ry.to_degrees(), rz.to_degrees()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::PlaneSpec;
    use crate::rig::Grid;

    #[test]
    fn euler_angles_round_trip_and_poses_compose() {
        for deg in [[3.0, -4.0, 5.0], [0.0, 0.0, 30.0], [-20.0, 10.0, 0.0]] {
            let back = euler_deg(&rotation(deg));
            assert!(deg.iter().zip(&back).all(|(a, b)| (a - b).abs() < 1e-9), "{deg:?} -> {back:?}");
        }
        let a = Pose { translate: [1.0, 0.0, 0.0], rotate_deg: [0.0, 0.0, 10.0] };
        let b = Pose { translate: [0.0, 2.0, 0.5], rotate_deg: [0.0, 0.0, 5.0] };
        let ab = b.after(&a);
        assert_eq!(ab.translate, [1.0, 2.0, 0.5]);
        assert!((ab.rotate_deg[2] - 15.0).abs() < 1e-9 && ab.rotate_deg[0].abs() < 1e-9);
        // Applying a then b equals applying the composition.
        let tri = vec![Shape::Tri(Triangle([[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 6.0]])), Shape::Ball([2.0, 1.0, 4.0], 0.5)];
        let twice = b.apply(a.apply(tri.clone()).unwrap()).unwrap();
        let once = ab.apply(tri).unwrap();
        let pts = |s: &[Shape]| -> Vec<f64> { s.iter().flat_map(|s| match s { Shape::Tri(t) => t.0.concat(), Shape::Ball(c, _) => c.to_vec(), _ => vec![] }).collect() };
        assert!(pts(&twice).iter().zip(pts(&once)).all(|(x, y)| (x - y).abs() < 1e-9));
    }

    /// A rotated box and pinspeck cast the shadows of the solid they stand for: checked against
    /// the unrotated primitive (a quarter turn about z maps the square disc and box onto themselves).
    #[test]
    fn rotated_boxes_and_discs_keep_their_shadows() {
        let wall = Grid::from_spec(&PlaneSpec { width: 8.0, height: 8.0, center: [0.0, 0.0], cells: [64, 64] });
        let shadow = |shapes: &[Shape]| {
            let mut mask = vec![false; wall.len()];
            shapes.iter().for_each(|s| s.cast_shadow([0.3, -0.2], 10.0, &wall, &mut mask));
            mask
        };
        let quarter = Pose { translate: [0.0; 3], rotate_deg: [0.0, 0.0, 90.0] };
        let cube = vec![Shape::Aabb([-1.0, -1.0, 4.0], [1.0, 1.0, 6.0])];
        assert_eq!(shadow(&cube), shadow(&quarter.apply(cube.clone()).unwrap()));
        let disc = vec![Shape::Disc([0.0, 0.0, 5.0], 1.0)];
        let (a, b) = (shadow(&disc), shadow(&quarter.apply(disc.clone()).unwrap()));
        let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        let inside = a.iter().filter(|&&x| x).count();
        assert!(inside > 300 && differ * 100 < inside, "{differ} of {inside} cells differ");
        // A tilt about x shortens a pinspeck's shadow along y by cos(tilt) (seen from straight above).
        let tilted = Pose { translate: [0.0, 0.0, 0.0], rotate_deg: [60.0, 0.0, 0.0] }.apply(disc).unwrap();
        let mut mask = vec![false; wall.len()];
        tilted.iter().for_each(|s| s.cast_shadow([0.0, 0.0], 1e6, &wall, &mut mask));
        let rows = (0..64).filter(|j| (0..64).any(|i| mask[j * 64 + i])).count();
        let cols = (0..64).filter(|i| (0..64).any(|j| mask[j * 64 + i])).count();
        assert!((rows as f64 / cols as f64 - 0.5).abs() < 0.07, "{rows} rows, {cols} cols");
        let screen = vec![Shape::Screen { z: 5.0, holes: vec![], extent: None }];
        assert!(Pose { translate: [0.0; 3], rotate_deg: [1.0, 0.0, 0.0] }.apply(screen).is_err());
    }
}
