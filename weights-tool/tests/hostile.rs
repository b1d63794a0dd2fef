//! Hostile inputs to the `tmnet-weights` binary (issue 27): safetensors offsets near `u64::MAX`,
//! devices, FIFOs and directories given as files, outputs that are inputs, atomic writes.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::*;
use tmnet_lite_weights::{safetensors, ImportErrorKind};

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tmnet-weights-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run `tmnet-weights ARGS`, killing it (and failing) if it is still running after 20 s. On unix
/// its address space is capped at 4 GiB (`ulimit -v`), so a regression that reads a device
/// without bound aborts quickly instead of exhausting the machine's memory.
fn run(args: &[&std::ffi::OsStr]) -> Output {
    let bin = env!("CARGO_BIN_EXE_tmnet-weights");
    let mut cmd = if cfg!(unix) && Path::new("/bin/sh").exists() {
        let mut c = Command::new("/bin/sh");
        c.arg("-c").arg("ulimit -v 4194304 2>/dev/null; exec \"$0\" \"$@\"").arg(bin);
        c
    } else {
        Command::new(bin)
    };
    let mut child = cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("tmnet-weights {args:?} still running after 20 s (blocked or reading without bound)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn a(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

fn p(s: &Path) -> &std::ffi::OsStr {
    s.as_os_str()
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn dir_names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// The reproduction: `data_offsets` `[0, 2^64 - 1]` in a 16-byte data section.
fn oob_safetensors(b: u64, e: u64) -> Vec<u8> {
    let h = format!("{{\"a\":{{\"dtype\":\"F32\",\"shape\":[4],\"data_offsets\":[{b},{e}]}}}}");
    let mut v = (h.len() as u64).to_le_bytes().to_vec();
    v.extend_from_slice(h.as_bytes());
    v.extend_from_slice(&[0; 16]);
    v
}

#[test]
fn safetensors_offsets_near_u64_max_are_a_typed_error() {
    for (b, e) in [(0, u64::MAX), (u64::MAX - 3, u64::MAX), (u64::MAX, u64::MAX), (u64::MAX - 100, u64::MAX - 84), (1 << 63, u64::MAX)] {
        let e_ = safetensors::read(&oob_safetensors(b, e)).unwrap_err();
        assert_eq!(e_.kind(), ImportErrorKind::Truncated, "{e_}");
        assert!(e_.message().contains("'a'") && e_.message().contains(&e.to_string()), "{e_}");
    }
    // Begin after end: a format error, not an underflow.
    let e_ = safetensors::read(&oob_safetensors(u64::MAX, 4)).unwrap_err();
    assert_eq!(e_.kind(), ImportErrorKind::Format, "{e_}");

    let d = tempdir("oob");
    let f = d.join("oob.safetensors");
    std::fs::write(&f, oob_safetensors(0, u64::MAX)).unwrap();
    for cmd in ["inspect", "verify"] {
        let o = run(&[a(cmd), p(&f)]);
        let code = o.status.code();
        assert!(code.is_some() && code != Some(0) && code != Some(101), "{cmd}: exit {code:?} (101 is a panic)\n{}", err(&o));
        let text = format!("{}{}", err(&o), String::from_utf8_lossy(&o.stdout));
        assert!(!text.contains("panicked"), "{text}");
        assert!(text.contains("'a'") && text.contains("18446744073709551615"), "{cmd}: the message names the tensor and the offsets: {text}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn devices_fifos_and_directories_are_refused_at_once() {
    let d = tempdir("kinds");
    let z = d.join("z.tmw");
    std::os::unix::fs::symlink("/dev/zero", &z).unwrap();
    let out = d.join("out.tmw");
    let t0 = Instant::now();
    for args in [vec![a("inspect"), p(&z)], vec![a("verify"), p(&z)], vec![a("convert"), p(&z), a("-o"), p(&out)], vec![a("export"), p(&z), a("-o"), p(&out)]] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", err(&o));
        assert!(err(&o).contains("z.tmw") && err(&o).contains("character device"), "{args:?}: {}", err(&o));
    }
    assert!(t0.elapsed() < Duration::from_secs(15), "took {:?}", t0.elapsed());
    // A directory that is not a trainer run.
    let sub = d.join("sub.safetensors");
    std::fs::create_dir(&sub).unwrap();
    let o = run(&[a("export"), p(&sub), a("-o"), p(&out)]);
    assert_eq!(o.status.code(), Some(1), "{}", err(&o));
    assert!(err(&o).contains("a directory"), "{}", err(&o));
    // A FIFO (skipped where mkfifo is unavailable): refused without opening it, so no hang.
    let fifo = d.join("pipe.pth");
    match Command::new("mkfifo").arg(&fifo).status() {
        Ok(s) if s.success() => {
            for args in [vec![a("inspect"), p(&fifo)], vec![a("convert"), p(&fifo), a("-o"), p(&out)], vec![a("compare"), p(&fifo), a("--npy"), p(&fifo)]] {
                let o = run(&args);
                assert_eq!(o.status.code(), Some(1), "{args:?}: {}", err(&o));
                assert!(err(&o).contains("FIFO"), "{args:?}: {}", err(&o));
            }
        }
        _ => eprintln!("mkfifo unavailable: FIFO case skipped"),
    }
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn outputs_never_overwrite_inputs() {
    let d = tempdir("same");
    let input = d.join("a.safetensors");
    std::fs::copy(fixture("svr_tiny.safetensors"), &input).unwrap();
    let before = std::fs::read(&input).unwrap();
    // The same path, the same path spelled differently, and (unix) a symlink to the input.
    let mut outs = vec![input.clone(), d.join(".").join("a.safetensors")];
    #[cfg(unix)]
    {
        let l = d.join("link.tmw");
        std::os::unix::fs::symlink(&input, &l).unwrap();
        outs.push(l);
    }
    for out in &outs {
        let o = run(&[a("convert"), p(&input), a("-o"), p(out)]);
        assert_eq!(o.status.code(), Some(2), "-o {}: {}", out.display(), err(&o));
        let e = err(&o);
        assert!(e.contains(&out.display().to_string()) && e.contains(&input.display().to_string()) && e.contains("same file"), "{e}");
        assert_eq!(std::fs::read(&input).unwrap(), before, "the input is untouched");
    }
    // export: convert first, then try to export over the compact file.
    let tmw = d.join("a.tmw");
    let o = run(&[a("convert"), p(&input), a("-o"), p(&tmw), a("-q")]);
    assert!(o.status.success(), "{}", err(&o));
    let compact = std::fs::read(&tmw).unwrap();
    let o = run(&[a("export"), p(&tmw), a("-o"), p(&tmw)]);
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(err(&o).contains("a.tmw") && err(&o).contains("same file"), "{}", err(&o));
    assert_eq!(std::fs::read(&tmw).unwrap(), compact);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn convert_and_export_write_atomically() {
    let d = tempdir("atomic");
    let input = d.join("in.safetensors");
    std::fs::copy(fixture("svr_tiny.safetensors"), &input).unwrap();
    let tmw = d.join("m.tmw");
    let o = run(&[a("convert"), p(&input), a("-o"), p(&tmw), a("-q")]);
    assert!(o.status.success(), "{}", err(&o));
    let st = d.join("m.safetensors");
    let o = run(&[a("export"), p(&tmw), a("-o"), p(&st)]);
    assert!(o.status.success(), "{}", err(&o));
    assert_eq!(dir_names(&d), ["in.safetensors", "m.safetensors", "m.tmw"], "no temporary file left");
    // A symlink at the target is replaced, never written through.
    #[cfg(unix)]
    {
        let victim = d.join("victim.txt");
        std::fs::write(&victim, b"keep me").unwrap();
        let link = d.join("link.tmw");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let o = run(&[a("convert"), p(&input), a("-o"), p(&link), a("-q")]);
        assert!(o.status.success(), "{}", err(&o));
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep me");
        assert!(!std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link was replaced by the file");
        assert_eq!(std::fs::read(&link).unwrap(), std::fs::read(&tmw).unwrap());
    }
    // An output that cannot be written: an error, nothing left behind.
    let blocker = d.join("blocker");
    std::fs::write(&blocker, b"x").unwrap();
    let before = dir_names(&d);
    for args in [vec![a("convert"), p(&input), a("-o")], vec![a("export"), p(&tmw), a("-o")]] {
        let bad = blocker.join("out.tmw");
        let mut args = args;
        args.push(p(&bad));
        let o = run(&args);
        assert_eq!(o.status.code(), Some(1), "{}", err(&o));
        assert!(err(&o).contains("out.tmw"), "{}", err(&o));
        assert_eq!(dir_names(&d), before);
    }
    // An existing directory as the output: refused, the directory stays.
    let o = run(&[a("convert"), p(&input), a("-o"), p(&d)]);
    assert_ne!(o.status.code(), Some(0));
    assert!(d.is_dir());
    assert_eq!(dir_names(&d), before);
    let _ = std::fs::remove_dir_all(&d);
}
