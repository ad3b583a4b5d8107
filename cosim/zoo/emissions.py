"""IntersectionZoo vehicle-mix entries -> the nearest SUMO HBEFA4 emission class.

IntersectionZoo (``resources/vehicle_mix.csv``) names each human vehicle ``<source>.<fuel>.<age>``:
a MOVES source type, a fuel (``gas`` or ``diesel``) and an age in years (0-30). Its MOVES
surrogate (``code/sumo/physical_models.py``, ``mapping_moves``) turns the age into a model year
``2019 - min(age, 10)``: the evaluation year is 2019, and ages over 10 use the 10-year-old model.
SUMO's HBEFA4 has classes for every era, so here the model year is ``2019 - age`` without the cap.

Source type (MOVES) -> HBEFA4 segment (the mix holds only 21, 31, 32 and 42):

- 21 passenger car -> ``PC_petrol_*`` / ``PC_diesel_*``;
- 31 passenger truck (US pickups, SUVs, vans: light-duty truck standards, 1.7-3.5 t) ->
  ``LCV_*_N1-III_*`` (the heaviest light commercial vehicle, reference mass > 1,760 kg);
- 32 light commercial truck (GVWR up to 6.35 t; IntersectionZoo gives it 7.1 m and the truck IDM
  sample): diesel -> ``RT_le7.5t_*`` (rigid truck up to 7.5 t); gas -> ``LCV_petrol_N1-III_*``
  (HBEFA4's only petrol rigid truck, ``RT_petrol``, has no emission norm);
- 42 transit bus -> ``UBus_Std_gt15-18t_*`` (standard urban bus); HBEFA4 has no petrol urban
  bus, so the 0.003 % gas buses take the diesel bus of the same norm;
- 5x / 6x (short- and long-haul single-unit and combination trucks, not in the shipped mix) ->
  ``RT_gt7_5-12t_*`` (5x) and ``TT_AT_gt34-40t_*`` (6x), for mixes of other cities.

Model year -> Euro norm: the year from which every newly registered vehicle of that category met
the norm in the EU (passenger cars: Euro 1 1993, 2 1997, 3 2001, 4 2006, 5 2011, 6ab 2015, 6c 2018;
LCV N1-III one year later; heavy duty: I 1993, II 1996, III 2001, IV 2006, V 2009, VI A-C 2014,
VI D-E 2019). Older vehicles take HBEFA4's pre-Euro class with a three-way catalyst for petrol
cars (US cars have had one since 1981) and the conventional class otherwise. This is a nearest
match, not an equivalence: US Tier standards and EU Euro norms differ, mostly in NOx and PM; CO2
follows mass and fuel, which the segment choice carries.
"""
from __future__ import annotations

EVALUATION_YEAR = 2019
"""The year IntersectionZoo's MOVES models are made for (``mapping_moves``: 2019 - age)."""

MOVES_MAX_AGE_YEARS = 10
"""IntersectionZoo scores a vehicle older than this with its 10-year-old MOVES model."""

_FUELS = {"gas": "petrol", "diesel": "diesel"}

# (first model year, suffix) per norm ladder, newest last; the first row also covers older years.
_PC_PETROL = ((0, "PreEuro_3WCat_1987-90"), (1993, "Euro-1"), (1997, "Euro-2"), (2001, "Euro-3"),
              (2006, "Euro-4"), (2011, "Euro-5"), (2015, "Euro-6ab"), (2018, "Euro-6c"))
_PC_DIESEL = ((0, "conv"), (1993, "Euro-1"), (1997, "Euro-2"), (2001, "Euro-3"), (2006, "Euro-4"),
              (2011, "Euro-5"), (2015, "Euro-6ab"), (2018, "Euro-6c"))
_LCV_PETROL = ((0, "3WCat_1987-1990"), (1994, "Euro-1"), (1998, "Euro-2"), (2002, "Euro-3"),
               (2007, "Euro-4"), (2012, "Euro-5"), (2016, "Euro-6ab"), (2019, "Euro-6c"))
_LCV_DIESEL = ((0, "convlt_1986"), (1994, "Euro-1"), (1998, "Euro-2"), (2002, "Euro-3"),
               (2007, "Euro-4"), (2012, "Euro-5"), (2016, "Euro-6ab"), (2019, "Euro-6c"))
_HDV = ((0, "80ties"), (1993, "Euro-I"), (1996, "Euro-II"), (2001, "Euro-III"), (2006, "Euro-IV_SCR"),
        (2009, "Euro-V_SCR"), (2014, "Euro-VI_A-C"), (2019, "Euro-VI_D-E"))


def _norm(ladder: tuple[tuple[int, str], ...], model_year: int) -> str:
    suffix = ladder[0][1]
    for first_year, name in ladder:
        if model_year >= first_year:
            suffix = name
    return suffix


