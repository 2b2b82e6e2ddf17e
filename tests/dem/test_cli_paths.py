"""``drumopt dem run|scene|demo`` as a user types them (subprocess): a bad ``--out`` and
``--set preset=/seed=`` are named errors before any simulation (issue 17 item 2)."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest


def drumopt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("cmd", [["dem", "run"], ["dem", "scene"], ["dem", "demo"]])
def test_out_existing_file_fails_before_any_work(tmp_path: Path, cmd: list[str]) -> None:
    (tmp_path / "taken").write_text("user's file")
    t0 = time.perf_counter()
    r = drumopt(*cmd, "--out", "taken", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "--out taken: exists and is not a directory" in r.stderr and "Traceback" not in r.stderr
    assert time.perf_counter() - t0 < 30  # no simulation ran (a smoke run takes ~1 min)
    assert (tmp_path / "taken").read_text() == "user's file"


def test_out_below_a_file_fails(tmp_path: Path) -> None:
    (tmp_path / "taken").write_text("x")
    r = drumopt("dem", "run", "--out", "taken/run", cwd=tmp_path)
    assert r.returncode == 2 and "taken is not a directory" in r.stderr


@pytest.mark.parametrize("item, hint", [("preset=paper", "use --preset"), ("seed=5", "use --seed")])
def test_set_preset_or_seed_is_refused(tmp_path: Path, item: str, hint: str) -> None:
    for cmd in (["dem", "run"], ["dem", "scene"]):
        r = drumopt(*cmd, "--set", item, "--out", "o", cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        assert f"--set {item.split('=')[0]}=" in r.stderr and hint in r.stderr
    assert not (tmp_path / "o").exists()
