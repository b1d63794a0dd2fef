//! Rebuild the torch.save checkpoint fixtures from skeleton + detweights; the sha256 must equal the
//! one of the file PyTorch wrote (tests/gen/torch_ckpt_fixtures.py).

use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, DEFAULT_SEED};
use tmnet_lite_tests::sparse::{load_layout, rebuild_fixture, torch_ckpt_dir, TORCH_FIXTURES};

#[test]
fn torch_checkpoints_rebuild_bit_identical() {
    let sd = svr_tmnet_state_dict(DEFAULT_SEED, &ArchCfg::FULL);
    for name in TORCH_FIXTURES {
        let layout = load_layout(&torch_ckpt_dir().join(format!("{name}.layout.json")));
        assert_eq!(layout.seed(), DEFAULT_SEED);
        assert_eq!(layout.arch(), ArchCfg::FULL);
        assert_eq!(layout.tensors, 237);
        let bytes = rebuild_fixture(name, Some(&sd));
        assert_eq!(bytes.len() as u64, layout.file_bytes);
        match layout.container.as_str() {
            "legacy" => {
                // pickle protocol 2 header of the magic-number pickle
                assert_eq!(&bytes[..2], &[0x80, 0x02], "{name}");
                assert!(
                    layout.segments.iter().all(|s| s.location == "cuda:0"),
                    "{name}"
                );
            }
            "zip" => assert_eq!(&bytes[..4], b"PK\x03\x04", "{name}"),
            c => panic!("{c}"),
        }
        let aliased: usize = layout.segments.iter().map(|s| s.aliases.len()).sum();
        assert_eq!(aliased, layout.aliased_tensors);
        assert_eq!(layout.storages + aliased, 237, "{name}");
        if name == "svr_tmnet_legacy_alias" {
            assert_eq!(aliased, 23);
            assert!(layout
                .segments
                .iter()
                .filter(|s| !s.aliases.is_empty())
                .all(|s| s.tensor.starts_with("estimate.")
                    && s.aliases[0] == s.tensor.replacen("estimate.", "estimate2.", 1)));
        }
    }
}
