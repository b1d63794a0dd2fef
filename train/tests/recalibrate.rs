//! `train::recalibrate` (precise batch-norm statistics at export and at the start of subnet 2)
//! replaces the running statistics by plain averages and records no autograd graph: with
//! gradient-requiring leaves every saved activation of every batch stayed alive (about 0.5 GB per
//! batch-16 batch), and `export --recalibrate 20` ran the 24 GiB machine out of memory.

use burn::module::Module;
use burn::tensor::Device;
use tmnet_lite_train::config::{self, InputKind, RunConfig, TemplateChoice, Weights};
use tmnet_lite_train::loss::to_vec;
use tmnet_lite_train::model::{Arch, TmNet};

fn tiny_config() -> RunConfig {
    RunConfig {
        arch: Arch { input_size: 32, latent: 24, head_widths: vec![16, 12, 8], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 },
        schedule: config::parse_schedule("subnet1:2,subnet2:2", 1e-3).unwrap(),
        weights: Weights::default(),
        batch: 2,
        gt_points: 200,
        samples: 200,
        prune_samples: 200,
        tau: [0.1, 0.05],
        seed: 5,
        data: "synthetic:6".into(),
        categories: vec![],
        max_views: 0,
        ckpt_every: 100,
        val_every: 0,
        val_shapes: 2,
        log_every: 1,
        recalibrate_at_subnet2: 3,
        input: InputKind::Image,
        input_points: 2500,
        template: TemplateChoice::parse("sphere").unwrap(),
        init: None,
        frozen_bn: false,
    }
}

#[test]
fn recalibration_replaces_the_statistics_and_keeps_no_graph() {
    let cfg = tiny_config();
    let dev = Device::flex().autodiff();
    let model = TmNet::new(&cfg.arch, 3, &dev);
    let before_enc = to_vec(model.encoder.bn1.running_mean.value());
    let before_head = to_vec(model.heads[2].bn1.running_var.value());
    let model = tmnet_lite_train::train::recalibrate(model, &cfg, 3).unwrap();
    let after_enc = to_vec(model.encoder.bn1.running_mean.value());
    let after_head = to_vec(model.heads[2].bn1.running_var.value());
    assert!(before_enc.iter().all(|&m| m == 0.0), "fresh statistics start at 0");
    assert!(after_enc.iter().any(|&m| m != 0.0), "the encoder's statistics were recomputed");
    assert!(after_head != before_head, "the stage-2 heads' statistics were recomputed");
    assert!(after_enc.iter().chain(&after_head).all(|v| v.is_finite()));
    // No parameter of the returned network requires a gradient, so none of the forward passes
    // above recorded a graph (the caller's stage configuration turns gradients back on).
    let mut requiring = 0;
    let mut visitor = CountRequireGrad(&mut requiring);
    model.visit(&mut visitor);
    assert_eq!(requiring, 0, "{requiring} parameter tensors still require a gradient");
    // The statistics are usable: an eval-mode forward gives finite latents.
    let s = cfg.arch.input_size;
    let x = tmnet_lite_train::loss::t2(vec![0.5; 3 * s * s], 1, 3 * s * s, &Device::flex()).reshape([1, 3, s, s]);
    let z = to_vec(model.valid().encoder.forward(x));
    assert!(z.iter().all(|v| v.is_finite()));
}

struct CountRequireGrad<'a>(&'a mut usize);

impl burn::module::ModuleVisitor for CountRequireGrad<'_> {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<burn::tensor::Tensor<D>>) {
        if param.val().is_require_grad() {
            *self.0 += 1;
        }
    }
}
