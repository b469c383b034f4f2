//! `penumbra reproduce --scale small` end to end: the report names every figure, every figure
//! decodes, and the numbers order as the paper's do (orderings measured to hold with margin:
//! pinspeck and sphere within 0.5 dB of each other, many spheres > one sphere by > 1 dB, plants >
//! one pinspeck by > 2 dB, measured 1.6 and 2.75 dB; no occluder far below all).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn run_reproduce(out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra")).args(["reproduce", "--scale", "small", "--out"]).arg(out).output().expect("the binary runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("penumbra-reproduce-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn psnr(fig5: &[Value], panel: &str) -> f64 {
    let row = fig5.iter().find(|r| r["panel"] == panel).unwrap_or_else(|| panic!("panel {panel} missing"));
    row["recovered"]["montage_psnr_db"].as_f64().unwrap()
}

#[test]
fn reproduce_small_writes_every_figure_and_the_paper_orderings_hold() {
    let out = temp("small");
    let t0 = std::time::Instant::now();
    let o = run_reproduce(&out);
    let secs = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "reproduce failed: {}", String::from_utf8_lossy(&o.stderr));
    eprintln!("reproduce --scale small took {secs:.1} s");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for heading in ["## Figs. 3/4", "## Fig. 5", "## Fig. 6", "## Error bars", "## Fig. 7", "## Run time"] {
        assert!(report.contains(heading), "report.md lacks {heading:?}");
    }
    // Every picture the report links exists and decodes, and every figure is linked.
    let linked: Vec<&str> = report.split("](").skip(1).filter_map(|s| s.split(')').next()).collect();
    for fig in ["fig3-lightfield.png", "fig3-visibility.png", "fig3-occluded.png", "fig4-spectrum.png", "fig4-occluded-spectrum.png", "fig5.png", "fig6.png", "fig7.png"] {
        assert!(linked.contains(&fig), "report.md does not link {fig}");
    }
    for file in &linked {
        let img = image::open(out.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(img.width() >= 100 && img.height() >= 100, "{file} is {}x{}", img.width(), img.height());
    }
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("reproduce.json")).unwrap()).unwrap();
    // Figs. 3/4: the textured line's energy lies on f_u = -s f_x, not on the mirrored line, and the
    // occluder spreads it out of the prior's wedge.
    let flat = &summary["flatland"];
    let (on, mirror) = (flat["on_line_fraction"].as_f64().unwrap(), flat["mirror_fraction"].as_f64().unwrap());
    assert!(on > 0.8 && on > 10.0 * mirror, "on the line {on:.3}, mirrored {mirror:.3}");
    let (wedge, occluded) = (flat["wedge_fraction"].as_f64().unwrap(), flat["occluded_wedge_fraction"].as_f64().unwrap());
    assert!(occluded < 0.5 * wedge, "occluded wedge energy {occluded:.3} vs {wedge:.3}");
    // Fig. 5 orderings.
    let fig5 = summary["fig5"].as_array().unwrap();
    assert_eq!(fig5.len(), 6, "panels a-f");
    for r in fig5 {
        // Every reconstruction with an occluder reports the posterior's own prediction of its
        // view PSNR; without one (panel a: the mean alone) it is withheld.
        let predicted = &r["recovered"]["predicted_psnr_db"];
        if r["panel"] == "a" {
            assert!(predicted.is_null(), "{}", r["recovered"]);
        } else {
            assert!(predicted.as_f64().is_some_and(f64::is_finite), "{}", r["recovered"]);
        }
        let p = r["recovered"]["slice_psnr_db"].as_array().unwrap();
        assert!(p.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)), "slice PSNRs {p:?}");
        assert!(report.contains(r["label"].as_str().unwrap()), "report.md lacks {}", r["label"]);
    }
    let (none, pinspeck, sphere, spheres, plants) = (psnr(fig5, "a"), psnr(fig5, "b"), psnr(fig5, "c"), psnr(fig5, "e"), psnr(fig5, "f"));
    eprintln!("Fig. 5 montage PSNR: none {none:.2}, pinspeck {pinspeck:.2}, sphere {sphere:.2}, spheres {spheres:.2}, plants {plants:.2}");
    assert!((pinspeck - sphere).abs() < 0.5, "pinspeck {pinspeck:.2} vs sphere {sphere:.2}");
    assert!(none + 3.0 < pinspeck.min(sphere), "no occluder {none:.2}");
    assert!(spheres > sphere + 1.0, "many spheres {spheres:.2} vs one sphere {sphere:.2}");
    assert!(plants > pinspeck + 2.0, "plants {plants:.2} vs one pinspeck {pinspeck:.2}");
    assert!(plants > spheres, "plants {plants:.2} vs many spheres {spheres:.2}");
    // Fig. 6: non-decreasing from 0 to 30 dB (0.3 dB of slack) for both occluders.
    let fig6 = summary["fig6"].as_array().unwrap();
    assert_eq!(fig6.len(), 2);
    for c in fig6 {
        let pts: Vec<(f64, f64)> = c["points"].as_array().unwrap().iter().map(|p| (p["obs_psnr_db"].as_f64().unwrap(), p["psnr_db"].as_f64().unwrap())).collect();
        let upto30: Vec<f64> = pts.iter().filter(|p| p.0 <= 30.0).map(|p| p.1).collect();
        assert_eq!(upto30.len(), 4, "{pts:?}");
        assert!(upto30.windows(2).all(|w| w[1] >= w[0] - 0.3), "{}: {pts:?}", c["label"]);
        assert!(upto30[3] > upto30[0] + 3.0, "{}: 30 dB must beat 0 dB clearly: {pts:?}", c["label"]);
    }
    // Fig. 7: a textured multi-plane scene is recovered well above the no-occluder level.
    let fig7 = summary["fig7"]["recovered"]["montage_psnr_db"].as_f64().unwrap();
    assert!(fig7 > none + 3.0 && fig7.is_finite(), "Fig. 7 {fig7:.2}");
    // Every figure stays within 0.2 dB of (or above) the recorded one (fixtures/reproduce-small.json).
    let floor: Value = serde_json::from_str(&std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/reproduce-small.json")).unwrap()).unwrap();
    let mut below = Vec::new();
    let mut check = |what: String, got: f64, recorded: f64| {
        if !(got >= recorded - 0.2) {
            below.push(format!("{what}: {got:.2} dB, recorded {recorded:.2}"));
        }
    };
    for r in fig5 {
        let label = r["label"].as_str().unwrap();
        check(format!("Fig. 5 {label}"), r["recovered"]["montage_psnr_db"].as_f64().unwrap(), floor["fig5"][label].as_f64().unwrap_or_else(|| panic!("no recorded Fig. 5 {label}")));
    }
    for c in fig6 {
        let label = c["label"].as_str().unwrap();
        let recorded = floor["fig6"][label].as_array().unwrap_or_else(|| panic!("no recorded Fig. 6 {label}"));
        let points = c["points"].as_array().unwrap();
        assert_eq!(points.len(), recorded.len(), "Fig. 6 {label}: points");
        for (p, r) in points.iter().zip(recorded) {
            assert_eq!(p["obs_psnr_db"].as_f64(), r[0].as_f64(), "Fig. 6 {label}: observation PSNRs");
            check(format!("Fig. 6 {label} at {} dB", r[0]), p["psnr_db"].as_f64().unwrap(), r[1].as_f64().unwrap());
        }
    }
    // Fig. 7's textures are the shared photos where they are found, procedural ones otherwise.
    let textures = if summary["fig7"]["source"]["photos"].is_null() { "procedural" } else { "photos" };
    check(format!("Fig. 7 ({textures})"), fig7, floor["fig7"][textures].as_f64().unwrap_or_else(|| panic!("no recorded Fig. 7 for {textures}")));
    assert!(below.is_empty(), "figures more than 0.2 dB below fixtures/reproduce-small.json: {below:?}");
    // The scene that reproduce writes is an ordinary scene file: `simulate` takes it.
    let rig = Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/small-rig.json");
    let sim = out.with_extension("sim");
    let _ = std::fs::remove_dir_all(&sim);
    let s = Command::new(env!("CARGO_BIN_EXE_penumbra")).arg("simulate").arg("--rig").arg(&rig).arg("--scene").arg(out.join("fig7.scene.json")).arg("--out").arg(&sim).output().unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    assert!(sim.join("lightfield.npy").is_file());
    std::fs::remove_dir_all(&sim).unwrap();
    // The output is not replaced without --force.
    let again = run_reproduce(&out);
    assert!(!again.status.success(), "an existing report must not be overwritten without --force");
    std::fs::remove_dir_all(&out).unwrap();
}
