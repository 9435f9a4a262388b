// o3dface view: a take's performer and targets side by side on one timeline.
// The take comes from /take.json and /take/<file> (o3dface view TAKE) or, in the single-file
// page (o3dface view TAKE --html OUT.html), from <script> elements holding it and its .glb files
// (base64). One view per character: its own canvas, camera and orbit controls; the cameras
// move together while "link cameras" is on. See docs/view.md.
(() => {
  "use strict";
  const { THREE, GLTFLoader, OrbitControls } = window.O3DTHREE;
  const $ = (id) => document.getElementById(id);
  let embedded = false;
  const state = { i: 0, pos: 0, playing: false, speed: 1, loop: true, linked: true, wire: false, markers: true };
  const views = [];
  let take = null, dirty = true, syncing = false;

  function fail(text) {
    const e = $("error");
    e.hidden = false;
    e.textContent += (e.textContent ? "\n" : "") + text;
  }

  async function getTake() {
    if (embedded) return JSON.parse($("o3d-take").textContent);
    const r = await fetch("/take.json", { cache: "no-store" });
    const doc = await r.json();
    if (!r.ok) throw new Error(doc.error || `take.json: HTTP ${r.status}`);
    return doc;
  }

  async function getGlb(rel) {
    if (embedded) {
      const el = document.querySelector(`script[data-glb="${CSS.escape(rel)}"]`);
      if (!el) throw new Error(`${rel}: not in this file`);
      const s = atob(el.textContent.trim()), b = new Uint8Array(s.length);
      for (let k = 0; k < s.length; k++) b[k] = s.charCodeAt(k);
      return b.buffer;
    }
    const r = await fetch("/take/" + rel.split("/").map(encodeURIComponent).join("/"));
    if (!r.ok) throw new Error(`${rel}: HTTP ${r.status}`);
    return r.arrayBuffer();
  }

  function parseGlb(buffer, rel) {
    return new Promise((resolve, reject) =>
      new GLTFLoader().parse(buffer, "", resolve, (e) => reject(new Error(`${rel}: not a readable glTF (${e.message || e})`))));
  }

  // the mesh vertex at each control point (rest positions, scene coordinates): [{mesh, index}]
  function findControls(root, controls) {
    const best = controls.map(() => ({ d: Infinity, mesh: null, index: -1 }));
    const P = controls.map((c) => new THREE.Vector3(c[0], c[1], c[2])), v = new THREE.Vector3();
    root.updateMatrixWorld(true);
    root.traverse((o) => {
      if (!o.isMesh || !o.geometry.attributes.position) return;
      const pos = o.geometry.attributes.position;
      for (let j = 0; j < pos.count; j++) {
        v.fromBufferAttribute(pos, j).applyMatrix4(o.matrixWorld);
        for (let k = 0; k < P.length; k++) {
          const d = v.distanceToSquared(P[k]);
          if (d < best[k].d) best[k] = { d, mesh: o, index: j };
        }
      }
    });
    return best.filter((b) => b.mesh);
  }

  class View {
    constructor(label, gltf, controls, clipName) {
      this.cell = document.createElement("div");
      this.cell.className = "cell";
      this.cell.innerHTML = `<canvas></canvas><div class="label"></div>`;
      this.cell.querySelector(".label").textContent = label;
      $("views").appendChild(this.cell);
      this.canvas = this.cell.querySelector("canvas");
      this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: true, preserveDrawingBuffer: true });
      this.renderer.setPixelRatio(window.devicePixelRatio || 1);
      this.scene = new THREE.Scene();
      this.scene.background = new THREE.Color(0x202428);
      this.scene.add(new THREE.HemisphereLight(0xffffff, 0x444455, 1.6));
      const sun = new THREE.DirectionalLight(0xffffff, 1.8);
      sun.position.set(0.5, 0.8, 1.0);
      this.scene.add(sun);
      this.root = gltf.scene;
      this.scene.add(this.root);
      this.mixer = new THREE.AnimationMixer(this.root);
      const clip = gltf.animations.find((a) => a.name === clipName) || gltf.animations[0];
      if (clip) this.mixer.clipAction(clip).play();
      this.picks = controls ? findControls(this.root, controls) : [];
      const geo = new THREE.BufferGeometry();
      geo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * this.picks.length), 3));
      this.markers = new THREE.Points(geo, new THREE.PointsMaterial({ color: 0x21d4fd, size: 6, sizeAttenuation: false, depthTest: false }));
      this.markers.renderOrder = 10;
      this.markers.frustumCulled = false;
      this.scene.add(this.markers);
      // frame the face: the controls' box (the whole scene's without them)
      const box = new THREE.Box3();
      if (controls) controls.forEach((c) => box.expandByPoint(new THREE.Vector3(c[0], c[1], c[2])));
      else box.setFromObject(this.root);
      this.target = box.getCenter(new THREE.Vector3());
      this.radius = Math.max(box.getSize(new THREE.Vector3()).length() * 0.75, 1e-6);
      this.camera = new THREE.PerspectiveCamera(30, 1, this.radius / 100, this.radius * 100);
      this.camera.position.copy(this.target).add(new THREE.Vector3(0, 0, this.radius * 3.2));
      this.orbit = new OrbitControls(this.camera, this.canvas);
      this.orbit.target.copy(this.target);
      this.orbit.update();
      this.orbit.addEventListener("change", () => { dirty = true; if (state.linked && !syncing) linkFrom(this); });
      this.vertex = new THREE.Vector3();
    }

    setTime(t) {
      this.mixer.setTime(t);
      this.root.updateMatrixWorld(true);
      const pos = this.markers.geometry.attributes.position;
      this.picks.forEach((p, k) => {
        p.mesh.getVertexPosition(p.index, this.vertex).applyMatrix4(p.mesh.matrixWorld);
        pos.setXYZ(k, this.vertex.x, this.vertex.y, this.vertex.z);
      });
      pos.needsUpdate = true;
    }

    resize() {
      const w = this.cell.clientWidth, h = this.cell.clientHeight;
      if (w && h && (this.w !== w || this.h !== h)) {
        this.w = w; this.h = h;
        this.renderer.setSize(w, h, false);
        this.camera.aspect = w / h;
        this.camera.updateProjectionMatrix();
      }
    }

    render() {
      this.resize();
      this.markers.visible = state.markers;
      this.renderer.render(this.scene, this.camera);
    }
  }

  // linked cameras: every view looks from the same direction at its own face, as near for its size
  function linkFrom(src) {
    syncing = true;
    const off = src.camera.position.clone().sub(src.orbit.target).divideScalar(src.radius);
    for (const v of views) {
      if (v === src) continue;
      v.camera.position.copy(v.orbit.target).addScaledVector(off, v.radius);
      v.camera.up.copy(src.camera.up);
      v.orbit.update();
    }
    syncing = false;
  }

  // ---------------------------------------------------------------- timeline and status strip
  const COLORS = { ok: "#3a9d5d", skip: "#d9534f", cut: "#ffffff", jump: "#e8c547", small: "#f08a24", others: "#9b6bd6" };

  function frameCount() { return take ? take.frames.frame.length : 0; }

  function drawStrip() {
    const c = $("strip"), n = frameCount(), f = take.frames;
    const W = (c.width = Math.max(1, Math.round(c.clientWidth * (window.devicePixelRatio || 1)))), H = c.height;
    const g = c.getContext("2d");
    g.fillStyle = "#111"; g.fillRect(0, 0, W, H);
    for (let i = 0; i < n; i++) {
      const x0 = Math.floor((i * W) / n), x1 = Math.max(x0 + 1, Math.floor(((i + 1) * W) / n));
      g.fillStyle = f.ok[i] ? COLORS.ok : COLORS.skip;
      g.fillRect(x0, 4, x1 - x0, H - 8);
      const fl = f.flags[i] || "";
      if (/\bjump\b|\bfound\b/.test(fl)) { g.fillStyle = COLORS.jump; g.fillRect(x0, 0, x1 - x0, 4); }
      if (/small face/.test(fl)) { g.fillStyle = COLORS.small; g.fillRect(x0, H - 4, x1 - x0, 4); }
      else if (/\bothers\b/.test(fl)) { g.fillStyle = COLORS.others; g.fillRect(x0, H - 4, x1 - x0, 4); }
      if (/\bcut\b/.test(fl)) { g.fillStyle = COLORS.cut; g.fillRect(x0, 0, 2, H); }
    }
    if (n) {
      const x = Math.floor(((state.i + 0.5) * W) / n);
      g.fillStyle = "#21d4fd"; g.fillRect(x - 1, 0, 3, H);
    }
  }

  function describe(i) {
    const f = take.frames;
    if (!frameCount()) return "no frames";
    const what = f.ok[i] ? "retargeted" : `skipped: ${f.reason[i] || "failed"} (held: the last retargeted frame)`;
    const flags = f.flags[i] ? ` · ${f.flags[i]}` : "";
    return `frame ${f.frame[i]} (${i + 1}/${frameCount()}) · ${(f.timestamp[i] - f.timestamp[0]).toFixed(2)} s · ${what}` +
      ` · shot ${f.shot[i]} · face ${Math.round(f.face_px[i])} px${flags}`;
  }

  function setFrame(i) {
    const n = frameCount();
    state.i = Math.max(0, Math.min(n - 1, Math.round(i)));
    if (n) for (const v of views) v.setTime(take.frames.anim_t[state.i]);
    $("scrub").value = String(state.i);
    $("status").textContent = describe(state.i);
    drawStrip();
    dirty = true;
  }

  function togglePlay(on) {
    state.playing = on === undefined ? !state.playing : on;
    if (state.playing && state.i >= frameCount() - 1) state.pos = 0;
    else state.pos = state.i;
    $("play").innerHTML = state.playing ? "&#10074;&#10074;" : "&#9654;";
  }

  let last = performance.now();
  function tick(now) {
    const dt = Math.min(0.25, (now - last) / 1000);
    last = now;
    if (state.playing && frameCount()) {
      state.pos += dt * state.speed * take.fps;
      if (state.pos >= frameCount()) {
        if (state.loop) state.pos %= frameCount();
        else { state.pos = frameCount() - 1; togglePlay(false); }
      }
      if (Math.floor(state.pos) !== state.i) setFrame(Math.floor(state.pos));
    }
    if (dirty) { dirty = false; for (const v of views) v.render(); }
    requestAnimationFrame(tick);
  }

  function wire() {
    $("play").onclick = () => togglePlay();
    $("back").onclick = () => { togglePlay(false); setFrame(state.i - 1); };
    $("fwd").onclick = () => { togglePlay(false); setFrame(state.i + 1); };
    $("scrub").oninput = (e) => setFrame(+e.target.value);
    $("speed").onchange = (e) => { state.speed = +e.target.value; };
    $("loop").onchange = (e) => { state.loop = e.target.checked; };
    $("link").onchange = (e) => { state.linked = e.target.checked; if (state.linked && views.length) linkFrom(views[0]); };
    $("wire").onchange = (e) => {
      state.wire = e.target.checked;
      for (const v of views) v.root.traverse((o) => { if (o.isMesh) [].concat(o.material).forEach((m) => { m.wireframe = state.wire; }); });
      dirty = true;
    };
    $("markers").onchange = (e) => { state.markers = e.target.checked; dirty = true; };
    const strip = $("strip");
    const go = (e) => { const r = strip.getBoundingClientRect(); togglePlay(false); setFrame(Math.floor(((e.clientX - r.left) / r.width) * frameCount())); };
    strip.onpointerdown = (e) => { go(e); strip.setPointerCapture(e.pointerId); strip.onpointermove = go; };
    strip.onpointerup = () => { strip.onpointermove = null; };
    window.addEventListener("keydown", (e) => {
      if (e.target.tagName === "SELECT" || (e.target.tagName === "INPUT" && e.target.type !== "checkbox" && e.target.type !== "range")) return;
      if (e.key === " ") { e.preventDefault(); togglePlay(); }
      else if (e.key === "ArrowLeft") { togglePlay(false); setFrame(state.i - 1); }
      else if (e.key === "ArrowRight") { togglePlay(false); setFrame(state.i + 1); }
    });
    window.addEventListener("resize", () => { drawStrip(); dirty = true; });
  }

  function showTake(doc) {
    take = doc;
    $("title").textContent = `o3dface view: ${take.name}`;
    document.title = `o3dface view: ${take.name}`;
    $("notes").textContent = take.notes.join("; ");
    $("scrub").max = String(Math.max(0, frameCount() - 1));
    setFrame(Math.min(state.i, frameCount() - 1));
  }

  // a take still being written: ask again until it is complete, then load its characters
  function poll() {
    setTimeout(async () => {
      try {
        const doc = await getTake();
        if (doc.complete) { location.reload(); return; }
        showTake(doc);
      } catch (e) { /* the folder may be between two writes: ask again */ }
      poll();
    }, 2000);
  }

  async function main() {
    embedded = $("o3d-take") !== null;
    wire();
    showTake(await getTake());
    const chars = [];
    if (take.source) chars.push(["source (tracked performer)", take.source, "retarget"]);
    for (const t of take.targets) chars.push([t.name, t, "o3dface"]);
    const loaded = await Promise.all(chars.map(async ([label, c, clip]) => {
      try { return [label, await parseGlb(await getGlb(c.glb), c.glb), c.controls, clip]; }
      catch (e) { fail(e.message); return null; }
    }));
    for (const l of loaded) if (l) views.push(new View(...l));
    if (!views.length && take.complete) fail("nothing to show: the take has no character files");
    setFrame(state.i);
    requestAnimationFrame(tick);
    if (!take.complete && !embedded) poll();
    window.o3dview.ready = true;
  }

  window.o3dview = { ready: false, state, views, setFrame, togglePlay, frameCount: () => frameCount(), describe: (i) => describe(i) };
  const start = () => main().catch((e) => { fail(e.message || String(e)); window.o3dview.ready = true; });
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
