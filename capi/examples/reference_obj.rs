//! The OBJ the Rust engine itself makes for a model and a PAM image (framed with the core's default
//! framing, as `tmnet_engine_reconstruct` frames it), to compare with the C example's output byte
//! for byte:
//! `cargo run -p tmnet-lite-capi --example reference_obj -- MODEL.tmw IMAGE.pam OUT.obj [SEED [SAMPLES [THREADS [ISA]]]]`
//! (0 or "-" = default).

#[path = "../tests/support/mod.rs"]
mod support;

use tmnet_lite::framing::{self, FramingOptions};
use tmnet_lite::{Engine, EngineOptions, ImageView, Isa, PixelFormat, ReconstructOptions, Weights};

fn run(args: &[String]) -> Result<String, String> {
    let [model, image, out, rest @ ..] = args else {
        return Err("usage: reference_obj MODEL.tmw IMAGE.pam OUT.obj [SEED [SAMPLES [THREADS [ISA]]]]".into());
    };
    let num = |i: usize| -> Result<u64, String> {
        match rest.get(i).map(String::as_str) {
            None | Some("-") => Ok(0),
            Some(s) => s.parse().map_err(|_| format!("bad number '{s}'")),
        }
    };
    let weights = Weights::from_vec(std::fs::read(model).map_err(|e| format!("{model}: {e}"))?).map_err(|e| e.to_string())?;
    let isa = match rest.get(3).map(String::as_str) {
        None | Some("-") => None,
        Some(s) => Some(Isa::from_name(s).ok_or(format!("unknown isa '{s}'"))?),
    };
    let engine = Engine::new(
        weights,
        EngineOptions {
            isa,
            threads: num(2)? as usize,
            clock: None,
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    let img = support::pam::decode(&std::fs::read(image).map_err(|e| format!("{image}: {e}"))?)?;
    let format = if img.channels == 4 { PixelFormat::Rgba8 } else { PixelFormat::Rgb8 };
    let view = ImageView {
        data: &img.data,
        width: img.width,
        height: img.height,
        stride: img.width * img.channels,
        format,
    };
    let mut opts = ReconstructOptions::default();
    if num(0)? != 0 {
        opts.seed = num(0)?;
    }
    if num(1)? != 0 {
        opts.num_samples = Some(num(1)? as usize);
    }
    let framed = framing::frame(&view, None, &FramingOptions::for_model(engine.config())).map_err(|e| e.to_string())?;
    let rec = engine.reconstruct(&framed.view(), &opts).map_err(|e| e.to_string())?;
    std::fs::write(out, tmnet_lite::mesh::obj::write(&rec.mesh)).map_err(|e| format!("{out}: {e}"))?;
    Ok(format!(
        "wrote {out}: {} vertices, {} faces, isa {}",
        rec.mesh.vertex_count(),
        rec.mesh.face_count(),
        rec.isa.name()
    ))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(msg) => println!("{msg}"),
        Err(e) => {
            eprintln!("reference_obj: {e}");
            std::process::exit(1);
        }
    }
}
