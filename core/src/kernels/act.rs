//! Element-wise activations.

use super::gemm::apply_act;
use super::Act;
use crate::simd::{self, Isa, Simd, SimdOp};

pub(crate) fn act_inplace(isa: Isa, x: &mut [f32], act: Act) {
    if act == Act::None || x.is_empty() {
        return;
    }
    simd::dispatch(isa, ActOp { x, act });
}

struct ActOp<'a> {
    x: &'a mut [f32],
    act: Act,
}

impl SimdOp for ActOp<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let l = S::LANES;
        let len = self.x.len();
        let p = self.x.as_mut_ptr();
        let mut i = 0;
        // Safety: i + LANES <= len in the loop, and the tail touches only `len - i` elements.
        unsafe {
            while i + l <= len {
                s.store(p.add(i), apply_act(s, self.act, s.load(p.add(i))));
                i += l;
            }
            if i < len {
                let n = len - i;
                s.store_partial(p.add(i), n, apply_act(s, self.act, s.load_partial(p.add(i), n)));
            }
        }
    }
}
