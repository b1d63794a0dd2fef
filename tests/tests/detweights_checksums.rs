//! Rust detweights == Python detweights, bit for bit (per-tensor sha256 lists written by
//! tests/gen/detweights.py).

use tmnet_lite_tests::checksums::{read_checksum_tsv, sha256_hex, shape_string, tsv_comments};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, DEFAULT_SEED};

fn header_field<'a>(comments: &'a [String], key: &str) -> &'a str {
    comments
        .iter()
        .flat_map(|c| c.split_whitespace())
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in header"))
}

#[test]
fn detweights_match_python_checksums() {
    let dir = tmnet_lite_tests::fixtures_dir().join("detweights");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.retain(|p| p.extension().is_some_and(|e| e == "tsv"));
    files.sort();
    assert!(
        files.len() >= 4,
        "expected checksum lists in {}",
        dir.display()
    );
    let mut saw_default_full = false;
    for path in &files {
        let comments = tsv_comments(path);
        let seed =
            u64::from_str_radix(header_field(&comments, "seed").trim_start_matches("0x"), 16)
                .unwrap();
        let cfg = ArchCfg {
            enc_width: header_field(&comments, "enc_width").parse().unwrap(),
            latent: header_field(&comments, "latent").parse().unwrap(),
        };
        saw_default_full |= seed == DEFAULT_SEED && cfg == ArchCfg::FULL;
        let rows = read_checksum_tsv(path);
        let sd = svr_tmnet_state_dict(seed, &cfg);
        assert_eq!(rows.len(), sd.len(), "{}: tensor count", path.display());
        let mut bad = Vec::new();
        for (row, t) in rows.iter().zip(&sd) {
            let got = (
                t.name.as_str(),
                shape_string(&t.shape),
                t.dtype().name(),
                sha256_hex(&t.le_bytes()),
            );
            let want = (
                row.name.as_str(),
                row.shape.clone(),
                row.dtype.as_str(),
                row.sha256.clone(),
            );
            if got != want {
                bad.push(format!("{got:?} != {want:?}"));
            }
        }
        assert!(
            bad.is_empty(),
            "{}: {} mismatches:\n{}",
            path.display(),
            bad.len(),
            bad.join("\n")
        );
    }
    assert!(
        saw_default_full,
        "no checksum list for the full arch with DEFAULT_SEED"
    );
}

#[test]
fn detweights_are_seed_sensitive() {
    let a = svr_tmnet_state_dict(1, &ArchCfg::SMALL);
    let b = svr_tmnet_state_dict(2, &ArchCfg::SMALL);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        let fixed = x.name.ends_with(".num_batches_tracked")
            || [
                "decoder.0.conv4.bias",
                "estimate.conv4.bias",
                "estimate2.conv4.bias",
            ]
            .contains(&x.name.as_str());
        assert_eq!(x == y, fixed, "{}", x.name);
    }
}
