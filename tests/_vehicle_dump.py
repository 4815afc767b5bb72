"""Every number of a Vehicle as plain data: parameters, compiled matrices and each component's
outputs on a grid. ``tests/data/vehicle_reference.json`` holds this dump: first made with the
Python builders that the vehicle files replaced (commit 9e12bd3, ``_build_spark_ev`` /
``_build_bevx``), regenerated in issue 10 for its deliberate changes (the documented 3.0 V cell
floor, the coulombic efficiency named a calibration, the start fuel of the APU), so the bundled
files are checked number by number."""

from __future__ import annotations

import numpy as np

#: (vehicle, overrides) pairs of the reference.
CASES = [
    ("spark_ev", {}),
    ("bevx", {}),
    ("spark_ev", {"m": 1500.0, "aux_w": 500.0, "motor_max_power_w": 90e3, "i_fd": 4.2}),
    ("bevx", {"curb_kg": 1500.0, "battery_capacity_ah": 52.0, "q_lhv_j_per_kg": 42e6}),
    ("spark_ev", {"load_kg": 75.0}),
]


def _list(x):
    return np.asarray(x, dtype=float).tolist()


def dump(v) -> dict:
    """The numbers of vehicle ``v`` (lists of floats, strings for reprs)."""
    nm = v.numeric
    w = np.linspace(0.0, 560.0, 15)
    t = np.linspace(-450.0, 450.0, 13)
    W, T = np.meshgrid(w, t)
    out = {
        "parameters": dict(v.parameters),
        "sources": dict(v.sources),
        "mass_kg": v.mass_kg,
        "A": _list(nm.A),
        "B": _list(nm.B),
        "H": _list(nm.H),
        "M": _list(nm.mass_matrix),
        "speed_map": {k: _list(x) for k, x in nm.speed_map.items()},
        "motors": sorted(v.motors),
        "describe": {
            k: str(x) for k, x in v.describe().items() if k not in ("parameters", "sources")
        },
    }
    motor = v.motor
    p, ok = motor.electrical_power(W, T)
    out["motor"] = {
        "max": _list(motor.max_torque(w)),
        "min": _list(motor.min_torque(w)),
        "p": _list(np.where(ok, p, -1e99)),
        "ok": _list(ok),
        "speed": motor.max_speed_radps,
        "repr": repr(motor),
    }
    b = v.battery
    soc = np.linspace(0.0, 1.0, 21)
    pw = np.linspace(-80e3, 120e3, 11)
    S, P = np.meshgrid(soc, pw)
    i, ok = b.current(S, P)
    out["battery"] = {
        "ocv": _list(b.ocv(soc)),
        "rd": _list(b.r_discharge(soc)),
        "rc": _list(b.r_charge(soc)),
        "i": _list(np.where(ok, i, -1e99)),
        "ok": _list(ok),
        "pd": _list(b.max_discharge_power(soc)),
        "pc": _list(b.max_charge_power(soc)),
        "repr": repr(b),
        "cap": b.capacity_ah,
        "eta": b.coulombic_efficiency,
    }
    vs = np.linspace(0.0, 45.0, 19)
    out["road"] = {
        "f0": _list(v.road_load.force(vs)),
        "f5": _list(v.road_load.force(vs, 0.05)),
        "repr": repr(v.road_load),
    }
    out["blend"] = _list(v.blending.factor(vs))
    out["aux_w"] = v.aux.power_w
    out["charger"] = [v.charger_eff, v.charge_power_w]
    a = v.axle
    out["axle"] = [
        a.wheelbase_m,
        a.cg_to_front_m,
        a.cg_height_m,
        a.driven_axle,
        a.mu,
        _list(a.driven_normal_force(v.mass_kg, np.linspace(-3, 3, 7), 0.02)),
    ]
    if v.apu is not None:
        apu = v.apu
        we = np.linspace(100.0, 480.0, 9)
        te = np.linspace(0.0, 100.0, 6)
        WE, TE = np.meshgrid(we, te)
        gp, gok = apu.generator.electrical_power(WE, -TE)
        out["apu"] = {
            "ratio": apu.generator_ratio,
            "J": apu.inertia_kgm2,
            "repr": repr(apu),
            "fuel": _list(apu.engine.fuel_rate_or_inf(WE, TE).clip(max=1e99)),
            "gen": _list(np.where(gok, gp, -1e99)),
        }
    return out
