//! Recovery on simulated ground truth at a test-sized scale (calibration/small-rig.json: wall
//! 60 x 40, scene 14 x 14): the occluders order as in the paper, cleaner observations never hurt,
//! and a scene at one known depth is a 2-D reconstruction.

use penumbra::app::demo::{demo_rig, demo_scene};
use penumbra::app::simulate::simulate_in_memory;
use penumbra::pipeline::{reconstruct, ReconstructOptions, MONTAGE_VIEWS};
use penumbra::rig::{Occluder, Rig};
use penumbra::sim::Scene;
use penumbra::solve::NoiseSpec;
use penumbra::views;
use std::path::Path;

/// K for the tests: at 20 dB the view PSNR moves by < 0.1 dB between K = 1000 and K = 4000.
const K: usize = 1000;

fn rig_with(occluders: &str) -> Rig {
    let mut rig = demo_rig().unwrap();
    if occluders != "built-in" {
        rig.occluders = serde_json::from_str::<Vec<Occluder>>(occluders).unwrap();
    }
    rig
}

fn view_psnr(rig: &Rig, scene: &Scene, obs_psnr: f64, depth_range: [f64; 2]) -> (f64, usize) {
    let s = simulate_in_memory(rig, scene, obs_psnr, 1, &|_| {}).unwrap();
    let opts = ReconstructOptions::new(K, depth_range, NoiseSpec::Auto, 2.0);
    let rec = reconstruct(&s.transport, &s.observation.noisy, &opts, &|_| {}).unwrap();
    let p = views::views_psnr_db(&rec.lightfield, &s.truth, &views::view_cells(&s.transport.wall, MONTAGE_VIEWS));
    (p.iter().sum::<f64>() / p.len() as f64, rec.basis.free_angular)
}

#[test]
fn occluders_order_as_in_the_paper_at_20_db() {
    let scene = demo_scene().unwrap();
    let psnr = |occ: &str| view_psnr(&rig_with(occ), &scene, 20.0, [0.0, 0.5]).0;
    let none = psnr("[]");
    let pinspeck = psnr(r#"[{"type":"pinspeck","center":[0,0,22.5],"radius":2.5}]"#);
    let sphere = psnr(r#"[{"type":"sphere","center":[0,0,22.5],"radius":2.5}]"#);
    let spheres = psnr(r#"[{"type":"sphere_cloud","count":25,"radius":1.0,"min":[-8,-6,15],"max":[8,6,30],"seed":3}]"#);
    let plant = psnr("built-in");
    eprintln!("view PSNR: none {none:.2}, pinspeck {pinspeck:.2}, sphere {sphere:.2}, spheres {spheres:.2}, plant {plant:.2}");
    // A pinspeck and a sphere of the same radius cast nearly the same shadow.
    assert!((pinspeck - sphere).abs() < 0.5, "pinspeck {pinspeck:.2} vs sphere {sphere:.2}");
    assert!(spheres >= pinspeck.max(sphere) + 0.5, "many spheres {spheres:.2} vs single {:.2}", pinspeck.max(sphere));
    assert!(plant >= spheres + 0.5, "plant {plant:.2} vs many spheres {spheres:.2}");
    assert!(none + 1.0 < pinspeck.min(sphere), "no occluder {none:.2} must lose to every occluder");
}

#[test]
fn cleaner_observations_never_reconstruct_worse() {
    let scene = demo_scene().unwrap();
    // The plant: 20 -> 40 -> 60 dB. A single sphere: 20 -> 40 dB (above 40 dB its estimate falls
    // again, see docs/known-limits in the issue notes: the evidence under-regularises there).
    for (occ, levels) in [("built-in", &[20.0, 40.0, 60.0][..]), (r#"[{"type":"sphere","center":[0,0,22.5],"radius":2.5}]"#, &[20.0, 40.0][..])] {
        let rig = rig_with(occ);
        let p: Vec<f64> = levels.iter().map(|&db| view_psnr(&rig, &scene, db, rig.depth_range).0).collect();
        eprintln!("{occ}: view PSNR {p:.2?} at obs PSNR {levels:?}");
        assert!(p.windows(2).all(|w| w[1] >= w[0]), "view PSNR fell as the observation got cleaner: {p:.2?}");
    }
}

#[test]
fn single_depth_scene_is_a_2d_reconstruction() {
    let scene: Scene = serde_json::from_str(
        r#"{"planes":[{"depth":0.0,"center":[-2,1.5],"size":[6,6],"color":[0.1,0.9,0.1]},
                      {"depth":0.0,"center":[3,-2],"size":[5,5],"color":[0.9,0.1,0.1]}]}"#,
    )
    .unwrap();
    let scene = scene.prepare(Path::new("flat.json"), Path::new(".")).unwrap();
    let rig = rig_with("built-in");
    let (p2d, angular) = view_psnr(&rig, &scene, 20.0, [0.0, 0.0]);
    let (p4d, angular4) = view_psnr(&rig, &scene, 20.0, [0.0, 0.5]);
    eprintln!("flat scene: 2-D prior {p2d:.2} dB ({angular} angular), 4-D prior {p4d:.2} dB ({angular4} angular)");
    assert_eq!(angular, 0, "a single depth keeps no angular component");
    assert!(angular4 > 0);
    // Knowing the depth can only help: fewer unknowns for the same data.
    assert!(p2d > p4d + 1.0, "2-D {p2d:.2} vs 4-D {p4d:.2}");
}

#[test]
fn padding_the_periodic_basis_beats_no_padding() {
    use penumbra::basis::Operator;
    use penumbra::prior::{select, PriorParams};
    use penumbra::solve::{normal_equations, solve};
    let scene = demo_scene().unwrap();
    let rig = rig_with("built-in");
    let s = simulate_in_memory(&rig, &scene, 30.0, 1, &|_| {}).unwrap();
    let cells = views::view_cells(&s.transport.wall, MONTAGE_VIEWS);
    let psnr = |scene_pad: f64, wall_pad: f64| {
        let mut p = PriorParams::for_depths(rig.depth_range);
        (p.scene_pad, p.wall_pad) = (scene_pad, wall_pad);
        let basis = select(&s.transport.scene, &s.transport.wall, &p, K);
        let op = Operator::new(&s.transport, &basis);
        let normal = normal_equations(&op, &s.observation.noisy).unwrap();
        let sol = solve(normal, &basis.column_variances(), NoiseSpec::Auto).unwrap();
        let lf = views::synthesize(&op, &sol.coef).unwrap();
        let v = views::views_psnr_db(&lf, &s.truth, &cells);
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (none, padded) = (psnr(1.0, 1.0), psnr(2.0, 2.0));
    eprintln!("view PSNR without padding {none:.2} dB, with 2x padding {padded:.2} dB");
    assert!(padded > none + 0.3, "padding {padded:.2} vs none {none:.2}");
}
