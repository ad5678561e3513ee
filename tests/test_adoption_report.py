"""The adoption study's report: figures, Markdown and self-contained HTML beside summary.json,
from a summary made here on the shipped example grid (a fixture: its trips, money and changed
segments are drawn at random with a seed, each total the sum of its parts, each class's km the
network's own after the changes), so that every number checked is read from it."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro.core.traffic import CLASSES, METRES_PER_MILE
from vpcro.study.report import adoption
from vpcro.study.report.adoption_figures import ADOPTION_FIGURES

mpl_image = pytest.importorskip("matplotlib.image")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
LEVELS = (0, 10, 25, 50, 100)
FLEET = (("CV", 0.6, None), ("HEV", 0.2, None), ("PHEV20", 0.1, 0.9), ("BEV100", 0.1, 0.9))
TRIPS = 2000


@pytest.fixture(scope="module")
def grid():
    return vpcro.load_network("example-grid")


def _group(rng, trips: int) -> dict:
    """A group's figures: trips, their money and time drawn, and the means they give; a group
    without trips has null figures, as the summary writes them."""
    if trips == 0:
        return {"trips": 0, "money_usd": None, "time_h": None, "mean_money_usd": None,
                "mean_time_min": None}
    money = float(rng.uniform(0.05, 0.6, trips).sum())
    time_h = float(rng.uniform(0.05, 0.4, trips).sum())
    return {"trips": trips, "money_usd": money, "time_h": time_h,
            "mean_money_usd": money / trips, "mean_time_min": 60 * time_h / trips}


def _sum(*groups: dict) -> dict:
    trips = sum(g["trips"] for g in groups)
    if trips == 0:
        return _group(None, 0)
    money = sum(g["money_usd"] or 0.0 for g in groups)
    time_h = sum(g["time_h"] or 0.0 for g in groups)
    return {"trips": trips, "money_usd": money, "time_h": time_h,
            "mean_money_usd": money / trips, "mean_time_min": 60 * time_h / trips}


def make_summary(net, *, levels=LEVELS, seed: int = 7, converge_all: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    vehicles = rng.choice(len(FLEET), size=TRIPS, p=[f[1] for f in FLEET])
    order = rng.permutation(TRIPS)  # nested adopters: a level's are the first of this order
    base_codes = np.asarray(net.traffic)
    length_m = np.asarray(net.length_mi) * METRES_PER_MILE
    candidates = rng.permutation(net.n_segments)
    per_level = []
    for k, level in enumerate(levels):
        adopting = np.zeros(TRIPS, dtype=bool)
        adopting[order[:round(TRIPS * level / 100)]] = True
        by_powertrain = {}
        for i, (name, _, _) in enumerate(FLEET):
            mine = vehicles == i
            a = _group(rng, int((mine & adopting).sum()))
            o = _group(rng, int((mine & ~adopting).sum()))
            by_powertrain[name] = {"fleet": _sum(a, o), "adopters": a, "others": o}
        adopters = _sum(*(g["adopters"] for g in by_powertrain.values()))
        others = _sum(*(g["others"] for g in by_powertrain.values()))
        codes = base_codes.copy()
        changed = []
        for s in candidates[:6 * k]:  # more segments change as more trips adopt
            new = int((codes[s] + rng.integers(1, len(CLASSES))) % len(CLASSES))
            changed.append({"segment": int(s), "from": CLASSES[codes[s]], "to": CLASSES[new],
                            "length_m": float(length_m[s])})
            codes[s] = new
        if adopters["trips"]:
            usd = float(rng.uniform(5, 40))
            fixed_usd = usd * float(rng.uniform(1.05, 1.6))
            savings = {"usd": usd, "pct": float(rng.uniform(1, 8)), "fixed_traffic_usd": fixed_usd,
                       "fixed_traffic_pct": float(rng.uniform(8, 12)),
                       "survives_pct": 100 * usd / fixed_usd}
        else:
            savings = {"usd": None, "pct": None, "fixed_traffic_usd": None,
                       "fixed_traffic_pct": None, "survives_pct": None}
        converged = converge_all or k != len(levels) - 1
        iterations = 1 if level == 0 else int(rng.integers(2, 7))
        residual = 0.0 if level == 0 else float(rng.uniform(0, 0.001 if converged else 0.01))
        history = [{"iteration": i, "relative_gap": float(rng.uniform(0, 0.02)),
                    "best_route_changed": float(rng.uniform(0, 0.5)),
                    "moved": float(rng.uniform(0, 0.2))} for i in range(1, iterations + 1)]
        history[-1]["relative_gap"] = residual
        per_level.append({
            "level": level, "adopters_count": adopters["trips"], "trips": TRIPS,
            "iterations": iterations, "residual": residual, "converged": converged,
            "history": history,
            "fleet": _sum(adopters, others), "adopters": adopters, "others": others,
            "by_powertrain": by_powertrain, "adopter_savings": savings,
            "classes": {c: float(length_m[codes == i].sum() / 1000) for i, c in enumerate(CLASSES)},
            "changed_segments": changed,
            "seconds": {"simulation": float(rng.uniform(1, 90)),
                        "routing": float(rng.uniform(1, 30))}})
    zero = per_level[0]["fleet"]
    noise = {"what": "level 0 with another seed", "seed": 43, "changed_segments": 9,
             "changed_km": 1.5, "fleet": zero,
             "mean_time_min_change": 0.01 * zero["mean_time_min"],
             "mean_time_min_change_pct": 1.0,
             "mean_money_usd_change": 0.005 * zero["mean_money_usd"],
             "mean_money_usd_change_pct": 0.5}
    return {
        "format": "vpcro-adoption-study", "version": adoption.VERSION,
        "network": {"name": net.metadata["name"], "source": net.metadata["source"],
                    "sha256": "0" * 64},
        "scenario": {"name": "grid test demand (synthetic)", "trips": TRIPS,
                     "sumo_version": "1.28.0", "sumo_options": ["--mesosim", "true"],
                     "begin": "07:00", "end": "08:45"},
        "period": "am-peak", "seed": 42, "levels": list(levels),
        "fleet": [{"vehicle": v, "share": s, "soc": soc} for v, s, soc in FLEET],
        "fleet_source": "default (assumed)",
        "convergence": {"criterion": "relative gap", "tolerance": 0.001, "max_iterations": 6,
                        "damping": "method of successive averages"},
        "noise_floor": noise, "per_level": per_level, "seconds": {"total": 1234.5}}


@pytest.fixture(scope="module")
def written(grid, tmp_path_factory):
    out = tmp_path_factory.mktemp("adoption")
    summary = make_summary(grid)
    (out / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    paths = adoption.write_report(out, summary, grid)
    return out, summary, paths, (out / "report.md").read_text(encoding="utf-8"), \
        (out / "report.html").read_text(encoding="utf-8")


def _md_rows(md: str, header_start: str) -> list[list[str]]:
    """The rows of the Markdown table whose header starts with ``header_start``."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| " + header_start))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    return rows


