"""Loading a URDF into Pinocchio: the text of a file, the ``Model`` and its visual or collision
``GeometryModel`` with the meshes resolved (``package://``, ``file://`` or relative to the URDF),
what urdfdom prints on the way folded into one :class:`~toolkit.errors.ModelError`.

Used by :class:`~toolkit.arm.model.ArmModel` and for any URDF drawn without joint groups
(:func:`load_urdf_geometry`, e.g. a robot arm).
"""

from __future__ import annotations

import re
import sysconfig
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from toolkit.errors import ModelError
from toolkit.runtime import native_stderr


@dataclass(frozen=True)
class GeometrySource:
    """Where a URDF came from, to resolve its meshes: ``name`` for messages, ``base_dir`` for
    relative file names, ``package_dirs`` for ``package://`` URIs (each holds package folders)."""

    name: str
    base_dir: Path | None = None
    package_dirs: tuple[str | Path, ...] = ()


def example_robot_data_dir() -> Path:
    """The folder that holds the ``example-robot-data`` package of the installed wheel (its
    URDFs name meshes ``package://example-robot-data/robots/...``)."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"


_KINDS = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION,
          "collision_raw": pin.GeometryType.COLLISION}


def _package_dirs(src: GeometrySource) -> list[str]:
    dirs = [str(Path(d)) for d in src.package_dirs]
    for d in dirs:
        if not Path(d).is_dir():
            raise ModelError(f"package dir {d}: not a folder")
    return [*dirs, str(example_robot_data_dir())]


def resolve_mesh(filename: str, src: GeometrySource) -> Path | None:
    """Path of a URDF mesh file name (``package://pkg/rel``, ``file://abs`` or a path relative to
    the URDF's folder), or None when no candidate exists."""
    m = re.match(r"^package://([^/]+)/(.*)$", filename)
    if m:
        candidates = [Path(d) / m.group(1) / m.group(2) for d in _package_dirs(src)]
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    else:
        p = Path(filename)
        candidates = [p] if p.is_absolute() else ([src.base_dir / p] if src.base_dir is not None else [])
    return next((c for c in candidates if c.is_file()), None)


def load_geometry(model: pin.Model, urdf: str, kind: str, src: GeometrySource) -> pin.GeometryModel:
    """Visual or collision ``GeometryModel`` of ``urdf`` for ``model`` (Pinocchio
    ``buildGeomFromUrdfString``). A mesh that cannot be found raises :class:`ModelError` naming
    the file and the link, before Pinocchio is asked; one that Pinocchio cannot load (not a mesh
    format it reads) names them too, and what urdfdom prints is folded into the error (:func:`_native`)."""
    tag = "visual" if kind == "visual" else "collision"
    root = ET.fromstring(urdf)
    meshes = []
    for link in root.findall("link"):
        for el in link.findall(f"{tag}/geometry/mesh"):
            name = el.get("filename") or ""
            found = resolve_mesh(name, src)
            if found is None:
                dirs = ", ".join(_package_dirs(src))
                raise ModelError(f"{src.name}: link {link.get('name')!r} {tag} mesh {name!r} not found "
                                 f"(package dirs: {dirs}; pass --package-dir DIR)")
            meshes.append((link.get("name"), name, str(found)))
    try:
        return _native(src.name, f"the {tag} geometry", pin.buildGeomFromUrdfString, model, urdf, _KINDS[kind],
                       package_dirs=_package_dirs(src))
    except _NativeError as exc:
        # Every mesh was found above: a load failure is the file's content, not the package dirs.
        detail = exc.detail.replace("; Hint: the mesh directory may be wrong.", "")
        for link_name, name, path in meshes:
            if path in detail or (name and name in detail):
                raise ModelError(f"{src.name}: link {link_name!r} {tag} mesh {name!r}: cannot be loaded "
                                 f"({detail})") from None
        raise ModelError(f"{src.name}: Pinocchio could not build the {tag} geometry ({detail})") from None


def read_urdf(path: Path) -> str:
    """The text of a URDF file (UTF-8, a byte-order mark allowed); ``ModelError`` naming the path
    if it cannot be read or is not UTF-8 text."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start}); a URDF is "
                         "UTF-8 XML") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot read URDF ({exc.strerror})") from None


def build_model(text: str, source: str) -> pin.Model:
    """Pinocchio's model of the URDF ``text`` (``pin.buildModelFromXML``), what urdfdom prints
    folded into one :class:`ModelError` naming ``source`` (:func:`_native`)."""
    return _native(source, "the model", pin.buildModelFromXML, text)


class _NativeError(ModelError):
    """A Pinocchio URDF parse failed; ``detail``: urdfdom's and Pinocchio's messages on one line."""

    def __init__(self, message: str, detail: str) -> None:
        super().__init__(message)
        self.detail = detail


def _native(source: str, what: str, build: Callable, *args, **kwargs):
    """``build(*args, **kwargs)`` (a Pinocchio URDF parse) with fd 2 captured
    (:mod:`toolkit.runtime.native_stderr`): a failure, or an ``Error:`` urdfdom printed while going on
    (it drops what it cannot parse, e.g. a ``<visual>`` with a NaN size), is one
    :class:`ModelError` naming ``source`` with urdfdom's and Pinocchio's messages on one line;
    anything else captured is passed on to stderr."""
    out = None
    try:
        with native_stderr.capture() as out:
            result = build(*args, **kwargs)
    except Exception as exc:  # Pinocchio raises plain ValueError/RuntimeError
        detail = native_stderr.one_line("\n".join([*(out.errors if out is not None else []), str(exc)]))
        raise _NativeError(f"{source}: Pinocchio could not build {what} ({detail})", detail) from None
    except BaseException:  # Ctrl-C: what was captured still goes where it was going
        if out is not None:
            native_stderr.pass_on(out)
        raise
    if out.errors:
        detail = native_stderr.one_line("\n".join(out.errors))
        raise ModelError(f"{source}: urdfdom could not parse part of the URDF, building {what} ({detail})")
    native_stderr.pass_on(out)
    return result


def load_urdf_geometry(path: str | Path, package_dirs: Sequence[str | Path] = ()
                       ) -> tuple[pin.Model, pin.GeometryModel]:
    """Any URDF (no joint groups needed, e.g. a robot arm): its Pinocchio model and visual
    ``GeometryModel``. Only parsed (XML, then Pinocchio), not held to :func:`toolkit.arm.urdf.validate_urdf`:
    drawing needs no dynamics (a UR5's massless ``ee_link`` is fine here)."""
    path = Path(path)
    text = read_urdf(path)
    try:
        ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not well-formed XML ({exc})") from None
    model = build_model(text, str(path))
    return model, load_geometry(model, text, "visual", GeometrySource(str(path), path.parent, tuple(package_dirs)))
