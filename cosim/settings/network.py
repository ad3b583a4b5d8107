"""Settings of the road network: the generated corridor, or a user's own SUMO scenario.

Scenario section ``[network]``. With ``sumocfg = ""`` (the default) cosim generates the corridor of
``[corridor]``/``[signals]``/``[platoon]`` (:mod:`sumo_net.build`). With a path, cosim runs the user's
``.sumocfg`` instead (:mod:`sumo_net.external`): their net, routes and additionals as they are, in
cosim's own copy of the configuration; the corridor-only sections (``corridor``, ``signals``,
``platoon``) stay valid but are ignored.

Paths are relative to the scenario TOML: :func:`resolve_paths` turns them into absolute paths when
the file is loaded (:func:`cosim.settings.config.load_scenario`), so a run works from any working directory and
the resolved Scenario can be sent to sweep workers as it is. A Scenario built from a plain dict
(``from_dict``) takes relative paths relative to the working directory.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.settings.schema import spec

PATH_KEYS = ("sumocfg", "netccfg")


@dataclass(frozen=True)
class NetworkConfig:
    sumocfg: str = spec("", doc="the user's SUMO configuration (.sumocfg), relative to the scenario TOML; "
                                "'' = the generated corridor. cosim never edits or writes the user's files")
    netccfg: str = spec("", doc="optional netconvert configuration (.netccfg), relative to the scenario TOML, "
                                "that builds the sumocfg's net-file when that file does not exist; the net is "
                                "then built into each run's own sumo/ folder (never beside the user's files)")

    @property
    def external(self) -> bool:
        """True when the run uses the user's .sumocfg instead of the generated corridor."""
        return self.sumocfg != ""


def resolve_paths(data: dict[str, Any], folder: Path) -> None:
    """Make the ``[network]`` paths of raw scenario data absolute, relative to ``folder`` (in place)."""
    net = data.get("network")
    if not isinstance(net, dict):
        return
    for key in PATH_KEYS:
        value = net.get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            net[key] = str((folder / value).resolve())
