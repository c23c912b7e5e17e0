"""Grasp trials after the paper's protocol: seeds, areas cycled, multi-object scenes, summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from demograsp.errors import InputError, NotFoundError
from sim.evaluation.harness import TrialResult, format_table, run_trials, summarize
from tests.processes import as_a_terminal_job, ctrl_c_after, still_running


def _result(target, success, attempts, reason="success"):
    return TrialResult(target, [target], 0, 0, success, reason if success else reason, attempts)


def test_summary_counts_rates_attempts_and_reasons():
    rows = summarize([_result("mug", True, 1), _result("mug", False, 3, "missed"), _result("duck", True, 2)])
    mug, duck, mean = rows
    assert (mug["successes"], mug["trials"], mug["success_rate_pct"], mug["mean_planning_attempts"]) == (
        1,
        2,
        50.0,
        2.0,
    )
    assert mug["failures"] == {"missed": 1} and duck["success_rate_pct"] == 100.0
    assert mean["object"] == "mean" and mean["success_rate_pct"] == 75.0 and mean["failures"] == {"missed": 1}
    assert "missed 1" in format_table(rows)


def test_the_paper_shaped_table_reads_reports_and_weighs_the_mean_by_trials(tmp_path):
    """benchmarks/trial_tables.py: one row per labelled report, success % / attempts per object."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "trial_tables", Path(__file__).resolve().parents[2] / "benchmarks" / "trial_tables.py"
    )
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"method": "demograsp", "summary": summarize([_result("mug", True, 1)] * 3)}))
    runs = [_result("mug", True, 2), _result("mug", False, 4, "missed"), _result("duck", True, 1)]
    b.write_text(json.dumps({"method": "baseline", "summary": summarize(runs)}))
    rows = [tables._row("ours", a), tables._row("theirs", b)]
    assert rows[1]["mean"] == {"successes": 2, "trials": 3, "mean_planning_attempts": pytest.approx(7 / 3)}
    text = tables.markdown("T", rows)
    assert "| ours | 100.0 / 1.00 | 100.0 / 1.00 |" in text  # the columns are the first report's objects
    assert "| theirs | 50.0 / 3.00 | 66.7 / 2.33 |" in text
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(SystemExit, match="not a `demograsp sim evaluate` report"):
        tables._row("x", bad)


def test_trials_cycle_areas_and_seeds_and_name_the_target_in_multi_object_scenes():
    single = run_trials(["block"], 3, seed0=5)
    assert [(r.seed, r.area) for r in single] == [(5, 0), (6, 1), (7, 2)]
    assert all(r.planning_attempts >= 1 for r in single)
    multi = run_trials(["block", "duck"], 1, others=1)
    assert [r.objects for r in multi] == [["block", "duck"], ["duck", "block"]]
    assert [r.target for r in multi] == ["block", "duck"] and all(r.area is None for r in multi)


def test_bad_trial_requests():
    with pytest.raises(InputError, match="trials per object"):
        run_trials(["block"], 0)
    with pytest.raises(InputError, match="at most 6 objects"):
        run_trials(["block", "duck"], 1, others=2)
    with pytest.raises(NotFoundError, match="teapot"):
        run_trials(["teapot"], 1)


def test_evaluate_command_prints_json_with_seeds_and_machine(tmp_path):
    report = tmp_path / "eval.json"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "sim",
            "evaluate",
            "--method",
            "oracle",
            "--objects",
            "block",
            "--trials",
            "2",
            "--json",
            "--report",
            str(report),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["summary"][0]["seeds"] == [0, 1] and data["machine"]["cpus"] >= 1
    assert json.loads(report.read_text())["trials_per_object"] == 2
    page = report.with_suffix(".html").read_text()
    assert "<table>" in page and "<svg" in page
    pictures = sorted(p.name for p in (tmp_path / "eval" / "grasps").iterdir())
    assert pictures == ["block_seed0.png", "block_seed1.png"] and 'src="grasps/block_seed0.png"' in page


