// Loads glTF/GLB files aokit wrote with three.js's GLTFLoader (npm package three) in Node and
// checks what a three.js application would get: every mesh with the AO attribute (COLOR_0
// arrives as `color`, an application-specific `_AO` as `_ao`), one value per vertex in [0, 1];
// with --expect-skins / --expect-animations, at least that many skinned meshes and clips.
// Images are not decoded (Node has no image decoder): their failure is reported by three.js and
// ignored here; the geometry, skins and animations are what is checked.
// Usage: node .ci/check-gltf-three.mjs FILE [--expect-skins N] [--expect-animations N] ...
import { readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath, pathToFileURL } from "node:url";

// GLTFLoader reads `self.URL` for embedded images and reports the progress of data-URI buffers
// (fetched) with ProgressEvent, as in a browser.
globalThis.self ??= globalThis;
globalThis.ProgressEvent ??= class extends Event {
  constructor(type, init = {}) { super(type); Object.assign(this, init); }
};
const modules = join(dirname(fileURLToPath(import.meta.url)), "node", "node_modules", "three");
const { GLTFLoader } = await import(pathToFileURL(join(modules, "examples/jsm/loaders/GLTFLoader.js")).href);

const args = process.argv.slice(2);
let failed = false;
for (let i = 0; i < args.length; i++) {
  const file = args[i];
  const expect = { skins: 0, animations: 0 };
  while (args[i + 1]?.startsWith("--expect-")) {
    expect[args[i + 1].slice("--expect-".length)] = Number(args[i + 2]);
    i += 2;
  }
  const bytes = readFileSync(file);
  const data = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const quiet = console.error;
  console.error = () => {}; // three.js reports the images it cannot decode in Node
  let gltf;
  try {
    gltf = await new GLTFLoader().parseAsync(data, "");
  } catch (e) {
    console.error = quiet;
    console.log(`${file}: three.js could not load it: ${e.message}`);
    failed = true;
    continue;
  }
  console.error = quiet;
  const problems = [];
  let meshes = 0, skinned = 0;
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    meshes++;
    if (o.isSkinnedMesh) skinned++;
    const g = o.geometry;
    const ao = g.attributes._ao ?? g.attributes.color;
    if (!ao) { problems.push(`mesh ${o.name || meshes} has neither _ao nor color`); return; }
    if (ao.count !== g.attributes.position.count) problems.push(`mesh ${o.name}: ${ao.count} AO values for ${g.attributes.position.count} vertices`);
    for (let k = 0; k < ao.array.length; k++) {
      const v = ao.array[k];
      if (!(v >= 0 && v <= 1)) { problems.push(`mesh ${o.name}: AO value ${v} out of [0, 1]`); break; }
    }
  });
  if (meshes === 0) problems.push("no meshes");
  if (skinned < expect.skins) problems.push(`${skinned} skinned meshes, expected ${expect.skins}`);
  if (gltf.animations.length < expect.animations) problems.push(`${gltf.animations.length} animations, expected ${expect.animations}`);
  console.log(`${file}: three.js loaded ${meshes} meshes (${skinned} skinned), ${gltf.animations.length} animations${problems.length ? "" : ", AO on every mesh"}`);
  for (const p of problems) console.log(`  ${p}`);
  if (problems.length) failed = true;
}
process.exit(failed ? 1 : 0);
