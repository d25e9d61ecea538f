// gambol studio: the page. One WebSocket to the studio node (requests with ids, pushed frames).
"use strict";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token") || "";
// this page's id: its requests carry it, so its undo and redo are its own (another tab on the studio has its own;
// a reload is a new page, with a new history)
const TAB = (window.crypto && crypto.randomUUID) ? crypto.randomUUID()
  : `${Date.now().toString(36)}-${Math.random().toString(36).slice(2)}`;
const S = {            // everything the page knows; window.studio exposes it to tests and the bench
  ws: null, nextId: 1, waiting: {}, hello: null, pose: null, view: null, frames: 0, lastFrame: null,
  chart: [], chartJoints: ["right_elbow", "right_shoulder_x"], seq: null, seqName: null, selState: null,
  selEdge: null, thumbs: {}, active: null, errors: [], marks: {}, connections: 0, disconnects: 0,
};
window.studio = S;
S.tab = TAB;

function status(text, ok) { const el = $("status"); el.textContent = text || ""; el.className = ok ? "ok" : ""; if (!ok && text) S.errors.push(text); }

const MAX_REQUEST_BYTES = 8 * 1024 * 1024;  // the studio's max_msg_size (gambol/studio/server.py)
function request(op, args = {}) {
  // a closed socket drops what is sent without a word: refuse here instead, so no click is lost silently
  if (!S.ws || S.ws.readyState !== WebSocket.OPEN)
    return Promise.reject(new Error(`${op}: not done: not connected to the studio (reconnecting)`));
  const id = S.nextId++;
  const text = JSON.stringify({ id, op, tab: TAB, ...args });
  // the studio would close the socket on a message over its limit: say so instead. Its UTF-8 bytes are counted
  // only when they could be over it (a character is at most 3 bytes of UTF-8 per UTF-16 unit)
  const bytes = text.length > MAX_REQUEST_BYTES / 3 ? new TextEncoder().encode(text).length : 0;
  if (bytes > MAX_REQUEST_BYTES)
    return Promise.reject(new Error(`${op}: not sent: the request is ${(bytes / 1048576).toFixed(1)} MiB, ` +
                                    "over the studio's 8 MiB limit"));
  return new Promise((resolve, reject) => {
    S.waiting[id] = { resolve, reject, op };
    S.ws.send(text);
  });
}
async function call(op, args) {
  try { return await request(op, args); } catch (e) { status(String(e.message || e)); e.shown = true; throw e; }
}
// a click's or a field's action: a refusal is said in the status line (never an uncaught error in the console)
// and the fields are put back to what the studio holds (a field never shows a value that was refused)
function guard(fn, putBack) {
  return async (...args) => {
    try { await fn(...args); } catch (e) {
      if (!e.shown) status(String(e.message || e));
      if (putBack) putBack(); else if (S.pose) showPose(S.pose);
    }
  };
}
// what a number field holds: a finite number, or `empty` for an empty field (undefined: empty is refused).
// A field of type number reads "" for text it cannot parse ("abc", "1e", "--5"): that is refused, not empty
function readNumber(el, what, empty) {
  if (el.validity && el.validity.badInput) throw new Error(`${what}: not a number; not changed`);
  if (el.value.trim() === "") {
    if (empty === undefined) throw new Error(`${what}: empty; type a number (not changed)`);
    return empty;
  }
  const v = Number(el.value);
  if (!Number.isFinite(v)) throw new Error(`${what}: ${el.value.slice(0, 40)} is not a finite number; not changed`);
  return v;
}

function pill(text, kind) { $("conn").textContent = text; $("conn").className = `pill ${kind}`; }

function closeReason(ev) {
  if (ev.code === 1009) return " (a message over the studio's 8 MiB limit)";
  if (ev.code === 1006) return " (it broke: the studio stopped, the network dropped, or the studio refused what was sent)";
  return ev.reason ? ` (${ev.reason})` : ` (code ${ev.code})`;
}

let retryMs = 500;   // the wait before the next connection attempt: doubled up to 5 s, back to 0.5 s once live
function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(token)}&tab=${encodeURIComponent(TAB)}`);
  S.ws = ws;
  ws.onopen = () => {
    retryMs = 500;
    pill("live", "good");
    if (S.connections++ > 0) status("reconnected to the studio", true);   // its hello brings the editors back
  };
  ws.onclose = (ev) => {
    if (S.ws !== ws) return;
    // what was asked and not answered is not done: each asker hears so (a save must not vanish)
    const why = closeReason(ev);
    for (const w of Object.values(S.waiting)) w.reject(new Error(`${w.op}: not done: the connection closed${why}`));
    S.waiting = {};
    S.disconnects++;
    pill("reconnecting", "bad");
    status(`the connection to the studio closed${why}; reconnecting`);
    setTimeout(connect, retryMs);
    retryMs = Math.min(retryMs * 2, 5000);
  };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.re !== undefined && m.type === undefined) {
      const w = S.waiting[m.re]; delete S.waiting[m.re];
      if (w) (m.ok ? w.resolve(m.result) : w.reject(new Error(m.error)));
      return;
    }
    if (m.type === "frame") onFrame(m);
    else if (m.type === "hello") onHello(m);
    else if (m.type === "error" || m.type === "sim_error") status((m.type === "sim_error" ? "the sim refused: " : "") + m.message);
    else if (m.type === "mode") {
      $("mode").value = m.mode;
      if (m.seq) showRun(m.seq);               // a Reset stops a running sequence: the page shows it at once
      if (m.said) status(m.said, true);
    }
    else if (m.type === "mark") { S.marks[m.n] = m; }
  };
}

// ---------------------------------------------------------------- hello: build the editors
function onHello(h) {
  S.hello = h;
  S.hellos = (S.hellos || 0) + 1;
  S.view.setModel(h);
  S.view.preset("front");
  $("mode").value = h.mode;
  const eff = $("effector"); eff.innerHTML = "";
  for (const e of h.effectors) eff.add(new Option(e, e));
  buildSliders(h);
  const cj = $("chart-joints"); cj.innerHTML = "";
  for (const j of h.joints) { const o = new Option(j.name, j.name); o.selected = S.chartJoints.includes(j.name); cj.add(o); }
  cj.size = 4;
  fillSeqFiles(h.sequences);
  showPose(h.pose);
  if (h.pose.restored) status(`restored ${h.pose.restored} unsaved pose(s) from the autosave journal`, true);
  if (h.pose.errors && h.pose.errors.length) status(h.pose.errors.join("\n"));
  restoreDraft(h);
  const lg = $("legend"); lg.innerHTML = "";
  for (const [k, c] of Object.entries(window.LAYER_COLORS)) lg.innerHTML += `<span style="color:${c}">&#9679; ${k}</span>`;
}

