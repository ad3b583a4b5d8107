"""Gymnasium environments over cosim's plant and energy stage, registered on import:

* ``cosim/EnergySplit-v0`` -- the HEV power split over a recorded run (:mod:`cosim.gym.energy_split`);
  ``gymnasium.make("cosim/EnergySplit-v0", run_dir=RUN)``, ``action_type="box"`` for the continuous
  throttle (also registered as ``cosim/EnergySplitBox-v0``).
* ``cosim/CorridorSpeed-v0`` -- one vehicle's acceleration with SUMO in the loop
  (:mod:`cosim.gym.corridor_speed`), when that module is present.
"""

from __future__ import annotations

import importlib.util

import gymnasium

_ENVS = {"cosim/EnergySplit-v0": ("cosim.gym.energy_split:EnergySplitEnv", {}),
         "cosim/EnergySplitBox-v0": ("cosim.gym.energy_split:EnergySplitEnv", {"action_type": "box"})}
if importlib.util.find_spec("cosim.gym.corridor_speed") is not None:
    _ENVS["cosim/CorridorSpeed-v0"] = ("cosim.gym.corridor_speed:CorridorSpeedEnv", {})

for _id, (_entry, _kw) in _ENVS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, kwargs=_kw)
