"""Output files get the user's umask (or keep the mode of the file they replace); output paths are checked."""

import errno
import os
import stat

import pytest

from hlmdp.utils import atomic_path, open_regular, output_dir, output_file, write_json


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def test_new_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        os.umask(0o077)
        write_json(tmp_path / "b.json", {"x": 1})
    finally:
        os.umask(old)
    assert _mode(tmp_path / "a.json") == 0o644
    assert _mode(tmp_path / "b.json") == 0o600


def test_overwrite_keeps_the_mode(tmp_path):
    p = tmp_path / "c.bin"
    p.write_bytes(b"old")
    os.chmod(p, 0o640)
    with atomic_path(p) as tmp:
        tmp.write_bytes(b"new")
    assert p.read_bytes() == b"new" and _mode(p) == 0o640
    assert [q.name for q in tmp_path.iterdir()] == ["c.bin"]  # no temp file left


def test_output_paths_checked(tmp_path):
    f = tmp_path / "f"
    f.write_text("")
    with pytest.raises(ValueError, match="is an existing file, not a folder"):
        output_dir(f)
    with pytest.raises(ValueError, match="cannot create output folder"):
        output_dir(f / "sub")
    with pytest.raises(ValueError, match="is a folder; give a file path"):
        output_file(tmp_path)
    assert output_dir(tmp_path / "new" / "deep").is_dir()


# --------------------------------------------------------------------------- never through a link or a device
def _special(tmp_path, kind):
    """A symlink to a file (0777), a FIFO, a copy of /dev/null (root only) or a folder at ``tmp_path/out.json``."""
    p = tmp_path / "out.json"
    if kind == "link":
        target = tmp_path / "target.txt"
        target.write_text("keep me")
        os.chmod(target, 0o777)
        os.symlink(target, p)
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a copy of /dev/null
    else:
        p.mkdir()
    return p


@pytest.mark.parametrize(
    ("kind", "what"),
    [
        ("link", "a symbolic link"),
        ("fifo", r"a FIFO \(named pipe\)"),
        ("device", "a character device"),
        ("dir", "a folder"),
    ],
)
def test_outputs_never_replace_a_link_a_device_a_fifo_or_a_folder(tmp_path, kind, what):
    p = _special(tmp_path, kind)
    before = os.lstat(p)
    with pytest.raises(ValueError, match=rf"out\.json' is {what}, not a regular file"):
        write_json(p, {"x": 1})
    with pytest.raises(ValueError, match=rf"out\.json' is {what}"):
        output_file(p)
    after = os.lstat(p)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)  # the node itself is untouched
    if kind == "link":
        assert (tmp_path / "target.txt").read_text() == "keep me" and _mode(tmp_path / "target.txt") == 0o777
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".out")]  # no temp file left


def test_a_link_put_in_place_while_writing_is_not_replaced(tmp_path):
    p = tmp_path / "out.json"
    target = tmp_path / "target.txt"
    target.write_text("keep me")
    with pytest.raises(ValueError, match="is a symbolic link"), atomic_path(p) as tmp:
        tmp.write_text("new")
        os.symlink(target, p)  # between the first check and the rename
    assert os.path.islink(p) and target.read_text() == "keep me"


def test_new_outputs_get_the_umask_not_a_replaced_files_special_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "new.json", {})
    finally:
        os.umask(old)
    assert _mode(tmp_path / "new.json") == 0o644


def test_open_regular_refuses_what_is_not_a_regular_file(tmp_path):
    for kind in ("link", "fifo", "dir"):
        (tmp_path / kind).mkdir()
        p = _special(tmp_path / kind, kind)
        with pytest.raises(ValueError, match=r"out\.json' is a (symbolic link|FIFO|folder)"):
            open_regular(p, "a+", what="lock file")  # a FIFO is refused at once, never waited on
    assert (tmp_path / "link" / "target.txt").read_text() == "keep me"  # not truncated through the link
    lock = tmp_path / "lock"
    with open_regular(lock, "a+", what="lock file") as fh:
        fh.write("123")
    with open_regular(lock, "a+") as fh:
        fh.seek(0)
        assert fh.read() == "123"
        fh.truncate(0)
    assert lock.read_text() == ""


def test_paths_no_filesystem_takes_are_refused(tmp_path):
    with pytest.raises(ValueError, match="output folder is empty"):
        output_dir("")
    with pytest.raises(ValueError, match=r"has a component of 300 bytes.*limited to 255 bytes"):
        output_dir(tmp_path / ("a" * 300))
    with pytest.raises(ValueError, match="output file has a component of 256 bytes"):
        write_json(tmp_path / ("b" * 251 + ".json"), {})


def test_a_failed_write_names_the_file(tmp_path):
    p = tmp_path / "res.json"
    with pytest.raises(OSError, match=r"cannot write output file '.*res\.json': No space left on device"):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert list(tmp_path.iterdir()) == []
