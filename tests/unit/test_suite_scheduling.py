"""The two-worker run's order and real-time lock (tests/conftest.py): a one-at-a-time file never
runs beside another real-time file, two real-time files may, what only computes ignores the
lock."""

from __future__ import annotations

import fcntl
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import conftest


def _item(path: str) -> SimpleNamespace:
    return SimpleNamespace(path=Path(path))


def _can_take(path: Path, how: int) -> bool:
    with path.open("a") as other:
        try:
            fcntl.flock(other, how | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        fcntl.flock(other, fcntl.LOCK_UN)
        return True


def test_files_are_sorted_into_their_kinds():
    kinds = {
        "tests/integration/test_dashboard_controls.py": "exclusive",
        "tests/integration/test_lockstep.py": "computes",
        "tests/integration/test_station_cli.py": "shared",
        # A unit test computes even where an integration file of the same name does not.
        "tests/unit/test_dashboard_views.py": "computes",
        "tests/integration/test_dashboard_views.py": "exclusive",
    }
    assert {p: conftest._kind(_item(p)) for p in kinds} == kinds
    assert not conftest.ONE_AT_A_TIME & conftest.COMPUTES_ONLY


@pytest.mark.parametrize(
    ("path", "shared_may_join", "exclusive_may_join"),
    [
        ("tests/integration/test_fly_manual.py", False, False),
        ("tests/integration/test_station_cli.py", True, False),
        ("tests/integration/test_lockstep.py", True, True),
    ],
)
def test_the_lock_a_file_holds_and_gives_back(tmp_path, path, shared_may_join, exclusive_may_join):
    lock_path = tmp_path / "run.lock"
    lock = conftest._RealTimeLock(lock_path)
    first, second = _item(path), _item(path)
    lock.enter(first)
    assert _can_take(lock_path, fcntl.LOCK_SH) is shared_may_join
    assert _can_take(lock_path, fcntl.LOCK_EX) is exclusive_may_join
    lock.leave_after(first, nextitem=second)  # the same file goes on: still held
    assert _can_take(lock_path, fcntl.LOCK_EX) is exclusive_may_join
    lock.enter(second)
    lock.leave_after(second, nextitem=_item("tests/integration/test_other.py"))
    assert _can_take(lock_path, fcntl.LOCK_EX)
    lock.file.close()
