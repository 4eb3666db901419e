"""How far the default time step is from a fine reference: the arm's numerical convergence.

    python scripts/convergence.py [--seconds 10] [--reference 1e-4] [--hysteresis bouc-wen] [--timesteps 0.001,0.00075,0.0005]

Runs the festo arm under the festo-train APRBS and the anh arm under the anh-prbs PRBS at
the default physics time step and at ``--reference`` [s], sample for sample (the same
voltages, held over each sample period), and prints the largest angle difference [deg] at
any sample, the largest away from the end stops (no joint of the reference within
``STOP_MARGIN_DEG`` of its range's end: a strike's 2 ms stop is the stiffest thing the
step resolves), and the difference of the rest angles [deg] reached after the signal ends
(3 s more at the last voltage, then 5 s of the centre voltage), for each timestep. A time
step that does not divide a profile's sample period is skipped for that profile (a "-" row).
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import pamarm
from pamarm.model import model_params, state_index
from pamarm.signals import PRESETS
from pamarm.stepping import run_samples

CASES = (("festo", "festo-train"), ("anh", "anh-prbs"))
REST_SECONDS = 8.0
STOP_MARGIN_DEG = 0.5


def angles(profile: str, preset: str, seconds: float, timestep: float, hysteresis: bool | str) -> np.ndarray:
    """Joint angles [deg] at every sample of ``seconds`` of ``preset``, then at rest (the last row)."""
    model = pamarm.load_model(profile, timestep=timestep, hysteresis=hysteresis)
    period = model_params(model)["values"]["sample_period"]
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    n = round(seconds / period)
    u = PRESETS[preset].spec(seed=0).generate(n, period)
    hold = round(3.0 / period)
    centre = np.full((round(5.0 / period), model.nu), model_params(model)["values"]["u_center"])
    u = np.vstack([u, np.repeat(u[-1:], hold, axis=0), centre])
    out = run_samples(model, data, u, round(period / timestep), state_index(model).act)
    return np.degrees(np.vstack([out[:n, :2], [data.qpos[:2]]]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="signal length [s]")
    parser.add_argument("--reference", type=float, default=1e-4, help="reference time step [s]")
    parser.add_argument("--timesteps", default="0.001,0.00075,0.0005", help="time steps to compare [s], comma-separated")
    parser.add_argument("--hysteresis", default="bouc-wen", choices=("bouc-wen", "maxwell-slip", "off"))
    args = parser.parse_args()
    print(f"against a {args.reference * 1e3:g} ms reference, {args.seconds:g} s, hysteresis {args.hysteresis}:")
    print("| arm | signal | timestep [ms] | largest angle error [deg] | away from the end stops | rest angle error [deg] |")
    print("|---|---|---:|---:|---:|---:|")
    for profile, preset in CASES:
        reference = angles(profile, preset, args.seconds, args.reference, args.hysteresis)
        nominal = pamarm.load_model(profile)
        limits = np.degrees(nominal.jnt_range[:2, 1])
        away = (np.abs(reference[:-1]) < limits - STOP_MARGIN_DEG).all(axis=1)
        period = model_params(nominal)["values"]["sample_period"]
        for timestep in (float(t) for t in args.timesteps.split(",")):
            if abs(period / timestep - round(period / timestep)) > 1e-9:
                skipped = f"(does not divide its {period * 1e3:g} ms sample)"
                print(f"| {profile} | {preset} | {timestep * 1e3:g} | - | - | - {skipped} |")
                continue
            run = angles(profile, preset, args.seconds, timestep, args.hysteresis)
            error = np.abs(run[:-1] - reference[:-1]).max(axis=1)
            rest = float(np.abs(run[-1] - reference[-1]).max())
            off_stops = f"{error[away].max():.3f}" if away.any() else "-"  # "-": every sample at a stop
            print(f"| {profile} | {preset} | {timestep * 1e3:g} | {error.max():.3f} | {off_stops} | {rest:.4f} |")


if __name__ == "__main__":
    main()
