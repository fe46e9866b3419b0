// leafusd preview: plays an exported .glb / .gltf with three.js, through the file's own camera, at its frame rate.
//
// URL parameters: frame=N (start frame), paused=1, size=WxH (canvas size in CSS px), file=NAME (the model, relative
// to the page), plate=0 (hide the background plate), bg=RRGGBB (the clear colour without the plate), tint=1 (fronts
// and backs in two colours), hide=K,L (depth layers hidden), speed=S, loop=0.
//
// Colours match leafusd's reference compositor: it draws the textures' sRGB texels unlit, with MASK cut-outs and no
// blending, sampled bilinearly with no mip levels. So the textures are read as raw values (NoColorSpace) and
// written raw (a linear output space does no encoding), filtered linearly without mipmaps, with no antialiasing.
//
// Time is a frame clock: the frame on screen is floor(t * fps), and the animation is set to exactly frame / fps
// (the file's key times are rounded down in float32, so that time is on key f).
//
// window.leafusd is a small hook for tests and scripts: ready (a Promise of the first drawn frame), state(),
// setFrame(n), and the figures drawMs (the last frame's draw) and firstDrawMs (page clock at the first draw).

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);
const TINT = { front: [230, 64, 32], back: [32, 112, 230] };

let resolveReady, rejectReady;
const ready = new Promise((resolve, reject) => { resolveReady = resolve; rejectReady = reject; });

const view = {
  frames: 1, fps: 30, pos: 0, frame: -1, playing: params.get('paused') !== '1',
  loop: params.get('loop') !== '0', speed: Number(params.get('speed') || 1), tint: params.get('tint') === '1',
  plate: params.get('plate') !== '0', hidden: new Set(), camera: 'shot', lastTick: null, tickTime: null,
  drawn: 0, width: 0, height: 0, dirty: true,
};
const api = { ready, drawMs: null, firstDrawMs: null, loadMs: null, state, setFrame, facts: null };
window.leafusd = api;

function parseSize(text) {
  const m = /^(\d+)x(\d+)$/i.exec(text || '');
  return m ? [Number(m[1]), Number(m[2])] : null;
}

function parseColour(text, fallback) {
  return /^[0-9a-f]{6}$/i.test(text || '') ? parseInt(text, 16) : fallback;
}

function raw(rgb) {  // a colour written to the canvas as these 0-255 values (the output space does no encoding)
  return new THREE.Color().setRGB(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, THREE.LinearSRGBColorSpace);
}

const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(raw([(parseColour(params.get('bg'), 0x202020) >> 16) & 255,
  (parseColour(params.get('bg'), 0x202020) >> 8) & 255, parseColour(params.get('bg'), 0x202020) & 255]), 1);

let root, mixer, action, shotCamera, orbitCamera, controls, plateNode;
const leaves = [];  // {node, layer, species}
const sides = [];  // {mesh, side, material, tinted}

