"""Files shipped with the package: scenes, sweep specs, facing caches and trained models.

They live in the project's top-level folders (``envs_mjcf/``, ``train/``) and are mapped into the
package as ``homing_jax.data.<kind>`` (``pyproject.toml``), so a wheel carries them under
``homing_jax/data/`` and :mod:`importlib.resources` finds them there. An editable install (or a
checkout on ``PYTHONPATH``) has no ``homing_jax.data`` package to import (setuptools' editable
finder cannot serve folders without ``__init__.py`` inside a regular package), so the
checkout's folders are read directly. Nothing is ever written there: caches computed at run time
go to :func:`user_cache_dir`.

=================  ======================  ========================================
kind               source folder           read by
=================  ======================  ========================================
``scenes``         ``envs_mjcf``           :func:`scene_file`, :func:`data_dir`
``specs``          ``train``               :func:`spec_file`
``sweeps``         ``train/sweeps``        :func:`spec_file`
``facing_cache``   ``train/facing_cache``  :func:`cache_file`
``models``         ``train/models``        :func:`model_file`
=================  ======================  ========================================
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

# kind -> its folder in a source checkout (read directly in an editable install or a checkout).
SOURCES = {
    "scenes": "envs_mjcf",
    "specs": "train",
    "sweeps": "train/sweeps",
    "facing_cache": "train/facing_cache",
    "models": "train/models",
}


def data_dir(kind: str) -> Path:
    """The folder of the packaged files of one ``kind`` (read only).

    Args:
        kind: one of ``scenes``, ``specs``, ``sweeps``, ``facing_cache``, ``models``.

    Returns:
        The folder (it may be missing only in a broken install).

    Raises:
        KeyError: an unknown kind.
    """
    if kind not in SOURCES:
        raise KeyError(f"unknown data kind '{kind}'; known: {', '.join(SOURCES)}")
    try:
        root = importlib.resources.files(f"homing_jax.data.{kind}")
    except ModuleNotFoundError:
        root = None
    if isinstance(root, os.PathLike):  # a regular package folder
        return Path(os.fspath(root))
    if root is not None:
        # A folder without __init__.py is a namespace package: files() gives a MultiplexedPath
        # over its search locations, whose entries are plain paths.
        for child in root.iterdir():
            return Path(os.fspath(child)).parent
    return Path(__file__).resolve().parent.parent / SOURCES[kind]  # editable install, checkout


def _named(kind: str, name: str, suffix: str) -> Path:
    """``name`` (with or without ``suffix``) among the packaged files of ``kind``."""
    folder = data_dir(kind)
    path = folder / (name if name.endswith(suffix) else name + suffix)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob(f"*{suffix}"))) or "(none)"
        raise KeyError(f"no packaged {kind} file '{name}'; known: {known}")
    return path


def scene_file(name: str) -> Path:
    """The MJCF file of a packaged scene, e.g. ``scene_file("room8")``."""
    return _named("scenes", name, ".xml")


def mjcf_dir() -> Path:
    """Return the folder that holds the scene files (``HOMING_JAX_MJCF`` overrides it)."""
    env = os.environ.get("HOMING_JAX_MJCF")
    if env:
        return Path(env)
    return data_dir("scenes")


def list_scenes() -> list[str]:
    """Names of the scenes shipped in ``envs_mjcf`` (files that include the robot)."""
    out = []
    for p in sorted(mjcf_dir().glob("*.xml")):
        if 'file="robot_waffle.xml"' in p.read_text():
            out.append(p.stem)
    return out


def model_file(name: str) -> Path:
    """A packaged trained model (flax msgpack), e.g. ``partitions_lidar_pose_mlp256``."""
    return _named("models", name, ".msgpack")


def spec_names() -> list[str]:
    """Names :func:`spec_file` accepts: ``train/*.toml`` stems and ``sweeps/<stem>``."""
    top = sorted(p.stem for p in data_dir("specs").glob("*.toml"))
    sweeps = sorted(f"sweeps/{p.stem}" for p in data_dir("sweeps").glob("*.toml"))
    return top + sweeps


def spec_file(name_or_path: str | os.PathLike) -> Path:
    """A sweep spec: an existing file as given, else the packaged spec of that name.

    A name is a spec's stem: ``quickstart`` (``train/sweeps/quickstart.toml``),
    ``dqn_room8_table1`` (``train/dqn_room8_table1.toml``); ``sweeps/NAME`` and the checkout
    path ``train/sweeps/NAME.toml`` name the same files, so the README's commands work from any
    folder. A stem found in both folders is the one in ``train/``; ``sweeps/NAME`` picks the other.

    Returns:
        The file; the path unchanged when it neither exists nor names a packaged spec (the
        caller reports it, see :func:`spec_names`).
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    bare = path.with_suffix("") if path.suffix == ".toml" else path  # facing_3a_eps0.05
    parts = [p for p in bare.parts if p not in ("train", ".")]
    candidates = []
    if len(parts) == 1:
        candidates = [data_dir(k) / f"{parts[0]}.toml" for k in ("specs", "sweeps")]
    elif len(parts) == 2 and parts[0] == "sweeps":
        candidates = [data_dir("sweeps") / f"{parts[1]}.toml"]
    return next((c for c in candidates if c.is_file()), path)


def user_cache_dir() -> Path:
    """Where computed caches go: ``$XDG_CACHE_HOME/homing_jax``, else ``~/.cache/homing_jax``.

    The folder is not created here; writers make the sub-folder they need.
    """
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "homing_jax"


def cache_file(name: str, cache_dir: str | os.PathLike | None = None) -> Path:
    """Where to read, or else write, the facing-study cache file ``name``.

    Args:
        name: file name, e.g. ``table_0.25deg.npz``.
        cache_dir: a folder chosen by the caller (used as is), or ``None`` / the packaged
            folder: the packaged file when it ships, else ``user_cache_dir() / "facing_cache"``.

    Returns:
        A path that may not exist yet (the caller computes and saves it there).
    """
    packaged = data_dir("facing_cache")
    if cache_dir is not None and Path(cache_dir).resolve() != packaged.resolve():
        return Path(cache_dir) / name
    if (packaged / name).is_file():
        return packaged / name
    return user_cache_dir() / "facing_cache" / name
