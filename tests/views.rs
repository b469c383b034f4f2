//! Light fields streamed to disk: `simulate` and `reconstruct` write `lightfield.npy` a block of
//! wall rows at a time, or only the `--views` chosen (`views.npy`) or none; the chosen views are
//! those of the whole light field, the report says which were written, and a bad `--views` is
//! refused in one line.

use std::path::Path;

mod common;
use common::{assert_clean_error, bin, run, run_ok, tmp, TINY_RIG};

/// The view of wall cell (u, v) from a (Nv, Nu, My, Mx, C) array (tiny rig: Nu 30, M 64, C 3).
fn view_of(lf: &penumbra::io::npy::Array, u: usize, v: usize) -> Vec<f64> {
    let (nu, len) = (lf.shape[1], lf.shape[2] * lf.shape[3] * lf.shape[4]);
    let n = v * nu + u;
    lf.data[n * len..(n + 1) * len].to_vec()
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn chosen_views_are_the_whole_light_fields_views() {
    let dir = tmp("chosen");
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    let simulate = |out: &str, views: &str| {
        let o = dir.join(out);
        run_ok(bin().args(["simulate", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--obs-psnr", "30", "--views", views, "--out"]).arg(&o));
        o
    };
    let all = simulate("sim-all", "all");
    let some = simulate("sim-some", "29,19;0,0;12,7");
    let none = simulate("sim-none", "none");
    let lf = penumbra::io::npy::read(&all.join("lightfield.npy")).unwrap();
    assert_eq!(lf.shape, vec![20, 30, 8, 8, 3]);
    let chosen = penumbra::io::npy::read(&some.join("views.npy")).unwrap();
    assert_eq!(chosen.shape, vec![3, 8, 8, 3]);
    for (k, (u, v)) in [(29, 19), (0, 0), (12, 7)].into_iter().enumerate() {
        assert_eq!(chosen.data[k * 192..(k + 1) * 192], view_of(&lf, u, v)[..], "view {k} ({u}, {v})");
    }
    assert!(!some.join("lightfield.npy").exists() && !none.join("lightfield.npy").exists() && !none.join("views.npy").exists());
    // The observation does not depend on what was written.
    for d in [&some, &none] {
        assert_eq!(std::fs::read(d.join("observation.npy")).unwrap(), std::fs::read(all.join("observation.npy")).unwrap());
        for pic in ["views.png", "center-view.png", "epi.png", "parallax.gif"] {
            assert_eq!(std::fs::read(d.join(pic)).unwrap(), std::fs::read(all.join(pic)).unwrap(), "{pic}");
        }
    }
    assert_eq!(report(&some)["views_written"], "29,19;0,0;12,7");

    // reconstruct: the chosen views are the whole reconstruction's; the ground truth read view
    // by view gives the PSNR read whole would.
    let obs = all.join("observation.npy");
    let recon = |out: &str, views: &str| {
        let o = dir.join(out);
        run_ok(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).arg("--ground-truth").arg(all.join("lightfield.npy")).args(["--components", "300", "--no-error-bars", "--views", views, "--out"]).arg(&o));
        o
    };
    let r_all = recon("rec-all", "all");
    let r_some = recon("rec-some", "3,4;15,10");
    let r_none = recon("rec-none", "none");
    let est = penumbra::io::npy::read(&r_all.join("lightfield.npy")).unwrap();
    let chosen = penumbra::io::npy::read(&r_some.join("views.npy")).unwrap();
    assert_eq!(chosen.shape, vec![2, 8, 8, 3]);
    assert_eq!(chosen.data[..192], view_of(&est, 3, 4)[..]);
    assert_eq!(chosen.data[192..], view_of(&est, 15, 10)[..]);
    assert!(!r_none.join("lightfield.npy").exists() && r_none.join("center-view.png").exists());
    let psnr = |d: &Path| report(d)["psnr_db"].as_f64().unwrap();
    assert_eq!(psnr(&r_all), psnr(&r_none));
    // Against the truth's own montage views read whole (the library's reader).
    let truth = penumbra::app::arrays::read_lightfield(&all.join("lightfield.npy"), &grid(30, 20, 36.0, 24.0), &grid(8, 8, 14.0, 14.0)).unwrap();
    let views = penumbra::views::ReferenceViews::montage_of(&truth);
    let (_, streamed) = penumbra::app::arrays::read_lightfield_views(&all.join("lightfield.npy"), &grid(30, 20, 36.0, 24.0), &grid(8, 8, 14.0, 14.0), &views.cells, false).unwrap();
    assert_eq!(streamed.views, views.views);
    assert_eq!(report(&r_none)["views_written"], "none");

    // A bad --views is refused in one line naming the option, before anything is written.
    for (views, needle) in [("30,0", "outside the rig's wall of 30 columns x 20 rows"), ("3", "is not a wall cell U,V"), ("a,1", "'a' is not a wall cell column")] {
        let out = dir.join("bad");
        let o = run(bin().args(["reconstruct", "--rig"]).arg(&rig).arg("--observation").arg(&obs).args(["--components", "300", "--views", views, "--out"]).arg(&out));
        assert_clean_error(&o, &["--views", needle]);
        assert!(!out.exists(), "{views}");
    }
}

fn grid(nx: usize, ny: usize, w: f64, h: f64) -> penumbra::rig::Grid {
    penumbra::rig::Grid::from_spec(&penumbra::rig::PlaneSpec { width: w, height: h, center: [0.0, 0.0], cells: [nx, ny] })
}
