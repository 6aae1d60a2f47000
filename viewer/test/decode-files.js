// Decode wire files with the viewer's JavaScript decoder (server/static/viewer/wire.js, the served copy
// of the package clients/js/src/wire.js) and print JSON, so tests/test_viewer_decoder.py can compare
// every value with worldgen.wire's decoders.
//
//   node viewer/test/decode-files.js FILE...     (.vxwm mesh, .vxwv voxels, .vxwf frames)
//
// A file that does not decode gives {"error": field} (the DecodeError's field name).
import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import path from "node:path";

const here = path.dirname(fileURLToPath(import.meta.url));
const wirePath = path.join(here, "..", "..", "server", "static", "viewer", "wire.js");
// Import the served file as an ES module whatever the node version's module-type detection does.
const wire = await import("data:text/javascript;base64," + readFileSync(wirePath).toString("base64"));

function meshSummary(m) {
  return {
    format_version: m.formatVersion, generator_version: m.generatorVersion, coord: m.coord,
    layout: m.layout, ao: m.ao, mesher: m.mesher,
    passes: m.passes.map((p) => {
      const a = wire.vertexAttributes(m, p);
      const out = {
        vertex_count: p.vertexCount, index_size: p.indexSize, indices: Array.from(p.indices),
        positions: Array.from(a.positions), block: Array.from(a.block), ao_packed: Array.from(a.aoPacked),
        u: Array.from(a.u), v: Array.from(a.v),
        face: a.face && Array.from(a.face), tile: a.tile && Array.from(a.tile),
      };
      if (m.layout === "compact") {
        out.fields = Object.fromEntries(Object.entries(wire.unpackCompact(p)).map(([k, v]) => [k, Array.from(v)]));
      }
      return out;
    }),
  };
}

function decodeFile(file) {
  const bytes = new Uint8Array(readFileSync(file)); // a fresh, 4-aligned copy
  try {
    if (file.endsWith(".vxwm")) return { mesh: meshSummary(wire.decodeMesh(bytes)) };
    if (file.endsWith(".vxwv")) {
      const v = wire.decodeVoxels(bytes);
      return { voxels: { coord: v.coord, padding: v.padding, palette: Array.from(v.palette), blocks: Array.from(v.blocks) } };
    }
    return {
      frames: wire.decodeFrames(bytes).map((f) => ({
        coord: f.coord, kind: f.kind,
        mesh: f.kind === "mesh" ? meshSummary(wire.decodeMesh(f.payload)) : null,
      })),
    };
  } catch (e) {
    if (e instanceof wire.DecodeError) return { error: e.field, message: e.message };
    throw e;
  }
}

const result = {};
for (const file of process.argv.slice(2)) result[path.basename(file)] = decodeFile(file);
process.stdout.write(JSON.stringify(result));
