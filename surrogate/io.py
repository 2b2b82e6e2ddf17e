"""Saving and loading fitted surrogates.

Format: one pickle holding ``{"format", "format_version", "meta", "model"}``, where ``meta`` is
JSON-able (config, outputs, library versions, time). ``save(model, "dir")`` writes
``dir/model.pkl`` (the authoritative file) plus human-readable ``meta.json``,
``training.csv``, ``validation.csv`` and ``summary.csv``; ``save(model, "file.pkl")`` writes the
pickle alone. Every file is written to a temporary name and moved into place with
:func:`os.replace`, so a reader never sees a half-written file. Pickles execute code when
loaded: load only files you trust.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import pickle
import platform
import tempfile
import warnings
from pathlib import Path

FORMAT = "drumopt.surrogate"
FORMAT_VERSION = 1
MODEL_FILE = "model.pkl"
_FILE_SUFFIXES = (".pkl", ".pickle", ".joblib")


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


def _atomic_write(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file next to ``path``, then replace ``path``."""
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
    _atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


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


def _model_path(path: Path) -> tuple[Path, bool]:
    """(pickle path, is directory layout) for a save/load target."""
    if path.suffix.lower() in _FILE_SUFFIXES and not path.is_dir():
        return path, False
    return path / MODEL_FILE, True


def save(model, path) -> Path:
    """Save a fitted ``model`` to ``path`` (directory or ``.pkl`` file); returns the pickle path."""
    from sklearn.utils.validation import check_is_fitted

    check_is_fitted(model, "estimators_")
    target, is_dir = _model_path(Path(path))
    meta = metadata(model)
    payload = {"format": FORMAT, "format_version": FORMAT_VERSION, "meta": meta, "model": model}
    if is_dir:
        d = target.parent
        _atomic_text(d / "meta.json", json.dumps(meta, indent=2, default=str) + "\n")
        _atomic_text(d / "training.csv", model.training_data_.to_csv())
        _atomic_text(d / "validation.csv", model.validation_.to_csv())
        _atomic_text(d / "summary.csv", model.summary().to_csv())
    _atomic_write(target, lambda fh: pickle.dump(payload, fh, protocol=pickle.HIGHEST_PROTOCOL))
    return target


def load(path):
    """Load a model saved by :func:`save`; warns if the scikit-learn version differs."""
    target, _ = _model_path(Path(path))
    if not target.exists():
        raise FileNotFoundError(f"no saved surrogate at {target}")
    with warnings.catch_warnings():
        # sklearn's own InconsistentVersionWarning is replaced by the clearer one below
        warnings.filterwarnings("ignore", message=".*Trying to unpickle estimator.*")
        with open(target, "rb") as fh:
            payload = pickle.load(fh)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{target} is not a drumopt surrogate file")
    if payload.get("format_version", 0) > FORMAT_VERSION:
        raise ValueError(
            f"{target} has format version {payload['format_version']}; this drumopt reads up to {FORMAT_VERSION}"
        )
    saved = payload["meta"].get("versions", {})
    now = library_versions()
    if saved.get("scikit-learn") != now["scikit-learn"]:
        warnings.warn(
            f"{target} was fitted with scikit-learn {saved.get('scikit-learn')}, this is "
            f"{now['scikit-learn']}; predictions may differ — refit if in doubt",
            UserWarning,
            stacklevel=2,
        )
    return payload["model"]
