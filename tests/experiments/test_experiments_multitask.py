import json

import numpy as np
import pytest

from hlmdp.experiment import find_experiments, run_experiment

IDS = ["fig3_1", "fig3_3", "fig3_5", "fig3_6", "fig3_7", "fig4_4", "fig5_1", "fig5_2"]


@pytest.fixture(scope="module")
def experiments():
    return find_experiments()


@pytest.mark.parametrize("exp_id", IDS)
def test_quick_smoke(experiments, exp_id, tmp_path):
    rec = run_experiment(experiments[exp_id], tmp_path, quick=True)
    assert (tmp_path / f"{exp_id}.json").exists() and (tmp_path / f"{exp_id}.png").exists()
    json.loads((tmp_path / f"{exp_id}.json").read_text())
    r = rec["results"]
    if exp_id == "fig3_1":
        for key in ("concurrent", "blends", "drift"):
            assert max(e["compose_error"] for e in r[key]) < 1e-12
        # the left drift moves the split point towards the right goal
        assert r["drift"][0]["split"] > r["blends"][0]["split"]
    elif exp_id == "fig3_3":
        ep = rec["config"]["epochs"]
        assert set(r["curves"]) == {"exact", "rollover", "reset"}
        assert len(r["curves"]["exact"]) == 4 * ep and len(r["sd"]["reset"]) == 4 * ep
        for t, opt in r["optimal_steps"].items():
            assert 20 < opt < 35
            assert r["first20"]["exact"][t] < r["first20"]["reset"][t]
    elif exp_id == "fig3_5":
        rm = np.asarray(r["settings"]["uniform"]["4"]["room_mass"])
        assert sorted(rm.argmax(axis=1).tolist()) == [0, 1, 2, 3] and rm.max(axis=1).min() > 0.8
        assert r["settings"]["left_tasks"]["4"]["mean_col"] < r["settings"]["uniform"]["4"]["mean_col"] - 1
    elif exp_id == "fig3_6":
        assert r["k"][0] == 1 and len(r["recon_error"]) == len(r["k"])
        assert len(r["singular_values"]) == 104
        assert r["gavish_donoho_rank"] >= 1
        assert 4 in r["steps"]
    elif exp_id == "fig3_7":
        assert set(r["curves"]) == {"0", "2", "4", "12", "full"}
        assert r["mean_steps"]["full"] < r["mean_steps"]["0"]
    elif exp_id == "fig4_4":
        assert r["mean_d"][0] == pytest.approx(1.0)
        assert r["mean_d"][-1] < r["mean_d"][0]
    elif exp_id == "fig5_1":
        assert r["nested_rooms"]["4"]["blocks_covered"] == 4
        assert r["taxi"]["5"]["labels_complete_D"]
    elif exp_id == "fig5_2":
        assert sorted(r["top_instability"]) == sorted(r["doorways"])
