#!/usr/bin/env python
"""The web map's first view on a metropolitan network: its tiles against the whole network as one
GeoJSON document, and the time until the page is usable in a real headless Chromium.

Run from the repository root, after ``python scripts/build_porto_all.py`` (needs the ``serve``
extra, Playwright and /usr/bin/chromium)::

    python benchmarks/bench_map.py [--network build/porto-all.geojson] [--no-fail]

It starts ``python -m vpcro serve NETWORK`` (one worker) on a free loopback port, then, on that
server, in this order:

1. **The page, cold.** Chromium (1280 x 800) opens ``/`` and waits for ``body[data-state=ready]``,
   which the page sets once the network's lines in view are drawn; the time from navigation,
   and the bytes and number of the tiles it fetched (each made on request: none is cached yet).
2. **The page, warm.** The same in a new browser context (no browser cache): the tiles now come
   from the server's cache of encoded tiles.
3. **The tiles, over HTTP.** The same tile URLs fetched one after another from Python (warm).
4. **The document.** ``GET /v1/network`` twice, what the page fetched before its tiles: the first
   builds it (as a server's first page view did), the second is served from memory.
5. **The floor.** The page, cold, on a server of the shipped Helsinki network (166 nodes): what
   the page costs whatever the network (its scripts, the map, the vehicles), on this machine
   in this run; on a shared machine the Porto page's time is read against it.

Targets: the page usable in at most 3 s (cold), and its first view in at most a tenth of the
document's bytes. Exit status 2 when a target is missed (0 with ``--no-fail``).

On a region (the tiled Porto copies of ``scripts/build_region.py``, millions of segments) give
``--no-document``: the whole network as one GeoJSON document is what the tiles replace, and
building it there would take tens of GB; the first target alone is then judged. A region's server
takes minutes to start (its hierarchy's metrics, the map's lines): ``--start-timeout``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Iterator

from bench_common import machine_state, print_targets, verdict

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--no-first-run", "--disable-component-update", "--disable-sync"]
TILE = re.compile(r"/v1/network/tiles/\d+/\d+/\d+$")
USABLE_S = 3.0
BYTES_SHARE = 0.1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get(url: str) -> tuple[float, int]:
    """Seconds and body bytes of one GET."""
    start = time.perf_counter()
    with urllib.request.urlopen(url, timeout=600) as resp:
        size = len(resp.read())
    return time.perf_counter() - start, size


@contextlib.contextmanager
def serving(network: str, start_timeout: float = 600.0) -> Iterator[str]:
    """``vpcro serve NETWORK`` (one worker) on a free port until the block ends: its URL."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("VPCRO_")}
    proc = subprocess.Popen([sys.executable, "-m", "vpcro", "serve", network, "--port", str(port),
                             "--workers", "1"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + start_timeout
        while True:
            if proc.poll() is not None:
                sys.exit(f"vpcro serve exited {proc.returncode}: {proc.stderr.read()}")
            try:
                get(url + "/healthz")
                break
            except OSError:
                if time.monotonic() > deadline:
                    sys.exit(f"vpcro serve did not answer /healthz in {start_timeout:g} s")
                time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def page_view(browser, url: str) -> tuple[float, list[str], int, str]:
    """Open the map in a fresh context: seconds until it is ready, the tile URLs it fetched,
    their body bytes, and its final state."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    requests = []
    page.on("requestfinished", requests.append)
    start = time.perf_counter()
    page.goto(url + "/")
    state = "loading"
    while time.perf_counter() - start < 120:
        state = page.evaluate("document.body.dataset.state")
        if state in ("ready", "error"):
            break
        page.wait_for_timeout(10)
    seconds = time.perf_counter() - start
    tiles = [r for r in requests if TILE.search(r.url)]
    size = sum(r.sizes()["responseBodySize"] for r in tiles)
    context.close()
    return seconds, [r.url for r in tiles], size, state


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--network", default=str(ROOT / "build" / "porto-all.geojson"))
    parser.add_argument("--no-fail", action="store_true")
    parser.add_argument("--no-document", action="store_true",
                        help="Do not fetch GET /v1/network (a region's: tens of GB to build).")
    parser.add_argument("--start-timeout", type=float, default=600.0,
                        help="Seconds the server may take to start (minutes on a region).")
    args = parser.parse_args(argv)
    print("\n".join(machine_state()))
    if not Path(args.network).exists():
        print(f"{args.network}: missing; build it with python scripts/build_porto_all.py",
              file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    start = time.perf_counter()
    with serving(args.network, args.start_timeout) as url:
        print(f"server on {args.network} up in {time.perf_counter() - start:.1f} s")
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            cold_s, tiles, tile_bytes, state = page_view(browser, url)
            warm_s, _, _, warm_state = page_view(browser, url)
            browser.close()
        if state != "ready" or warm_state != "ready":
            print(f"the page ended in state {state!r} / {warm_state!r}")
            return 1
        fetch_s = sum(get(t)[0] for t in tiles)
        doc_cold_s = doc_bytes = doc_warm_s = None
        if not args.no_document:
            doc_cold_s, doc_bytes = get(url + "/v1/network")
            doc_warm_s, _ = get(url + "/v1/network")
    with serving("helsinki") as small, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        floor_s, _, _, floor_state = page_view(browser, small)
        browser.close()
    zooms = sorted({int(t.rsplit("/", 3)[1]) for t in tiles})
    print(f"\nfirst view: {len(tiles)} tiles of zoom {zooms}, {tile_bytes / 1e6:.2f} MB")
    print("| what | bytes | seconds |\n|---|---|---|")
    print(f"| page usable, cold (Chromium, tiles made on request) | {tile_bytes:,} in tiles | "
          f"{cold_s:.2f} |")
    print(f"| page usable, warm (tiles from the server's cache) | {tile_bytes:,} in tiles | "
          f"{warm_s:.2f} |")
    print(f"| the first view's tiles over HTTP, one by one (warm) | {tile_bytes:,} | "
          f"{fetch_s:.2f} |")
    if doc_bytes is not None:
        print(f"| GET /v1/network, first (built) | {doc_bytes:,} | {doc_cold_s:.2f} |")
        print(f"| GET /v1/network, again (from memory) | {doc_bytes:,} | {doc_warm_s:.2f} |")
    print(f"| the floor: page usable, cold, on Helsinki ({floor_state}) | | {floor_s:.2f} |")
    ratios = [f"page usable (cold) / the floor = {cold_s / floor_s:.2f}"]
    if doc_bytes is not None:
        ratios[:0] = [f"bytes: tiles / document = {tile_bytes / doc_bytes:.3f}",
                      f"time: page usable (cold) / document first fetch = "
                      f"{cold_s / doc_cold_s:.3f}"]
    print("\n" + "; ".join(ratios))
    targets = [("page usable (cold), s", f"{cold_s:.2f}", f"<= {USABLE_S:g}",
                cold_s <= USABLE_S)]
    if doc_bytes is not None:
        targets.append(("first view's bytes / document's", f"{tile_bytes / doc_bytes:.3f}",
                        f"<= {BYTES_SHARE:g}", tile_bytes <= BYTES_SHARE * doc_bytes))
    failures = print_targets(targets)
    print("\nmachine after: " + machine_state()[1])
    return verdict(failures, no_fail=args.no_fail)


if __name__ == "__main__":
    sys.exit(main())
