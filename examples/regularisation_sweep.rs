//! View PSNR against the regularisation level lambda on the built-in rig and scene, beside the
//! marginal-likelihood and GCV scores, to study how well `--noise auto` chooses.
//!
//! `cargo run --release --example regularisation_sweep -- OBS_PSNR_DB OCCLUDERS_JSON|plant`
//! (env GAMMA sets the prior's texture exponent).

use penumbra::app::demo::{demo_rig, demo_scene};
use penumbra::app::simulate::simulate_in_memory;
use penumbra::basis::Operator;
use penumbra::pipeline::{reconstruct, ReconstructOptions, MONTAGE_VIEWS};
use penumbra::prior::{select, PriorParams};
use penumbra::solve::{normal_equations, scan, NoiseSpec};
use penumbra::views;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let psnr: f64 = args[1].parse().unwrap();
    let occ = &args[2];
    let scene = demo_scene().unwrap();
    let mut rig = demo_rig().unwrap();
    if occ != "plant" { rig.occluders = serde_json::from_str(occ).unwrap(); }
    let s = simulate_in_memory(&rig, &scene, psnr, 1, &|_| {}).unwrap();
    let cells = views::view_cells(&s.transport.wall, MONTAGE_VIEWS);
    let gamma: f64 = std::env::var("GAMMA").map(|g| g.parse().unwrap()).unwrap_or(2.0);
    let mut pp = PriorParams::for_depths(rig.depth_range); pp.gamma = gamma;
    let basis = select(&s.transport.scene, &s.transport.wall, &pp, 1000);
    let op = Operator::new(&s.transport, &basis);
    let normal = normal_equations(&op, &s.observation.noisy).unwrap();
    let lams: Vec<f64> = (-16..=2).map(|e| 10f64.powf(e as f64 / 2.0)).collect();
    let sc = scan(normal, &basis.column_variances(), &lams).unwrap();
    for (l, ml, gcv) in sc {
        let opts = ReconstructOptions::new(1000, rig.depth_range, NoiseSpec::Lambda(l), gamma);
        let rec = reconstruct(&s.transport, &s.observation.noisy, &opts, &|_| {}).unwrap();
        let p = views::views_psnr_db(&rec.lightfield, &s.truth, &cells);
        println!("lam {l:.2e} ml {ml:.1} gcv {gcv:.4e} psnr {:.2}", p.iter().sum::<f64>() / p.len() as f64);
    }
}
