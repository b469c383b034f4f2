//! A measurement shipped the way a peer's published dataset ships one (Saunders et al., Nature
//! 2019, "Computational periscopy"): a MATLAB v7.3 file holding the camera's raw RGGB mosaic of
//! the wall (`image`, uint16 counts over a black level, 16 sensor cells per wall cell and axis:
//! their 2016-pixel frame binned 2 x 2 into colour and 8 x 8 down to 126 x 126), the displayed
//! picture (`ground_truth`, 0-255) and the exposure, on the rig of `calibration/periscopy-rig.json`
//! (their test position D11). Here the photo is simulated on that rig, so the run checks the whole
//! path from such a file to the score: `--variable`, `--cfa`, `--bin`, `--orientation image`,
//! `score --truth-variable`.

mod common;
use common::{bin, run_ok, tmp};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The displayed picture: a face under a cap, 36 x 29 (the LCD's blocks).
fn picture(path: &Path) -> image::RgbImage {
    let img = image::RgbImage::from_fn(36, 29, |x, y| {
        let (fx, fy) = (x as f64 - 17.5, y as f64 - 18.0);
        let eye = (12..=14).contains(&x) && (14..=16).contains(&y) || (21..=23).contains(&x) && (14..=16).contains(&y);
        let mouth = (13..=22).contains(&x) && (21..=23).contains(&y);
        if (16..=19).contains(&x) && (3..=7).contains(&y) {
            image::Rgb([30, 60, 230])
        } else if (4..=31).contains(&x) && (2..=8).contains(&y) {
            image::Rgb([220, 30, 30])
        } else if eye {
            image::Rgb([20, 20, 20])
        } else if mouth {
            image::Rgb([240, 240, 240])
        } else if fx * fx / 100.0 + fy * fy / 81.0 <= 1.0 {
            image::Rgb([240, 220, 40])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    img.save(path).unwrap();
    img
}

fn score(scene: &Path, truth: &Path, variable: Option<&str>) -> (f64, f64) {
    let mut cmd = bin();
    cmd.args(["score", "--scene"]).arg(scene).arg("--truth").arg(truth);
    if let Some(v) = variable {
        cmd.args(["--truth-variable", v]);
    }
    let s: Value = serde_json::from_slice(&run_ok(&mut cmd).stdout).unwrap();
    (s["correlation"].as_f64().unwrap(), s["psnr_affine_db"].as_f64().unwrap())
}

#[test]
fn a_raw_mosaic_in_a_matlab_v73_file_reconstructs_like_the_binned_photo() {
    let dir = tmp("periscopy");
    let rig = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calibration/periscopy-rig.json");
    let truth = picture(&dir.join("face.png"));
    let scene = dir.join("face.scene.json");
    std::fs::write(&scene, r#"{"name": "face", "background": [0, 0, 0], "planes": [{"depth": 0.0, "center": [0.22819, 0.29161], "size": [0.40163, 0.30580], "texture": "face.png"}]}"#).unwrap();
    let sim = dir.join("sim");
    run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--seed", "3", "--views", "none", "--out"]).arg(&sim));
    let obs = penumbra::io::npy::read(&sim.join("observation.npy")).unwrap();
    let (ny, nx) = (obs.shape[0], obs.shape[1]);
    let peak = obs.data.iter().fold(0.0f64, |m, v| m.max(*v));

    // The camera's frame: row 0 at the top, 16 x 16 sensor cells per wall cell (2 x 2 RGGB
    // quads, 8 x 8 of them), counts = 4000 x the radiance / its peak + a black level of 512.
    let (h, w) = (16 * ny, 16 * nx);
    let counts: Vec<u16> = (0..h * w)
        .map(|k| {
            let (r, c) = (k / w, k % w);
            let (row, col) = (ny - 1 - r / 16, c / 16);
            let channel = match (r % 2, c % 2) {
                (0, 0) => 0,
                (1, 1) => 2,
                _ => 1,
            };
            (512.0 + 4000.0 * obs.data[(row * nx + col) * 3 + channel] / peak).round() as u16
        })
        .collect();
    // MATLAB's column-major order of the (h, w) frame and of the (29, 36, 3) picture.
    let image_cm: Vec<u16> = (0..w).flat_map(|c| (0..h).map(move |r| (r, c))).map(|(r, c)| counts[r * w + c]).collect();
    let (tw, th) = (truth.width() as usize, truth.height() as usize);
    let truth_cm: Vec<f64> = (0..3).flat_map(|ch| (0..tw).flat_map(move |x| (0..th).map(move |y| (x, y, ch)))).map(|(x, y, ch)| truth.get_pixel(x as u32, y as u32).0[ch] as f64).collect();
    let mut options = hdf5_pure::mat::Options::default();
    options.compression = hdf5_pure::mat::Compression::Deflate { level: 3, shuffle: true };
    options.libver = hdf5_pure::LibVer::V110;
    let mut builder = hdf5_pure::mat::MatBuilder::new(options);
    builder.write_u16("image", &[h, w], &image_cm).unwrap();
    builder.write_f64("ground_truth", &[th, tw, 3], &truth_cm).unwrap();
    builder.write_scalar_f64("shutter_speed", 0.25).unwrap();
    builder.write_scalar_f64("iterations", 20.0).unwrap();
    let data = dir.join("image_test_face20.mat");
    std::fs::write(&data, builder.finish().unwrap()).unwrap();

    let rec = dir.join("rec");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&data).args(["--variable", "image", "--cfa", "rggb", "--bin", "8", "--orientation", "image", "--no-error-bars", "--out"]).arg(&rec));
    let report: Value = serde_json::from_str(&std::fs::read_to_string(rec.join("report.json")).unwrap()).unwrap();
    assert!(!report["warnings"].to_string().contains("--orientation"), "{}", report["warnings"]);
    let (r, psnr) = score(&rec.join("scene.npy"), &data, Some("ground_truth"));
    // The same photo given already binned, in the rig's orientation.
    let direct = dir.join("direct");
    run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(sim.join("observation.npy")).args(["--no-error-bars", "--out"]).arg(&direct));
    let (r0, psnr0) = score(&direct.join("scene.npy"), &dir.join("face.png"), None);
    eprintln!("periscopy format: r {r:.3}, {psnr:.2} dB; the binned photo itself r {r0:.3}, {psnr0:.2} dB");
    assert!(r >= 0.8 && psnr >= 13.0, "r {r}, {psnr} dB");
    assert!((r - r0).abs() <= 0.02 && (psnr - psnr0).abs() <= 0.3, "mosaic r {r} / {psnr} dB against {r0} / {psnr0} dB");
    std::fs::remove_dir_all(&dir).ok();
}
