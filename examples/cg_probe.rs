//! Probe: iterative vs dense solve on one simulated problem (timings, iterations, view PSNR).
//! `cargo run --release --example cg_probe -- RIG.json K DENSE(0|1) [LAMBDA_RELATIVE]`
use std::time::Instant;
use penumbra::app::demo::demo_scene;
use penumbra::app::simulate::simulate_in_memory;
use penumbra::basis::{explicit::ExplicitB, Operator};
use penumbra::pipeline::MONTAGE_VIEWS;
use penumbra::prior::{select, PriorParams};
use penumbra::solve::{cg::CgOptions, iterative::Prepared, normal_equations, solve, NoiseSpec};
use penumbra::views;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rig = penumbra::rig::Rig::load(std::path::Path::new(&args[1])).unwrap();
    let k: usize = args[2].parse().unwrap();
    let dense = args[3] == "1";
    let scene = demo_scene().unwrap();
    let s = simulate_in_memory(&rig, &scene, 20.0, 1, &|_| {}).unwrap();
    let cells = views::view_cells(&s.transport.wall, MONTAGE_VIEWS);
    let basis = select(&s.transport.scene, &s.transport.wall, &PriorParams::for_depths(rig.depth_range), k);
    let op = Operator::new(&s.transport, &basis);
    let var = basis.column_variances();
    let psnr = |coef: &[Vec<f64>]| { let lf = views::synthesize(&op, coef); let p = views::views_psnr_db(&lf, &s.truth, &cells); p.iter().sum::<f64>() / p.len() as f64 };
    let mut dense_lambda: Option<f64> = args.get(4).map(|a| a.parse().unwrap());
    if dense {
        let t = Instant::now();
        let normal = normal_equations(&op, &s.observation.noisy).unwrap();
        let tb = t.elapsed().as_secs_f64();
        let sol = solve(normal, &var, NoiseSpec::Auto).unwrap();
        println!("dense: btb {tb:.2} s, total {:.2} s, lambda_abs {:.3e}, psnr {:.3}", t.elapsed().as_secs_f64(), sol.lambda_absolute, psnr(&sol.coef));
        dense_lambda = Some(sol.lambda_relative);
    }
    let t = Instant::now();
    let b = ExplicitB::build(&op);
    println!("explicit B: {:.2} s ({} x {})", t.elapsed().as_secs_f64(), b.rows(), b.cols());
    let prepared = Prepared::new(&b, &var, CgOptions::default().leading);
    let tols: Vec<f64> = std::env::var("TOLS").map(|t| t.split(',').map(|v| v.parse().unwrap()).collect()).unwrap_or(vec![1e-2, 3e-3, 1e-3, 3e-4, 1e-4]);
    for tol in tols {
        let t = Instant::now();
        let (sol, _) = prepared.solve(&s.observation.noisy, NoiseSpec::Auto, CgOptions { tolerance: tol, max_iterations: 2000, ..CgOptions::default() }).unwrap();
        let it = sol.iterative.as_ref().unwrap().iterations;
        println!("cg tol {tol:.0e} leading-lambda {:.3e}: {:.2} s, {it} it, psnr {:.3}", sol.lambda_absolute, t.elapsed().as_secs_f64(), psnr(&sol.coef));
        if let Some(l) = dense_lambda {
            let t = Instant::now();
            let (sol, _) = prepared.solve(&s.observation.noisy, NoiseSpec::Lambda(l), CgOptions { tolerance: tol, max_iterations: 2000, ..CgOptions::default() }).unwrap();
            let it = sol.iterative.as_ref().unwrap().iterations;
            println!("cg tol {tol:.0e} dense-lambda: {:.2} s, {it} it, psnr {:.3}", t.elapsed().as_secs_f64(), psnr(&sol.coef));
        }
    }
}
