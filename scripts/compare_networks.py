"""What differs between two network GeoJSON files, feature by feature and key by key.

    python scripts/compare_networks.py OLD NEW [--added KEY ...]

Prints the feature counts, then every metadata key added, removed or changed, then per feature
property key how many features gained it, lost it or changed it (with the first feature
that did), and how many geometries changed. A network rebuilt with new properties must keep
its features in the same order with every other property and every geometry as it was: with
``--added KEY ...`` the exit status is 0 only when the sole differences are those keys added
(to the features or to the metadata), else 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any, Iterable


def _canon(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, sort_keys=True)


def differences(old: dict, new: dict) -> dict[str, Any]:
    """The differences between two network documents.

    Returns
    -------
    dict
        ``features`` (the two counts), ``metadata`` {key: "added" | "removed" | "changed"},
        ``properties`` {key: {"added" | "removed" | "changed": [count, first feature]}} and
        ``geometries`` [count, first feature] (None when none changed). Features are
        compared by position; those beyond the shorter document count as added or removed.
    """
    out: dict[str, Any] = {"features": (len(old["features"]), len(new["features"])),
                           "metadata": {}, "properties": {}, "geometries": None}
    om, nm = old.get("metadata", {}), new.get("metadata", {})
    for key in dict.fromkeys([*om, *nm]):
        if key not in nm:
            out["metadata"][key] = "removed"
        elif key not in om:
            out["metadata"][key] = "added"
        elif _canon(om[key]) != _canon(nm[key]):
            out["metadata"][key] = "changed"
    counts: dict[str, Counter] = {}
    first: dict[tuple[str, str], int] = {}

    def note(key: str, how: str, i: int) -> None:
        counts.setdefault(key, Counter())[how] += 1
        first.setdefault((key, how), i)

    geometries = [0, None]
    for i, (a, b) in enumerate(zip(old["features"], new["features"])):
        pa, pb = a.get("properties", {}), b.get("properties", {})
        for key in dict.fromkeys([*pa, *pb]):
            if key not in pb:
                note(key, "removed", i)
            elif key not in pa:
                note(key, "added", i)
            elif _canon(pa[key]) != _canon(pb[key]):
                note(key, "changed", i)
        if _canon(a.get("geometry")) != _canon(b.get("geometry")):
            geometries[0] += 1
            geometries[1] = i if geometries[1] is None else geometries[1]
    out["properties"] = {k: {how: [n, first[(k, how)]] for how, n in c.items()}
                         for k, c in counts.items()}
    out["geometries"] = geometries if geometries[0] else None
    return out


def only_added(diff: dict[str, Any], keys: Iterable[str]) -> bool:
    """Whether ``diff`` (from ``differences``) holds nothing but ``keys`` added."""
    keys = set(keys)
    n_old, n_new = diff["features"]
    return (n_old == n_new and diff["geometries"] is None
            and all(how == "added" and k in keys for k, how in diff["metadata"].items())
            and all(set(hows) == {"added"} and k in keys
                    for k, hows in diff["properties"].items()))


def report(diff: dict[str, Any]) -> list[str]:
    """``differences`` as lines for a person."""
    n_old, n_new = diff["features"]
    lines = [f"features: {n_old} old, {n_new} new"
             + ("" if n_old == n_new else " (compared by position up to the shorter)")]
    for key, how in diff["metadata"].items():
        lines.append(f"metadata.{key}: {how}")
    for key, hows in diff["properties"].items():
        for how, (n, at) in hows.items():
            lines.append(f"property {key}: {how} on {n} features (first: feature {at})")
    if diff["geometries"]:
        n, at = diff["geometries"]
        lines.append(f"geometry: changed on {n} features (first: feature {at})")
    if len(lines) == 1 and n_old == n_new:
        lines.append("no other difference")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--added", nargs="*", default=None, metavar="KEY",
                        help="the keys the new file may add; any other difference fails")
    args = parser.parse_args(argv)
    docs = []
    for path in (args.old, args.new):
        try:
            docs.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            print(f"{path}: cannot read as JSON ({exc})", file=sys.stderr)
            return 2
    diff = differences(*docs)
    print("\n".join(report(diff)))
    if args.added is not None and not only_added(diff, args.added):
        print(f"differences beyond the keys allowed to be added ({', '.join(args.added)})",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
