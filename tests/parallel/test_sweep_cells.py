"""A sweep cell file replaced by other JSON is recomputed with a warning, never passed on."""

import json

import pytest

from hlmdp.experiment import Experiment, run_experiment
from hlmdp.parallel import CellWarning, sweep


def square(cell):
    return {"y": cell["x"] ** 2}


@pytest.mark.parametrize(
    ("replacement", "why"),
    [
        ({"unrelated": 1}, "not a cell file"),
        ([1, 2, 3], "not a cell file"),
        ("edit", "edited or replaced"),
        ("rename", "cell 'b', not 'a'"),
        ("{not json", "unreadable"),
    ],
)
def test_replaced_cells_are_recomputed(tmp_path, replacement, why):
    cells = {"a": {"x": 2}, "b": {"x": 3}}
    assert sweep(square, cells, tmp_path) == {"a": {"y": 4}, "b": {"y": 9}}
    f = tmp_path / "a.json"
    if replacement == "edit":
        stored = json.loads(f.read_text())
        stored["result"] = {"z": 0}  # valid JSON, right config, wrong result
        f.write_text(json.dumps(stored))
    elif replacement == "rename":
        f.write_text((tmp_path / "b.json").read_text().replace('"x": 3', '"x": 2'))
    elif isinstance(replacement, str):
        f.write_text(replacement)
    else:
        f.write_text(json.dumps(replacement))
    with pytest.warns(CellWarning, match=why):
        again = sweep(square, cells, tmp_path)
    assert again == {"a": {"y": 4}, "b": {"y": 9}}
    assert json.loads(f.read_text())["result"] == {"y": 4}


def test_a_replaced_seed_cell_is_recomputed_before_combine(tmp_path):
    exp = Experiment(
        id="toy", title="toy", config={"seeds": 2},
        run_seed=lambda config, seed: {"x": seed + 1},
        combine=lambda config, per: {"total": sum(p["x"] for p in per)},
    )  # fmt: skip
    assert run_experiment(exp, tmp_path)["results"] == {"total": 3}
    (cell,) = (tmp_path / ".cells").rglob("seed1.json")
    stored = json.loads(cell.read_text())
    cell.write_text(json.dumps({**stored, "result": {"y": 0}}))  # other valid JSON: combine would KeyError
    with pytest.warns(CellWarning, match="seed1.json is edited or replaced"):
        assert run_experiment(exp, tmp_path)["results"] == {"total": 3}


def test_another_seeds_valid_file_copied_over_a_seed_cell_warns(tmp_path):
    exp = Experiment(
        id="toy", title="toy", config={"seeds": 2},
        run_seed=lambda config, seed: {"x": seed + 1},
        combine=lambda config, per: {"total": sum(p["x"] for p in per)},
    )  # fmt: skip
    run_experiment(exp, tmp_path)
    (seed0,) = (tmp_path / ".cells").rglob("seed0.json")
    seed0.write_text((seed0.parent / "seed1.json").read_text())  # a finished cell, but of seed 1
    with pytest.warns(CellWarning, match="seed0.json is cell 'seed1', not 'seed0'"):
        assert run_experiment(exp, tmp_path)["results"] == {"total": 3}
