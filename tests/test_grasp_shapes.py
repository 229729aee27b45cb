"""Grasp geometry: generator cylinders, procedural mugs, OBJ export and the user-mesh loader
(with its validation: every bad file is one InvalidInputError, in bounded time, leaving nothing)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from pac_certify.errors import InvalidInputError
from simulators.grasp import export_mugs, mugs, shapes
from simulators.grasp.meshes import MeshLibrary, convex_decomposition, file_sha256, load_mesh

MUGS = [mugs.mug(i) for i in range(24)]


def test_cylinder_dims_follow_the_paper_size_rules():
    rng = np.random.default_rng(0)
    r_max = shapes.GENERATOR_DEFAULTS["max_inner_radius"]
    r_min = shapes.GENERATOR_DEFAULTS["min_inner_radius"]
    wall = shapes.GENERATOR_DEFAULTS["min_wall"]
    dims = [shapes.sample_cylinder_dims(rng, **shapes.GENERATOR_DEFAULTS) for _ in range(400)]
    inner = np.array([d["inner_radius"] for d in dims])
    outer = np.array([d["outer_radius"] for d in dims])
    height = np.array([d["height"] for d in dims])
    # uniform on the paper's ranges: max outer = 2 max inner; height in [2 max inner, 2 max outer]
    assert inner.min() >= r_min
    assert inner.max() <= r_max
    assert (outer >= inner + wall).all()
    assert outer.max() <= 2 * r_max
    assert height.min() >= 2 * r_max
    assert height.max() <= 2 * (2 * r_max)
    assert np.ptp(height) > 0.9 * 2 * r_max  # the whole range is used
    assert outer.max() > 0.95 * 2 * r_max
    # the outer radii span the real mugs' rim radii (2.5-5 cm)
    assert outer.min() < 0.025 < 0.045 < outer.max()


def test_cylinder_generator_rejects_sizes_outside_the_view():
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidInputError, match="max_inner_radius"):
        shapes.sample_cylinder_dims(
            rng, max_inner_radius=0.04, min_inner_radius=0.01, min_wall=0.003
        )
    with pytest.raises(InvalidInputError, match="min_inner_radius"):
        shapes.sample_cylinder_dims(
            rng, max_inner_radius=0.015, min_inner_radius=0.016, min_wall=0.003
        )


def test_hollow_cylinder_mesh_matches_its_dimensions():
    g = shapes.hollow_cylinder(0.015, 0.03, 0.06)
    mesh = g.trimesh()
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    # annulus volume π (r_o² − r_i²) h, up to the 40-gon approximation of the circles
    exact = math.pi * (0.03**2 - 0.015**2) * 0.06
    polygon = 0.5 * 40 * math.sin(2 * math.pi / 40) / math.pi  # area ratio of a 40-gon
    assert mesh.volume == pytest.approx(exact * polygon, rel=1e-9)
    assert g.top_height == pytest.approx(0.06)
    assert mesh.bounds[0, 2] == pytest.approx(0.0)


@pytest.mark.parametrize("g", MUGS, ids=lambda g: g.name)
def test_mug_meshes_are_watertight_and_stand_on_the_table(g):
    mesh = g.trimesh()
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-12)
    # each of the two shells (body, handle) is closed on its own
    parts = mesh.split(only_watertight=False)
    assert len(parts) == 2
    assert all(p.is_watertight for p in parts)


def test_mugs_are_deterministic_and_as_varied_as_the_issue_asks():
    again = mugs.mug(7)
    assert np.array_equal(again.vertices, MUGS[7].vertices)
    assert np.array_equal(again.faces, MUGS[7].faces)
    params = [mugs.mug_params(i) for i in range(500)]  # the shipped set's size
    assert {p.profile for p in params} == set(mugs.PROFILES)
    assert {p.handle for p in params} == set(mugs.HANDLE_KINDS)
    heights = np.array([p.height for p in params])
    rims = np.array([p.rim_radius for p in params])
    walls = np.array([p.wall for p in params])
    assert heights.min() >= 0.06
    assert heights.max() <= 0.13
    assert heights.min() < 0.065
    assert heights.max() > 0.125
    assert rims.min() >= 0.025
    assert rims.max() <= 0.05
    assert rims.min() < 0.027
    assert rims.max() > 0.048
    assert walls.max() / walls.min() > 2.5
    reaches = np.array([p.handle_reach for p in params])
    assert reaches.max() / reaches.min() > 2.5  # large and small handles
    masses = [g.mass for g in MUGS]
    assert max(masses) / min(masses) > 2.0
    assert max(masses) <= 0.6


def _radius_profile(mesh: trimesh.Trimesh, n: int = 9) -> np.ndarray:
    """Largest distance from the z axis of the body (handle side excluded) at n heights."""
    v = mesh.vertices
    body = v[v[:, 0] < 0]  # the handle is on +x: the -x half is the body alone
    z = body[:, 2]
    out = []
    for level in np.linspace(z.min(), z.max(), n + 2)[1:-1]:
        ring = body[np.abs(z - level) < 0.004]
        out.append(np.hypot(ring[:, 0], ring[:, 1]).max())
    return np.array(out)


def _footprint_fill(mesh: trimesh.Trimesh) -> float:
    """Area of the faces lying on z = 0 facing down, over the area of the footprint polygon."""
    on_table = (np.abs(mesh.triangles_center[:, 2]) < 1e-7) & (mesh.face_normals[:, 2] < -0.999)
    area = mesh.area_faces[on_table].sum()
    base = mesh.vertices[np.abs(mesh.vertices[:, 2]) < 1e-7]
    r = np.hypot(base[:, 0], base[:, 1]).max()
    n = 40  # the meshes' angular resolution
    return float(area / (0.5 * n * r**2 * math.sin(2 * math.pi / n)))


def test_mugs_differ_from_the_generator_cylinders():
    """A handle protrudes, the profiles are not all straight, and mugs have a bottom."""
    for g in MUGS:
        mesh = g.trimesh()
        body_radius = -mesh.bounds[0, 0]  # the body's extent on the side away from the handle
        handle_reach = mesh.bounds[1, 0] - body_radius
        assert handle_reach > 0.008, g.name  # asymmetric: the handle sticks out on +x
        # a closed bottom: the downward-facing area on the table is the whole footprint disc
        assert _footprint_fill(mesh) > 0.95, g.name
    curved = [g for g in MUGS if g.info["profile"] != "straight"]
    spreads = [np.ptp(_radius_profile(g.trimesh())) for g in curved]
    assert min(spreads) > 0.001  # curved walls change radius by > 1 mm with height
    cylinder = shapes.hollow_cylinder(0.015, 0.03, 0.06).trimesh()
    radii = np.hypot(cylinder.vertices[:, 0], cylinder.vertices[:, 1])
    assert np.allclose(np.sort(np.unique(radii.round(12))), [0.015, 0.03])  # straight walls
    # the generator's tube is open: its footprint is the annulus, 1 - (r_i / r_o)² = 3/4
    assert _footprint_fill(cylinder) == pytest.approx(0.75, abs=1e-9)


CURVED = [g for g in MUGS if mugs.mug_params(g.info["index"]).curved][:4]
STRAIGHT = [g for g in MUGS if not mugs.mug_params(g.info["index"]).curved][:4]


@pytest.mark.parametrize("g", CURVED + STRAIGHT, ids=lambda g: g.name)
def test_convex_parts_cover_the_mug_and_keep_its_inside_free(g):
    from scipy.spatial import Delaunay

    hull_points = np.vstack(g.convex_parts)
    lo, hi = g.vertices.min(axis=0), g.vertices.max(axis=0)
    assert np.allclose(hull_points.min(axis=0), lo, atol=2e-3)
    assert np.allclose(hull_points.max(axis=0), hi, atol=2e-3)
    p = mugs.mug_params(g.info["index"])
    # an upright mug stands on one part (the solid bottom), not on every wall sector
    assert sum(part[:, 2].min() < 1e-3 for part in g.convex_parts) == 1
    # where a finger can go (the top FINGER_ZONE), the inside is free up to the parts' stated
    # accuracy: the chord along z (WALL_CHORD) plus the chord of a sector's arc, at its middle
    zone = np.linspace(max(p.bottom, p.height - mugs.FINGER_ZONE) + 0.002, p.height - 0.002, 25)
    inner = p.outer_radius(zone) - p.wall
    arc_gap = inner * (1.0 - math.cos(math.pi / mugs.MUG_SECTORS))
    # below it the mug is still a cup: its axis is free down to the bottom
    floor = np.linspace(p.bottom + 0.002, p.height - 0.002, 25)
    for part in g.convex_parts:
        tri = Delaunay(part)
        a = math.atan2(part[:, 1].mean(), part[:, 0].mean())
        for z, r, gap in zip(zone, inner, arc_gap, strict=True):
            probe = r - gap - mugs.WALL_CHORD - 3e-4
            assert tri.find_simplex([probe * math.cos(a), probe * math.sin(a), z]) < 0, (g.name, z)
        for z in floor:
            assert tri.find_simplex([0.0, 0.0, z]) < 0, (g.name, z)


def test_export_and_load_round_trip(tmp_path):
    paths = export_mugs(tmp_path / "mugs", 3)
    assert [p.name for p in paths] == ["mug-0000.obj", "mug-0001.obj", "mug-0002.obj"]
    for i, path in enumerate(paths):
        loaded = load_mesh(path)
        original = mugs.mug(i).vertices
        # the loader centres the bounding box in x, y and stands the mesh on z = 0
        lo, hi = original.min(axis=0), original.max(axis=0)
        shift = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        assert np.allclose(loaded.vertices, original - shift, atol=2e-6)
        assert loaded.is_watertight
    library = MeshLibrary(tmp_path / "mugs", cache_dir=tmp_path / "cache")
    assert library.files == ("mug-0000.obj", "mug-0001.obj", "mug-0002.obj")
    spec = library.spec(1)
    assert spec == {"kind": "mesh", "file": "mug-0001.obj", "sha256": file_sha256(paths[1])}


def test_vhacd_decomposition_is_cached_by_hash(tmp_path):
    export_mugs(tmp_path / "mugs", 1)
    library = MeshLibrary(tmp_path / "mugs", cache_dir=tmp_path / "cache")
    spec = library.spec(0)
    first = library.geometry(spec["file"], spec["sha256"])
    assert library.last_cache_hit is False
    assert len(first.convex_parts) >= 2
    again = MeshLibrary(tmp_path / "mugs", cache_dir=tmp_path / "cache")
    second = again.geometry(spec["file"], spec["sha256"])
    assert again.last_cache_hit is True
    pairs = zip(first.convex_parts, second.convex_parts, strict=True)
    assert all(np.array_equal(a, b) for a, b in pairs)
    # the hulls enclose the mesh's bounding box (up to V-HACD's voxel resolution)
    pts = np.vstack(first.convex_parts)
    assert np.allclose(pts.min(axis=0), first.vertices.min(axis=0), atol=3e-3)
    assert np.allclose(pts.max(axis=0), first.vertices.max(axis=0), atol=3e-3)
    # a changed file is refused
    (tmp_path / "mugs" / "mug-0000.obj").write_text(
        (tmp_path / "mugs" / "mug-0000.obj").read_text() + "\n# edited\n"
    )
    with pytest.raises(InvalidInputError, match="changed since the spec was drawn"):
        again.geometry(spec["file"], spec["sha256"])


def test_mesh_loader_rejects_bad_files(tmp_path):
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_mesh(tmp_path / "missing.obj")
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    with pytest.raises(InvalidInputError, match="is empty"):
        load_mesh(empty)
    no_faces = tmp_path / "points.obj"
    no_faces.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InvalidInputError, match="no triangles"):
        load_mesh(no_faces)
    wrong = tmp_path / "mug.ply"
    wrong.write_text("ply\n")
    with pytest.raises(InvalidInputError, match="OBJ or STL"):
        load_mesh(wrong)
    with pytest.raises(InvalidInputError, match="is not a directory"):
        MeshLibrary(tmp_path / "nowhere")
    (tmp_path / "only_text").mkdir()
    (tmp_path / "only_text" / "notes.txt").write_text("hello")
    with pytest.raises(InvalidInputError, match=r"no \.obj or \.stl"):
        MeshLibrary(tmp_path / "only_text")


def test_mesh_loader_catches_wrong_units_and_scale(tmp_path):
    (path,) = export_mugs(tmp_path, 1)
    # a file in metres read as millimetres is a 0.1 mm speck: refused, with the likely unit
    with pytest.raises(InvalidInputError, match=r"units=.*is the file in m"):
        load_mesh(path, units="mm")
    # the same mug written in millimetres and read as metres is 100 m across: refused
    mesh = mugs.mug(0).trimesh()
    mm = tmp_path / "mug_mm.stl"
    mesh.apply_scale(1000.0)
    mesh.export(str(mm))
    with pytest.raises(InvalidInputError, match=r"is the file in mm"):
        load_mesh(mm)
    assert load_mesh(mm, units="mm").extents.max() == pytest.approx(
        mugs.mug(0).trimesh().extents.max(), rel=1e-6
    )
    with pytest.raises(InvalidInputError, match="scale"):
        load_mesh(path, scale=-1.0)
    with pytest.raises(InvalidInputError, match="units"):
        load_mesh(path, units="inch")
    # ShapeNet meshes are y-up: the loader turns them z-up
    y_up = mugs.mug(0).trimesh()
    y_up.vertices = np.stack([y_up.vertices[:, 0], y_up.vertices[:, 2], -y_up.vertices[:, 1]], 1)
    y_path = tmp_path / "y_up.obj"
    y_up.export(str(y_path))
    assert load_mesh(y_path, up_axis="y").extents[2] == pytest.approx(
        mugs.mug(0).top_height, rel=1e-6
    )


# --------------------------------------------------------------------------- bad meshes (#13)


def _bad_meshes(folder):
    """Every kind of bad user mesh of issue 13's table, as files in ``folder``."""
    folder.mkdir()
    (folder / "flat.obj").write_text(
        "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0\nf 1 2 3\nf 2 4 3\n"
    )
    (folder / "nan.obj").write_text(
        "v nan 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 2 3\nf 1 2 4\n"
    )
    rng = np.random.default_rng(0)
    (folder / "junk.obj").write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    (folder / "huge_claim.stl").write_bytes(b"\0" * 80 + (4_000_000_000).to_bytes(4, "little"))
    lines = [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in rng.random((500_000, 3)) * 0.05]
    (folder / "big.obj").write_text("\n".join(lines) + "\nf 1 2 3\n")
    return {
        "flat.obj": "flat or degenerate",
        "nan.obj": "non-finite vertex coordinate",
        "junk.obj": "not an OBJ file: not UTF-8 text",
        "huge_claim.stl": "claims 4000000000 triangles",
        "big.obj": "500000 vertices, more than the cap",
    }


