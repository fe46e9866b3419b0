// Load a .glb with three.js's GLTFLoader in Node, play its first animation with an AnimationMixer at given
// times and print every named object's world matrix (row-major) and each mesh's material as JSON.
//
//   node three_dump.mjs FILE.glb T0 [T1 ...]
//
// Two Node traps (../../shared/INTEROP.md): GLTFLoader needs `self`, and embedded textures go through a blob URL
// that Node cannot load, so a plugin makes each texture from its buffer view's bytes (checked to be a PNG;
// the pixels are not decoded, since the transforms and materials need none).
import { readFile } from "node:fs/promises";

globalThis.self = globalThis;
const THREE = await import("three");
const { GLTFLoader } = await import("three/examples/jsm/loaders/GLTFLoader.js");

class BufferViewTextures {
  constructor(parser) {
    this.parser = parser;
    this.name = "leafusd_buffer_view_textures";
  }
  async loadTexture(index) {
    const json = this.parser.json;
    const image = json.images[json.textures[index].source];
    const texture = new THREE.Texture();
    texture.flipY = false;
    texture.name = image.name ?? "";
    if (image.bufferView !== undefined) {
      const bytes = new Uint8Array(await this.parser.getDependency("bufferView", image.bufferView));
      texture.userData.png = bytes[0] === 0x89 && bytes[1] === 0x50 && bytes[2] === 0x4e && bytes[3] === 0x47;
      texture.userData.bytes = bytes.length;
    }
    return texture;
  }
}

const [file, ...timeArgs] = process.argv.slice(2);
if (!file || timeArgs.length === 0) {
  process.stderr.write("usage: node three_dump.mjs FILE.glb T0 [T1 ...]\n");
  process.exit(2);
}
const data = await readFile(file);
const loader = new GLTFLoader();
loader.register((parser) => new BufferViewTextures(parser));
const gltf = await loader.parseAsync(data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength), "");

const mixer = new THREE.AnimationMixer(gltf.scene);
for (const clip of gltf.animations.slice(0, 1)) {
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
}
const times = timeArgs.map(Number);
const nodes = {};
for (const t of times) {
  mixer.setTime(t);
  gltf.scene.updateMatrixWorld(true);
  gltf.scene.traverse((o) => {
    if (!o.name) return;
    const e = o.matrixWorld.elements; // column-major
    const rows = [0, 1, 2, 3].flatMap((r) => [0, 1, 2, 3].map((c) => e[c * 4 + r]));
    (nodes[o.name] ??= []).push(rows);
  });
}
const materials = {};
gltf.scene.traverse((o) => {
  if (!o.isMesh) return;
  const m = o.material;
  materials[o.name] = {
    name: m.name, type: m.type, alphaTest: m.alphaTest, transparent: m.transparent, side: m.side,
    map: m.map ? { name: m.map.name, png: m.map.userData.png ?? null, bytes: m.map.userData.bytes ?? 0 } : null,
  };
});
const cameras = [];
gltf.scene.traverse((o) => {
  if (o.isCamera) {
    cameras.push({ name: o.name, type: o.type, fov: o.fov, aspect: o.aspect, near: o.near, far: o.far, top: o.top,
                   bottom: o.bottom, left: o.left, right: o.right });
  }
});
process.stdout.write(JSON.stringify({
  times, nodes, materials, cameras,
  animations: gltf.animations.map((a) => ({ name: a.name, duration: a.duration, tracks: a.tracks.length })),
}) + "\n");
