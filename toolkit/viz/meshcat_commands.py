"""A :class:`~toolkit.viz.skeleton.Skeleton` as meshcat's own command messages (``SetObject``,
``SetTransform``, ``SetProperty``, ``SetAnimation``, lowered and packed with msgpack, as a meshcat
server would send them over its websocket): :func:`build_scene` places the bodies, segments,
markers, targets and the hand trace in meshcat's z-up display frame, sets the camera, and animates
every moving node at the skeleton's own times. The offline page (:mod:`toolkit.viz.scene`) and the
live viewer (:mod:`toolkit.viz.live`) replay the same commands.
"""

from __future__ import annotations

import uuid
import warnings
from collections.abc import Mapping

import numpy as np
import pinocchio as pin
import umsgpack
from numpy.typing import ArrayLike

from toolkit.errors import SynergyInputError
from toolkit.viz.skeleton import FLOOR_COLOR, TARGET_COLOR, TRACE_COLOR, Body, Skeleton

with warnings.catch_warnings():
    # meshcat's package import loads its (unused) ZMQ server module, which warns about pyzmq.
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat.geometry as mg
    from meshcat.animation import Animation, AnimationClip
    from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
    from meshcat.path import Path as MeshcatPath

ROOT = "/meshcat/preview"
"""meshcat path under which every node of a scene lives (deleting it clears the scene)."""
_UUID_NS = uuid.UUID("6c1f3a5e-2b7d-4c1e-9f0a-5d3e8b7a9c21")


def _uid(key: str) -> str:
    return str(uuid.uuid5(_UUID_NS, key))


def _mesh(key: str, geometry: mg.Geometry, material: mg.Material, kind=mg.Mesh) -> mg.Object:
    """meshcat object with deterministic ids (meshcat's uuid1 would embed time and MAC address)."""
    obj = kind(geometry, material)
    obj.uuid, geometry.uuid, material.uuid = _uid(key), _uid(key + "/geometry"), _uid(key + "/material")
    return obj


def _quat_y_to(d: np.ndarray) -> np.ndarray:
    """Quaternions (N,4) as three.js [x, y, z, w] rotating +y onto the unit vectors ``d`` (N,3)."""
    c = d[:, 1]
    axis = np.stack([d[:, 2], np.zeros_like(c), -d[:, 0]], axis=1)  # (0,1,0) x d
    quat = np.concatenate([axis, (1.0 + c)[:, None]], axis=1)
    flip = c < -1.0 + 1e-9  # antiparallel: half turn about x
    quat[flip] = [1.0, 0.0, 0.0, 0.0]
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


def _floats(a) -> list[float]:
    return [float(round(x, 6)) for x in np.asarray(a).ravel()]


def _mpath(path: str) -> MeshcatPath:
    return MeshcatPath(tuple(path.strip("/").split("/")))


class PreviewScene:
    """meshcat command messages, in order, and the HTML page replaying them."""

    def __init__(self) -> None:
        self.commands: list[dict] = []

    def _add(self, command) -> None:
        self.commands.append(command.lower())

    def set_object(self, path: str, obj) -> None:
        self._add(SetObject(obj, path=_mpath(path)))

    def set_transform(self, path: str, matrix: np.ndarray) -> None:
        cmd = SetTransform(np.asarray(matrix, dtype=float), _mpath(path))
        lowered = cmd.lower()
        lowered["matrix"] = _floats(lowered["matrix"])
        self.commands.append(lowered)

    def set_property(self, path: str, key: str, value) -> None:
        self._add(SetProperty(key, value, _mpath(path)))

    def set_animation(self, clips: Mapping[str, AnimationClip], loop: bool = True) -> None:
        """One animation of the clips, keyed by node path; plays on load (looping if ``loop``)."""
        animation = Animation(clips={_mpath(p): c for p, c in clips.items()})
        self._add(SetAnimation(animation, play=True, repetitions=1_000_000 if loop else 1))

    def packed(self) -> list[bytes]:
        """The commands packed with msgpack, floats as float32 (what three.js uses anyway): ~0.1 um
        at 1 m, a third smaller than float64."""
        return [umsgpack.packb(c, force_float_precision="single") for c in self.commands]


def _transform(pos: np.ndarray, quat: np.ndarray | None = None, scale: np.ndarray | None = None) -> np.ndarray:
    x, y, z, w = quat if quat is not None else (0.0, 0.0, 0.0, 1.0)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rot * (scale if scale is not None else np.ones(3))
    m[:3, 3] = pos
    return m


def _set_body(sc: PreviewScene, path: str, body: Body) -> None:
    """``set_object`` of one model body, deterministic ids."""
    material = mg.MeshLambertMaterial(color=body.color, opacity=body.opacity, transparent=body.opacity < 1.0)
    sc.set_object(path, _mesh(path, body.geometry, material))


