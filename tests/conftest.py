"""Fixtures shared by several test modules, and the validation record.

``pytest --record-validation PATH`` writes what every validation check
measured (the ``validation`` fixture's rows) to ``PATH`` as JSON, merged with
what the file already holds (a test that ran replaces its earlier rows), so
the fast and the slow checks can be recorded by separate runs. ``benchmarks/readme_tables.py`` builds the
README's validation table from that file.
"""

import json
from datetime import UTC, datetime
from pathlib import Path

import pytest

from isph_jax import simulate
from isph_jax.io import write_json
from isph_jax.scene import load_scene

SHORT_FLUME = {"dp": 0.04, "run.t_end": 1.2, "run.output_interval": 0.1, "run.checkpoint_interval": 0.0}
"""The default steep solid beach, coarse and short: the wave reaches the toe and starts up the slope."""

_ROWS = pytest.StashKey[dict]()


def pytest_addoption(parser):
    parser.addoption(
        "--record-validation",
        metavar="PATH",
        default=None,
        help="write the measured numbers of the validation checks that run to PATH (JSON, merged by key)",
    )


def pytest_configure(config):
    config.stash[_ROWS] = {}


@pytest.fixture
def validation(request):
    """``validation(key, group, case, reference, result, passed, tolerance=None, dp=None)``: one measured check.

    ``group`` names the check (one line of the README table), ``case`` the
    parameter of this row within it ('' for none), ``result`` the measured
    numbers as text, ``passed`` the very condition the test asserts.
    """

    def record(key, group, case, reference, result, passed, tolerance=None, dp=None):
        request.config.stash[_ROWS][key] = {
            "group": group,
            "case": case,
            "reference": reference,
            "result": result,
            "passed": bool(passed),
            "tolerance": tolerance,
            "dp": dp,
            "test": request.node.nodeid,
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
        }

    return record


def pytest_runtest_logfinish(nodeid, location):
    """Write the rows after every test, so an interrupted session keeps what it measured."""
    if _CONFIG:
        _write_rows(_CONFIG[0])


_CONFIG: list = []


def pytest_sessionstart(session):
    _CONFIG[:] = [session.config]


def pytest_sessionfinish(session):
    _write_rows(session.config)


def _write_rows(config):
    path = config.getoption("--record-validation")
    rows = config.stash[_ROWS]
    if not path or not rows:
        return
    path = Path(path)
    stored = json.loads(path.read_text()) if path.exists() else {"rows": {}}
    # A test that ran again replaces every row it recorded before (its keys may have changed).
    tests = {row["test"] for row in rows.values()}
    kept = {k: v for k, v in stored["rows"].items() if v["test"] not in tests}
    stored["rows"] = dict(sorted((kept | rows).items()))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, stored)


@pytest.fixture(scope="session")
def flume_run(tmp_path_factory):
    """Output directory of an uninterrupted run of :data:`SHORT_FLUME` (runup and gauge tables included)."""
    out = tmp_path_factory.mktemp("flume") / "run"
    simulate.run(load_scene("steep-solid-coarse", SHORT_FLUME), out=out, keep_frames=False)
    return out
