"""Saving and loading fitted surrogates - without pickle.

A saved surrogate is one ``.npz`` archive (numpy's zip of arrays, read with
``allow_pickle=False``): an entry ``model.json`` holding a JSON document (format, version,
metadata, the estimator's parameters, every fitted scalar and each output's fitted kernel as
a tree of *allow-listed* kernel classes and their hyper-parameters) and plain numeric or
string arrays (each GP's training inputs and standardised targets, the validation tables).
Loading (:func:`read` here, the rebuild in :meth:`surrogate.GPSurrogate.load`, so this module
never imports the estimator) rebuilds each scikit-learn ``GaussianProcessRegressor`` from its
kernel and training data (``optimizer=None``: the same Cholesky factor and weights as after the fit, so
predictions are bit-identical) and never imports or calls anything the file names: a file
from elsewhere can at worst be refused as invalid.

``save(model, "dir")`` writes ``dir/model.npz`` (the authoritative file) plus human-readable
``meta.json``, ``training.csv``, ``validation.csv`` and ``summary.csv``;
``save(model, "file.npz")`` writes the archive alone. Every file is written to a temporary
name and moved into place with :func:`os.replace`, so a reader never sees a half-written one.

Surrogates saved by drumopt 0.3 and earlier (``model.pkl``, a pickle) are refused unread -
unpickling runs code - with how to re-fit them.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

FORMAT = "drumopt.surrogate"
FORMAT_VERSION = 4
MODEL_FILE = "model.npz"
JSON_ENTRY = "model.json"
LEGACY_FILE = "model.pkl"
_LEGACY_SUFFIXES = (".pkl", ".pickle", ".joblib")
_ARRAY_DTYPES = ("float64", "int64", "bool")
_FRAME_DTYPES = ("float64", "int64", "bool", "object", "str", "string")
_GPR_ALPHA = 1e-10


class SurrogateFileError(ValueError):
    """A file is not a loadable drumopt surrogate (the message names the file and why)."""


def library_versions() -> dict[str, str]:
    """Versions of Python and the libraries a fitted model depends on."""
    import numpy
    import pandas
    import scipy
    import sklearn

    try:
        from importlib.metadata import version

        drumopt = version("drumopt")
    except Exception:  # pragma: no cover - not installed
        drumopt = "unknown"
    return {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "scikit-learn": sklearn.__version__,
        "pandas": pandas.__version__,
        "drumopt": drumopt,
    }


def write_atomic(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary binary file next to ``path`` (its directory made
    first), then replace ``path`` with it: a reader sees the old file or the new one. The one
    atomic writer of ``surrogate`` and ``optimise`` (they do not import ``dem``, whose
    ``dem.io.atomic`` serves ``dem`` and ``studies``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _atomic_text(path: Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def metadata(model) -> dict:
    """JSON-able description of a fitted model."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "versions": dict(model.versions_),
        "saved_with": library_versions(),
        "config": {
            "inputs": {k: list(v) for k, v in model.bounds_.items()},
            "categorical": {k: list(v) for k, v in model.categories_.items()},
            "outputs": list(model.outputs_),
            "seed": model.seed,
            "treatment": model.treatment,
            "n_restarts": model.n_restarts,
            "length_scale_bounds": list(model.length_scale_bounds),
            "noise_bounds": list(model.noise_bounds),
            "missing": model.missing,
            "out_of_bounds": model.out_of_bounds,
            "cv": model.cv,
        },
        "n_runs": int(len(model.training_data_)),
        "noise_std": dict(model.noise_std_),
        "kernels": {k: repr(v) for k, v in model.kernels_.items()},
    }


# --------------------------------------------------------------------------- paths


def _model_path(path: Path) -> tuple[Path, bool]:
    """(archive path, is directory layout) for a save/load target."""
    if path.suffix.lower() == ".npz" and not path.is_dir():
        return path, False
    return path / MODEL_FILE, True


def legacy_message(path: Path) -> str:
    return (f"{path} is a surrogate pickle from drumopt 0.3 or earlier; it is not read, because "
            "unpickling a file runs code. Re-fit it: `drumopt surrogate fit RUNS.csv --out DIR` "
            "(for a study results directory, `drumopt study resume DIR` re-fits from its cached "
            "runs without running any DEM and writes surrogate/model.npz)")


