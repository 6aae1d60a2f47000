// The golden wire files of the voxel-worldgen repository (tests/golden/, written by
// tests/test_wire_golden.py): NAME.vxw* in format v1, NAME_v2.vxw* in format v2.
import { readdirSync, readFileSync, existsSync } from "node:fs";
import { fileURLToPath } from "node:url";
import path from "node:path";

export const GOLDEN_DIR = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..", "..", "..", "tests", "golden");

/** Every golden file name, sorted. Throws when the folder is missing (the tests need a repository checkout). */
export function goldenNames() {
  if (!existsSync(GOLDEN_DIR)) throw new Error(`no golden files at ${GOLDEN_DIR}: run the tests from a voxel-worldgen checkout`);
  return readdirSync(GOLDEN_DIR).filter((n) => /\.vxw[mvf]$/.test(n)).sort();
}

/** A golden file as a fresh Uint8Array over its own 4-aligned ArrayBuffer. */
export function golden(name) {
  return new Uint8Array(readFileSync(path.join(GOLDEN_DIR, name)));
}

/** The format version a golden file is in, from its name. */
export const versionOf = (name) => (/_v2\.vxw[mvf]$/.test(name) ? 2 : 1);

/** The v1 or v2 name of a scene: scene("corner_compact.vxwm", 2) is "corner_compact_v2.vxwm". */
export const scene = (name, version) => (version === 2 ? name.replace(/\.(vxw[mvf])$/, "_v2.$1") : name);

/** The chunk coordinates of every golden file (tests/test_wire_golden.py COORD). */
export const COORD = [5, -1, -3];
