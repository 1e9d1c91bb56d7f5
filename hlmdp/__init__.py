"""hlmdp: hierarchical multitask linearly-solvable MDPs.

Conventions (binding across the package): states are indexed interior first, then boundary,
``S = [I | B]``; ``P[s, s']`` is row-stochastic; ``q[s] = exp(r[s])`` with ``r <= 0``; a task is its
boundary vector ``q_B``; desirability ``z = exp(-v)`` with ``z_B = q_B``.
"""

from hlmdp.utils import ensure_gl_backend as _ensure_gl_backend

_ensure_gl_backend()  # headless rendering by default (MUJOCO_GL=osmesa, or egl), before MuJoCo loads

from hlmdp.lmdp import LMDP, check_lmdp  # noqa: E402

__version__ = "0.1.0"

try:
    from hlmdp.envs import register_envs as _register_envs
except RuntimeError as _err:  # MuJoCo refuses a MUJOCO_GL it does not know, as it loads
    if "MUJOCO_GL" not in str(_err):
        raise
    # `import hlmdp` goes through, so that the hlmdp command says so in one line (hlmdp.environment);
    # importing hlmdp.envs or hlmdp.mujoco raises MuJoCo's own error naming the variable.
else:
    _register_envs()  # gymnasium 1.x has no plugin loading: the hlmdp/... ids exist once hlmdp is imported

__all__ = ["LMDP", "__version__", "check_lmdp"]