function buildSliders(h) {
  const box = $("sliders"); box.innerHTML = "";
  const byName = {}; h.joints.forEach((j) => { byName[j.name] = j; });
  const limbs = Object.entries(h.limbs);
  const inLimb = new Set(limbs.flatMap(([, js]) => js));
  const rest = h.joints.map((j) => j.name).filter((n) => !inLimb.has(n));
  if (rest.length) limbs.push(["other", rest]);
  for (const [limb, joints] of limbs) {
    const div = document.createElement("div"); div.className = "limb";
    div.innerHTML = `<h4>${limb}</h4>`;
    for (const name of joints) {
      const j = byName[name]; if (!j) continue;
      const row = document.createElement("div"); row.className = "joint"; row.id = `row-${name}`;
      row.innerHTML = `<span class="name" title="${name}: ${j.lo.toFixed(0)}..${j.hi.toFixed(0)} deg">${name}</span>` +
        `<input type="range" id="s-${name}" min="${j.lo}" max="${j.hi}" step="0.5" aria-label="${name}">` +
        `<input type="number" id="n-${name}" min="${j.lo}" max="${j.hi}" step="0.5" aria-label="${name} degrees">` +
        `<input type="number" id="ks-${name}" placeholder="ks" min="0" step="10" title="ks_joint (N m/rad); empty: ${j.ks}">` +
        `<input type="number" id="kd-${name}" placeholder="kd" min="0" step="1" title="kd (N m s/rad); empty: ${j.kd}">`;
      div.appendChild(row);
      const s = row.querySelector(`#s-${name}`), n = row.querySelector(`#n-${name}`);
      s.addEventListener("input", () => { n.value = s.value; n.dataset.shown = n.value; sliderMoved(name, +s.value); });
      const putBack = () => { n.value = n.dataset.shown ?? ""; };   // a refused number: the pose's value again
      n.addEventListener("change", guard(async () => {
        const deg = readNumber(n, `${name} degrees`), typed = n.value;
        n.dataset.shown = n.value;
        const st = await setJoint(name, deg);
        const got = st.full[name];
        if (Math.abs(got - deg) > 0.01) status(`${name}: ${typed.slice(0, 40)} deg is outside its range ` +
                                               `${j.lo.toFixed(0)}..${j.hi.toFixed(0)}: set to ${got}`, true);
      }, putBack));
      for (const k of ["ks", "kd"]) row.querySelector(`#${k}-${name}`).addEventListener("change", guard(() => setGain(name)));
    }
    box.appendChild(div);
  }
}

// slider moves are sent as they come, at most one request in flight (the last value always goes out)
let inflight = false, queued = null;
function sliderMoved(joint, deg) {
  S.lastSlider = { joint, deg, t: performance.now() };
  if (!S.chartJoints.includes(joint)) { S.chartJoints = [joint, ...S.chartJoints].slice(0, 3); syncChartSelect(); }
  if (inflight) { queued = [joint, deg]; return; }
  inflight = true;
  request("pose.set_joint", { joint, deg, pose: shown() }).then((st) => { showPose(st, joint); }).catch((e) => status(e.message))
    .finally(() => { inflight = false; if (queued) { const q = queued; queued = null; sliderMoved(q[0], q[1]); } });
}
async function setJoint(joint, deg) { const st = await call("pose.set_joint", { joint, deg, pose: shown() }); showPose(st); return st; }
async function setGain(joint) {   // an empty field: the character's default gain
  const ks = readNumber($(`ks-${joint}`), `${joint} ks`, null), kd = readNumber($(`kd-${joint}`), `${joint} kd`, null);
  showPose(await call("pose.set_gain", { joint, ks, kd, pose: shown() }));
}
// the pose this page shows: every edit names it, so an edit from this page never lands on a pose another page
// (a second tab on the same studio) opened meanwhile
function shown() { return S.pose && S.pose.current ? S.pose.current : null; }

