"""A user-style SUMO scenario for tests, made as a user would: plain node/edge XML, real netconvert, a
route file, an additional file with a detector that writes its own output, a ``.sumocfg`` and the
scenario TOML that points cosim at it (``[network] sumocfg``).

The net is one 600 m street along +x with a traffic light at x = 300 m (netconvert's own program,
a cross street from north to south), 5 cars on the street (``car``, 3 s apart) and 2 on the cross
street (``cross``), 120 s long at 0.5 s steps.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from sumo_net.build import sumo_binary

END_S = 120.0


def write_user_scenario(folder: Path, connected_share: float = 1.0) -> Path:
    """Write the user's files into ``folder`` (created) and return the scenario TOML."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "street.nod.xml").write_text(
        '<nodes>\n  <node id="W" x="0" y="0"/>\n  <node id="J" x="300" y="0" type="traffic_light"/>\n'
        '  <node id="E" x="600" y="0"/>\n  <node id="N" x="300" y="200"/>\n  <node id="S" x="300" y="-200"/>\n'
        '</nodes>\n')
    (folder / "street.edg.xml").write_text(
        '<edges>\n  <edge id="WJ" from="W" to="J" numLanes="1" speed="13.89"/>\n'
        '  <edge id="JE" from="J" to="E" numLanes="1" speed="13.89"/>\n'
        '  <edge id="NJ" from="N" to="J" numLanes="1" speed="13.89"/>\n'
        '  <edge id="JS" from="J" to="S" numLanes="1" speed="13.89"/>\n</edges>\n')
    proc = subprocess.run([sumo_binary("netconvert"), "-n", str(folder / "street.nod.xml"), "-e",
                           str(folder / "street.edg.xml"), "--no-turnarounds", "true", "-o",
                           str(folder / "street.net.xml")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    cars = "".join(f'  <vehicle id="car{i}" type="car" route="main" depart="{3 * i}"/>\n' for i in range(5))
    cross = "".join(f'  <vehicle id="x{i}" type="cross" route="side" depart="{4 * i + 1}"/>\n' for i in range(2))
    (folder / "street.rou.xml").write_text(
        '<routes>\n  <vType id="car" length="4.5" minGap="2.5" accel="2.6" decel="4.5" sigma="0"/>\n'
        '  <vType id="cross" length="4.5" minGap="2.5" sigma="0" color="blue"/>\n'
        '  <route id="main" edges="WJ JE"/>\n  <route id="side" edges="NJ JS"/>\n'
        f'{cars}{cross}</routes>\n')
    (folder / "loops.add.xml").write_text(
        '<additional>\n  <inductionLoop id="loop0" lane="JE_0" pos="50" period="30" file="loop0.xml"/>\n'
        '</additional>\n')
    (folder / "street.sumocfg").write_text(
        '<configuration>\n  <input>\n    <net-file value="street.net.xml"/>\n'
        '    <route-files value="street.rou.xml"/>\n    <additional-files value="loops.add.xml"/>\n  </input>\n'
        f'  <time>\n    <begin value="0"/>\n    <end value="{END_S:g}"/>\n    <step-length value="0.5"/>\n'
        '  </time>\n  <output>\n    <tripinfo-output value="my_trips.xml"/>\n  </output>\n</configuration>\n')
    toml = folder / "street.toml"
    toml.write_text(f'name = "street"\nseed = 1\n\n[network]\nsumocfg = "street.sumocfg"\n\n'
                    f'[traffic]\nconnected_vtypes = ["car"]\nconnected_share = {connected_share}\n\n'
                    f'[sim]\nstep_s = 0.5\nend_s = {END_S:g}\n')
    return toml
