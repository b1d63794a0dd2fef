//! `tmnet-lite train` end to end (builds with `--features train` only; CI runs it with
//! `cargo test -p tmnet-lite-cli --features train --test train_smoke`): a tiny staged run on the
//! built-in procedural data lowers its Chamfer loss, is killed with SIGKILL once checkpoints exist,
//! resumes from the last one with the same schedule (no duplicated or missing log row), exports to
//! the compact format, and the exported model reconstructs a bundled example image through
//! `tmnet-lite reconstruct`.
#![cfg(feature = "train")]

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;

fn log_rows(run: &Path) -> Vec<(usize, String, f64)> {
    let text = std::fs::read_to_string(run.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let ci = header.iter().position(|h| *h == "cd").unwrap();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].to_string(), f[ci].parse().unwrap())
        })
        .collect()
}

fn checkpoint_step(run: &Path) -> Option<usize> {
    let s = std::fs::read_to_string(run.join("ckpt/state.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&s).ok()?;
    v["global_step"].as_u64().map(|x| x as usize)
}

#[test]
fn train_kill_resume_export_reconstruct() {
    let d = tempdir("train-smoke");
    let run_dir = d.join("run");
    let run_s = run_dir.to_str().unwrap();
    #[rustfmt::skip]
    let tiny = [
        "--data", "synthetic:6", "--schedule", "subnet1:40@2e-3,subnet2:6,subnet3:4",
        "--batch", "4", "--input-size", "64", "--latent", "32", "--head-widths", "48,32,16",
        "--gt-points", "600", "--samples", "600", "--prune-samples", "1500",
        "--ckpt-every", "8", "--val-shapes", "2", "--val-every", "20", "--threads", "2",
    ];

    // 1. Start; SIGKILL once a checkpoint past step 16 exists.
    let mut child = bin().args(["train", "start", "--run-dir", run_s]).args(tiny).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    while checkpoint_step(&run_dir).is_none_or(|s| s < 16) {
        if let Some(st) = child.try_wait().unwrap() {
            panic!("trainer exited before it was killed: {st}");
        }
        assert!(t0.elapsed() < Duration::from_secs(900), "no checkpoint at step 16 after 15 minutes");
        std::thread::sleep(Duration::from_millis(100));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let killed_at = checkpoint_step(&run_dir).unwrap();
    assert!((16..50).contains(&killed_at), "checkpoint at {killed_at}");

    // 2. Resume with the stored schedule to the end.
    let o = run(&["train", "resume", "--run-dir", run_s, "--threads", "2"]);
    assert!(o.status.success(), "resume failed: {}", stderr(&o));
    let rows = log_rows(&run_dir);
    let steps: Vec<usize> = rows.iter().map(|r| r.0).collect();
    assert_eq!(steps, (1..=50).collect::<Vec<_>>(), "log rows must continue exactly after the checkpoint");
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("ckpt/state.json")).unwrap()).unwrap();
    assert_eq!(state["done"], true);
    assert_eq!(state["stages_trained"], 3);
    let kinds: Vec<&str> = rows.iter().map(|r| r.1.as_str()).collect();
    assert_eq!(kinds.iter().filter(|k| **k == "subnet1").count(), 40);
    assert_eq!(kinds.iter().filter(|k| **k == "subnet3").count(), 4);

    // 3. Subnet 1's Chamfer fell (first five steps vs last five), across the kill.
    let s1: Vec<f64> = rows.iter().filter(|r| r.1 == "subnet1").map(|r| r.2).collect();
    let first = s1[..5].iter().sum::<f64>() / 5.0;
    let last = s1[s1.len() - 5..].iter().sum::<f64>() / 5.0;
    let summary = format!("subnet-1 Chamfer: first five steps {first:.4e}, last five {last:.4e}; killed at step {killed_at}");
    eprintln!("{summary}");
    if let Some(report) = std::env::var_os("TMNET_SMOKE_REPORT") {
        // scripts/test.sh prints it (the test harness captures stderr).
        std::fs::write(report, format!("{summary}\n")).unwrap();
    }
    assert!(last < 0.8 * first, "subnet-1 Chamfer did not decrease: {first} -> {last}");

    // 4. Export, inspect, reconstruct a bundled example with the exported model.
    let model = d.join("tiny.tmw");
    let o = run(&["train", "export", "--dtype", "f16", "--run-dir", run_s, "--out", model.to_str().unwrap()]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    let o = run(&["inspect", model.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "inspect failed: {}", stderr(&o));
    let info: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
    assert_eq!(info["config"]["input_size"], 64, "{info}");
    assert_eq!(info["loadable"], true, "{info}");
    let mesh = d.join("chair.obj");
    let img = examples().into_iter().find(|p| p.ends_with("chair.png")).expect("examples/images/chair.png");
    // 50 steps do not make a useful error estimator, so the mesh is the deformation without
    // pruning (every template face); with pruning, a model whose estimates exceed tau everywhere
    // must give a typed error, not an empty mesh.
    let o = run(&["reconstruct", img.to_str().unwrap(), "--model", model.to_str().unwrap(), "-o", mesh.to_str().unwrap(), "--no-prune"]);
    assert!(o.status.success(), "reconstruct failed: {}", stderr(&o));
    let (models, _) = tobj::load_obj(&mesh, &tobj::GPU_LOAD_OPTIONS).unwrap();
    let faces: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    assert_eq!(faces, 5120);
    let pruned = d.join("pruned.obj");
    let o = run(&["reconstruct", img.to_str().unwrap(), "--model", model.to_str().unwrap(), "-o", pruned.to_str().unwrap(), "--tau", "0,0", "--min-samples-per-face", "1"]);
    assert!(!o.status.success() && stderr(&o).contains("removed every face"), "tau 0 must remove every face: {}", stderr(&o));
    assert!(!pruned.exists(), "no output file on error");
    let o = run(&["train", "plot", "--run-dir", run_s]);
    assert!(o.status.success(), "plot failed: {}", stderr(&o));
    assert!(run_dir.join("loss.png").is_file());

    // 5. Append an estimator stage to the finished run; evaluate with oracle pruning.
    let o = run(&["train", "resume", "--run-dir", run_s, "--threads", "2", "--schedule", "subnet1:40@2e-3,subnet2:6,subnet3:4,estimate:4"]);
    assert!(o.status.success(), "estimate stage failed: {}", stderr(&o));
    let log = std::fs::read_to_string(run_dir.join("log.csv")).unwrap();
    let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    let err2 = header.iter().position(|h| *h == "err2").expect("err2 column");
    let est: Vec<&str> = log.lines().filter(|l| l.split(',').nth(1) == Some("estimate")).collect();
    assert_eq!(est.len(), 4, "{log}");
    assert!(est.iter().all(|l| l.split(',').nth(err2).is_some_and(|v| v.parse::<f64>().is_ok_and(|x| x.is_finite() && x >= 0.0))), "{log}");
    let o = run(&["train", "eval", "--run-dir", run_s, "--split", "val", "--oracle", "--stages", "2", "--tau", "0.1,0.05", "--points", "500"]);
    assert!(o.status.success(), "oracle eval failed: {}", stderr(&o));
    assert!(stdout(&o).contains("oracle") && stdout(&o).contains("all"), "{}", stdout(&o));
    let o = run(&["train", "eval", "--run-dir", run_s, "--oracle", "--weights", model.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("--oracle"), "--oracle with --weights must be refused");

    // 6. Warm start: a new run from the exported model file trains its estimators and exports.
    let warm = d.join("warm");
    let warm_s = warm.to_str().unwrap();
    #[rustfmt::skip]
    let o = run(&[
        "train", "start", "--run-dir", warm_s, "--init", model.to_str().unwrap(), "--data", "synthetic:6",
        "--schedule", "estimate:3", "--batch", "2", "--gt-points", "300", "--samples", "300",
        "--prune-samples", "500", "--val-shapes", "2", "--threads", "2", "--frozen-bn",
    ]);
    assert!(o.status.success(), "warm start failed: {}", stderr(&o));
    let cfg = std::fs::read_to_string(warm.join("config.json")).unwrap();
    assert!(cfg.contains("\"init\"") && cfg.contains("\"stages\": 3") && cfg.contains("\"frozen_bn\": true"), "{cfg}");
    let warm_model = d.join("warm.tmw");
    // The default export recalibrates batch norm; a run that never trained the encoder must keep
    // the file's statistics, or the frozen deformation changes.
    let o = run(&["train", "export", "--run-dir", warm_s, "--out", warm_model.to_str().unwrap(), "--dtype", "f32"]);
    assert!(o.status.success(), "warm export failed: {}", stderr(&o));
    assert!(stdout(&o).contains("3 stages"), "{}", stdout(&o));
    assert!(stderr(&o).contains("--recalibrate is skipped"), "{}", stderr(&o));
    let warm_mesh = d.join("warm.obj");
    let o = run(&["reconstruct", img.to_str().unwrap(), "--model", warm_model.to_str().unwrap(), "-o", warm_mesh.to_str().unwrap(), "--no-prune"]);
    assert!(o.status.success(), "reconstruct with the warm-started model failed: {}", stderr(&o));
    // Only the estimators trained: without pruning the mesh is the original model's.
    let positions = |p: &Path| -> Vec<f32> { tobj::load_obj(p, &tobj::GPU_LOAD_OPTIONS).unwrap().0.iter().flat_map(|m| m.mesh.positions.clone()).collect() };
    let (a, b) = (positions(&mesh), positions(&warm_mesh));
    assert_eq!(a.len(), b.len());
    let dmax = a.iter().zip(&b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(dmax < 1e-4, "the warm-started model's deformation moved by {dmax}");
    // A model file whose input does not match the run's flags is refused with the fix.
    let o = run(&["train", "start", "--run-dir", d.join("bad").to_str().unwrap(), "--init", model.to_str().unwrap(), "--data", "synthetic:6", "--input", "points"]);
    assert!(!o.status.success() && stderr(&o).contains("--input images"), "{}", stderr(&o));
}

#[test]
fn a_square_template_points_run_reconstructs_clouds() {
    // The initial-mesh ablation end to end: a TMNet-AE run from the unit square exports a model
    // that carries its template; `reconstruct --points` deforms that grid.
    let d = tempdir("train-square");
    let run_dir = d.join("run");
    let run_s = run_dir.to_str().unwrap();
    #[rustfmt::skip]
    let o = run(&[
        "train", "start", "--run-dir", run_s, "--data", "synthetic:4", "--schedule", "subnet1:4,subnet2:2",
        "--batch", "2", "--latent", "32", "--head-widths", "32,16,8", "--gt-points", "300", "--samples", "300",
        "--prune-samples", "600", "--val-shapes", "2", "--input", "points", "--input-points", "256",
        "--template", "square", "--threads", "2",
    ]);
    assert!(o.status.success(), "square run failed: {}", stderr(&o));
    let model = d.join("square.tmw");
    let o = run(&["train", "export", "--run-dir", run_s, "--out", model.to_str().unwrap()]);
    assert!(o.status.success(), "export failed: {}", stderr(&o));
    let o = run(&["inspect", model.to_str().unwrap(), "--json"]);
    let info: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
    assert_eq!(info["config"]["template"], "embedded", "{info}");
    let cloud = d.join("cloud.xyz");
    let pts: String = (0..400).map(|i| format!("{} {} {}\n", (i as f32 * 0.1).sin() * 0.4, (i as f32 * 0.07).cos() * 0.3, (i % 9) as f32 / 18.0 - 0.25)).collect();
    std::fs::write(&cloud, pts).unwrap();
    let mesh = d.join("square.obj");
    let o = run(&["reconstruct", "--points", cloud.to_str().unwrap(), "--model", model.to_str().unwrap(), "-o", mesh.to_str().unwrap(), "--no-prune"]);
    assert!(o.status.success(), "reconstruct --points failed: {}", stderr(&o));
    let (models, _) = tobj::load_obj(&mesh, &tobj::GPU_LOAD_OPTIONS).unwrap();
    let faces: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    let verts: usize = models.iter().map(|m| m.mesh.positions.len() / 3).sum();
    assert_eq!((verts, faces), (2601, 5000));
}
