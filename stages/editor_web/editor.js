// The landmark editor's page (stages/landmark_editor.py serves it). Every request goes to the
// page's own URL, which carries the editor's token; nothing is loaded from elsewhere.
import * as THREE from "three";
import { OrbitControls } from "./vendor/three/OrbitControls.js";

const COLOURS = { jaw: "#e6194b", brows: "#f58231", nose: "#ffe119", eyes: "#3cb44b", mouth: "#4363d8",
                  cheeks: "#911eb4", forehead: "#42d4f4" };
const $ = (id) => document.getElementById(id);

async function api(path, body) {
  const options = body === undefined ? {} : { method: "POST", body: JSON.stringify(body),
                                                headers: { "Content-Type": "application/json" } };
  const response = await fetch(path, options);
  const data = await response.json();
  if (!response.ok) throw new Error(data.error || response.statusText);
  return data;
}

// -- the points: 68 iBUG points and the named extras, with undo and redo ------------------------

class Points {
  constructor(json, face) {
    this.layout = json.layout;
    this.names = [...Array(json.points.length).keys()].map(String).concat(Object.keys(json.extra));
    this.values = json.points.concat(Object.values(json.extra)).map((p) => p.slice());
    this.extraCount = Object.keys(json.extra).length;
    this.mirror = face.mirror;
    this.undone = []; this.done = [];
    this.groupOf = this.names.map((name, i) => {
      if (i >= json.points.length) return face.extra_groups[name] || "forehead";
      return face.groups.find(([, a, b]) => i >= a && i < b)[0];
    });
  }
  snapshot() { return this.values.map((p) => p.slice()); }
  remember() { this.done.push(this.snapshot()); this.undone = []; }
  undo() { if (this.done.length) { this.undone.push(this.snapshot()); this.values = this.done.pop(); } }
  redo() { if (this.undone.length) { this.done.push(this.snapshot()); this.values = this.undone.pop(); } }
  partner(i) { return i < 68 ? this.mirror[i] : { cheek_left: "cheek_right", cheek_right: "cheek_left" }[this.names[i]]; }
  partnerIndex(i) { const p = this.partner(i); return typeof p === "string" ? this.names.indexOf(p) : p; }
  // the face's mirror plane: through the midline, normal from the right eye's outer corner to the left's
  reflect(point) {
    const a = this.values[36], b = this.values[45];
    const n = a.map((v, k) => b[k] - v); const length = Math.hypot(...n); const u = n.map((v) => v / length);
    const centre = a.map((v, k) => (v + b[k]) / 2);
    const d = point.reduce((s, v, k) => s + (v - centre[k]) * u[k], 0);
    return point.map((v, k) => v - 2 * d * u[k]);
  }
  json() {
    const points = this.values.slice(0, this.values.length - this.extraCount);
    const extra = {};
    this.names.slice(points.length).forEach((name, k) => { extra[name] = this.values[points.length + k]; });
    return { layout: this.layout, points, extra };
  }
}

// -- a mesh in three.js: orbit and zoom; a dragged point slides on the surface (the server casts) -----

