"""Fuzzing every file a user hands to pac-certify: cost matrices (CSV, NPY, NPZ, Parquet), priors
(JSON, CSV, NPY), run configs (TOML) and the grasp task's meshes (OBJ, binary and ASCII STL).

For every generated file the loader either returns a *valid* result (checked here) or raises
``InvalidInputError``; any other exception fails, and so does an example that takes longer than
``TIME_LIMIT`` seconds (a watchdog signal interrupts it, so a hang fails instead of stalling CI).
Files are made from a grammar of the format (so that the loader's deep paths are reached) and
then, often, damaged: truncated, bytes flipped, bytes appended, header fields rewritten.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pac_certify import InvalidInputError
from pac_certify.config import RunConfig, load_toml, resolve_config
from pac_certify.costs import load_costs, load_prior

TIME_LIMIT = 10.0  # seconds per example: far above any honest parse of these small files
# CI: the same 200 examples per loader on every run (a failure is reproducible, CI never
# flakes); PAC_CERTIFY_FUZZ_EXAMPLES=5000 explores fresh random examples for longer
LONG_RUN = int(os.environ.get("PAC_CERTIFY_FUZZ_EXAMPLES", "0"))
FUZZ = settings(
    max_examples=LONG_RUN or 200,
    deadline=None,  # timing is the watchdog's job: a loaded CI machine must not flake
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=not LONG_RUN,
)


class Hang(Exception):
    """An example ran past ``TIME_LIMIT``."""


@contextlib.contextmanager
def time_limit(seconds: float = TIME_LIMIT) -> Iterator[None]:
    def expire(signum: int, frame: object) -> None:
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _load(loader, *args, **kwargs):
    """The loader's result, or ``None`` when it refused the file with InvalidInputError."""
    with time_limit():
        try:
            return loader(*args, **kwargs)
        except InvalidInputError as exc:
            message = str(exc)
            assert message.strip(), "an empty message"
            assert "\n" not in message, message  # one readable line
            return None


@contextlib.contextmanager
def _file(name: str, data: bytes) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(data)
        yield path


def _costs_file(name: str, data: bytes) -> None:
    """``load_costs`` of a file ``name`` holding ``data``: refused, or a valid matrix."""
    with _file(name, data) as path:
        cm = _load(load_costs, path)
    if cm is None:
        return
    costs = np.asarray(cm.costs)
    assert costs.ndim == 2
    assert costs.size > 0
    assert costs.dtype == np.float64
    assert np.isfinite(costs).all()
    assert ((costs >= 0) & (costs <= 1)).all()
    assert len(cm.policy_names) == costs.shape[0]
    assert len(cm.env_names) == costs.shape[1]
    assert len(set(cm.policy_names)) == costs.shape[0]


# --------------------------------------------------------------------------- damage


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """``data`` as written, or truncated / with bytes flipped or appended."""
    how = draw(st.sampled_from(["intact", "truncate", "flip", "append", "splice"]))
    if how == "intact" or not data:
        return data
    if how == "truncate":
        return data[: draw(st.integers(0, len(data) - 1))]
    if how == "append":
        return data + draw(st.binary(min_size=1, max_size=64))
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(out) - 1))
        out[i] = draw(st.integers(0, 255)) if how == "flip" else out[i] ^ 0xFF
    return bytes(out)


# --------------------------------------------------------------------------- CSV

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(0.0, 1.0),
    st.integers(-3, 3),
    st.sampled_from(["0", "1", "0.5", "1e400", "-0", "nan", "inf", "1_0", " 0.25 ", "0x1"]),
)
CELLS = st.one_of(NUMBERS.map(str), st.text(max_size=8), st.just(""))


