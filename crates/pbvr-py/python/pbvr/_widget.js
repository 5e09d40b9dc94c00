// The notebook widget's front end (anywidget ES module; docs/python.md): pbvr's viewer in the
// output cell, drawn by the notebook browser's own GPU (WebGPU) or its CPU.
//
// The handshake: on render it sends {type: "ready", have}; Python answers with the web module
// ({type: "module", glue, digest} + [wasm]) unless `have` already names it, and the mesh
// ({type: "mesh", headers, options} + one buffer per array, pbvr_core::io::wire; a series'
// steps one after another). Neither is
// ever a synced trait. The module's glue is imported from a blob: URL (nothing comes from the
// network) — a fresh instance per widget, each with its one viewer. Back to Python: the
// synced `status` (the viewer's status(), twice a second) and `_scene` (the scene of the shown
// picture), and each new picture at rest as {type: "picture", scene} + [PNG]. A `_scene`
// set from Python is shown (applyScene).

const compiled = (globalThis.__pbvrWidgetModules ??= new Map()); // digest -> {glue, module}

function el(tag, style, text) {
  const e = document.createElement(tag);
  if (style) e.style.cssText = style;
  if (text) e.textContent = text;
  return e;
}

function bytesOf(b) {
  return b instanceof DataView ? new Uint8Array(b.buffer, b.byteOffset, b.byteLength) : new Uint8Array(b);
}

async function render({ model, el: host }) {
  const box = el("div", `position:relative;width:100%;height:${model.get("height")}px;background:#1b1b1b`);
  box.className = "pbvr-widget";
  const canvas = el("canvas", "width:100%;height:100%;display:block;outline:none");
  canvas.tabIndex = 0;
  const banner = el("div", "display:none;position:absolute;top:8px;left:8px;right:8px;padding:8px;" +
    "background:#5a1e1e;color:#fff;border-radius:4px;font:13px system-ui,sans-serif;z-index:2");
  box.append(canvas, banner);
  host.append(box);
  const say = (msg) => { banner.textContent = msg; banner.style.display = "block"; box.dataset.error = msg; };

  let handle = null, disposed = false, timer = null, digest = null, sending = false;
  let lastScene = null, lastKey = null, pictures = 0;

  const poll = async () => {
    if (!handle || disposed || sending) return;
    let st;
    try { st = handle.status(); } catch (e) { return; }
    box.dataset.frames = String(st.frames);
    box.dataset.backend = st.backend;
    box.dataset.rest = String(st.ensembles_at_rest);
    try { box.dataset.volumes = String(handle.volumes()); } catch (e) { /* between frames */ }
    if (st.error) box.dataset.error = st.error; else delete box.dataset.error;
    model.set("status", st);
    // A new picture at rest: its scene and PNG to Python.
    const key = st.ensembles_at_rest > 0 ? `${st.frames}` : null;
    if (key !== null && key !== lastKey) {
      sending = true;
      try {
        const before = handle.saveScene();
        const png = await handle.picture();
        const after = handle.saveScene();
        const now = handle.status();
        if (before === after && now.ensembles_at_rest > 0 && !disposed) {
          lastKey = key;
          lastScene = after;
          model.set("_scene", after);
          model.send({ type: "picture", scene: after, ensembles: now.ensembles_at_rest }, undefined, [png.buffer]);
          pictures += 1;
          box.dataset.pictures = String(pictures);
          box.dataset.ensembles = String(now.ensembles_at_rest);
        }
      } catch (e) {
        box.dataset.error = String(e);
      } finally {
        sending = false;
      }
    }
    model.save_changes();
  };

  // Messages are handled one after another: the mesh waits for the module's compilation.
  let queue = Promise.resolve();
  const onMessage = (msg, buffers) => { queue = queue.then(() => handle_message(msg, buffers)); };
  const handle_message = async (msg, buffers) => {
    try {
      if (msg.type === "module") {
        const wasm = bytesOf(buffers[0]);
        compiled.set(msg.digest, { glue: msg.glue, module: await WebAssembly.compile(wasm) });
        digest = msg.digest;
      } else if (msg.type === "mesh") {
        const m = compiled.get(msg.digest ?? digest);
        if (!m) throw new Error("the web module did not arrive before the mesh");
        const url = URL.createObjectURL(new Blob([m.glue], { type: "text/javascript" }));
        const mod = await import(/* webpackIgnore: true */ url);
        URL.revokeObjectURL(url);
        await mod.default({ module_or_path: m.module });
        const arrays = buffers.map(bytesOf);
        const t0 = performance.now();
        handle = await mod.mount(canvas, JSON.stringify(msg.options), msg.headers, arrays);
        box.dataset.mountMs = String(performance.now() - t0);
        if (disposed) { handle.destroy(); return; }
        timer = setInterval(poll, 500);
      }
    } catch (e) {
      say("pbvr could not start: " + (e && e.message ? e.message : String(e)));
      model.set("status", { error: box.dataset.error });
      model.save_changes();
    }
  };

  const onScene = () => {
    const text = model.get("_scene");
    if (!handle || !text || text === lastScene) return;
    lastScene = text;
    try {
      handle.applyScene(text);
      // The pictures sent before this scene was shown (tests wait for a later one).
      box.dataset.applied = String(pictures);
    } catch (e) { say("scene refused: " + e); }
  };

  model.on("msg:custom", onMessage);
  model.on("change:_scene", onScene);
  model.send({ type: "ready", have: [...compiled.keys()] });
  return () => {
    disposed = true;
    if (timer) clearInterval(timer);
    model.off("msg:custom", onMessage);
    model.off("change:_scene", onScene);
    if (handle) handle.destroy();
  };
}

export default { render };