def model_year(age_years: int) -> int:
    """The model year of a vehicle ``age_years`` old in the evaluation year (2019)."""
    return EVALUATION_YEAR - age_years


def parse_mix_name(mix_name: str) -> tuple[int, str, int]:
    """``'21.gas.3'`` -> (MOVES source type 21, fuel ``'gas'``, age 3 years); ValueError otherwise."""
    parts = mix_name.split(".")
    if len(parts) != 3 or not parts[0].isdigit() or not parts[2].isdigit() or parts[1] not in _FUELS:
        raise ValueError(f"vehicle mix name {mix_name!r}: expected '<MOVES source type>.<gas|diesel>."
                         f"<age 0-30>', e.g. '21.gas.3'")
    age = int(parts[2])
    if age > 40:
        raise ValueError(f"vehicle mix name {mix_name!r}: age {age} outside 0-40 years")
    return int(parts[0]), parts[1], age


def hbefa4_class(mix_name: str) -> str:
    """The SUMO emission class (``HBEFA4/...``) nearest to an IntersectionZoo vehicle-mix entry.

    ``mix_name`` is ``<MOVES source type>.<gas|diesel>.<age in years>`` as in
    ``resources/vehicle_mix.csv``; see the module docstring for the mapping. Raises ValueError
    naming the entry for an unknown source type, fuel or age.
    """
    source, fuel, age = parse_mix_name(mix_name)
    year = model_year(age)
    hbefa_fuel = _FUELS[fuel]
    if source == 21:
        ladder = _PC_PETROL if fuel == "gas" else _PC_DIESEL
        return f"HBEFA4/PC_{hbefa_fuel}_{_norm(ladder, year)}"
    if source == 31 or (source == 32 and fuel == "gas"):
        ladder = _LCV_PETROL if fuel == "gas" else _LCV_DIESEL
        return f"HBEFA4/LCV_{hbefa_fuel}_N1-III_{_norm(ladder, year)}"
    if source == 32:
        return f"HBEFA4/RT_le7.5t_{_norm(_HDV, year)}"
    if source in (41, 42, 43):
        return f"HBEFA4/UBus_Std_gt15-18t_{_norm(_HDV, year)}"
    if 51 <= source <= 54:
        return f"HBEFA4/RT_gt7_5-12t_{_norm(_HDV, year)}"
    if source in (61, 62):
        return f"HBEFA4/TT_AT_gt34-40t_{_norm(_HDV, year)}"
    raise ValueError(f"vehicle mix name {mix_name!r}: MOVES source type {source} has no HBEFA4 "
                     "match (known: 21, 31, 32, 41-43, 51-54, 61, 62)")


def moves_model_key(mix_name: str) -> tuple[str, int, int]:
    """(fuel, model year, source type) of the MOVES surrogate IntersectionZoo scores this vehicle with:
    ``mapping_moves`` in ``code/sumo/physical_models.py`` (ages over 10 use the 10-year-old model)."""
    source, fuel, age = parse_mix_name(mix_name)
    return fuel, EVALUATION_YEAR - min(age, MOVES_MAX_AGE_YEARS), source


def mix_name_of(vehicle_id: str) -> str:
    """The vehicle-mix entry IntersectionZoo encodes in a vehicle id (``human_21.gas.3_A..`` -> ``21.gas.3``;
    its ``get_vehicle_emissions_type``); '' when the id has none."""
    parts = vehicle_id.split("_")
    return parts[1] if len(parts) > 2 and parts[1].count(".") == 2 else ""


RL_HBEFA4_CLASS = "HBEFA4/PC_petrol_Euro-4"
"""The class of the shared ``rl`` vType (IntersectionZoo gives every connected vehicle one car vType,
length 5 m; the id still names its mix entry, which the MOVES scoring uses): SUMO's default car class."""


def apply_hbefa4_classes(routes_file) -> int:
    """Give each vType of an IntersectionZoo route file that has no ``emissionClass`` its HBEFA4 class:
    a human vType (``vType_<driver>_<mix>_...``) that of its mix entry, the ``rl`` vType
    :data:`RL_HBEFA4_CLASS`. Rewrites the file atomically when something changed; returns how many
    vTypes were set."""
    import os
    import xml.etree.ElementTree as ET
    from pathlib import Path

    path = Path(routes_file)
    tree = ET.parse(path)
    changed = 0
    for vt in tree.getroot().iter("vType"):
        if vt.get("emissionClass"):
            continue
        vid = vt.get("id", "")
        mix = mix_name_of(vid[len("vType_"):]) if vid.startswith("vType_") else ""
        if mix:
            vt.set("emissionClass", hbefa4_class(mix))
        elif vid == "rl":
            vt.set("emissionClass", RL_HBEFA4_CLASS)
        else:
            continue
        changed += 1
    if changed:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tree.write(tmp, encoding="utf-8", xml_declaration=True)
        os.replace(tmp, path)
    return changed
