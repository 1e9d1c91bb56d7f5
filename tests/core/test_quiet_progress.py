"""Progress output is switched at the entry points: ``quiet_progress`` (the CLI's ``--quiet``), then the env."""

import json

import pytest

from hlmdp.cli import main
from hlmdp.utils import progress, quiet_default, quiet_progress


@pytest.fixture
def loud_env(monkeypatch):
    """No CI / HLMDP_QUIET: bars show unless something silences them."""
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("HLMDP_QUIET", raising=False)


def test_the_context_decides_before_the_environment(loud_env, monkeypatch):
    assert quiet_default() is False
    with quiet_progress():
        assert quiet_default() is True and progress(range(3)).disable
        with quiet_progress(False):  # nested: the inner block wins, and the outer comes back after it
            assert quiet_default() is False
        assert quiet_default() is True
    assert quiet_default() is False
    monkeypatch.setenv("CI", "true")
    assert quiet_default() is True
    with quiet_progress(False):
        assert quiet_default() is False and not progress(range(3)).disable
    with quiet_progress(None):  # None defers to the environment
        assert quiet_default() is True
    with (
        pytest.raises(TypeError, match="quiet must be True, False or None, got 'yes'"),
        quiet_progress("yes"),
    ):
        pass


def test_cli_quiet_reaches_the_experiment(loud_env, tmp_path):
    d = tmp_path / "probe_exps"
    d.mkdir()
    (d / "probe.py").write_text(
        "from hlmdp.experiment import Experiment\n"
        "from hlmdp.utils import quiet_default\n"
        "EXPERIMENT = Experiment(id='probe', title='t', run=lambda c, s: {'quiet': quiet_default()},"
        " config={'seeds': 1})\n"
    )
    for flag, expected in (([], False), (["--quiet"], True)):
        out = tmp_path / f"out{len(flag)}"
        assert main(["experiment", "probe", "--dir", str(d), "--out", str(out), *flag]) == 0
        assert json.loads((out / "probe.json").read_text())["results"] == {"quiet": expected}