async function load() {
  const model = params.get('file') || document.querySelector('meta[name="leafusd-model"]').content;
  const started = performance.now();
  const response = await fetch(model);
  if (!response.ok) throw new Error(`${model}: HTTP ${response.status}`);
  const bytes = await response.arrayBuffer();
  const base = new URL(model, location.href).href.replace(/[^/]*$/, '');
  const gltf = await new GLTFLoader().parseAsync(bytes, base);
  api.loadMs = performance.now() - started;
  root = gltf.scene;
  const meta = root.userData.leafusd || {};
  view.fps = Number(meta.fps) || 30;
  const clip = gltf.animations[0];
  view.frames = Number(meta.frames) || (clip ? Math.round(clip.duration * view.fps) + 1 : 1);

  root.traverse((obj) => {
    const info = obj.userData;  // a leaf node's extras: flat scalars (layer, species, depthCoefficient, appearFrame)
    if (info.layer !== undefined && info.species !== undefined) {
      leaves.push({ node: obj, layer: info.layer, species: info.species });
    }
    if (obj.name === 'Background') plateNode = obj;
    // a leaf's card mesh holds its front and back back to back, each with its material <species>_front / _back
    const side = obj.isMesh && obj.material && /_(front|back)$/.exec(obj.material.name);
    if (side) sides.push({ mesh: obj, side: side[1], material: obj.material, tinted: null });
    if (obj.isMesh) {
      for (const mat of [].concat(obj.material)) {
        if (mat.map) {  // raw texels, one bilinear sample a pixel, as the compositor draws them
          mat.map.colorSpace = THREE.NoColorSpace;
          mat.map.generateMipmaps = false;
          mat.map.minFilter = THREE.LinearFilter;
          mat.map.magFilter = THREE.LinearFilter;
          mat.map.needsUpdate = true;
        }
      }
    }
  });

  if (clip) {
    mixer = new THREE.AnimationMixer(root);
    action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);  // the page loops itself; the last frame is the clip's end, not its wrap
    action.clampWhenFinished = true;
    action.play();
  }
  root.updateMatrixWorld(true);
  shotCamera = gltf.cameras[0] || defaultCamera();
  orbitCamera = shotCamera.clone();
  controls = new OrbitControls(orbitCamera, canvas);
  controls.enabled = false;
  controls.addEventListener('change', () => { view.dirty = true; });
  return { gltf, bytes: bytes.byteLength, model };
}

function defaultCamera() {  // the compositor's default view: 40 degrees, along -Z at the cards' bounds
  const box = new THREE.Box3().setFromObject(root);
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3());
  const half = Math.max(size.y / 2, size.x / 2 / (16 / 9), 1e-3) * 1.1;
  const cam = new THREE.PerspectiveCamera(40, 16 / 9, 0.01, 1e4);
  cam.position.set(centre.x, centre.y, box.max.z + half / Math.tan(THREE.MathUtils.degToRad(20)));
  cam.updateMatrixWorld(true);
  return cam;
}

function fitCamera(cam) {  // the frame's height spans the camera's vertical extent, as in the compositor
  const aspect = view.width / view.height;
  if (cam.isOrthographicCamera) {
    const half = (cam.top - cam.bottom) / 2;
    cam.left = -half * aspect; cam.right = half * aspect;
  } else {
    cam.aspect = aspect;
  }
  cam.updateProjectionMatrix();
}

function setSize() {
  const given = parseSize(params.get('size'));
  const aspect = shotCamera.isPerspectiveCamera ? shotCamera.aspect
    : (shotCamera.right - shotCamera.left) / (shotCamera.top - shotCamera.bottom);
  const width = given ? given[0] : Math.max(320, Math.min(1280, window.innerWidth - 340));
  [view.width, view.height] = given || [width, Math.round(width / (aspect || 16 / 9))];
  renderer.setSize(view.width, view.height);
  fitCamera(shotCamera);
  fitCamera(orbitCamera);
  view.dirty = true;
}

function tintMaterial(entry) {
  if (!entry.tinted) {
    const m = new THREE.MeshBasicMaterial({ color: raw(TINT[entry.side]), map: entry.material.map,
      alphaTest: entry.material.alphaTest, side: entry.material.side, transparent: false });
    // keep the texture's alpha for the cut-out, drop its colour
    m.onBeforeCompile = (shader) => {
      shader.fragmentShader = shader.fragmentShader.replace('#include <map_fragment>',
        '#ifdef USE_MAP\n\tdiffuseColor.a *= texture2D( map, vMapUv ).a;\n#endif');
    };
    m.customProgramCacheKey = () => 'leafusd-tint';
    entry.tinted = m;
  }
  return entry.tinted;
}

function applyModes() {
  for (const s of sides) s.mesh.material = view.tint ? tintMaterial(s) : s.material;
  for (const leaf of leaves) leaf.node.visible = !view.hidden.has(leaf.layer);
  if (plateNode) plateNode.visible = view.plate;
  $('legend').hidden = !view.tint;
  view.dirty = true;
}