def test_parallel_workers_give_the_serial_results():
    def essence(results):
        return [
            (r.target, r.seed, r.area, r.success, r.reason, r.planning_attempts, round(r.lifted_m, 6)) for r in results
        ]

    serial = run_trials(["block", "duck"], 2, seed0=3)
    parallel = run_trials(["block", "duck"], 2, seed0=3, workers=2)
    assert essence(parallel) == essence(serial)
    with pytest.raises(InputError, match="--workers 0"):
        run_trials(["block"], 1, workers=0)


def test_the_whole_path_over_zenoh_teaches_and_grasps_with_the_services(tmp_path):
    """--method demograsp --teach: record-demo and teach as subprocesses, then a library and a
    grasper service over zenoh answer each trial's frame; the JSON and the report are complete."""
    report = tmp_path / "eval.json"
    out = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "sim", "evaluate", "--method", "demograsp", "--teach"]
        + ["--objects", "mug", "--trials", "2", "--demo-frames", "80", "--json", "--report", str(report)]
        # a look the segmenter copes with (make demo's): this test is about the path, not the
        # segmenter, which fails on some drawn looks (benchmarks/teach_bench.py)
        + ["--demo-seed", "0"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["method"] == "demograsp" and data["summary"][0]["seeds"] == [0, 1]
    taught = data["teaching"]["objects"]["mug"]
    assert taught["teacher"]["version"] == 1 and taught["teacher"]["mask_source"] == "segmenter"
    assert len(data["trials"]) == 2
    for trial in data["trials"]:
        assert trial["target"] == "mug" and trial["reason"] in {
            "success",
            "unreachable",
            "in_collision",
            "missed",
            "slipped",
        }
        assert "perception" in trial["timings_s"]  # the grasper was asked over zenoh
    assert json.loads(report.read_text())["teaching"]["library"] == data["teaching"]["library"]
    assert "<table>" in report.with_suffix(".html").read_text()


_SERVICES_SCRIPT = """
import sys, time
from pathlib import Path
from library.store import Library
from sim.evaluation.processes import start_services
Library(Path(sys.argv[1])).close()
with start_services(Path(sys.argv[1]), timeout_s=120) as services:
    print("pids", *[p.pid for p in services.processes], flush=True)
    time.sleep(600)
"""


@pytest.mark.parametrize(
    "how",
    [
        "sigterm",  # kill's default, to the one process
        "ctrl-c",  # a terminal's Ctrl-C: SIGINT to the whole foreground process group
    ],
)
def test_a_process_that_started_services_stops_them_when_killed_or_interrupted(tmp_path, how):
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVICES_SCRIPT, str(tmp_path / "lib")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
        start_new_session=True,  # its own process group, as a shell gives a job
        preexec_fn=as_a_terminal_job,
    )
    try:
        line = ""
        for line in proc.stdout:
            if line.startswith("pids"):
                break
        pids = [int(p) for p in line.split()[1:]]
        assert len(pids) == 2, f"services did not start: {line!r}"
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
        alive = still_running(pids)
        assert not alive, f"processes {alive} still running after {how} to the process that started them"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("after_s", [0.5, 4.0])  # while the workers start (importing), and once they run trials
def test_ctrl_c_while_trials_run_in_worker_processes_stops_everything_without_a_traceback(tmp_path, after_s):
    code, err, group = ctrl_c_after(  # 60 trials: far more than a fast machine runs in 4 s
        [sys.executable, "-m", "demograsp.cli", "sim", "evaluate", "--objects", "mug", "--trials", "60"]
        + ["--workers", "2", "--method", "oracle", "--report", str(tmp_path / "report.json")],
        "trials (oracle)",
        after_s,
    )
    assert code == 130
    assert "interrupted" in err and "Traceback" not in err, err[-3000:]
    assert not still_running([group], group=True), "a trial worker still runs after Ctrl-C"
    assert not (tmp_path / "report.json").exists()
