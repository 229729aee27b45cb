"""``GraspTask``: the paper's mug-grasping example (§V-B) as a ``simulators.Task`` named "grasp".

Environments (JSON specs)::

    {"object": {"kind": "cylinder", "inner_radius": r_i, "outer_radius": r_o, "height": h},
     "pose": {"x": x, "y": y, "yaw": yaw}}
    {"object": {"kind": "mug", "set": "procedural-v3", "index": i}, "pose": {...}}
    {"object": {"kind": "mesh", "file": "relative/path.obj", "sha256": "..."}, "pose": {...}}

with the pose from ``envs.POSE_RANGES`` (the paper's, upright objects).

- ``sample_real`` (the real distribution D): a mug drawn uniformly from the first ``n_mugs`` of
  the procedural set (``mugs``; mug i is built from seed i, so D is uniform over that finite set,
  times the pose), or, with ``real="meshes"``, a file drawn uniformly from ``mesh_folder``.
- ``sample_generated`` (D_gen): a hollow cylinder with the paper's size rules
  (``shapes.sample_cylinder_dims``), parameters in ``generator_defaults``.

Policy: θ = z ∈ R¹⁰, the latent input of the frozen grasp network (``network``, ``policy``);
``initial_params() = 0`` is the mean of the untrained latent prior N(0, I). Episode and cost: see
``scene``; the cost is 0 if the object is lifted 10 cm and held clear of the table after 2 s,
else 1.

Each task object owns (lazily) one PyBullet DIRECT client, reused for every rollout; object
geometries and each environment's observation (image encoding and seen top: they do not depend
on θ) are cached per process, which changes no result: a rollout is a pure function of
(θ, spec, network weights). The task pickles without its client, so process pools can ship it.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pac_certify.errors import InvalidInputError

from ..base import EnvSpec, Task
from . import meshes, mugs, shapes
from .camera import DepthCamera
from .envs import POSE_RANGES, describe_object, sample_pose
from .network import WEIGHTS_FILE, GraspNetwork, default_network
from .policy import LATENT_DIM, Observation, command, observe
from .robot import ROBOTS
from .scene import EpisodeSettings, Grasp, GraspOutcome, GraspScene

__all__ = ["POSE_RANGES", "EpisodeRecord", "GraspTask"]

_GEOMETRY_CACHE = 512
_OBSERVATION_CACHE = 4096


@dataclass(frozen=True)
class EpisodeRecord:
    """Everything one rollout saw and did (for plots and debugging)."""

    image: np.ndarray | None  # normalised depth image (None when the observation was cached)
    observation: Observation
    grasp: Grasp
    outcome: GraspOutcome

    @property
    def cost(self) -> float:
        return 0.0 if self.outcome.success else 1.0


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _number(d: Mapping[str, Any], key: str, where: str) -> float:
    value = d.get(key) if isinstance(d, Mapping) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InvalidInputError(f"env {where}.{key} must be a finite number, got {value!r}")
    return float(value)


class GraspTask(Task):
    """A Franka Panda hand grasping an object seen by an overhead depth camera (paper §V-B)."""

    name: ClassVar[str] = "grasp"
    generator_defaults: ClassVar[Mapping[str, Any]] = dict(shapes.GENERATOR_DEFAULTS)

    def __init__(
        self,
        real: str = "mugs",
        n_mugs: int = 500,
        mesh_folder: str | None = None,
        mesh_units: str = "m",
        mesh_scale: float = 1.0,
        mesh_up_axis: str = "z",
        cache_dir: str | None = None,
        robot: str = "hand",
        network: str | None = None,
        mesh_max_vertices: int = meshes.MAX_VERTICES,
        mesh_max_faces: int = meshes.MAX_FACES,
        vhacd_timeout: float = meshes.VHACD_TIMEOUT,
    ):
        if real not in ("mugs", "meshes"):
            raise InvalidInputError(f"real must be 'mugs' or 'meshes', got {real!r}")
        if isinstance(n_mugs, bool) or not isinstance(n_mugs, int) or n_mugs < 1:
            raise InvalidInputError(f"n_mugs must be an integer >= 1, got {n_mugs!r}")
        if real == "meshes" and mesh_folder is None:
            raise InvalidInputError("real='meshes' needs mesh_folder (a folder of OBJ/STL files)")
        if robot not in ROBOTS:
            raise InvalidInputError(f"robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
        if network is not None and not isinstance(network, str):
            raise InvalidInputError(f"network must be a path to a weights file, got {network!r}")
        self.real, self.n_mugs = real, n_mugs
        self.mesh_folder, self.mesh_units = mesh_folder, mesh_units
        self.mesh_scale, self.mesh_up_axis, self.cache_dir = mesh_scale, mesh_up_axis, cache_dir
        self.robot, self.network_file = robot, network
        self.mesh_max_vertices, self.mesh_max_faces = mesh_max_vertices, mesh_max_faces
        self.vhacd_timeout = vhacd_timeout
        self._meshes = (
            meshes.MeshLibrary(
                mesh_folder,
                units=mesh_units,
                scale=mesh_scale,
                up_axis=mesh_up_axis,
                cache_dir=cache_dir,
                max_vertices=mesh_max_vertices,
                max_faces=mesh_max_faces,
                vhacd_timeout=vhacd_timeout,
            )
            if mesh_folder is not None
            else None
        )
        self.camera = DepthCamera()
        self.settings = EpisodeSettings()
        self._network: GraspNetwork | None = None
        self._scene: GraspScene | None = None
        self._mesh_folder: tempfile.TemporaryDirectory | None = None
        self._geometries: OrderedDict[str, shapes.ObjectGeometry] = OrderedDict()
        self._observations: OrderedDict[str, Observation] = OrderedDict()
        self.profile = {"setup": 0.0, "camera": 0.0, "policy": 0.0, "physics": 0.0, "n": 0}

    # ------------------------------------------------------------------ protocol

    @property
    def policy_dim(self) -> int:
        return LATENT_DIM

    def initial_params(self) -> np.ndarray:
        """z = 0: the mean of the untrained latent prior N(0, I) (see ``policy``)."""
        return np.zeros(LATENT_DIM, dtype=np.float64)

    def config(self) -> dict[str, Any]:
        return {
            "real": self.real,
            "n_mugs": self.n_mugs,
            "mesh_folder": self.mesh_folder,
            "mesh_units": self.mesh_units,
            "mesh_scale": self.mesh_scale,
            "mesh_up_axis": self.mesh_up_axis,
            "cache_dir": self.cache_dir,
            "robot": self.robot,
            "network": self.network_file,
            "mesh_max_vertices": self.mesh_max_vertices,
            "mesh_max_faces": self.mesh_max_faces,
            "vhacd_timeout": self.vhacd_timeout,
        }

    @property
    def network(self) -> GraspNetwork:
        """The frozen grasp network (the shipped weights unless ``network`` names a file)."""
        if self._network is None:
            path = self.network_file or str(WEIGHTS_FILE)
            self._network = default_network(path)
        return self._network

    def fingerprint(self) -> dict[str, str]:
        """Hashes of the data files a rollout depends on: the network's weights."""
        return {"grasp_network_sha256": self.network.sha256}

    def sample_real(self, rng: np.random.Generator) -> EnvSpec:
        """A real environment E ~ D: a mug of the procedural set (or a user mesh) and a pose."""
        if self.real == "meshes":
            obj: dict[str, Any] = self._meshes.spec(int(rng.integers(len(self._meshes.files))))
        else:
            obj = {"kind": "mug", "set": mugs.MUG_SET, "index": int(rng.integers(self.n_mugs))}
        return {"object": obj, "pose": sample_pose(rng)}

    def sample_generated(self, rng: np.random.Generator, **generator_params: Any) -> EnvSpec:
        """A synthetic environment from D_gen: a hollow cylinder (paper's size rules) and a pose."""
        unknown = sorted(set(generator_params) - set(self.generator_defaults))
        if unknown:
            raise InvalidInputError(
                f"unknown generator parameter {unknown[0]!r} for task 'grasp'; "
                f"known: {', '.join(self.generator_defaults)}"
            )
        params = {**self.generator_defaults, **generator_params}
        dims = shapes.sample_cylinder_dims(rng, **params)
        return {"object": {"kind": "cylinder", **dims}, "pose": sample_pose(rng)}

    def rollout(self, params: np.ndarray, env: EnvSpec) -> float:
        """C(π_z; E) ∈ {0, 1}: 0 if the object is lifted 10 cm and held clear of the table."""
        return self.run_episode(params, env).cost

    def presets(self) -> Mapping[str, Mapping[str, Any]]:
        from .presets import PRESETS

        return copy.deepcopy(PRESETS)

    def illustrate(self, params: np.ndarray, env: EnvSpec) -> list[tuple[str, str, Any]]:
        """The report's picture: a few real mugs, generator cylinders and the grasp of ``params``
        in ``env`` (``plot.grasp_figure``; needs matplotlib, the ``report`` extra)."""
        from .plot import grasp_figure

        obj = env.get("object", {}) if isinstance(env, Mapping) else {}
        if self.real == "mugs":
            first = int(obj["index"]) if obj.get("kind") == "mug" else 0
            shown = tuple(dict.fromkeys([first, 0, 1, 2]))[:3]
            real_words = "three mugs of the real set (the procedural mugs: the distribution D)"
        else:
            shown, real_words = (), "no procedural mugs (the real set is the user's meshes)"
        figure = grasp_figure(self, mugs=shown, n_cylinders=2, params=params, env=env)
        caption = (
            f"Top: {real_words} and two hollow cylinders of the generative model D_gen that the "
            "grasp network and the prior policies were trained on. Bottom: the overhead 128×128 "
            "depth image of one environment, the grasp the policy chose (fingers in red, "
            "closing line dashed) and its outcome."
        )
        return [("Mugs, cylinders and one grasp", caption, figure)]

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
            self._scene = None
        if self._mesh_folder is not None:
            self._mesh_folder.cleanup()
            self._mesh_folder = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_scene"] = None
        state["_mesh_folder"] = None
        state["_network"] = None
        state["_geometries"] = OrderedDict()
        state["_observations"] = OrderedDict()
        return state

    # ------------------------------------------------------------------ episode

    def geometry(self, obj: Mapping[str, Any]) -> shapes.ObjectGeometry:
        """The ``ObjectGeometry`` of a spec's ``object`` part (cached per process)."""
        key = _canonical(obj)
        if key in self._geometries:
            self._geometries.move_to_end(key)
            return self._geometries[key]
        kind = obj.get("kind") if isinstance(obj, Mapping) else None
        if kind == "cylinder":
            geom = shapes.hollow_cylinder(
                _number(obj, "inner_radius", "object"),
                _number(obj, "outer_radius", "object"),
                _number(obj, "height", "object"),
            )
        elif kind == "mug":
            if obj.get("set") != mugs.MUG_SET:
                raise InvalidInputError(
                    f"env object.set must be {mugs.MUG_SET!r}, got {obj.get('set')!r}"
                )
            geom = mugs.mug(obj.get("index"))
        elif kind == "mesh":
            if self._meshes is None:
                raise InvalidInputError("a 'mesh' env needs the task's mesh_folder")
            geom = self._meshes.geometry(str(obj.get("file")), str(obj.get("sha256")))
        else:
            raise InvalidInputError(
                f"env object.kind must be 'cylinder', 'mug' or 'mesh', got {kind!r}"
            )
        tallest = self.settings.start_height - 0.03
        if geom.top_height > tallest:
            raise InvalidInputError(
                f"object {describe_object(obj)} is {geom.top_height:.3f} m tall; the gripper "
                f"starts {self.settings.start_height} m above the table, so objects up to "
                f"{tallest:.2f} m can be grasped (check mesh_units / mesh_scale)"
            )
        self._geometries[key] = geom
        while len(self._geometries) > _GEOMETRY_CACHE:
            self._geometries.popitem(last=False)
        return geom

    def _scene_(self, key: str | None = None) -> GraspScene:
        """The scene, replaced by a new one when it has no room for object ``key``'s shapes
        (``scene.SHAPE_BUDGET``: PyBullet frees shapes only with the client)."""
        if self._scene is not None and key is not None and not self._scene.has_room(key):
            self._scene.close()
            self._scene = None
        if self._scene is None:
            if self._mesh_folder is None:  # one for every scene of this task (see GraspScene)
                self._mesh_folder = tempfile.TemporaryDirectory(prefix="pac-certify-meshes-")
            self._scene = GraspScene(
                self.camera,
                settings=self.settings,
                robot=self.robot,
                mesh_folder=self._mesh_folder.name,
            )
        return self._scene

    def _parse(self, params: np.ndarray, env: EnvSpec) -> tuple[np.ndarray, tuple, Mapping]:
        z = np.asarray(params, dtype=np.float64)
        if z.shape != (LATENT_DIM,) or not np.isfinite(z).all():
            raise InvalidInputError(
                f"params must be {LATENT_DIM} finite numbers (the latent z), got shape {z.shape}"
            )
        if not isinstance(env, Mapping) or "object" not in env or "pose" not in env:
            raise InvalidInputError("env must be a dict with 'object' and 'pose' entries")
        pose = tuple(_number(env["pose"], k, "pose") for k in ("x", "y", "yaw"))
        return z, pose, env["object"]

    def run_episode(
        self, params: np.ndarray, env: EnvSpec, *, keep_image: bool = False
    ) -> EpisodeRecord:
        """One rollout with everything it saw and did; ``rollout`` is its cost."""
        t0 = time.perf_counter()
        z, (x, y, yaw), obj = self._parse(params, env)
        geom = self.geometry(obj)
        object_key = _canonical(obj)
        scene = self._scene_(object_key)
        scene.place_object(object_key, geom, x, y, yaw)
        t1 = time.perf_counter()
        key = _canonical({"object": obj, "pose": [x, y, yaw]})
        observation = self._observations.get(key)
        image = None
        if observation is None or keep_image:
            image = self.camera.normalise(scene.render_depth())
        if observation is None:
            observation = observe(image, self.camera, self.network)
            self._observations[key] = observation
            while len(self._observations) > _OBSERVATION_CACHE:
                self._observations.popitem(last=False)
        else:
            self._observations.move_to_end(key)
        t2 = time.perf_counter()
        grasp = command(observation, z, self.camera, self.network)
        t3 = time.perf_counter()
        outcome = scene.execute(grasp, observation.top)
        t4 = time.perf_counter()
        p = self.profile
        p["setup"] += t1 - t0
        p["camera"] += t2 - t1
        p["policy"] += t3 - t2
        p["physics"] += t4 - t3
        p["n"] += 1
        return EpisodeRecord(image, observation, grasp, outcome)

    def evaluate(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs of P policies on n environments (P × n), environment by environment.

        Each environment's observation is computed once and reused for the P policies; the
        numbers are exactly ``rollout``'s.
        """
        params_batch = np.atleast_2d(np.asarray(params_batch, dtype=np.float64))
        out = np.empty((len(params_batch), len(envs)), dtype=np.float64)
        for j, env in enumerate(envs):
            for i, params in enumerate(params_batch):
                out[i, j] = self.rollout(params, env)
        return out