def check_save_target(path) -> Path:
    """The archive path ``save`` would write for ``path``; ValueError naming the problem if it
    cannot be written there (an existing file where a directory is needed, a pickle name...).
    Called by the CLI before fitting, so a bad ``--out`` costs no work."""
    path = Path(path)
    if path.suffix.lower() in _LEGACY_SUFFIXES and not path.is_dir():
        raise ValueError(f"{path}: surrogates are saved as a directory or a .npz file, not a "
                         f"pickle ({path.suffix}); give a directory or a name ending in .npz")
    target, is_dir = _model_path(path)
    if is_dir:
        if path.exists() and not path.is_dir():
            raise ValueError(f"{path} exists and is not a directory (the surrogate is saved as a "
                             "directory; give a new or existing directory, or a name ending in .npz)")
    elif target.parent.exists() and not target.parent.is_dir():
        raise ValueError(f"{target.parent} is not a directory")
    for p in (target.parent, *target.parent.parents):
        if p.exists():
            if not p.is_dir():
                raise ValueError(f"{p} exists and is not a directory")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ValueError(f"{p} is not writable")
            break
    return target


# --------------------------------------------------------------------------- JSON values


def _kernel_classes() -> dict[str, type]:
    from sklearn.gaussian_process import kernels as k

    from .kernels import CategoricalKernel, FidelityScale, LevelIndicator, Projected

    return {c.__name__: c for c in (k.Sum, k.Product, k.ConstantKernel, k.Matern, k.WhiteKernel,
                                    k.RBF, k.DotProduct, k.RationalQuadratic, k.Exponentiation,
                                    Projected, CategoricalKernel, FidelityScale, LevelIndicator)}


def encode(v: Any) -> Any:
    """Plain data -> JSON, with tagged kernels, arrays, tuples, indexes and non-str dict keys."""
    from sklearn.gaussian_process.kernels import Kernel

    if isinstance(v, Kernel):
        name = type(v).__name__
        if _kernel_classes().get(name) is not type(v):
            raise TypeError(f"kernel class {type(v).__module__}.{name} cannot be saved")
        return {"__kernel__": name, "params": {k: encode(x) for k, x in v.get_params(deep=False).items()}}
    if isinstance(v, np.ndarray):
        dtype = str(v.dtype)
        if dtype not in _ARRAY_DTYPES:
            raise TypeError(f"array of dtype {dtype} cannot be saved")
        return {"__array__": v.tolist(), "dtype": dtype, "shape": list(v.shape)}
    if isinstance(v, pd.Index):
        return {"__index__": [encode(x) for x in v.tolist()]}
    if isinstance(v, tuple):
        return {"__tuple__": [encode(x) for x in v]}
    if isinstance(v, list):
        return [encode(x) for x in v]
    if isinstance(v, dict):
        if all(isinstance(k, str) for k in v):
            return {"__dict__": {k: encode(x) for k, x in v.items()}}
        return {"__items__": [[encode(k), encode(x)] for k, x in v.items()]}
    if isinstance(v, np.generic):
        return v.item()
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    raise TypeError(f"value of type {type(v).__name__} cannot be saved")


def decode(v: Any, where: str) -> Any:
    """Inverse of :func:`_enc`; builds only allow-listed kernels, plain data otherwise."""
    if isinstance(v, list):
        return [decode(x, where) for x in v]
    if not isinstance(v, dict):
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        raise SurrogateFileError(f"{where}: unexpected value {v!r}")
    if "__kernel__" in v:
        classes = _kernel_classes()
        name = v["__kernel__"]
        if name not in classes:
            raise SurrogateFileError(f"{where}: kernel {name!r} is not one a drumopt surrogate uses "
                                     f"(allowed: {', '.join(sorted(classes))})")
        raw = v.get("params", {})
        if not isinstance(raw, dict):
            raise SurrogateFileError(f"{where}: kernel {name} parameters must be a table")
        params = {str(k): decode(x, where) for k, x in raw.items()}
        try:
            return classes[name](**params)
        except TypeError as exc:
            raise SurrogateFileError(f"{where}: kernel {name}: {exc}") from None
    if "__array__" in v:
        dtype = v.get("dtype")
        if dtype not in _ARRAY_DTYPES:
            raise SurrogateFileError(f"{where}: array dtype {dtype!r} (allowed: {', '.join(_ARRAY_DTYPES)})")
        try:
            return np.array(v["__array__"], dtype=dtype).reshape(v.get("shape", -1))
        except (TypeError, ValueError) as exc:
            raise SurrogateFileError(f"{where}: bad array ({exc})") from None
    if "__index__" in v:
        return pd.Index(decode(v["__index__"], where))
    if "__tuple__" in v:
        return tuple(decode(v["__tuple__"], where))
    if "__dict__" in v:
        return {str(k): decode(x, where) for k, x in v["__dict__"].items()}
    if "__items__" in v:
        return {_hashable(decode(k, where), where): decode(x, where) for k, x in v["__items__"]}
    raise SurrogateFileError(f"{where}: untagged table {sorted(v)[:5]}")


