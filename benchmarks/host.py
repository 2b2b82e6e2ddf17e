"""What machine a benchmark ran on: written into each timing benchmark's JSON.

Numba compiles for the CPU it runs on (LLVM's host CPU name below), so two hosts of another CPU
type can give other numbers for the same seed (a wall packing, so a run), and other timings:
the machines lent to this project's sessions have differed in CPU type from day to day under
the same "AMD EPYC" model name. Compare wall times only where ``cpu`` matches.

    python benchmarks/host.py      # prints the description
"""
from __future__ import annotations

import hashlib
import json
import os
import platform

import llvmlite
import llvmlite.binding as llvm
import numba


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo ({} where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            text = f.read().split("\n\n", 1)[0]
    except OSError:
        return {}
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            out[key.strip()] = value.strip()
    return out


def describe() -> dict:
    """``cpu``: model name, family/model/stepping, LLVM's host CPU name (what numba targets), a
    digest of the CPU flags and whether AVX2 / AVX-512F are there; ``cores``; ``node``; the
    numba and llvmlite versions."""
    info = _cpuinfo()
    flags = sorted(info.get("flags", "").split())
    cpu = {"model_name": info.get("model name", platform.processor()),
           "family_model_stepping": "/".join(info.get(k, "?") for k in ("cpu family", "model", "stepping")),
           "llvm_host_cpu": llvm.get_host_cpu_name(),
           "flags_sha256_12": hashlib.sha256(" ".join(flags).encode()).hexdigest()[:12] if flags else None,
           "avx2": "avx2" in flags, "avx512f": "avx512f" in flags}
    return {"cpu": cpu, "cores": os.cpu_count(), "node": platform.node(), "numba": numba.__version__,
            "llvmlite": llvmlite.__version__}


if __name__ == "__main__":
    print(json.dumps(describe(), indent=1))
