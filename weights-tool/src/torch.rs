//! `torch.save` files: the legacy stream (PyTorch <= 1.5, or `_use_new_zipfile_serialization=False`)
//! and the zip archive (PyTorch >= 1.6). Both hold a pickled object whose tensors name storages by
//! persistent id; the storages' bytes follow the pickles (legacy) or are archive members (zip).
#![forbid(unsafe_code)]

use std::collections::{BTreeMap, BTreeSet, HashMap};

use crate::error::{ibail, ierr, Result};
use crate::pickle::{unpickle, Obj, StorageRef, TensorRef, Unpickled, Value};
use crate::tensor::{SourceFormat, StateDict, Tensor, TensorDType};
use crate::zip::ZipArchive;

/// The legacy format's magic number (a pickled Python int).
pub const LEGACY_MAGIC: u128 = 0x1950a86a20f9469cfc6c;
/// The legacy format's protocol version (the second pickle).
pub const LEGACY_PROTOCOL: i64 = 1001;
/// Most tensors accepted in one state dict.
pub const MAX_TENSORS: usize = 1 << 16;
/// Largest single tensor, in elements.
pub const MAX_ELEMENTS: u64 = 1 << 31;

/// Whether `bytes` starts like a legacy torch file: PROTO 2, LONG1 of 10 bytes equal to the magic.
pub fn looks_legacy(bytes: &[u8]) -> bool {
    bytes.len() >= 14 && bytes[0] == 0x80 && bytes[2] == 0x8a && bytes[3] == 10 && {
        let mut m = [0u8; 16];
        m[..10].copy_from_slice(&bytes[4..14]);
        u128::from_le_bytes(m) == LEGACY_MAGIC
    }
}

fn big_int(p: &Unpickled, v: Value) -> Option<u128> {
    match v {
        Value::Int(i) if i >= 0 => Some(i as u128),
        _ => match p.obj(v)? {
            Obj::BigInt(b) if b.len() <= 16 && b.last().is_none_or(|&x| x & 0x80 == 0) => {
                let mut m = [0u8; 16];
                m[..b.len()].copy_from_slice(b);
                Some(u128::from_le_bytes(m))
            }
            _ => None,
        },
    }
}

/// Read a legacy `torch.save` stream.
pub fn read_legacy(bytes: &[u8]) -> Result<StateDict> {
    let mut pos = 0usize;
    fn next(bytes: &[u8], pos: &mut usize, what: &str) -> Result<Unpickled> {
        let p = unpickle(&bytes[*pos..], *pos, what)?;
        *pos += p.len;
        Ok(p)
    }
    let magic = next(bytes, &mut pos, "legacy magic-number pickle")?;
    if big_int(&magic, magic.root) != Some(LEGACY_MAGIC) {
        ibail!(UnknownFormat, "not a legacy torch file: the first pickle is {}, not the magic number 0x1950a86a20f9469cfc6c", magic.describe(magic.root));
    }
    let proto = next(bytes, &mut pos, "legacy protocol-version pickle")?;
    match proto.root {
        Value::Int(LEGACY_PROTOCOL) => {}
        v => ibail!(Unsupported, "legacy torch file has protocol version {} (only 1001 is known)", proto.describe(v)),
    }
    let sys = next(bytes, &mut pos, "legacy sys_info pickle")?;
    if let Some(items) = sys.dict(sys.root) {
        for &(k, v) in items {
            if sys.str(k) == Some("little_endian") && v == Value::Bool(false) {
                ibail!(Unsupported, "legacy torch file was written on a big-endian machine (sys_info little_endian = False)");
            }
        }
    }
    let obj_at = pos;
    let obj = next(bytes, &mut pos, "state_dict pickle")?;
    let keys_at = pos;
    let keys = next(bytes, &mut pos, "storage-key list pickle")?;
    let Some(key_list) = keys.seq(keys.root) else {
        ibail!(Format, "legacy torch file: the pickle at offset {} is {}, not the list of storage keys", keys_at, keys.describe(keys.root))
    };
    // Root storages referenced by the object: key -> (dtype, numel).
    let mut declared: HashMap<String, (TensorDType, u64)> = HashMap::new();
    for o in &obj.arena {
        if let Obj::Storage(s) = o {
            let e = declared.entry(s.key.clone()).or_insert((s.dtype, s.numel));
            if e.0 != s.dtype {
                ibail!(Format, "storage '{}' is declared both as {} and {}", s.key, e.0.name(), s.dtype.name());
            }
        }
    }
    let mut data: HashMap<String, &[u8]> = HashMap::new();
    for &k in key_list {
        let key = match k {
            Value::Int(i) => i.to_string(),
            _ => keys.str(k).ok_or_else(|| ierr!(Format, "legacy storage-key list entry is {}, not a string", keys.describe(k)))?.to_owned(),
        };
        if pos + 8 > bytes.len() {
            ibail!(Truncated, "storage '{}': its element count at offset {} lies beyond the end of the file ({} bytes)", key, pos, bytes.len());
        }
        let n = i64::from_le_bytes(bytes[pos..pos + 8].try_into().unwrap_or([0; 8]));
        let Some(&(dtype, numel)) = declared.get(&key) else {
            ibail!(Format, "storage '{}' (offset {}) is listed but no tensor references it, so its element type is unknown", key, pos)
        };
        if n < 0 || n as u64 != numel {
            ibail!(Format, "storage '{}' at offset {} has {} elements but the pickle declares {}", key, pos, n, numel);
        }
        let nbytes = (n as u64).checked_mul(dtype.size() as u64);
        let start = pos + 8;
        match nbytes.and_then(|b| (start as u64).checked_add(b)) {
            Some(end) if end <= bytes.len() as u64 => {
                data.insert(key, &bytes[start..end as usize]);
                pos = end as usize;
            }
            _ => ibail!(
                Truncated,
                "storage '{}' declares {} elements of {} at offset {} but only {} bytes remain",
                key,
                n,
                dtype.name(),
                start,
                bytes.len().saturating_sub(start)
            ),
        }
    }
    let mut sd = StateDict::new(SourceFormat::TorchLegacy);
    if pos != bytes.len() {
        sd.notes.push(format!("{} trailing bytes after the last storage were ignored", bytes.len() - pos));
    }
    build_state_dict(&obj, obj_at, &data, bytes.len(), &mut sd)?;
    Ok(sd)
}

