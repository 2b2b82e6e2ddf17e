"""Checking a runs table and encoding it as a GP design matrix.

Every check raises :class:`ValueError` with a message naming the column, the offending rows
(index labels of the runs table, first few) and the allowed range or values.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

_MAX_ROWS_SHOWN = 8
BOUND_TOL = 1e-9
"""Relative tolerance (of the range) on the input bounds."""


def rows_text(index: pd.Index) -> str:
    """``[3, 7, 12]`` or ``[3, 7, ... (25 rows)]`` for an error message."""
    labels = [str(i) for i in index[:_MAX_ROWS_SHOWN]]
    more = f", ... ({len(index)} rows)" if len(index) > _MAX_ROWS_SHOWN else ""
    return "[" + ", ".join(labels) + more + "]"


def as_frame(data) -> pd.DataFrame:
    """Accept a DataFrame, a mapping of columns/scalars or a list of records."""
    if isinstance(data, pd.DataFrame):
        return data
    if isinstance(data, Mapping):
        if all(np.ndim(v) == 0 for v in data.values()):
            return pd.DataFrame({k: [v] for k, v in data.items()})
        return pd.DataFrame(dict(data))
    if isinstance(data, Sequence) and data and isinstance(data[0], Mapping):
        return pd.DataFrame(list(data))
    raise TypeError(f"expected a pandas DataFrame of runs, got {type(data).__name__}")


def parse_inputs(inputs) -> dict[str, tuple[float, float] | None]:
    """Validate the ``inputs`` parameter: mapping name -> (low, high) or a list of names."""
    if inputs is None or len(inputs) == 0:
        raise ValueError("inputs: give at least one continuous input, e.g. {'barrel_ratio': (0.3, 0.95)}")
    if isinstance(inputs, str):
        inputs = [inputs]
    if not isinstance(inputs, Mapping):
        return {str(name): None for name in inputs}
    out: dict[str, tuple[float, float] | None] = {}
    for name, bounds in inputs.items():
        if bounds is None:
            out[str(name)] = None
            continue
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError(
                f"inputs[{name!r}]: bounds must be a pair (low, high) of numbers, got {bounds!r}"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"inputs[{name!r}]: bounds must be finite with low < high, got ({lo}, {hi})")
        out[str(name)] = (lo, hi)
    return out


def parse_categorical(categorical) -> dict[str, list | None]:
    """Validate ``categorical``: mapping name -> levels (or None to infer), a name or list."""
    if categorical is None:
        return {}
    if isinstance(categorical, str):
        categorical = [categorical]
    if not isinstance(categorical, Mapping):
        return {str(name): None for name in categorical}
    out: dict[str, list | None] = {}
    for name, levels in categorical.items():
        if levels is None:
            out[str(name)] = None
            continue
        if isinstance(levels, str) or not isinstance(levels, Sequence) or len(levels) == 0:
            raise ValueError(
                f"categorical[{name!r}]: levels must be a non-empty list, e.g. ['ejection', 'pushing'], got {levels!r}"
            )
        if len(set(levels)) != len(levels):
            raise ValueError(f"categorical[{name!r}]: levels must be distinct, got {list(levels)}")
        out[str(name)] = list(levels)
    return out


def parse_outputs(outputs) -> list[str]:
    """Validate ``outputs``: a name or a non-empty list of names."""
    if outputs is None or len(outputs) == 0:
        raise ValueError("outputs: give at least one output column, e.g. ['loading_rate']")
    if isinstance(outputs, str):
        outputs = [outputs]
    names = [str(o) for o in outputs]
    if len(set(names)) != len(names):
        raise ValueError(f"outputs must be distinct, got {names}")
    return names


def require_columns(df: pd.DataFrame, names: Sequence[str], role: str) -> None:
    """Raise if any of ``names`` is not a column of ``df``."""
    missing = [n for n in names if n not in df.columns]
    if missing:
        raise ValueError(
            f"runs table has no column {missing[0]!r} (needed as {role}); columns are {list(df.columns)}"
        )


def numeric_column(df: pd.DataFrame, name: str, role: str, allow_nan: bool = False) -> np.ndarray:
    """Column ``name`` as float; non-numeric or (unless allowed) NaN/inf values raise."""
    col = pd.to_numeric(df[name], errors="coerce")
    bad_type = col.isna() & df[name].notna()
    if bad_type.any():
        raise ValueError(
            f"{role} {name!r} has non-numeric values {list(df.loc[bad_type, name].unique()[:3])} "
            f"in rows {rows_text(df.index[bad_type.to_numpy()])}"
        )
    values = col.to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any() and not allow_nan:
        raise ValueError(f"{role} {name!r} has missing (NaN/inf) values in rows {rows_text(df.index[bad])}")
    return values


def check_bounds(
    df: pd.DataFrame, bounds: Mapping[str, tuple[float, float]], policy: str, when: str
) -> None:
    """Warn (``policy="warn"``) or raise (``"error"``) for inputs outside their bounds."""
    if policy == "ignore":
        return
    for name, (lo, hi) in bounds.items():
        x = numeric_column(df, name, "input")
        tol = BOUND_TOL * (hi - lo)
        out = (x < lo - tol) | (x > hi + tol)
        if out.any():
            msg = (
                f"input {name!r} outside its bounds [{lo:g}, {hi:g}] {when}: values "
                f"{sorted({float(v) for v in x[out]})[:3]} in rows {rows_text(df.index[out])}"
            )
            if policy == "error":
                raise ValueError(msg + " (pass out_of_bounds='warn' to extrapolate)")
            warnings.warn(msg + "; the GP extrapolates there", UserWarning, stacklevel=4)


def category_codes(df: pd.DataFrame, name: str, levels: Sequence, role: str = "categorical input") -> np.ndarray:
    """Integer codes of the categorical column ``name``; unknown levels raise."""
    col = df[name]
    codes = pd.Index(list(levels)).get_indexer(col)
    bad = codes < 0
    if bad.any():
        values = list(pd.unique(col[bad]))[:3]
        raise ValueError(
            f"{role} {name!r} has unknown value(s) {values} in rows "
            f"{rows_text(df.index[bad])}; allowed values are {list(levels)}"
        )
    return codes.astype(int)


def encode(
    df: pd.DataFrame,
    bounds: Mapping[str, tuple[float, float]],
    categories: Mapping[str, Sequence],
    onehot: bool,
    fidelity: tuple[str, Sequence] | None = None,
) -> np.ndarray:
    """Design matrix: continuous inputs scaled to [0, 1] by their bounds, then categoricals,
    then the fidelity.

    Categoricals are integer codes (one column each) or, with ``onehot``, one 0/1 column per
    level. ``fidelity`` is ``(column, levels cheapest first)``; its code is the last column,
    and a frame without that column is encoded at the highest level (a prediction).
    """
    cols = []
    for name, (lo, hi) in bounds.items():
        cols.append((numeric_column(df, name, "input") - lo) / (hi - lo))
    for name, levels in categories.items():
        codes = category_codes(df, name, levels)
        if onehot:
            cols.extend((codes == k).astype(float) for k in range(len(levels)))
        else:
            cols.append(codes.astype(float))
    if fidelity is not None and len(fidelity[1]) > 1:
        name, levels = fidelity
        if name in df.columns:
            cols.append(category_codes(df, name, levels, "fidelity").astype(float))
        else:
            cols.append(np.full(len(df), float(len(levels) - 1)))
    return np.column_stack(cols) if cols else np.empty((len(df), 0))


def design_groups(df: pd.DataFrame, names: Sequence[str]) -> np.ndarray:
    """Group id per row: rows with identical design values (replicates) share an id."""
    keys = df[list(names)].astype(str).agg("|".join, axis=1) if names else pd.Series("", index=df.index)
    return pd.factorize(keys)[0]
