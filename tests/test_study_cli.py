"""``vpcro study`` as a user meets it: a folder of another study or with the user's own files is
not replaced without --force, the pairs dataset is a choice, links are followed, the work says
it goes on when no one watches a terminal, and the library reproduces the command."""

from __future__ import annotations

import copy
import json
import os

import numpy as np
import pytest

from clirun import one_line_error
from clirun import run_cli as invoke

import vpcro
from vpcro.study import make_cases, pick_origins
from vpcro.study import output as study_output
from vpcro.study.output import StudyCallbacks, StudyOptions, run_and_write_study

GRID = ["example-grid", "--vehicles", "CV,BEV100", "--socs", "0.9", "--no-figures"]


def summary(folder) -> dict:
    return json.loads((folder / "summary.json").read_text())


def test_a_study_of_other_inputs_is_replaced_only_with_force(capsys, tmp_path):
    out = tmp_path / "study"
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    assert code == 0, err
    before = (out / "summary.json").read_bytes()
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "5", "--out", out)
    line = one_line_error(code, err, "holds a study of other inputs")
    assert "4 origins" in line and "5 origins" in line and "--force" in line
    assert (out / "summary.json").read_bytes() == before
    # The same study again replaces its folder without a word.
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    assert code == 0, err
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "5", "--out", out, "--force")
    assert code == 0, err
    assert summary(out)["origins"] == 5


def test_a_file_the_user_added_in_a_study_folder_is_never_deleted_without_force(capsys,
                                                                               tmp_path):
    out = tmp_path / "study"
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    assert code == 0, err
    mine = out / "routes" / "notes.txt"
    mine.write_text("my notes")
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    one_line_error(code, err, "holds routes/notes.txt, which vpcro did not write")
    assert mine.read_text() == "my notes"
    mine.unlink()
    (out / "mine").mkdir()  # an empty folder is someone's too
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    one_line_error(code, err, "holds mine/, which vpcro did not write")
    mine.write_text("my notes")
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out, "--force")
    assert code == 0, err
    assert not mine.exists() and (out / "summary.json").is_file()
    # Nothing of the user's left: the same study again replaces its folder without a word.
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", out)
    assert code == 0, err


def test_an_out_link_to_a_folder_is_followed_on_every_run(capsys, tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    for run in range(2):
        code, out, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", link)
        assert code == 0, (run, err)
        assert link.is_symlink() and os.readlink(link) == str(target), run
        assert (target / "summary.json").is_file(), run
        assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"], run


def test_resume_and_restart_together_are_refused(capsys, tmp_path):
    code, _, err = invoke(capsys, "study", *GRID, "--out", tmp_path / "s", "--resume",
                          "--restart")
    one_line_error(code, err, "give --resume or --restart, not both")
    assert not (tmp_path / "s").exists()


def test_a_soc_vehicle_without_a_battery_is_named_as_such(capsys, tmp_path):
    code, _, err = invoke(capsys, "study", "helsinki", "--soc-vehicles", "CV", "--out",
                          tmp_path / "s")
    line = one_line_error(code, err, "--soc-vehicles names CV")
    assert "no battery" in line and "too close" not in line


# ---------------------------------------------------------------------------------------------
# The pairs dataset: all, a sample of origins, or none
# ---------------------------------------------------------------------------------------------

def read_cases(folder):
    import pyarrow.dataset as ds
    return ds.dataset(folder / "cases", partitioning="hive").to_table().to_pydict()


def test_the_dataset_is_every_pair_a_seeded_sample_of_origins_or_none(capsys, tmp_path,
                                                                      monkeypatch):
    monkeypatch.setattr(study_output, "DATASET_SAMPLE_ORIGINS", 3)
    runs = {}
    for which in ("all", "sample", "none"):
        out = tmp_path / which
        code, text, err = invoke(capsys, "study", *GRID, "--origins", "10", "--seed", "4",
                                 "--dataset", which, "--out", out)
        assert code == 0, err
        runs[which] = (out, text)
    full, sample = summary(runs["all"][0]), summary(runs["sample"][0])
    # The numbers are the whole study's whatever the dataset holds.
    assert {k: v for k, v in full.items() if k != "dataset"} == \
        {k: v for k, v in sample.items() if k != "dataset"}
    assert full["dataset"]["pairs"] == "all"
    kept = sample["dataset"]["origins"]
    assert sample["dataset"]["pairs"] == "sample" and len(kept) == 3
    every, some = read_cases(runs["all"][0]), read_cases(runs["sample"][0])
    assert set(some["origin"]) == set(kept) and set(kept) < set(every["origin"])
    rows = lambda t: sorted(zip(*(t[k] for k in sorted(t))))  # noqa: E731
    picked = {k: [v for v, o in zip(every[k], every["origin"]) if o in kept] for k in every}
    assert rows(some) == rows(picked)  # the sample's pairs are the study's very rows
    # The sample is seeded: the same command draws the same origins.
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "10", "--seed", "4",
                          "--dataset", "sample", "--out", tmp_path / "again")
    assert code == 0, err
    assert summary(tmp_path / "again")["dataset"]["origins"] == kept
    none = runs["none"][0]
    assert summary(none)["dataset"]["pairs"] == "none"
    assert not (none / "routes").exists() and not (none / "cases").exists()
    # The printed text says how big the dataset is, and how to write less.
    assert "MB of Parquet, every pair" in runs["all"][1]
    assert "--dataset none" in runs["all"][1] and "--dataset sample" in runs["all"][1]
    assert "seeded sample of 3 origins" in runs["sample"][1]
    assert "not written (--dataset none)" in runs["none"][1]


