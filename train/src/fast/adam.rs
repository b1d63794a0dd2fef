//! burn's Adam as the trainer configures it (`AdamConfig::new()`: beta1 0.9, beta2 0.999,
//! epsilon 1e-5, no weight decay, no AMSGrad, no clipping), on flat f32 vectors, in burn's
//! order of f32 operations:
//! `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`, `t += 1`,
//! `p -= lr * m * (sqrt(1 - b2^t) / (1 - b1^t)) / (sqrt(v) + eps sqrt(1 - b2^t))`
//! (the first step starts from `m = (1 - b1) g`, `v = (1 - b2) g^2`, `t = 1`).

use rayon::prelude::*;

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adam {
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Added to the root of the second moment (scaled by its bias correction).
    pub epsilon: f32,
}

impl Default for Adam {
    /// burn's `AdamConfig::new()`.
    fn default() -> Self {
        Adam { beta_1: 0.9, beta_2: 0.999, epsilon: 1e-5 }
    }
}

/// One parameter tensor's moments.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamState {
    /// Steps taken.
    pub time: usize,
    /// First moment.
    pub moment_1: Vec<f32>,
    /// Second moment.
    pub moment_2: Vec<f32>,
}

impl Adam {
    /// One update of `param` with gradient `grad` at learning rate `lr`; `state` starts as
    /// `None` and carries the moments from step to step.
    pub fn step(&self, lr: f64, param: &mut [f32], grad: &[f32], state: &mut Option<AdamState>) {
        assert_eq!(param.len(), grad.len(), "Adam: parameter and gradient sizes");
        let (b1, b2) = (self.beta_1, self.beta_2);
        let st = match state {
            Some(s) => {
                s.moment_1.par_iter_mut().zip(s.moment_2.par_iter_mut()).zip(grad.par_iter()).for_each(|((m, v), &g)| {
                    *m = *m * b1 + g * (1.0 - b1);
                    *v = *v * b2 + g * g * (1.0 - b2);
                });
                s.time += 1;
                s
            }
            None => state.insert(AdamState {
                time: 1,
                moment_1: grad.iter().map(|&g| g * (1.0 - b1)).collect(),
                moment_2: grad.iter().map(|&g| g * g * (1.0 - b2)).collect(),
            }),
        };
        let t = st.time as i32;
        let bc2 = (1.0 - b2.powi(t)).sqrt();
        let factor = bc2 / (1.0 - b1.powi(t));
        let eps = self.epsilon * bc2;
        let lr = lr as f32;
        param.par_iter_mut().zip(st.moment_1.par_iter()).zip(st.moment_2.par_iter()).for_each(|((p, &m), &v)| {
            *p -= m * factor / (v.sqrt() + eps) * lr;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Param;
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::tensor::{Device, Tensor, TensorData};

    /// Five steps with changing gradients and learning rates against burn's optimizer on a
    /// parameter of the trainer's device.
    #[test]
    fn adam_matches_burns_adam_over_several_steps() {
        let dev = Device::flex().autodiff();
        let plain = Device::flex();
        let n = 37;
        let init: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut param = Param::from_tensor(Tensor::<1>::from_data(TensorData::new(init.clone(), [n]), &dev));
        let mut optim = AdamConfig::new().init();
        let mut mine = init;
        let mut state = None;
        for s in 0..5 {
            let g: Vec<f32> = (0..n).map(|i| ((i * (s + 3)) as f32 * 0.11).cos() * 10f32.powi(i as i32 % 5 - 3)).collect();
            let lr = 1e-3 * (s + 1) as f64;
            let mut grads = GradientsParams::new();
            grads.register(param.id, Tensor::<1>::from_data(TensorData::new(g.clone(), [n]), &plain));
            param = optim.step(lr, param, grads);
            Adam::default().step(lr, &mut mine, &g, &mut state);
            let theirs = crate::loss::to_vec(param.val());
            for (a, b) in mine.iter().zip(&theirs) {
                assert!((a - b).abs() <= 1e-6 * (1.0 + b.abs()), "step {s}: {a} vs {b}");
            }
        }
    }
}
