// Binary glTF 2.0 (GLB) from the engine's arrays: one mesh, one triangle primitive with POSITION
// (float32 xyz) and uint32 indices. No normals: glTF viewers compute flat normals when they are
// absent (glTF 2.0, section 3.7.2.1). The container only; the geometry is the engine's.

const GLB_MAGIC = 0x46546c67; // "glTF"
const CHUNK_JSON = 0x4e4f534a; // "JSON"
const CHUNK_BIN = 0x004e4942; // "BIN\0"

const pad4 = (n) => (n + 3) & ~3;

/** GLB bytes for `positions` (Float32Array, xyz) and `indices` (Uint32Array, three per face). */
export function writeGlb(positions, indices, { name = "tmnet-lite mesh", generator = "tmnet-lite web demo" } = {}) {
  if (positions.length % 3 || indices.length % 3) throw new Error("positions and indices must come in triples");
  const nv = positions.length / 3;
  const min = [Infinity, Infinity, Infinity];
  const max = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < positions.length; i++) {
    const c = i % 3;
    if (positions[i] < min[c]) min[c] = positions[i];
    if (positions[i] > max[c]) max[c] = positions[i];
  }
  if (nv === 0) min.fill(0), max.fill(0);
  const posBytes = positions.length * 4;
  const idxBytes = indices.length * 4;
  const json = {
    asset: { version: "2.0", generator },
    scene: 0,
    scenes: [{ nodes: [0] }],
    nodes: [{ mesh: 0, name }],
    meshes: [{ name, primitives: [{ attributes: { POSITION: 0 }, indices: 1, mode: 4 }] }],
    buffers: [{ byteLength: posBytes + idxBytes }],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: posBytes, target: 34962 },
      { buffer: 0, byteOffset: posBytes, byteLength: idxBytes, target: 34963 },
    ],
    accessors: [
      { bufferView: 0, componentType: 5126, count: nv, type: "VEC3", min, max },
      { bufferView: 1, componentType: 5125, count: indices.length, type: "SCALAR" },
    ],
  };
  const jsonBytes = new TextEncoder().encode(JSON.stringify(json));
  const jsonLen = pad4(jsonBytes.length);
  const binLen = pad4(posBytes + idxBytes);
  const total = 12 + 8 + jsonLen + 8 + binLen;
  const out = new Uint8Array(total);
  const dv = new DataView(out.buffer);
  dv.setUint32(0, GLB_MAGIC, true);
  dv.setUint32(4, 2, true);
  dv.setUint32(8, total, true);
  dv.setUint32(12, jsonLen, true);
  dv.setUint32(16, CHUNK_JSON, true);
  out.set(jsonBytes, 20);
  out.fill(0x20, 20 + jsonBytes.length, 20 + jsonLen); // JSON chunk padded with spaces
  let o = 20 + jsonLen;
  dv.setUint32(o, binLen, true);
  dv.setUint32(o + 4, CHUNK_BIN, true);
  o += 8;
  // Little-endian copies (DataView: correct on any host byte order).
  for (let i = 0; i < positions.length; i++) dv.setFloat32(o + 4 * i, positions[i], true);
  o += posBytes;
  for (let i = 0; i < indices.length; i++) dv.setUint32(o + 4 * i, indices[i], true);
  return out;
}
