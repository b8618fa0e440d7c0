"""Robot packages: ``package://NAME/...`` URIs and meshes MuJoCo cannot read, for URDFs from robot packages.

URDFs shipped by robot packages (ROS description packages, ``example-robot-data``) name their meshes
``package://NAME/path``. :func:`package_folders` lists where a package ``NAME`` is looked for, in this order:

1. ``--package-path DIR`` folders given by the caller (a folder holding ``NAME/``, or the folder ``NAME`` itself);
2. ``ROS_PACKAGE_PATH`` entries (same rule, as ROS 1 does), then ``AMENT_PREFIX_PATH`` prefixes (``PREFIX/share``,
   as ROS 2 does);
3. the ``share`` folders of installed Python distributions, found from each distribution's installed-file list
   (``importlib.metadata``; e.g. ``example-robot-data`` installs ``site-packages/cmeel.prefix/share/
   example-robot-data/...``), and ``sys.prefix/share``.

:func:`prepare_urdf` rewrites a URDF for MuJoCo: every mesh MuJoCo will load is resolved (``package://``,
``file://`` or a path relative to the URDF) and copied into an asset folder beside the output; a mesh in a format
MuJoCo cannot decode (``.dae`` and others), or of its own formats but unreadable to it (an ASCII or corrupt STL),
is converted to STL with ``trimesh``; one that cannot be converted is
replaced by a box of its bounds (or a 1 cm sphere when the file cannot be read at all), with a note naming it.
In a URDF the link inertials come from ``<inertial>``, never from the geometry, so a mesh never changes the
dynamics. ``<visual>`` elements are dropped, as MuJoCo's URDF importer does by default (``discardvisual``).
"""

from __future__ import annotations

import importlib.metadata
import os
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from fjr_mujoco.errors import ModelError

__all__ = ["MUJOCO_MESH_SUFFIXES", "PackageNotFoundError", "PreparedURDF", "package_folders", "prepare_urdf",
           "resolve_uri"]

#: Mesh file types MuJoCo 4.x decodes itself.
MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")
PLACEHOLDER_RADIUS = 0.01  # m, sphere standing in for a mesh file that cannot be read


class PackageNotFoundError(ModelError, FileNotFoundError):
    """A ``package://`` URI (or a mesh path) names a file that is in none of the searched folders."""


def _share_dirs_of_distributions() -> list[Path]:
    """``share`` folders that installed Python distributions put files into (e.g. ``cmeel.prefix/share``)."""
    out: list[Path] = []
    seen: set[Path] = set()
    for dist in importlib.metadata.distributions():
        files = dist.files or []
        for f in files:
            parts = f.parts
            if "share" not in parts[:-1]:
                continue
            k = parts.index("share")
            root = Path(dist.locate_file(Path(*parts[: k + 1]))).resolve()
            if root not in seen:
                seen.add(root)
                if root.is_dir():
                    out.append(root)
            break  # one share root per distribution is enough (they install under one prefix)
    return out


def package_folders(package_path: tuple[str | os.PathLike[str], ...] | list = ()) -> list[tuple[Path, str]]:
    """Folders searched for ``package://NAME``, in order, each with where it came from.

    Each folder F is tried as ``F/NAME`` and, when ``F`` is itself named ``NAME``, as ``F``.
    """
    out: list[tuple[Path, str]] = [(Path(p), "--package-path") for p in package_path]
    for var in ("ROS_PACKAGE_PATH",):
        out += [(Path(p), var) for p in os.environ.get(var, "").split(os.pathsep) if p]
    out += [(Path(p) / "share", "AMENT_PREFIX_PATH") for p in os.environ.get("AMENT_PREFIX_PATH", "").split(
        os.pathsep) if p]
    out += [(p, "installed Python distributions") for p in _share_dirs_of_distributions()]
    sys_share = (Path(sys.prefix) / "share").resolve()
    if sys_share.is_dir():
        out.append((sys_share, "sys.prefix"))
    unique: dict[Path, str] = {}
    for f, origin in out:
        unique.setdefault(f, origin)
    return list(unique.items())