/// Read a zip `torch.save` archive.
pub fn read_zip(bytes: &[u8]) -> Result<StateDict> {
    let z = ZipArchive::parse(bytes)?;
    let pkl: Vec<&crate::zip::ZipEntry> = z
        .entries
        .iter()
        .filter(|e| e.name == "data.pkl" || (e.name.ends_with("/data.pkl") && e.name.matches('/').count() == 1))
        .collect();
    let pkl = match pkl.as_slice() {
        [one] => *one,
        [] => ibail!(Format, "zip archive has no '<name>/data.pkl' member: not a torch.save file"),
        many => ibail!(Format, "zip archive has {} data.pkl members", many.len()),
    };
    let prefix = &pkl.name[..pkl.name.len() - "data.pkl".len()];
    if let Some(bo) = z.entry(&format!("{prefix}byteorder")) {
        let b = z.data(bo)?;
        if b != b"little" {
            ibail!(Unsupported, "torch archive byteorder is {:?}; only little-endian archives are supported", String::from_utf8_lossy(b));
        }
    }
    let pbytes = z.data(pkl).map_err(|e| e.context(format!("zip entry '{}'", pkl.name)))?;
    let what = format!("zip entry '{}'", pkl.name);
    let obj = unpickle(pbytes, pkl.offset, &what)?;
    let mut data: HashMap<String, &[u8]> = HashMap::new();
    for o in &obj.arena {
        if let Obj::Storage(s) = o {
            if data.contains_key(&s.key) {
                continue;
            }
            let name = format!("{prefix}data/{}", s.key);
            let Some(e) = z.entry(&name) else {
                ibail!(MissingKey, "storage '{}' has no archive member '{}'", s.key, name)
            };
            data.insert(s.key.clone(), z.data(e)?);
        }
    }
    let mut sd = StateDict::new(SourceFormat::TorchZip);
    build_state_dict(&obj, pkl.offset, &data, bytes.len(), &mut sd)?;
    Ok(sd)
}

/// Where the dict of tensors sits inside the pickled object.
fn find_tensor_dict(p: &Unpickled, root: Value, notes: &mut Vec<String>) -> Result<Value> {
    let is_tensor = |v: Value| matches!(p.obj(v), Some(Obj::Tensor(_)));
    let Some(top) = p.dict(root) else {
        ibail!(Format, "the pickled object is {}, not a state_dict (a dict of tensors)", p.describe(root))
    };
    if top.is_empty() || top.iter().any(|&(_, v)| is_tensor(v)) {
        return Ok(root);
    }
    // A training checkpoint: {'state_dict': {...}, 'epoch': ..., 'optimizer': {...}}.
    let mut candidates = Vec::new();
    for &(k, v) in top {
        if let Some(d) = p.dict(v) {
            if !d.is_empty() && d.iter().all(|&(_, x)| is_tensor(x) || matches!(x, Value::None)) {
                candidates.push((p.str(k).unwrap_or("?").to_owned(), v));
            }
        }
    }
    let preferred = ["state_dict", "model_state_dict", "model", "network", "net", "module"];
    let pick = preferred.iter().find_map(|want| candidates.iter().find(|(k, _)| k == want)).or(if candidates.len() == 1 { candidates.first() } else { None });
    match pick {
        Some((k, v)) => {
            let others: Vec<String> = top.iter().filter_map(|&(kk, _)| p.str(kk)).filter(|s| s != k).map(String::from).collect();
            notes.push(format!("checkpoint is a dict; using its '{}' entry as the state_dict (ignored: {})", k, others.join(", ")));
            Ok(*v)
        }
        None => {
            let keys: Vec<&str> = top.iter().filter_map(|&(k, _)| p.str(k)).take(12).collect();
            ibail!(Format, "the pickled dict holds no tensors and no single nested state_dict (its keys: {})", keys.join(", "))
        }
    }
}

