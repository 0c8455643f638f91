"""fsio: outputs written whole, with the user's umask, subfolders included."""

import os

from adaptive_of.output import fsio


def test_replace_dir_atomic_writes_subfolders_and_removes_the_rest(tmp_path):
    target = tmp_path / "gen"
    fsio.replace_dir_atomic(target, {"a.c": "1", "sim/b.h": "2"})
    fsio.replace_dir_atomic(target, {"a.c": "3"})
    assert (target / "a.c").read_text() == "3" and not (target / "sim").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]  # no temporary folders left


def test_outputs_get_the_users_umask(tmp_path):
    old = os.umask(0o027)
    try:
        fsio.write_files(tmp_path / "out", {"x/y.txt": "1"})
        fsio.write_text_atomic(tmp_path / "r.md", "2")
    finally:
        os.umask(old)
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "r.md").stat().st_mode & 0o777 == 0o640