def test_each_bad_mesh_is_refused_with_one_line(tmp_path):
    import time

    expected = _bad_meshes(tmp_path / "bad")
    for name, reason in expected.items():
        t0 = time.perf_counter()
        with pytest.raises(InvalidInputError) as info:
            load_mesh(tmp_path / "bad" / name)
        assert reason in str(info.value), (name, str(info.value))
        assert name in str(info.value)
        assert "\n" not in str(info.value)
        assert time.perf_counter() - t0 < 30, name
    # the vertex cap has an override
    mesh = tmp_path / "ok.obj"
    export_mugs(tmp_path / "one", 1)
    mesh.write_bytes((tmp_path / "one" / "mug-0000.obj").read_bytes())
    with pytest.raises(InvalidInputError, match="max_vertices"):
        load_mesh(mesh, max_vertices=100)
    assert len(load_mesh(mesh, max_vertices=100_000).vertices) > 100


def test_a_folder_with_a_bad_mesh_is_refused_when_the_task_is_made(tmp_path, run_cli):
    """The CLI prints one line and exits 2 before creating the run folder."""
    export_mugs(tmp_path / "mine", 2)
    (tmp_path / "mine" / "flat.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")
    out = tmp_path / "run"
    args = ["run", "--task", "grasp", "--preset", "smoke", "--out", str(out)]
    args += [
        "--set",
        "task_params.real=meshes",
        "--set",
        f"task_params.mesh_folder={tmp_path / 'mine'}",
    ]
    proc = run_cli(*args, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "flat.obj" in proc.stderr
    assert "flat or degenerate" in proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]  # the error is one line
    assert "flat.obj" in last
    assert "flat or degenerate" in last
    # nothing that blocks the corrected command: at most the run's config, no work done
    left = {p.name for p in out.iterdir()} if out.exists() else set()
    assert left <= {".lock", "config.toml", "run.json"}


def test_vhacd_runs_under_a_time_limit_and_leaves_nothing(tmp_path):
    export_mugs(tmp_path / "m", 1)
    mesh = load_mesh(tmp_path / "m" / "mug-0000.obj")
    with pytest.raises(InvalidInputError, match="did not finish within"):
        convex_decomposition(mesh, "abc", tmp_path / "cache", timeout=0.01)
    folder = tmp_path / "cache" / "grasp" / "vhacd"
    assert list(folder.iterdir()) == []  # no temporary folder, no half-written result
    hulls, hit = convex_decomposition(mesh, "abc", tmp_path / "cache")  # the corrected call
    assert not hit
    assert len(hulls) >= 2
