// three.js in headless Chromium loads a skinned GLB of markerskin's; its skinned positions at
// each keyframe must match ours (the .npy of the file's own skinning) within 1e-4 of the face.
//   node three_check.mjs FILE.glb SKIN.npy KEYFRAME_STEP_S [SCREENSHOT.png]
// Or a rig that `solve-blendshapes` wrote: its first animation's morph weights at each row's
// time must match the curves' within 1e-4.
//   node three_check.mjs --weights FILE.glb CURVES.csv
import { createServer } from "node:http";
import { readFileSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const weightsMode = process.argv[2] === "--weights";
const [glb, npy, step] = process.argv.slice(weightsMode ? 3 : 2);

function readNpy(path) {
  const b = readFileSync(path);
  const len = b.readUInt16LE(8);
  const header = b.subarray(10, 10 + len).toString();
  const shape = header.match(/\(([^)]*)\)/)[1].split(",").filter((s) => s.trim()).map(Number);
  const data = new Float32Array(b.buffer.slice(b.byteOffset + 10 + len, b.byteOffset + b.length));
  return { shape, data };
}

const ours = weightsMode ? null : readNpy(npy);
const [frames, vertices] = weightsMode ? [0, 0] : ours.shape;
const server = createServer((req, res) => {
  const url = decodeURIComponent(req.url.split("?")[0]);
  let file;
  if (url === "/favicon.ico") return res.writeHead(204).end();
  if (url === "/") file = join(here, "three_page.html");
  else if (url === "/model.glb") file = resolve(glb);
  else if (url.startsWith("/three/")) file = join(here, "node_modules", url);
  try {
    const body = readFileSync(file);
    const type = file.endsWith(".js") ? "text/javascript" : file.endsWith(".html") ? "text/html" : "application/octet-stream";
    res.writeHead(200, { "content-type": type });
    res.end(body);
  } catch {
    res.writeHead(404);
    res.end();
  }
}).listen(0, "127.0.0.1");
await new Promise((r) => server.once("listening", r));
const port = server.address().port;
const browser = await chromium.launch({
  executablePath: "/usr/bin/chromium",
  args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    // WebGL in software, for the screenshot only.
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
});
let code = 1;
try {
  const page = await browser.newPage();
  page.on("console", (m) => console.log("page:", m.text()));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.ready === true);
  code = weightsMode ? await checkWeights(page, npy) : await checkSkin(page);
} finally {
  await browser.close();
  server.close();
  process.exit(code);
}

// The curves CSV (frame, time_s, one column per shape) against three's morph weights.
async function checkWeights(page, csv) {
  const rows = readFileSync(csv, "utf8").trim().split("\n").slice(1).map((l) => l.split(",").map(Number));
  const picked = rows.filter((_, i) => i % Math.max(1, Math.floor(rows.length / 40)) === 0);
  const got = await page.evaluate(([t]) => window.weights("/model.glb", t), [picked.map((r) => r[1])]);
  let worst = 0;
  picked.forEach((r, i) => r.slice(2).forEach((w, s) => { worst = Math.max(worst, Math.abs(got.weights[i][s] - w)); }));
  console.log(`three.js r${got.revision} in Chromium plays '${got.clip}': morph weights against the curves, worst ${worst.toExponential(2)} over ${picked.length} times`);
  return worst < 1e-4 ? 0 : 1;
}

// The skinned positions at each keyframe against ours (and a screenshot when asked).
async function checkSkin(page) {
  const times = Array.from({ length: frames }, (_, f) => f * Number(step));
  const got = await page.evaluate(([t]) => window.evaluate("/model.glb", t), [times]);
  if (got.vertices !== vertices) throw new Error(`three.js has ${got.vertices} vertices, ours ${vertices}`);
  let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < vertices; i++) for (let k = 0; k < 3; k++) {
    lo[k] = Math.min(lo[k], ours.data[i * 3 + k]); hi[k] = Math.max(hi[k], ours.data[i * 3 + k]);
  }
  const face = Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  let worst = 0, worstAt = -1, over = 0;
  for (let i = 0; i < frames * vertices; i++) {
    const d = Math.hypot(...[0, 1, 2].map((k) => got.positions[i * 3 + k] - ours.data[i * 3 + k]));
    if (d / face > worst) { worst = d / face; worstAt = i; }
    if (d / face > 1e-4) over++;
  }
  console.log(`worst at frame ${Math.floor(worstAt / vertices)} vertex ${worstAt % vertices}; ${over} vertex-frames over 1e-4`);
  console.log(`three.js r${got.revision} in Chromium against markerskin: worst ${worst.toExponential(2)} of the face's size over ${frames} keyframes`);
  const code = worst < 1e-4 ? 0 : 1;
  const shot = process.argv[5];
  if (shot) {
    const page2 = await browser.newPage({ viewport: { width: 800, height: 600 } });
    await page2.goto(`http://127.0.0.1:${port}/`);
    await page2.waitForFunction(() => window.ready === true);
    await page2.evaluate(([t]) => window.show("/model.glb", t), [Number(step) * Math.floor(frames / 2)]);
    await page2.screenshot({ path: shot });
    console.log(`screenshot: ${shot}`);
  }
  return code;
}
