//! Tiny end-to-end training run on the built-in procedural data: the loss decreases, a run
//! killed with SIGKILL resumes from its last checkpoint with the same schedule (no duplicated or
//! missing log rows), and the result exports to a compact file the core can read.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_tmnet-lite-train")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tmnet-lite-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rows(run: &Path) -> Vec<(usize, String, f64, f64)> {
    let text = std::fs::read_to_string(run.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let li = header.iter().position(|h| *h == "loss").unwrap();
    let ci = header.iter().position(|h| *h == "cd").unwrap();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].to_string(), f[li].parse().unwrap(), f[ci].parse().unwrap())
        })
        .collect()
}

fn state_step(run: &Path) -> Option<usize> {
    let s = std::fs::read_to_string(run.join("ckpt/state.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&s).ok()?;
    v["global_step"].as_u64().map(|x| x as usize)
}

#[test]
fn tiny_training_decreases_loss_and_resumes_after_kill() {
    let run = tmp_dir("smoke");
    let common = [
        "--data",
        "synthetic:6",
        "--schedule",
        "subnet1:40@2e-3,subnet2:6,subnet3:4",
        "--batch",
        "4",
        "--input-size",
        "64",
        "--latent",
        "32",
        "--head-widths",
        "48,32,16",
        "--gt-points",
        "600",
        "--samples",
        "600",
        "--prune-samples",
        "1500",
        "--ckpt-every",
        "8",
        "--val-shapes",
        "2",
        "--val-every",
        "20",
        "--threads",
        "2",
    ];
    // 1. Start, then SIGKILL once the first checkpoints exist.
    let mut child = Command::new(bin())
        .arg("start")
        .arg("--run-dir")
        .arg(&run)
        .args(common)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if state_step(&run).is_some_and(|s| s >= 16) {
            break;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("trainer exited early: {st}");
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "no checkpoint after 10 minutes");
        std::thread::sleep(Duration::from_millis(100));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let ck = state_step(&run).unwrap();
    assert!(ck >= 16);

    // 2. Resume to the end with the stored schedule.
    let out = Command::new(bin()).arg("resume").arg("--run-dir").arg(&run).args(["--threads", "2"]).output().unwrap();
    assert!(out.status.success(), "resume failed: {}", String::from_utf8_lossy(&out.stderr));
    let r = rows(&run);
    let steps: Vec<usize> = r.iter().map(|x| x.0).collect();
    assert_eq!(steps, (1..=50).collect::<Vec<_>>(), "log rows must continue exactly after the checkpoint");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("ckpt/state.json")).unwrap()).unwrap();
    assert_eq!(v["done"], true);
    assert_eq!(v["stages_trained"], 3);

    // 3. Loss decreased over subnet 1.
    let s1: Vec<f64> = r.iter().filter(|x| x.1 == "subnet1").map(|x| x.3).collect();
    let first: f64 = s1[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = s1[s1.len() - 5..].iter().sum::<f64>() / 5.0;
    assert!(last < 0.8 * first, "subnet-1 Chamfer did not decrease: {first} -> {last}");
    assert!(run.join("val.csv").exists());

    // 4. Export and read back with the core; plot.
    let wpath = run.join("model.tmw");
    let out = Command::new(bin()).args(["export", "--dtype", "f16", "--run-dir"]).arg(&run).arg("--out").arg(&wpath).output().unwrap();
    assert!(out.status.success(), "export failed: {}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&wpath).unwrap();
    let w = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let cfg = tmnet_lite::ModelConfig::from_metadata(w.metadata()).unwrap();
    assert_eq!((cfg.input_size, cfg.latent, cfg.stages), (64, 32, 3));
    assert_eq!(cfg.head_widths, vec![48, 32, 16]);
    assert!(w.get("refine.l4.weight").is_some());
    let out = Command::new(bin()).args(["plot", "--run-dir"]).arg(&run).output().unwrap();
    assert!(out.status.success());
    assert!(run.join("loss.png").exists());
    let _ = std::fs::remove_dir_all(&run);
}
