#!/usr/bin/env python3
"""Regenerate the embedded TMNet template (sphere2562) from the authors' arrays.

Input: the OBJ export of jnypan/TMNet data/sphere2562.mat (v: 2562x3 float64, f: 5120x3 int32,
0-based in the .mat, 1-based in the OBJ), e.g. /work/shared/reference/sphere2562.obj.

Output (next to this script):
  sphere2562_vertices.f32le  2562*3 float32, little-endian, row-major (x, y, z per vertex)
  sphere2562_faces.u16le     5120*3 uint16,  little-endian, row-major, 0-based (max index 2561)

Usage: python3 core/assets/gen_sphere2562.py [path/to/sphere2562.obj]
Needs only the Python standard library.
"""
import hashlib
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_OBJ = "/work/shared/reference/sphere2562.obj"


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else DEFAULT_OBJ
    verts, faces = [], []
    with open(src) as fh:
        for line in fh:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                verts.append(tuple(float(x) for x in parts[1:4]))
            elif parts[0] == "f":
                faces.append(tuple(int(x.split("/")[0]) - 1 for x in parts[1:4]))
    assert len(verts) == 2562 and len(faces) == 5120, (len(verts), len(faces))
    assert min(min(f) for f in faces) == 0 and max(max(f) for f in faces) == 2561

    # float64 -> float32 with round-to-nearest (struct 'f' packing rounds like numpy astype).
    vbytes = b"".join(struct.pack("<3f", *v) for v in verts)
    fbytes = b"".join(struct.pack("<3H", *f) for f in faces)
    with open(os.path.join(HERE, "sphere2562_vertices.f32le"), "wb") as fh:
        fh.write(vbytes)
    with open(os.path.join(HERE, "sphere2562_faces.u16le"), "wb") as fh:
        fh.write(fbytes)

    # The spec (tmnet-official-code.md section 3) gives sha256 of v as float32-LE and f as int32-LE.
    f_i32 = b"".join(struct.pack("<3i", *f) for f in faces)
    print("sha256 v float32-LE:", hashlib.sha256(vbytes).hexdigest())
    print("sha256 f int32-LE:  ", hashlib.sha256(f_i32).hexdigest())
    print("sha256 f uint16-LE: ", hashlib.sha256(fbytes).hexdigest())


if __name__ == "__main__":
    main()