class MeshView {
  constructor(container, face, points, editor) {
    this.points = points; this.editor = editor;
    const { vertices, triangles } = face.geometry;
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(vertices, 3));
    geometry.setIndex(new THREE.BufferAttribute(triangles, 1));
    geometry.computeVertexNormals();
    geometry.computeBoundingBox();
    const box = geometry.boundingBox; const centre = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3()).length();
    // no antialiasing: multisampling is what costs most on a software renderer (headless, no GPU)
    this.renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.renderer.setSize(container.clientWidth, container.clientHeight);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color("#222222");
    this.camera = new THREE.PerspectiveCamera(30, container.clientWidth / container.clientHeight, size / 100, size * 10);
    this.camera.position.set(centre.x, centre.y, centre.z + size * 1.6); // the face looks along +z
    this.scene.add(new THREE.HemisphereLight("#ffffff", "#444444", 2.0));
    const light = new THREE.DirectionalLight("#ffffff", 1.5); light.position.set(0, 1, 2); this.camera.add(light);
    this.scene.add(this.camera);
    // Lambert: the cheapest lit shader to compile, which matters on a software renderer
    this.scene.add(new THREE.Mesh(geometry, new THREE.MeshLambertMaterial({ color: "#d8b8a0", side: THREE.DoubleSide })));
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.copy(centre); this.controls.update();
    this.controls.addEventListener("change", () => this.render());
    const sphere = new THREE.SphereGeometry(size * 0.006, 12, 8);
    const materials = Object.fromEntries(Object.entries(COLOURS).map(([g, c]) => [g, new THREE.MeshBasicMaterial({ color: c })]));
    this.markers = points.values.map((p, i) => {
      const marker = new THREE.Mesh(sphere, materials[points.groupOf[i]]);
      marker.userData.index = i; this.scene.add(marker); return marker;
    });
    this.raycaster = new THREE.Raycaster();
    const canvas = this.renderer.domElement;
    canvas.addEventListener("pointerdown", (e) => this.down(e));
    canvas.addEventListener("pointermove", (e) => this.move(e));
    canvas.addEventListener("pointerup", () => this.up());
    this.update();
  }
  ray(event) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(((event.clientX - rect.left) / rect.width) * 2 - 1,
                                  -((event.clientY - rect.top) / rect.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    return this.raycaster.ray;
  }
  down(event) {
    this.ray(event);
    const hit = this.raycaster.intersectObjects(this.markers)[0];
    if (!hit) return;
    this.dragging = hit.object.userData.index; this.controls.enabled = false;
    this.points.remember(); this.editor.select(this.dragging);
  }
  // A drag sends one cast at a time and keeps only the newest pointer position meanwhile, so that a fast
  // drag (or a busy server) ends where the pointer was released rather than where the first cast went.
  move(event) {
    if (this.dragging === undefined) return;
    this.pendingRay = this.ray(event).clone();
    if (!this.casting) this.casting = this.castPending(this.dragging).finally(() => { this.casting = null; });
  }
  async castPending(i) {
    while (this.pendingRay) {
      const ray = this.pendingRay; this.pendingRay = null;
      try {
        const { point } = await api("api/cast", { item: this.editor.item, origin: ray.origin.toArray(),
                                                   direction: ray.direction.toArray() });
        if (point) await this.editor.place(i, point);
      } catch (error) { $("status").textContent = `not moved: ${error.message}`; return; }
    }
  }
  async up() {
    if (this.dragging === undefined) return;
    this.dragging = undefined; this.controls.enabled = true;
    if (this.casting) await this.casting;
    this.editor.changed();
  }
  update() { this.points.values.forEach((p, i) => this.markers[i].position.set(...p)); this.render(); }
  render() { this.renderer.render(this.scene, this.camera); }
  // where point i is drawn, in page pixels (for the tests and for picking by hand)
  screenOf(i) {
    const v = new THREE.Vector3(...this.points.values[i]).project(this.camera);
    const rect = this.renderer.domElement.getBoundingClientRect();
    return [rect.left + (v.x + 1) / 2 * rect.width, rect.top + (1 - v.y) / 2 * rect.height];
  }
  snap(point) { return api("api/closest", { item: this.editor.item, point }).then((r) => r.point); }
}

// -- a photo: points drawn over it, dragged in pixels ------------------------------------------------

class PhotoView {
  constructor(container, face, points, editor) {
    this.points = points; this.editor = editor;
    const scale = Math.min(container.clientWidth / face.width, container.clientHeight / face.height);
    this.scale = scale;
    const holder = document.createElement("div"); holder.id = "photo";
    holder.style.width = `${face.width * scale}px`; holder.style.height = `${face.height * scale}px`;
    const image = document.createElement("img");
    image.src = `api/photo?item=${encodeURIComponent(editor.item)}`;
    image.width = face.width * scale; image.height = face.height * scale;
    const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
    svg.setAttribute("width", face.width * scale); svg.setAttribute("height", face.height * scale);
    svg.setAttribute("viewBox", `0 0 ${face.width} ${face.height}`);
    holder.append(image, svg); container.appendChild(holder);
    this.svg = svg;
    const radius = Math.max(face.width, face.height) / 160;
    this.circles = points.values.map((p, i) => {
      const circle = document.createElementNS("http://www.w3.org/2000/svg", "circle");
      circle.setAttribute("r", radius); circle.setAttribute("fill", COLOURS[points.groupOf[i]]);
      circle.addEventListener("pointerdown", (e) => { this.dragging = i; points.remember(); editor.select(i);
                                                      svg.setPointerCapture(e.pointerId); });
      svg.appendChild(circle); return circle;
    });
    svg.addEventListener("pointermove", (e) => {
      if (this.dragging === undefined) return;
      const rect = svg.getBoundingClientRect();
      editor.place(this.dragging, [(e.clientX - rect.left) / scale, (e.clientY - rect.top) / scale]);
    });
    svg.addEventListener("pointerup", () => { if (this.dragging !== undefined) editor.changed(); this.dragging = undefined; });
    this.update();
  }
  update() { this.points.values.forEach((p, i) => { this.circles[i].setAttribute("cx", p[0]); this.circles[i].setAttribute("cy", p[1]); }); }
  screenOf(i) {
    const rect = this.svg.getBoundingClientRect(); const p = this.points.values[i];
    return [rect.left + p[0] * this.scale, rect.top + p[1] * this.scale];
  }
  snap(point) { return Promise.resolve(point); }
}

// -- the page ------------------------------------------------------------------------------------------

