use penumbra::app::demo::{demo_rig, demo_scene};
use penumbra::app::simulate::simulate_in_memory;
use penumbra::pipeline::{reconstruct, ReconstructOptions, MONTAGE_VIEWS};
use penumbra::solve::NoiseSpec;
use penumbra::views;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let psnr: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(20.0);
    let k: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(2000);
    let occs = [
        ("plantD", r#"[{"type":"plant","center":[0,0,22.5],"radius":10,"depth":4,"leaves":120,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":5}]"#),
        ("plantE", r#"[{"type":"plant","center":[0,0,22.5],"radius":10,"depth":6,"leaves":150,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.2,"seed":5}]"#),
        ("plantF", r#"[{"type":"plant","center":[0,0,22.5],"radius":8,"depth":4,"leaves":90,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":7}]"#),
        ("plantG", r#"[{"type":"plant","center":[0,0,22.5],"radius":8,"depth":4,"leaves":90,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":11}]"#),
        ("plants2", r#"[{"type":"plant","center":[-5,0,20],"radius":6,"depth":4,"leaves":60,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":5},{"type":"plant","center":[5,0,26],"radius":6,"depth":4,"leaves":60,"leaf_length":2.4,"leaf_width":1.1,"stem_width":0.15,"seed":6}]"#),
        ("plants3", r#"[{"type":"plant","center":[-6,-3,18],"radius":5,"depth":3,"leaves":50,"leaf_length":2.0,"leaf_width":1.0,"stem_width":0.15,"seed":5},{"type":"plant","center":[6,-3,24],"radius":5,"depth":3,"leaves":50,"leaf_length":2.0,"leaf_width":1.0,"stem_width":0.15,"seed":6},{"type":"plant","center":[0,4,30],"radius":5,"depth":3,"leaves":50,"leaf_length":2.0,"leaf_width":1.0,"stem_width":0.15,"seed":7}]"#),
    ];
    let scene = demo_scene().unwrap();
    for (name, o) in occs {
        let mut rig = demo_rig().unwrap();
        if o != "null" { rig.occluders = serde_json::from_str(o).unwrap(); }
        let s = simulate_in_memory(&rig, &scene, psnr, 1, &|_| {}).unwrap();
        let opts = ReconstructOptions { components: k, depth_range: rig.depth_range, noise: NoiseSpec::Auto, gamma: 2.0 };
        let t = std::time::Instant::now();
        let rec = reconstruct(&s.transport, &s.observation.noisy, &opts, &|_| {}).unwrap();
        let cells = views::view_cells(&s.transport.wall, MONTAGE_VIEWS);
        let p = views::views_psnr_db(&rec.lightfield, &s.truth, &cells);
        println!("{name:10} psnr {:.2}  vis {:.3} lam {:.3e} t {:.2}s", p.iter().sum::<f64>() / p.len() as f64, s.transport.visible_fraction(), rec.solution.lambda_relative, t.elapsed().as_secs_f64());
    }
}
