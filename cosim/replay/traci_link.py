"""A ``sumo`` or ``sumo-gui`` process driven through ``traci``: the one way the replay modules start SUMO.

libsumo cannot drive a GUI, so the replay (:mod:`cosim.replay.export`'s headless check, the
:class:`cosim.replay.view.Camera` of snapshots and movies) starts the SUMO binary as a TraCI server
on a free port and connects to it. This module is the bottom of the replay modules: it imports none of
them (``export`` -> ``replay_view`` -> ``replay_traci``; ``replay_media`` and ``replay_cmd`` above).
"""

from __future__ import annotations

import contextlib
import io
import subprocess


def launch(cmd: list[str], env: dict | None = None, stderr=None):
    """Start ``cmd`` (a sumo or sumo-gui command line) as a TraCI server on a free port: (process, port).
    ``stderr``: where its stderr goes (default: inherited)."""
    from sumolib.miscutils import getFreeSocketPort

    port = getFreeSocketPort()
    return subprocess.Popen([*cmd, "--remote-port", str(port)], stdout=subprocess.DEVNULL, stderr=stderr,
                            env=env), port


def attach(proc, port: int, label: str):
    """The traci connection to a server from :func:`launch`, once it listens.

    traci.start would wait a fixed 1 s before its first retry; polling every 20 ms saves that. traci
    prints every failed attempt, so its chatter is swallowed here (sys.stdout is swapped: not from two
    threads at once, see cosim.replay.view.Camera)."""
    import traci

    with contextlib.redirect_stdout(io.StringIO()):
        return traci.connect(port, numRetries=500, proc=proc, waitBetweenRetries=0.02, label=label)


def connect(cmd: list[str], label: str, env: dict | None = None):
    """Start ``cmd`` on a free port and return its traci connection."""
    return attach(*launch(cmd, env), label)