@st.composite
def csv_bytes(draw) -> bytes:
    width = draw(st.integers(1, 5))
    rows = draw(st.lists(st.lists(CELLS, min_size=1, max_size=width + 1), max_size=6))
    header = draw(
        st.sampled_from(
            [None, ["policy", "env", "cost"], ["", *map(str, range(width))], ["policy", "E0"]]
        )
    )
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    if header:
        writer.writerow(header)
    writer.writerows(rows)
    text = buffer.getvalue()
    encoded = draw(st.sampled_from(["utf-8", "utf-8-sig", "latin-1"]))
    return draw(damaged(text.encode(encoded, errors="replace")))


@FUZZ
@given(data=st.one_of(csv_bytes(), st.binary(max_size=200)))
def test_csv_costs(data):
    _costs_file("c.csv", data)


# --------------------------------------------------------------------------- NPY / NPZ

DTYPES = st.sampled_from(["<f8", ">f8", "<f4", "<i8", "|u1", "|b1", "<c16", "<U3", "|S2", "<M8[s]"])


@st.composite
def arrays(draw) -> np.ndarray:
    shape = tuple(draw(st.lists(st.integers(0, 4), max_size=3)))
    dtype = np.dtype(draw(DTYPES))
    raw = draw(st.binary(min_size=0, max_size=int(np.prod(shape)) * dtype.itemsize))
    flat = np.zeros(int(np.prod(shape)), dtype=dtype)
    view = flat.view(np.uint8)
    view[: len(raw)] = np.frombuffer(raw, dtype=np.uint8)[: view.size]
    if dtype.kind == "f" and draw(st.booleans()):  # mostly plausible costs
        flat = np.asarray(draw(st.lists(st.floats(0, 1), min_size=flat.size, max_size=flat.size)))
        flat = flat.astype(dtype)
    return flat.reshape(shape, order=draw(st.sampled_from("CF")))


def _npy(arr: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, arr, allow_pickle=False)
    return buffer.getvalue()


HEADERS = st.fixed_dictionaries(
    {
        "descr": st.sampled_from(["<f8", "|O", "<f8,<i4", "[('a', '<f8')]", "x", "<V8", "<f8"]),
        "fortran_order": st.sampled_from(["False", "True", "0", "'no'"]),
        "shape": st.one_of(
            st.lists(st.integers(-2, 10**6), max_size=3).map(lambda s: repr(tuple(s))),
            st.sampled_from(["(20000, 100000)", "(2**40,)", "'a'", "(1.5,)", "()", "[2, 3]"]),
        ),
    }
)


@st.composite
def crafted_npy(draw) -> bytes:
    """A .npy header written by hand (any claim), followed by a few bytes of data."""
    h = draw(HEADERS)
    text = f"{{'descr': {h['descr']!r}, 'fortran_order': {h['fortran_order']}, "
    text += f"'shape': {h['shape']}, }}"
    if h["descr"].startswith("["):
        text = text.replace(repr(h["descr"]), h["descr"])
    header = text.encode("latin-1")
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    version = draw(st.sampled_from([b"\x01\x00", b"\x02\x00", b"\x03\x00", b"\x07\x01"]))
    size = len(header).to_bytes(2 if version == b"\x01\x00" else 4, "little")
    return b"\x93NUMPY" + version + size + header + draw(st.binary(max_size=64))


NPY = st.one_of(arrays().map(_npy).flatmap(damaged), crafted_npy(), st.binary(max_size=100))


@FUZZ
@given(data=NPY)
def test_npy_costs(data):
    _costs_file("c.npy", data)


@st.composite
def npz_bytes(draw) -> bytes:
    buffer = io.BytesIO()
    method = draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]))
    names = draw(
        st.lists(
            st.sampled_from(["costs.npy", "policy_names.npy", "env_names.npy", "a.npy", "x"]),
            max_size=4,
        )
    )
    with zipfile.ZipFile(buffer, "w", compression=method) as zf:
        for name in names:
            member = draw(
                st.one_of(
                    arrays().map(_npy),
                    st.lists(st.text(max_size=3), min_size=1, max_size=4).map(
                        lambda v: _npy(np.array(v))
                    ),
                    NPY,
                )
            )
            zf.writestr(name, member)
    return draw(damaged(buffer.getvalue()))


