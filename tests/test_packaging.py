"""The wheel ships the MJCF assets and the package finds them from a plain
(non-editable) install, not only from this checkout."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    pytest.importorskip("hatchling")
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("percussion_gym-*.whl")
    return path


def test_wheel_contains_assets_and_entry_point(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for asset in ("README.md", "ur3.xml", "scene.xml"):
        assert f"percussion_gym/assets/ur3_mjcf/{asset}" in names
    assert "percussion_gym/demo/demonstration.py" in names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "percussion-gym = percussion_gym.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_installed_wheel_finds_its_own_assets(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = "from percussion_gym.assets import asset_path; print(asset_path('ur3_mjcf', 'README.md'))"
    # python -c puts its working folder first on the path: the unpacked wheel, ahead of the checkout's editable install
    found = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=site)
    assert Path(found.stdout.strip()).resolve().is_relative_to(site.resolve())


def test_checkout_finds_assets():
    from percussion_gym.assets import asset_path

    assert asset_path("ur3_mjcf", "README.md").is_file()


def test_import_is_light():
    code = "import sys, percussion_gym; print(sorted(m for m in ('scipy', 'matplotlib', 'torch', 'mujoco') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"


def test_sdist_holds_the_agents_and_the_scripts(tmp_path):
    """A wheel built from the sdist needs agents/ (refine, the shipped policy); its tests need scripts/."""
    pytest.importorskip("hatchling")
    import tarfile

    subprocess.run([sys.executable, "-m", "hatchling", "build", "-t", "sdist", "-d", str(tmp_path)],
                   cwd=ROOT, check=True, capture_output=True)
    (path,) = tmp_path.glob("percussion_gym-*.tar.gz")
    names = {name.split("/", 1)[1] for name in tarfile.open(path).getnames() if "/" in name}
    for needed in ("agents/refine.py", "agents/pretrained/ppo_samba/model.zip", "scripts/setup_env.sh",
                   "src/percussion_gym/cli.py", "assets/ur3_mjcf/ur3.xml", "tests/conftest.py"):
        assert needed in names, needed
    assert not any(name.startswith("agents/checkpoints/") for name in names)