function showPose(st, skipJoint) {
  S.pose = st;
  const list = $("pose-list"); const cur = st.current;
  list.innerHTML = "";
  for (const p of st.poses) list.add(new Option(`${p.name}${p.dirty ? " *" : ""}  (${p.origin})`, p.name, false, p.name === cur));
  $("pose-origin").textContent = st.origin || "";
  $("pose-dirty").hidden = !(st.pose && st.pose.dirty);
  $("btn-undo").disabled = !st.can_undo; $("btn-redo").disabled = !st.can_redo;
  if (!st.pose) return;
  $("pose-gain").value = st.pose.pose_gain;
  $("pose-blend").value = st.pose.blend === null ? "" : st.pose.blend;
  for (const [j, deg] of Object.entries(st.full)) {
    if (j === skipJoint) continue;
    const s = $(`s-${j}`), n = $(`n-${j}`); if (!s) continue;
    // a number the user is typing (focused, changed since it was shown, not yet committed with Enter) is not
    // overwritten by an answer to an earlier request (a New still in flight): the edit would be lost
    const typing = n === document.activeElement && n.value !== (n.dataset.shown ?? n.value);
    s.value = deg;
    if (!typing) { n.value = (+deg).toFixed(1); n.dataset.shown = n.value; }
    const g = st.pose.gains[j] || {};
    $(`ks-${j}`).value = g.ks ?? ""; $(`kd-${j}`).value = g.kd ?? "";
  }
  refreshBalance();
}

let balanceTimer = null;
function refreshBalance() {
  clearTimeout(balanceTimer);
  balanceTimer = setTimeout(async () => {
    try {
      const b = await request("pose.balance", { pose: shown() });
      const el = $("balance");
      el.textContent = b.margin_cm === null ? "margin n/a" : `margin ${b.margin_cm.toFixed(1)} cm`;
      el.className = "pill " + (b.margin_cm !== null && b.margin_cm > 0 ? "good" : "bad");
      el.title = b.support_points < 3 ? "support is a line or point" : "COM over the feet, placed flat";
    } catch (e) { /* shown by the edit that caused it */ }
  }, 400);   // after the edits pause: the check costs a placement of the whole body
}

// ---------------------------------------------------------------- pose buttons
function bindPose() {
  $("pose-list").addEventListener("change", guard(async () => showPose(await call("pose.open", { name: $("pose-list").value }))));
  const named = (op, extra) => async () => {
    const nm = $("pose-name-input").value.trim();
    try { showPose(await request(op, extra(nm))); status(`${op.split(".")[1]}: ${nm || S.pose.current}`, true); $("pose-name-input").value = ""; }
    catch (e) { status(e.message); }
  };
  $("btn-new").onclick = named("pose.new", (nm) => ({ name: nm, base: "Stand" }));
  $("btn-duplicate").onclick = named("pose.duplicate", (nm) => ({ name: S.pose.current, new_name: nm }));
  $("btn-rename").onclick = named("pose.rename", (nm) => ({ name: S.pose.current, new_name: nm }));
  $("btn-delete").onclick = async () => {
    const nm = S.pose.current;
    try {
      showPose(await request("pose.delete", { name: nm }));
      status(`deleted ${nm}` + (S.run && S.run.running ? " (the running sequence keeps the poses it started with)" : ""), true);
    } catch (e) { status(e.message); }
  };
  $("btn-save").onclick = async () => {
    try { const st = await request("pose.save", { name: S.pose.current }); showPose(st); status(`saved ${st.current} to ${st.saved}`, true); }
    catch (e) { status(e.message); }
  };
  $("btn-undo").onclick = guard(async () => showPose(await call("pose.undo")));
  $("btn-redo").onclick = guard(async () => showPose(await call("pose.redo")));
  $("btn-mirror-lr").onclick = guard(async () => showPose(await call("pose.mirror", { direction: "left_to_right", pose: shown() })));
  $("btn-mirror-rl").onclick = guard(async () => showPose(await call("pose.mirror", { direction: "right_to_left", pose: shown() })));
  // an empty or unreadable pose gain is refused (it used to be sent as 0: a limp character, without a word)
  $("pose-gain").onchange = guard(async () => showPose(await call("pose.set", { key: "pose_gain", value: readNumber($("pose-gain"), "pose gain"), pose: shown() })));
  $("pose-blend").onchange = guard(async () => showPose(await call("pose.set", { key: "blend", value: readNumber($("pose-blend"), "blend", null), pose: shown() })));
  $("effector").onchange = guard(() => pickEffector($("effector").value));
  $("btn-ik").onclick = guard(async () => {
    const t = ["x", "y", "z"].map((a) => readNumber($(`ik-${a}`), `IK ${a}`));
    const st = await call("pose.ik", { effector: $("effector").value, target: t, pose: shown() });
    ikDone(st);
  });
  $("mode").onchange = guard(() => call("preview.mode", { mode: $("mode").value }));
  $("btn-reset").onclick = guard(() => call("preview.reset"));
  document.addEventListener("keydown", (ev) => {
    // with Shift the key is "Z"; a focused slider, checkbox or list is no text field: the studio's shortcuts
    // apply there (they used to be swallowed after a slider was moved). In a text or number field Ctrl-Z is the
    // field's own undo; Ctrl-S commits the field first (its change is sent before the save)
    if (!(ev.ctrlKey || ev.metaKey)) return;
    const key = ev.key.toLowerCase(), el = ev.target;
    const textField = el.tagName === "TEXTAREA" || (el.tagName === "INPUT" && !["range", "checkbox", "radio", "button"].includes(el.type));
    if (key === "z" && !textField) { ev.preventDefault(); $(ev.shiftKey ? "btn-redo" : "btn-undo").click(); }
    if (key === "s") {
      ev.preventDefault();
      if (textField) el.blur();
      if (!$("pane-seq").hidden) $("btn-seq-save").click(); else $("btn-save").click();
    }
  });
}