def resolve_uri(uri: str, base_dir: Path, folders: list[tuple[Path, str]], *, what: str = "mesh") -> Path:
    """The existing file a URDF ``filename`` names: ``package://NAME/rest``, ``file://PATH``, or a path relative to
    ``base_dir``. Raises :class:`PackageNotFoundError` naming the URI and every folder searched."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        name, _, sub = rest.partition("/")
        if not name or not sub:
            raise PackageNotFoundError(f"{what} '{uri}': expected package://NAME/path")
        tried = []
        for folder, origin in folders:
            for root in ((folder / name), folder) if folder.name == name else ((folder / name),):
                cand = root / sub
                tried.append(f"{root} ({origin})")
                if cand.is_file():
                    return cand
        listing = "; ".join(dict.fromkeys(tried)) or "(none)"
        raise PackageNotFoundError(
            f"{what} '{uri}': package '{name}' has no such file in any searched folder: {listing}. Add the folder "
            f"that holds '{name}/' with --package-path DIR (or ROS_PACKAGE_PATH)")
    path = Path(uri[len("file://"):]) if uri.startswith("file://") else Path(uri)
    if not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        raise PackageNotFoundError(f"{what} '{uri}': file '{path}' does not exist")
    return path


@dataclass
class PreparedURDF:
    """A URDF rewritten for MuJoCo. ``xml``: the text (mesh filenames absolute paths into ``asset_dir``);
    ``copied``: meshes copied as they are; ``converted``: (source, STL written); ``replaced``: (source, reason);
    ``notes``: one line per thing the caller should print."""

    xml: str
    asset_dir: Path
    copied: list[Path] = field(default_factory=list)
    converted: list[tuple[Path, Path]] = field(default_factory=list)
    replaced: list[tuple[str, str]] = field(default_factory=list)
    dropped_visuals: int = 0
    notes: list[str] = field(default_factory=list)


def _unique(asset_dir: Path, stem: str, suffix: str, used: set[str]) -> Path:
    name = f"{stem}{suffix}"
    k = 1
    while name.lower() in used:
        name = f"{stem}_{k}{suffix}"
        k += 1
    used.add(name.lower())
    return asset_dir / name


def _convert(src: Path, dst: Path) -> str | None:
    """Write ``src`` as an STL at ``dst`` with trimesh; None on success, else the reason."""
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh is a runtime dependency
        return "trimesh is not installed"
    try:
        mesh = trimesh.load(str(src), force="mesh")
        if mesh.is_empty or len(mesh.faces) == 0:
            return "no triangles"
        mesh.export(str(dst), file_type="stl")
    except Exception as exc:  # noqa: BLE001 - any decoder failure means "cannot convert"; reported, not raised
        return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
    return None


def _mujoco_cannot_read(src: Path) -> str | None:
    """None if MuJoCo decodes the mesh file ``src`` (of a format it reads), else its reason (one line)."""
    from xml.sax.saxutils import quoteattr

    import mujoco
    try:
        mujoco.MjModel.from_xml_string(f'<mujoco><asset><mesh name="m" file={quoteattr(str(src.resolve()))}/>'
                                       '</asset></mujoco>')
    except Exception as exc:  # noqa: BLE001 - any decoder failure: the mesh is converted or replaced instead
        return "MuJoCo cannot read it: " + " ".join(str(exc).split("Element name")[0].split())
    return None


def _bounds(src: Path) -> tuple[list[float], list[float]] | None:
    try:
        import trimesh
        mesh = trimesh.load(str(src), force="mesh")
        lo, hi = mesh.bounds
        return [float(x) for x in (lo + hi) / 2], [max(float(x) / 2, 1e-4) for x in (hi - lo)]
    except Exception:  # noqa: BLE001 - no bounds: a placeholder sphere is used
        return None


def prepare_urdf(path: Path, asset_dir: Path, *, package_path=()) -> PreparedURDF:
    """Rewrite the URDF at ``path`` so MuJoCo can load it (see the module docstring); meshes go to ``asset_dir``
    (created). Raises :class:`PackageNotFoundError` for a mesh that cannot be found, naming it and the folders
    searched."""
    import shutil

    tree = ET.parse(path)
    root = tree.getroot()
    folders = package_folders(tuple(package_path))
    prep = PreparedURDF(xml="", asset_dir=asset_dir)
    keep_visual = any(c.get("discardvisual") == "false" for c in root.iter("compiler"))
    if not keep_visual:
        for link in root.iter("link"):
            for vis in list(link.findall("visual")):
                link.remove(vis)
                prep.dropped_visuals += 1
    used: set[str] = set()
    done: dict[Path, Path | None] = {}
    for parent in root.iter():
        for geometry in list(parent.findall("geometry")):
            mesh = geometry.find("mesh")
            if mesh is None or mesh.get("filename") is None:
                continue
            uri = mesh.get("filename")
            src = resolve_uri(uri, path.parent, folders, what=f"{path.name}: mesh")
            if src not in done:
                asset_dir.mkdir(parents=True, exist_ok=True)
                unread = _mujoco_cannot_read(src) if src.suffix.lower() in MUJOCO_MESH_SUFFIXES else ""
                if unread is None:
                    dst = _unique(asset_dir, src.stem, src.suffix.lower(), used)
                    shutil.copyfile(src, dst)
                    prep.copied.append(src)
                    done[src] = dst
                else:  # a format MuJoCo cannot decode, or a file of its own formats it cannot read (e.g. corrupt)
                    dst = _unique(asset_dir, src.stem, ".stl", used)
                    why = _convert(src, dst)
                    if why is None:
                        prep.converted.append((src, dst))
                        done[src] = dst
                    else:
                        prep.replaced.append((uri, f"{unread}; {why}" if unread else why))
                        done[src] = None
            dst = done[src]
            if dst is not None:
                mesh.set("filename", str(dst))
                continue
            # replace the mesh by a box of its bounds (a sphere when unreadable); URDF inertials are unaffected
            geometry.remove(mesh)
            b = _bounds(src)
            scale = [float(s) for s in (mesh.get("scale") or "1 1 1").split()]
            if b is None:
                ET.SubElement(geometry, "sphere", radius=f"{PLACEHOLDER_RADIUS:g}")
            else:
                centre, half = b
                ET.SubElement(geometry, "box", size=" ".join(f"{2 * h * s:g}" for h, s in zip(half, scale,
                                                                                                  strict=True)))
                if any(abs(c) > 1e-9 for c in centre):
                    origin = parent.find("origin")
                    if origin is None:
                        origin = ET.SubElement(parent, "origin")
                    xyz = [float(v) for v in (origin.get("xyz") or "0 0 0").split()]
                    # exact when the origin has no rotation (the usual case for mesh geoms); otherwise approximate
                    origin.set("xyz", " ".join(f"{x + c * s:g}" for x, c, s in zip(xyz, centre, scale, strict=True)))
    if prep.converted:
        prep.notes.append(f"converted {len(prep.converted)} mesh(es) MuJoCo cannot read to STL with trimesh: "
                          + ", ".join(s.name for s, _ in prep.converted))
    if prep.replaced:
        prep.notes.append("WARNING: replaced mesh(es) that could not be converted by simple geometry (visual only, "
                          "the URDF inertials are kept): " + "; ".join(f"{u} ({w})" for u, w in prep.replaced))
    if prep.dropped_visuals:
        prep.notes.append(f"dropped {prep.dropped_visuals} <visual> element(s) (MuJoCo's URDF default "
                          "discardvisual); the collision geometry is drawn instead")
    prep.xml = ET.tostring(root, encoding="unicode")
    return prep
