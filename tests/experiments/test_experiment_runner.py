import json
import textwrap

import pytest

from hlmdp.cli import main
from hlmdp.experiment import Experiment, find_experiments, run_experiment
from hlmdp.parallel import Backend

TOY = textwrap.dedent(
    """
    import numpy as np
    import matplotlib.pyplot as plt
    from hlmdp.experiment import Experiment

    def run_seed(config, seed):
        rng = np.random.default_rng(seed)
        return {"x": rng.standard_normal(config["n"]).tolist()}

    def combine(config, per_seed):
        xs = np.array([p["x"] for p in per_seed])
        return {"mean": xs.mean(axis=0), "sd": xs.std(axis=0)}

    def run(config, seeds):
        return combine(config, [run_seed(config, s) for s in seeds])

    def plot(record):
        fig, ax = plt.subplots()
        ax.plot(record["results"]["mean"])
        return fig

    EXPERIMENTS = [
        Experiment(id="toy_seeded", title="per-seed toy", run_seed=run_seed, combine=combine, plot=plot,
                   config={"seeds": 3, "n": 5}, quick={"n": 2}),
        Experiment(id="toy_whole", title="whole toy", run=run, plot=plot, config={"seeds": 2, "n": 4}),
    ]
    """
)


@pytest.fixture
def toy_dir(tmp_path, monkeypatch):
    d = tmp_path / "toyexps"
    d.mkdir()
    (d / "__init__.py").write_text("")
    (d / "toys.py").write_text(TOY)
    monkeypatch.setenv("HLMDP_EXPERIMENTS", str(d))
    return d


def test_run_writes_json_and_png(toy_dir, tmp_path):
    exps = find_experiments(toy_dir)
    assert set(exps) == {"toy_seeded", "toy_whole"}
    rec = run_experiment(exps["toy_whole"], tmp_path / "out")
    on_disk = json.loads((tmp_path / "out" / "toy_whole.json").read_text())
    assert on_disk["seeds"] == [0, 1] and on_disk["config"]["n"] == 4
    assert len(on_disk["results"]["mean"]) == 4 and "numpy" in on_disk["versions"]
    assert (tmp_path / "out" / "toy_whole.png").stat().st_size > 1000
    assert rec["results"]["mean"].shape == (4,)


def test_per_seed_backends_identical_and_resumable(toy_dir, tmp_path):
    exp = find_experiments(toy_dir)["toy_seeded"]
    a = run_experiment(exp, tmp_path / "a")
    b = run_experiment(exp, tmp_path / "b", backend=Backend("process", workers=2))
    assert (
        json.loads((tmp_path / "a" / "toy_seeded.json").read_text())["results"]
        == json.loads((tmp_path / "b" / "toy_seeded.json").read_text())["results"]
    )
    assert a["results"]["mean"].tolist() == b["results"]["mean"].tolist()
    cells = sorted((tmp_path / "a" / ".cells" / "toy_seeded").rglob("seed*.json"))
    assert [c.stem for c in cells] == ["seed0", "seed1", "seed2"]
    # a quick run has other settings, so it must not reuse the full run's cells
    q = run_experiment(exp, tmp_path / "a", quick=True)
    assert len(q["results"]["mean"]) == 2


def test_bad_overrides_and_backends(toy_dir, tmp_path):
    exps = find_experiments(toy_dir)
    with pytest.raises(ValueError, match=r"has no setting\(s\) \['nn'\]"):
        run_experiment(exps["toy_whole"], tmp_path, overrides={"nn": 1})
    with pytest.raises(ValueError, match="no per-seed form"):
        run_experiment(exps["toy_whole"], tmp_path, backend="process")
    with pytest.raises(ValueError, match="needs run, or run_seed"):
        Experiment(id="bad", title="bad")


def test_cli_list_and_run(toy_dir, tmp_path, capsys):
    assert main(["experiment", "--list"]) == 0
    assert "toy_seeded" in capsys.readouterr().out
    assert (
        main(
            [
                "experiment",
                "toy_seeded",
                "--quick",
                "--seeds",
                "2",
                "--out",
                str(tmp_path / "o"),
                "--set",
                "n=3",
            ]
        )
        == 0
    )
    rec = json.loads((tmp_path / "o" / "toy_seeded.json").read_text())
    assert rec["seeds"] == [0, 1] and len(rec["results"]["mean"]) == 3
    assert main(["experiment", "nope"]) == 2