def _hashable(k: Any, where: str) -> Any:
    if isinstance(k, (list, dict)):
        raise SurrogateFileError(f"{where}: a mapping key must be a scalar or tuple")
    return k


# --------------------------------------------------------------------------- frames as arrays


def _put_series(arrays: dict[str, np.ndarray], key: str, values, dtype: str) -> str:
    if dtype not in _FRAME_DTYPES:
        try:
            values = np.asarray(values, dtype=float)
            dtype = "float64"
        except (TypeError, ValueError):
            raise TypeError(f"column of dtype {dtype} cannot be saved") from None
    if dtype in ("object", "str", "string"):
        vals = list(values)
        if not all(isinstance(x, str) for x in vals):
            try:
                arr = np.asarray(vals, dtype=float)
            except (TypeError, ValueError):
                raise TypeError("text columns must hold strings only") from None
            arrays[key] = arr
            return "float64"
        arrays[key] = np.array(vals, dtype=str) if vals else np.array([], dtype="<U1")
        return dtype
    arrays[key] = np.asarray(values, dtype=dtype)
    return dtype


def _frame_to_arrays(df: pd.DataFrame, prefix: str, arrays: dict[str, np.ndarray]) -> dict:
    spec: dict[str, Any] = {"columns": [], "index": []}
    for i, name in enumerate(df.columns):
        dtype = _put_series(arrays, f"{prefix}.c{i}", df[name].to_numpy(), str(df[name].dtype))
        spec["columns"].append({"name": encode(name), "dtype": dtype})
    idx = df.index
    if isinstance(idx, pd.RangeIndex):
        spec["range_index"] = [idx.start, idx.stop, idx.step, encode(idx.name)]
        return spec
    levels = [idx.get_level_values(j) for j in range(idx.nlevels)]
    for j, lev in enumerate(levels):
        dtype = _put_series(arrays, f"{prefix}.i{j}", lev.to_numpy(), str(lev.dtype))
        spec["index"].append({"name": encode(lev.name), "dtype": dtype})
    return spec


def array_entry(arrays, key: str, where: str) -> np.ndarray:
    if key not in arrays:
        raise SurrogateFileError(f"{where}: missing array {key!r}")
    return arrays[key]


def _restore(values: np.ndarray, dtype: str, where: str):
    if dtype not in _FRAME_DTYPES:
        raise SurrogateFileError(f"{where}: column dtype {dtype!r} (allowed: {', '.join(_FRAME_DTYPES)})")
    if dtype in ("object", "str", "string"):
        if values.dtype.kind != "U":
            raise SurrogateFileError(f"{where}: text column stored as {values.dtype}")
        return pd.array(values.astype(object), dtype=object if dtype == "object" else dtype)
    if values.dtype != np.dtype(dtype):
        raise SurrogateFileError(f"{where}: column stored as {values.dtype}, declared {dtype}")
    return values


def frame_from_arrays(spec: Any, prefix: str, arrays, where: str) -> pd.DataFrame:
    if not isinstance(spec, dict) or not isinstance(spec.get("columns"), list):
        raise SurrogateFileError(f"{where}: table {prefix!r} is malformed")
    data = {}
    names = []
    for i, col in enumerate(spec["columns"]):
        name = _hashable(decode(col.get("name"), where), where)
        names.append(name)
        data[i] = _restore(array_entry(arrays, f"{prefix}.c{i}", where), col.get("dtype"), where)
    lengths = {len(v) for v in data.values()}
    if "range_index" in spec:
        start, stop, step, name = spec["range_index"]
        index = pd.RangeIndex(int(start), int(stop), int(step), name=decode(name, where))
    else:
        levels = [_restore(array_entry(arrays, f"{prefix}.i{j}", where), lev.get("dtype"), where)
                  for j, lev in enumerate(spec.get("index", []))]
        lnames = [decode(lev.get("name"), where) for lev in spec.get("index", [])]
        lengths |= {len(v) for v in levels}
        if len(levels) == 1:
            index = pd.Index(levels[0], name=lnames[0])
        else:
            index = pd.MultiIndex.from_arrays(levels, names=lnames)
    lengths.add(len(index))
    if len(lengths) > 1:
        raise SurrogateFileError(f"{where}: table {prefix!r} has columns of different lengths")
    df = pd.DataFrame({i: pd.Series(v, index=index, copy=False) for i, v in data.items()}, index=index)
    df.columns = names
    return df


# --------------------------------------------------------------------------- save


FITTED_SCALARS = ("y_mean_", "y_scale_", "noise_std_", "signal_std_", "log_marginal_likelihood_",
                   "mode_correlation_", "fit_warnings_", "interval_scale_", "fidelity_correlation_",
                   "fidelity_noise_std_", "level_mean_", "prior_mean_", "prior_q2_")