def build_scene(skeleton: Skeleton, targets: Mapping[str, ArrayLike] | None = None) -> PreviewScene:
    """meshcat commands for ``skeleton`` (standing frame) and ``targets`` (name -> (3,) position,
    standing frame, m): geometry, camera, and one animation clip per moving node with keys at
    the skeleton's own times (seconds, so it plays at the recorded rate)."""
    sk = skeleton
    rd = np.asarray(sk.to_display, dtype=float)
    disp = {k: v @ rd.T for k, v in sk.points.items()}
    tgt = {}
    for k, given in (targets or {}).items():
        v = np.asarray(given, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise SynergyInputError(f"targets[{k!r}]: expected a finite (3,) position (m), got {v}")
        tgt[k] = rd @ v
    origins = [b.placements[:, :3, 3] @ rd.T for b in sk.bodies]
    everything = np.concatenate([*disp.values(), *origins, *(v[None] for v in tgt.values())])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    if sk.floor is not None:
        lo[2] = min(lo[2], sk.floor)
    centre = 0.5 * (lo + hi)
    extent = float(np.max(hi - lo))
    disp = {k: v - centre for k, v in disp.items()}
    tgt = {k: v - centre for k, v in tgt.items()}

    sc = PreviewScene()
    sc.set_property("/Background", "top_color", [0.98, 0.98, 0.98])
    sc.set_property("/Background", "bottom_color", [0.78, 0.81, 0.86])
    # meshcat's grid and axes sit at the display origin (the scene centre here): hide them and
    # draw a floor slab instead.
    sc.set_property("/Axes", "visible", False)
    sc.set_property("/Grid", "visible", False)
    if sk.floor is not None:
        floor = f"{ROOT}/floor"
        sc.set_object(floor, _mesh(floor, mg.Box([hi[0] - lo[0] + 1.0, hi[1] - lo[1] + 1.0, 0.01]),
                                   mg.MeshLambertMaterial(color=FLOOR_COLOR)))
        sc.set_transform(floor, _transform(np.array([0.0, 0.0, sk.floor - centre[2] - 0.005])))
    # Camera: in front of the subject and on the prosthetic side (display -y is the subject's
    # right), given in the camera's parent frame, which meshcat rotates by +90 deg about x.
    view = np.array([0.55, -0.75 * sk.side, 0.35])
    cam = view / np.linalg.norm(view) * max(1.05 * extent, 0.5)
    sc.set_property("/Cameras/default/rotated/<object>", "position", [float(cam[0]), float(cam[2]), float(-cam[1])])

    clips: dict[str, AnimationClip] = {}
    times = sk.t - sk.t[0]

    def place(path: str, pos: np.ndarray, turn: tuple[np.ndarray, np.ndarray] | None = None,
              appear: float | None = None, with_scale: bool = True) -> None:
        """Node ``path`` at ``pos`` (N, 3), turned and scaled by ``turn`` = (quaternions (N, 4),
        scales (N, 3)) if given; a clip when it moves or appears later."""
        moving = bool(np.ptp(pos, axis=0).max() > 1e-9)
        if turn is None:
            sc.set_transform(path, _transform(pos[0]))
        else:
            quat, scale = turn
            moving = moving or np.ptp(quat, axis=0).max() > 1e-9 or np.ptp(scale, axis=0).max() > 1e-9
            sc.set_transform(path, _transform(pos[0], quat[0], scale[0]))
        if not moving and appear is None:
            return
        clip = AnimationClip(fps=1)  # key times in seconds
        if moving:
            for k, tk in enumerate(times):
                clip.set_property(float(tk), "position", "vector3", _floats(pos[k]))
                if turn is not None:
                    clip.set_property(float(tk), "quaternion", "quaternion", _floats(turn[0][k]))
                    if with_scale:
                        clip.set_property(float(tk), "scale", "vector3", _floats(turn[1][k]))
        if appear is not None:
            ta = max(float(appear - sk.t[0]), 0.0)
            clip.set_property(0.0, "visible", "boolean", ta <= 0.0)
            clip.set_property(ta, "visible", "boolean", True)
            clip.set_property(float(times[-1]), "visible", "boolean", True)
        clips[path] = clip

    to_disp = np.eye(4)
    to_disp[:3, :3], to_disp[:3, 3] = rd, -centre
    for body in sk.bodies:
        path = f"{ROOT}/model/{body.name}"
        _set_body(sc, path, body)
        mats = np.einsum("ij,njk->nik", to_disp, body.placements)
        pos = mats[:, :3, 3]
        quat = np.array([pin.Quaternion(m[:3, :3]).coeffs() for m in mats])  # x, y, z, w
        scale = np.tile(body.scale, (mats.shape[0], 1))
        place(path, pos, (quat, scale), sk.appear.get(body.name), with_scale=False)
    for seg in sk.segments:
        a, b = disp[seg.a], disp[seg.b]
        vec = b - a
        length = np.maximum(np.linalg.norm(vec, axis=1), 1e-6)
        quat = _quat_y_to(vec / length[:, None])
        scale = np.stack([np.ones_like(length), length, np.ones_like(length)], axis=1)
        path = f"{ROOT}/segments/{seg.name}"
        sc.set_object(path, _mesh(path, mg.Cylinder(1.0, seg.radius), mg.MeshLambertMaterial(color=seg.color)))
        place(path, 0.5 * (a + b), (quat, scale), sk.appear.get(seg.name))
    for mk in sk.markers:
        path = f"{ROOT}/markers/{mk.name}"
        sc.set_object(path, _mesh(path, mg.Sphere(mk.radius), mg.MeshLambertMaterial(color=mk.color)))
        place(path, disp[mk.point], appear=sk.appear.get(mk.name))
    for name, pos in tgt.items():
        path = f"{ROOT}/targets/{name}"
        sc.set_object(path, _mesh(path, mg.Sphere(0.035 * max(extent / 1.8, 0.5)),
                                  mg.MeshLambertMaterial(color=TARGET_COLOR, opacity=0.85)))
        sc.set_transform(path, _transform(pos))
    if sk.trace is not None:
        path = f"{ROOT}/trace"
        line = mg.PointsGeometry(disp[sk.trace].T.astype(np.float32))
        sc.set_object(path, _mesh(path, line, mg.LineBasicMaterial(color=TRACE_COLOR, linewidth=2), kind=mg.Line))
    if clips:
        sc.set_animation(clips)
    return sc
