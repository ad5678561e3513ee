/* vpcro web map: "my vehicle", the driver's own car calibrated from an OBD-II log.
 *
 * The driver picks a log (the CSV of `vpcro obd record`); the page sends it to POST
 * /v1/calibrate with the vehicle chosen in the menu as the base, keeps the calibrated vehicle
 * in this browser (localStorage), lists it first in the menu and routes with it from then on,
 * across reloads, until the driver forgets it. The calibration's summary says where each factor
 * comes from, and the vehicle file it answers with can be downloaded for the command line.
 *
 * Everything it needs from the map page goes through the hooks app.js puts on `window.vpcro`
 * (api, h, showError, clearError, config, vehicleRequest, setOwnVehicle, removeOwnVehicle).
 */
(function () {
  "use strict";

  const page = window.vpcro;
  if (!page || !page.setOwnVehicle) return; // the map page did not start: nothing to add to

  const STORAGE = "vpcro.myVehicle";
  const KEY = "vpcro:my-vehicle"; // its value in the vehicle menu, apart from library names
  const FORMAT = 1; // of what is stored, so that a later page can tell an older record
  // What POST /v1/calibrate takes as a name (CalibrateRequest.name).
  const NAME_PATTERN = /^[A-Za-z0-9][A-Za-z0-9 _.+-]*$/;
  const NAME_MAX = 100;
  const FACTOR_LABELS = { mi_per_gal: "mi/gal", mi_per_kwh: "mi/kWh" };
  const { h } = page;

  // ---- the control ------------------------------------------------------------------------

  const ui = {};
  const box = h("details", { id: "my-vehicle", class: "my-vehicle" },
    (ui.title = h("summary", { id: "my-vehicle-title" }, "My vehicle from an OBD-II log")),
    h("div", { class: "my-vehicle-body" },
      h("p", { class: "hint" }, "Pick a log of your own driving (the CSV of ",
        h("code", null, "vpcro obd record"), "): the vehicle chosen above is calibrated to it, ",
        "and routes use the result from then on. It is kept in this browser only."),
      h("div", { class: "my-vehicle-fields" },
        h("div", { class: "field" },
          h("label", { for: "my-vehicle-name" }, "Name ", h("span", { class: "unit" }, "(optional)")),
          (ui.name = h("input", { id: "my-vehicle-name", type: "text", maxlength: NAME_MAX,
            spellcheck: "false", autocomplete: "off", placeholder: "e.g. MYCAR",
            "aria-describedby": "my-vehicle-name-hint" })),
          h("p", { id: "my-vehicle-name-hint", class: "hint" }, "Letters, digits, space, _ . + -")),
        h("div", { class: "field" },
          h("label", { for: "obd-log" }, "OBD-II log ", h("span", { class: "unit" }, "(CSV)")),
          (ui.file = h("input", { id: "obd-log", type: "file", accept: ".csv,text/csv,text/plain",
            "aria-describedby": "obd-log-hint", disabled: true })))),
      (ui.hint = h("p", { id: "obd-log-hint", class: "hint" })),
      (ui.status = h("p", { id: "my-vehicle-status", class: "my-vehicle-status", "aria-live": "polite" })),
      (ui.saved = h("section", { id: "my-vehicle-saved", class: "my-vehicle-saved",
        "aria-labelledby": "my-vehicle-heading", hidden: true }))));
  document.getElementById("controls").after(box);

  // ---- what this browser keeps --------------------------------------------------------------

  /** The stored record, or null when there is none or it is not one this page wrote. */
  function stored() {
    let record;
    try { record = JSON.parse(localStorage.getItem(STORAGE) || "null"); } catch (_) { return null; }
    const v = record && record.vehicle;
    const ok = record && record.format === FORMAT && v && typeof v === "object"
      && typeof v.name === "string" && typeof v.kind === "string"
      && typeof record.toml === "string" && record.calibration
      && Array.isArray(record.calibration.factors);
    return ok ? record : null;
  }

  /** Keep the record; whether the browser would (storage may be full or switched off). */
  function store(record) {
    try {
      if (record) localStorage.setItem(STORAGE, JSON.stringify(record));
      else localStorage.removeItem(STORAGE);
      return true;
    } catch (_) {
      return false;
    }
  }

  let current = null; // the record shown and routed with
  let downloadUrl = null;

  function label(record) {
    return `My vehicle: ${record.vehicle.name} (from ${record.root})`;
  }

  /** Route with `record` from now on (and show it); `select` chooses it in the menu. */
  function use(record, select) {
    current = record;
    page.setOwnVehicle(KEY, record.vehicle, label(record), select);
    render(record);
  }

  function forget() {
    const root = current ? current.root : null;
    current = null;
    store(null);
    page.removeOwnVehicle(KEY, root);
    ui.saved.hidden = true;
    ui.saved.replaceChildren();
    ui.title.textContent = "My vehicle from an OBD-II log";
    ui.status.textContent = "Forgotten: routes use the library's vehicle again.";
    if (downloadUrl) URL.revokeObjectURL(downloadUrl);
    downloadUrl = null;
    updateHint();
  }

  // ---- the summary --------------------------------------------------------------------------

  function number(x, digits) {
    return Number(x).toLocaleString("en-US", { maximumFractionDigits: digits });
  }

  // Four significant digits, as the vehicle file's comments give a figure (Python's "%.4g").
  function sig4(x) {
    return String(Number(Number(x).toPrecision(4)));
  }

  /** One line per factor: its value, and the data behind it or why the base's was kept (the
   * words of the vehicle file's comments, `ClassFactor.note`). */
  function factorItem(f, base) {
    const unit = FACTOR_LABELS[f.factor] || f.unit;
    const energy = f.energy_gal !== undefined ? `${sig4(f.energy_gal)} gal` : `${sig4(f.energy_kwh)} kWh`;
    const why = f.kept_from_base
      ? `kept from ${base}: ${f.reason || "too little data"}`
      : `measured from ${Number(f.miles).toFixed(2)} mi in ${f.windows} ` +
        `window${f.windows === 1 ? "" : "s"}, ${Number(f.minutes).toFixed(1)} min, ${energy}`;
    return h("li", { class: f.kept_from_base ? "is-kept" : "is-measured",
      dataset: { factor: f.factor, traffic: f.traffic, kept: String(Boolean(f.kept_from_base)),
        value: String(f.value) } },
    h("b", null, `${f.traffic} (${f.cycle}): ${sig4(f.value)} ${unit}`),
    h("span", { class: "why" }, ` — ${why}`));
  }

  function logLine(cal) {
    const log = cal.log || {};
    const parts = [`${log.log || "log"}: ${number(log.rows || 0, 0)} rows`];
    if (log.dropouts) parts.push(`${number(log.dropouts, 0)} dropout${log.dropouts === 1 ? "" : "s"} skipped`);
    if (log.gaps) parts.push(`${log.gaps} gap${log.gaps === 1 ? "" : "s"} split`);
    parts.push(`${cal.windows} windows of about ${number(cal.window_mi, 2)} mi`);
    return parts.join(", ");
  }

  /** `text` as one word of a POSIX shell command. */
  function shellWord(text) {
    return /^[A-Za-z0-9_.+-]+$/.test(text) ? text : `'${text.replace(/'/g, "'\\''")}'`;
  }

  function fileName(name) {
    return `${name.replace(/[^A-Za-z0-9_.+-]+/g, "-") || "vehicle"}.toml`;
  }

  function render(record) {
    const { vehicle, calibration: cal } = record;
    const measured = cal.factors.filter((f) => !f.kept_from_base).length;
    if (downloadUrl) URL.revokeObjectURL(downloadUrl);
    downloadUrl = URL.createObjectURL(new Blob([record.toml], { type: "application/toml" }));
    ui.title.textContent = label(record);
    ui.saved.replaceChildren(...[
      h("h3", { id: "my-vehicle-heading" }, `${vehicle.name}`,
        h("span", { class: "unit" }, ` ${vehicle.kind}, calibrated from ${cal.base}`)),
      h("p", { class: "hint" }, `${logLine(cal)}; ${measured} of ${cal.factors.length} factors measured.`),
      h("ul", { id: "my-vehicle-factors", class: "my-vehicle-factors" },
        cal.factors.map((f) => factorItem(f, cal.base))),
      (cal.notes || []).length
        ? h("ul", { class: "my-vehicle-notes" }, cal.notes.map((n) => h("li", null, n))) : null,
      h("div", { class: "actions" },
        h("a", { id: "my-vehicle-download", class: "button", href: downloadUrl,
          download: fileName(vehicle.name) }, "Download vehicle file"),
        h("button", { id: "my-vehicle-forget", type: "button", class: "button" }, "Forget my vehicle")),
      h("p", { class: "hint" }, "For the command line: ",
        h("code", null, `vpcro route --vehicle-file ${fileName(vehicle.name)} --vehicle ${shellWord(vehicle.name)} …`)),
    ].filter(Boolean));
    ui.saved.querySelector("#my-vehicle-forget").addEventListener("click", forget);
    ui.saved.hidden = false;
  }

  // ---- calibrating --------------------------------------------------------------------------

  function bytes(n) {
    return n < 1 << 20 ? `${number(n / 1024, 1)} KiB` : `${number(n / (1 << 20), 1)} MiB`;
  }

  /** The most a log may be on this server: the body limit, and the longest log it takes. */
  function limits() {
    const cfg = page.config() || {};
    return { chars: cfg.max_log_chars || Infinity, body: cfg.max_body_bytes || Infinity };
  }

  function updateHint() {
    const base = page.vehicleRequest();
    const own = typeof base !== "string";
    const baseName = own ? base && base.name : base;
    const { chars, body } = limits();
    ui.hint.replaceChildren("Calibrated against ", own ? "your vehicle " : "",
      h("b", { id: "my-vehicle-base" }, baseName || "—"),
      " (the menu's choice): its kind and battery, and its factors where the log is too short. " +
      (Number.isFinite(Math.min(chars, body)) ? `At most ${bytes(Math.min(chars, body))}.` : ""));
  }

  function exactBytes(n) {
    return `${number(n, 0)} bytes` + (n >= 1024 ? ` (${bytes(n)})` : "");
  }

  /** Why a log is not sent: `what` it is, against the server's body limit. */
  function tooBig(what) {
    return `${what}: this server takes a request of at most ${exactBytes(limits().body)}, ` +
      "the log included (vpcro serve --max-body-bytes sets it).";
  }

  async function calibrate() {
    const file = ui.file.files && ui.file.files[0];
    if (!file) return;
    page.clearError();
    ui.status.textContent = "";
    const { chars, body: maxBody } = limits();
    // A body holds at least the file's bytes: a file larger than the limit is refused unread.
    if (file.size > maxBody) {
      page.showError(tooBig(`${file.name} is ${exactBytes(file.size)}`));
      return;
    }
    const name = ui.name.value.trim();
    if (name && (!NAME_PATTERN.test(name) || name.length > NAME_MAX)) {
      ui.name.setAttribute("aria-invalid", "true");
      page.showError(`Name "${name}": use letters, digits, space and _ . + - only, ` +
        `starting with a letter or digit, at most ${NAME_MAX} characters.`);
      return;
    }
    ui.name.removeAttribute("aria-invalid");
    let text;
    try {
      text = await file.text();
    } catch (err) {
      page.showError(`Cannot read ${file.name}: ${err && err.message ? err.message : err}`);
      return;
    }
    if (!text.trim()) {
      page.showError(`${file.name} is empty: pick the CSV log that vpcro obd record wrote.`);
      return;
    }
    if (text.length > chars) {
      page.showError(`${file.name} has ${number(text.length, 0)} characters: this server takes ` +
        `a log of at most ${number(chars, 0)}.`);
      return;
    }
    const base = page.vehicleRequest();
    const ownBase = typeof base !== "string";
    const request = { log: text, base, log_name: file.name.replace(/[\x00-\x1f\x7f]/g, "?") || "log" };
    // A new log for my vehicle keeps its name (the service's default would add another "-obd").
    const wanted = name || (ownBase ? base.name : "");
    if (wanted) request.name = wanted;
    const json = JSON.stringify(request); // what api() sends
    const size = new TextEncoder().encode(json).length;
    if (size > maxBody) {
      page.showError(tooBig(`${file.name} makes a request of ${exactBytes(size)}`));
      return;
    }
    ui.file.disabled = true;
    box.setAttribute("aria-busy", "true");
    ui.status.textContent = `Calibrating from ${file.name}…`;
    let answer;
    try {
      answer = await page.api("/v1/calibrate", request);
    } catch (err) {
      ui.status.textContent = "";
      page.showError(`Calibration from ${file.name} failed: ${String(err.message).split("\n")[0]}`);
      return;
    } finally {
      ui.file.disabled = false;
      ui.file.value = ""; // the same file, once fixed, can be picked again
      box.removeAttribute("aria-busy");
    }
    const record = {
      format: FORMAT, vehicle: answer.vehicle, calibration: answer.calibration, toml: answer.toml,
      root: ownBase && current ? current.root : answer.calibration.base,
      saved_at: new Date().toISOString(),
    };
    const kept = store(record);
    use(record, true);
    ui.status.textContent = `Calibrated ${record.vehicle.name}: routes now use it` +
      (kept ? "." : " (this browser does not keep it after a reload).");
    updateHint();
  }

  ui.file.addEventListener("change", calibrate);
  document.getElementById("vehicle").addEventListener("change", updateHint);

  page.ready.then(() => {
    ui.file.disabled = false;
    const record = stored();
    if (record) use(record, true);
    updateHint();
  });
})();
