"""The confidence of a registration from truth: right truths against wrong ones, held-out seeds.

Run by hand (``nice -n 10 python -m benchmarks.truth_confidence``: both seed sets;
``--held-out-only`` to confirm the chosen threshold on the held-out set alone; ``--seeds`` and
``--held-out`` take other sets as ``0-39,100-139``); the figures go to docs/benchmarks.md
(section "Truth registration confidence"). Observation-level missions (random layouts of 6 to 60
junctions, a third with loops; default sensor errors, and on odd seeds three to five times the
drift and odometry errors; every fifth mission without odometry, so a schematic map) are mapped
and evaluated with (a) their own truth, (b) the truth of another mission on another layout with
as many visits (the user's loop5 map against tree6's layout and truth), (c) their truth with two
layout nodes of one exit count swapped (B1 and B2 of tree6). ``TRUTH_MIN_AGREEMENT`` and
``TRUTH_GATE_FACTOR`` were chosen on seeds 0-39 and 100-139 (``--seeds``' default) and are
checked on seeds 200-239 (``--held-out``'s), which no choice looked at.

Also, without truth: how well the survey-only registration fits (``survey_fit``) against (d) the
mission's own layout and (e) the other mission's layout; ``SURVEY_MIN_FIT`` is judged the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from pipetopo.config import default_config
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.inputs import layout_geometry, map_geometry
from pipetopo.evaluate.registration import register_survey
from pipetopo.evaluate.truth_registration import SURVEY_MIN_FIT, TRUTH_MIN_AGREEMENT, survey_fit
from pipetopo.mapping import build_map, identify
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, route_wander, simulate_observations

SIZES = (6, 10, 15, 22, 30, 40, 50, 60)
HARD = dataclasses.replace(
    SensorErrors(),
    imu_drift_deg_per_s=0.02,
    imu_walk_deg_per_sqrt_s=0.06,
    odometry_scale=0.05,
    odometry_sigma_per_sqrt_m=0.06,
)


def _layout(seed: int) -> Any:
    junctions = SIZES[seed % len(SIZES)]
    return random_layout(junctions, max(1, junctions // 10) if seed % 3 == 0 else 0, 7000 + seed)


def _swapped(layout: Any, truth: list[str], seed: int) -> list[str] | None:
    """``truth`` with two visited layout nodes of one exit count (and apart) exchanged."""
    rng = np.random.default_rng(seed)
    visited = sorted(set(truth))
    for _ in range(50):
        a, b = rng.choice(len(visited), 2, replace=False)
        na, nb = visited[a], visited[b]
        pa, pb = layout.node(na), layout.node(nb)
        if layout.degree(na) == layout.degree(nb) and np.hypot(pa.x - pb.x, pa.y - pb.y) > 1.0:
            return [nb if v == na else na if v == nb else v for v in truth]
    return None


def seed_set(text: str) -> list[int]:
    """``"0-39,100-139"`` as the list of seeds it names (ranges inclusive, single seeds allowed)."""
    seeds: list[int] = []
    for part in text.split(","):
        first, _, last = part.strip().partition("-")
        seeds.extend(range(int(first), int(last or first) + 1))
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"{text!r}: give distinct seeds as 0-39,100-139")
    return seeds


def run(seeds: list[int]) -> dict[str, list[float]]:
    config = default_config()
    out: dict[str, list[float]] = {
        "right": [],
        "other mission": [],
        "swapped": [],
        "survey right": [],
        "survey other": [],
    }
    for seed in seeds:
        layout = _layout(seed)
        errors = HARD if seed % 2 else SensorErrors()
        sim = simulate_observations(layout, route_explore(layout, seed), errors, seed, odometry=seed % 5 != 4)
        result = identify.run(sim.observations, config.identify, sim.appearance)
        topomap = build_map.run(result, sim.observations, config.map, config.identify, "bench")
        doc = map_to_dict(topomap, {})
        truth = list(sim.truth)
        out["right"].append(evaluate(doc, layout, config.evaluate, truth)["registration"]["confidence"])
        other = _layout(seed + 1000)
        wander = [node for node, _ in route_wander(other, seed, len(truth))][: len(truth)]
        if len(wander) == len(truth):
            report = evaluate(doc, other, config.evaluate, wander)
            out["other mission"].append(report["registration"]["confidence"])
        for key, survey in (("survey right", layout), ("survey other", other)):
            mapg, layg = map_geometry(doc), layout_geometry(survey)
            reg = register_survey(mapg, layg, config.evaluate)
            out[key].append(survey_fit(mapg, layg, reg, config.evaluate))
        swapped = _swapped(layout, truth, seed)
        if swapped is not None:
            out["swapped"].append(
                evaluate(doc, layout, config.evaluate, swapped)["registration"]["confidence"]
            )
    return out


def _rates(found: dict[str, list[float]], threshold: float, survey: bool = False) -> str:
    right = np.array(found["survey right" if survey else "right"])
    what = "surveys" if survey else "truths"
    rows = [f"right {what} flagged {np.mean(right < threshold):.1%} (of {right.size})"]
    for key in ("survey other",) if survey else ("other mission", "swapped"):
        wrong = np.array(found[key])
        rows.append(f"{key} missed {np.mean(wrong >= threshold):.1%} (of {wrong.size})")
    return "; ".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seed_set, default="0-39,100-139", help="the choosing set")
    parser.add_argument("--held-out", type=seed_set, default="200-239", help="the checking set")
    parser.add_argument("--held-out-only", action="store_true", help="run the held-out set alone")
    args = parser.parse_args()
    if set(args.seeds) & set(args.held_out):
        parser.error("the held-out seeds must not be among the choosing ones")
    print(f"choosing seeds {len(args.seeds)}, held-out seeds {len(args.held_out)} ({args.held_out[0]}-...)")
    held_out = run(args.held_out)
    choosing = None if args.held_out_only else run(args.seeds)
    for name, found in (("choosing", choosing), ("held-out", held_out)):
        if found is None:
            continue
        for key, values in found.items():
            v = np.array(values)
            print(
                f"{name:9} {key:14} n={v.size:3} min {v.min():.2f} p5 {np.percentile(v, 5):.2f} "
                f"median {np.median(v):.2f} p95 {np.percentile(v, 95):.2f} max {v.max():.2f}"
            )
    for threshold in (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9) if choosing is not None else ():
        print(f"threshold {threshold:.2f} choosing: {_rates(choosing, threshold)}")
    print(f"held-out at TRUTH_MIN_AGREEMENT {TRUTH_MIN_AGREEMENT}: {_rates(held_out, TRUTH_MIN_AGREEMENT)}")
    for threshold in (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9) if choosing is not None else ():
        print(f"survey fit {threshold:.2f} choosing: {_rates(choosing, threshold, survey=True)}")
    print(f"held-out at SURVEY_MIN_FIT {SURVEY_MIN_FIT}: {_rates(held_out, SURVEY_MIN_FIT, survey=True)}")


if __name__ == "__main__":
    main()
