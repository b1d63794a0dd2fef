//! `tmnet-lite`: the command-line front end of the tmnet-lite engine. No math lives here: the CLI
//! reads images, frames them, calls [`tmnet_lite::Engine`], and writes meshes. See
//! `docs/cli.md` for every command, flag and exit code.

/// `println!` that ends the process quietly when stdout is closed (`tmnet-lite inspect | head`).
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::ui::out(&format!($($t)*))
    };
}

mod args;
#[cfg(feature = "closed")]
mod closed;
mod cmd;
mod exit;
mod files;
mod glb;
mod imageio;
mod model;
mod output;
mod pointio;
mod report;
mod ui;

use clap::Parser;

use crate::args::{Cli, Command};

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Reconstruct(a) => cmd::reconstruct::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        #[cfg(feature = "eval")]
        Command::Eval(a) => cmd::eval::run(a),
        #[cfg(feature = "data")]
        Command::Data(a) => cmd::data::run(a),
        #[cfg(feature = "train")]
        Command::Train(a) => cmd::train::run(a),
    };
    let code = match result {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            e.code
        }
    };
    std::process::ExitCode::from(code as u8)
}

/// A PNG of `w x h` RGBA (signature, IHDR, one small IDAT, IEND; correct CRCs) whose pixel data
/// is far too short: enough for the header, not for decoding.
#[cfg(test)]
pub(crate) fn test_png_header(w: u32, h: u32) -> Vec<u8> {
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }
    let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut push = |kind: &[u8], data: &[u8]| {
        let mut chunk = kind.to_vec();
        chunk.extend_from_slice(data);
        v.extend_from_slice(&(data.len() as u32).to_be_bytes());
        v.extend_from_slice(&chunk);
        v.extend_from_slice(&crc32(&chunk).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
    push(b"IHDR", &ihdr);
    // zlib stream of a few zero bytes.
    push(b"IDAT", &[0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01]);
    push(b"IEND", &[]);
    v
}

#[cfg(test)]
mod tests {
    #[test]
    fn cli_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
        let _ = crate::exit::Code::Ok;
    }
}
