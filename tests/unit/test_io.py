"""psrverify.io.write_atomic on real paths: files, symlinks, devices, refusals."""

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from psrverify.errors import PsrVerifyError
from psrverify.io import current_umask, make_folder, write_atomic

ROOT = Path(__file__).resolve().parents[2]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_new_file_has_umask_mode_and_content(tmp_path):
    target = tmp_path / "a.json"
    write_atomic(target, "héllo")
    assert target.read_bytes() == "héllo".encode()
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~current_umask()


def test_umask_is_honoured_and_not_changed(tmp_path):
    script = (
        "import os, stat; os.umask(0o027); from psrverify.io import write_atomic, current_umask;"
        f"write_atomic({str(tmp_path / 'x')!r}, b'1');"
        f"print(oct(stat.S_IMODE(os.stat({str(tmp_path / 'x')!r}).st_mode)), oct(current_umask()), oct(os.umask(0)))"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0o640", "0o27", "0o27"]


def test_existing_file_keeps_its_mode(tmp_path):
    target = tmp_path / "keep"
    target.write_text("old")
    target.chmod(0o600)
    write_atomic(target, "new")
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o600


def test_symlink_is_written_through_and_kept(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "made")
    write_atomic(link, "x")
    assert link.is_symlink() and (tmp_path / "made").read_text() == "x"


def test_symlink_chain_through_a_linked_folder(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    write_atomic(tmp_path / "alias" / "f", "x")
    assert (tmp_path / "real" / "f").read_text() == "x" and _leftovers(tmp_path / "real") == []


def test_dash_is_standard_output(capsys):
    write_atomic("-", "to stdout\n")
    assert capsys.readouterr().out == "to stdout\n"


def test_dev_stdout_redirected_to_a_file_keeps_the_shells_file(tmp_path):
    out = tmp_path / "out.txt"
    script = "import sys; print('before', flush=True); from psrverify.io import write_atomic; write_atomic('/dev/stdout', 'json\\n'); print('after')"
    with out.open("w") as handle:
        subprocess.run([sys.executable, "-c", script], stdout=handle, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert Path("/dev/stdout").is_symlink()  # never replaced by a regular file
    # The JSON goes on the shell's stream in order, as print() would put it.
    assert out.read_text() == "before\njson\nafter\n"


def test_dev_null_is_written_directly():
    write_atomic("/dev/null", "x" * 10000)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_dev_full_is_a_one_line_error():
    with pytest.raises(PsrVerifyError, match=r"^/dev/full: cannot write: no space left on device$"):
        write_atomic("/dev/full", "x")


def test_fifo_is_written_directly(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    reader = subprocess.Popen(["cat", str(fifo)], stdout=subprocess.PIPE)
    write_atomic(fifo, "through the pipe")
    assert reader.communicate(timeout=10)[0] == b"through the pipe"
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@pytest.mark.parametrize(
    ("make_path", "needle"),
    [
        (lambda tmp: tmp, "is a directory; expected a file name"),
        (lambda tmp: tmp / "file" / "x.json", "is a file, not a folder"),
        (lambda tmp: tmp / "missing" / "deeper" / "x.json", "does not exist; expected an existing folder"),
        (lambda tmp: Path("/proc/self/psrverify-test"), "is under /proc, a kernel file system"),
        (lambda tmp: Path("/sys/psrverify-test"), "is under /sys, a kernel file system"),
    ],
)
def test_unusable_paths_are_refused_naming_the_path(tmp_path, make_path, needle):
    (tmp_path / "file").write_text("a regular file")
    path = make_path(tmp_path)
    with pytest.raises(PsrVerifyError) as caught:
        write_atomic(path, "data", flag="--json")
    message = str(caught.value)
    assert message.startswith(f"--json {path}: ") and needle in message and "\n" not in message
    assert not (tmp_path / "missing").exists()  # no folder created
    assert (tmp_path / "file").read_text() == "a regular file"


def test_empty_path_is_refused():
    with pytest.raises(PsrVerifyError, match="--json: is empty"):
        write_atomic("", "x", flag="--json")


@pytest.fixture
def mount_point(tmp_path):
    point = tmp_path / "mnt"
    point.mkdir()
    yield point
    subprocess.run(["umount", str(point)], capture_output=True)


def _mount(args: list[str]) -> None:
    result = subprocess.run(["mount", *args], capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount here ({result.stderr.strip()})")


def test_read_only_folder_is_refused_and_the_old_file_stays(tmp_path, mount_point):
    (mount_point / "old.json").write_text("old")
    _mount(["--bind", str(mount_point), str(mount_point)])
    _mount(["-o", "remount,ro,bind", str(mount_point)])
    with pytest.raises(PsrVerifyError, match="the file system is read-only"):
        write_atomic(mount_point / "old.json", "new")
    assert (mount_point / "old.json").read_text() == "old"


def test_full_device_leaves_the_old_file_and_no_temporary(mount_point):
    _mount(["-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount_point)])
    target = mount_point / "big.dat"
    target.write_text("old")
    with pytest.raises(PsrVerifyError, match="no space left on device"):
        write_atomic(target, b"x" * 1_000_000)
    assert target.read_text() == "old"
    assert _leftovers(mount_point) == []


def test_interrupted_write_leaves_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "t"

    def interrupt(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(target, "x")
    assert not target.exists() and _leftovers(tmp_path) == []


def test_make_folder_creates_one_level_only(tmp_path):
    make_folder(tmp_path / "report")
    assert (tmp_path / "report").is_dir()
    with pytest.raises(PsrVerifyError, match="does not exist"):
        make_folder(tmp_path / "a" / "b", flag="--out")
    make_folder(tmp_path / "a" / "b", parents=True)
    assert (tmp_path / "a" / "b").is_dir()
    (tmp_path / "f").write_text("")
    with pytest.raises(PsrVerifyError, match="is a file; expected a folder"):
        make_folder(tmp_path / "f")
