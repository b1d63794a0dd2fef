//! Convert a PNG into the raw RGBA PAM (`P7`) that `examples/c/reconstruct.c` reads:
//! `cargo run -p tmnet-lite-capi --example png_to_pam -- in.png out.pam`.

#[path = "../tests/support/mod.rs"]
mod support;

fn rgba(path: &str) -> Result<(usize, usize, Vec<u8>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| format!("{path}: {e}"))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("image too large")?];
    let info = reader.next_frame(&mut buf).map_err(|e| format!("{path}: {e}"))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let px = &buf[..info.buffer_size()];
    let out: Vec<u8> = match info.color_type {
        png::ColorType::Rgba => px.to_vec(),
        png::ColorType::Rgb => px.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect(),
        png::ColorType::GrayscaleAlpha => px.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0], p[1]]).collect(),
        png::ColorType::Grayscale => px.iter().flat_map(|&g| [g, g, g, 255]).collect(),
        png::ColorType::Indexed => return Err(format!("{path}: palette was not expanded")),
    };
    Ok((w, h, out))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 2 {
        eprintln!("usage: png_to_pam IN.png OUT.pam");
        std::process::exit(2);
    }
    match rgba(&args[0]).and_then(|(w, h, px)| {
        std::fs::write(&args[1], support::pam::encode_rgba(w, h, &px)).map_err(|e| format!("cannot write {}: {e}", args[1]))?;
        Ok((w, h))
    }) {
        Ok((w, h)) => println!("wrote {} ({w}x{h} RGBA)", args[1]),
        Err(e) => {
            eprintln!("png_to_pam: {e}");
            std::process::exit(1);
        }
    }
}
