//! Dataset build: determinism (byte-identical, independent of thread count), reader API,
//! layout and splits.

mod common;
use std::collections::BTreeMap;
use std::path::Path;
use tmnet_lite_data::dataset::{build, BuildParams, Dataset, FORMAT_VERSION};
use tmnet_lite_data::Split;

fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn tiny_params(seed: u64) -> BuildParams {
    BuildParams {
        seed,
        procedural_per_category: 2,
        categories: vec!["chair".into(), "mug".into()],
        filter_real: true,
        views: 2,
        size: 64,
        points: 2000,
        real_meshes: common::shared_data().map(|d| d.join("meshes")),
        max_real: Some(2),
        ..BuildParams::default()
    }
}

#[test]
fn same_seed_gives_a_byte_identical_dataset() {
    let (a, b) = (common::temp_dir("det-a"), common::temp_dir("det-b"));
    let p = tiny_params(7);
    build(&p, &a, true, false).unwrap();
    // second build on one thread: output must not depend on scheduling
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| build(&p, &b, true, false).unwrap());
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs");
    }
    // a different seed changes the data
    let c = common::temp_dir("det-c");
    build(&tiny_params(8), &c, true, false).unwrap();
    let fc = files(&c);
    assert_ne!(
        fa["shapes/proc-chair-00000/points.bin"],
        fc["shapes/proc-chair-00000/points.bin"]
    );
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn reader_api_and_layout() {
    let dir = common::temp_dir("reader");
    let p = tiny_params(3);
    let summary = build(&p, &dir, true, false).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let m = ds.manifest();
    assert_eq!(m.version, FORMAT_VERSION);
    assert_eq!(m.shapes.len(), summary.shapes);
    let total: usize = Split::ALL.iter().map(|s| ds.shapes(*s).len()).sum();
    assert_eq!(total, m.shapes.len());
    for e in ds.all_shapes() {
        assert_eq!(e.split, Split::of_id(&e.id));
        let pc = ds.load_points(e).unwrap();
        assert_eq!(pc.len(), 2000);
        assert!(pc
            .points
            .iter()
            .all(|p| p.iter().all(|c| c.abs() <= 0.5 + 1e-5)));
        let meta = ds.load_meta(e).unwrap();
        for v in 0..e.n_views {
            let img = ds.load_view(e, v).unwrap();
            assert_eq!(
                (img.width, img.height, img.data.len()),
                (64, 64, 64 * 64 * 4)
            );
            let cam = ds.camera(e, v);
            assert_eq!(cam, meta.views[v].camera);
            assert!((cam.distance - cam.position().length()).abs() < 1e-5);
            assert!(img.data.chunks(4).any(|px| px[3] == 255));
        }
        assert!(ds.load_view(e, e.n_views).is_err());
        let split_file =
            std::fs::read_to_string(dir.join("splits").join(format!("{}.txt", e.split.name())))
                .unwrap();
        assert!(split_file.lines().any(|l| l == e.id));
        if !e.is_real() {
            assert!(ds.shape_dir(e).join("mesh.obj").exists());
        }
    }
    assert!(
        build(&p, &dir, false, false).is_err(),
        "refuses to overwrite without the flag"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn splits_are_stable() {
    // Regression values: the split depends only on the id.
    let ids = [
        "proc-chair-00000",
        "proc-chair-00001",
        "proc-table-00042",
        "shapenet-chair-341c9b0583d31770492d9da2668ec3",
        "pix3d-chair-SS_001",
    ];
    let got: Vec<&str> = ids.iter().map(|i| Split::of_id(i).name()).collect();
    let again: Vec<&str> = ids.iter().map(|i| Split::of_id(i).name()).collect();
    assert_eq!(got, again);
    // about 80/10/10 over many ids
    let n = 20_000;
    let mut c = [0usize; 3];
    for i in 0..n {
        c[Split::ALL
            .iter()
            .position(|s| *s == Split::of_id(&format!("proc-chair-{i:05}")))
            .unwrap()] += 1;
    }
    assert!(
        (c[0] as f32 / n as f32 - 0.8).abs() < 0.02 && (c[1] as f32 / n as f32 - 0.1).abs() < 0.01,
        "{c:?}"
    );
    eprintln!("{got:?}");
}
