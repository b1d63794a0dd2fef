//! Diagnostic: train-mode (batch statistics) vs eval-mode (running statistics) stage-1 vertex
//! Chamfer of a checkpoint on the same training batches. `cargo run --release --example bn_diag -- <run-dir>`
use std::sync::Arc;

use burn::module::Module;
use burn::tensor::Device;
use tmnet_lite_train::data::{spawn_loader, Plan, Shapes};
use tmnet_lite_train::steps::{self, Geo};
use tmnet_lite_train::train::{load_model, open_source, RunDir};

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).expect("run dir");
    let run = RunDir(dir.into());
    let cfg = run.read_config()?;
    let dev = Device::flex().autodiff();
    let plain = Device::flex();
    let (model, _, _) = load_model(&run, &cfg, &dev)?;
    {
        let v = |t: burn::tensor::Tensor<1>| tmnet_lite_train::loss::to_vec(t);
        let bn = &model.encoder.bn1;
        println!("enc bn1 running mean {:?}", &v(bn.running_mean.value())[..4]);
        println!("enc bn1 running var  {:?}", &v(bn.running_var.value())[..4]);
        let hb = &model.heads[0].bn1;
        println!("head bn1 running mean {:?}", &v(hb.running_mean.value())[..4]);
        println!("head bn1 running var  {:?}", &v(hb.running_var.value())[..4]);
        let l4 = &model.encoder.layers[3][1].bn2;
        println!("layer4 bn2 running var  {:?}", &v(l4.running_var.value())[..4]);
    }
    let src = open_source(&cfg, "train")?;
    let shapes = Shapes::new(src.clone());
    let views = Arc::new((0..src.len()).map(|i| src.views(i)).collect::<Vec<_>>());
    let plan = Plan { seed: 99, n: src.len(), views, max_views: 0 };
    let rx = spawn_loader(shapes, plan, cfg.batch, cfg.arch.input_size, 0, 3, true);
    let geo = Geo::sphere();
    let recal = std::env::var("RECAL").ok().and_then(|v| v.parse::<usize>().ok()).unwrap_or(0);
    let model = if recal > 0 { tmnet_lite_train::train::recalibrate(model, &cfg, recal)? } else { model };
    let eval = model.valid();
    for _ in 0..3 {
        let b = rx.recv()??;
        let (_, m) = steps::subnet1(&model, &b, &cfg, &geo, &dev, true);
        let rec = tmnet_lite_train::infer::reconstruct(&eval, &tmnet_lite_train::infer::Input::Images(b.images.clone(), cfg.arch.input_size), &geo, 1, cfg.tau, 1000, 1, &plain, None);
        let mut cd = 0.0;
        for (r, s) in rec.iter().zip(&b.shapes) {
            let sub: Vec<[f32; 3]> = s.points.iter().step_by(4).copied().collect();
            cd += tmnet_lite::geometry::chamfer(&r.v1, &sub).cd as f32 / rec.len() as f32;
        }
        // eval encoder + train-mode heads
        let s = cfg.arch.input_size;
        let bs = b.items.len();
        let x: burn::tensor::Tensor<4> = tmnet_lite_train::loss::t2(b.images.clone(), bs, 3 * s * s, &plain).reshape([bs, 3, s, s]);
        let z = tmnet_lite_train::loss::to_vec(eval.encoder.forward(x.clone()));
        let zt = tmnet_lite_train::loss::t2(z, bs, cfg.arch.latent, &dev);
        let d1 = model.head(tmnet_lite_train::model::HeadId::Deform1);
        let mut rep = Vec::new();
        for _ in 0..bs { rep.extend(geo.v.iter().flatten()); }
        let v0: burn::tensor::Tensor<3> = tmnet_lite_train::loss::t2(rep.clone(), bs * geo.n(), 3, &dev).reshape([bs, geo.n(), 3]);
        let v1 = tmnet_lite_train::loss::to_pts(d1.forward(v0, d1.latent_term(zt)).tanh());
        // train encoder + eval heads
        let xt: burn::tensor::Tensor<4> = tmnet_lite_train::loss::t2(b.images.clone(), bs, 3 * s * s, &dev).reshape([bs, 3, s, s]);
        let z2 = tmnet_lite_train::loss::to_vec(model.encoder.forward(xt));
        let z2t = tmnet_lite_train::loss::t2(z2, bs, cfg.arch.latent, &plain);
        let e1 = eval.head(tmnet_lite_train::model::HeadId::Deform1);
        let v0p: burn::tensor::Tensor<3> = tmnet_lite_train::loss::t2(rep, bs * geo.n(), 3, &plain).reshape([bs, geo.n(), 3]);
        let v1b = tmnet_lite_train::loss::to_pts(e1.forward(v0p, e1.latent_term(z2t)).tanh());
        let n = geo.n();
        let (mut c1, mut c2) = (0.0, 0.0);
        for (k, sh) in b.shapes.iter().enumerate() {
            let sub: Vec<[f32; 3]> = sh.points.iter().step_by(4).copied().collect();
            c1 += tmnet_lite::geometry::chamfer(&v1[k * n..(k + 1) * n], &sub).cd as f32 / bs as f32;
            c2 += tmnet_lite::geometry::chamfer(&v1b[k * n..(k + 1) * n], &sub).cd as f32 / bs as f32;
        }
        println!("train-mode cd {:.4e}   eval-mode vertex cd {:.4e}   eval-enc+train-heads {:.4e}   train-enc+eval-heads {:.4e}", m.iter().find(|x| x.0 == "cd").unwrap().1, cd, c1, c2);
    }
    Ok(())
}
