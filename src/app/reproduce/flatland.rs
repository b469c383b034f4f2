//! Figs. 3/4 of the paper in flatland: the 2-D light field l(x, u) of a textured line at depth a,
//! the same light field multiplied by an occluder's visibility, and their spectra with the
//! dimensionality-gap line f_u = -s f_x, s = a / (1 + a), drawn over them (the prior's wedge for
//! the depth range too). Pictures of what the prior assumes, with the energy on the line measured.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use serde::Serialize;

use crate::error::Result;
use crate::io::output::OutputDir;
use crate::io::picture::Picture;

/// Samples per axis of the flatland light field (x and u).
const N: usize = 128;
/// Samples of the periodic texture.
const TEXTURE_SAMPLES: usize = 4096;

/// The flatland set-up: extents from the rig, the depth of the textured line and the occluder.
#[derive(Debug, Clone, Serialize)]
pub struct FlatlandSetup {
    /// Scene-plane width (x extent), rig units.
    pub scene_width: f64,
    /// Wall width (u extent), rig units.
    pub wall_width: f64,
    /// Wall to scene plane distance D.
    pub distance: f64,
    /// Depth a of the textured line.
    pub depth: f64,
    /// The prior's depth range [a0, a1].
    pub depth_range: [f64; 2],
    /// Occluding segments: (height z, x from, x to).
    pub segments: Vec<[f64; 3]>,
}

/// What the flatland figures measured.
#[derive(Debug, Clone, Serialize)]
pub struct FlatlandResult {
    /// The set-up.
    pub setup: FlatlandSetup,
    /// Slope s = a / (1 + a) of the line.
    pub slope: f64,
    /// Fraction of the light field's spectral energy within 2 bins of f_u = -s f_x, over the
    /// columns k_x where that line and its mirror are more than 4 bins apart (and |k_x| >= 3).
    pub on_line_fraction: f64,
    /// The same fraction on the mirrored line f_u = +s f_x (the sign check: should be small).
    pub mirror_fraction: f64,
    /// Fraction of the light field's energy (|k_x| >= 3) inside the prior's wedge (s in [s0, s1], 2 bins of slack).
    pub wedge_fraction: f64,
    /// Fraction of the occluded light field's energy inside the wedge: the occluder spreads it out.
    pub occluded_wedge_fraction: f64,
    /// Fraction of the (x, u) rays the occluder blocks.
    pub blocked_fraction: f64,
    /// Files written.
    pub files: Vec<String>,
}

/// The default set-up on a rig's extents: a line at a = 0.3 and six occluding segments.
pub fn setup_for(scene_width: f64, wall_width: f64, distance: f64, depth_range: [f64; 2]) -> FlatlandSetup {
    let z = |f: f64| f * distance;
    let segments = vec![[z(0.3), -4.0, -2.5], [z(0.35), 1.0, 2.2], [z(0.45), -0.5, 0.3], [z(0.5), 3.5, 5.0], [z(0.6), -6.5, -5.2], [z(0.65), 5.8, 6.6]];
    FlatlandSetup { scene_width, wall_width, distance, depth: 0.3, depth_range, segments }
}

/// A periodic texture with power ~ 1/|w|^2 (the prior's gamma = 2), zero mean, unit peak.
fn texture(seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = TEXTURE_SAMPLES;
    let mut spec: Vec<Complex64> = (0..n)
        .map(|k| {
            let f = k.min(n - k) as f64;
            let amp = if f == 0.0 { 0.0 } else { 1.0 / f };
            let (re, im): (f64, f64) = (StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng));
            Complex64::new(re, im) * amp
        })
        .collect();
    FftPlanner::new().plan_fft_inverse(n).process(&mut spec);
    let t: Vec<f64> = spec.iter().map(|c| c.re).collect();
    let peak = t.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    t.iter().map(|v| 0.5 + 0.5 * v / peak).collect()
}

/// Cell centre `i` of `n` cells across `width` centred on 0.
fn centre(i: usize, n: usize, width: f64) -> f64 {
    -width / 2.0 + (i as f64 + 0.5) * width / n as f64
}

