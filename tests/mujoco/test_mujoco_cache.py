"""The graph cache's build lock (pid, timeout, dead-pid takeover), stale temp files and safe names."""

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp.mujoco.cache import CacheLockTimeout, build_lock, cache_key, cache_path
from hlmdp.mujoco.discretise import DivergenceError, build_graph
from hlmdp.mujoco.mjcf import compile_xml
from hlmdp.mujoco.scenes import load_model


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path))
    return tmp_path


HOLD = "import sys, time; from pathlib import Path; from hlmdp.mujoco.cache import build_lock\n" \
    "with build_lock(Path(sys.argv[1])):\n    print('locked', flush=True); time.sleep(60)\n"  # fmt: skip


def test_a_held_lock_times_out_naming_the_pid(tmp_path):
    path = tmp_path / "g.npz"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        t0 = time.monotonic()
        with pytest.raises(CacheLockTimeout, match=rf"waiting for pid {holder.pid}, .* delete {path}\.lock"):
            with build_lock(path, timeout=0.5, poll=0.05):
                pass
        assert time.monotonic() - t0 < 10
    finally:
        holder.kill()
        holder.wait()
    with build_lock(path, timeout=5):  # the killed holder's lock is free again
        assert (tmp_path / "g.npz.lock").read_text().strip() == str(os.getpid())


def test_a_stopped_holder_is_named_as_stopped(tmp_path):
    path = tmp_path / "g.npz"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        os.kill(holder.pid, signal.SIGSTOP)  # a builder suspended with Ctrl-Z
        with pytest.raises(
            CacheLockTimeout, match=rf"pid {holder.pid} \(stopped: resume it with 'kill -CONT"
        ):
            with build_lock(path, timeout=0.3, poll=0.05):
                pass
    finally:
        holder.kill()
        holder.wait()
    with build_lock(path, timeout=5):
        assert (tmp_path / "g.npz.lock").read_text().strip() == str(os.getpid())


def test_the_lock_of_a_dead_pid_is_taken_over(tmp_path):
    path = tmp_path / "g.npz"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    # an orphaned child of the dead builder still holds the flock (simulated by a second open file here)
    with open(tmp_path / "g.npz.lock", "w") as fh:
        fh.write(dead.stdout)
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.warns(
            UserWarning, match=rf"took over the graph lock .* of dead pid {dead.stdout.strip()}"
        ):
            with build_lock(path, timeout=5, poll=0.05):
                pass


def test_stale_temp_files_are_removed(cache):
    s = tiny_settings(samples=4)
    path = cache_path("tiny", cache_key(TINY, s))
    path.parent.mkdir(parents=True)
    mine = path.parent / f".{path.stem}.k1ll3d.npz"  # the temp file of a save killed by SIGKILL
    other_old = path.parent / ".other-0123456789abcdef.zzz.npz"
    other_new = path.parent / ".other-0123456789abcdef.yyy.npz"
    for f in (mine, other_old, other_new):
        f.write_bytes(b"half a file")
    os.utime(other_old, (time.time() - 3600, time.time() - 3600))
    build_graph(TINY, s, name="tiny", nthread=1)
    assert path.exists() and not mine.exists() and not other_old.exists()
    assert other_new.exists()  # another graph's save may be running now


def test_scene_names_and_xml_paths(cache, tmp_path):
    s = tiny_settings(samples=4)
    for bad in ("../../x", "a/b", ".hidden", ""):
        with pytest.raises(ValueError, match="must be a plain file name"):
            build_graph(TINY, s, name=bad, nthread=1)
    assert not list(tmp_path.parent.glob("x-*.npz"))
    f = tmp_path / "tiny.xml"
    f.write_text(TINY)
    a = build_graph(f, s, name="tiny", cache=False, nthread=1)
    b = build_graph(TINY, s, name="tiny", cache=False, nthread=1)
    assert (a.counts != b.counts).nnz == 0
    assert load_model(f).nu == 2
    with pytest.raises(TypeError, match=r"must be MJCF text \(str\) or a pathlib.Path"):
        build_graph(b"<mujoco/>", s, name="tiny")
    with pytest.raises(TypeError, match=r"must be MJCF text \(str\), got PosixPath"):
        compile_xml(f)


def test_divergent_physics_stops_the_build_without_a_log_file(cache, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    xml = TINY.replace('timestep="0.02"', 'timestep="10"').replace('gear=".72"', 'gear="1e9"')
    with pytest.raises(
        DivergenceError, match=r"^tiny_div: the physics diverged in \d+ of \d+ .*timestep> \(now 10 s\)"
    ):
        build_graph(xml, tiny_settings(samples=4), name="tiny_div", nthread=2)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert not list(cache.rglob("tiny_div-*.npz"))  # nothing cached
    # a stable model is untouched by the check
    assert (
        build_graph(TINY, tiny_settings(samples=4), name="tiny", cache=False, nthread=2).report[
            "drift_max_cells"
        ]
        < 0.1
    )


def test_a_link_at_the_lock_path_never_has_its_target_truncated(tmp_path):
    precious = tmp_path / "precious.txt"
    precious.write_text("data that must survive")
    path = tmp_path / "g.npz"
    lock = tmp_path / "g.npz.lock"
    lock.symlink_to(precious)
    with pytest.raises(ValueError, match=r"graph lock file .*g\.npz\.lock' is a symbolic link"):
        with build_lock(path, timeout=1):
            pass
    assert precious.read_text() == "data that must survive"
    assert lock.is_symlink()  # refused, not replaced behind the user's back


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_fifo_or_folder_at_the_lock_path_is_refused_without_waiting(tmp_path, kind):
    lock = tmp_path / "g.npz.lock"
    os.mkfifo(lock) if kind == "fifo" else lock.mkdir()
    with pytest.raises(ValueError, match=r"graph lock file .* is a (FIFO|folder)"):
        with build_lock(tmp_path / "g.npz", timeout=1):
            pass


@pytest.mark.parametrize("kind", ["link", "fifo", "folder"])
def test_what_is_not_a_regular_file_at_the_cache_path_is_never_read_or_replaced(cache, kind):
    s = tiny_settings(samples=4)
    path = cache_path("tiny", cache_key(TINY, s))
    path.parent.mkdir(parents=True, exist_ok=True)
    target = cache / "elsewhere.npz"
    target.write_bytes(b"not ours")
    {"link": lambda: path.symlink_to(target), "fifo": lambda: os.mkfifo(path), "folder": path.mkdir}[kind]()
    with pytest.raises(ValueError, match=r"graph cache file .* is a (symbolic link|FIFO|folder)"):
        build_graph(TINY, s, name="tiny", nthread=1)
    assert target.read_bytes() == b"not ours"


def test_temp_file_cleanup_removes_only_regular_files(cache):
    s = tiny_settings(samples=4)
    path = cache_path("tiny", cache_key(TINY, s))
    path.parent.mkdir(parents=True)
    keep = cache / "keep.txt"
    keep.write_text("keep")
    link = path.parent / f".{path.stem}.link.npz"  # named like one of our temp files, but a link
    link.symlink_to(keep)
    folder = path.parent / ".other-0123456789abcdef.dir.npz"
    folder.mkdir()
    os.utime(folder, (time.time() - 3600, time.time() - 3600))
    build_graph(TINY, s, name="tiny", nthread=1)
    assert path.exists() and link.is_symlink() and folder.is_dir() and keep.read_text() == "keep"
