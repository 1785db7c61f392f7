"""Timeline of one `pipetopo build-map` run across its processes: when each starts, is ready,
computes, and what the serial end costs.

Run by hand (a reading, not a table of docs/benchmarks.md; docs/speed.md quotes it)::

    python -m benchmarks.timeline MISSION [--jobs 2] [--json]

The run is `pipetopo build-map MISSION --out TMP --jobs N` from scratch in a fresh interpreter,
started from a script that spawned workers import too (as `__mp_main__`), so every process
logs the wall and CPU time (s) at which its imports of scipy.signal, its set-up, its visits'
halves (`stitch_visit`, `finish_visit`, `compute_visit`), the records written (`_finish`), the
end's imports (`_import_tail`) and the run's last stages (publish, the pool's shutdown, the
atexit handlers) begin and end, relative to the run's start; steps called more than once also
show the time spent inside them and the page faults they took (a cold heap's cost). The run's
wall less its atexit end is the interpreter's exit. The logging adds a few ms; time the run
with benchmarks/speed.py, not with this.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# The main module of the run (and of every spawned child): each function named below is wrapped
# to log "pid B|E name cpu_s wall_s" lines to TIMELINE_OUT as its module is first imported.
SCRIPT = r"""
import functools, importlib.abc, importlib.util, os, resource, sys, time
OUT = os.environ["TIMELINE_OUT"]
WATCH = {
    "pipetopo.pipeline.geometry_stage": ("stitch_visit", "finish_visit", "compute_visit", "_finish"),
    "pipetopo.pipeline.parallel": ("set_up_worker",),
    "pipetopo.pipeline.run": ("build_map_mission", "_import_tail"),
    "pipetopo.mapping.mission_map": ("run",),
    "pipetopo.mapping.plot": ("render_map",),
    "pipetopo.mapping.graph_io": ("write_map",),
    "pipetopo.io.publish": ("Run.publish",),
    "pipetopo.io.workers": ("WorkerPool.shutdown",),
    "scipy.signal": (),
}
def log(kind, name):
    with open(OUT, "a") as f:
        faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        f.write(f"{os.getpid()} {kind} {name} {time.process_time():.4f} {time.time():.4f} {faults}\n")
def wrap(module, name):
    owner, _, attribute = name.rpartition(".")
    owner = getattr(module, owner, None) if owner else module
    function = getattr(owner, attribute, None)
    if function is None:
        return
    label = module.__name__.rsplit(".", 1)[-1] + "." + name
    @functools.wraps(function)
    def logged(*args, **kwargs):
        log("B", label)
        try:
            return function(*args, **kwargs)
        finally:
            log("E", label)
    setattr(owner, attribute, logged)
class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name not in WATCH:
            return None
        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module
        def exec_module(module):
            log("B", "import " + name)
            run(module)
            log("E", "import " + name)
            for function in WATCH[name]:
                wrap(module, function)
        spec.loader.exec_module = exec_module
        return spec
sys.meta_path.insert(0, Hook())
log("B", "process")
if __name__ == "__main__":
    import atexit
    atexit.register(log, "E", "atexit")  # registered first, so it runs after the other handlers
    from pipetopo.cli.main import main
    sys.argv = ["pipetopo", *sys.argv[1:]]
    try:
        main()
    finally:
        log("E", "process")
"""


def record(mission: Path, jobs: int) -> tuple[list[tuple[int, str, str, float, float, int]], float]:
    """The events of one run (pid, B/E, name, CPU s, wall s since the run's start, minor page
    faults so far), its wall s."""
    work = Path(tempfile.mkdtemp(prefix="pipetopo-timeline-"))
    try:
        script, events = work / "timeline_cli.py", work / "events.txt"
        script.write_text(SCRIPT, encoding="utf-8")
        env = {**os.environ, "TIMELINE_OUT": str(events)}
        start = time.time()
        command = [sys.executable, str(script), "-q", "build-map", str(mission), "--out", str(work / "map")]
        subprocess.run([*command, "--jobs", str(jobs)], check=True, cwd=REPO, env=env, capture_output=True)
        wall = time.time() - start
        found = []
        for line in events.read_text(encoding="utf-8").splitlines():
            pid, kind, rest = line.split(" ", 2)
            name, cpu, at, faults = rest.rsplit(" ", 3)
            found.append((int(pid), kind, name, float(cpu), float(at) - start, int(faults)))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return found, wall


def summarise(events: list[tuple[int, str, str, float, float, int]]) -> list[dict[str, object]]:
    """Per process: its role, CPU, and when (wall s) each watched step first began and last ended;
    for steps called more than once, the wall and CPU s and the page faults inside them."""
    by_pid: dict[int, list[tuple[str, str, float, float, int]]] = collections.defaultdict(list)
    for pid, kind, name, cpu, at, faults in events:
        by_pid[pid].append((kind, name, cpu, at, faults))
    processes = []
    for pid, found in by_pid.items():
        steps: dict[str, dict[str, float]] = {}
        counts: collections.Counter[str] = collections.Counter()
        inside: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0.0, 0])
        began: dict[str, tuple[float, float, int]] = {}
        for kind, name, cpu, at, faults in found:
            step = steps.setdefault(name, {})
            if kind == "B":
                step.setdefault("begin_s", round(at, 3))
                step.setdefault("begin_cpu_s", round(cpu, 3))
                began[name] = (cpu, at, faults)
            else:
                counts[name] += 1
                step["end_s"], step["end_cpu_s"] = round(at, 3), round(cpu, 3)
                if name in began:  # the time spent inside the calls, summed (wall, CPU, faults)
                    inside[name][0] += at - began[name][1]
                    inside[name][1] += cpu - began[name][0]
                    inside[name][2] += faults - began[name][2]
        for name, n in counts.items():
            steps[name]["calls"] = n
            steps[name]["inside_s"], steps[name]["inside_cpu_s"] = (round(v, 3) for v in inside[name][:2])
            steps[name]["inside_faults"] = inside[name][2]
        role = "run" if "run.build_map_mission" in steps else "worker"
        cpu = max(c for _, _, c, _, _ in found)
        processes.append({"pid": pid, "role": role, "cpu_s": round(cpu, 3), "steps": steps})
    return sorted(processes, key=lambda p: (p["role"] != "run", p["pid"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args()
    events, wall = record(args.mission, args.jobs)
    processes = summarise(events)
    if args.json:
        print(json.dumps({"wall_s": round(wall, 3), "processes": processes}, indent=1))
        return
    print(f"build-map {args.mission} --jobs {args.jobs}: {wall:.2f} s wall, load {os.getloadavg()[0]:.1f}")
    for process in processes:
        print(f"{process['role']} (pid {process['pid']}): {process['cpu_s']:.2f} s CPU")
        for name, step in sorted(process["steps"].items(), key=lambda kv: kv[1].get("begin_s", 0.0)):
            n = step.get("calls", 1)
            calls = (
                f" x{n}, in {step['inside_s']:.2f} s (CPU {step['inside_cpu_s']:.2f}, "
                f"{step['inside_faults']} page faults)"
                if n > 1
                else ""
            )
            print(
                f"  {name}{calls}: {step.get('begin_s', 0):.2f} -> {step.get('end_s', float('nan')):.2f} s "
                f"(CPU {step.get('begin_cpu_s', 0):.2f} -> {step.get('end_cpu_s', float('nan')):.2f})"
            )


if __name__ == "__main__":
    main()
