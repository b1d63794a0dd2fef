#!/usr/bin/env bash
# Counts the public API of the core crate (`tmnet-lite`, lib `tmnet_lite`) as rustdoc sees it, with
# the default features (`std`; not `testing`, not `internals`) unless cargo arguments are given,
# and prints the total and a breakdown by the top-level module whose source file defines each item.
#
# Needs a nightly toolchain (rustdoc's JSON output is unstable) and python3. Usage:
#   bash scripts/public-items.sh [--list] [-- extra cargo args, e.g. --features internals]
# `--list` also prints every counted item's path. CARGO_TARGET_DIR is honoured.
#
# What is counted (one count per rustdoc item id, however many paths reach it):
# * the walk starts at the crate root module and follows `module.items`; a `pub use` re-export is
#   followed to its target (an item re-exported from a non-public module is inlined by rustdoc and
#   appears in place); a glob re-export is followed into the module it names;
# * an item is counted when its `visibility` is "public" and it is reachable by that walk: modules
#   (not the root), structs, enums, unions, traits, functions, constants, statics, type aliases,
#   macros, public struct fields, and the associated functions, constants and types of inherent
#   impls (`impl Type { pub fn .. }`) of reachable structs, enums and unions;
# * not counted: the `use` items themselves, enum variants and trait items (rustdoc gives them
#   visibility "default": they belong to their enum or trait), trait impls (`impl Display for ..`,
#   derives, blanket and auto-trait impls) and their items, and anything in another crate;
# * the module of an item is the first path component of its source file below `core/src/`
#   (`kernels/gemm.rs` -> `kernels`; `lib.rs` -> `(root)`), so a type defined in `engine.rs` and
#   re-exported at the root counts under `engine` before and after it became reachable only through
#   the root.
set -euo pipefail
cd "$(dirname "$0")/.."
LIST=0
if [ "${1:-}" = "--list" ]; then LIST=1; shift; fi
if [ "${1:-}" = "--" ]; then shift; fi
TARGET="${CARGO_TARGET_DIR:-$(pwd)/target}"
cargo +nightly rustdoc -q -p tmnet-lite --lib "$@" -- -Z unstable-options --output-format json
JSON="$TARGET/doc/tmnet_lite.json"
LIST=$LIST CARGO_ARGS="$*" python3 - "$JSON" <<'EOF'
import json, os, sys
from collections import Counter

doc = json.load(open(sys.argv[1]))
index = doc["index"]
root = index[str(doc["root"])]
counted, seen = {}, set()


def kind(item):
    (k,) = item["inner"].keys()
    return k


def module_of(item):
    span = item.get("span") or {}
    f = span.get("filename", "")
    rel = f.split("src/", 1)[1] if "src/" in f else f
    top = rel.split("/", 1)[0]
    return "(root)" if top == "lib.rs" else top.removesuffix(".rs")


def count(item, path):
    if item["visibility"] == "public" and item["id"] not in counted:
        counted[item["id"]] = (module_of(item), kind(item), path)


def walk(item_id, path):
    item = index.get(str(item_id))
    if item is None or item["crate_id"] != 0 or item["id"] in seen:
        return
    seen.add(item["id"])
    k = kind(item)
    inner = item["inner"][k]
    here = f"{path}::{item['name']}" if item.get("name") and item is not root else path
    if k == "use":
        if inner.get("id") is not None:
            if inner["is_glob"]:
                target = index.get(str(inner["id"]))
                if target is not None and kind(target) == "module":
                    for child in target["inner"]["module"]["items"]:
                        walk(child, path)
            else:
                walk(inner["id"], path)
        return
    if item is not root:
        count(item, here)
    if k == "module":
        for child in inner["items"]:
            walk(child, here)
    elif k == "struct":
        fields = inner["kind"].get("plain", {}).get("fields", []) if isinstance(inner["kind"], dict) else []
        tuple_fields = inner["kind"].get("tuple", []) if isinstance(inner["kind"], dict) else []
        for f in list(fields) + [f for f in tuple_fields if f is not None]:
            fi = index.get(str(f))
            if fi is not None:
                count(fi, f"{here}.{fi['name']}")
        impls(inner["impls"], here)
    elif k in ("enum", "union"):
        impls(inner["impls"], here)


def impls(ids, here):
    for i in ids:
        imp = index.get(str(i))
        if imp is None or imp["inner"]["impl"]["trait"] is not None:
            continue
        for a in imp["inner"]["impl"]["items"]:
            ai = index.get(str(a))
            if ai is not None:
                count(ai, f"{here}::{ai['name']}")


walk(doc["root"], "tmnet_lite")
by_module = Counter(m for m, _, _ in counted.values())
by_kind = Counter(k for _, k, _ in counted.values())
features = os.environ.get("CARGO_ARGS") or "default features"
print(f"public items reachable from tmnet_lite ({features}): {len(counted)}")
print("by module (source file under core/src/):")
for m, n in sorted(by_module.items(), key=lambda kv: (-kv[1], kv[0])):
    print(f"  {m:<12} {n:>4}")
print("by kind: " + ", ".join(f"{k} {n}" for k, n in sorted(by_kind.items(), key=lambda kv: (-kv[1], kv[0]))))
if os.environ.get("LIST") == "1":
    for m, k, p in sorted(counted.values(), key=lambda t: t[2]):
        print(f"{m:<12} {k:<12} {p}")
EOF
