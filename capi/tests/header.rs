//! The committed C header must be exactly what the pinned cbindgen generates from the sources.
//!
//! Regenerate it with `TMNET_BLESS=1 cargo test -p tmnet-lite-capi --test header`.

use std::path::{Path, PathBuf};

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn header_path() -> PathBuf {
    crate_dir().join("include").join("tmnet_lite.h")
}

/// The header cbindgen makes from `src/lib.rs` (and the modules it declares) with `cbindgen.toml`,
/// plus the version macros of this crate's version.
fn generate() -> String {
    let dir = crate_dir();
    let mut config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml parses");
    config.after_includes = Some(format!(
        "\n/** Version of the library this header was generated for (see tmnet_version()). */\n\
         #define TMNET_LITE_VERSION \"{}\"\n\
         #define TMNET_LITE_VERSION_MAJOR {}\n\
         #define TMNET_LITE_VERSION_MINOR {}\n\
         #define TMNET_LITE_VERSION_PATCH {}",
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION_MAJOR"),
        env!("CARGO_PKG_VERSION_MINOR"),
        env!("CARGO_PKG_VERSION_PATCH"),
    ));
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src").join("lib.rs"))
        .generate()
        .expect("cbindgen generates the header");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

fn first_difference(a: &str, b: &str) -> String {
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  committed: {x}\n  generated: {y}", i + 1);
        }
    }
    format!("the files differ in length ({} vs {} lines)", a.lines().count(), b.lines().count())
}

#[test]
fn committed_header_matches_the_sources() {
    let generated = generate();
    let path = header_path();
    if std::env::var_os("TMNET_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &generated).expect("write the header");
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    assert!(
        committed == generated,
        "{} is out of date with capi/src ({}).\nRegenerate it: TMNET_BLESS=1 cargo test -p tmnet-lite-capi --test header",
        display(&path),
        first_difference(&committed, &generated)
    );
}

#[test]
fn header_declares_every_entry_point() {
    // Every `#[no_mangle]` function in the sources appears in the generated header.
    let header = generate();
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(crate_dir().join("src")).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap();
        let mut lines = text.lines();
        while let Some(l) = lines.next() {
            if l.trim() == "#[no_mangle]" {
                let decl = lines.next().unwrap_or_default();
                let name = decl
                    .split("fn ")
                    .nth(1)
                    .and_then(|s| s.split('(').next())
                    .unwrap_or_default()
                    .to_string();
                if !header.contains(&format!("{name}(")) {
                    missing.push(name);
                }
            }
        }
    }
    assert!(missing.is_empty(), "missing from the header: {missing:?}");
}

fn display(p: &Path) -> String {
    p.strip_prefix(crate_dir().parent().unwrap()).unwrap_or(p).display().to_string()
}
