"""The Pinball domain (Section 5, Figures 8-10 of the paper) in JAX.

* :mod:`.maps`: pynball-rl's TOML map format, validated (:func:`load_map`); the shipped maps
  ``hard`` (pinball_hard_single) and ``hard_two_starts`` (the paper's instance, Figure 8).
* :mod:`.sim`: the simulator, pure jittable step functions vmapped over balls
  (:class:`Pinball`), matching pynball-rl 1.0.2 to 1e-9 over 10^4 random steps.
* :mod:`.expert`: a planner that plays expert demonstrations (:func:`demonstrate`).
* :mod:`.config`: the CST settings of Section 5.2 (:func:`pinball_config`).
* :mod:`.experiment`: pairs -> segmentation -> skill trees, with and without the alignment
  bias (:func:`run`; ``cst-bayes pinball trees``).
* :mod:`.record`: a person plays with the arrow keys (``cst-bayes pinball record``).

Typical use::

    from cst_bayes.domains.pinball import Pinball, demonstrate

    sim = Pinball.from_name("hard_two_starts")
    demo = demonstrate(sim, start=1, seed=0)    # demo.frame: t, x, y, xdot, ydot, action, reward

docs/pinball.md gives the choices and the results.
"""

from cst_bayes.domains.pinball.config import pinball_config
from cst_bayes.domains.pinball.expert import Demonstration, PlanningError, demonstrate, plan
from cst_bayes.domains.pinball.maps import PinballMap, PinballMapError, load_map, parse_map
from cst_bayes.domains.pinball.sim import Pinball, StepOut, rollout, step

__all__ = ["Pinball", "StepOut", "step", "rollout", "PinballMap", "PinballMapError", "load_map",
           "parse_map", "Demonstration", "PlanningError", "demonstrate", "plan",
           "pinball_config"]
