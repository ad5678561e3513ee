/* vpcro web map: the road network drawn from the service's tiles, so that the page loads what
 * it shows (a city's major roads, a street's every road) instead of the whole network.
 *
 * The view's web-mercator tiles at the map's zoom (rounded, at most the deepest zoom the
 * service serves) are fetched from GET /v1/network/tiles/{z}/{x}/{y}, only where the network
 * is; each line is drawn once however many tiles hold it (a line is not cut at a tile's edge,
 * and has one id and one shape at one zoom). The lines of the previous view stay until the new
 * view's have all come, then those out of it go: the map is never blank while it loads.
 * body[data-network] is "loading" until the view's lines are drawn, then "drawn".
 */
(function () {
  "use strict";

  const TILE_PX = 256;

  /** The tile columns and rows at zoom `z` that `bounds` covers: [x0, y0, x1, y1]. */
  function tileRange(map, bounds, z) {
    const n = 1 << z;
    const nw = map.project(bounds.getNorthWest(), z).divideBy(TILE_PX).floor();
    const se = map.project(bounds.getSouthEast(), z).divideBy(TILE_PX).floor();
    return [Math.max(0, nw.x), Math.max(0, nw.y), Math.min(n - 1, se.x), Math.min(n - 1, se.y)];
  }

  /**
   * The network's lines for the map's view, kept up to date as it moves.
   *
   * options: url (a template with {z}, {x}, {y}), maxZoom (the deepest tile zoom), bounds (the
   * network's L.LatLngBounds: no tile is asked for outside them), fetch(path) (a promise of the
   * tile's JSON), lines(latlngs, properties, back) (the layers of one road: `properties` of its
   * direction, `back` of the other direction of a two-way road or null), overview(roads, z)
   * (the layers of all a tile's roads, [{latlngs, props, back}], or null to draw each with
   * `lines`) and onError(error).
   *
   * Returns {layer (an L.FeatureGroup of every line drawn), roads() (how many roads the tiles
   * drawn hold), drawn() (a promise of the moment the view's lines are all drawn), remove()}.
   */
  function create(map, options) {
    const layer = L.featureGroup().addTo(map);
    const tiles = new Map(); // "z/x/y" -> {keys (its lines' "z:id"), promise}
    const lines = new Map(); // "z:id" -> {layers, count (the tiles holding it)}
    let seq = 0, done = false, waiting = [];

    function wanted() {
      const z = Math.max(0, Math.min(options.maxZoom, Math.round(map.getZoom())));
      const view = map.getBounds();
      if (!options.bounds || !options.bounds.isValid() || !view.intersects(options.bounds)) return [];
      const [ax, ay, bx, by] = tileRange(map, view, z);
      const [cx, cy, dx, dy] = tileRange(map, options.bounds, z);
      const keys = [];
      for (let x = Math.max(ax, cx); x <= Math.min(bx, dx); x++) {
        for (let y = Math.max(ay, cy); y <= Math.min(by, dy); y++) keys.push(`${z}/${x}/${y}`);
      }
      return keys;
    }

    function add(entry, doc) {
      const c = doc.lines, classes = doc.classes, roads = [];
      for (let i = 0; i < c.id.length; i++) {
        const flat = c.coords[i], latlngs = [];
        for (let j = 0; j + 1 < flat.length; j += 2) latlngs.push([flat[j + 1], flat[j]]);
        const props = { from: c.from[i], to: c.to[i], traffic: classes[c.traffic[i]],
          name: c.name[i], length_mi: c.m[i] / 1609.344, time_h: c.s[i] / 3600,
          toll: Boolean(c.toll[i]) };
        const back = c.back[i] < 0 ? null : { ...props, from: c.to[i], to: c.from[i],
          traffic: classes[c.back[i]], time_h: c.sb[i] / 3600 };
        roads.push({ key: `${doc.z}:${c.id[i]}`, latlngs, props, back });
      }
      entry.roads = roads.length;
      // The whole tile's roads as a few layers, when the page draws this zoom that way (a
      // road in two tiles is then drawn twice, in one place and one style).
      const whole = options.overview ? options.overview(roads, doc.z) : null;
      if (whole) {
        entry.layers = whole;
        for (const l of whole) layer.addLayer(l);
        return;
      }
      for (const { key, latlngs, props, back } of roads) {
        entry.keys.push(key);
        const known = lines.get(key);
        if (known) { known.count += 1; continue; }
        const drawn = options.lines(latlngs, props, back);
        for (const l of drawn) layer.addLayer(l);
        lines.set(key, { layers: drawn, count: 1 });
      }
    }

    function drop(key) {
      const entry = tiles.get(key);
      tiles.delete(key);
      if (!entry) return;
      for (const l of entry.layers) layer.removeLayer(l);
      for (const k of entry.keys) {
        const line = lines.get(k);
        if (!line || --line.count > 0) continue;
        for (const l of line.layers) layer.removeLayer(l);
        lines.delete(k);
      }
    }

    function load(key) {
      const known = tiles.get(key);
      if (known) return known.promise;
      const entry = { keys: [], layers: [], roads: 0, promise: null };
      tiles.set(key, entry);
      entry.promise = options.fetch(options.url.replace("{z}", key.split("/")[0])
        .replace("{x}", key.split("/")[1]).replace("{y}", key.split("/")[2]))
        .then((doc) => { if (tiles.get(key) === entry) add(entry, doc); },
          (err) => { if (tiles.get(key) === entry) tiles.delete(key); throw err; });
      return entry.promise;
    }

    function update() {
      const mine = ++seq, keys = wanted(), view = new Set(keys);
      done = false;
      document.body.dataset.network = "loading";
      Promise.all(keys.map(load)).then(() => {
        if (mine !== seq) return; // the view moved on meanwhile
        for (const key of [...tiles.keys()]) if (!view.has(key)) drop(key);
        done = true;
        document.body.dataset.network = "drawn";
        const resolve = waiting;
        waiting = [];
        for (const r of resolve) r();
      }, (err) => { if (mine === seq) options.onError(err); });
    }

    map.on("moveend", update);
    update();
    return {
      layer,
      roads: () => [...tiles.values()].reduce((n, t) => n + t.roads, 0),
      drawn: () => (done ? Promise.resolve() : new Promise((r) => { waiting.push(r); })),
      remove() {
        map.off("moveend", update);
        seq += 1;
        for (const key of [...tiles.keys()]) drop(key);
        layer.remove();
      },
    };
  }

  window.vpcroTiles = { create };
})();