// IK: the page drags a target in the live view; the solve happens in the pose's own frame (the character
// placed flat-footed at the origin, as gambol pose ik), so the drag's offset is carried across
let ikOffset = [0, 0, 0], ikBusy = false, ikPending = null;
async function pickEffector(name, livePos) {
  $("effector").value = name;
  S.view.selectedEffector = name;
  const r = await call("pose.effector", { effector: name, pose: shown() });
  const live = livePos || S.view.bodyPos(S.hello.effector_links[name]) || r.pos;
  ikOffset = [r.pos[0] - live[0], r.pos[1] - live[1], r.pos[2] - live[2]];
  S.view.ikTarget = live.slice();
  ["x", "y", "z"].forEach((a, i) => { $(`ik-${a}`).value = r.pos[i].toFixed(3); });
}
function dragTarget(name, live, final) {
  const t = [live[0] + ikOffset[0], live[1] + ikOffset[1], live[2] + ikOffset[2]];
  ["x", "y", "z"].forEach((a, i) => { $(`ik-${a}`).value = t[i].toFixed(3); });
  if (ikBusy) { ikPending = [name, live, final]; return; }
  ikBusy = true;
  request("pose.ik", { effector: name, target: t, pose: shown() }).then(ikDone).catch((e) => status(e.message)).finally(() => {
    ikBusy = false; if (ikPending) { const p = ikPending; ikPending = null; dragTarget(...p); }
  });
}
function ikDone(st) {
  showPose(st);
  if (st.ik) $("ik-result").textContent = st.ik.reached ? "reached" : `${(100 * st.ik.error_m).toFixed(1)} cm short`;
}

// ---------------------------------------------------------------- frames, chart
function onFrame(f) {
  S.frames++; S.lastFrame = f; S.view.setFrame(f);
  if (S.frameHook) S.frameHook(f);     // the bench's probe (bench/studio.py): sees every frame as it comes
  const names = f.joint_names || S.jointNames; if (f.joint_names) S.jointNames = f.joint_names;
  if (names && f.q.length) {
    const row = { t: f.t };
    for (const j of S.chartJoints) { const i = names.indexOf(j); if (i >= 0) row[j] = [f.q[i] * 57.29578, f.target[i] * 57.29578]; }
    S.chart.push(row); if (S.chart.length > 1000) S.chart.splice(0, S.chart.length - 1000);
  }
  if (f.seq) showRun(f.seq, f.history);
  if (S.pose && f.version > S.pose.version) syncPose();
}
// another page on this studio (a second tab) edited or opened a pose: this page shows its own pose as the studio
// now holds it (it used to show a stale pose, and its next edit landed on the pose the other page had opened)
let syncing = false;
function syncPose() {
  if (syncing || inflight || ikBusy || Object.keys(S.waiting).length) return;
  syncing = true;
  const name = shown();
  request("pose.view", { name }).then((st) => {
    showPose(st);
    if (name && st.current !== name) status(`${name} is not in the library any more (deleted or renamed in another page)`);
  }).catch(() => { /* the connection's own message says it */ }).finally(() => { syncing = false; });
}
function syncChartSelect() { for (const o of $("chart-joints").options) o.selected = S.chartJoints.includes(o.value); }
function drawChart() {
  const c = $("chart"), g = c.getContext("2d"), W = c.width, H = c.height;
  g.fillStyle = "#202329"; g.fillRect(0, 0, W, H);
  const rows = S.chart; if (rows.length < 2) return;
  const t1 = rows[rows.length - 1].t, t0 = t1 - 8;
  let lo = Infinity, hi = -Infinity;
  for (const r of rows) for (const j of S.chartJoints) if (r[j]) { lo = Math.min(lo, r[j][0], r[j][1]); hi = Math.max(hi, r[j][0], r[j][1]); }
  if (!isFinite(lo)) return;
  if (hi - lo < 10) { const m = (hi + lo) / 2; lo = m - 5; hi = m + 5; }
  const X = (t) => (t - t0) / 8 * (W - 40) + 36, Y = (v) => H - 12 - (v - lo) / (hi - lo) * (H - 24);
  g.fillStyle = "#889"; g.font = "10px sans-serif"; g.fillText(hi.toFixed(0), 2, 12); g.fillText(lo.toFixed(0), 2, H - 4);
  const cols = ["#6cf", "#fb6", "#9e6", "#f7a"];
  S.chartJoints.forEach((j, k) => {
    for (const which of [1, 0]) {
      g.strokeStyle = cols[k % 4]; g.lineWidth = which ? 1 : 1.6; g.setLineDash(which ? [4, 3] : []);
      g.beginPath(); let first = true;
      for (const r of rows) { if (r.t < t0 || !r[j]) continue; const x = X(r.t), y = Y(r[j][which]); first ? g.moveTo(x, y) : g.lineTo(x, y); first = false; }
      g.stroke();
    }
    g.setLineDash([]); g.fillStyle = cols[k % 4]; g.fillText(j, 40 + 110 * k, 12);
  });
}