@FUZZ
@given(data=st.one_of(npz_bytes(), st.binary(max_size=100)))
def test_npz_costs(data):
    _costs_file("c.npz", data)


# --------------------------------------------------------------------------- Parquet


@st.composite
def parquet_bytes(draw) -> bytes:
    import pandas as pd

    n = draw(st.integers(0, 4))
    columns = draw(
        st.lists(
            st.sampled_from(["policy", "env", "cost", "E0", "E1", "x", "0"]),
            min_size=1,
            max_size=4,
            unique=True,
        )
    )
    values = st.one_of(
        st.lists(st.floats(allow_nan=True), min_size=n, max_size=n),
        st.lists(st.floats(0, 1), min_size=n, max_size=n),
        st.lists(st.integers(-2, 2), min_size=n, max_size=n),
        st.lists(st.text(max_size=3), min_size=n, max_size=n),
        st.lists(st.booleans(), min_size=n, max_size=n),
    )
    frame = pd.DataFrame({c: draw(values) for c in columns})
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=draw(st.booleans()))
    return draw(damaged(buffer.getvalue()))


@settings(FUZZ, max_examples=LONG_RUN or 60)  # a Parquet file costs ~10 ms to write
@given(data=st.one_of(parquet_bytes(), st.binary(max_size=100)))
def test_parquet_costs(data):
    _costs_file("c.parquet", data)


# --------------------------------------------------------------------------- and intact files load

# names as a CSV keeps them: no surrounding spaces (cells are stripped), no control characters
NAME = st.text(
    st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]), min_size=1, max_size=6
).filter(lambda n: n.strip() == n and n.lower() != "policy")


@settings(FUZZ, max_examples=LONG_RUN or 40)
@given(
    suffix=st.sampled_from(["npy", "npz", "csv", "parquet"]),
    shape=st.tuples(st.integers(1, 4), st.integers(1, 5)),
    data=st.data(),
)
def test_every_format_round_trips_what_save_costs_writes(suffix, shape, data):
    """The other side of the suite: a refusal is never the answer to a well-formed file."""
    from pac_certify.costs import as_cost_matrix, save_costs

    values = data.draw(
        st.lists(st.floats(0, 1), min_size=shape[0] * shape[1], max_size=shape[0] * shape[1])
    )
    policies = data.draw(st.lists(NAME, min_size=shape[0], max_size=shape[0], unique=True))
    envs = data.draw(st.lists(NAME, min_size=shape[1], max_size=shape[1], unique=True))
    matrix = as_cost_matrix(np.reshape(values, shape), policy_names=policies, env_names=envs)
    with tempfile.TemporaryDirectory() as folder:
        path = save_costs(Path(folder) / f"c.{suffix}", matrix)
        with time_limit():
            back = load_costs(path)
    assert np.array_equal(back.costs, matrix.costs)
    if suffix != "npy":  # .npy holds no names
        assert back.policy_names == matrix.policy_names
        assert back.env_names == matrix.env_names


# --------------------------------------------------------------------------- priors

JSON = st.recursive(
    st.none() | st.booleans() | NUMBERS | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner),
    max_leaves=12,
)
DEEP = st.integers(1, 50_000).map(lambda depth: "[" * depth + "0.5" + "]" * depth)


def _prior_file(name: str, data: bytes, m: int) -> None:
    """``load_prior`` of a file ``name`` holding ``data``: refused, or a probability vector."""
    with _file(name, data) as path:
        q = _load(load_prior, path, m=m, policy_names=[str(i) for i in range(m)])
    if q is None:
        return
    assert q.shape == (m,)
    assert np.isfinite(q).all()
    assert (q >= 0).all()
    assert abs(float(q.sum()) - 1.0) <= 1e-9