def test_the_report_and_its_figures_are_written_beside_the_summary_and_nothing_else(written):
    out, _, paths, _, _ = written
    assert paths[:2] == [out / "report.html", out / "report.md"]
    assert [p.name for p in paths[2:]] == [f"{n}.png" for n in ADOPTION_FIGURES]
    assert all(p.parent == out and p.is_file() for p in paths)
    # Written through temporary files renamed into place: none left behind.
    assert sorted(p.name for p in out.iterdir()) == sorted(["summary.json",
                                                            *(p.name for p in paths)])


def test_a_second_report_replaces_the_first_whole(written, grid, tmp_path):
    _, summary, _, md, page = written
    (tmp_path / "report.md").write_text("an older report\n", encoding="utf-8")
    adoption.write_report(tmp_path, summary, grid)
    assert (tmp_path / "report.md").read_text(encoding="utf-8") == md
    assert (tmp_path / "report.html").read_text(encoding="utf-8") == page
    assert not [p for p in tmp_path.iterdir() if "tmp" in p.name]


def test_a_write_that_fails_leaves_the_files_as_they_were(written, grid, tmp_path,
                                                         monkeypatch):
    _, summary, _, _, _ = written
    (tmp_path / "report.md").write_text("the report before\n", encoding="utf-8")
    (tmp_path / "adoption_map.png").write_bytes(b"the map before")

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("vpcro._io.os.fsync", no_space)
    with pytest.raises(vpcro.VpcroError, match="No space left on device"):
        adoption.write_report(tmp_path, summary, grid)
    assert (tmp_path / "report.md").read_text(encoding="utf-8") == "the report before\n"
    assert (tmp_path / "adoption_map.png").read_bytes() == b"the map before"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adoption_map.png", "report.md"]


def test_every_figure_is_a_real_png_embedded_in_the_page(written):
    out, _, paths, md, page = written
    for path in paths[2:]:
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, path.name
        assert b"Software" not in data, path.name
        pixels = mpl_image.imread(path)
        assert pixels.ndim == 3 and min(pixels.shape[:2]) > 300, path.name
        assert float(np.var(pixels[..., :3])) > 0, f"{path.name} is blank"
        assert "data:image/png;base64," + base64.b64encode(data).decode("ascii") in page
        assert f"]({path.name})" in md
    # One page that loads nothing from anywhere else.
    assert "<script" not in page and not re.search(r'(src|href)="(?!data:)', page)