class Editor {
  constructor() { this.ready = false; }
  async start() {
    const { items, reruns } = await api("api/items");
    const select = $("item");
    items.forEach((item) => select.add(new Option(item, item)));
    select.addEventListener("change", () => this.open(select.value));
    $("undo").onclick = () => { this.points.undo(); this.changed(); };
    $("redo").onclick = () => { this.points.redo(); this.changed(); };
    $("reset-point").onclick = () => this.reset(false);
    $("reset-all").onclick = () => this.reset(true);
    $("save").onclick = () => this.save();
    $("rerun").onclick = () => this.rerun();
    $("rerun-panel").hidden = !reruns;
    this.reruns = reruns;
    document.addEventListener("keydown", (e) => {
      if (e.ctrlKey && e.key === "z") $("undo").click();
      if (e.ctrlKey && e.key === "y") $("redo").click();
    });
    const wanted = new URLSearchParams(location.search).get("item");
    if (items.length) await this.open(wanted && items.includes(wanted) ? wanted : items[0]);
    else $("status").textContent = "No neutral in this folder.";
  }
  async open(item) {
    this.ready = false; this.item = item; $("item").value = item;
    $("status").textContent = `Opening ${item}…`;
    const query = `item=${encodeURIComponent(item)}`;
    const binary = (what) => fetch(`api/geometry?${query}&what=${what}`).then((r) => r.arrayBuffer());
    const face = await api(`api/face?${query}`);
    if (!face.photo) {
      const [vertices, triangles] = await Promise.all([binary("vertices"), binary("triangles")]);
      face.geometry = { vertices: new Float32Array(vertices), triangles: new Uint32Array(triangles) };
    }
    this.points = new Points(face.landmarks, face);
    this.automatic = null;
    const container = $("view"); container.replaceChildren();
    this.view = face.photo ? new PhotoView(container, face, this.points, this) : new MeshView(container, face, this.points, this);
    $("legend").replaceChildren(...Object.entries(COLOURS).map(([group, colour]) => {
      const li = document.createElement("li"); li.innerHTML = `<span style="background:${colour}"></span>${group}`; return li;
    }));
    $("status").textContent = face.saved ? "landmarks.json as saved" : "detected automatically (not saved yet)";
    this.ready = true;
    if (this.reruns) this.dryRun();
  }
  select(i) { this.selected = i; $("selected").textContent = `point ${this.points.names[i]} (${this.points.groupOf[i]})`; }
  async place(i, point) {
    this.points.values[i] = point;
    if ($("mirror").checked) {
      const j = this.points.partnerIndex(i);
      if (j !== undefined && j !== i) this.points.values[j] = await this.view.snap(this.points.reflect(point));
    }
    this.view.update();
  }
  changed() { this.view.update(); $("status").textContent = "edited (not saved)"; }
  async reset(all) {
    if (!this.automatic) this.automatic = await api(`api/automatic?item=${encodeURIComponent(this.item)}`);
    const automatic = new Points(this.automatic, { mirror: [], groups: [["jaw", 0, 68]], extra_groups: {} });
    this.points.remember();
    automatic.values.forEach((p, i) => { if (all || i === this.selected) this.points.values[i] = p; });
    this.changed();
  }
  async save() {
    if (this.view.casting) await this.view.casting; // a drag still in flight: save where it ends
    try {
      const saved = await api("api/save", { item: this.item, landmarks: this.points.json() });
      $("status").textContent = `saved ${saved.saved}` + (saved.backup ? `; the previous one is ${saved.backup}` : "");
      if (this.reruns) await this.dryRun();
    } catch (error) { $("status").textContent = `not saved: ${error.message}`; }
  }
  async dryRun() {
    const plan = await api("api/dry-run");
    const list = $("dry-run"); list.replaceChildren();
    const jobs = Object.entries(plan.jobs).filter(([rule]) => rule !== "all");
    if (!plan.ok) list.innerHTML = "<li>the dry run failed: see the terminal</li>";
    else if (!jobs.length) list.innerHTML = "<li>nothing: the results are up to date</li>";
    jobs.forEach(([rule, count]) => { const li = document.createElement("li"); li.textContent = `${rule}: ${count}`; li.dataset.rule = rule; list.appendChild(li); });
  }
  async rerun() {
    $("rerun-status").textContent = "running…";
    const done = await api("api/rerun", { item: this.item });
    $("rerun-status").textContent = done.ok ? "done" : "the run failed (its log is below)";
    const pictures = $("pictures"); pictures.replaceChildren();
    done.pictures.forEach((name) => { const img = document.createElement("img"); img.src = `api/picture?name=${encodeURIComponent(name)}&t=${Date.now()}`; img.alt = name; pictures.appendChild(img); });
    if (!done.ok) { const pre = document.createElement("pre"); pre.textContent = done.log; pictures.appendChild(pre); }
    await this.dryRun();
  }
  screenOf(i) { return this.view.screenOf(i); }
}

window.editor = new Editor();
window.editor.start().catch((error) => { $("status").textContent = `error: ${error.message}`; });