fn build_state_dict(p: &Unpickled, pickle_at: usize, data: &HashMap<String, &[u8]>, file_len: usize, sd: &mut StateDict) -> Result<()> {
    let dict_v = find_tensor_dict(p, p.root, &mut sd.notes)?;
    let Some(items) = p.dict(dict_v) else {
        ibail!(Format, "state_dict is not a dict")
    };
    if items.len() > MAX_TENSORS {
        ibail!(LimitExceeded, "state_dict has {} entries (limit {})", items.len(), MAX_TENSORS);
    }
    // Output budget: views may repeat a storage (shared storages), but never without bound.
    let budget = (file_len as u64).saturating_mul(8).saturating_add(64 << 20);
    let mut produced = 0u64;
    let mut users: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut locations: BTreeSet<String> = BTreeSet::new();
    let mut skipped = Vec::new();
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::new();
    for &(k, v) in items {
        let Some(name) = p.str(k) else {
            ibail!(Format, "state_dict (pickle at offset {}) has a key that is {}, not a string", pickle_at, p.describe(k))
        };
        let t = match p.obj(v) {
            Some(Obj::Tensor(t)) => t,
            _ => {
                skipped.push(format!("{name} ({})", p.describe(v)));
                continue;
            }
        };
        let Some(Obj::Storage(s)) = p.arena.get(t.storage as usize) else {
            ibail!(Format, "key '{}': tensor without a storage", name)
        };
        locations.insert(s.location.clone());
        let bytes = data.get(&s.key).copied().ok_or_else(|| ierr!(MissingKey, "key '{}': storage '{}' has no data", name, s.key))?;
        // Checked before anything is allocated: views may repeat a storage, but not without bound.
        let nbytes = t.size.iter().try_fold(s.dtype.size() as u64, |a, &d| a.checked_mul(d)).unwrap_or(u64::MAX);
        produced = produced.saturating_add(nbytes);
        if produced > budget {
            ibail!(LimitExceeded, "key '{}': the tensors' views add up to more than {} bytes for a {}-byte file", name, budget, file_len);
        }
        let tensor = gather(name, s, t, bytes)?;
        users.entry(s.key.clone()).or_default().push(name.to_owned());
        if !seen.insert(name.to_owned()) {
            ibail!(Format, "key '{}' appears twice in the state_dict", name);
        }
        sd.tensors.push((name.to_owned(), tensor));
    }
    sd.notes.extend(shared_storage_notes(&users));
    let locs: Vec<&str> = locations.iter().map(|s| s.as_str()).filter(|l| *l != "cpu").collect();
    if !locs.is_empty() {
        sd.notes.push(format!("storages were saved on {} (location ignored)", locs.join(", ")));
    }
    if !skipped.is_empty() {
        sd.notes.push(format!("non-tensor entries skipped: {}", skipped.join(", ")));
    }
    strip_module_prefix(sd);
    Ok(())
}

