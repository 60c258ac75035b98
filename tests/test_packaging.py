"""Package data resolve through homing_jax.resources; pyproject lists every code package."""

import tomllib
from pathlib import Path

import pytest

from homing_jax import resources

ROOT = Path(__file__).resolve().parents[1]


def test_every_spec_in_train_is_reachable_by_name():
    for path in sorted((ROOT / "train").glob("*.toml")):
        assert resources.spec_file(path.stem).samefile(path), path
    for path in sorted((ROOT / "train" / "sweeps").glob("*.toml")):
        assert resources.spec_file(f"sweeps/{path.stem}").samefile(path), path
        assert resources.spec_file(f"train/sweeps/{path.name}").samefile(path), path
    assert resources.spec_file("quickstart").samefile(ROOT / "train/sweeps/quickstart.toml")
    missing = Path("no/such/spec.toml")
    assert resources.spec_file(missing) == missing  # the caller reports it


def test_scenes_caches_and_models_resolve():
    assert resources.scene_file("room8").samefile(ROOT / "envs_mjcf" / "room8.xml")
    for path in (ROOT / "train" / "facing_cache").glob("*.npz"):
        assert resources.cache_file(path.name).samefile(path)
    for path in (ROOT / "train" / "models").glob("*.msgpack"):
        assert resources.model_file(path.stem).samefile(path)
    with pytest.raises(KeyError, match="room8"):
        resources.scene_file("no_such_scene")


def test_computed_caches_go_to_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    packaged = resources.data_dir("facing_cache")
    path = resources.cache_file("samples_table_7_seed3.npz")
    assert path == tmp_path / "homing_jax" / "facing_cache" / "samples_table_7_seed3.npz"
    assert resources.cache_file("samples_table_7_seed3.npz", packaged) == path
    assert resources.cache_file("x.npz", tmp_path / "mine") == tmp_path / "mine" / "x.npz"


def test_pyproject_ships_every_code_package_and_data_folder():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "homing_jax").rglob("__init__.py")
    }
    assert on_disk <= set(cfg["packages"]), sorted(on_disk - set(cfg["packages"]))
    for kind, folder in resources.SOURCES.items():
        assert cfg["package-dir"][f"homing_jax.data.{kind}"] == folder
        assert f"homing_jax.data.{kind}" in cfg["package-data"]


def test_the_wheel_ships_no_scripts_as_modules():
    # setuptools ships every .py of a mapped data folder as a module: specs folders hold none
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for pkg, folder in cfg["package-dir"].items():
        if pkg.startswith("homing_jax.data."):
            assert not list((ROOT / folder).glob("*.py")), f"{folder} holds .py files"
