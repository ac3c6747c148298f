"""Sweeps: the sweep file and its runs, the resumable results file, the engines
(a real local pool; Ray when installed, slow), the summary, and the command."""

from __future__ import annotations

import importlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from apps.cli import main
from sim.sweep import (
    EngineError,
    Job,
    LocalPool,
    RayEngine,
    ResultStore,
    load_sweep,
    open_engine,
    run_sweep,
    summarise,
    summary_figure,
    summary_table,
)
from sim.sweep.engines import Outcome
from sim.sweep.runner import build_spec
from tilenet.geometry import ConfigError

BENCH = Path(__file__).parents[1] / "bench" / "manipulation.toml"

HOP = """
[sweep]
name = "hop"
seeds = [0, 1]
[sweep.grid]
phi_meaning = ["polar", "plate_tilt"]
[[task]]
name = "cube-hop"
object = "cube"
starts = [[-130.5, 130.5], [-120.0, 140.0], [-140.0, 120.0]]
target = [130.5, 130.5]
timeout_s = 12
[task.grid]
"object.mu_static" = [0.35, 0.4]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------------- the file


def test_a_sweep_expands_to_every_combination_with_stable_keys(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, HOP))
    jobs = sweep.jobs()
    assert len(jobs) == 2 * 2 * 3 * 2  # phi × mu × starts × seeds
    assert len({j.key for j in jobs}) == len(jobs)
    assert jobs[0].name == "cube-hop/phi_meaning=polar/object.mu_static=0.35/start0/seed0"
    again = load_sweep(write(tmp_path, HOP, "again.toml")).jobs()
    assert [j.key for j in again] == [j.key for j in jobs]
    quick = sweep.jobs(max_starts=1, max_seeds=1)
    assert len(quick) == 4
    spec = build_spec(jobs[-1].params)
    assert spec.object_params is not None  # type: ignore[union-attr]
    assert spec.object_params.mu_static == 0.4  # type: ignore[union-attr]
    assert spec.phi_meaning == "plate_tilt"


def test_overrides_change_every_run_and_its_key(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, HOP))
    base = sweep.jobs()
    moved = sweep.jobs(overrides={"pose_rate_hz": 200.0})
    assert all(j.params["pose_rate_hz"] == 200.0 for j in moved)
    assert not {j.key for j in base} & {j.key for j in moved}


def test_the_bench_sweep_expands_to_the_bench_runs() -> None:
    sweep = load_sweep(BENCH)
    assert len(sweep.jobs()) == 68
    quick = sweep.jobs(max_starts=2, max_seeds=1)
    assert len(quick) == 24
    cube = [j for j in quick if j.params["task"] == "cube"]
    assert [j.params["seed"] for j in cube] == [0, 1, 0, 1]  # the start's index
    untuned = next(j for j in quick if j.params["task"] == "cube-untuned-gains")
    assert untuned.params["controller"]["centring"]["phi_max_rad"] == 0.15


def test_several_object_tasks_expand_to_fleet_runs(tmp_path: Path) -> None:
    text = """
