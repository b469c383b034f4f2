//! The sign of the dimensionality-gap manifold, pinned: a textured plane at depth a, rendered by
//! the simulator, puts its spectral energy on f_u = -(a / (1 + a)) f_x, the line the prior keeps.

use penumbra::prior::{select, PriorParams};
use penumbra::rig::{Grid, PlaneSpec};
use penumbra::sim::{render, Scene};
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use std::path::Path;

/// A deterministic white-noise texture (broadband), written as PNG.
fn noise_texture(dir: &Path) -> std::path::PathBuf {
    let mut state = 12345u64;
    let img = image::RgbImage::from_fn(256, 256, |_, _| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let v = (state >> 56) as u8;
        image::Rgb([v, v, v])
    });
    let p = dir.join("noise.png");
    img.save(&p).unwrap();
    p
}

/// Energy of the flatland slice (middle scene row, middle wall row) near f_u = -s f_x and near
/// the mirrored line f_u = +s f_x, for |k_x| >= 3.
fn energy_on_lines(a: f64) -> (f64, f64, f64) {
    let dir = std::env::temp_dir().join(format!("penumbra-manifold-{}-{a}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tex = noise_texture(&dir);
    let json = format!(r#"{{"planes":[{{"depth":{a},"center":[0,0],"size":[40,40],"texture":"{}"}}]}}"#, tex.display());
    let scene: Scene = serde_json::from_str(&json).unwrap();
    let scene = scene.prepare(Path::new("noise.json"), &dir).unwrap();
    let (mx, nu) = (32usize, 64usize);
    let sg = Grid::from_spec(&PlaneSpec { width: 14.0, height: 14.0 / 32.0 * 3.0, center: [0.0, 0.0], cells: [mx, 3] });
    let wg = Grid::from_spec(&PlaneSpec { width: 36.0, height: 36.0 / 64.0 * 3.0, center: [0.0, 0.0], cells: [nu, 3] });
    let lf = render(&scene, &wg, &sg, 4);
    let hann = |i: usize, n: usize| 0.5 - 0.5 * (std::f64::consts::TAU * (i as f64 + 0.5) / n as f64).cos();
    // slice l(x_i, u_j) at scene row 1, wall row 1, windowed.
    let mut buf: Vec<Complex64> = (0..nu)
        .flat_map(|j| (0..mx).map(move |i| (i, j)))
        .map(|(i, j)| Complex64::new(lf.view(0, nu + j)[mx + i] * hann(i, mx) * hann(j, nu), 0.0))
        .collect();
    let mut planner = FftPlanner::new();
    let (fx, fu) = (planner.plan_fft_forward(mx), planner.plan_fft_forward(nu));
    for row in buf.chunks_mut(mx) {
        fx.process(row);
    }
    for i in 0..mx {
        let mut col: Vec<Complex64> = (0..nu).map(|j| buf[j * mx + i]).collect();
        fu.process(&mut col);
        for j in 0..nu {
            buf[j * mx + i] = col[j];
        }
    }
    let s = a / (1.0 + a);
    let signed = |k: usize, n: usize| if k >= n / 2 { k as f64 - n as f64 } else { k as f64 };
    let (mut on, mut mirror, mut total) = (0.0, 0.0, 0.0);
    for j in 0..nu {
        for i in 0..mx {
            let (kx, ku) = (signed(i, mx), signed(j, nu));
            if kx.abs() < 3.0 {
                continue;
            }
            let e = buf[j * mx + i].norm_sqr();
            // bins: f_x = kx / (Mx dx), f_u = ku / (Nu du); predicted ku = -s f_x Nu du.
            let pred = -s * kx / (mx as f64 * sg.dx) * (nu as f64 * wg.dx);
            total += e;
            if (ku - pred).abs() <= 2.0 {
                on += e;
            }
            if (ku + pred).abs() <= 2.0 {
                mirror += e;
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    (on, mirror, total)
}

#[test]
fn simulated_plane_energy_lies_on_the_negative_slope_line() {
    for a in [0.3, 0.5] {
        let (on, mirror, total) = energy_on_lines(a);
        eprintln!("a = {a}: {:.3} of the energy on f_u = -s f_x, {:.3} on the mirror line", on / total, mirror / total);
        assert!(on / total > 0.7, "a = {a}: only {:.3} of the energy on the manifold", on / total);
        assert!(on > 20.0 * mirror, "a = {a}: mirror line holds {:.3}", mirror / total);
    }
}

#[test]
fn prior_keeps_the_same_line() {
    let sg = Grid::from_spec(&PlaneSpec { width: 14.0, height: 14.0, center: [0.0, 0.0], cells: [14, 14] });
    let wg = Grid::from_spec(&PlaneSpec { width: 36.0, height: 24.0, center: [0.0, 0.0], cells: [60, 40] });
    let b = select(&sg, &wg, &PriorParams::for_depths([0.2, 0.5]), 2000);
    let mut checked = 0;
    for f in &b.freqs {
        let (fx, fy) = (f.kx as f64 / (28.0 * sg.dx), f.ky as f64 / (28.0 * sg.dy));
        // One angular bin of slack for the kernel around the segment s in [1/6, 1/3].
        let (bu, bv) = (1.0 / (120.0 * wg.dx), 1.0 / (80.0 * wg.dy));
        assert!(f.fu * fx <= bu * fx.abs() + 1e-12 && f.fv * fy <= bv * fy.abs() + 1e-12, "{f:?} is on the mirrored side");
        if fx.abs() > 0.0 && f.fu != 0.0 {
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}
