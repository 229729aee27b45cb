"""Bad meshes and bad exports are refused at once, in one line, and leave nothing behind (issue 13).

Each row of the issue's table that concerns the grasp task's meshes: a flat two-triangle mesh and
a 500k-vertex OBJ (both used to hang in V-HACD), ``v nan 0 0`` (a QhullError traceback), random
bytes named ``.obj`` and an STL header claiming 4·10⁹ triangles (a missing-module message), and
``export-mugs --n 100000000`` / over existing files. V-HACD itself runs under a time limit in a
child process that dies with its parent.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import REPO
from test_hardening_runs import _alive_in_group

from pac_certify.errors import InvalidInputError
from simulators.grasp import export_mugs, mugs
from simulators.grasp.export import MAX_EXPORT
from simulators.grasp.meshes import MAX_VERTICES, MeshLibrary, load_mesh
from simulators.grasp.task import GraspTask


def _obj(vertices, faces) -> str:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    return "\n".join(lines + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]) + "\n"


def _mug_obj() -> str:
    g = mugs.mug(0)
    return _obj(g.vertices, g.faces)


def _refused(fragment: str, call, *args, **kwargs) -> str:
    """``call`` raises a one-line InvalidInputError containing ``fragment``, within seconds."""
    start = time.monotonic()
    with pytest.raises(InvalidInputError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message
    assert time.monotonic() - start < 10.0
    return message


def _folder_with(tmp_path: Path, name: str, data: str | bytes) -> Path:
    folder = tmp_path / "meshes"
    folder.mkdir()
    (folder / "good.obj").write_text(_mug_obj())
    path = folder / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return folder


def test_a_flat_two_triangle_mesh_is_refused_before_vhacd(tmp_path):
    flat = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0\nf 1 2 3\nf 2 4 3\n"
    folder = _folder_with(tmp_path, "flat.obj", flat)
    message = _refused("is flat or degenerate", load_mesh, folder / "flat.obj")
    assert "flat.obj" in message
    assert "volume 0 m³" in message
    # the task refuses the folder when it is made, not at the flat mesh's first rollout
    _refused("flat.obj", MeshLibrary, folder, cache_dir=tmp_path / "cache")
    # a sliver 0.5 mm thick is no solid object either; the same plate 2 cm thick is
    trimesh.creation.box(extents=(0.04, 0.04, 0.0005)).export(str(tmp_path / "sliver.stl"))
    _refused("is flat or degenerate", load_mesh, tmp_path / "sliver.stl")
    trimesh.creation.box(extents=(0.04, 0.04, 0.02)).export(str(tmp_path / "solid.stl"))
    assert load_mesh(tmp_path / "solid.stl").volume == pytest.approx(0.04 * 0.04 * 0.02)


def test_a_500k_vertex_obj_is_refused_by_the_cap_and_the_cap_can_be_raised(tmp_path):
    big = tmp_path / "big.obj"
    big.write_bytes(b"v 0.01 0.02 0.03\n" * 500_000 + b"f 1 2 3\n")
    message = _refused("500000 vertices", load_mesh, big)
    assert f"cap of {MAX_VERTICES}" in message
    assert "mesh_max_vertices" in message
    # raised explicitly, the cap lets the file through to the next check (all points coincide)
    _refused("is 0 m across", load_mesh, big, max_vertices=500_000)
    # the cap counts triangles of polygons too: a 7-corner face is 5 triangles
    hexagon = tmp_path / "polygon.obj"
    ring = [(0.03 * np.cos(t), 0.03 * np.sin(t), 0.0) for t in np.linspace(0, 6, 7)]
    corners = " ".join(str(i) for i in range(1, 8))
    hexagon.write_text(_obj(ring, []) + f"f {corners}\n")
    _refused("has 5 triangles, more than the cap of 4", load_mesh, hexagon, max_faces=4)
    # the caps are task parameters (validated like the others)
    folder = _folder_with(tmp_path, "big.obj", big.read_bytes())
    _refused("big.obj", GraspTask, real="meshes", mesh_folder=str(folder))
    with pytest.raises(InvalidInputError, match="max_vertices"):
        GraspTask(real="meshes", mesh_folder=str(folder), mesh_max_vertices=0)
    for bad in (0, -1.0, float("inf"), "10", True):
        with pytest.raises(InvalidInputError, match="vhacd_timeout"):
            GraspTask(real="meshes", mesh_folder=str(folder), vhacd_timeout=bad)


def test_a_nan_vertex_is_refused_naming_it(tmp_path):
    folder = _folder_with(tmp_path, "nan.obj", "v nan 0 0\n" + _mug_obj())
    message = _refused("non-finite vertex coordinate", load_mesh, folder / "nan.obj")
    assert "nan.obj" in message
    assert "(vertex 1: 'v nan 0 0')" in message
    _refused("nan.obj", MeshLibrary, folder, cache_dir=tmp_path / "cache")
    # also a vertex no face uses, and in an ASCII STL
    last = len(mugs.mug(0).vertices) + 1
    (tmp_path / "inf.obj").write_text(_mug_obj() + "v 0 -inf 0\n")
    _refused(f"(vertex {last}: 'v 0 -inf 0')", load_mesh, tmp_path / "inf.obj")
    stl = tmp_path / "nan.stl"
    mugs.mug(0).trimesh().export(str(stl), file_type="stl_ascii")
    lines = stl.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip().startswith("vertex"))
    lines[k] = "vertex 0.01 NaN 0"
    stl.write_text("\n".join(lines) + "\n")
    _refused("(vertex 1: 'vertex 0.01 NaN 0')", load_mesh, stl)
    # a number too large for a float64 is infinite once parsed: refused all the same
    (tmp_path / "overflow.obj").write_text(_mug_obj() + "v 0 1e999 0\n")
    _refused(f"(vertex {last}: 'v 0 1e999 0')", load_mesh, tmp_path / "overflow.obj")
    # exponents are numbers like any other
    (tmp_path / "exponent.obj").write_text(_mug_obj() + "v 1e-2 2E-2 0.5e-1\n")
    load_mesh(tmp_path / "exponent.obj")


def test_random_bytes_and_lying_stl_headers_are_refused_without_a_missing_module(
    tmp_path, monkeypatch
):
    # trimesh guesses the encoding of undecodable text with charset_normalizer: never reached
    monkeypatch.setitem(sys.modules, "charset_normalizer", None)
    noise = np.random.default_rng(13).bytes(4096)
    (tmp_path / "noise.obj").write_bytes(noise)
    _refused("is not an OBJ file: not UTF-8 text", load_mesh, tmp_path / "noise.obj")
    (tmp_path / "latin1.obj").write_bytes(_mug_obj().encode() + b"# caf\xe9\n")
    _refused("not UTF-8 text at byte", load_mesh, tmp_path / "latin1.obj")
    (tmp_path / "noise.stl").write_bytes(noise)
    _refused("its binary STL header claims", load_mesh, tmp_path / "noise.stl")
    huge = tmp_path / "huge.stl"
    huge.write_bytes(b"\0" * 80 + (4_000_000_000).to_bytes(4, "little") + b"\0" * 100)
    message = _refused("claims 4000000000 triangles", load_mesh, huge)
    assert "the file has 184 bytes" in message
    (tmp_path / "short.stl").write_bytes(b"\x01\x02")
    _refused("is not an STL file", load_mesh, tmp_path / "short.stl")
    # the same mug as binary and as ASCII STL loads
    mesh = mugs.mug(0).trimesh()
    mesh.export(str(tmp_path / "mug.stl"))
    mesh.export(str(tmp_path / "mug_ascii.stl"), file_type="stl_ascii")
    binary, ascii_ = load_mesh(tmp_path / "mug.stl"), load_mesh(tmp_path / "mug_ascii.stl")
    assert np.allclose(binary.vertices, ascii_.vertices, atol=1e-6)


def test_vhacd_over_its_time_limit_is_a_clear_error_that_leaves_nothing_behind(tmp_path):
    folder = tmp_path / "meshes"
    export_mugs(folder, 1)
    cache = tmp_path / "cache"
    library = MeshLibrary(folder, cache_dir=cache, vhacd_timeout=0.01)  # not even a start-up
    spec = library.spec(0)
    message = _refused("V-HACD did not finish within 0.01 s", library.geometry, **spec_args(spec))
    assert "mug-0000.obj" in message
    assert "vhacd_timeout" in message
    vhacd = cache / "grasp" / "vhacd"
    assert list(vhacd.iterdir()) == []  # no temporary folder, no partial cache file
    # the corrected call (the default limit) runs V-HACD and caches its result
    again = MeshLibrary(folder, cache_dir=cache)
    geometry = again.geometry(**spec_args(spec))
    assert again.last_cache_hit is False
    assert len(geometry.convex_parts) >= 2
    assert [p.suffix for p in vhacd.iterdir()] == [".obj"]
    # a damaged cache file is computed again, not trusted
    (cached,) = vhacd.iterdir()
    cached.write_text("o part\nv not a number\n")
    third = MeshLibrary(folder, cache_dir=cache)
    redone = third.geometry(**spec_args(spec))
    assert third.last_cache_hit is False
    pairs = zip(redone.convex_parts, geometry.convex_parts, strict=True)
    assert all(np.array_equal(a, b) for a, b in pairs)


def spec_args(spec: dict[str, str]) -> dict[str, str]:
    return {"file": spec["file"], "sha256": spec["sha256"]}


_SLOW_VHACD = """
import sys
from simulators.grasp.meshes import MeshLibrary, VhacdSettings
settings = VhacdSettings(resolution=16_000_000, max_hulls_depth=32)  # runs for many seconds
library = MeshLibrary(sys.argv[1], cache_dir=sys.argv[2], vhacd=settings)
spec = library.spec(0)
library.geometry(spec["file"], spec["sha256"])
"""


def test_a_killed_parent_leaves_no_vhacd_process_behind(tmp_path):
    export_mugs(tmp_path / "meshes", 1)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_VHACD, str(tmp_path / "meshes"), str(tmp_path / "cache")],
        env=env,
        cwd=REPO,
        start_new_session=True,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while len(_alive_in_group(proc.pid)) < 3:  # the parent, V-HACD and its watcher
            assert proc.poll() is None, "the parent ended before V-HACD started"
            assert time.monotonic() < deadline, "V-HACD never started"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        killed = time.monotonic()
        while _alive_in_group(proc.pid) and time.monotonic() - killed < 15:
            time.sleep(0.05)
        assert _alive_in_group(proc.pid) == [], "V-HACD outlived its parent"
    finally:
        if _alive_in_group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)


def _one_line_refusal(proc: subprocess.CompletedProcess, fragment: str) -> None:
    assert proc.returncode == 2, proc.stderr
    # one line, without pybullet's "pybullet build time: …" banner (simulators/_pybullet.py)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_export_mugs_is_capped_and_never_overwrites_unless_forced(run_cli, tmp_path):
    out = tmp_path / "mugs"
    start = time.monotonic()
    _one_line_refusal(
        run_cli("export-mugs", str(out), "--n", "100000000"), f"at most {MAX_EXPORT} mugs"
    )
    assert time.monotonic() - start < 60
    assert not out.exists()
    with pytest.raises(InvalidInputError, match="at most"):
        export_mugs(out, MAX_EXPORT + 1)
    assert not out.exists()
    assert run_cli("export-mugs", str(out), "--n", "2").returncode == 0
    first = (out / "mug-0000.obj").read_bytes()
    (out / "mug-0000.obj").write_text("# my own edits\n")
    # a second export over the same names is refused and writes nothing, not even the new one
    proc = run_cli("export-mugs", str(out), "--n", "3")
    _one_line_refusal(proc, "already holds 2 of the 3 files to write (first: mug-0000.obj)")
    assert "--force" in proc.stderr
    assert (out / "mug-0000.obj").read_text() == "# my own edits\n"
    assert not (out / "mug-0002.obj").exists()
    with pytest.raises(InvalidInputError, match="already holds"):
        export_mugs(out, 1)
    # told to, it replaces them
    assert run_cli("export-mugs", str(out), "--n", "3", "--force").returncode == 0
    assert (out / "mug-0000.obj").read_bytes() == first
    assert sorted(p.name for p in out.iterdir()) == [f"mug-000{i}.obj" for i in range(3)]


def test_a_run_on_a_bad_mesh_folder_is_refused_before_its_run_folder_exists(run_cli, tmp_path):
    folder = _folder_with(tmp_path, "flat.obj", "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")
    out = tmp_path / "run"
    proc = run_cli(
        "run", "--task", "grasp", "--preset", "smoke", "--set", "task_params.real=meshes",
        "--set", f"task_params.mesh_folder={folder}", "--out", str(out), "--quiet",
    )  # fmt: skip
    _one_line_refusal(proc, "flat.obj")
    assert not out.exists()