/// Describe storages used by several tensors. Aliased modules (the authors' subnet-2 checkpoint has
/// `estimate2 = estimate`) share every storage under two prefixes; those are summarized per prefix set.
fn shared_storage_notes(users: &BTreeMap<String, Vec<String>>) -> Vec<String> {
    let mut by_prefixes: BTreeMap<Vec<String>, usize> = BTreeMap::new();
    let mut single = Vec::new();
    for (key, names) in users.iter().filter(|(_, n)| n.len() > 1) {
        // Longest common suffix made of whole dot-separated components.
        let parts: Vec<Vec<&str>> = names.iter().map(|n| n.split('.').collect()).collect();
        let mut k = 0;
        while parts.iter().all(|p| p.len() > k + 1) && parts.iter().all(|p| p[p.len() - 1 - k] == parts[0][parts[0].len() - 1 - k]) {
            k += 1;
        }
        if k == 0 {
            single.push(format!("storage '{}' is shared by {} tensors: {}", key, names.len(), names.join(", ")));
            continue;
        }
        let prefixes: Vec<String> = parts.iter().map(|p| p[..p.len() - k].join(".")).collect();
        *by_prefixes.entry(prefixes).or_default() += 1;
    }
    let mut out: Vec<String> = by_prefixes
        .into_iter()
        .map(|(p, n)| {
            let list = p.iter().map(|x| format!("{x}.*")).collect::<Vec<_>>().join(" and ");
            format!("{n} storage(s) are shared by {list} (aliased modules: the same tensors under {} names)", p.len())
        })
        .collect();
    let cap = 16;
    let extra = single.len().saturating_sub(cap);
    out.extend(single.into_iter().take(cap));
    if extra > 0 {
        out.push(format!("... and {extra} more shared storages"));
    }
    out
}

/// `nn.DataParallel` checkpoints prefix every key with `module.`.
pub(crate) fn strip_module_prefix(sd: &mut StateDict) {
    if !sd.tensors.is_empty() && sd.tensors.iter().all(|(n, _)| n.starts_with("module.")) {
        for (n, _) in &mut sd.tensors {
            *n = n["module.".len()..].to_owned();
        }
        sd.notes.push("stripped the 'module.' prefix (nn.DataParallel) from every key".into());
    }
}

/// Copy a (possibly strided, offset, shared) view of a storage into C-contiguous bytes.
fn gather(name: &str, s: &StorageRef, t: &TensorRef, storage: &[u8]) -> Result<Tensor> {
    let es = s.dtype.size();
    // A legacy storage view is a window [offset, offset + size) of its root storage.
    let (base, avail) = match &s.view {
        Some((_, off, size)) => match off.checked_add(*size) {
            Some(end) if end <= s.numel => (*off, *size),
            _ => ibail!(Format, "key '{}': storage view [{}, +{}) exceeds its root storage '{}' of {} elements", name, off, size, s.key, s.numel),
        },
        None => (0, s.numel),
    };
    if (storage.len() as u64) < s.numel.saturating_mul(es as u64) {
        ibail!(
            Truncated,
            "key '{}': storage '{}' holds {} bytes but declares {} elements of {}",
            name,
            s.key,
            storage.len(),
            s.numel,
            s.dtype.name()
        );
    }
    let mut numel: u64 = 1;
    for &d in &t.size {
        numel = numel.checked_mul(d).filter(|&n| n <= MAX_ELEMENTS).ok_or_else(|| {
            ierr!(LimitExceeded, "key '{}': shape {:?} has more than {} elements", name, t.size, MAX_ELEMENTS)
        })?;
    }
    let shape: Vec<usize> = t.size.iter().map(|&d| d as usize).collect();
    if numel == 0 {
        return Ok(Tensor { shape, dtype: s.dtype, data: Vec::new() });
    }
    // Highest element index the view touches.
    let mut last = t.offset;
    for (&d, &st) in t.size.iter().zip(&t.stride) {
        last = (d - 1).checked_mul(st).and_then(|x| last.checked_add(x)).ok_or_else(|| ierr!(Format, "key '{}': strides {:?} overflow", name, t.stride))?;
    }
    if last >= avail {
        ibail!(
            Format,
            "key '{}': view (offset {}, size {:?}, stride {:?}) reaches element {} of storage '{}' which has {}",
            name,
            t.offset,
            t.size,
            t.stride,
            last,
            s.key,
            avail
        );
    }
    let storage = &storage[(base as usize) * es..((base + avail) as usize) * es];
    // C-contiguous strides?
    let mut want = 1u64;
    let mut contiguous = true;
    for (&d, &st) in t.size.iter().zip(&t.stride).rev() {
        if d != 1 && st != want {
            contiguous = false;
        }
        want = want.saturating_mul(d);
    }
    let start = t.offset as usize * es;
    let data = if contiguous {
        storage[start..start + numel as usize * es].to_vec()
    } else {
        let mut out = Vec::with_capacity(numel as usize * es);
        let rank = t.size.len();
        let mut idx = vec![0u64; rank];
        for _ in 0..numel {
            let e = t.offset + idx.iter().zip(&t.stride).map(|(&i, &s)| i * s).sum::<u64>();
            let b = e as usize * es;
            out.extend_from_slice(&storage[b..b + es]);
            for i in (0..rank).rev() {
                idx[i] += 1;
                if idx[i] < t.size[i] {
                    break;
                }
                idx[i] = 0;
            }
        }
        out
    };
    Ok(Tensor { shape, dtype: s.dtype, data })
}