function draw() {
  const t0 = performance.now();
  if (action) {  // exactly frame / fps: on key f
    action.reset();
    mixer.setTime(view.frame / view.fps);
  }
  renderer.render(root, view.camera === 'shot' ? shotCamera : orbitCamera);
  renderer.getContext().finish();
  api.drawMs = performance.now() - t0;
  view.drawn += 1;
  view.dirty = false;
  showFrame();
}

function showFrame() {
  $('scrub').value = String(view.frame);
  $('frameinfo').textContent = `frame ${view.frame} / ${view.frames - 1} · ${(view.frame / view.fps).toFixed(3)} s`;
  $('play').textContent = view.playing ? 'Pause' : 'Play';
  $('facts-draw').textContent = `${api.drawMs.toFixed(1)} ms`;
}

function setFrame(n) {
  view.pos = Math.min(Math.max(0, Math.floor(Number(n))), view.frames - 1);
  view.frame = view.pos;
  draw();
  return state();
}

function visibleLeaves() {  // leaves drawn at this frame: in a shown layer and not scaled to zero
  const s = new THREE.Vector3();
  let n = 0;
  for (const leaf of leaves) {
    if (!leaf.node.visible) continue;
    leaf.node.getWorldScale(s);
    if (Math.abs(s.x * s.y * s.z) > 1e-18) n += 1;
  }
  return n;
}

function state() {
  return {
    frame: view.frame, frames: view.frames, fps: view.fps, time: view.frame / view.fps, position: view.unwrapped,
    tickTime: view.tickTime, now: performance.now(), playing: view.playing, loop: view.loop, speed: view.speed,
    tint: view.tint, plate: view.plate, hiddenLayers: [...view.hidden].sort((a, b) => a - b), camera: view.camera,
    size: [view.width, view.height], pixelRatio: window.devicePixelRatio, visibleLeaves: visibleLeaves(),
    drawMs: api.drawMs, firstDrawMs: api.firstDrawMs, loadMs: api.loadMs, drawn: view.drawn, facts: api.facts,
  };
}

function tick(now) {
  if (view.playing && view.lastTick !== null) {
    const advance = (now - view.lastTick) / 1000 * view.speed * view.fps;
    view.pos += advance;
    view.unwrapped += advance;
    if (view.pos >= view.frames) {
      if (view.loop) {
        view.pos %= view.frames;
      } else {
        view.pos = view.frames - 1;
        view.playing = false;
      }
    }
  }
  view.lastTick = now;
  view.tickTime = now;
  const frame = Math.floor(view.pos);
  if (frame !== view.frame || view.dirty) {
    view.frame = frame;
    draw();
  }
  requestAnimationFrame(tick);
}

function facts(loaded) {
  const layers = new Map();
  for (const leaf of leaves) layers.set(leaf.layer, (layers.get(leaf.layer) || 0) + 1);
  const species = [...new Set(leaves.map((l) => l.species).filter((s) => s !== undefined))].sort();
  api.facts = {
    file: loaded.model, bytes: loaded.bytes, leaves: leaves.length, frames: view.frames, fps: view.fps,
    layers: [...layers.keys()].sort((a, b) => a - b), species,
    camera: shotCamera.isOrthographicCamera ? 'orthographic' : 'perspective', mode: root.userData.leafusd?.mode,
  };
  const rows = [
    ['file', loaded.model], ['size', `${(loaded.bytes / 1e6).toFixed(2)} MB`], ['leaves', String(leaves.length)],
    ['frames', `${view.frames} (${((view.frames - 1) / view.fps).toFixed(2)} s)`], ['fps', String(view.fps)],
    ['layers', String(layers.size)], ['species', species.join(', ') || '–'], ['camera', api.facts.camera],
    ['loaded in', `${api.loadMs.toFixed(0)} ms`], ['draw time', '–'],
  ];
  const dl = $('facts');
  for (const [k, v] of rows) {
    const dt = document.createElement('dt'); dt.textContent = k;
    const dd = document.createElement('dd'); dd.textContent = v;
    if (k === 'draw time') dd.id = 'facts-draw';
    dl.append(dt, dd);
  }
  const box = $('layers');
  for (const [k, count] of [...layers.entries()].sort((a, b) => a[0] - b[0])) {
    const label = document.createElement('label');
    const input = document.createElement('input');
    input.type = 'checkbox'; input.id = `layer-${k}`; input.checked = !view.hidden.has(k);
    input.addEventListener('change', () => {
      if (input.checked) view.hidden.delete(k); else view.hidden.add(k);
      applyModes();
    });
    label.append(input, ` layer ${k} (${count} leaves)`);
    box.append(label);
  }
}