// ---------------------------------------------------------------- sequence editor
function fillSeqFiles(files) {
  const sel = $("seq-files"); sel.innerHTML = "";
  for (const f of files) sel.add(new Option(`${f.name} (${f.origin})`, f.name));
}
const TRIGGER_KINDS = ["timer", "contact", "sensor", "action", "command", "event"];
const EVENT_KINDS = ["pose", "contact_begin", "contact_end", "attach", "detach", "physics", "controller", "sensor", "node", "fall", "error", "score", "layer", "input", "transition"];

async function openSeq(name) {
  const r = await call("seq.open", { name });
  S.seq = r.doc; S.seqName = r.name; S.seqPath = r.path; seqClean();
  $("seq-file").textContent = r.path; $("seq-save-name").value = r.name;
  const names = Object.keys((S.seq.sequences) || {});
  S.curSeq = names[0] || null;
  fillSeqSelect();
  $("seq-errors").textContent = (r.errors || []).join("\n");
  S.selState = null; S.selEdge = null;
  await loadThumbs();
  renderSeq(r.graph);
}
function fillSeqSelect() {
  const sel = $("seq-select"); sel.innerHTML = "";
  for (const n of Object.keys(S.seq.sequences || {})) sel.add(new Option(n, n, false, n === S.curSeq));
}
function curSeq() { return S.seq && S.curSeq ? S.seq.sequences[S.curSeq] : null; }
async function loadThumbs() {
  const poses = new Set();
  for (const sq of Object.values(S.seq.sequences || {})) for (const st of Object.values(sq.states || {})) if (st && st.pose) poses.add(st.pose);
  const need = [...poses].filter((p) => !S.thumbs[p]);
  for (let i = 0; i < need.length; i += 256)   // the studio answers at most 256 poses per request
    Object.assign(S.thumbs, await call("pose.thumbs", { names: need.slice(i, i + 256) }));
}
// the sequence being edited lives in the page until it is saved: every edit (each ends in recheck) is kept by the
// studio in the project (.gambol-studio/sequence-draft.json), so a reload, a closed tab or a restarted studio
// loses none of it; the next page restores it, marked unsaved, and says so
function seqDirty() {
  S.seqDirty = true;
  $("seq-file").textContent = `${S.seqPath || S.seqName} (unsaved)`;
  request("seq.draft", { doc: S.seq, name: S.seqName || "untitled", path: S.seqPath || null, sequence: S.curSeq || null,
                         save_name: $("seq-save-name").value || null })
    .catch((e) => status(`the unsaved sequence is not kept by the studio (${e.message}): save it`));
}
function seqClean() { S.seqDirty = false; request("seq.draft", { doc: null }).catch(() => { /* said by the connection */ }); }
function keepDraft(what) {   // true: the person chose to keep the unsaved sequence (nothing is dropped silently)
  if (!S.seqDirty) return false;
  if (window.confirm(`The sequence ${S.seqName} has unsaved edits. Discard them and ${what}?`)) return false;
  status(`not done: ${S.seqName} has unsaved edits (save it, or confirm to discard them)`);
  return true;
}
async function restoreDraft(h) {
  if (h.seq_draft_error) status(h.seq_draft_error);
  const d = h.seq_draft;
  if (!d || S.seq) return;
  S.seq = d.doc; S.seqName = d.name; S.seqPath = d.path; S.curSeq = d.sequence || Object.keys(d.doc.sequences || {})[0] || null;
  $("seq-save-name").value = d.save_name || d.name || "";
  fillSeqSelect(); S.selState = null;
  try { await loadThumbs(); await recheck(); } catch (e) { /* said by call */ }
  fillRunStates();
  status(`restored the unsaved sequence file ${d.name} from the autosave (not saved yet)`, true);
}
async function recheck() {
  if (S.seq) seqDirty();
  const r = await call("seq.check", { doc: S.seq, where: S.seqPath || S.seqName });
  $("seq-errors").textContent = (r.errors || []).join("\n");
  renderSeq(r.graph);
  return r;
}