@FUZZ
@given(
    m=st.integers(1, 4),
    data=st.one_of(
        JSON.map(lambda v: json.dumps(v).encode()).flatmap(damaged),
        DEEP.map(str.encode),
        st.lists(st.floats(0, 1), min_size=1, max_size=4).map(lambda v: json.dumps(v).encode()),
        st.dictionaries(st.sampled_from(["0", "1", "2", "a"]), st.floats(0, 1)).map(
            lambda v: json.dumps(v).encode()
        ),
        st.binary(max_size=60),
    ),
)
def test_json_prior(m, data):
    _prior_file("q.json", data, m)


@FUZZ
@given(m=st.integers(1, 4), data=st.one_of(csv_bytes(), st.binary(max_size=60)))
def test_csv_prior(m, data):
    _prior_file("q.csv", data, m)


@FUZZ
@given(m=st.integers(1, 4), data=NPY)
def test_npy_prior(m, data):
    _prior_file("q.npy", data, m)


# --------------------------------------------------------------------------- TOML run configs


def _toml_value(value) -> str:
    """A TOML literal (inf and nan in TOML's spelling)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(value), repr(value))
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


SCALARS = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(["toy", "smoke", "kl", "exact", "gaussian", "serial", "ray", "dask"]),
)
KEYS = st.sampled_from(
    [
        "task", "preset", "task_params.hidden", "task_params.bogus", "generator.n_discs",
        "generator.bogus", "prior.m", "prior.l", "prior.policy", "prior.draws",
        "prior.warm_start", "es.iterations", "es.sigma", "es.min_sigma", "es.optimizer",
        "real.n_envs", "real.n_test", "certify.delta", "certify.delta_prime",
        "certify.objective", "baseline.prior_fraction", "sweep.n_envs",
        "sweep.generator.n_discs", "execution.backend", "execution.workers", "mystery.key",
    ]
)  # fmt: skip


@st.composite
def toml_bytes(draw) -> bytes:
    tables: dict[str, dict[str, str]] = {}
    top: list[str] = []
    for key in draw(st.lists(KEYS, max_size=8, unique=True)):
        text = _toml_value(draw(st.one_of(SCALARS, st.lists(SCALARS, max_size=3))))
        head, _, leaf = key.rpartition(".")
        if head:
            tables.setdefault(head, {})[leaf] = text
        else:
            top.append(f"{leaf} = {text}")
    lines = [*top]
    for head, items in tables.items():
        lines.append(f"[{head}]")
        lines.extend(f"{k} = {v}" for k, v in items.items())
    return draw(damaged("\n".join(lines).encode()))


@pytest.fixture(scope="module")
def toy_presets():
    import simulators

    return simulators.make("toy").presets()


@FUZZ
@given(
    data=st.one_of(toml_bytes(), st.binary(max_size=80), DEEP.map(lambda t: f"a = {t}".encode()))
)
def test_toml_run_config(toy_presets, data):
    def resolve(path: Path) -> RunConfig:
        return resolve_config(load_toml(path), presets=toy_presets, source=str(path))

    with _file("run.toml", data) as path:
        result = _load(resolve, path)
    if result is not None:
        assert isinstance(result, RunConfig)
        assert len(result.hash) == 64
        assert result["task"]


# --------------------------------------------------------------------------- meshes (grasp task)

# coordinates in metres around a graspable size, with the odd NaN, inf, huge or flat value
COORD = st.one_of(
    st.floats(-0.05, 0.05),
    st.sampled_from([0.0, 0.0, float("nan"), float("inf"), -float("inf"), 1e300, 1e-300]),
)
MESH_FUZZ = settings(FUZZ, max_examples=LONG_RUN or 60)  # each example parses a mesh


# a box's 12 triangles over its corners (i = 4x + 2y + z), 0-based
BOX_FACES = [
    (0, 2, 1), (1, 2, 3), (4, 5, 6), (5, 7, 6), (0, 1, 4), (1, 5, 4),
    (2, 6, 3), (3, 6, 7), (0, 4, 2), (2, 4, 6), (1, 3, 5), (3, 7, 5),
]  # fmt: skip


@st.composite
def mesh_points(draw) -> tuple[list[tuple[float, float, float]], list[tuple[int, ...]]]:
    """Often a box of random extents (thin, tiny, huge ones too), perhaps with one coordinate
    replaced; else random points and faces whose indices may be 0, negative or past the end."""
    if draw(st.booleans()):
        size = [draw(st.sampled_from([0.0, 0.0004, 0.002, 0.03, 0.3, 3.0])) for _ in range(3)]
        vertices = [
            (size[0] * (i >> 2), size[1] * ((i >> 1) & 1), size[2] * (i & 1)) for i in range(8)
        ]
        if draw(st.booleans()):
            i, value = draw(st.integers(0, 7)), draw(COORD)
            vertices[i] = (value, *vertices[i][1:])
        return vertices, [tuple(k + 1 for k in f) for f in BOX_FACES]  # OBJ indices: 1-based
    n = draw(st.integers(0, 12))
    vertices = [(draw(COORD), draw(COORD), draw(COORD)) for _ in range(n)]
    corners = st.integers(-2, n + 1)  # 0, negative (relative) and past-the-end indices too
    faces = draw(st.lists(st.lists(corners, min_size=2, max_size=5).map(tuple), max_size=16))
    return vertices, faces


@st.composite
def obj_bytes(draw) -> bytes:
    vertices, faces = draw(mesh_points())
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    lines += ["f " + " ".join(str(i) for i in face) for face in faces]
    lines += draw(st.lists(st.sampled_from(["# c", "vn 0 0 1", "o part", "", "f", "v 1"])))
    return draw(damaged("\n".join(draw(st.permutations(lines))).encode()))


@st.composite
def stl_bytes(draw) -> bytes:
    vertices, faces = draw(mesh_points())
    triangles = [
        [vertices[(i - 1) % len(vertices)] for i in face[:3]] for face in faces if len(face) >= 3
    ] if vertices else []  # fmt: skip
    if draw(st.booleans()):  # ASCII
        lines = ["solid fuzz"]
        for tri in triangles:
            lines += ["facet normal 0 0 1", "outer loop"]
            lines += [f"vertex {x!r} {y!r} {z!r}" for x, y, z in tri]
            lines += ["endloop", "endfacet"]
        return draw(damaged(("\n".join([*lines, "endsolid fuzz"]) + "\n").encode()))
    claimed = draw(st.one_of(st.just(len(triangles)), st.integers(0, 2**32 - 1)))
    body = b"".join(
        np.array([0, 0, 1, *np.ravel(tri)], dtype="<f4").tobytes() + b"\0\0" for tri in triangles
    )
    return draw(damaged(b"\0" * 80 + claimed.to_bytes(4, "little") + body))


def _mesh_file(name: str, data: bytes) -> None:
    """``load_mesh`` of a file ``name`` holding ``data``: refused, or a valid, upright mesh."""
    from simulators.grasp.meshes import MAX_SIZE, MIN_SIZE, load_mesh

    with _file(name, data) as path:
        mesh = _load(load_mesh, path)
    if mesh is None:
        return
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    assert np.isfinite(vertices).all()
    assert len(faces) > 0
    assert faces.min() >= 0
    assert faces.max() < len(vertices)
    assert MIN_SIZE <= float(np.ptp(vertices, axis=0).max()) <= MAX_SIZE
    assert float(vertices[:, 2].min()) == 0.0  # stood on the table


@MESH_FUZZ
@given(data=st.one_of(obj_bytes(), st.binary(max_size=200)))
def test_obj_mesh(data):
    _mesh_file("object.obj", data)


@MESH_FUZZ
@given(data=st.one_of(stl_bytes(), st.binary(max_size=200)))
def test_stl_mesh(data):
    _mesh_file("object.stl", data)
