"""Cost-matrix input: validate an m×N matrix C ∈ [0, 1] and load it from what users have.

C[i, j] is the cost of policy i on real environment j (the paper's C(π_{A(Ŝ_i)}; E_j)).
In memory, :func:`as_cost_matrix` (and so ``certify``) takes

- a NumPy array or nested lists (rows = policies; ``orient="envs"`` when rows are environments);
- a pandas DataFrame, *wide* (index = policies, columns = environments, names kept;
  ``orient="envs"`` for the transpose) or *long* (one row per (policy, environment) pair; the
  columns found by name, see below, or named with ``long=(policy_col, env_col, cost_col)``);
- an xarray DataArray with two dimensions (dimension names found like long columns, else
  ``orient``; coordinates become names). xarray is optional: it is never imported here.

Files (:func:`load_costs`):

- ``.npy`` / ``.npz`` (``allow_pickle=False``; an ``.npz`` holds ``costs`` and optionally
  ``policy_names`` and ``env_names`` as string arrays);
- ``.csv`` *wide* (one row per policy, an optional header row of environment names and an optional
  first column of policy names; a first row counts as the header when one of its cells after the
  first is not a number or its first cell is empty or a policy-column name) or *long*;
- ``.parquet`` wide or long (pandas + pyarrow).

Long tables are recognised by their column names (case-insensitive): ``policy`` or a synonym
(``policy_id``, ``model``, ``seed``, ``agent``, ``checkpoint``, …), ``env`` or a synonym
(``env_id``, ``environment``, ``episode``, ``task``, ``scenario``, …) and ``cost`` or a synonym
(``loss``, ``failure``, ``collision``, …), in any order, other columns ignored. A ``success`` or
``reward`` column is never taken for a cost (higher is better): the error says how to convert it.

Every problem raises ``InvalidInputError`` naming the source and the first bad entry's position.
Names of policies and environments are kept and flow into the certificate. Repeated environment
names are allowed (``certify`` warns about them); repeated policy names are not.
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from . import _long
from ._npy import NpzArchive, read_npy
from ._validate import check_choice, check_probability_vector, first_duplicate, real_array
from .errors import InvalidInputError

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

__all__ = [
    "ORIENTS",
    "CostMatrix",
    "CostsLike",
    "as_cost_matrix",
    "file_sha256",
    "load_costs",
    "load_prior",
    "save_costs",
]

ORIENTS = ("policies", "envs")  # what the rows of a wide table are


@dataclass(frozen=True)
class CostMatrix:
    """A validated cost matrix with the names of its rows (policies) and columns (environments)."""

    costs: np.ndarray
    policy_names: tuple[str, ...]
    env_names: tuple[str, ...]
    source: str | None = None
    source_sha256: str | None = None
    _sha256: str = field(default="", repr=False, compare=False)

    @property
    def m(self) -> int:
        """Number of policies (rows)."""
        return int(self.costs.shape[0])

    @property
    def n_envs(self) -> int:
        """Number of real environments N (columns)."""
        return int(self.costs.shape[1])

    @property
    def binary(self) -> bool:
        """True when every cost is 0 or 1 (success/failure tasks)."""
        return bool(np.all((self.costs == 0.0) | (self.costs == 1.0)))

    @property
    def sha256(self) -> str:
        """SHA-256 of the matrix content (shape + little-endian float64 bytes), not of a file."""
        return self._sha256 or matrix_sha256(self.costs)


def matrix_sha256(costs: np.ndarray) -> str:
    """Content hash of a cost matrix: independent of the file format it came from."""
    arr = np.ascontiguousarray(costs, dtype="<f8")
    digest = hashlib.sha256(f"float64{list(arr.shape)}".encode())
    digest.update(arr.tobytes())
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_is_file(path: Path, what: str) -> None:
    """A regular file (not a folder, a FIFO or a device, which could block or never end)."""
    if path.is_file():
        return
    if not path.exists():
        raise InvalidInputError(f"{what} {str(path)!r} does not exist")
    kind = "a folder" if path.is_dir() else "not a regular file"
    raise InvalidInputError(f"{what} {str(path)!r} is {kind}, not a file to read")


def _label(names: Sequence[str] | None, i: int, kind: str) -> str:
    if names is not None and names[i] != str(i):
        return f"{kind} {i} ({names[i]!r})"
    return f"{kind} {i}"


CostsLike: TypeAlias = "CostMatrix | ArrayLike | pd.DataFrame | xr.DataArray"
"""What ``as_cost_matrix`` (and ``certify``) accept: a ``CostMatrix``, an m×N array or nested
lists, a pandas DataFrame (wide or long), or an xarray DataArray with two dimensions."""


def as_cost_matrix(
    costs: CostsLike,
    *,
    policy_names: Sequence[str] | None = None,
    env_names: Sequence[str] | None = None,
    orient: str = "policies",
    long: Sequence[str] | None = None,
    name: str = "costs",
    source: str | None = None,
    source_sha256: str | None = None,
) -> CostMatrix:
    """Validate ``costs`` as an m×N cost matrix in [0, 1], keeping the names it carries.

    Parameters
    ----------
    costs : CostMatrix, array_like, pandas.DataFrame or xarray.DataArray
        Entry (i, j) is the cost of policy i on environment j. A 1-D array is one policy's N
        costs. A wide DataFrame's index names the policies and its columns the environments; a
        long one has a row per (policy, environment) pair (see the module docstring). A
        DataArray's dimensions are matched by name (``policy``/``env`` and their synonyms).
    policy_names, env_names : sequence of str, optional
        Names that override those ``costs`` carries (default: its own, else ``"0"``, ``"1"``…).
    orient : {"policies", "envs"}
        What the rows of a wide table are: ``"policies"`` (default) or ``"envs"`` (the transpose
        of the cost matrix, as many evaluation logs are laid out).
    long : (str, str, str), optional
        The (policy, environment, cost) columns of a long DataFrame, when their names are not
        the recognised ones.
    name : str
        How messages name the input.
    source, source_sha256 : str, optional
        The file the matrix came from and the SHA-256 of its bytes (recorded as provenance).

    Returns
    -------
    CostMatrix
        Read-only float64 costs with their names and content hash.

    Raises
    ------
    InvalidInputError
        Non-numeric data, wrong dimensions, an empty matrix, NaN/inf or values outside [0, 1]
        (naming the first bad entry as (policy, env)), names of the wrong length, repeated
        policy names, or a long table whose columns cannot be told apart.

    Examples
    --------
    >>> import pandas as pd
    >>> from pac_certify.costs import as_cost_matrix
    >>> wide = pd.DataFrame({"maze": [0.0, 1.0], "hill": [0.5, 0.0]}, index=["ppo", "sac"])
    >>> cm = as_cost_matrix(wide)
    >>> cm.policy_names, cm.env_names, cm.costs.tolist()
    (('ppo', 'sac'), ('maze', 'hill'), [[0.0, 0.5], [1.0, 0.0]])
    >>> runs = pd.DataFrame({"seed": [1, 1, 2, 2], "episode": [0, 1, 0, 1],
    ...                      "failure": [0, 1, 0, 0]})
    >>> as_cost_matrix(runs).costs.tolist()
    [[0.0, 1.0], [0.0, 0.0]]
    >>> as_cost_matrix(wide.T, orient="envs").policy_names
    ('ppo', 'sac')
    """
    orient = check_choice(orient, "orient", ORIENTS)
    if isinstance(costs, CostMatrix):
        if policy_names is None and env_names is None and orient == "policies":
            return costs
        source, source_sha256 = source or costs.source, source_sha256 or costs.source_sha256
        arr, rows, cols = np.asarray(costs.costs), costs.policy_names, costs.env_names
    elif _is_dataframe(costs):
        arr, rows, cols = _frame_matrix(costs, long, name)
    elif _is_dataarray(costs):
        arr, rows, cols, orient = _dataarray_matrix(costs, orient, name)
    else:
        if long is not None:
            raise InvalidInputError(f"{name}: long= needs a pandas DataFrame")
        arr, rows, cols = costs, None, None
    arr = real_array(arr, name, copy=True, expected="a numeric m×N matrix")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise InvalidInputError(f"{name} must be a 2-D m×N matrix, got shape {arr.shape}")
    if orient == "envs":
        arr, rows, cols = arr.T.copy(), cols, rows
    if arr.size == 0:
        raise InvalidInputError(f"{name} is empty (shape {arr.shape})")
    policy_names = _names(rows if policy_names is None else policy_names, arr.shape[0],
                          "policy_names", name)  # fmt: skip
    env_names = _names(cols if env_names is None else env_names, arr.shape[1], "env_names", name,
                       unique=False)  # fmt: skip
    for test, rule in (
        (~np.isfinite(arr), "must be finite"),
        ((arr < 0.0) | (arr > 1.0), "must lie in [0, 1]"),
    ):
        if test.any():
            i, j = (int(v) for v in np.argwhere(test)[0])
            raise InvalidInputError(
                f"{name} {rule}: value {float(arr[i, j])!r} at "
                f"{_label(policy_names, i, 'policy')}, {_label(env_names, j, 'env')}"
            )
    arr.setflags(write=False)
    return CostMatrix(
        arr, policy_names, env_names, source, source_sha256, _sha256=matrix_sha256(arr)
    )


def _names(
    names: Sequence[str] | None, n: int, what: str, name: str, *, unique: bool = True
) -> tuple[str, ...]:
    if names is None:
        return tuple(str(i) for i in range(n))
    out = tuple(str(v) for v in names)
    if len(out) != n:
        raise InvalidInputError(f"{name}: {what} has {len(out)} entries, expected {n}")
    if unique and len(set(out)) != n:
        dup = first_duplicate(out)
        raise InvalidInputError(f"{name}: {what} contains the duplicate name {dup!r}")
    return out


# --------------------------------------------------------------------------- tables in memory

_Read = tuple[np.ndarray, "list[str] | None", "list[str] | None"]


def _is_dataframe(x: object) -> bool:
    import pandas as pd

    return isinstance(x, pd.DataFrame)


def _is_dataarray(x: object) -> bool:
    """An xarray DataArray, recognised without importing xarray (an optional dependency)."""
    return type(x).__module__.split(".")[0] == "xarray" and hasattr(x, "dims")


def _label_text(value: object) -> str:
    """A policy/environment label as text (a MultiIndex tuple joined by ``/``)."""
    if isinstance(value, tuple):
        return "/".join(str(v) for v in value)
    return str(value)


def _axis_names(index: Any) -> list[str] | None:
    """The labels of a pandas axis, or None for the default 0, 1, … (no names to keep)."""
    labels = [_label_text(v) for v in index]
    return None if labels == [str(i) for i in range(len(labels))] else labels


def _cell_float(value: object) -> float | None:
    """A table cell as a cost: numbers and booleans as they are, text parsed, else None."""
    if isinstance(value, (bool, np.bool_, int, float, np.integer, np.floating)):
        return float(value)
    return _parse_float(str(value))


def _frame_matrix(frame: pd.DataFrame, long: Sequence[str] | None, where: str) -> _Read:
    """A DataFrame as (values, policy names, env names): long when its columns say so."""
    columns = _long.find(list(frame.columns), long, where)
    if columns is not None:
        rows = ((f"row {k}", r) for k, r in enumerate(frame.itertuples(index=False, name=None)))
        return _long.pivot(rows, columns, where, _cell_float)
    first = _long.normalise(frame.columns[0]) if len(frame.columns) else ""
    if first in _long.POLICY_NAMES:  # e.g. the frame of save_costs or df.reset_index()
        frame = frame.set_index(frame.columns[0])
    non_numeric = [c for c in frame.columns if frame[c].dtype.kind not in "biuf"]
    if non_numeric:
        raise InvalidInputError(
            f"{where}: column {_label_text(non_numeric[0])!r} is not numeric (a wide table has "
            "one numeric column per environment; a long one needs policy, environment and cost "
            f"columns, found none of them by name among {list(map(str, frame.columns))[:8]})"
        )
    return frame.to_numpy(dtype=np.float64), _axis_names(frame.index), _axis_names(frame.columns)


def _dataarray_matrix(arr: Any, orient: str, where: str) -> tuple[Any, Any, Any, str]:
    """A 2-D DataArray as (values, policy names, env names, orient); dims matched by name."""
    if len(arr.dims) != 2:
        raise InvalidInputError(f"{where} must have 2 dimensions, got {tuple(arr.dims)}")
    dims = [_long.normalise(d) for d in arr.dims]
    policy = [i for i, d in enumerate(dims) if d in _long.POLICY_NAMES]
    env = [i for i, d in enumerate(dims) if d in _long.ENV_NAMES]
    if policy or env:  # the dimension names decide, not orient
        orient = "policies" if (policy and policy[0] == 0) or (env and env[0] == 1) else "envs"
    labels = []
    for dim in arr.dims:
        coord = arr.coords[dim].values if dim in arr.coords else None
        labels.append(None if coord is None else _axis_names(list(coord)))
    return np.asarray(arr.values), labels[0], labels[1], orient


# --------------------------------------------------------------------------- readers


def load_costs(
    path: str | Path,
    *,
    fmt: str | None = None,
    long: Sequence[str] | None = None,
    orient: str = "policies",
) -> CostMatrix:
    """Load and validate a cost matrix from ``.npy``, ``.npz``, ``.csv`` or ``.parquet``.

    Parameters
    ----------
    path : str or Path
        The file. Wide or long CSV/Parquet tables are told apart by their column names (see the
        module docstring).
    fmt : {"npy", "npz", "csv", "parquet"}, optional
        Overrides the format inferred from the suffix.
    long : (str, str, str), optional
        The (policy, environment, cost) columns of a long CSV/Parquet table.
    orient : {"policies", "envs"}
        What the rows of a wide table are (``"envs"``: rows are environments).

    Returns
    -------
    CostMatrix
        The matrix with its names, the file path and the SHA-256 of the file's bytes.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from pac_certify.costs import load_costs
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "runs.csv").write_text("seed,env_id,cost\\n1,a,0\\n1,b,1\\n2,a,0\\n2,b,0\\n")
    >>> cm = load_costs(folder / "runs.csv")
    >>> cm.policy_names, cm.env_names, cm.m, cm.n_envs
    (('1', '2'), ('a', 'b'), 2, 2)
    """
    path = Path(path)
    kind = (fmt or path.suffix.lstrip(".")).lower()
    readers = {"npy": _read_npy, "npz": _read_npz, "csv": _read_csv, "parquet": _read_parquet}
    if kind not in readers:
        raise InvalidInputError(
            f"costs file {str(path)!r}: unknown format {kind!r} (use .npy, .npz, .csv or .parquet)"
        )
    _check_is_file(path, "costs file")
    if long is not None and kind not in ("csv", "parquet"):
        raise InvalidInputError(f"costs file {path.name!r}: long= applies to .csv and .parquet")
    arr, policy_names, env_names = (
        readers[kind](path, long) if kind in ("csv", "parquet") else readers[kind](path)
    )
    return as_cost_matrix(
        arr,
        policy_names=policy_names,
        env_names=env_names,
        orient=orient,
        name=f"costs file {path.name!r}",
        source=str(path),
        source_sha256=file_sha256(path),
    )


def _file_label(path: Path, what: str) -> str:
    return f"{what} {path.name!r}"


def _numeric(arr: np.ndarray, label: str) -> np.ndarray:
    if arr.dtype.kind not in "biuf":
        raise InvalidInputError(f"{label}: expected a numeric array, got dtype {arr.dtype}")
    return arr


def _read_npy(path: Path, what: str = "costs file") -> _Read:
    label = _file_label(path, what)
    return _numeric(read_npy(path, label), label), None, None


def _read_npz(path: Path) -> _Read:
    """``costs`` (or the only array) and the optional ``policy_names``/``env_names``."""
    label = _file_label(path, "costs file")
    with NpzArchive(path, label) as archive:
        names = archive.names
        if "costs" in archive:
            key = "costs"
        elif not names:
            raise InvalidInputError(f"{label} holds no arrays (expected one named 'costs')")
        elif len(names) == 1:
            key = names[0]
        else:
            raise InvalidInputError(f"{label}: no array named 'costs' (found {', '.join(names)})")
        arr = _numeric(archive.read(key), label)
        labels = []
        for k in ("policy_names", "env_names"):
            values = archive.read(k) if k in archive and k != key else None
            if values is not None and values.ndim != 1:
                raise InvalidInputError(
                    f"{label}: {k} must be a 1-D array of names, got shape {values.shape}"
                )
            labels.append(None if values is None else [str(v) for v in values.tolist()])
    return arr, labels[0], labels[1]


def _parse_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _read_csv(path: Path, long: Sequence[str] | None = None) -> _Read:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = [row for row in csv.reader(fh)]
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"costs file {path.name!r} is not UTF-8 text: {exc}") from exc
    except csv.Error as exc:
        raise InvalidInputError(f"costs file {path.name!r} is not a valid CSV file: {exc}") from exc
    # keep the 1-based line numbers of non-blank rows for messages
    numbered = [(k + 1, [c.strip() for c in row]) for k, row in enumerate(rows) if any(row)]
    if not numbered:
        raise InvalidInputError(f"costs file {path.name!r} is empty")
    header = numbered[0][1]
    where = f"costs file {path.name!r}"
    columns = _long.find(header, long, where)
    if columns is not None:
        for line, row in numbered[1:]:
            if len(row) != len(header):
                raise InvalidInputError(
                    f"{where}: line {line} has {len(row)} fields, expected {len(header)} like "
                    f"the header ({', '.join(header)})"
                )
        body = ((f"line {line}", r) for line, r in numbered[1:])
        return _long.pivot(body, columns, where, _parse_float)
    # a header row: any cell after the first is not a number, or its first cell (the label of
    # the name column) is empty or a policy-column name; a lone non-numeric cell in a 1-column
    # file
    names_column = header[0] == "" or _long.normalise(header[0]) in _long.POLICY_NAMES
    has_header = (
        any(_parse_float(c) is None for c in header[1:])
        or names_column
        or (len(header) == 1 and _parse_float(header[0]) is None)
    )
    body = numbered[1:] if has_header else numbered
    if not body:
        raise InvalidInputError(f"costs file {path.name!r} has a header but no rows")
    has_index = any(_parse_float(r[0]) is None and r[0] != "" for _, r in body) or (
        has_header and names_column and len(header) > 1
    )
    width = len(body[0][1])
    for line, row in body:
        if len(row) != width:
            raise InvalidInputError(
                f"costs file {path.name!r}: ragged rows, line {line} has {len(row)} values, "
                f"expected {width} like the first row"
            )
    if has_header and len(header) != width:
        raise InvalidInputError(
            f"costs file {path.name!r}: the header has {len(header)} fields, the rows {width}"
        )
    start = 1 if has_index else 0
    values = np.empty((len(body), width - start))
    for i, (line, row) in enumerate(body):
        for j, cell in enumerate(row[start:]):
            value = _parse_float(cell)
            if value is None:
                raise InvalidInputError(
                    f"costs file {path.name!r}: line {line}, column {j + start + 1}: "
                    f"{cell!r} is not a number"
                )
            values[i, j] = value
    policy_names = [r[0] for _, r in body] if has_index else None
    env_names = header[start:] if has_header else None
    return values, policy_names, env_names


def _read_parquet(path: Path, long: Sequence[str] | None = None) -> _Read:
    import pandas as pd

    try:
        frame = pd.read_parquet(path)
    except ImportError as exc:
        raise InvalidInputError(
            "reading Parquet needs pyarrow: pip install 'pac-certify[parquet]'"
        ) from exc
    except Exception as exc:  # any reader failure means a bad file
        raise InvalidInputError(f"costs file {path.name!r} is not valid Parquet: {exc}") from exc
    return _frame_matrix(frame, long, f"costs file {path.name!r}")


# --------------------------------------------------------------------------- writers


def save_costs(path: str | Path, matrix: CostMatrix | np.ndarray) -> Path:
    """Write a cost matrix with its names (``.npy`` drops the names; ``.csv`` is wide form)."""
    cm = as_cost_matrix(matrix)
    path = Path(path)
    kind = path.suffix.lstrip(".").lower()
    if kind == "npy":
        np.save(path, np.asarray(cm.costs))
    elif kind == "npz":
        np.savez(
            path,
            costs=np.asarray(cm.costs),
            policy_names=np.array(cm.policy_names, dtype=str),
            env_names=np.array(cm.env_names, dtype=str),
        )
    elif kind == "csv":
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["policy", *cm.env_names])
            for name, row in zip(cm.policy_names, cm.costs, strict=True):
                writer.writerow([name, *(repr(float(v)) for v in row)])
    elif kind == "parquet":
        import pandas as pd

        frame = pd.DataFrame(np.asarray(cm.costs), columns=list(cm.env_names))
        frame.insert(0, "policy", list(cm.policy_names))
        frame.to_parquet(path, index=False)
    else:
        raise InvalidInputError(f"cannot write costs as {kind!r} (use .npy, .npz, .csv, .parquet)")
    return path


# --------------------------------------------------------------------------- prior


def load_prior(
    path: str | Path, *, m: int, policy_names: Sequence[str] | None = None
) -> np.ndarray:
    """Load a prior q0 over the m policies from ``.npy``, ``.csv`` (one weight per line, or
    ``policy,weight`` rows) or ``.json`` (a list, or a mapping from policy name to weight).

    The prior must be fixed before the real environments were seen; this function cannot check
    that, the certificate records the file's hash as provenance.
    """
    path = Path(path)
    _check_is_file(path, "prior file")
    kind = path.suffix.lstrip(".").lower()
    name = f"prior file {path.name!r}"
    by_name: dict[str, float] | None = None
    if kind == "npy":
        values: Any = _read_npy(path, "prior file")[0]
    elif kind == "json":
        try:
            data = json.loads(path.read_bytes().decode("utf-8"), object_pairs_hook=_unique_keys)
        except UnicodeDecodeError as exc:
            raise InvalidInputError(f"{name} is not UTF-8 text: {exc}") from exc
        except (ValueError, RecursionError) as exc:
            raise InvalidInputError(f"{name} is not valid JSON: {exc}") from exc
        if isinstance(data, dict):
            by_name = {str(k): v for k, v in data.items()}
        else:
            values = data
    elif kind == "csv":
        rows = [[c.strip() for c in r] for r in _csv_rows(path, name) if any(r)]
        if rows and all(len(r) == 2 for r in rows):
            if _parse_float(rows[0][1]) is None:
                rows = rows[1:]  # header
            dup = first_duplicate([r[0] for r in rows])
            if dup is not None:
                raise InvalidInputError(f"{name} gives a weight to {dup!r} twice")
            by_name = {r[0]: _csv_weight(r[1], name) for r in rows}
        else:
            values = [_csv_weight(r[0], name) for r in rows if len(r) == 1 or r[0]]
    else:
        raise InvalidInputError(f"{name}: unknown format {kind!r} (use .npy, .csv or .json)")
    if by_name is not None:
        if policy_names is None:
            raise InvalidInputError(f"{name} maps names to weights but the costs have no names")
        missing = [p for p in policy_names if p not in by_name]
        known = set(policy_names)
        extra = [p for p in by_name if p not in known]
        if missing or extra:
            raise InvalidInputError(
                f"{name}: policy names do not match the costs "
                f"(missing {missing[:3]}, unknown {extra[:3]})"
            )
        values = [by_name[p] for p in policy_names]
    return check_probability_vector(values, name, length=m)


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json`` object hook: a name given twice is an error, not "the last one wins"."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {key!r} appears twice")
        out[key] = value
    return out


def _csv_rows(path: Path, name: str) -> list[list[str]]:
    """The rows of a UTF-8 CSV file (an optional BOM is dropped)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            return list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"{name} is not UTF-8 text: {exc}") from exc
    except csv.Error as exc:
        raise InvalidInputError(f"{name} is not a valid CSV file: {exc}") from exc


def _csv_weight(text: str, name: str) -> float:
    value = _parse_float(text)
    if value is None:
        raise InvalidInputError(f"{name}: {text!r} is not a number")
    return value
