"""The optional extras install what the features they name need (pyproject.toml, installed by make)."""

import importlib
import importlib.util
import tomllib
from pathlib import Path

import gymnasium as gym
import pytest

import hlmdp  # noqa: F401  (registers the hlmdp/ ids)

ROOT = Path(__file__).resolve().parents[2]
EXTRAS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]


def test_ray_extra_brings_the_client():
    """``--address ray://head:10001`` connects through Ray's client, which needs grpcio (ray[client])."""
    assert any(req.replace(" ", "").startswith(("ray[client]", "ray[default]")) for req in EXTRAS["ray"])
    if importlib.util.find_spec("ray") is None:
        pytest.skip("the ray extra is not installed here")
    importlib.import_module("grpc")  # what ray.init("ray://...") imports first
    importlib.import_module("ray.util.client")


def test_video_extra_records_an_hlmdp_env(tmp_path):
    """gymnasium's RecordVideo on an hlmdp/ id writes a video with the video extra's moviepy."""
    assert any(req.startswith("moviepy") for req in EXTRAS["video"])
    pytest.importorskip("moviepy", reason="the video extra is not installed here")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("hlmdp/FourRooms-v0", render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
    )
    env.reset(seed=0)
    for _ in range(20):
        if any(env.step(env.action_space.sample())[2:4]):
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_shimmy_extra_wraps_dm_control():
    """The shimmy extra brings DmControlCompatibilityV0, which the dm_control adapters accept."""
    assert any(req.startswith("shimmy") for req in EXTRAS["shimmy"])
    assert any(req.startswith("stable-baselines3") for req in EXTRAS["sb3"])
    shimmy = pytest.importorskip("shimmy", reason="the shimmy extra is not installed here")
    assert hasattr(shimmy, "DmControlCompatibilityV0")


def test_project_urls_are_absolute_https():
    """PyPI shows ``[project.urls]`` as links: each must be an absolute https URL with a label."""
    urls = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["urls"]
    assert urls
    for label, url in urls.items():
        assert label.strip() and url.startswith("https://") and " " not in url, (label, url)
