//! Netpbm PAM (`P7`, `TUPLTYPE RGB_ALPHA` or `RGB`, `MAXVAL 255`): the raw image format the C example
//! reads, so that it needs no image decoder.

/// A decoded image: packed RGBA8 or RGB8 pixels.
pub struct Image {
    pub width: usize,
    pub height: usize,
    /// 4 (RGBA) or 3 (RGB).
    pub channels: usize,
    pub data: Vec<u8>,
}

/// PAM bytes of packed RGBA8 pixels.
pub fn encode_rgba(width: usize, height: usize, rgba: &[u8]) -> Vec<u8> {
    assert_eq!(rgba.len(), width * height * 4);
    let mut out = format!("P7\nWIDTH {width}\nHEIGHT {height}\nDEPTH 4\nMAXVAL 255\nTUPLTYPE RGB_ALPHA\nENDHDR\n").into_bytes();
    out.extend_from_slice(rgba);
    out
}

/// Parse PAM bytes (depth 3 or 4, maxval 255).
pub fn decode(bytes: &[u8]) -> Result<Image, String> {
    let end = bytes.windows(7).position(|w| w == b"ENDHDR\n").ok_or("no ENDHDR line")? + 7;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not text")?;
    let mut lines = header.lines();
    if lines.next() != Some("P7") {
        return Err("not a P7 (PAM) file".into());
    }
    let (mut w, mut h, mut d, mut maxval) = (0usize, 0usize, 0usize, 0usize);
    for l in lines {
        let mut it = l.split_whitespace();
        let (key, val) = (it.next().unwrap_or(""), it.next().unwrap_or(""));
        let num = || val.parse::<usize>().map_err(|_| format!("bad header line '{l}'"));
        match key {
            "WIDTH" => w = num()?,
            "HEIGHT" => h = num()?,
            "DEPTH" => d = num()?,
            "MAXVAL" => maxval = num()?,
            _ => {}
        }
    }
    if w == 0 || h == 0 || !(d == 3 || d == 4) || maxval != 255 {
        return Err(format!("unsupported PAM: {w}x{h}, depth {d}, maxval {maxval}"));
    }
    let data = bytes[end..].get(..w * h * d).ok_or("pixel data truncated")?.to_vec();
    Ok(Image {
        width: w,
        height: h,
        channels: d,
        data,
    })
}