def _payload(model) -> tuple[dict, dict[str, np.ndarray]]:
    arrays: dict[str, np.ndarray] = {}
    gps = {}
    for i, out in enumerate(model.outputs_):
        gpr = model.estimators_[out]
        arrays[f"gp{i}.X"] = np.asarray(gpr.X_train_, dtype=float)
        arrays[f"gp{i}.y"] = np.asarray(gpr.y_train_, dtype=float)
        gps[out] = {"index": i, "kernel": encode(gpr.kernel_), "prior_kernel": encode(gpr.kernel),
                    "alpha": encode(gpr.alpha),
                    "n_restarts_optimizer": int(gpr.n_restarts_optimizer),
                    "random_state": encode(gpr.random_state),
                    "log_marginal_likelihood": float(gpr.log_marginal_likelihood_value_),
                    "train_index": encode(model.train_index_[out])}
    doc = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "meta": metadata(model),
        "class": "GPSurrogate",
        "params": encode(model.get_params(deep=False)),
        "bounds": encode(model.bounds_), "categories": encode(model.categories_),
        "outputs": list(model.outputs_),
        "fitted": {name: encode(getattr(model, name)) for name in FITTED_SCALARS},
        "feature_names": [str(x) for x in model.feature_names_in_],
        "versions": encode(model.versions_),
        "gps": gps,
        "frames": {name: _frame_to_arrays(getattr(model, name), name, arrays)
                   for name in ("training_data_", "loo_", "validation_")},
    }
    return doc, arrays


def save(model, path) -> Path:
    """Save a fitted ``model`` to ``path`` (a directory or a ``.npz`` file); returns the archive path."""
    from sklearn.utils.validation import check_is_fitted

    check_is_fitted(model, "estimators_")
    target = check_save_target(path)
    is_dir = target.name == MODEL_FILE and target.parent == Path(path)
    doc, arrays = _payload(model)
    text = json.dumps(doc, allow_nan=True)
    arrays[JSON_ENTRY] = np.array(text)

    def write(fh) -> None:
        np.savez_compressed(fh, **arrays)

    if is_dir:
        d = target.parent
        meta = doc["meta"]
        _atomic_text(d / "meta.json", json.dumps(meta, indent=2, default=str) + "\n")
        _atomic_text(d / "training.csv", model.training_data_.to_csv())
        _atomic_text(d / "validation.csv", model.validation_.to_csv())
        _atomic_text(d / "summary.csv", model.summary().to_csv())
    write_atomic(target, write)
    return target


# --------------------------------------------------------------------------- load


def _resolve_load_target(path: Path) -> Path:
    if path.suffix.lower() in _LEGACY_SUFFIXES and not path.is_dir():
        if path.exists():
            raise SurrogateFileError(legacy_message(path))
        raise FileNotFoundError(f"no saved surrogate at {path}")
    target, is_dir = _model_path(path)
    if not target.exists():
        if is_dir and (path / LEGACY_FILE).exists():
            raise SurrogateFileError(legacy_message(path / LEGACY_FILE))
        raise FileNotFoundError(f"no saved surrogate at {target}")
    return target


def _read_archive(target: Path) -> tuple[dict, dict[str, np.ndarray]]:
    with open(target, "rb") as fh:
        head = fh.read(4)
    if head[:1] == b"\x80":
        raise SurrogateFileError(legacy_message(target))
    if head != b"PK\x03\x04":
        raise SurrogateFileError(f"{target} is not a drumopt surrogate file (not an .npz archive)")
    try:
        with np.load(target, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise SurrogateFileError(f"{target} is not a readable drumopt surrogate file ({exc})") from None
    raw = arrays.pop(JSON_ENTRY, None)
    if raw is None or raw.dtype.kind != "U" or raw.shape != ():
        raise SurrogateFileError(f"{target} is not a drumopt surrogate file (no {JSON_ENTRY} entry)")
    try:
        doc = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise SurrogateFileError(f"{target}: {JSON_ENTRY} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise SurrogateFileError(f"{target} is not a drumopt surrogate file")
    version = doc.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise SurrogateFileError(
            f"{target} has format version {version!r}; this drumopt reads up to {FORMAT_VERSION}")
    if version < 2:
        raise SurrogateFileError(legacy_message(target))
    return doc, arrays


def read(path) -> tuple[dict, dict[str, np.ndarray], Path]:
    """The document, the arrays and the archive's path of a model saved by :func:`save`.

    Executes nothing from the file; refuses pickles (``model.pkl`` of drumopt 0.3 and earlier)
    without reading them. :meth:`surrogate.GPSurrogate.load` rebuilds the estimator from them."""
    target = _resolve_load_target(Path(path))
    doc, arrays = _read_archive(target)
    return doc, arrays, target