def test_the_figures_are_the_same_bytes_every_time(written, grid, tmp_path):
    out, summary, paths, _, _ = written
    again = adoption.write_report(tmp_path, summary, grid)
    for a, b in zip(paths[2:], again[2:]):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_each_level_reads_as_the_summary_has_it(written):
    _, summary, _, md, page = written
    glance = {row[0]: row for row in _md_rows(md, "level | adopters | fleet mean cost")}
    converge = {row[0]: row for row in _md_rows(md, "level | iterations")}
    savings = {row[0]: row for row in _md_rows(md, "level | adopters | saving |")}
    for e in summary["per_level"]:
        key = f"{e['level']:g}%"
        row = glance[key]
        assert row[1] == str(e["adopters"]["trips"])
        assert row[2] == f"${e['fleet']['mean_money_usd']:.4f}"
        assert row[3] == f"{e['fleet']['mean_time_min']:.2f}"
        assert row[7] == f"{e['classes']['heavy']:.1f}"
        assert row[8] == str(len(e["changed_segments"]))
        c = converge[key]
        assert c[1:4] == [str(e["iterations"]), f"{100 * e['residual']:.2f}%",
                          "yes" if e["converged"] else "no"]
        s = e["adopter_savings"]
        if e["adopters"]["trips"]:
            assert row[4:7] == [f"{s['pct']:.1f}%", f"{s['fixed_traffic_pct']:.1f}%",
                                f"{s['survives_pct']:.1f}%"]
            assert savings[key][2:4] == [f"${s['usd']:.4f}", f"{s['pct']:.1f}%"]
        for cell in row[1:]:
            assert html_cell(cell) in page


def html_cell(text: str) -> str:
    return f">{text.replace('&', '&amp;')}</td>"


def test_the_reading_compares_the_highest_level_with_the_lowest(written):
    _, summary, _, md, _ = written
    base, top = summary["per_level"][0], summary["per_level"][-1]
    change = 100 * (top["fleet"]["mean_money_usd"] - base["fleet"]["mean_money_usd"]) \
        / base["fleet"]["mean_money_usd"]
    assert (f"At 100% adoption the fleet's mean trip costs ${top['fleet']['mean_money_usd']:.4f} "
            f"against ${base['fleet']['mean_money_usd']:.4f} at 0% ({change:+.1f}%)") in md
    assert f"{top['adopter_savings']['survives_pct']:.1f}% of the one-driver saving" in md


def test_groups_without_trips_read_no_trips_never_nan(written):
    _, summary, _, md, page = written
    assert summary["per_level"][0]["adopters"]["trips"] == 0
    rows = [r for r in _md_rows(md, "level | group") if r[:2] == ["0%", "adopters"]]
    assert rows == [["0%", "adopters", "0", "no trips", "no trips", "no trips", "no trips"]]
    assert _md_rows(md, "level | adopters | fleet mean cost")[0][4:7] == ["no trips"] * 3
    for text in (md, re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)):
        assert not re.search(r"\b(nan|inf)\b", text, re.IGNORECASE)


def test_the_longest_changed_segments_are_named_by_their_nodes(written, grid):
    _, summary, _, md, _ = written
    top = summary["per_level"][-1]
    longest = max(top["changed_segments"], key=lambda c: (c["length_m"], -c["segment"]))
    s = longest["segment"]
    row = _md_rows(md, "segment | from node")[0]
    assert row == [str(s), str(grid.node_ids[grid.tail[s]]), str(grid.node_ids[grid.head[s]]),
                   grid.segment_properties(s)["name"], longest["from"], longest["to"],
                   f"{longest['length_m']:.0f}"]


def test_the_report_says_what_it_rests_on(written):
    _, summary, _, md, _ = written
    assert "## Beside the paper" in md
    assert "many drivers choose the same strategy for route optimization" in md
    assert "## Honest limits" in md
    assert "pivot-point" in md and "esoscopic" in md
    # The example grid records no thresholds: the defaults of the shipped periods.
    assert "at least 0.75 low, at least 0.5 average" in md
    assert "CV 60%" in md and "assumed, not measured" in md
    stuck = [f"{e['level']:g}%" for e in summary["per_level"] if not e["converged"]]
    assert f"Not converged within 6 iterations at {', '.join(stuck)}" in md