function layout(states) {
  const n = states.length, pos = {}, W = 520, H = 360;
  states.forEach((s, i) => {
    const a = -Math.PI / 2 + 2 * Math.PI * i / Math.max(1, n);
    pos[s] = n === 1 ? [W / 2, H / 2] : [W / 2 + 190 * Math.cos(a), H / 2 + 125 * Math.sin(a)];
  });
  pos["*"] = [30, 24];
  return pos;
}
function placeTargets(pos, edges) {  // a transition to another sequence ends at a node of its own, top right
  let k = 0;
  for (const e of edges) if (!(e.to in pos)) pos[e.to] = [470, 24 + 34 * k++];
}
function renderSeq(graphs) {
  S.graph = graphs;
  const svg = $("graph"); svg.innerHTML = '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#9ab"/></marker></defs>';
  const gr = graphs && graphs[S.curSeq]; if (!gr) return;
  const pos = layout(gr.states); placeTargets(pos, gr.edges); S.layout = pos;
  const ns = "http://www.w3.org/2000/svg";
  const el = (tag, attrs, parent) => { const e = document.createElementNS(ns, tag); for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v); (parent || svg).appendChild(e); return e; };
  const pairCount = {};
  gr.edges.forEach((e, k) => {
    const a = pos[e.from], b = pos[e.to]; if (!a || !b) return;
    const key = [e.from, e.to].sort().join("|"); const m = pairCount[key] = (pairCount[key] || 0) + 1;
    const g = el("g", { class: "edge" + (e.mirrored ? " mirrored" : "") + (S.selEdge === k ? " selected" : ""), "data-from": e.from, "data-to": e.to, "data-index": e.index, "data-edge": k });
    const dx = b[0] - a[0], dy = b[1] - a[1], L = Math.hypot(dx, dy) || 1;
    const bend = 22 * m * (e.from < e.to ? 1 : -1);
    const mx = (a[0] + b[0]) / 2 - dy / L * bend, my = (a[1] + b[1]) / 2 + dx / L * bend;
    const sx = a[0] + dx / L * 40, sy = a[1] + dy / L * 24, tx = b[0] - dx / L * 44, ty = b[1] - dy / L * 28;
    el("path", { d: `M${sx},${sy} Q${mx},${my} ${tx},${ty}`, "marker-end": "url(#arrow)" }, g);
    const t = el("text", { x: mx, y: my, "text-anchor": "middle" }, g); t.textContent = e.label;
    g.addEventListener("click", () => { if (e.mirrored) { status("a mirrored state's transitions come from the state it mirrors: edit that one"); return; } S.selEdge = k; S.selState = e.from; renderSeq(S.graph); showStateForm(); });
  });
  for (const [name, [x, y]] of Object.entries(pos)) if (name.startsWith("sequence ")) { const g = el("g", { class: "state target" }); el("rect", { x: x - 45, y: y - 12, width: 90, height: 24, rx: 6 }, g); const t = el("text", { x, y: y + 4, "text-anchor": "middle" }, g); t.textContent = name; }
  if (gr.edges.some((e) => e.from === "*")) { const g = el("g", { class: "state", "data-state": "*" }); el("rect", { x: 5, y: 12, width: 50, height: 24, rx: 6 }, g); const t = el("text", { x: 30, y: 28, "text-anchor": "middle" }, g); t.textContent = "any"; }
  const active = S.run && S.run.running && S.run.sequence === S.curSeq ? S.run.state : null;
  for (const s of gr.states) {
    const [x, y] = pos[s]; const st = curSeq().states[s] || {};
    const cls = ["state", s === gr.start ? "start" : "", s === S.selState ? "selected" : "", s === active ? "active" : ""].join(" ");
    const g = el("g", { class: cls, "data-state": s, id: `state-${s}` });
    el("rect", { x: x - 40, y: y - 26, width: 80, height: 52, rx: 6 }, g);
    const t = el("text", { x, y: y + 20, "text-anchor": "middle" }, g); t.textContent = s;
    const thumb = S.thumbs[st.pose || (st.mirror_of ? (curSeq().states[st.mirror_of] || {}).pose : "")];
    if (thumb) drawThumb(el, g, thumb, x, y - 6, st.mirror_of);
    g.addEventListener("click", () => { S.selState = s; S.selEdge = null; renderSeq(S.graph); showStateForm(); });
  }
}
function drawThumb(el, g, segs, cx, cy, mirrored) {
  let d = "";
  for (const [x1, z1, x2, z2] of segs) {
    const f = mirrored ? -1 : 1;
    d += `M${cx + f * x1 * 22},${cy - (z1 - 0.85) * 22} L${cx + f * x2 * 22},${cy - (z2 - 0.85) * 22} `;
  }
  el("path", { d, class: "stick" }, g);
}

