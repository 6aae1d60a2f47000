// The package's surface: the hand-written declarations (src/index.d.ts) name exactly the module's
// exports, each as the right kind of thing; package.json is ready to publish (what it exports and
// ships exists, no dependencies, the repository's licence); the README documents every export.
// (No TypeScript compiler is needed: the declarations are checked as text.)
import { test } from "node:test";
import assert from "node:assert/strict";
import { existsSync, readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import path from "node:path";

import * as wire from "../src/wire.js";

const PKG = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..");
const read = (...p) => readFileSync(path.join(PKG, ...p), "utf8");
const pkg = JSON.parse(read("package.json"));

/** name -> kind ("const" | "function" | "class") of every value declaration of the .d.ts. */
function declaredValues(text) {
  const out = new Map();
  const noComments = text.replace(/\/\*[\s\S]*?\*\//g, "").replace(/\/\/.*$/gm, "");
  for (const m of noComments.matchAll(/^export\s+(?:declare\s+)?(const|let|var|function|class)\s+([A-Za-z_$][\w$]*)/gm)) {
    assert.ok(!out.has(m[2]) || m[1] === "function", `${m[2]} is declared twice`); // overloads are fine
    out.set(m[2], m[1] === "let" || m[1] === "var" ? "const" : m[1]);
  }
  // `export { a, b }` / `export default` would hide names from this check: the file must not use them.
  assert.doesNotMatch(noComments, /^export\s*(\{|default|\*)/m);
  return out;
}

const kindOf = (value) => (typeof value !== "function" ? "const" : /^class\b/.test(Function.prototype.toString.call(value)) ? "class" : "function");

test("index.d.ts declares every export of wire.js, and nothing else", () => {
  const declared = declaredValues(read("src", "index.d.ts"));
  const exported = new Map(Object.entries(wire).map(([name, value]) => [name, kindOf(value)]));
  assert.deepEqual([...declared.keys()].sort(), [...exported.keys()].sort());
  for (const [name, kind] of exported) assert.equal(declared.get(name), kind, name);
});

test("index.d.ts gives each function the module's required parameters", () => {
  const text = read("src", "index.d.ts");
  const found = [...text.matchAll(/^export function (\w+)\(([^)]*)\)/gm)];
  assert.equal(found.length, Object.values(wire).filter((v) => kindOf(v) === "function").length);
  for (const [, name, params] of found) {
    const list = params.split(",").map((p) => p.trim()).filter(Boolean);
    const required = list.filter((p) => !/^\w+\?:/.test(p)).length;
    assert.ok(list.slice(0, required).every((p) => !/^\w+\?:/.test(p)), `${name}: optional before required`);
    assert.equal(wire[name].length, required, name); // Function.length counts the parameters without defaults
  }
});

test("literal constants in index.d.ts are the module's values", () => {
  const text = read("src", "index.d.ts");
  for (const m of text.matchAll(/^export const ([A-Z_]+): (\d+);/gm)) assert.equal(wire[m[1]], Number(m[2]), m[1]);
  for (const m of text.matchAll(/^export const ([A-Z_]+): readonly \[([^\]]*)\];/gm)) {
    assert.deepEqual(wire[m[1]], JSON.parse(`[${m[2]}]`), m[1]);
  }
  assert.match(text, /^export const FRAME_KINDS: \{ readonly 1: "mesh"; readonly 2: "voxels" \};/m);
  assert.deepEqual(wire.FRAME_KINDS, { 1: "mesh", 2: "voxels" });
  assert.deepEqual(wire.FORMATS, [1, 2]);
});

test("package.json is ready for the npm registry", () => {
  assert.match(pkg.name, /^(@[a-z0-9-]+\/)?[a-z0-9][a-z0-9-]*$/);
  assert.match(pkg.version, /^0\.\d+\.\d+$/);
  assert.equal(pkg.type, "module");
  assert.equal(pkg.private, undefined);
  assert.equal(pkg.exports["."].default, "./src/wire.js");
  assert.equal(pkg.exports["."].types, pkg.types);
  assert.equal(Object.keys(pkg.exports["."])[0], "types", "the types condition must come first");
  for (const f of [pkg.main, pkg.types, pkg.exports["."].default, ...pkg.files]) assert.ok(existsSync(path.join(PKG, f)), f);
  for (const f of [pkg.types, pkg.exports["."].default, "README.md"]) {
    assert.ok(pkg.files.some((g) => path.normalize(g) === path.normalize(f)), `${f} is not in "files"`);
  }
  for (const key of ["dependencies", "peerDependencies", "optionalDependencies", "bundledDependencies"]) {
    assert.equal(pkg[key], undefined, `no runtime dependencies (${key})`);
  }
  assert.match(pkg.engines.node, /^>=\d+/);
  assert.match(pkg.scripts.test, /^node --test\b/);
  // The licence of the repository (pyproject.toml `license = { text = "..." }`).
  const pyproject = readFileSync(path.join(PKG, "..", "..", "pyproject.toml"), "utf8");
  assert.equal(pkg.license, /^license = \{ text = "([^"]+)" \}/m.exec(pyproject)[1]);
});

test("wire.js imports nothing (no dependencies, no node or DOM APIs)", () => {
  const src = read("src", "wire.js");
  assert.doesNotMatch(src, /^\s*import\b|\bimport\(|\brequire\(/m);
  assert.doesNotMatch(src, /\b(process|Buffer|window|document|globalThis)\b/);
});

test("the README documents every export", () => {
  const readme = read("README.md");
  for (const name of Object.keys(wire)) assert.match(readme, new RegExp(`\\b${name}\\b`), name);
  assert.ok(readme.includes(pkg.name));
});
