"""Fixture bundle writer: <name>.json (index) + <name>.bin (concatenated little-endian arrays).

Index format (read by tests/src/golden.rs):
{
  "format": "tmnet-lite-bundle-v1",
  "blob": "<name>.bin", "blob_bytes": N, "blob_sha256": "...",
  "generator": "tests/gen/<script>.py", "meta": {...free-form JSON...},
  "tensors": [ {"name": str, "dtype": "f32"|"i64"|"i32"|"u8", "shape": [..], "offset": bytes,
                "nbytes": bytes, "sha256": hex of those bytes}, ... ]      (in blob order)
}
Arrays are C-order, little-endian, 8-byte aligned in the blob (zero padding between them).
"""
import hashlib
import json
import os

import numpy as np

DT = {np.dtype(np.float32): "f32", np.dtype(np.int64): "i64", np.dtype(np.int32): "i32",
      np.dtype(np.uint8): "u8"}


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def write_bundle(directory, name, arrays, meta, generator):
    """arrays: list of (name, ndarray) -- order kept."""
    os.makedirs(directory, exist_ok=True)
    blob = bytearray()
    entries = []
    for tname, a in arrays:
        a = np.ascontiguousarray(a)
        if a.dtype == np.bool_:
            a = a.astype(np.uint8)
        if a.dtype not in DT:
            raise TypeError("%s: unsupported dtype %s" % (tname, a.dtype))
        b = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        while len(blob) % 8:
            blob.append(0)
        entries.append({"name": tname, "dtype": DT[a.dtype], "shape": list(a.shape), "offset": len(blob),
                        "nbytes": len(b), "sha256": hashlib.sha256(b).hexdigest()})
        blob += b
    with open(os.path.join(directory, name + ".bin"), "wb") as f:
        f.write(bytes(blob))
    index = {"format": "tmnet-lite-bundle-v1", "blob": name + ".bin", "blob_bytes": len(blob),
             "blob_sha256": hashlib.sha256(bytes(blob)).hexdigest(), "generator": generator,
             "meta": _clean(meta), "tensors": entries}
    with open(os.path.join(directory, name + ".json"), "w") as f:
        json.dump(index, f, indent=1, sort_keys=False)
        f.write("\n")
    return index