function options(list, cur) { return list.map((v) => `<option value="${v}"${v === cur ? " selected" : ""}>${v}</option>`).join(""); }
function showStateForm() {
  const box = $("state-form"); const sq = curSeq(); const s = S.selState;
  if (!sq || !s || !sq.states[s]) { box.innerHTML = ""; return; }
  const st = sq.states[s];
  const poses = (S.pose.poses || []).map((p) => p.name);
  const states = Object.keys(sq.states);
  let html = `<fieldset><legend>state ${s}</legend>`;
  if (st.mirror_of) html += `<div class="row">mirror of <b>${st.mirror_of}</b></div>`;
  else html += `<div class="row">pose <select id="f-pose">${options(["", ...poses], st.pose || "")}</select>
    blend <input id="f-blend" type="number" step="0.05" min="0" size="5" value="${st.blend ?? ""}">
    pose gain <input id="f-gain" type="number" step="0.1" min="0" size="5" value="${st.pose_gain ?? ""}">
    <label><input id="f-stop" type="checkbox"${st.stop ? " checked" : ""}> stop</label></div>`;
  html += `<div class="row">gains: <select id="f-gj">${options(S.hello.joints.map((j) => j.name))}</select> ks <input id="f-gks" type="number" size="5"> kd <input id="f-gkd" type="number" size="5"><button id="f-gadd">Set gain</button>
    <span class="muted">${Object.entries(st.gains || {}).map(([j, g]) => `${j} ${g.ks ?? ""}/${g.kd ?? ""}`).join(", ")}</span></div>`;
  html += `<div class="muted">${(st.enter || []).length} enter, ${(st.exit || []).length} exit actions, ${(st.feedback || []).length} feedback terms (kept as written)</div>`;
  html += `<b>transitions</b>`;
  (st.transitions || []).forEach((t, i) => { html += transitionRow(t, i, states); });
  html += `<div class="row"><button id="f-tadd">Add transition</button></div></fieldset>`;
  box.innerHTML = html;
  // an edit of the form: a refused field (not a number) changes nothing and is said; the form is drawn again
  // from the sequence as it is, so a field never shows what was refused
  const upd = async (fn) => {
    try { fn(); await recheck(); } catch (e) { if (!e.shown) status(String(e.message || e)); }
    showStateForm();
  };
  if (!st.mirror_of) {
    $("f-pose").onchange = () => upd(() => { st.pose = $("f-pose").value || undefined; if (!st.pose) delete st.pose; });
    $("f-blend").onchange = () => upd(() => { const v = readNumber($("f-blend"), `state ${s} blend`, null); if (v === null) delete st.blend; else st.blend = v; });
    $("f-gain").onchange = () => upd(() => { const v = readNumber($("f-gain"), `state ${s} pose gain`, null); if (v === null) delete st.pose_gain; else st.pose_gain = v; });
    $("f-stop").onchange = () => upd(() => { if ($("f-stop").checked) st.stop = true; else delete st.stop; });
  }
  $("f-gadd").onclick = () => upd(() => {
    const j = $("f-gj").value, g = {}, ks = readNumber($("f-gks"), `${j} ks`, null), kd = readNumber($("f-gkd"), `${j} kd`, null);
    if (ks !== null) g.ks = ks; if (kd !== null) g.kd = kd;
    st.gains = st.gains || {}; if (Object.keys(g).length) st.gains[j] = g; else delete st.gains[j];
  });
  $("f-tadd").onclick = () => upd(() => { st.transitions = st.transitions || []; st.transitions.push({ after: 1.0, to: states.find((x) => x !== s) || s }); });
  (st.transitions || []).forEach((t, i) => bindTransition(st, t, i, upd));
}
function triggerOf(t) { return ["contact", "sensor", "action", "command", "event"].find((k) => k in t) || "timer"; }
function transitionRow(t, i, states) {
  const kind = triggerOf(t);
  const sensors = Object.keys(S.seq.sensors || {});
  const bodies = [...S.hello.bodies, "ground", "skeleton", "*"];
  let f = "";
  if (kind === "contact") { const c = t.contact || {}; f = `a <select id="t${i}-a">${options(bodies, c.a)}</select> b <select id="t${i}-b">${options(bodies, c.b)}</select> min N <input id="t${i}-force" type="number" size="4" value="${c.min_force ?? 0}"> <select id="t${i}-phase">${options(["begin", "end", "touching", "apart"], c.phase || "begin")}</select>`; }
  else if (kind === "sensor") f = `<select id="t${i}-name">${options(sensors, t.sensor)}</select>`;
  else if (kind === "action") f = `<select id="t${i}-name">${options(S.hello.actions, t.action)}</select>`;
  else if (kind === "event") f = `<select id="t${i}-name">${options(EVENT_KINDS, t.event)}</select>`;
  else if (kind === "command") f = `<input id="t${i}-name" size="8" value="${t.command || ""}">`;
  const seqs = Object.keys(S.seq.sequences || {});
  const target = t.sequence ? `seq:${t.sequence}` : t.to;
  const targets = [...states, ...seqs.map((q) => `seq:${q}`)];
  return `<div class="row transition" data-index="${i}">on <select id="t${i}-kind">${options(TRIGGER_KINDS, kind)}</select> ${f}
    after <input id="t${i}-after" type="number" step="0.1" min="0" size="4" value="${t.after ?? ""}"> s
    to <select id="t${i}-to">${options(targets, target)}</select><button id="t${i}-del">&times;</button></div>`;
}
function bindTransition(st, t, i, upd) {
  const q = (s) => $(`t${i}-${s}`);
  q("kind").onchange = () => upd(() => {
    for (const k of ["contact", "sensor", "action", "command", "event"]) delete t[k];
    const kind = q("kind").value;
    if (kind === "contact") t.contact = { a: S.hello.character_bodies.find((b) => /Foot/.test(b)) || S.hello.character_bodies[0], b: "ground", min_force: 30, phase: "begin" };
    else if (kind === "sensor") t.sensor = Object.keys(S.seq.sensors || {})[0] || "";
    else if (kind === "action") t.action = S.hello.actions[0] || "";
    else if (kind === "command") t.command = "go";
    else if (kind === "event") t.event = "fall";
    else if (t.after === undefined) t.after = 1.0;
  });
  q("after").onchange = () => upd(() => { const v = readNumber(q("after"), `transition ${i + 1} after`, null); if (v === null) delete t.after; else t.after = v; });
  q("to").onchange = () => upd(() => { const v = q("to").value; delete t.to; delete t.sequence; if (v.startsWith("seq:")) t.sequence = v.slice(4); else t.to = v; });
  q("del").onclick = () => upd(() => { st.transitions.splice(i, 1); if (!st.transitions.length) delete st.transitions; });
  const kind = triggerOf(t);
  if (kind === "contact") for (const k of ["a", "b", "force", "phase"]) q(k).onchange = () => upd(() => { t.contact = { a: q("a").value, b: q("b").value, min_force: readNumber(q("force"), `transition ${i + 1} min N`), phase: q("phase").value }; });
  else if (kind !== "timer") q("name").onchange = () => upd(() => { t[kind] = q("name").value; });
}

