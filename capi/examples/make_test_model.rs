//! Write the small random-weights test model of the C tests (see `tests/support/model.rs`):
//! `cargo run -p tmnet-lite-capi --example make_test_model -- out.tmw`.

#[path = "../tests/support/mod.rs"]
mod support;

fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| {
        eprintln!("usage: make_test_model OUT.tmw");
        std::process::exit(2)
    });
    let bytes = support::model::bytes();
    if let Err(e) = std::fs::write(&out, &bytes) {
        eprintln!("make_test_model: cannot write {out}: {e}");
        std::process::exit(1);
    }
    println!("wrote {out} ({} bytes)", bytes.len());
}
