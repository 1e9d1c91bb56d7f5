import os

import pytest

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("HLMDP_QUIET", "1")

# The end-to-end runs that take the longest (each >= 40 s of one worker under load in a `--durations` run:
# whole experiments, demos, README blocks, killed-and-resumed runs, local clusters). They stay in the suite
# and `make test` runs them; they are marked `slow` (`pytest -m "not slow"` is the quick loop while
# editing) and start first, so that with `-n 2 --dist worksteal` the short tests fill in around them
# instead of one long test running alone at the end.
SLOW = (
    "tests/agents/test_agents.py::test_controlled_learning_improves_steps",
    "tests/agents/test_agents.py::test_converges_towards_exact_z",
    "tests/agents/test_agents.py::test_qlearning_learns_corner_task",
    "tests/docs/test_code_blocks.py::test_block",
    "tests/envs/test_policy_build_once.py::",
    "tests/examples/test_examples.py::test_mujoco_scene_video",
    "tests/examples/test_examples.py::test_parallel_sweep_resumes_and_matches_serial",
    "tests/experiments/test_cli_interrupt.py::",
    "tests/experiments/test_experiment_dmc_benchmark.py::",
    "tests/experiments/test_experiment_gym_comparison.py::",
    "tests/experiments/test_experiment_mujoco_demo.py::",
    "tests/experiments/test_experiment_mujoco_hierarchy.py::",
    "tests/experiments/test_experiment_scale.py::",
    "tests/experiments/test_experiments_continue.py::test_mujoco_hierarchy_continue_quick",
    "tests/experiments/test_experiments_hierarchy.py::test_fig6_3_quick",
    "tests/mujoco/test_mujoco_render.py::test_no_exception_printed_at_interpreter_exit",
    "tests/multitask/test_hierarchy.py::test_ring_depth_three",
    "tests/multitask/test_hierarchy.py::test_spectrum_sizes_follow_each_layers_threshold",
    "tests/parallel/test_parallel_sampling.py::",
)


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a long end-to-end run (kept in make test; started first)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
    items.sort(
        key=lambda item: item.get_closest_marker("slow") is None
    )  # stable: slow first, else as collected
