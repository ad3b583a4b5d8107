"""IntersectionZoo's ``resources/``: the vehicle mix and the calibrated IDM rows, read as its generator does.

Its generator reads both CSVs with pandas 2.2.2 (pinned in its ``requirements.txt``), whose default C
parser (``precise_xstrtod``) is not correctly rounded: for about 1 in 8 of the 17-digit values of
``idm_params/*.csv`` it gives a double one ulp away from Python's ``float()``. The route file prints
those doubles (``str``), so :func:`pandas_float` reproduces that parser (checked equal on all 30,248
numbers of IntersectionZoo's resources against pandas 2.2.2) and the vTypes match it to the last digit.

``vehicle_mix.csv``: ``name`` (MOVES source type ``21``/``31`` car, ``32`` truck, ``42`` bus, then fuel and
age, e.g. ``21.gas.0``) and ``probability`` (sums to 1). ``idm_params/{car,bus,tru}.csv``: ``mu_0``
(desired speed, dropped by the generator), ``mu_1`` minGap [m], ``mu_2`` tau [s], ``mu_3`` accel
[m/s^2], ``mu_4`` decel [m/s^2], one calibrated driver per row.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from cosim.settings.config import ScenarioError
from cosim.zoo.dataset import IDM_DIR, IDM_TABLES, VEHICLE_MIX

# vehicle-mix type prefix -> (length [m], guiShape, IDM table), as ``_veh_type_mix_mapping``
MIX_CLASS = {"21": ("5", "passenger", "car"), "31": ("6", "passenger", "car"),
             "32": ("7.1", "truck", "tru"), "42": ("12", "bus", "bus")}
IDM_COLUMNS = {"mu_1": "minGap", "mu_2": "tau", "mu_3": "accel", "mu_4": "decel"}
DROPPED = "mu_0"
_POW10 = [10.0 ** k for k in range(309)]
_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Resources:
    """The vehicle mix (names and weights, file order) and each IDM table's rows as (attribute, text)."""

    mix_names: tuple[str, ...]
    mix_weights: tuple[float, ...]
    idm_rows: dict[str, tuple[tuple[tuple[str, str], ...], ...]]


def pandas_float(text: str) -> float:
    """``text`` as pandas 2.2.2's default CSV parser reads it: at most 17 significant digits summed
    in a double (``n = 10 n + d``), then one multiply or divide by a power of ten."""
    s = text.strip()
    i, neg = 0, False
    if s[:1] in ("+", "-"):
        neg, i = s[0] == "-", 1
    number, exponent, digits = 0.0, 0, 0
    while i < len(s) and s[i].isdigit():
        if digits < 17:
            number, digits = number * 10.0 + (ord(s[i]) - 48), digits + 1
        else:
            exponent += 1
        i += 1
    if i < len(s) and s[i] == ".":
        i += 1
        decimals = 0
        while digits < 17 and i < len(s) and s[i].isdigit():
            number, digits, decimals = number * 10.0 + (ord(s[i]) - 48), digits + 1, decimals + 1
            i += 1
        while i < len(s) and s[i].isdigit():
            i += 1
        exponent -= decimals
    if neg:
        number = -number
    if i < len(s) and s[i] in "eE":
        exponent += int(s[i + 1:])
    if exponent > 308:
        return float("inf") if number > 0 else float("-inf")
    if exponent > 0:
        return number * _POW10[exponent]
    if exponent < -308:
        return number / _POW10[-308 - exponent] / _POW10[308]
    return number / _POW10[-exponent]


def _read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        with path.open(newline="") as f:
            rows = [r for r in csv.reader(f) if r]
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    if not rows:
        raise ScenarioError(f"{path}: empty (expected a header row and data rows)")
    head, body = rows[0], rows[1:]
    for k, r in enumerate(body, start=2):
        if len(r) != len(head):
            raise ScenarioError(f"{path}: row {k} has {len(r)} fields, the header {len(head)}")
    return head, body


def _column_texts(path: Path, name: str, values: list[str]) -> list[str]:
    """A numeric column as pandas prints its values: ints when every value is one, else floats."""
    if all(_INT.match(v.strip()) for v in values):
        return [str(int(v)) for v in values]
    for k, v in enumerate(values, start=2):
        if not _FLOAT.match(v.strip()):
            raise ScenarioError(f"{path}: row {k}, column {name} = {v!r}: expected a number")
    return [str(pandas_float(v)) for v in values]


def read_idm(path: Path) -> tuple[tuple[tuple[str, str], ...], ...]:
    """One IDM table: rows of (vType attribute, printed value), ``mu_0`` dropped, ``mu_1..4`` renamed."""
    head, body = _read_table(path)
    if DROPPED not in head or not body:
        raise ScenarioError(f"{path}: expected columns {DROPPED},mu_1,mu_2,mu_3,mu_4 and at least one row")
    cols = [(j, IDM_COLUMNS.get(h, h)) for j, h in enumerate(head) if h != DROPPED]
    texts = {j: _column_texts(path, head[j], [r[j] for r in body]) for j, _ in cols}
    return tuple(tuple((name, texts[j][k]) for j, name in cols) for k in range(len(body)))


def read_mix(path: Path) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """``vehicle_mix.csv`` as a name -> probability mapping (a repeated name keeps its last value)."""
    head, body = _read_table(path)
    if "name" not in head or "probability" not in head:
        raise ScenarioError(f"{path}: expected columns name,probability (got {','.join(head)})")
    jn, jp = head.index("name"), head.index("probability")
    mix: dict[str, float] = {}
    for k, r in enumerate(body, start=2):
        name, p = r[jn].strip(), r[jp].strip()
        if name[:2] not in MIX_CLASS:
            raise ScenarioError(f"{path}: row {k}, name = {name!r}: allowed a MOVES type starting with "
                                f"{', '.join(MIX_CLASS)} (car, car, truck, bus)")
        if not _FLOAT.match(p) or not 0.0 <= pandas_float(p) <= 1.0:
            raise ScenarioError(f"{path}: row {k}, probability = {p!r}: allowed a number in 0..1")
        mix[name] = pandas_float(p)
    if abs(sum(mix.values()) - 1) >= 0.001:
        raise ScenarioError(f"{path}: the probabilities sum to {sum(mix.values()):.6g}: allowed 1 +- 0.001")
    return tuple(mix), tuple(mix.values())


def read_resources(res: Path) -> Resources:
    """Read ``res/vehicle_mix.csv`` and ``res/idm_params/{car,bus,tru}.csv`` (module doc)."""
    names, weights = read_mix(res / VEHICLE_MIX)
    return Resources(names, weights, {t: read_idm(res / IDM_DIR / f"{t}.csv") for t in IDM_TABLES})
