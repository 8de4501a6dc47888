"""Tests for matforge.io.atomic: outputs appear whole or not at all, and are never silently replaced."""

import os
import stat

import pytest

from matforge.errors import UserError
from matforge.io.atomic import atomic_path, atomic_write_bytes, ensure_absent


def test_write_creates_file_with_normal_permissions(tmp_path):
    """The written file holds the data, has the umask's permissions (not mkstemp's 0600) and no temp file is left."""
    target = tmp_path / "sub" / "a.bin"
    atomic_write_bytes(target, b"abc")
    assert target.read_bytes() == b"abc"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert os.listdir(target.parent) == ["a.bin"]


def test_existing_target_is_refused_unless_overwrite(tmp_path):
    """overwrite=False raises UserError naming the file and leaves it unchanged; overwrite=True replaces it."""
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(UserError, match="a.bin already exists"):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old"
    atomic_write_bytes(target, b"new", overwrite=True)
    assert target.read_bytes() == b"new"


def test_failure_inside_block_keeps_old_file_and_removes_temp(tmp_path):
    """An exception while writing the temporary file leaves the original intact and no temporary behind."""
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target, overwrite=True) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".txt"
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_ensure_absent_reports_count_and_directory_target(tmp_path):
    """ensure_absent names the first existing path and how many more; a directory is not a valid target."""
    (tmp_path / "a").write_text("x")
    (tmp_path / "b").write_text("x")
    with pytest.raises(UserError, match=r"and 1 more"):
        ensure_absent([tmp_path / "a", tmp_path / "b", tmp_path / "c"], overwrite=False)
    ensure_absent([tmp_path / "a"], overwrite=True)
    with pytest.raises(UserError, match="is a directory"):
        atomic_write_bytes(tmp_path, b"x", overwrite=True)


def test_two_captures_into_one_folder_at_once(tmp_path):
    """Two captures started into the same -o: one succeeds, the other exits 2 with one line naming the folder in use;
    the result is complete. A lock left by a killed process is taken over with a warning."""
    import subprocess
    import sys
    import time

    ex = tmp_path / "ex"
    subprocess.run([sys.executable, "-m", "matforge", "example", "-o", str(ex), "--size", "256"], check=True,
                   capture_output=True)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "matforge", "capture", str(ex / "photo.png"), "-o", str(out), "--formats", "png",
           "--iterations", "60"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / "out.lock"
    deadline = time.time() + 60
    while not lock.exists() and first.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert lock.exists(), "the first capture never took the lock"
    second = subprocess.run(cmd, capture_output=True, text=True)
    assert second.returncode == 2
    lines = [ln for ln in second.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "in use by another matforge run" in lines[0] and "Traceback" not in second.stderr
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert (out / "manifest.json").is_file() and (out / "diffuse.png").is_file() and not lock.exists()

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text('{"pid": %d, "host": "%s"}' % (dead.pid, __import__("socket").gethostname()))
    third = subprocess.run(cmd + ["--force", "--method", "heuristic"], capture_output=True, text=True)
    assert third.returncode == 0, third.stderr
    assert "taking over" in third.stderr and not lock.exists()
