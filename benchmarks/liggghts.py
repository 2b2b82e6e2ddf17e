"""LIGGGHTS peer for the settling-bed throughput benchmark (case files in benchmarks/settle/).

The case (see benchmarks/settle/README.md): 18,252 spheres of 30 mm settle for ``nsettle``
steps into a box of planar walls; the timed part is the following ``nsteps`` steps of the
settled bed (the second "Loop time" line). LIGGGHTS 3.8 from Debian (``apt-get install
liggghts``) installs the binary as ``liggghts``.

Usage as a script::

    python benchmarks/liggghts.py --np 2 [--dump]

Functions: :func:`liggghts_available`, :func:`run_liggghts_settle`,
:func:`run_liggghts_settle_bed` (also dumps the settled bed), :func:`read_lammps_dump`,
:func:`load_reference_bed` (stored bed, no LIGGGHTS needed), :func:`bed_contact_stats`. The parameter ``np`` (MPI process count) follows the brief, so
numpy is imported as ``numpy`` here.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy

CASE_DIR = Path(__file__).resolve().parent / "settle"
BINARY_NAMES = ("liggghts", "lmp_auto", "lmp_liggghts", "liggghts_mpi", "lmp")
ENV_BINARY = "DRUMOPT_LIGGGHTS"  # optional override: path or name of the binary

__all__ = [
    "CASE_DIR",
    "liggghts_binary",
    "liggghts_available",
    "run_liggghts_settle",
    "run_liggghts_settle_bed",
    "parse_liggghts_output",
    "read_lammps_dump",
    "load_reference_bed",
    "bed_contact_stats",
]


def liggghts_binary() -> str | None:
    """Full path of the LIGGGHTS executable ($DRUMOPT_LIGGGHTS, then known names), or None."""
    override = os.environ.get(ENV_BINARY)
    for name in ((override,) if override else ()) + BINARY_NAMES:
        found = shutil.which(name)
        if found:
            if name == "lmp" and not _is_liggghts(found):
                continue  # plain LAMMPS has no granular 'gran model hertz' syntax
            return found
    return None


def _is_liggghts(binary: str) -> bool:
    try:
        out = subprocess.run(
            [binary, "-h"], capture_output=True, text=True, timeout=20, stdin=subprocess.DEVNULL
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return "LIGGGHTS" in (out.stdout + out.stderr)


def liggghts_available() -> bool:
    """True when a LIGGGHTS binary and the settle case files are present."""
    return liggghts_binary() is not None and (CASE_DIR / "settle.data").is_file()


@functools.lru_cache(maxsize=1)
def _mpirun() -> tuple[str, bool] | None:
    """(mpirun path, is Open MPI) or None."""
    exe = shutil.which("mpirun") or shutil.which("mpiexec")
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=20)
        openmpi = "open mpi" in (out.stdout + out.stderr).lower() or "open-mpi" in (
            out.stdout + out.stderr
        ).lower()
    except (OSError, subprocess.TimeoutExpired):
        openmpi = False
    return exe, openmpi


def _command(np: int, script: str, nsettle: int, nsteps: int) -> list[str]:
    binary = liggghts_binary()
    if binary is None:
        raise RuntimeError(
            f"LIGGGHTS not found (tried ${ENV_BINARY}, {', '.join(BINARY_NAMES)}); "
            "install it with 'apt-get install -y liggghts'"
        )
    args = [binary, "-in", script, "-var", "nsettle", str(nsettle), "-var", "nsteps",
            str(nsteps), "-log", "none", "-echo", "none"]
    mpi = _mpirun()
    if mpi is None:
        if np != 1:
            raise RuntimeError(f"mpirun not found; cannot run LIGGGHTS on {np} processes")
        return args
    exe, openmpi = mpi
    cmd = [exe]
    if openmpi:
        cmd.append("--allow-run-as-root")
        if np > (os.cpu_count() or 1):
            cmd.append("--oversubscribe")
    return cmd + ["-np", str(np)] + args


_LOOP_RE = re.compile(
    r"Loop time of\s+([0-9.eE+-]+)\s+on\s+(\d+)\s+procs\s+for\s+(\d+)\s+steps\s+with\s+(\d+)\s+atoms"
)


def parse_liggghts_output(text: str) -> dict:
    """Parse LIGGGHTS screen output of settle.in.

    Returns ``loop_time_s`` / ``steps`` / ``n_procs`` / ``n_particles`` from the second
    "Loop time" line (the timed run), ``settle_loop_time_s`` from the first, and
    ``n_contacts`` / ``kinetic_energy`` (J) from the last thermo row of a table with a
    contact column, plus ``ke_after_settle`` (J) and ``thermo`` (all rows).
    """
    loops = _LOOP_RE.findall(text)
    if len(loops) < 2:
        raise ValueError(
            f"LIGGGHTS output has {len(loops)} 'Loop time' line(s), expected >= 2; "
            f"tail:\n{text[-2000:]}"
        )
    rows: list[dict] = []
    header: list[str] | None = None
    for line in text.splitlines():
        tok = line.split()
        if tok and tok[0] == "Step":
            header = tok
            continue
        if header and len(tok) == len(header):
            try:
                vals = [float(x) for x in tok]
            except ValueError:
                header = None
                continue
            rows.append(dict(zip(header, vals)))
        elif header and tok:
            header = None
    with_contacts = [r for r in rows if any(k.startswith("v_ncontact") or k == "ncontact" for k in r)]
    if not with_contacts:
        raise ValueError(f"LIGGGHTS output has no thermo row with a contact count; tail:\n{text[-2000:]}")
    last = with_contacts[-1]
    ckey = next(k for k in last if k.startswith("v_ncontact") or k == "ncontact")
    ke_key = "KinEng" if "KinEng" in last else next(k for k in last if k.lower().startswith("kin"))
    t_settle, _, _, _ = loops[0]
    t_loop, nprocs, steps, natoms = loops[1]
    n_settle_steps = int(loops[0][2])
    ke_settle = next((r[ke_key] for r in rows if int(r["Step"]) == n_settle_steps and ke_key in r), None)
    out = {
        "loop_time_s": float(t_loop),
        "steps": int(steps),
        "n_particles": int(natoms),
        "particle_steps_per_s": int(natoms) * int(steps) / float(t_loop),
        "n_contacts": int(round(last[ckey])),
        "kinetic_energy": float(last[ke_key]),
        "n_procs": int(nprocs),
        "settle_loop_time_s": float(t_settle),
        "settle_steps": n_settle_steps,
        "ke_after_settle": ke_settle,
        "thermo": rows,
    }
    return out


def _run(np: int, script: str, nsettle: int, nsteps: int, workdir: str | os.PathLike | None,
         timeout_s: float | None) -> tuple[dict, Path]:
    if int(np) != np or np < 1:
        raise ValueError(f"np must be a positive integer, got {np!r}")
    for f in ("settle.data", script):
        if not (CASE_DIR / f).is_file():
            raise FileNotFoundError(f"LIGGGHTS case file missing: {CASE_DIR / f}")
    wd = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="liggghts_settle_"))
    wd.mkdir(parents=True, exist_ok=True)
    for f in ("settle.data", script):
        shutil.copyfile(CASE_DIR / f, wd / f)
    cmd = _command(int(np), script, int(nsettle), int(nsteps))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=wd, capture_output=True, text=True, timeout=timeout_s,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"LIGGGHTS timed out after {timeout_s} s in {wd}: {' '.join(cmd)}") from exc
    wall = time.perf_counter() - t0
    text = proc.stdout + "\n" + proc.stderr
    (wd / "liggghts_screen.txt").write_text(text)
    if proc.returncode != 0:
        raise RuntimeError(
            f"LIGGGHTS failed (exit {proc.returncode}) in {wd}: {' '.join(cmd)}\n{text[-3000:]}"
        )
    res = parse_liggghts_output(text)
    res.update(wall_time_s=wall, command=" ".join(cmd), workdir=str(wd))
    return res, wd


def run_liggghts_settle(
    np: int,
    nsettle: int = 12000,
    nsteps: int = 4000,
    workdir: str | os.PathLike | None = None,
    *,
    timeout_s: float | None = 3600.0,
    keep_thermo: bool = False,
) -> dict:
    """Run benchmarks/settle/settle.in on ``np`` MPI processes and return its figures.

    Returns ``{"loop_time_s", "steps", "n_particles", "particle_steps_per_s",
    "n_contacts", "kinetic_energy" (J), "n_procs"}`` plus ``settle_loop_time_s``,
    ``settle_steps``, ``ke_after_settle``, ``wall_time_s``, ``command``, ``workdir``,
    ``load_average`` (1-min load before the run), and ``thermo`` if ``keep_thermo``.
    ``workdir`` (default: a fresh temporary directory) receives the case files and
    ``liggghts_screen.txt``.
    """
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    res, _ = _run(np, "settle.in", nsettle, nsteps, workdir, timeout_s)
    res["load_average"] = load
    if not keep_thermo:
        res.pop("thermo")
    return res


def run_liggghts_settle_bed(
    np: int,
    nsettle: int = 12000,
    nsteps: int = 4000,
    workdir: str | os.PathLike | None = None,
    *,
    timeout_s: float | None = 3600.0,
) -> tuple[dict, numpy.ndarray, numpy.ndarray]:
    """Run settle_dump.in (same case + a final dump) and return (figures, positions, radii).

    ``figures`` is :func:`run_liggghts_settle`'s dict plus ``"bed"`` =
    :func:`bed_contact_stats` of the settled bed. Positions (n, 3) m and radii (n,) m are
    sorted by atom id. Timings include the dump's negligible cost (it is written in the
    final ``run 0``).
    """
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    res, wd = _run(np, "settle_dump.in", nsettle, nsteps, workdir, timeout_s)
    res.pop("thermo")
    res["load_average"] = load
    dump = read_lammps_dump(wd / "settle_final.dump")
    order = numpy.argsort(dump["id"])
    pos = numpy.ascontiguousarray(numpy.stack([dump["x"], dump["y"], dump["z"]], 1)[order])
    rad = numpy.ascontiguousarray(dump["radius"][order])
    res["bed"] = bed_contact_stats(pos, rad)
    return res, pos, rad


def load_reference_bed() -> tuple[numpy.ndarray, numpy.ndarray]:
    """Stored LIGGGHTS settled bed (2 processes): positions (n, 3) m and radii (n,) m, by atom id."""
    f = CASE_DIR / "liggghts_bed_np2.npz"
    with numpy.load(f) as z:
        return numpy.ascontiguousarray(z["positions"]), numpy.ascontiguousarray(z["radii"])


def read_lammps_dump(path: str | os.PathLike) -> dict[str, numpy.ndarray]:
    """Read the last snapshot of a LAMMPS/LIGGGHTS text ``dump custom`` file.

    Returns ``{column name: (n,) array}`` (``id``/``type`` as int64, others float64) and
    ``"timestep"`` as a 0-d int array.
    """
    path = Path(path)
    lines = path.read_text().splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")]
    if not starts:
        raise ValueError(f"{path}: not a LAMMPS dump (no 'ITEM: TIMESTEP')")
    s = starts[-1]
    try:
        step = int(lines[s + 1])
        n = int(lines[s + 3])
        h = next(i for i in range(s, len(lines)) if lines[i].startswith("ITEM: ATOMS"))
    except (IndexError, ValueError, StopIteration):
        raise ValueError(f"{path}: malformed dump header at line {s + 1}") from None
    cols = lines[h].split()[2:]
    body = lines[h + 1 : h + 1 + n]
    if len(body) != n:
        raise ValueError(f"{path}: truncated dump: expected {n} atom rows, found {len(body)}")
    data = numpy.loadtxt(body, dtype=numpy.float64, ndmin=2)
    if data.shape[1] != len(cols):
        raise ValueError(f"{path}: dump rows have {data.shape[1]} columns, header names {len(cols)}")
    out: dict[str, numpy.ndarray] = {"timestep": numpy.array(step)}
    for j, c in enumerate(cols):
        col = data[:, j]
        out[c] = col.astype(numpy.int64) if c in ("id", "type", "mol") else col.copy()
    return out


def bed_contact_stats(
    positions: numpy.ndarray,
    radii: numpy.ndarray,
    *,
    floor_z: float | None = 0.0,
    box: tuple[float, float, float, float] | None = (0.0, 1.28, 0.0, 1.28),
) -> dict:
    """Contact statistics of a sphere packing (particle–particle via scipy cKDTree).

    Returns ``n_contacts`` (overlapping pairs), ``mean_overlap_m``, ``max_overlap_m``,
    ``mean_overlap_rel`` (mean of overlap / R*, R* = r1 r2/(r1+r2)),
    ``coordination`` (2 n_contacts / n), ``n_floor_contacts`` / ``mean_floor_overlap_m``
    (spheres with z < r above ``floor_z``), ``n_side_wall_contacts`` for the planar box
    ``(xlo, xhi, ylo, yhi)``, ``bed_top_m`` (max z + r), ``mean_z_m``.
    """
    from scipy.spatial import cKDTree

    p = numpy.asarray(positions, dtype=numpy.float64)
    r = numpy.asarray(radii, dtype=numpy.float64)
    if p.ndim != 2 or p.shape[1] != 3 or r.shape != (p.shape[0],):
        raise ValueError(f"bed_contact_stats: need positions (n, 3) and radii (n,), got {p.shape}, {r.shape}")
    pairs = cKDTree(p).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs):
        d = numpy.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
        r1, r2 = r[pairs[:, 0]], r[pairs[:, 1]]
        ov = r1 + r2 - d
        hit = ov > 0
        ov, rstar = ov[hit], (r1 * r2 / (r1 + r2))[hit]
    else:
        ov = rstar = numpy.zeros(0)
    out = {
        "n_particles": int(p.shape[0]),
        "n_contacts": int(ov.size),
        "mean_overlap_m": float(ov.mean()) if ov.size else 0.0,
        "max_overlap_m": float(ov.max()) if ov.size else 0.0,
        "mean_overlap_rel": float((ov / rstar).mean()) if ov.size else 0.0,
        "coordination": 2.0 * ov.size / max(p.shape[0], 1),
        "bed_top_m": float((p[:, 2] + r).max()),
        "mean_z_m": float(p[:, 2].mean()),
    }
    if floor_z is not None:
        fo = r - (p[:, 2] - floor_z)
        fo = fo[fo > 0]
        out["n_floor_contacts"] = int(fo.size)
        out["mean_floor_overlap_m"] = float(fo.mean()) if fo.size else 0.0
    if box is not None:
        xlo, xhi, ylo, yhi = box
        side = ((p[:, 0] - xlo < r) | (xhi - p[:, 0] < r) | (p[:, 1] - ylo < r) | (yhi - p[:, 1] < r))
        out["n_side_wall_contacts"] = int(side.sum())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--np", type=int, default=2, help="MPI processes")
    ap.add_argument("--nsettle", type=int, default=12000)
    ap.add_argument("--nsteps", type=int, default=4000)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--dump", action="store_true", help="also dump and analyse the settled bed")
    a = ap.parse_args(argv)
    if not liggghts_available():
        print("LIGGGHTS not available (apt-get install -y liggghts)", file=sys.stderr)
        return 2
    if a.dump:
        res, _, _ = run_liggghts_settle_bed(a.np, a.nsettle, a.nsteps, a.workdir)
    else:
        res = run_liggghts_settle(a.np, a.nsettle, a.nsteps, a.workdir)
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