function controlsUp() {
  const scrub = $('scrub');
  scrub.max = String(view.frames - 1);
  scrub.addEventListener('input', () => { view.playing = false; setFrame(scrub.value); });
  $('play').addEventListener('click', () => {
    if (!view.playing && !view.loop && view.frame >= view.frames - 1) view.pos = 0;
    view.playing = !view.playing;
    view.dirty = true;
  });
  $('loop').checked = view.loop;
  $('loop').addEventListener('change', () => { view.loop = $('loop').checked; });
  const speed = $('speed');
  if (![...speed.options].some((o) => Number(o.value) === view.speed)) speed.add(new Option(`${view.speed}×`, view.speed));
  speed.value = String(view.speed);
  speed.addEventListener('change', () => { view.speed = Number(speed.value); });
  $('tint').checked = view.tint;
  $('tint').addEventListener('change', () => { view.tint = $('tint').checked; applyModes(); });
  $('plate').checked = view.plate;
  $('plate').disabled = !plateNode;
  $('plate').addEventListener('change', () => { view.plate = $('plate').checked; applyModes(); });
  $('orbit').addEventListener('click', () => {  // start from the shot, turning about the leaves in front of it
    shotCamera.matrixWorld.decompose(orbitCamera.position, orbitCamera.quaternion, orbitCamera.scale);
    orbitCamera.scale.set(1, 1, 1);
    const forward = new THREE.Vector3(0, 0, -1).applyQuaternion(orbitCamera.quaternion);
    const centre = new THREE.Box3().setFromObject(root).getCenter(new THREE.Vector3());
    const distance = Math.max(0.1, centre.sub(orbitCamera.position).dot(forward));
    controls.target.copy(orbitCamera.position).addScaledVector(forward, distance);
    controls.enabled = true;
    controls.update();
    view.camera = 'orbit';
    $('cameramode').textContent = 'orbiting: drag to turn, wheel to zoom';
    view.dirty = true;
  });
  $('shot').addEventListener('click', () => {
    controls.enabled = false;
    view.camera = 'shot';
    $('cameramode').textContent = 'shot camera';
    view.dirty = true;
  });
  window.addEventListener('resize', () => { if (!params.get('size')) setSize(); });
}

async function main() {
  const loaded = await load();
  for (const k of (params.get('hide') || '').split(',').filter(Boolean)) view.hidden.add(Number(k));
  const start = params.get('frame');
  view.pos = start === null ? 0 : Math.min(Math.max(0, Math.floor(Number(start)) || 0), view.frames - 1);
  view.unwrapped = 0;
  facts(loaded);
  controlsUp();
  setSize();
  applyModes();
  view.frame = Math.floor(view.pos);
  draw();
  api.firstDrawMs = performance.now();
  $('status').textContent = '';
  requestAnimationFrame((now) => {  // the first frame is on screen: start the clock here
    view.lastTick = now;
    view.tickTime = now;
    resolveReady(state());
    requestAnimationFrame(tick);
  });
}

main().catch((err) => {
  $('status').textContent = `could not load: ${err.message}`;
  console.error(err);
  rejectReady(err);
});