/// Runs the flatland figures into `out` (fig3-*.png, fig4-*.png).
pub fn run(out: &OutputDir, setup: &FlatlandSetup) -> Result<FlatlandResult> {
    let tex = texture(7);
    let a = setup.depth;
    // The texture spans the part of its line that the rays from the wall through the scene reach.
    let span = 2.0 * ((1.0 + a) * setup.scene_width / 2.0 + a * setup.wall_width / 2.0) * 1.25;
    let sample = |q: f64| {
        let p = ((q / span + 0.5).rem_euclid(1.0)) * TEXTURE_SAMPLES as f64;
        let (i, f) = (p.floor() as usize % TEXTURE_SAMPLES, p - p.floor());
        tex[i] * (1.0 - f) + tex[(i + 1) % TEXTURE_SAMPLES] * f
    };
    let (mut lf, mut vis) = (vec![0.0; N * N], vec![1.0; N * N]);
    for j in 0..N {
        let u = centre(j, N, setup.wall_width);
        for i in 0..N {
            let x = centre(i, N, setup.scene_width);
            lf[j * N + i] = sample((1.0 + a) * x - a * u);
            // The ray from (x, D) to (u, 0) crosses height z at u + (x - u) z / D.
            let blocked = setup.segments.iter().any(|&[z, lo, hi]| (lo..=hi).contains(&(u + (x - u) * z / setup.distance)));
            if blocked {
                vis[j * N + i] = 0.0;
            }
        }
    }
    let occluded: Vec<f64> = lf.iter().zip(&vis).map(|(l, v)| l * v).collect();
    let (dx, du) = (setup.scene_width / N as f64, setup.wall_width / N as f64);
    // Bin ratio: f_u = -s f_x  <=>  k_u = -s k_x (N du) / (N dx).
    let ratio = du / dx;
    let s = a / (1.0 + a);
    let [a0, a1] = setup.depth_range;
    let (s0, s1) = (a0 / (1.0 + a0), a1 / (1.0 + a1));
    let spec = power_spectrum(&lf);
    let spec_occ = power_spectrum(&occluded);
    // The sign check counts only the columns where the line and its mirror are > 4 bins apart.
    let sign_kx = (2.0 / (s * ratio)).max(3.0);
    let measure = |p: &[f64], min_kx: f64, test: &dyn Fn(f64, f64) -> bool| {
        let (mut hit, mut total) = (0.0, 0.0);
        for (idx, &e) in p.iter().enumerate() {
            let (kx, ku) = ((idx % N) as f64 - (N / 2) as f64, (idx / N) as f64 - (N / 2) as f64);
            if kx.abs() < min_kx {
                continue;
            }
            total += e;
            if test(kx, ku) {
                hit += e;
            }
        }
        hit / total.max(1e-300)
    };
    let on_line = measure(&spec, sign_kx, &|kx, ku| (ku + s * kx * ratio).abs() <= 2.0);
    let mirror = measure(&spec, sign_kx, &|kx, ku| (ku - s * kx * ratio).abs() <= 2.0);
    let in_wedge = |kx: f64, ku: f64| {
        let (lo, hi) = ((-s1 * kx * ratio).min(-s0 * kx * ratio), (-s1 * kx * ratio).max(-s0 * kx * ratio));
        ku >= lo - 2.0 && ku <= hi + 2.0
    };
    let wedge = measure(&spec, 3.0, &in_wedge);
    let wedge_occ = measure(&spec_occ, 3.0, &in_wedge);
    let zoom = [3, 3];
    let grey = |v: &[f64]| Picture { width: N, height: N, rgb: v.iter().map(|&x| [x; 3]).collect() };
    let mut files = Vec::new();
    let mut save = |name: &str, p: &Picture| -> Result<()> {
        p.save_png(&out.file(name), 1.0, zoom)?;
        files.push(name.to_string());
        Ok(())
    };
    save("fig3-lightfield.png", &grey(&lf))?;
    save("fig3-visibility.png", &grey(&vis))?;
    save("fig3-occluded.png", &grey(&occluded))?;
    let lines = |p: &mut Picture| {
        overlay_line(p, s0 * ratio, [0.2, 0.5, 1.0]);
        overlay_line(p, s1 * ratio, [0.2, 0.5, 1.0]);
        overlay_line(p, s * ratio, [1.0, 0.15, 0.1]);
    };
    let mut p = spectrum_picture(&spec);
    lines(&mut p);
    save("fig4-spectrum.png", &p)?;
    let mut p = spectrum_picture(&spec_occ);
    lines(&mut p);
    save("fig4-occluded-spectrum.png", &p)?;
    let blocked = vis.iter().filter(|&&v| v == 0.0).count() as f64 / vis.len() as f64;
    Ok(FlatlandResult { setup: setup.clone(), slope: s, on_line_fraction: on_line, mirror_fraction: mirror, wedge_fraction: wedge, occluded_wedge_fraction: wedge_occ, blocked_fraction: blocked, files })
}

/// |DFT|^2 of a Hann-windowed N x N array (mean removed), centred: index (ku + N/2) * N + kx + N/2.
/// The DFT is rustfft's forward transform, e^{-2 pi i k n / N}, the convention of the prior.
fn power_spectrum(v: &[f64]) -> Vec<f64> {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let hann = |i: usize| 0.5 - 0.5 * (std::f64::consts::TAU * (i as f64 + 0.5) / N as f64).cos();
    let mut buf: Vec<Complex64> = v.iter().enumerate().map(|(k, &x)| Complex64::new((x - mean) * hann(k % N) * hann(k / N), 0.0)).collect();
    let fft = FftPlanner::new().plan_fft_forward(N);
    for row in buf.chunks_mut(N) {
        fft.process(row);
    }
    for i in 0..N {
        let mut col: Vec<Complex64> = (0..N).map(|j| buf[j * N + i]).collect();
        fft.process(&mut col);
        for (j, c) in col.into_iter().enumerate() {
            buf[j * N + i] = c;
        }
    }
    let shift = |k: usize| (k + N / 2) % N;
    let mut out = vec![0.0; N * N];
    for j in 0..N {
        for i in 0..N {
            out[shift(j) * N + shift(i)] = buf[j * N + i].norm_sqr();
        }
    }
    out
}

/// Log-power picture of a centred spectrum: f_x across, f_u up, the top 6 decades in grey.
fn spectrum_picture(p: &[f64]) -> Picture {
    let max = p.iter().fold(0.0f64, |m, &v| m.max(v)).max(1e-300);
    let rgb = p.iter().map(|&v| [((v / max).max(1e-6).log10() / 6.0 + 1.0).clamp(0.0, 1.0); 3]).collect();
    Picture { width: N, height: N, rgb }
}

/// Draws k_u = -slope k_x (bins, centred) over a spectrum picture in `colour`, as dots every
/// other column so the spectrum under it stays visible.
fn overlay_line(p: &mut Picture, slope: f64, colour: [f64; 3]) {
    let c = (N / 2) as f64;
    for i in (0..N).step_by(2) {
        let ku = -slope * (i as f64 - c);
        let j = (ku + c).round();
        if j >= 0.0 && j < N as f64 {
            p.rgb[j as usize * N + i] = colour;
        }
    }
}
