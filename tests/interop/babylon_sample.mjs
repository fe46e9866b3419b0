// Load a .glb or .gltf with Babylon.js (@babylonjs/core + @babylonjs/loaders) on a NullEngine in Node, play its
// first animation group at given times and print, as JSON, the world matrix (row-major, column vectors) of every
// node whose name starts with PREFIX, and each mesh's material.
//
//   node babylon_sample.mjs FILE PREFIX T0 [T1 ...]
//
// A group's frames run at 60 per second (Babylon's glTF loader), so time t is frame 60 t. Node has no
// XMLHttpRequest: a .gltf's .bin and images are read from the file's folder by a stand-in that serves local
// files only. glTF is right-handed, and so is the scene Babylon makes of it (useRightHandedSystem), so no axis
// change applies. Babylon's own root node (__root__) is left out of the names.
import { readFile } from "node:fs/promises";
import path from "node:path";

const [file, prefix, ...timeArgs] = process.argv.slice(2);
if (!file || prefix === undefined || timeArgs.length === 0) {
  process.stderr.write("usage: node babylon_sample.mjs FILE PREFIX T0 [T1 ...]\n");
  process.exit(2);
}
const folder = path.dirname(path.resolve(file));

class LocalRequest {  // what Babylon's file tools use of XMLHttpRequest, for files in the asset's folder
  constructor() { this.readyState = 0; this.status = 0; this.response = null; this.responseType = ""; this._l = {}; }
  open(method, url) { this.url = url; }
  addEventListener(type, fn) { (this._l[type] ??= []).push(fn); }
  removeEventListener(type, fn) { this._l[type] = (this._l[type] ?? []).filter((f) => f !== fn); }
  setRequestHeader() {}
  getResponseHeader() { return null; }
  abort() {}
  send() {
    const name = decodeURIComponent(String(this.url).replace(/^file:\/\//, "").split(/[?#]/)[0]);
    const local = path.resolve(folder, path.isAbsolute(name) ? path.relative(folder, name) : name);
    readFile(local).then((data) => {
      this.status = 200;
      this.response = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
      if (this.responseType !== "arraybuffer") this.responseText = data.toString("utf8");
      this.readyState = 4;
      for (const fn of this._l.readystatechange ?? []) fn();
      for (const fn of this._l.load ?? []) fn();
    }, () => {
      this.status = 404; this.readyState = 4;
      for (const fn of this._l.readystatechange ?? []) fn();
      for (const fn of this._l.error ?? []) fn();
    });
  }
}
globalThis.XMLHttpRequest = LocalRequest;
console.log = (...a) => process.stderr.write(a.join(" ") + "\n");  // Babylon's banner: stdout is the JSON

const BABYLON = await import("@babylonjs/core");
await import("@babylonjs/loaders/glTF/index.js");
const engine = new BABYLON.NullEngine();
const scene = new BABYLON.Scene(engine);
scene.useRightHandedSystem = true;
const data = await readFile(file);
const ext = path.extname(file).toLowerCase();
let container;
if (ext === ".glb") {
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  container = await BABYLON.LoadAssetContainerAsync(bytes, scene, { pluginExtension: ".glb" });
} else {
  container = await BABYLON.LoadAssetContainerAsync("file://" + path.resolve(file), scene,
                                                    { pluginExtension: ".gltf" });
}
container.addAllToScene();
const groups = scene.animationGroups;
for (const g of groups) g.stop();
const group = groups[0];
const nodes = scene.getNodes().filter((n) => n.name.startsWith(prefix) && n.name !== "__root__");
const out = { nodes: {}, materials: {}, animations: groups.map((g) => ({ name: g.name, from: g.from, to: g.to,
  targeted: g.targetedAnimations.length,
  keys: g.targetedAnimations.reduce((s, t) => s + t.animation.getKeys().length, 0) })) };
if (group) group.start(false, 1.0, group.from, group.to);
for (const t of timeArgs.map(Number)) {
  if (group) { group.goToFrame(60 * t); group.pause(); }
  for (const n of nodes) n.computeWorldMatrix(true);
  for (const n of nodes) {
    const m = n.getWorldMatrix().m;  // row-vector layout: m[4 * r + c] is row r, column c of the transposed
    const rows = [0, 1, 2, 3].flatMap((r) => [0, 1, 2, 3].map((c) => m[4 * c + r]));
    (out.nodes[n.name] ??= []).push(rows);
  }
}
for (const m of scene.meshes) {
  if (!m.name.startsWith(prefix) || !m.material) continue;
  const mat = m.material;
  out.materials[m.name] = { name: mat.name, class: mat.getClassName(), unlit: mat.unlit ?? null,
    alphaCutOff: mat.alphaCutOff ?? null, transparencyMode: mat.transparencyMode ?? null,
    backFaceCulling: mat.backFaceCulling, sideOrientation: mat.sideOrientation ?? null,
    albedoTexture: mat.albedoTexture ? mat.albedoTexture.name : null };
}
process.stdout.write(JSON.stringify(out) + "\n");
engine.dispose();