function bindSeq() {
  $("btn-seq-open").onclick = guard(async () => { if (keepDraft("open another file")) return; await openSeq($("seq-files").value); });
  $("btn-seq-new").onclick = guard(async () => {
    if (keepDraft("start a new file")) return;
    const name = $("seq-new-name").value.trim() || "untitled";
    S.seq = { doc: `made in gambol studio`, sequences: { [name]: { states: { Start: { pose: "Stand", stop: true } } } } };
    S.seqName = name; S.seqPath = `${name}.yaml (not saved)`; S.curSeq = name;
    $("seq-save-name").value = name; $("seq-file").textContent = "(new, not saved)";
    fillSeqSelect(); S.selState = "Start"; await loadThumbs(); await recheck(); showStateForm(); fillRunStates();
  });
  $("seq-select").onchange = () => { S.curSeq = $("seq-select").value; S.selState = null; renderSeq(S.graph); showStateForm(); fillRunStates(); };
  $("btn-add-state").onclick = guard(async () => {
    const sq = curSeq(); const name = $("state-name").value.trim();
    if (!sq || !name) { status("name the new state first"); return; }
    if (sq.states[name]) { status(`state ${name} exists already`); return; }
    const prev = S.selState && sq.states[S.selState];
    if (prev && prev.stop) delete prev.stop;            // it leads somewhere now
    if (prev && !prev.mirror_of) { prev.transitions = prev.transitions || []; prev.transitions.push({ after: 1.0, to: name }); }
    sq.states[name] = { pose: "Stand", stop: true };
    S.selState = name; $("state-name").value = "";
    await recheck(); showStateForm(); fillRunStates();
  });
  $("btn-del-state").onclick = guard(async () => {
    const sq = curSeq(); const s = S.selState; if (!sq || !s) return;
    delete sq.states[s];
    for (const st of Object.values(sq.states)) if (st && st.transitions) { st.transitions = st.transitions.filter((t) => t.to !== s); if (!st.transitions.length) delete st.transitions; }
    if (sq.start === s) delete sq.start;
    S.selState = null; await recheck(); showStateForm(); fillRunStates();
  });
  $("btn-seq-save").onclick = async () => {
    const name = $("seq-save-name").value.trim();
    try { const r = await request("seq.save", { name, doc: S.seq }); S.seqPath = r.path; S.seqName = name; seqClean(); $("seq-file").textContent = r.path; status(`saved ${r.path}`, true); fillSeqFiles(await request("seq.list")); }
    catch (e) { status(e.message); $("seq-errors").textContent = e.message; }
  };
  $("btn-run").onclick = async () => {
    const v = $("run-state").value;
    try { await request("seq.run", { doc: S.seq, sequence: S.curSeq, state: v || null, where: S.seqPath || S.seqName }); status(`running ${S.curSeq}${v ? " from " + v : ""}`, true); }
    catch (e) { status(e.message); }
  };
  $("btn-stop").onclick = guard(() => call("seq.stop"));
  $("run-state").onfocus = fillRunStates;
}
function fillRunStates() {
  const sel = $("run-state"); const sq = curSeq(); const cur = sel.value; sel.innerHTML = "";
  sel.add(new Option("(start state)", ""));
  if (sq) for (const s of Object.keys(sq.states)) sel.add(new Option(s, s, false, s === cur));
}
function showRun(run, history) {
  const was = S.run && JSON.stringify(S.run); S.run = run;
  $("seq-active").textContent = run.running ? `${run.sequence} / ${run.state || "-"}` : "not running";
  $("seq-active").className = "pill " + (run.running ? "good" : "");
  if (history) {
    S.history = history;
    $("history-list").innerHTML = history.map((h) => `<li>${h.t.toFixed(2)} s  ${h.from || "-"} &rarr; ${h.to}  (${h.why})</li>`).join("");
  }
  if (was !== JSON.stringify(run) && S.graph && !$("pane-seq").hidden) {
    document.querySelectorAll("#graph .state").forEach((g) => g.classList.toggle("active", run.running && run.sequence === S.curSeq && g.dataset.state === run.state));
  }
}

// ---------------------------------------------------------------- tabs, view bar, loop
function bindChrome() {
  document.querySelectorAll(".tab").forEach((b) => b.addEventListener("click", () => {
    document.querySelectorAll(".tab").forEach((x) => x.classList.toggle("on", x === b));
    $("pane-pose").hidden = b.dataset.tab !== "pose"; $("pane-seq").hidden = b.dataset.tab !== "seq";
    if (b.dataset.tab === "seq") { fillRunStates(); if (S.graph) renderSeq(S.graph); }
  }));
  document.querySelectorAll("[data-cam]").forEach((b) => b.addEventListener("click", () => S.view.preset(b.dataset.cam)));
  $("follow").onchange = () => { S.view.follow = $("follow").checked; };
  $("show-support").onchange = () => { S.view.show.support = $("show-support").checked; };
  $("show-contacts").onchange = () => { S.view.show.contacts = $("show-contacts").checked; };
  $("show-layers").onchange = () => { S.view.show.layers = $("show-layers").checked; };
  $("chart-joints").onchange = () => { S.chartJoints = [...$("chart-joints").selectedOptions].map((o) => o.value).slice(0, 4); };
}
function loop() {
  S.view.draw(); drawChart();
  $("fps").textContent = `${S.view.fps.toFixed(0)} fps`;
  requestAnimationFrame(loop);
}

S.view = new View3D($("view"));
S.view.onPickEffector = (name, pos) => guard(pickEffector)(name, pos);
S.view.onDragTarget = dragTarget;
S.screenOfBody = (b) => { const p = S.view.bodyPos(b); return p && S.view.screenOf(p); };
S.screenOfState = (s) => { const e = document.getElementById(`state-${s}`); if (!e) return null; const r = e.getBoundingClientRect(); return { x: r.x + r.width / 2, y: r.y + r.height / 2 }; };
bindPose(); bindSeq(); bindChrome();
connect();
requestAnimationFrame(loop);