[sweep]
name = "fleet"
[[task]]
name = "two"
array = "2x2"
objects = [
  { kind = "cube", start = [-130.5, 130.5], target = [130.5, -130.5] },
  { kind = "cube", start = [130.5, -130.5], target = [-130.5, 130.5] },
]
[task.grid]
mode = ["parallel", "sequential"]
"""
    jobs = load_sweep(write(tmp_path, text)).jobs()
    assert [j.params["fleet"]["mode"] for j in jobs] == ["parallel", "sequential"]
    assert [o["id"] for o in jobs[0].params["fleet"]["objects"]] == [1, 2]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sweep]\nname = 'x'\n", "at least one [[task]]"),
        ("[sweep]\nname = 'x'\n[[task]]\nname = 'a'\nobject = 'cube'\n", "exactly one of target"),
        (HOP.replace('"object.mu_static"', '"object.colour"'), "unknown parameter 'object.colour'"),
        (HOP.replace("[0.35, 0.4]", "[]"), "at least one value"),
        (HOP.replace("[0.35, 0.4]", "[0.2]"), "mu_kinetic <= mu_static"),
        (HOP.replace("130.5, 130.5]\ntimeout", "930.5, 130.5]\ntimeout"), "target"),
        (HOP.replace('name = "hop"', 'name = "a b"'), "name"),
        (
            HOP + "[[task]]\nname = 'cube-hop'\nobject = 'cube'\nstart = [0, 0]\ntarget = [0, 0]\n",
            "unique",
        ),
        (HOP.replace("[sweep.grid]", "[sweep.grid]\n'controller.dwell_s' = [-1]"), "dwell_s"),
        ("[sweeps]\n", "unknown table"),
        ("[[task]\n", "not valid TOML"),
    ],
)
def test_a_bad_sweep_file_says_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        load_sweep(write(tmp_path, text))
    assert message in str(exc.value)


# ---------------------------------------------------------------------- results file


def test_the_results_file_keeps_the_last_record_of_each_run_and_skips_broken_lines(
    tmp_path: Path,
) -> None:
    store = ResultStore(tmp_path / "deep" / "r.jsonl")
    store.append({"key": "a", "status": "error", "error": "boom"})
    store.append({"key": "b", "status": "ok", "result": {"x": float("nan")}})
    with open(store.path, "a") as fh:
        fh.write('{"key": "c", "status": "o')  # a sweep killed mid-line
    assert set(store.records()) == {"a", "b"}
    assert set(store.finished()) == {"b"}
    assert store.finished()["b"]["result"]["x"] is None
    store.append({"key": "a", "status": "ok", "result": {}})
    assert set(store.finished()) == {"a", "b"}


class FakeEngine:
    """Runs jobs in-process with a scripted outcome (no simulation)."""

    name = "fake"
    workers = 1

    def __init__(self, fail: set[str] = frozenset()) -> None:  # type: ignore[assignment]
        self.fail = fail
        self.ran: list[str] = []

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Outcome]]:
        for job in jobs:
            self.ran.append(job.key)
            if job.key in self.fail:
                yield job, ("error", "RuntimeError: scripted", "here")
            else:
                yield job, ("ok", {"reached": True, "time_s": 1.0, "wall_s": 0.1}, "here")

    def close(self) -> None:
        pass


def test_a_restarted_sweep_runs_only_what_did_not_finish(tmp_path: Path) -> None:
    jobs = load_sweep(write(tmp_path, HOP)).jobs()
    store = ResultStore(tmp_path / "hop.jsonl")
    first = FakeEngine(fail={jobs[3].key})
    partial = jobs[:10]
    rep = run_sweep(partial, store, first)
    assert (rep.ran, rep.skipped, rep.errors) == (10, 0, 1)
    second = FakeEngine()
    rep = run_sweep(jobs, store, second)
    assert rep.skipped == 9
    assert second.ran == [jobs[3].key] + [j.key for j in jobs[10:]]
    assert len(rep.records) == len(jobs)
    assert [r["key"] for r in rep.records] == [j.key for j in jobs]


# ---------------------------------------------------------------------- summary


def test_the_summary_groups_by_task_and_grid(tmp_path: Path) -> None:
    jobs = load_sweep(write(tmp_path, HOP)).jobs()
    records = [
        {
            "params": j.params,
            "result": {
                "reached": k % 3 != 0,
                "time_s": 2.0 + k,
                "wall_s": 1.0,
                "last_phase": "FELL_OFF",
                "legs": 1,
            },
        }
        for k, j in enumerate(jobs)
    ]
    rows = summarise(records)
    assert len(rows) == 4
    assert rows[0].grid == "phi_meaning=polar, object.mu_static=0.35"
    assert sum(r.runs for r in rows) == len(jobs)
    assert sum(r.reached for r in rows) == sum(k % 3 != 0 for k in range(len(jobs)))
    table = summary_table(rows)
    assert table.count("\n") == len(rows) + 1
    assert "FELL_OFF" in table
    png = summary_figure(rows, tmp_path / "s.png", title="hop")
    assert png is not None
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------- engines


def test_the_local_pool_runs_real_closed_loops_and_a_second_run_skips_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = write(tmp_path, HOP.replace("seeds = [0, 1]", "seeds = [0]"))
    argv = ["sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2"]
    argv += ["--max-starts", "1", "--only", "cube-hop", "--limit", "2", "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["ran"], report["skipped"], report["errors"]) == (2, 0, 0)
    assert report["engine"] == "local"
    lines = (tmp_path / "out" / "hop.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert len(records) == 2
    for rec in records:
        assert rec["status"] == "ok"
        assert rec["result"]["legs"] == 1
        assert rec["result"]["time_s"] > 1.0
    assert main(argv) == 0
    captured = capsys.readouterr()
    again = json.loads(captured.out)
    assert (again["ran"], again["skipped"]) == (0, 2)
    assert "2 of 2 runs already" in captured.err
    assert len((tmp_path / "out" / "hop.jsonl").read_text().splitlines()) == 2
    assert (tmp_path / "out" / "hop.md").exists()


def test_without_ray_the_engine_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module

    def no_ray(name: str, *a: Any) -> Any:
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *a)

    monkeypatch.setattr(importlib, "import_module", no_ray)
    with pytest.raises(EngineError, match=r"pip install 'tilenet\[ray\]'"):
        RayEngine("auto")
    # The commands' choice of engine: Ray when an address is named, else the local pool.
    with pytest.raises(EngineError, match=r"pip install 'tilenet\[ray\]'"):
        open_engine("auto", 2)
    local = open_engine(None, 3)
    assert isinstance(local, LocalPool)
    assert local.workers == 3


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--only", "nope"], "no task 'nope'"),
        (["--workers", "0"], "--workers: must be a whole number in [1, "),
        (["--limit", "x"], "--limit: must be a whole number in [1, "),
    ],
)
def test_sweep_usage_errors_are_one_line_exit_2(
    tmp_path: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = write(tmp_path, HOP)
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(sweep), "--out", str(tmp_path), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_a_bad_sweep_file_through_the_command_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = write(tmp_path, HOP.replace('"object.mu_static"', '"object.colour"'))
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(bad), "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown parameter 'object.colour'" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_local_ray_cluster_gives_the_local_pools_outcomes(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    jobs = load_sweep(write(tmp_path, HOP)).jobs(max_starts=1, max_seeds=1)[:2]
    local = run_sweep(jobs, ResultStore(tmp_path / "local.jsonl"), LocalPool(2))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        engine = RayEngine("auto", 2)
        remote = run_sweep(jobs, ResultStore(tmp_path / "ray.jsonl"), engine)
    finally:
        ray.shutdown()
    for a, b in zip(local.records, remote.records, strict=True):
        ra, rb = dict(a["result"]), dict(b["result"])
        ra.pop("wall_s")
        rb.pop("wall_s")
        assert ra == rb
        assert b["engine"] == "ray"
