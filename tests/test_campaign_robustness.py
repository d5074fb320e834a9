"""A stress campaign under hostile conditions: SIGTERM and SIGKILL leave no worker behind,
bad --json paths and bad .jsonl lines are refused with typed errors before anything
runs, a worker-killing task is blamed (not the task beside it), seeds stay uint32, two
campaigns cannot share a file, and ``--replay`` prints its JSON alone on stdout."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

import vfix
from vfix.cli import main
from vfix.errors import InvalidInputError, WorkerLostError
from vfix.stress import campaign
from vfix.stress.campaign import episode_seed, replay, run_campaign
from vfix.task_pool import TaskPool

SRC = Path(vfix.__file__).resolve().parents[1]  # the vfix under test, in the subprocess too
TINY = dict(controllers=("qp",), duration_s=0.1, workers=1, progress=False)
CONFIG = {"seed": 11, "controllers": ["qp"], "duration_s": 0.1}


def crash_or_wait(task: str) -> str:
    """``"crash"`` kills its own worker every time (a native crash); the other task is
    innocent, and slow enough to be in flight with it."""
    if task == "crash":
        time.sleep(0.3)
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(1.5)
    return task


def _campaign_process(json_path: Path, stderr) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    command = [
        sys.executable, "-m", "vfix", "stress", "--episodes", "6", "--seed", "11",
        "--controllers", "qp", "--duration", "1.5", "--workers", "2", "--json", str(json_path),
    ]  # fmt: skip
    # Files, not pipes: an orphaned worker holds a pipe open, and reading it never ends.
    return subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=stderr)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_campaign_leaves_no_worker_behind(sig, tmp_path) -> None:
    jsonl = tmp_path / "s.json.jsonl"
    err_file = tmp_path / "stderr"
    proc = _campaign_process(tmp_path / "s.json", err_file.open("wb"))
    kids: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 240
        while not (jsonl.exists() and jsonl.read_text().count("\n") >= 1):
            assert proc.poll() is None and time.monotonic() < deadline, err_file.read_text()
            time.sleep(0.2)
        kids = psutil.Process(proc.pid).children(recursive=True)
        assert len(kids) >= 2  # the workers (and the resource tracker)
        proc.send_signal(sig)
        proc.wait(timeout=60)
        err = err_file.read_bytes()
        _, alive = psutil.wait_procs(kids, timeout=15)
        assert alive == [], f"workers outlived their parent: {alive}"
        if sig == signal.SIGTERM:
            assert proc.returncode == 143
            assert b"stopped by SIGTERM" in err and b"run the same command again" in err
    finally:
        proc.kill()
        for kid in kids:
            if kid.is_running():
                kid.kill()


@pytest.mark.parametrize("text", [".", "/", "", "a_folder", "a_folder/", "new/"])
def test_a_json_path_that_is_no_file_is_a_usage_error_before_anything_runs(
    text, tmp_path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_folder").mkdir()
    args = ["stress", "--episodes", "1", "--controllers", "qp", "--duration", "0.1"]
    with pytest.raises(SystemExit) as info:
        main([*args, "--workers", "1", "--json", text])
    assert info.value.code == 2
    assert "argument --json" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_folder"]


def test_run_campaign_refuses_a_folder_as_summary_and_cleans_its_temp_file(tmp_path) -> None:
    folder = tmp_path / "isdir.json"
    folder.mkdir()
    with pytest.raises(InvalidInputError, match="folder"):
        run_campaign(2, 1, folder, **TINY)
    assert not (tmp_path / "isdir.json.jsonl").exists()  # refused before any episode
    (folder / "x").write_text("")  # a folder os.replace cannot overwrite
    with pytest.raises(InvalidInputError, match="cannot write"):
        campaign._write_atomic(folder, "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["isdir.json"]


@pytest.mark.parametrize(
    "line",
    [
        "[]",
        "null",
        "3",
        json.dumps({"campaign": CONFIG}),
        json.dumps({"campaign": CONFIG, "index": 1}),
        json.dumps({"campaign": CONFIG, "index": "1", "results": {}}),
        json.dumps({"campaign": CONFIG, "index": 1, "results": []}),
    ],
)
def test_a_jsonl_line_that_is_no_record_is_a_typed_error(line, tmp_path) -> None:
    (tmp_path / "s.json.jsonl").write_text(line + "\n")
    with pytest.raises(InvalidInputError, match=r"s\.json\.jsonl:1: not an episode record"):
        run_campaign(2, 11, tmp_path / "s.json", **TINY)


def test_a_torn_tail_is_cut_in_a_new_file_so_a_kill_meanwhile_loses_nothing(
    tmp_path, monkeypatch
) -> None:
    jsonl = tmp_path / "s.json.jsonl"
    whole = json.dumps({"campaign": CONFIG, "index": 0, "results": {}}) + "\n"
    jsonl.write_text(whole + '{"campaign": {"se')

    def killed_halfway(self: Path, data, *args, **kwargs) -> None:
        with open(self, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_bytes", killed_halfway)
    monkeypatch.setattr(Path, "write_text", killed_halfway)
    with pytest.raises(KeyboardInterrupt):
        campaign._read_jsonl(jsonl, CONFIG)
    assert jsonl.read_text().startswith(whole)  # the finished record is still whole
    assert [p.name for p in tmp_path.iterdir()] == ["s.json.jsonl"]  # no temp file left
    monkeypatch.undo()
    assert list(campaign._read_jsonl(jsonl, CONFIG)) == [0]
    assert jsonl.read_text() == whole


def test_the_task_that_kills_its_worker_is_blamed_and_the_one_beside_it_finishes() -> None:
    pool = TaskPool(2, max_retries=2)
    results = []
    with pytest.raises(WorkerLostError, match="task 1: its worker died 3 times"):
        for result in pool.imap_unordered(crash_or_wait, ["innocent", "crash"]):
            results.append(result)
    assert results == [(0, "innocent")]
    assert pool.retried.count(1) >= 2


def test_seeds_are_uint32_and_the_episode_seeds_did_not_change(tmp_path, capsys) -> None:
    # the committed campaigns (comparisons/results/stress*/) are reproduced from these
    assert [episode_seed(0, i) for i in (0, 1, 999)] == [2968811710, 3964924996, 3570605061]
    assert episode_seed(11, 3) == 520846937 and episode_seed(2**32 - 1, 5) == 2732042765
    with pytest.raises(InvalidInputError, match="2\\*\\*32"):
        run_campaign(1, 2**32, tmp_path / "s.json", **TINY)
    with pytest.raises(InvalidInputError, match="2\\*\\*32"):
        replay(2**63, "qp", tmp_path / "replay")
    assert list(tmp_path.iterdir()) == []
    for option in ("--seed", "--replay"):
        with pytest.raises(SystemExit) as info:
            main(["stress", option, str(2**32), "--json", str(tmp_path / "s.json")])
        assert info.value.code == 2
        assert f"argument {option}: must be below 2**32" in capsys.readouterr().err


def test_a_second_campaign_on_the_same_file_is_refused(tmp_path) -> None:
    jsonl = tmp_path / "s.json.jsonl"
    with jsonl.open("a") as held:  # as a running campaign holds it
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(InvalidInputError, match=r"s\.json\.jsonl is in use by another"):
            run_campaign(1, 11, tmp_path / "s.json", **TINY)
    assert jsonl.read_text() == "" and not (tmp_path / "s.json").exists()
    summary = run_campaign(1, 11, tmp_path / "s.json", **TINY)  # released: it runs
    assert summary["timing"]["episodes_this_run"] == 1


def test_replay_prints_only_its_json_on_stdout(tmp_path, capsys) -> None:
    out = tmp_path / "replay"
    assert main(["stress", "--replay", "5", "--duration", "0.2", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "vfix run" not in json.dumps(json.loads(captured.out))
    assert f"wrote {out}" in captured.err
