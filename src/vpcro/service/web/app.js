/* vpcro web map: click an origin and a destination, compare the shortest-distance,
 * shortest-time and least-cost routes of the chosen vehicle.
 *
 * Plain browser JavaScript with no build step. Everything comes from this server (the page's
 * CSP allows nothing else), so the map has no tiles unless the server names a tile URL: it
 * draws the road network itself, coloured by traffic class, from the network's tiles (tiles.js).
 */
(function () {
  "use strict";

  // Keep in step with the custom properties in app.css.
  const TRAFFIC_COLORS = { low: "#2e9e4f", average: "#f08c00", heavy: "#d62828" };
  const TRAFFIC_LABELS = { low: "low", average: "average", heavy: "heavy" };
  const OBJECTIVES = ["distance", "time", "cost"];
  const LABELS = { distance: "Shortest distance", time: "Shortest time", cost: "Least cost",
    choice: "Your pick" };
  // The least-cost route is the answer: a thick solid line in a hue no traffic class uses
  // (blue stays apart from red, orange and green for the common colour-vision deficiencies
  // too), on a white casing that lifts it off the network, drawn on top. The other two are
  // thinner and drawn beside it (`offset`, in screen pixels), so that where the routes share
  // roads all three stay visible side by side rather than one hiding another.
  const ROUTE_STYLES = {
    cost: { color: "#1238d6", weight: 7, opacity: 1, offset: 0 },
    time: { color: "#a4169a", weight: 3.5, opacity: 1, offset: 8 },
    distance: { color: "#1d2430", weight: 3, opacity: 1, dashArray: "6 5", offset: -8 },
  };
  const CASING = { color: "#ffffff", weight: 12, opacity: 0.95 };
  const DRAW_ORDER = ["distance", "time", "cost"]; // bottom to top
  // Each direction of a two-way road is drawn on its own side (the right of its direction of
  // travel), this many pixels from the centre line at every zoom, so both traffic classes show.
  const TWO_WAY_OFFSET_PX = 2;
  const NETWORK_WEIGHT = 2.75;
  // Below this zoom the roads of a tile are a few canvas lines, one per traffic class (a
  // two-way road in its worse direction's): a city's thousands of roads as SVG paths, two for
  // a two-way road, took seconds to draw. From it on, each direction of each road has its own
  // SVG path on its own side, with its tooltip.
  const DETAIL_ZOOM = 14;
  const TRAFFIC_ORDER = ["low", "average", "heavy"];
  const NO_SOC_KINDS = new Set(["conventional", "hybrid"]); // SOC does not change their cost
  const KEY_STORAGE = "vpcro.apiKey";
  const DEFAULT_VEHICLE = "CV";
  // A double click zooms, as on every web map: a click waits this long for a second one before
  // it sets a route's end, and a second click this close to the first is part of the double
  // click, not the other end.
  const DOUBLE_CLICK_MS = 280;
  const DOUBLE_CLICK_PX = 24; // a finger's two taps land farther apart than a mouse's clicks
  // A click this close to a node on screen is on that road whatever the zoom: at a city-wide
  // zoom a few pixels are kilometres, farther than the service snaps a position, so the page
  // then names the node itself.
  const TAP_TOLERANCE_PX = 30;
  const SNAP_LABEL_MIN_M = 100; // a shorter jump needs no label on the map (the panel says it)
  const NARROW = "(max-width: 800px)"; // keep in step with app.css
  // State of charge is a percentage on the page (the API takes a fraction of one).
  const SOC_HINT = "Charge at the origin, in % of capacity.";

  const $ = (id) => document.getElementById(id);
  const ui = {
    map: $("map"), vehicle: $("vehicle"), vehicleDescription: $("vehicle-description"),
    soc: $("soc"), socField: $("soc").closest(".field"), socHint: $("soc-hint"),
    keyField: $("api-key-field"), key: $("api-key"), clear: $("clear"),
    instructions: $("instructions"), error: $("error"), result: $("result"),
    snaps: $("snaps"), table: $("results"), caption: $("results-caption"),
    notes: $("route-notes"), prices: $("prices"), networkName: $("network-name"),
    trafficNote: $("traffic-note"), about: $("about"), panel: $("panel"),
    sheetToggle: $("sheet-toggle"),
    tradeoff: $("tradeoff"), valueOfTime: $("value-of-time"), valueOfTimeText: $("value-of-time-text"),
    valueOfTimeHint: $("value-of-time-hint"), alternatives: $("alternatives"), choice: $("choice"),
    turns: $("turns"), turnList: $("turn-list"), turnsTitle: $("turns-title"), tolls: $("tolls"),
    distanceUnit: $("distance-unit"), unitRadios: [...document.querySelectorAll('input[name="units"]')],
  };

  let resolveReady;
  const app = {
    map: null,
    config: null,
    vehicles: new Map(),
    networkLayer: null,
    loaded: false,
    // Each {latlng (the click), near (the page's nearest node: id, latlng, metres), px (the
    // click's distance to it on screen), byNode (send the node, not the position), marker}.
    points: { origin: null, destination: null },
    networkTiles: null, // tiles.js's view of the network: what it draws, and when it has
    pendingClick: null, // a click waiting to be told apart from a double click
    routeLayers: {},
    snapLayers: [],
    requestSeq: 0, // answers to superseded requests are dropped
    socTimer: null,
  };

  // What the end-to-end tests (and a curious console user) can reach.
  window.vpcro = {
    map: null,
    network: null, // the network's lines in view: one per direction, each with its `feature`
    ready: new Promise((resolve) => { resolveReady = resolve; }),
    lastResponse: null,
    lastError: null,
  };

  function setState(state) {
    document.body.dataset.state = state;
  }

  // ---- talking to the API ---------------------------------------------------------------

  class ApiError extends Error {
    constructor(status, code, detail) {
      super(detail);
      this.status = status;
      this.code = code;
      this.detail = detail;
    }
  }

  function storedKey() {
    try { return localStorage.getItem(KEY_STORAGE) || ""; } catch (_) { return ""; }
  }

  function saveKey(key) {
    try {
      if (key) localStorage.setItem(KEY_STORAGE, key); else localStorage.removeItem(KEY_STORAGE);
    } catch (_) { /* storage may be disabled; the key then lives in the input only */ }
  }

  /** GET or POST JSON; any non-2xx answer becomes an ApiError carrying the API's `detail`.
   * `cache`: the fetch's cache mode (a tile, the same for the server's life, may come from the
   * browser's cache). */
  async function api(path, body, cache = "no-cache") {
    const headers = { Accept: "application/json" };
    const key = ui.key.value.trim();
    if (key && path.startsWith("/v1/")) headers["X-API-Key"] = key;
    const init = { headers, cache };
    if (body !== undefined) {
      init.method = "POST";
      headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(path, init);
    } catch (err) {
      throw new ApiError(0, "network_error",
        `Cannot reach the routing service (${err && err.message ? err.message : "network error"}).`);
    }
    let data = null;
    try { data = await response.json(); } catch (_) { /* an empty or non-JSON body */ }
    if (!response.ok) {
      if (response.status === 401) showKeyField(true);
      const detail = data && typeof data.detail === "string" ? data.detail
        : `${response.status} ${response.statusText || "error"}`;
      const code = data && data.error ? data.error : "http_" + response.status;
      throw new ApiError(response.status, code,
        response.status >= 500 ? `The server failed (${response.status}): ${detail}` : detail);
    }
    return data;
  }

  // ---- small DOM helpers ----------------------------------------------------------------

  /** An element with attributes and children; text children become text nodes (never HTML). */
  function h(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [name, value] of Object.entries(attrs || {})) {
      if (value === null || value === undefined || value === false) continue;
      if (name === "class") node.className = value;
      else if (name === "dataset") Object.assign(node.dataset, value);
      else node.setAttribute(name, value === true ? "" : String(value));
    }
    for (const child of children.flat()) {
      if (child === null || child === undefined || child === false) continue;
      node.append(child instanceof Node ? child : document.createTextNode(String(child)));
    }
    return node;
  }

  // Leaflet takes attributions and tooltips as HTML: data from the network file is escaped.
  function escapeHtml(text) {
    return String(text).replace(/[&<>"']/g, (c) => (
      { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
  }

  function showError(message) {
    ui.error.textContent = message;
    ui.error.hidden = false;
  }

  function clearError() {
    ui.error.textContent = "";
    ui.error.hidden = true;
  }

  function showKeyField(focus) {
    ui.keyField.hidden = false;
    if (focus) ui.key.focus();
  }

  // ---- start-up -------------------------------------------------------------------------

  async function init() {
    setState("loading");
    if (!window.L) {
      fail("The map library did not load (/static/vendor/leaflet/leaflet.js).");
      return;
    }
    ui.key.value = storedKey();
    if (ui.key.value) showKeyField(false);
    const map = L.map(ui.map, {
      zoomControl: true,
      minZoom: 2,
      maxZoom: 19,
      zoomSnap: 0.25,
    });
    app.map = window.vpcro.map = map;
    map.createPane("routes").style.zIndex = 450; // above the network, below the markers
    map.attributionControl.setPrefix(
      '<a href="https://leafletjs.com" title="A JavaScript library for interactive maps">Leaflet</a>');
    map.setView([0, 0], 2);
    map.on("click", onMapClick);
    map.on("dblclick", cancelPendingClick);
    // The map's box changes with the panel on a narrow screen (a bottom sheet that grows with
    // the results); Leaflet only notices the window's size by itself.
    if (window.ResizeObserver) new ResizeObserver(() => map.invalidateSize({ pan: false })).observe(ui.map);
    bindControls();

    try {
      app.config = await api("/config.json");
    } catch (err) {
      fail(err.message);
      return;
    }
    if (app.config.api_key_required) showKeyField(!ui.key.value);
    if (app.config.tiles_url) {
      L.tileLayer(app.config.tiles_url, {
        maxZoom: 19,
        attribution: app.config.tiles_attribution ? escapeHtml(app.config.tiles_attribution) : "",
      }).addTo(map);
    }
    await loadData();
  }

  /** The network and the vehicles; run again after the user enters an API key. The page is
   * ready once the network's lines in view are drawn. */
  async function loadData() {
    setState("loading");
    clearError();
    let network, vehicles;
    try {
      [network, vehicles] = await Promise.all([api("/v1/network/meta"), api("/v1/vehicles")]);
      drawNetwork(network);
      await app.networkTiles.drawn();
    } catch (err) {
      fail(err.status === 401 ? `${err.message}. Enter the key above to load the map.` : err.message);
      return;
    }
    fillVehicles(vehicles.vehicles || []);
    app.loaded = true;
    setState("ready");
    updateInstructions();
    resolveReady(true);
  }

  function fail(message) {
    window.vpcro.lastError = message;
    showError(message);
    setState("error");
  }

  // ---- the network ----------------------------------------------------------------------

  // ---- lines drawn beside their centre line ----------------------------------------------

  /** `points` (layer pixels) moved `offset` pixels to the right of the direction of travel
   * (left when negative); at a bend the two segments' offsets meet at a mitre, capped at twice
   * the offset so that a hairpin does not throw a spike. */
  function offsetPoints(points, offset) {
    const n = points.length;
    if (!offset || n < 2) return points;
    const normals = [];
    for (let i = 0; i < n - 1; i++) {
      const dx = points[i + 1].x - points[i].x, dy = points[i + 1].y - points[i].y;
      const len = Math.hypot(dx, dy);
      // Screen y points down: the right of (dx, dy) is (-dy, dx).
      normals.push(len > 0 ? L.point(-dy / len, dx / len) : null);
    }
    // A zero-length segment borrows its neighbour's normal.
    for (let i = 1; i < normals.length; i++) if (!normals[i]) normals[i] = normals[i - 1];
    for (let i = normals.length - 2; i >= 0; i--) if (!normals[i]) normals[i] = normals[i + 1];
    if (!normals[0]) return points;
    return points.map((p, i) => {
      const a = normals[Math.max(i - 1, 0)], b = normals[Math.min(i, n - 2)];
      let mx = a.x + b.x, my = a.y + b.y;
      const mlen = Math.hypot(mx, my);
      if (mlen < 1e-9) { mx = b.x; my = b.y; } else { mx /= mlen; my /= mlen; }
      const cos = mx * b.x + my * b.y;
      const scale = offset / Math.max(cos, 0.5);
      return L.point(p.x + mx * scale, p.y + my * scale);
    });
  }

  /** A polyline drawn `options.offset` screen pixels beside its coordinates, at every zoom.
   * Leaflet projects a line to pixels again at each zoom (`_projectLatlngs`); the offset is
   * applied to those pixels, so it stays the same on screen. (Leaflet is pinned at 1.9.4 in
   * package-lock.json; this is the one private method the page relies on.) */
  const OffsetPolyline = L.Polyline.extend({
    options: { offset: 0 },
    _projectLatlngs(latlngs, result, projectedBounds) {
      const start = result.length;
      L.Polyline.prototype._projectLatlngs.call(this, latlngs, result, projectedBounds);
      if (!this.options.offset) return;
      for (let i = start; i < result.length; i++) {
        result[i] = offsetPoints(result[i], this.options.offset);
        for (const p of result[i]) projectedBounds.extend(p);
      }
    },
  });

  function latLngsOf(feature) {
    return feature.geometry.coordinates.map(([lon, lat]) => [lat, lon]);
  }

  /** A tile's roads below DETAIL_ZOOM: one canvas line for each traffic class, a two-way road
   * in its worse direction's (an overview: no road's own tooltip, and thousands of roads drawn
   * at once); null from DETAIL_ZOOM on, where each road has its own lines (networkLines). */
  function networkOverview(roads, z) {
    if (z >= DETAIL_ZOOM) return null;
    if (!app.networkCanvas) app.networkCanvas = L.canvas({ padding: 0.3 });
    const byClass = new Map();
    for (const { latlngs, props, back } of roads) {
      const worse = back && TRAFFIC_ORDER.indexOf(back.traffic) > TRAFFIC_ORDER.indexOf(props.traffic)
        ? back.traffic : props.traffic;
      if (!byClass.has(worse)) byClass.set(worse, []);
      byClass.get(worse).push(latlngs);
    }
    // Heavier traffic drawn last, on top, where roads meet.
    return TRAFFIC_ORDER.filter((c) => byClass.has(c)).map((c) => L.polyline(byClass.get(c), {
      color: TRAFFIC_COLORS[c] || "#777", weight: NETWORK_WEIGHT, opacity: 0.9, lineCap: "butt",
      renderer: app.networkCanvas, interactive: false, className: `vpcro-traffic-${c}`,
    }));
  }

  /** The layers of one road line: a one-way road's, or a two-way road's two directions, each
   * drawn on its own side so that neither hides the other's traffic. */
  function networkLines(latlngs, p, back) {
    const one = (points, q, other) => {
      const layer = new OffsetPolyline(points, {
        color: TRAFFIC_COLORS[q.traffic] || "#777",
        weight: NETWORK_WEIGHT,
        opacity: 0.9,
        lineCap: "butt",
        offset: other ? TWO_WAY_OFFSET_PX : 0,
        className: `vpcro-network vpcro-traffic-${q.traffic}${other ? " vpcro-two-way" : ""}`,
      });
      const traffic = other
        ? `this way: traffic ${TRAFFIC_LABELS[q.traffic] || q.traffic}; ` +
          `the other way: ${TRAFFIC_LABELS[other.traffic] || other.traffic}`
        : `traffic ${TRAFFIC_LABELS[q.traffic] || q.traffic} (one way)`;
      layer.bindTooltip(
        `${q.name ? `<b>${escapeHtml(q.name)}</b><br>` : ""}${traffic}${q.toll ? "; toll road" : ""}<br>` +
        `${(q.length_mi * 1609.344).toFixed(0)} m, ${(q.time_h * 3600).toFixed(0)} s`,
        { sticky: true, direction: "top", opacity: 0.95 });
      layer.feature = { type: "Feature", properties: q }; // as L.geoJSON keeps it
      return layer;
    };
    if (!back) return [one(latlngs, p, null)];
    return [one(latlngs, p, back), one(latlngs.slice().reverse(), back, p)];
  }

  /** The map fitted to the network's extent, and its lines drawn from its tiles (tiles.js). */
  function drawNetwork(meta) {
    if (app.networkTiles) app.networkTiles.remove();
    const bbox = meta.bbox;
    const bounds = bbox ? L.latLngBounds([bbox[1], bbox[0]], [bbox[3], bbox[2]]) : null;
    if (bounds && bounds.isValid()) app.map.fitBounds(bounds, { padding: [24, 24] });
    const tiles = meta.tiles || {};
    app.networkTiles = window.vpcroTiles.create(app.map, {
      url: tiles.url || "/v1/network/tiles/{z}/{x}/{y}",
      maxZoom: tiles.max_zoom ?? 16,
      bounds,
      fetch: (path) => api(path, undefined, "default"),
      lines: networkLines,
      overview: networkOverview,
      onError: (err) => fail(err.message),
    });
    app.networkLayer = window.vpcro.network = app.networkTiles.layer;
    window.vpcro.networkTiles = app.networkTiles;
    app.tollRate = meta.toll_rate || null;
    app.tolledSegments = meta.tolled_segments || 0;

    describeNetwork(meta);
    addLegend();
  }

  function isSimulated(meta) {
    return typeof meta.traffic === "string" && /simulated/i.test(meta.traffic);
  }

  function describeNetwork(meta) {
    ui.networkName.textContent = meta.name || "Road network";
    if (isSimulated(meta)) {
      ui.trafficNote.textContent =
        "Traffic classes on this network are simulated, not measured (see About the data).";
      ui.trafficNote.hidden = false;
    }
    const licence = typeof meta.licence === "string" ? meta.licence : "";
    const licenceUrl = (licence.match(/https?:\/\/[^\s;,)]+/) || [])[0];
    const licenceShort = licence.split(/[\s,;(]/)[0];
    const parts = [];
    if (meta.attribution) parts.push(escapeHtml(meta.attribution));
    if (licenceShort) {
      parts.push(licenceUrl
        ? `<a href="${escapeHtml(licenceUrl)}" title="${escapeHtml(licence)}">${escapeHtml(licenceShort)}</a>`
        : `<span title="${escapeHtml(licence)}">${escapeHtml(licenceShort)}</span>`);
    }
    if (isSimulated(meta)) parts.push('<span title="Traffic classes are simulated, not measured">traffic: simulated</span>');
    if (parts.length) app.map.attributionControl.addAttribution(parts.join(" · "));

    ui.about.replaceChildren();
    const rows = [["Network", meta.name], ["Description", meta.description],
      ["Size", meta.nodes ? `${meta.nodes} nodes, ${meta.segments} directed segments` : null],
      ["Source", meta.source], ["Attribution", meta.attribution], ["Licence", licence],
      ["Traffic", meta.traffic],
      ["Tolls", meta.toll_rate ? `$${meta.toll_rate.usd_per_mi}/mi: ${meta.toll_rate.source || ""}` : null]];
    for (const [term, value] of rows) {
      if (value) ui.about.append(h("dt", null, term), h("dd", null, value));
    }
  }

  function addLegend() {
    if (app.legend) return;
    const legend = L.control({ position: "bottomleft" });
    legend.onAdd = () => {
      const row = (cls, text) => h("div", { class: "row" }, h("span", { class: `line ${cls}` }), text);
      // Folded away on a narrow screen, where it would cover much of the map.
      const box = h("details", { class: "vpcro-legend",
        open: !window.matchMedia("(max-width: 800px)").matches },
      h("summary", null, "Legend"),
      h("h3", null, "Traffic (each way of a two-way road on its own side)"),
      h("div", null, row("low", "low"), row("average", "average"), row("heavy", "heavy")),
      h("h3", null, "Routes"),
      h("div", null, row("r-cost", `${LABELS.cost} (the answer)`), row("r-time", LABELS.time),
        row("r-distance", LABELS.distance), row("r-choice", "Your pick (value of time)"),
        row("r-alt", "Other routes, money against time"), row("r-toll", "Tolled, on your pick")));
      L.DomEvent.disableClickPropagation(box); // a click on the legend is not a route end
      return box;
    };
    legend.addTo(app.map);
    app.legend = legend;
  }

  // ---- vehicles and state of charge -----------------------------------------------------

  function fillVehicles(list) {
    const previous = ui.vehicle.value;
    ui.vehicle.replaceChildren();
    app.vehicles.clear();
    for (const v of list) {
      app.vehicles.set(v.name, v);
      ui.vehicle.append(h("option", { value: v.name }, `${v.name} — ${v.kind}`));
    }
    addOwnVehicleOptions();
    const wanted = [previous, DEFAULT_VEHICLE].find((name) => app.vehicles.has(name));
    if (wanted) ui.vehicle.value = wanted;
    ui.vehicle.disabled = list.length === 0;
    updateVehicle();
  }

  function currentVehicle() {
    return app.vehicles.get(ui.vehicle.value) || null;
  }

  /** The description under the menu, and the SOC input greyed out where SOC does not matter. */
  function updateVehicle() {
    const v = currentVehicle();
    ui.vehicleDescription.textContent = v ? (v.description || v.kind) : "";
    const noSoc = !v || NO_SOC_KINDS.has(v.kind);
    ui.soc.disabled = noSoc;
    ui.socField.classList.toggle("is-disabled", noSoc);
    validateSoc();
  }

  /** The SOC as a fraction, or null (and the input flagged) when it is not a number in 0-100. */
  function socFraction() {
    const raw = ui.soc.value.trim();
    const pct = Number(raw);
    if (raw === "" || !Number.isFinite(pct) || pct < 0 || pct > 100) return null;
    return pct / 100;
  }

  function validateSoc() {
    const v = currentVehicle();
    if (ui.soc.disabled) {
      ui.soc.removeAttribute("aria-invalid");
      ui.socHint.textContent = v ? `Not used by a ${v.kind} vehicle.` : "";
      return true;
    }
    const ok = socFraction() !== null;
    if (ok) ui.soc.removeAttribute("aria-invalid"); else ui.soc.setAttribute("aria-invalid", "true");
    ui.socHint.textContent = ok ? SOC_HINT : "Enter a percentage from 0 to 100 (%).";
    return ok;
  }

  // ---- controls -------------------------------------------------------------------------

  function bindControls() {
    ui.vehicle.addEventListener("change", () => {
      updateVehicle();
      rerouteIfReady();
    });
    // Typing waits for a pause; leaving the field or the spinner arrows ("change") route at once.
    ui.soc.addEventListener("input", () => {
      clearTimeout(app.socTimer);
      if (validateSoc()) app.socTimer = setTimeout(rerouteIfReady, 300);
    });
    ui.soc.addEventListener("change", () => {
      clearTimeout(app.socTimer);
      if (validateSoc()) rerouteIfReady();
    });
    ui.key.addEventListener("change", () => {
      saveKey(ui.key.value.trim());
      if (!app.loaded) loadData(); else rerouteIfReady();
    });
    ui.clear.addEventListener("click", clearAll);
    ui.sheetToggle.addEventListener("click", () => {
      setSheetOpen(ui.panel.classList.contains("is-collapsed"));
    });
    document.getElementById("controls").addEventListener("submit", (e) => e.preventDefault());
    bindTradeoffControls();
    // Highlight a strategy's route while its table row is hovered or focused.
    for (const type of ["mouseover", "focusin"]) {
      ui.table.tBodies[0].addEventListener(type, (e) => highlight(rowObjective(e.target)));
    }
    for (const type of ["mouseleave", "focusout"]) {
      ui.table.tBodies[0].addEventListener(type, () => highlight(null));
    }
  }

  function rowObjective(target) {
    const row = target instanceof Element ? target.closest("tr[data-objective]") : null;
    return row ? row.dataset.objective : null;
  }

  function highlight(objective) {
    for (const row of ui.table.tBodies[0].rows) {
      row.classList.toggle("is-highlighted", row.dataset.objective === objective);
    }
    for (const name of DRAW_ORDER) {
      const layer = app.routeLayers[name];
      if (!layer) continue;
      const base = ROUTE_STYLES[name];
      layer.setStyle({ weight: name === objective ? base.weight + 3 : base.weight,
        opacity: objective && name !== objective ? base.opacity * 0.35 : base.opacity });
    }
    if (app.casing) app.casing.setStyle({ opacity: objective && objective !== "cost" ? 0.3 : CASING.opacity });
    if (objective && app.routeLayers[objective]) app.routeLayers[objective].bringToFront();
    else for (const name of DRAW_ORDER) if (app.routeLayers[name]) app.routeLayers[name].bringToFront();
  }

  function rerouteIfReady() {
    if (app.points.origin && app.points.destination) route(false);
  }

  // ---- clicks and markers ---------------------------------------------------------------

  /** A click on the map, told apart from a double click (which zooms and sets nothing). */
  function onMapClick(e) {
    if (!app.loaded) return;
    closeTooltips(); // a road's tooltip would stay open over the new pin
    const at = e.containerPoint || app.map.latLngToContainerPoint(e.latlng);
    const pending = app.pendingClick;
    const count = e.originalEvent && e.originalEvent.detail;
    if (count >= 2 || (pending && pending.at.distanceTo(at) <= DOUBLE_CLICK_PX)) {
      cancelPendingClick();
      return;
    }
    if (pending) placePendingClick(); // two quick clicks far apart are two ends
    app.pendingClick = { latlng: e.latlng, at, timer: setTimeout(placePendingClick, DOUBLE_CLICK_MS) };
  }

  function cancelPendingClick() {
    if (app.pendingClick) clearTimeout(app.pendingClick.timer);
    app.pendingClick = null;
  }

  function placePendingClick() {
    const click = app.pendingClick;
    cancelPendingClick();
    if (!click) return;
    const { origin, destination } = app.points;
    if (!origin || destination) {
      clearAll();
      setPoint("origin", click.latlng);
    } else {
      setPoint("destination", click.latlng);
      route(true);
    }
    updateInstructions();
  }

  function closeTooltips() {
    if (app.networkLayer) app.networkLayer.eachLayer((layer) => layer.closeTooltip());
  }

  /** The node nearest to `latlng`, however far, as the service finds it: {id, latlng,
   * metres}, or null when it cannot say. */
  async function nearestNode(latlng) {
    try {
      const n = await api(`/v1/network/nearest?lon=${round6(latlng.lng)}&lat=${round6(latlng.lat)}`);
      return { id: n.node, latlng: L.latLng(n.lat, n.lon), metres: n.snapped_m };
    } catch (_) {
      return null;
    }
  }

  function pinIcon(which, pending) {
    const letter = which === "origin" ? "A" : "B";
    return L.divIcon({
      className: `vpcro-pin vpcro-pin-${letter.toLowerCase()}${pending ? " is-pending" : ""}`,
      html: letter,
      iconSize: [26, 26],
      iconAnchor: [13, 13],
    });
  }

  function setPoint(which, latlng) {
    const old = app.points[which];
    if (old) old.marker.remove();
    const marker = L.marker(latlng, {
      icon: pinIcon(which, true),
      interactive: false, // clicks on a pin still reach the map
      keyboard: false,
      title: which,
      alt: which === "origin" ? "Origin A" : "Destination B",
    }).addTo(app.map);
    // `near` (and its distance on the screen, `px`) only once the service refused the click.
    app.points[which] = { latlng, near: null, px: Infinity, byNode: false, marker };
  }

  function updateInstructions() {
    const { origin, destination } = app.points;
    const pin = (letter) => h("b", { class: `pin-inline pin-${letter.toLowerCase()}` }, letter);
    if (!origin) ui.instructions.replaceChildren("Click the map to set the origin ", pin("A"), ".");
    else if (!destination) ui.instructions.replaceChildren("Now click the destination ", pin("B"), ".");
    else ui.instructions.replaceChildren("Click again to start over with a new origin.");
  }

  function clearRoutes() {
    for (const layer of Object.values(app.routeLayers)) layer.remove();
    for (const layer of app.snapLayers) layer.remove();
    if (app.casing) app.casing.remove();
    app.casing = null;
    app.routeLayers = {};
    app.snapLayers = [];
    ui.map.classList.remove("has-routes");
    ui.result.hidden = true;
    ui.table.tBodies[0].replaceChildren();
    ui.notes.replaceChildren();
    clearTradeoffs();
  }

  function clearAll() {
    app.requestSeq += 1; // an answer still on its way is no longer wanted
    cancelPendingClick();
    for (const which of ["origin", "destination"]) {
      if (app.points[which]) app.points[which].marker.remove();
      app.points[which] = null;
    }
    clearRoutes();
    clearError();
    window.vpcro.lastResponse = null;
    if (app.loaded) setState("ready");
    updateInstructions();
  }

  // ---- routing --------------------------------------------------------------------------

  /** What the API is sent for one end: the clicked position, which the service snaps to its
   * nearest node, or that node's id when the page placed the click itself. */
  function endpointOf(point) {
    return point.byNode ? point.near.id : [round6(point.latlng.lng), round6(point.latlng.lat)];
  }

  /** Route between the two points; `reveal` (new points, not a new setting) also brings the
   * results into sight and the map to the routes. */
  async function route(reveal) {
    const { origin, destination } = app.points;
    const vehicle = currentVehicle();
    if (!origin || !destination || !vehicle) return;
    const soc = ui.soc.disabled ? (socFraction() ?? 0.9) : socFraction();
    if (soc === null) {
      validateSoc();
      ui.soc.focus();
      return;
    }
    const seq = ++app.requestSeq;
    const body = {
      origin: endpointOf(origin),
      destination: endpointOf(destination),
      vehicle: vehicleRequest(),
      soc,
      // The Pareto set of money against time comes too: the value of time picks from it here.
      objectives: [...OBJECTIVES, "pareto"],
    };
    const units = storedUnits() || app.unitsChosen;
    if (units) body.units = units;
    setState("routing");
    clearError();
    ui.result.setAttribute("aria-busy", "true");
    let answer;
    try {
      answer = await api("/v1/route", body);
    } catch (err) {
      if (seq !== app.requestSeq) return;
      if (err.code === "too_far" && await placeOnScreen(err.message, seq)) {
        route(reveal);
        return;
      }
      if (seq !== app.requestSeq) return;
      clearRoutes();
      window.vpcro.lastResponse = null;
      if (err.code === "too_far") {
        drawSnaps(null);
        fail(`${err.message}. Click on or next to a road (within ${TAP_TOLERANCE_PX} px of ` +
          "one on the screen), or zoom in to find one.");
      } else {
        fail(err.message);
      }
      return;
    } finally {
      ui.result.removeAttribute("aria-busy");
    }
    if (seq !== app.requestSeq) return; // superseded by a newer click or setting
    window.vpcro.lastResponse = answer;
    clearRoutes();
    if (String(answer.origin.node) === String(answer.destination.node)) {
      sameNode(answer);
      return;
    }
    drawRoutes(answer);
    renderResults(answer);
    showTradeoffs(answer);
    if (reveal) showResults();
    setState("routed");
  }

  /** After the service refused a position as too far from every node (its message starts with
   * the end's name): that end goes to its nearest node (the service's) if it was clicked within
   * TAP_TOLERANCE_PX of it on the screen. Whether it did. */
  async function placeOnScreen(message, seq) {
    let placed = false;
    for (const [which, point] of Object.entries(app.points)) {
      if (!message.startsWith(`${which}:`) || !point || point.byNode) continue;
      const near = await nearestNode(point.latlng);
      if (seq !== app.requestSeq || !near) return false;
      point.near = near;
      point.px = app.map.latLngToContainerPoint(point.latlng)
        .distanceTo(app.map.latLngToContainerPoint(near.latlng));
      if (point.px <= TAP_TOLERANCE_PX) {
        point.byNode = true;
        placed = true;
      }
    }
    return placed;
  }

  /** Both ends on one node: there is no trip to compare, so say so and ask for another B. */
  function sameNode(answer) {
    const { origin } = app.points;
    origin.marker.setLatLng(L.latLng(answer.origin.lat, answer.origin.lon));
    origin.marker.setIcon(pinIcon("origin", false));
    app.points.destination.marker.remove();
    app.points.destination = null;
    updateInstructions();
    fail(`A and B are both on node ${answer.origin.node}, so there is no route to compare: ` +
      "click the destination B farther from A.");
  }

  // Six decimals of a degree is about 0.1 m: plenty for snapping, and a tidy request body.
  function round6(x) {
    return Math.round(x * 1e6) / 1e6;
  }

  function drawRoutes(answer) {
    const line = (latlngs, style, className) => new OffsetPolyline(latlngs, {
      ...style, pane: "routes", interactive: false, lineCap: "round", lineJoin: "round", className,
    }).addTo(app.map);
    for (const name of DRAW_ORDER) {
      const feature = answer.routes[name];
      if (!feature) continue;
      if (name === "cost") app.casing = line(latLngsOf(feature), CASING, "vpcro-route-casing");
      app.routeLayers[name] = line(latLngsOf(feature), ROUTE_STYLES[name],
        `vpcro-route vpcro-route-${name}`);
    }
    ui.map.classList.add("has-routes");
    drawSnaps(answer);
    closeTooltips();
  }

  /** How far each end is from the node it was placed on, in metres (null: a node was given). */
  function snapMetres(which, answer) {
    const point = app.points[which];
    if (answer && answer[which].snapped_m !== null && answer[which].snapped_m !== undefined) {
      return answer[which].snapped_m;
    }
    return point && point.near && (point.byNode || !answer) ? point.near.metres : null;
  }

  /** A dashed line from each click to the node it was placed on (or, when the service refused
   * it, to the nearest node), labelled with the distance when the jump is worth a look. */
  function drawSnaps(answer) {
    for (const layer of app.snapLayers) layer.remove();
    app.snapLayers = [];
    for (const which of ["origin", "destination"]) {
      const point = app.points[which];
      if (!point) continue;
      const metres = snapMetres(which, answer);
      const node = answer ? L.latLng(answer[which].lat, answer[which].lon)
        : point.near && point.near.latlng;
      if (!node) continue;
      if (metres !== null && metres > 1) {
        const line = L.polyline([point.latlng, node], {
          color: "#1d2430", weight: 2.5, opacity: 0.9, dashArray: "5 5", interactive: false,
          className: `vpcro-snap vpcro-snap-${which}`, pane: "routes",
        }).addTo(app.map);
        const click = L.circleMarker(point.latlng, {
          radius: 4, color: "#1d2430", weight: 2, fillColor: "#ffffff", fillOpacity: 1,
          interactive: false, pane: "routes", className: "vpcro-click",
        }).addTo(app.map);
        // At the click, which is in view where the far end of the line may not be.
        if (metres >= SNAP_LABEL_MIN_M) {
          click.bindTooltip(`${formatDistance(metres)} to the ${answer ? "road" : "nearest road"}`, {
            permanent: true, direction: "auto", className: `vpcro-snap-label vpcro-snap-label-${which}`,
          }).openTooltip();
        }
        app.snapLayers.push(line, click);
      }
      if (answer) {
        point.marker.setLatLng(node);
        point.marker.setIcon(pinIcon(which, false));
      }
    }
  }

  /** New results in sight: the panel opened and scrolled to them (on a narrow screen they sit
   * first in a bottom sheet), then the map zoomed to the routes in what is left of the screen. */
  function showResults() {
    setSheetOpen(true);
    if (window.matchMedia(NARROW).matches) ui.panel.scrollTop = 0;
    else ui.result.scrollIntoView({ block: "nearest" });
    fitRoutes();
  }

  /** The panel's contents shown or folded down to its header (narrow screens only). */
  function setSheetOpen(open) {
    ui.panel.classList.toggle("is-collapsed", !open);
    ui.sheetToggle.setAttribute("aria-expanded", String(open));
    ui.sheetToggle.textContent = open ? "Hide" : "Show";
  }

  /** A state of charge (a fraction, as the API has it) as the page shows it: a percentage. */
  function percent(fraction) {
    return `${Number((fraction * 100).toFixed(1))}%`;
  }

  function formatDistance(m) {
    return m < 1000 ? `${Math.round(m)} m` : `${(m / 1000).toFixed(1)} km`;
  }

  /** The map zooms to the routes, both clicks and both nodes, clear of the map's own controls. */
  function fitRoutes() {
    const bounds = L.latLngBounds([]);
    for (const layer of Object.values(app.routeLayers)) bounds.extend(layer.getBounds());
    if (app.trade) for (const layer of app.trade.lines) bounds.extend(layer.getBounds());
    for (const point of Object.values(app.points)) if (point) bounds.extend(point.latlng);
    for (const layer of app.snapLayers) if (layer.getBounds) bounds.extend(layer.getBounds());
    if (!bounds.isValid()) return;
    app.map.invalidateSize({ pan: false }); // the panel may just have changed the map's box
    const legend = app.legend && app.legend.getContainer();
    const below = legend ? legend.getBoundingClientRect().height + 10 : 0;
    const size = app.map.getSize();
    const pad = Math.round(Math.min(56, 0.1 * Math.min(size.x, size.y))); // less on a phone's small map
    // body[data-view] is "moving" until the zoom to the routes has ended, so that what reads the
    // map's geometry (a test, a screenshot) reads the view the driver ends up with.
    document.body.dataset.view = "moving";
    const fit = (app.fits = (app.fits || 0) + 1); // only the latest fit says when it has ended
    const still = () => { if (app.fits === fit) document.body.dataset.view = "still"; };
    app.map.once("moveend", still);
    setTimeout(still, 2000); // a fit that moves nothing may end without a moveend
    app.map.fitBounds(bounds, { paddingTopLeft: [pad, pad], paddingBottomRight: [pad, pad + below],
      maxZoom: 17 });
  }

  /** Where an end went: its node, and how far the click was moved to reach it. */
  function snapText(which, answer) {
    const point = app.points[which], metres = snapMetres(which, answer);
    const letter = which === "origin" ? "A" : "B";
    let how = "node given";
    if (metres !== null) {
      how = `snapped ${formatDistance(metres)} from the click`;
      if (point && point.byNode) how += ", to the nearest road on the screen";
    }
    return h("span", { class: metres !== null && metres >= SNAP_LABEL_MIN_M ? "is-far" : null },
      h("b", { class: `pin-inline pin-${letter.toLowerCase()}` }, letter),
      ` node ${answer[which].node}, ${how}`);
  }

  function renderResults(answer) {
    const { vehicle } = answer;
    ui.snaps.replaceChildren(snapText("origin", answer), snapText("destination", answer));
    const socText = NO_SOC_KINDS.has(vehicle.kind) ? "" : `, starting at ${percent(answer.soc)} charge`;
    ui.caption.textContent = `${vehicle.name} (${vehicle.kind})${socText}`;

    const tbody = ui.table.tBodies[0];
    tbody.replaceChildren();
    for (const name of OBJECTIVES) {
      const feature = answer.routes[name];
      if (feature) tbody.append(resultRow(name, feature.properties, answer));
    }
    renderNotes(answer);
    const p = answer.prices;
    ui.prices.textContent = `Prices: electricity $${p.electricity_usd_per_kwh}/kWh, ` +
      `gasoline $${p.gasoline_usd_per_gal}/gal.`;
    ui.result.hidden = false;
  }

  /** The line per route under the table (``routeNote``), in the units shown. */
  function renderNotes(answer) {
    ui.notes.replaceChildren(...OBJECTIVES.filter((n) => answer.routes[n])
      .map((n) => routeNote(n, answer.routes[n].properties, answer)));
  }

  function numberCell(field, value, text) {
    return h("td", { class: "num", dataset: { field, value: String(value) } }, text);
  }

  /** Electricity and gasoline in one cell, one line each: a column apiece would not fit a phone. */
  function energyCell(p) {
    const part = (field, value, text, unit) => h("span", { class: "energy", dataset: { field, value: String(value) } },
      text, h("span", { class: "unit" }, ` ${unit}`));
    return h("td", { class: "num" },
      part("electricity_kwh", p.electricity_kwh, p.electricity_kwh.toFixed(3), "kWh"),
      part("gasoline_gal", p.gasoline_gal, p.gasoline_gal.toFixed(4), "gal"));
  }

  /** What the least-cost route saves against a route, as the API's `savings` has it. */
  function savingAgainst(p, answer) {
    const best = answer.routes.cost && answer.routes.cost.properties;
    if (!best || !(p.cost_usd > 0)) return null;
    const usd = Math.max(0, p.cost_usd - best.cost_usd);
    return { saving_usd: usd, saving_pct: 100 * usd / p.cost_usd };
  }

  /** A route's cost, and under it the toll it includes. */
  function costCell(p) {
    const cell = numberCell("cost_usd", p.cost_usd, p.cost_usd.toFixed(4));
    if (p.toll_usd > 0) {
      cell.append(h("span", { class: "toll", dataset: { field: "toll_usd", value: String(p.toll_usd) },
        title: "Tolls, included in the cost" }, `toll ${p.toll_usd.toFixed(2)}`));
    }
    return cell;
  }

  /** One route's row; `extra.note` (the choice's row) says which route it is. */
  function resultRow(name, p, answer, extra) {
    const saving = name === "choice" ? savingAgainst(p, answer) : answer.savings && answer.savings[name];
    const traffic = p.distance_by_traffic_mi || {};
    const total = Object.values(traffic).reduce((a, b) => a + b, 0);
    const mixText = trafficText(traffic);
    const mix = h("span", { class: "mix", role: "img", "aria-label": `Traffic: ${mixText}`, title: mixText,
      dataset: { traffic: JSON.stringify(traffic) } },
      ["low", "average", "heavy"].map((k) => {
        const seg = h("span", { class: k });
        seg.style.width = total > 0 ? `${(100 * (traffic[k] || 0) / total).toFixed(2)}%` : "0";
        return seg;
      }));
    const head = h("th", { scope: "row" },
      h("span", { class: `swatch swatch-${name}`, "aria-hidden": "true" }),
      LABELS[name] || p.strategy,
      extra && extra.note ? h("span", { class: "choice-note" }, extra.note) : null,
      p.feasible ? null : h("span", { class: "badge badge-infeasible", title: p.message || "" }, "infeasible"),
      mix);
    const savingCell = saving
      ? h("td", { class: "num", dataset: { field: "saving_usd", value: String(saving.saving_usd),
        pct: String(saving.saving_pct) } },
      saving.saving_usd.toFixed(4), h("span", { class: "saving-pct" }, `${saving.saving_pct.toFixed(1)}%`))
      : h("td", { class: "num", title: "The least-cost route is the reference" }, "—");
    if (saving && name === "choice" && saving.saving_usd === 0) {
      savingCell.replaceChildren("—");
      savingCell.title = "As cheap as the least-cost route";
    }
    return h("tr", { dataset: { objective: name, feasible: String(p.feasible) }, tabindex: "0",
      class: p.feasible ? null : "is-infeasible" },
    head,
    numberCell("distance_mi", p.distance_mi, tableDistance(p.distance_mi)),
    numberCell("time_h", p.time_h, (p.time_h * 60).toFixed(1)),
    costCell(p),
    energyCell(p),
    savingCell);
  }

  function sameRoute(a, b) {
    return a.nodes.length === b.nodes.length && a.nodes.every((n, i) => n === b.nodes[i]);
  }

  /** A route's distance per traffic class (miles by class) in the units shown. */
  function trafficText(traffic) {
    return ["low", "average", "heavy"]
      .map((k) => `${k} ${tableDistance(traffic[k] || 0)} ${distanceUnit()}`).join(", ");
  }

  /** One line per route: its distance per traffic class, and what to know before driving it. */
  function routeNote(name, p, answer) {
    const traffic = p.distance_by_traffic_mi || {};
    const parts = [h("b", null, LABELS[name]), ": "];
    ["low", "average", "heavy"].forEach((k, i) => {
      if (i) parts.push(" · ");
      parts.push(h("span", { class: `t-${k}` }, `${k} ${tableDistance(traffic[k] || 0)}`));
    });
    parts.push(` ${distanceUnit()}`);
    const cost = answer.routes.cost && answer.routes.cost.properties;
    if (name !== "cost" && cost && sameRoute(p, cost)) parts.push(" — same roads as the least-cost route");
    if (p.switch_to_gasoline_mi !== null && p.switch_to_gasoline_mi !== undefined) {
      const target = answer.vehicle.target_soc;
      parts.push(`. Switches to gasoline after ${tableDistance(p.switch_to_gasoline_mi)} ${distanceUnit()}` +
        (typeof target === "number" ? ` (battery at its ${percent(target)} target)` : ""));
    }
    if (!p.feasible) parts.push(". Not feasible: ", p.message || "not enough charge");
    return h("li", { class: `note-${name}${p.feasible ? "" : " is-warning"}` }, parts);
  }

  // ---- hooks for the page's other scripts (myvehicle.js: the driver's own vehicle) --------

  // Vehicles of the page's own rather than the server's library, by their menu value: each is
  // listed first and sent to the API as its full definition (POST /v1/route takes one).
  const ownVehicles = new Map(); // key -> {vehicle, label}

  function addOwnVehicleOptions() {
    for (const [key, own] of [...ownVehicles].reverse()) {
      ui.vehicle.querySelector(`option[value="${CSS.escape(key)}"]`)?.remove();
      app.vehicles.set(key, own.vehicle);
      ui.vehicle.prepend(h("option", { value: key, class: "own-vehicle" }, own.label));
    }
    if (ownVehicles.size) ui.vehicle.disabled = false;
  }

  /** The chosen vehicle as a request's `vehicle`: a library name, or an own vehicle's fields. */
  function vehicleRequest() {
    const own = ownVehicles.get(ui.vehicle.value);
    return own ? own.vehicle : ui.vehicle.value;
  }

  /** The menu now on `key` (else the default vehicle), and the routes in step with it. */
  function chooseVehicle(key) {
    const wanted = [key, DEFAULT_VEHICLE].find((name) => app.vehicles.has(name));
    if (wanted && wanted !== ui.vehicle.value) {
      ui.vehicle.value = wanted;
      ui.vehicle.dispatchEvent(new Event("change")); // as a driver's choice: route again
    }
  }

  Object.assign(window.vpcro, {
    api, h, showError, clearError,
    config: () => app.config,
    vehicleRequest,
    alternativeLabels,
    /** The picked route's tolled stretches as drawn: each one's [lat, lng] points. */
    tollLines: () => (app.trade ? app.trade.tolls : [])
      .filter((layer) => layer.options.className === "vpcro-toll")
      .map((layer) => layer.getLatLngs().map((p) => [p.lat, p.lng])),
    /** Add or replace an own vehicle (`vehicle` in the vehicle file's schema) under `key`,
     * then choose it when `select` (else the menu keeps its choice, and routes again if it is
     * this one). */
    setOwnVehicle(key, vehicle, label, select) {
      const chosen = ui.vehicle.value === key;
      ownVehicles.set(key, { vehicle, label });
      addOwnVehicleOptions();
      if (chosen) {
        ui.vehicle.value = key;
        ui.vehicle.dispatchEvent(new Event("change")); // the same choice, a new vehicle
      } else if (select) {
        chooseVehicle(key);
      }
    },
    /** Remove an own vehicle; if it was chosen, the menu goes to `fallback` (a library name). */
    removeOwnVehicle(key, fallback) {
      const chosen = ui.vehicle.value === key;
      ownVehicles.delete(key);
      app.vehicles.delete(key);
      ui.vehicle.querySelector(`option[value="${CSS.escape(key)}"]`)?.remove();
      if (chosen) {
        ui.vehicle.value = "";
        chooseVehicle(fallback);
      }
    },
  });

  // ---- money against time: the alternatives, the value of time, tolls and turns ----------
  //
  // The service answers with the Pareto set of money against time (`answer.pareto`, cheapest
  // first): every route no other beats in both. Each is drawn as an alternative, labelled with
  // what it costs in time and saves in money against the fastest. The value-of-time slider picks
  // among them in the page, with no new request: the route of least money + v × hours, read
  // from the service's `value_of_time_ranges`. The route picked (the "choice") is shown in the
  // table's last row, with its tolled stretches on the map and its turn list.

  const UNITS_STORAGE = "vpcro.units";
  const UNIT_SYSTEMS = ["metric", "imperial"];
  const METRES_PER_MILE = 1609.344;
  const FEET_PER_METRE = 1 / 0.3048;
  // Keep in step with --alt and --choice in app.css. The alternatives lie under the three
  // strategies' lines; the choice is a wide soft band under them, so the line it follows stays
  // visible; its tolls are dashes on top of everything.
  const ALT_STYLE = { color: "#6b7380", weight: 5, opacity: 0.7 };
  const ALT_CHOSEN_STYLE = { color: "#0b7285", weight: 6, opacity: 1 };
  const CHOICE_STYLE = { color: "#15aabf", weight: 18, opacity: 0.4 };
  const TOLL_STYLE = { color: "#ffd43b", weight: 4, opacity: 1, dashArray: "9 7" };
  const TOLL_CASING = { color: "#1d2430", weight: 7, opacity: 0.9 };

  /** The routes to choose from: the Pareto set, else the least-cost route alone. */
  function alternativesOf(answer) {
    const set = answer.pareto;
    if (set && Array.isArray(set.routes) && set.routes.length) return set.routes;
    return answer.routes.cost ? [answer.routes.cost] : [];
  }

  function generalizedCost(feature, v) {
    return feature.properties.cost_usd + v * feature.properties.time_h;
  }

  /** The index of the route of least money + `v` $/h × hours: from the service's ranges when
   * it gave them, else by comparing every route (the cheaper, that is the first, on a tie). */
  function pickForValueOfTime(answer, routes, v) {
    const ranges = answer.pareto && answer.pareto.value_of_time_ranges;
    if (Array.isArray(ranges)) {
      const hit = ranges.find((r) => r.from_usd_per_h <= v
        && (r.to_usd_per_h === null || r.to_usd_per_h === undefined || v < r.to_usd_per_h));
      if (hit && Number.isInteger(hit.route) && hit.route >= 0 && hit.route < routes.length) {
        return hit.route;
      }
    }
    let best = 0;
    routes.forEach((f, k) => { if (generalizedCost(f, v) < generalizedCost(routes[best], v)) best = k; });
    return best;
  }

  /** The values of time ($/h) at which route `k` is the one picked, or null. */
  function rangeOf(answer, k) {
    const ranges = answer.pareto && answer.pareto.value_of_time_ranges;
    return Array.isArray(ranges) ? ranges.find((r) => r.route === k) || null : null;
  }

  /** "+4 min, -$0.31": what a route costs in time and saves in money against the fastest, as
   * the service's `core.tradeoffs.minutes_and_money_text` says it, `more` digits past its own. */
  function minutesAndMoneyText(extra, saving, more) {
    const time = extra >= 0.95 ? `${extra.toFixed(more)} min`
      : extra >= 0.095 ? `${extra.toFixed(1 + more)} min`
        : more ? `${(60 * extra).toFixed(more)} s` : `${Math.max(1, Math.round(60 * extra))} s`;
    return `+${time}, -$${saving.toFixed((saving >= 0.005 ? 2 : 4) + more)}`;
  }

  const MORE_DIGITS = 3;

  /** `n` texts, each `text(k, more)`: more digits (up to three) for those that would read
   * alike, then "(2)", "(3)" for any still alike, as `core.tradeoffs.distinct_texts` does. */
  function distinctTexts(text, n) {
    const more = new Array(n).fill(0);
    let texts;
    for (;;) {
      texts = more.map((m, k) => text(k, m));
      const count = new Map();
      for (const t of texts) count.set(t, (count.get(t) || 0) + 1);
      const raise = texts.map((t, k) => count.get(t) > 1 && more[k] < MORE_DIGITS);
      if (!raise.some(Boolean)) break;
      raise.forEach((r, k) => { if (r) more[k] += 1; });
    }
    const seen = new Map();
    return texts.map((t) => {
      seen.set(t, (seen.get(t) || 0) + 1);
      return seen.get(t) === 1 ? t : `${t} (${seen.get(t)})`;
    });
  }

  /** Every alternative's label, no two alike: the service's (`label`), else made the same way
   * from its figures against the fastest. */
  function alternativeLabels(routes) {
    const props = routes.map((f) => f.properties);
    const given = props.every((p) => typeof p.label === "string" && p.label);
    return distinctTexts((k, more) => given ? props[k].label : props[k].fastest ? "fastest"
      : minutesAndMoneyText(props[k].extra_minutes || 0, props[k].saving_usd || 0, more),
    props.length);
  }

  /** Where a route's label goes: the middle of the stretch it has to itself (none of the
   * other alternatives passes those points), else of what it does not share with the fastest,
   * else of the whole route. Routes on shared roads share those roads' points exactly (the
   * service draws every route from the network's own). */
  function labelAnchor(routes, k) {
    const key = ([lon, lat]) => `${lon},${lat}`;
    const points = routes[k].geometry.coordinates;
    const others = new Set();
    routes.forEach((f, i) => { if (i !== k) for (const p of f.geometry.coordinates) others.add(key(p)); });
    const fastest = new Set(routes[routes.length - 1].geometry.coordinates.map(key));
    for (const taken of [others, fastest]) {
      const own = points.filter((p) => !taken.has(key(p)));
      if (own.length) {
        const [lon, lat] = own[Math.floor(own.length / 2)];
        return L.latLng(lat, lon);
      }
    }
    const line = latLngsOf(routes[k]);
    return line.length ? L.latLng(line[Math.floor(line.length / 2)]) : null;
  }

  /** A route's tolled stretches, as the service gives them (`toll_stretches`: runs of
   * consecutive tolled segments, each a range of the route's points), each one line. */
  function tollRuns(feature) {
    const line = latLngsOf(feature);
    return (feature.properties.toll_stretches || [])
      .map(({ coordinates: [first, last] }) => line.slice(first, last + 1))
      .filter((run) => run.length > 1);
  }

  function clearTradeoffs() {
    const t = app.trade;
    if (t) for (const layer of [...t.lines, ...t.labels, ...t.tolls, t.band]) if (layer) layer.remove();
    app.trade = null;
    window.vpcro.choice = null;
    delete document.body.dataset.choice;
    ui.tradeoff.hidden = true;
    ui.alternatives.replaceChildren();
    ui.choice.replaceChildren();
    ui.turnList.replaceChildren();
    ui.tolls.textContent = "";
  }

  /** The alternatives of a new answer drawn and listed, and the slider's pick shown. */
  function showTradeoffs(answer) {
    clearTradeoffs();
    const routes = alternativesOf(answer);
    if (!routes.length) return;
    const t = app.trade = { answer, routes, texts: alternativeLabels(routes), index: -1, lines: [],
      labels: [], tolls: [], band: null };
    const several = routes.length > 1;
    t.band = L.polyline([], { ...CHOICE_STYLE, pane: "routes", interactive: false,
      lineCap: "round", lineJoin: "round", className: "vpcro-choice" }).addTo(app.map);
    if (several) {
      routes.forEach((f, k) => {
        const line = L.polyline(latLngsOf(f), { ...ALT_STYLE, pane: "routes", lineCap: "round",
          lineJoin: "round", bubblingMouseEvents: false, className: `vpcro-alt vpcro-alt-${k}` })
          .addTo(app.map);
        line.on("click", () => chooseOnMap(k));
        t.lines.push(line);
        const at = labelAnchor(routes, k);
        if (!at) return;
        const text = t.texts[k];
        const label = L.marker(at, {
          icon: L.divIcon({ className: "vpcro-alt-label-anchor", iconSize: null,
            html: `<span class="vpcro-alt-label" data-index="${k}">${escapeHtml(text)}</span>` }),
          title: `${text}: pick this route`, alt: text, riseOnHover: true, keyboard: true,
        }).addTo(app.map);
        label.on("click", () => chooseOnMap(k));
        t.labels.push(label);
      });
      for (const line of [...t.lines].reverse()) line.bringToBack();
    }
    t.band.bringToBack();
    ui.alternatives.replaceChildren(...(several ? routes.map((f, k) => h("li", null,
      h("button", { type: "button", class: "alt", dataset: { index: String(k) }, "aria-pressed": "false" },
        h("b", null, t.texts[k]),
        ` ${(f.properties.time_h * 60).toFixed(1)} min · $${f.properties.cost_usd.toFixed(4)}`))) : []));
    ui.tradeoff.hidden = !several;
    ui.valueOfTimeHint.textContent = several ? tradeoffHint(answer, routes) : "";
    showUnitsChoice(answer);
    ui.tolls.replaceChildren(...tollText(answer));
    choose(pickForValueOfTime(answer, routes, valueOfTime()), "slider");
    requestAnimationFrame(declutterLabels);
  }

  function tradeoffHint(answer, routes) {
    const set = answer.pareto;
    const shown = set && set.thinned ? `${routes.length} of the ${set.size}` : `the ${routes.length}`;
    return `Picks, of ${shown} routes no other beats in both money and time, the one of least ` +
      "money + your time's worth × hours. Or click a route or its label on the map." +
      (set && set.truncated ? " (The search reached its limit: there may be more.)" : "");
  }

  function valueOfTime() {
    return Number(ui.valueOfTime.value) || 0;
  }

  /** The route `k` chosen: drawn on the map, and in the table, list and turn list. */
  function choose(k, how) {
    const t = app.trade;
    if (!t || k < 0 || k >= t.routes.length) return;
    t.index = k;
    const feature = t.routes[k];
    t.band.setLatLngs(latLngsOf(feature));
    t.lines.forEach((line, i) => {
      line.setStyle(i === k ? ALT_CHOSEN_STYLE : ALT_STYLE);
      const el = line.getElement();
      if (el) el.classList.toggle("is-chosen", i === k);
    });
    for (const label of t.labels) {
      const el = label.getElement() && label.getElement().querySelector(".vpcro-alt-label");
      if (el) el.classList.toggle("is-chosen", el.dataset.index === String(k));
    }
    for (const button of ui.alternatives.querySelectorAll("button.alt")) {
      button.setAttribute("aria-pressed", String(button.dataset.index === String(k)));
    }
    for (const layer of t.tolls) layer.remove();
    t.tolls = [];
    for (const run of tollRuns(feature)) {
      for (const [style, cls] of [[TOLL_CASING, "vpcro-toll-casing"], [TOLL_STYLE, "vpcro-toll"]]) {
        t.tolls.push(L.polyline(run, { ...style, pane: "routes", interactive: false,
          lineCap: "butt", className: cls }).addTo(app.map));
      }
    }
    const v = valueOfTime();
    ui.valueOfTimeText.textContent = how === "map" && pickForValueOfTime(t.answer, t.routes, v) !== k
      ? `$${v}/h (route picked on the map)` : `$${v}/h`;
    ui.choice.replaceChildren(resultRow("choice", feature.properties, t.answer,
      { note: t.routes.length > 1 ? t.texts[k] : "least cost" }));
    renderTurns(feature);
    requestAnimationFrame(declutterLabels); // the chosen route's label is always shown
    window.vpcro.choice = { index: k, valueOfTime: v, how };
    document.body.dataset.choice = String(k);
  }

  /** A route clicked on the map: chosen, and the slider moved to the least value of time (in
   * its whole dollars) at which it is the pick, when there is one. */
  function chooseOnMap(k) {
    const t = app.trade;
    if (!t) return;
    const range = rangeOf(t.answer, k);
    if (range) {
      const v = Math.ceil(range.from_usd_per_h);
      if (v <= Number(ui.valueOfTime.max) && pickForValueOfTime(t.answer, t.routes, v) === k) {
        ui.valueOfTime.value = String(v);
      }
    }
    choose(k, "map");
  }

  /** Labels that would cover one another: only the first (the chosen one first) is shown.
   * Their boxes are worked out from where the map puts them, not read from the screen, which
   * lags behind during a zoom's animation. */
  function declutterLabels() {
    const t = app.trade;
    if (!t || !t.labels.length) return;
    const order = [...t.labels].sort((a, b) => Number(isChosen(b)) - Number(isChosen(a)));
    const shown = [];
    for (const label of order) {
      const el = label.getElement();
      if (!el) continue;
      el.classList.remove("is-covered");
      const at = app.map.latLngToContainerPoint(label.getLatLng());
      const w = el.firstElementChild.offsetWidth, ht = el.firstElementChild.offsetHeight;
      const box = { left: at.x - w / 2, right: at.x + w / 2, top: at.y - ht / 2, bottom: at.y + ht / 2 };
      const overlaps = shown.some((o) => box.left < o.right && o.left < box.right
        && box.top < o.bottom && o.top < box.bottom);
      if (overlaps) el.classList.add("is-covered"); else shown.push(box);
    }
  }

  function isChosen(label) {
    const el = label.getElement();
    return !!(el && el.querySelector(".vpcro-alt-label.is-chosen"));
  }

  // ---- tolls --------------------------------------------------------------------------------

  /** The toll rate and where it comes from, as the answer (else the network) gives them. */
  function tollText(answer) {
    const rate = answer.prices && typeof answer.prices.toll_rate_usd_per_mi === "number"
      ? answer.prices.toll_rate_usd_per_mi : app.tollRate && app.tollRate.usd_per_mi;
    const source = answer.toll_rate_source || (app.tollRate && app.tollRate.source) || "";
    if (!app.tolledSegments) return ["No tolled roads on this network."];
    if (typeof rate !== "number") return [];
    return [h("b", null, "Tolls: "), `$${rate}/mi on tolled roads (dashed on the map for the ` +
      "route picked), part of each route's cost.", source ? h("span", { class: "toll-source" }, ` Source: ${source}`) : null];
  }

  // ---- units and the turn list -----------------------------------------------------------

  function storedUnits() {
    try {
      const u = localStorage.getItem(UNITS_STORAGE);
      return UNIT_SYSTEMS.includes(u) ? u : null;
    } catch (_) { return null; }
  }

  /** The units distances are shown in: the driver's choice, else the network's (the units
   * the service answered in), else imperial. */
  function currentUnits() {
    const last = window.vpcro.lastResponse, any = last && Object.values(last.routes || {})[0];
    const answered = any && any.properties.units;
    return storedUnits() || app.unitsChosen
      || (UNIT_SYSTEMS.includes(answered) ? answered : "imperial");
  }

  function showUnitsChoice() {
    const units = currentUnits();
    for (const radio of ui.unitRadios) radio.checked = radio.value === units;
    ui.distanceUnit.textContent = distanceUnit();
    for (const cell of ui.table.querySelectorAll('td[data-field="distance_mi"]')) {
      cell.textContent = tableDistance(Number(cell.dataset.value));
    }
    for (const mix of ui.table.querySelectorAll("span.mix[data-traffic]")) {
      const text = trafficText(JSON.parse(mix.dataset.traffic));
      mix.title = text;
      mix.setAttribute("aria-label", `Traffic: ${text}`);
    }
    const last = window.vpcro.lastResponse;
    if (last && last.routes) renderNotes(last);
  }

  /** The unit of the table's distances: km or mi. */
  function distanceUnit() {
    return currentUnits() === "metric" ? "km" : "mi";
  }

  function setUnits(units) {
    try { localStorage.setItem(UNITS_STORAGE, units); } catch (_) { /* kept for this page only */ }
    app.unitsChosen = units;
    showUnitsChoice();
    if (app.trade && app.trade.index >= 0) renderTurns(app.trade.routes[app.trade.index]);
  }

  /** A route's length in the table's column (miles as the API gives them, or kilometres). */
  function tableDistance(mi) {
    return currentUnits() === "metric" ? (mi * METRES_PER_MILE / 1000).toFixed(2) : mi.toFixed(2);
  }

  // Python's round(): halves to even, so that the page writes what the service does.
  function roundHalfEven(x) {
    const r = Math.round(x);
    return Math.abs(x % 1) === 0.5 && r % 2 !== 0 ? r - 1 : r;
  }

  /** A turn's distance as a driver reads it, as the service writes it (`distance_text`):
   * metres to the nearest 10 under 1 km, else km to one decimal; feet to the nearest 10 under
   * 0.1 mi, else miles to one decimal. */
  function turnDistanceText(metres, units) {
    const metric = units === "metric";
    const small = metric ? metres : metres * FEET_PER_METRE;
    const big = metric ? metres / 1000 : metres / METRES_PER_MILE;
    const [limit, smallUnit, bigUnit] = metric ? [1000, "m", "km"] : [528, "ft", "mi"];
    if (small < 9.5) return `${roundHalfEven(small)} ${smallUnit}`;
    const tens = roundHalfEven(small / 10) * 10;
    if (tens < limit) return `${tens} ${smallUnit}`;
    return `${(roundHalfEven(big * 10) / 10).toFixed(1)} ${bigUnit}`;
  }

  function renderTurns(feature) {
    const p = feature.properties, units = currentUnits();
    const turns = Array.isArray(p.turns) ? p.turns : [];
    ui.turnList.replaceChildren(...turns.map((turn) => {
      const text = turn.maneuver === "arrive" ? null
        : units === p.units && turn.distance_text ? turn.distance_text
          : turnDistanceText(turn.distance_m, units);
      return h("li", { class: "turn", dataset: { maneuver: turn.maneuver, distanceM: String(turn.distance_m) } },
        h("span", { class: "turn-text" }, turn.instruction),
        text ? h("span", { class: "turn-distance" }, text) : null);
    }));
    ui.turnsTitle.textContent = app.trade && app.trade.routes.length > 1
      ? `Turn by turn: ${app.trade.texts[app.trade.index]}` : "Turn by turn: the least-cost route";
    ui.turns.hidden = turns.length === 0;
  }

  function bindTradeoffControls() {
    ui.valueOfTime.addEventListener("input", () => {
      const t = app.trade;
      if (t) choose(pickForValueOfTime(t.answer, t.routes, valueOfTime()), "slider");
      else ui.valueOfTimeText.textContent = `$${valueOfTime()}/h`;
    });
    ui.alternatives.addEventListener("click", (e) => {
      const button = e.target instanceof Element ? e.target.closest("button.alt") : null;
      if (button) chooseOnMap(Number(button.dataset.index));
    });
    for (const radio of ui.unitRadios) {
      radio.addEventListener("change", () => { if (radio.checked) setUnits(radio.value); });
    }
    // After a zoom has ended and the labels have moved to their new places.
    app.map.on("zoomend", declutterLabels);
  }

  // Scripts are deferred, so the DOM is parsed by now.
  init().catch((err) => fail(`The page failed to start: ${err && err.message ? err.message : err}`));
})();