def test_a_sampled_dataset_resumes_to_the_folder_an_uninterrupted_run_writes(tmp_path,
                                                                              monkeypatch):
    monkeypatch.setattr(study_output, "DATASET_SAMPLE_ORIGINS", 5)
    net = vpcro.load_network("example-grid")
    lib = vpcro.load_vehicles()
    cases = make_cases([lib["CV"], lib["BEV100"]], [0.9])
    options = StudyOptions(origins=pick_origins(net, 40, 1), seed=1, figures=False,
                           dataset="sample", pairs_per_chunk=200)  # 13 chunks of 3 origins

    def stop(done, total):
        if done == 6:
            raise KeyboardInterrupt

    whole = run_and_write_study(net, cases, tmp_path / "whole", options)
    with pytest.raises(KeyboardInterrupt):
        run_and_write_study(net, cases, tmp_path / "resumed", options,
                            callbacks=StudyCallbacks(routing=stop))
    resumed = run_and_write_study(net, cases, tmp_path / "resumed", options)
    assert resumed.result.chunks_resumed == 6, resumed.result.chunks_redone
    assert len(whole.dataset_origins) == 5 and whole.dataset_bytes > 0

    def files(folder):
        return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
                if p.is_file() and p.name != ".vpcro-output"}
    assert files(tmp_path / "whole") == files(tmp_path / "resumed")
    assert len([p for p in files(tmp_path / "whole") if p.startswith("routes/")]) <= 5


# ---------------------------------------------------------------------------------------------
# Long work says it goes on; the library is the command
# ---------------------------------------------------------------------------------------------

def test_off_a_terminal_the_study_logs_its_progress(capsys, tmp_path):
    code, _, err = invoke(capsys, "study", *GRID, "--origins", "4", "--out", tmp_path / "s")
    assert code == 0, err
    lines = err.strip().splitlines()
    assert lines[0].startswith("vpcro study: routing 4 origins x 2 cases: 0/1 chunks (0%)")
    assert any(x.startswith("vpcro study: routing 4 origins x 2 cases: 1/1 chunks (100%)")
               for x in lines), lines


def test_the_log_says_each_tenth_of_a_long_step_once(capsys, monkeypatch):
    from vpcro.cli import study as study_cli

    log = study_cli._LogLines(every=3600)
    for done in range(201):
        log.step("routing", done, 200, "chunks")
    lines = capsys.readouterr().err.strip().splitlines()
    assert [x.split(": ")[2].split(",")[0] for x in lines] == [
        f"{20 * k}/200 chunks ({10 * k}%)" for k in range(11)]


PERIODS = [{"name": "am-peak", "begin": "07:30", "end": "09:30"},
           {"name": "pm-peak", "begin": "16:30", "end": "18:30"}]


def period_document() -> dict:
    """The example grid with two traffic periods: every segment heavy in the morning, low in
    the evening."""
    path = vpcro.formats.geojson.shipped_network_path("example-grid")
    doc = json.loads(path.read_text())
    doc["metadata"]["traffic_periods"] = copy.deepcopy(PERIODS)
    for feature in doc["features"]:
        if feature["geometry"]["type"] == "LineString":
            feature["properties"]["traffic"] = "heavy"  # the first period's, by default
            feature["properties"]["traffic_by_period"] = {"am-peak": "heavy",
                                                          "pm-peak": "low"}
    return doc


def test_the_library_reproduces_the_command_with_its_compared_periods(capsys, tmp_path):
    from vpcro.formats.geojson import load_network_document
    from vpcro.study.periods import compared_periods

    path = tmp_path / "periods.geojson"
    path.write_text(json.dumps(period_document()))
    code, _, err = invoke(capsys, "study", path, "--vehicles", "CV,BEV100", "--socs", "0.9",
                          "--no-figures", "--origins", "12", "--compare-origins", "5",
                          "--workers", "1", "--out", tmp_path / "cli")
    assert code == 0, err
    doc, net = load_network_document(path)
    lib = vpcro.load_vehicles()
    cases = make_cases([lib["CV"], lib["BEV100"]], [0.9])
    chosen = pick_origins(net, 12, 0)
    periods = compared_periods(doc, net, chosen, count=5, seed=0)
    assert list(periods) == ["pm-peak"] and len(periods["pm-peak"][1]) == 5
    assert not np.array_equal(periods["pm-peak"][0].traffic, net.traffic)
    run_and_write_study(net, cases, tmp_path / "lib", StudyOptions(
        origins=chosen, seed=0, figures=False, periods=periods))
    got = summary(tmp_path / "cli")
    assert "pm-peak" in got["other_periods"]
    assert got == summary(tmp_path / "lib")


def test_the_report_shows_an_adoption_study_of_its_network(capsys, tmp_path):
    from test_adoption_report import make_summary

    from vpcro._io import file_sha256

    grid = vpcro.load_network("example-grid")
    folder = tmp_path / "adoption"
    folder.mkdir()
    args = ["study", *GRID[:-1], "--origins", "4", "--adoption", folder]
    code, _, err = invoke(capsys, *args, "--out", tmp_path / "a")
    one_line_error(code, err, "no summary.json in it")
    doc = make_summary(grid)
    (folder / "summary.json").write_text(json.dumps(doc))
    code, _, err = invoke(capsys, *args, "--out", tmp_path / "b")
    one_line_error(code, err, "the adoption study is of another network")
    assert not (tmp_path / "b").exists()
    doc["network"]["sha256"] = file_sha256(grid.source)
    (folder / "summary.json").write_text(json.dumps(doc))
    code, _, err = invoke(capsys, *args, "--out", tmp_path / "c")
    assert code == 0, err
    md = (tmp_path / "c" / "report.md").read_text()
    section = md[md.index("### Many drivers at once"):]
    assert "| level | adopters | adopters' saving" in section
    assert "vpcro study adoption --out DIR" not in section
