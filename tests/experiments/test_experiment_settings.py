"""Typed experiment settings: frozen dataclasses, ``quick`` as a replace, ``--set`` checked key by key."""

import dataclasses
import json
import sys
from typing import Any, Literal

import pytest

from hlmdp.cli import main
from hlmdp.experiment import Config, Settings, SettingsError, find_experiments, settings_dict


@pytest.fixture(scope="module")
def experiments():
    return find_experiments()


@dataclasses.dataclass(frozen=True)
class Inner(Settings):
    name: str
    sizes: tuple[int, ...] = ()


@dataclasses.dataclass(frozen=True)
class Toy(Config):
    runs: int = 3
    rate: float = 0.5
    flag: bool = True
    mode: Literal["a", "b"] = "a"
    goals: tuple[int, int] = (1, 2)
    deep: Literal["heuristic"] | tuple[int, ...] = "heuristic"
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    inner: Inner | None = None


def test_every_packaged_experiment_has_typed_frozen_settings(experiments):
    assert len(experiments) >= 18
    for eid, e in experiments.items():
        assert isinstance(e.config, Config), eid
        assert type(e.quick) is type(e.config), eid  # quick is a dataclasses.replace of the full settings
        with pytest.raises(dataclasses.FrozenInstanceError):
            e.config.seeds = 99
        plain = settings_dict(e.config)
        assert list(plain) == type(e.config).keys(), eid
        assert json.loads(json.dumps(plain)) == plain, eid  # plain JSON data
        # the JSON form builds the same settings again (what --set and a stored record give)
        assert dataclasses.replace(e.config, **plain) == e.config, eid


def test_json_values_are_converted_and_checked():
    t = Toy(runs=4, rate=1, goals=[3, 4], deep=[8, 2], inner={"name": "x", "sizes": [1, 2]})
    assert t.rate == 1.0 and isinstance(t.rate, float)
    assert t.goals == (3, 4) and t.deep == (8, 2) and t.inner == Inner("x", (1, 2))
    assert settings_dict(t)["inner"] == {"name": "x", "sizes": [1, 2]}
    for kw, msg in (
        ({"runs": 2.5}, "runs must be an int"),
        ({"runs": True}, "runs must be an int"),
        ({"flag": "False"}, "flag must be true or false"),
        ({"mode": "c"}, "mode must be one of 'a', 'b'"),
        ({"goals": [1, 2, 3]}, "goals must be a list of 2"),
        ({"goals": [1, "x"]}, r"goals\[1\] must be an int"),
        ({"deep": "other"}, "deep must be one of 'heuristic' or a list of"),
        ({"inner": {"name": "x", "depth": 1}}, r"inner has no setting\(s\) \['depth'\]"),
        ({"seeds": 0}, "seeds must be at least 1"),
        ({"rate": float("nan")}, "rate must be a finite number, got nan"),
        ({"rate": float("-inf")}, "rate must be a finite number, got -inf"),
        ({"extra": {"k": float("nan")}}, None),  # Any: taken as it is
    ):
        if msg is None:
            Toy(**kw)
            continue
        with pytest.raises(SettingsError, match=msg):
            Toy(**kw)


def test_overrides_name_the_wrong_key_and_the_allowed_ones(experiments, tmp_path):
    e = experiments["fig3_1"]
    with pytest.raises(
        SettingsError,
        match=r"fig3_1 has no setting\(s\) \['nn'\]; settings: \['goals', 'n', 'seeds', 'weights'\]",
    ):
        e.settings(overrides={"nn": 3})
    with pytest.raises(SettingsError, match="fig3_1: n must be an int, got 'x'"):
        e.settings(quick=True, overrides={"n": "x"})
    with pytest.raises(SettingsError, match="goals must be two increasing cells"):
        e.settings(overrides={"goals": [9, 3]})
    assert e.settings(quick=True, overrides={"n": 25}) == dataclasses.replace(e.quick, n=25)


@pytest.mark.parametrize(
    ("item", "needle"),
    [
        ("nn=3", "fig3_1 has no setting(s) ['nn']; settings: ['goals', 'n', 'seeds', 'weights']"),
        ("n=x", "fig3_1: n must be an int, got 'x'"),
        ("weights=[[1, 2, 3]]", "fig3_1: weights[0] must be a list of 2"),
    ],
)
def test_cli_bad_set_is_one_line_and_exit_status_2(capsys, tmp_path, item, needle):
    assert main(["experiment", "fig3_1", "--quick", "--out", str(tmp_path), "--set", item]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "fig3_1.json").exists()  # checked before anything runs


def test_nested_settings_from_the_command_line(experiments):
    e = experiments["mujoco_hierarchy"]
    cfg = e.settings(quick=True, overrides={"graphs": {"reacher2": {"scene": "reacher2", "ks": [4]}}})
    assert cfg.graphs["reacher2"].ks == (4,) and cfg.graphs["reacher2"].deep == "heuristic"
    with pytest.raises(SettingsError, match=r"graphs.reacher2 has no setting\(s\) \['kk'\]"):
        e.settings(overrides={"graphs": {"reacher2": {"scene": "reacher2", "kk": [4]}}})


def test_finding_experiments_leaves_sys_path_alone(tmp_path):
    before = list(sys.path)
    assert "fig3_1" in find_experiments()
    d = tmp_path / "myexps"
    d.mkdir()
    (d / "one.py").write_text(
        "from hlmdp.experiment import Experiment\n"
        "EXPERIMENT = Experiment(id='one', title='t', run=lambda c, s: {}, config={'seeds': 1})\n"
    )
    assert set(find_experiments(d)) == {"one"}
    assert sys.path == before