def test_each_level_is_read_against_the_noise_floor(written):
    _, summary, _, md, _ = written
    noise, base = summary["noise_floor"], summary["per_level"][0]
    assert "## The noise floor" in md
    assert (f"puts {noise['changed_segments']} segments ({noise['changed_km']:.1f} km) in "
            f"another class") in md
    assert "changes smaller than the noise floor are not findings" in md
    glance = {row[0]: row for row in _md_rows(md, "level | adopters | fleet mean cost")}
    within, beyond = [], []
    for e in summary["per_level"][1:]:
        dt = e["fleet"]["mean_time_min"] - base["fleet"]["mean_time_min"]
        dm = e["fleet"]["mean_money_usd"] - base["fleet"]["mean_money_usd"]
        what = [w for w, yes in (("the time", abs(dt) > abs(noise["mean_time_min_change"])),
                                 ("the cost", abs(dm) > abs(noise["mean_money_usd_change"])),
                                 ("the classes",
                                  len(e["changed_segments"]) > noise["changed_segments"]))
                if yes]
        assert glance[f"{e['level']:g}%"][9] == (", ".join(what) or "none")
        (beyond if what else within).append(f"{e['level']:g}%")
        line = f"{e['level']:g}%: fleet mean time {100 * dt / base['fleet']['mean_time_min']:+.2f}%"
        assert line in md
    assert glance["0%"][9] == "—" or glance["0%"][9] == adoption.DASH
    if within:
        assert f"those at {', '.join(within)} are within it, and are not findings" in md
    if beyond:
        assert f"the changes at {', '.join(beyond)} exceed it" in md


def test_a_summary_without_a_noise_floor_says_so(grid, tmp_path):
    summary = make_summary(grid, levels=(0, 50))
    del summary["noise_floor"]
    adoption.write_report(tmp_path, summary, grid)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "records no noise floor" in md


def test_the_convergence_history_is_listed(written):
    _, summary, _, md, _ = written
    rows = _md_rows(md, "level | iteration | relative gap")
    want = [[f"{e['level']:g}%", str(h["iteration"]), f"{100 * h['relative_gap']:.2f}%",
             f"{100 * h['best_route_changed']:.2f}%", f"{100 * h['moved']:.2f}%"]
            for e in summary["per_level"] if e["adopters"]["trips"] for h in e["history"]]
    assert rows == want
    assert "relative gap" in md


def test_a_users_fleet_file_is_named_as_theirs(grid, tmp_path):
    summary = make_summary(grid, levels=(0, 50), converge_all=True)
    summary["fleet_source"] = "my-fleet.csv"
    adoption.write_report(tmp_path, summary, grid)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "is the user's, from my-fleet.csv" in md and "Every level converged." in md


@pytest.mark.parametrize("field, value, said", [
    ("format", "vpcro-study", "format is 'vpcro-study'"),
    ("version", 1, "version 1 of vpcro-adoption-study is not supported"),
])
def test_a_summary_of_another_format_or_version_is_refused_in_one_line(
        grid, tmp_path, field, value, said):
    summary = {**make_summary(grid, levels=(0, 10)), field: value}
    with pytest.raises(vpcro.VpcroError) as err:
        adoption.write_report(tmp_path, summary, grid)
    assert said in str(err.value) and "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_a_summary_of_another_network_is_refused(grid, tmp_path):
    summary = make_summary(grid, levels=(0, 10))
    summary["per_level"][1]["changed_segments"][0]["segment"] = grid.n_segments
    with pytest.raises(vpcro.VpcroError, match="not a segment of the network"):
        adoption.write_report(tmp_path, summary, grid)
    assert list(tmp_path.iterdir()) == []


def test_load_summary_reads_and_checks_the_file(grid, tmp_path):
    summary = make_summary(grid, levels=(0, 10))
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(summary), encoding="utf-8")
    assert adoption.load_summary(path) == summary
    for text in ("{", "[" * 100_000):  # nested past the parser's depth: one line too
        path.write_text(text, encoding="utf-8")
        with pytest.raises(vpcro.VpcroError, match="not valid JSON"):
            adoption.load_summary(path)


def test_one_level_only_is_reported_without_comparisons(grid, tmp_path):
    summary = make_summary(grid, levels=(0,), converge_all=True)
    paths = adoption.write_report(tmp_path, summary, grid)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "one adoption level only" in md
    assert all(p.is_file() for p in paths)
    assert not re.search(r"\bnan\b", md, re.IGNORECASE)


def test_a_level_where_no_segment_changed_class_says_so(grid, tmp_path):
    summary = make_summary(grid, levels=(0, 50), converge_all=True)
    summary["per_level"][1]["changed_segments"] = []
    adoption.write_report(tmp_path, summary, grid)
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "> No segment is in another class at 50% than at 0%." in md
    assert "| segment | from node" not in md
