//! Preprocessing against the authors' pipeline: `transforms.Resize(224)` (Pillow bilinear, premultiplied
//! RGBA) + `ToTensor()` + drop alpha, as recorded in `p2m_sample_1a0bc9ab_00_tmnet_input.npy`
//! (copied into the `encoder_full` bundle as `input`).

use std::path::PathBuf;

use tmnet_lite::preprocess::{image_to_tensor, ImageView};
use tmnet_lite::ModelConfig;
use tmnet_lite_tests::golden::Bundle;

fn shared() -> PathBuf {
    std::env::var_os("TMNET_SHARED").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"))
}

#[test]
fn resize_matches_pillow_on_the_reference_render() {
    let path = shared().join("reference/p2m_sample_1a0bc9ab_00.png");
    let img = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    let (w, h) = img.dimensions();
    assert_eq!((w, h), (137, 137));
    let x = image_to_tensor(&ImageView::rgba(img.as_raw(), w as usize, h as usize), 224, &ModelConfig::authors_svr()).unwrap();
    let want = Bundle::load("encoder_full").f32("input");
    assert_eq!(x.len(), want.len());
    let exact = x.iter().zip(&want).filter(|(a, b)| a == b).count();
    let max = x.iter().zip(&want).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("preprocess: {exact} of {} values bit-identical to Pillow, max difference {max}", x.len());
    assert_eq!(exact, x.len(), "max difference {max}");
}
