"""The two ROS 2 nodes over real DDS in real time: latency, missed periods, tracking.

Each case is ``wmrtrack ros2 run --isolated`` (both nodes as separate
processes in a loopback-only network namespace, Fast DDS) of the paper's
nominal case (``scenarios/paper_nominal.toml``, effort mode) with
``[simulation] control_period`` and ``t_final`` replaced:

* ``rt100``: 100 Hz, ``--seconds`` (60) of real time; odometry-to-command
  latency p50, p99, p99.9 and max, and the share of missed periods (a
  period is missed when no command arrives before the next odometry message;
  the k-th command answers period k, a pairing checked against the
  controller's ``~/tracking`` of t_k, published right after the command,
  whose own latency is printed too), measured by the simulated robot on the
  steady clock (odometry published -> command received by its executor thread);
* ``rt500``, ``rt1000``: 500 Hz and 1 kHz, the same;
* ``lockstep100``: 100 Hz in lockstep (deterministic), for the tracking RMS
  the real-time run is compared with;
* ``floor100``, ``floor500``: the peer, ``peer_ros2_echo.py``: two bare rclpy
  nodes echoing a 2-entry ``Float64MultiArray`` at 100 and 500 Hz in the same
  kind of namespace, with the same QoS and executor: the round trip that
  rclpy and the middleware cost alone, which the latencies above are read
  against (ratios printed); ``floor1000`` at 1 kHz;
* ``alone500``, ``alone1000``: the controller node alone (``wmrtrack ros2
  controller``, ``tracking_every`` as ``--tracking-every`` gives, default 1)
  against ``peer_ros2_robot.py``, a bare rclpy robot publishing
  ``nav_msgs/Odometry`` and counting the answers: the case of a real stack,
  where no simulator runs.

The load average (``/proc/loadavg``) before and after each case is printed
beside its figures (``--max-load L``: each case waits, up to 5 minutes, for
it to fall to L first).  ``--rounds`` (3) runs every case that many times, the
cases one after the other in each round, and prints the medians; the
results file (``--results``) keeps every round's figure.  Goals: 500 Hz
<= 1 % missed and 1 kHz <= 5 %, sim and controller both running; the
controller alone <= 1 % at 1 kHz; 100 Hz p99 <= 1.15x the bare echo's;
real-time RMS within 1.5x of lockstep's; at load <= 1 on a 2-core machine.

Run::

    python benchmarks/bench_ros2.py [--seconds 60] [--rounds 3] [--cases rt100,rt500,lockstep100]
        [--max-load 1.0] [--json PATH] [--results [PATH]] [--tracking-every N] [--diagnostics-every N]
        [--figure docs/img/ros2.png]

``--diagnostics-every N`` runs the real-time and lockstep cases with ``ros2
run --diagnostics-every N`` (the sim's /joint_states, and in real time
/clock, every N periods); each case prints which were on.

``--figure PATH`` draws docs/ros2.md's figure: the lockstep and real-time
runs over DDS beside in-process ``simulate`` at the same control period
(path, position error, torques, latency histogram).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results, add_results_argument

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_nominal.toml"
CASES = {
    "rt100": (0.01, False),
    "rt500": (0.002, False),
    "rt1000": (0.001, False),
    "lockstep100": (0.01, True),
}
FLOOR = {"floor100": 0.01, "floor500": 0.002, "floor1000": 0.001}
ALONE = {"alone500": 0.002, "alone1000": 0.001}


def _scenario(folder: Path, name: str, period: float, seconds: float) -> Path:
    text = PAPER.read_text().replace("t_final = 30.0", f"t_final = {seconds!r}\ncontrol_period = {period!r}")
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _load() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


def run_case(
    folder: Path, name: str, period: float, lockstep: bool, seconds: float, diagnostics_every: int = 1
) -> dict:
    path = _scenario(folder, name, period, seconds)
    out = folder / f"out_{name}"
    argv = [
        sys.executable,
        "-m",
        "wmrtrack.cli",
        "ros2",
        "run",
        str(path),
        "--out",
        str(out),
        "--isolated",
        "--no-figures",
        "-q",
        "--diagnostics-every",
        str(diagnostics_every),
    ] + (["--lockstep"] if lockstep else [])
    load0, t0 = _load(), time.monotonic()
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)
    wall, load1 = time.monotonic() - t0, _load()
    if proc.returncode != 0:
        raise SystemExit(f"{name}: {proc.stderr.strip()[-2000:]}")
    summary = json.loads((out / "metrics.json").read_text())
    ros = summary["extra"]["ros2"]
    return {
        "period_s": period,
        "lockstep": lockstep,
        "seconds": seconds,
        "joint_states_every": ros.get("joint_states_every", 1),
        "clock_every": ros.get("clock_every", 1),
        "wall_s": wall,
        "load_before": load0,
        "load_after": load1,
        "periods": ros["periods"],
        "missed": ros["missed"],
        "missed_share": ros["missed"] / max(ros["periods"], 1),
        "late_periods": ros.get("late_periods"),
        "unanswered": ros.get("unanswered"),
        "commands": ros.get("commands"),
        "latency_ms": ros["latency_ms"],
        "paired_by": ros.get("paired_by"),
        "tracking_latency_ms": ros.get("tracking_latency_ms"),
        "tracking_missed": ros.get("tracking_missed"),
        "rms_pos_after_m": summary["metrics"]["rms_pos_after"],
        "status": summary["status"],
        "_out": str(out),
        "_scenario": str(path),
    }


def _peer_pair(name: str, server: list[str], client: list[str], period: float, seconds: float) -> dict:
    """``server`` in the background and ``client`` to its end, in one loopback-only
    namespace; the client's JSON line with the timing and load figures added."""
    from wmrtrack.ros2.isolation import LoopbackNamespace

    load0, t0 = _load(), time.monotonic()
    with LoopbackNamespace() as ns:
        background = ns.popen(server, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            done = ns.run(client, capture_output=True, text=True, timeout=seconds + 180)
        finally:
            background.terminate()
            background.wait(timeout=10)
    if done.returncode != 0:
        raise SystemExit(f"{name}: {done.stderr.strip()[-2000:]}")
    r = json.loads(done.stdout.strip().splitlines()[-1])
    r.update(
        period_s=period,
        seconds=seconds,
        wall_s=time.monotonic() - t0,
        load_before=load0,
        load_after=_load(),
        missed_share=r["missed"] / max(r["periods"], 1),
    )
    return r


def run_floor(period: float, seconds: float) -> dict:
    """The peer (peer_ros2_echo.py): echo and pinger in one loopback-only namespace."""
    peer = str(Path(__file__).resolve().parent / "peer_ros2_echo.py")
    pinger = [sys.executable, peer, "pinger", "--rate", str(1 / period), "--seconds", str(seconds)]
    return _peer_pair("floor", [sys.executable, peer, "echo"], pinger, period, seconds)


def run_alone(folder: Path, period: float, seconds: float, tracking_every: int) -> dict:
    """The controller node alone against the bare peer robot (peer_ros2_robot.py)."""
    peer = str(Path(__file__).resolve().parent / "peer_ros2_robot.py")
    path = _scenario(folder, "alone", period, seconds + 30.0)
    controller = [
        sys.executable,
        "-m",
        "wmrtrack.cli",
        "ros2",
        "controller",
        str(path),
        "--stale-after",
        "5",
        "--ros-args",
        "-p",
        f"tracking_every:={tracking_every}",
    ]
    robot = [sys.executable, peer, "--rate", str(1 / period), "--seconds", str(seconds)]
    r = _peer_pair("alone", controller, robot, period, seconds)
    r["tracking_every"] = tracking_every
    return r


def figure(path, results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from wmrtrack import load_result, simulate
    from wmrtrack.scenario.scenario import load_scenario

    runs = {
        "DDS, lockstep": load_result(results["lockstep100"]["_out"]),
        "DDS, real time": load_result(results["rt100"]["_out"]),
    }
    inproc = simulate(load_scenario(results["lockstep100"]["_scenario"]))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    ax = axes[0]
    ax.plot(inproc["x_d"], inproc["y_d"], "k--", lw=1, label="reference")
    colors = {"DDS, lockstep": "C1", "DDS, real time": "C2"}
    ax.plot(inproc["x"], inproc["y"], color="C0", lw=2.5, alpha=0.5, label="in-process simulate")
    for label, r in runs.items():
        ax.plot(r["x"], r["y"], color=colors[label], lw=1, label=label)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="path (100 Hz control)")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.semilogy(
        inproc.t,
        np.hypot(inproc["e1"], inproc["e2"]),
        color="C0",
        lw=2.5,
        alpha=0.5,
        label="in-process simulate",
    )
    for label, r in runs.items():
        ax.semilogy(r.t, np.hypot(r["e1"], r["e2"]), color=colors[label], lw=1, label=label)
    d = np.hypot(runs["DDS, lockstep"]["x"] - inproc["x"], runs["DDS, lockstep"]["y"] - inproc["y"])
    ax.set(
        xlabel="t [s]",
        ylabel="|(e1, e2)| [m]",
        title=f"position error (lockstep vs in-process: max {d.max():.1e} m)",
    )
    ax.legend(fontsize=8)
    ax = axes[2]
    for label in ("DDS, real time", "DDS, lockstep"):
        ax.plot(runs[label].t, runs[label]["tau_l"], color=colors[label], lw=1, label=f"tau_L, {label}")
    ax.plot(inproc.t, inproc["tau_l"], "k:", lw=1, label="tau_L, in-process")
    ax.set(xlabel="t [s]", ylabel="[N m]", title="left wheel torque", xlim=(0, 5))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _report(name: str, r: dict, seconds: float, tracking_every: int) -> None:
    lat = r["latency_ms"]
    if name in ALONE:
        print(
            f"{name}: the controller alone at {1 / ALONE[name]:.0f} Hz against the bare robot, "
            f"tracking_every {tracking_every}, {seconds:g} s, "
            f"load {r['load_before']:.2f} -> {r['load_after']:.2f}: "
            f"latency p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, max "
            f"{lat['max']:.3f} ms; missed {r['missed']} of {r['periods']} "
            f"({100 * r['missed_share']:.3f} %)",
            flush=True,
        )
        return
    if name in FLOOR:
        print(
            f"{name}: bare rclpy echo at {1 / FLOOR[name]:.0f} Hz, {seconds:g} s, load "
            f"{r['load_before']:.2f} -> {r['load_after']:.2f}: round trip p50 {lat['p50']:.3f} ms, "
            f"p99 {lat['p99']:.3f} ms, p99.9 {lat['p99.9']:.3f} ms, max {lat['max']:.3f} ms; "
            f"missed {r['missed']} of {r['periods']} ({100 * r['missed_share']:.3f} %)",
            flush=True,
        )
        return
    period, lockstep = r["period_s"], r["lockstep"]
    rms = "n/a (a run shorter than the settling time)"
    if r["rms_pos_after_m"] is not None:
        rms = f"{r['rms_pos_after_m'] * 1e3:.3f} mm"
    print(
        f"{name}: {1 / period:.0f} Hz{' lockstep' if lockstep else ''}, {seconds:g} s, "
        f"/joint_states every {r['joint_states_every']}, /clock every {r['clock_every']} "
        f"(wall {r['wall_s']:.1f} s), load {r['load_before']:.2f} -> {r['load_after']:.2f}: "
        f"latency p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, "
        f"p99.9 {lat['p99.9']:.3f} ms, max {lat['max']:.3f} ms; missed "
        f"{r['missed']} of {r['periods']} ({100 * r['missed_share']:.3f} %); "
        f"RMS after settling {rms}",
        flush=True,
    )
    if r.get("tracking_latency_ms"):
        tl = r["tracking_latency_ms"]
        print(
            f"  (commands paired by {r['paired_by']}; to ~/tracking instead: p50 {tl['p50']:.3f} ms, "
            f"p99 {tl['p99']:.3f} ms, missed {r['tracking_missed']})",
            flush=True,
        )


def _settle(max_load: float | None, patience: float = 300.0) -> None:
    """Wait until the 1-minute load average is at most ``max_load`` (or ``patience`` [s] passed)."""
    if max_load is None:
        return
    deadline = time.monotonic() + patience
    while _load() > max_load and time.monotonic() < deadline:
        time.sleep(5.0)


def _run(name: str, folder: Path, args) -> dict:
    if name in ALONE:
        return run_alone(folder, ALONE[name], args.seconds, args.tracking_every)
    if name in FLOOR:
        return run_floor(FLOOR[name], args.seconds)
    period, lockstep = CASES[name]
    return run_case(folder, name, period, lockstep, args.seconds, args.diagnostics_every)


def _ratios(results: dict) -> dict:
    """Each real-time case's latency over the bare echo's at its rate, and the RMS ratio."""
    out = {}
    if "rt100" in results and "lockstep100" in results and results["lockstep100"]["rms_pos_after_m"]:
        out["rms_ratio_rt100_over_lockstep"] = (
            results["rt100"]["rms_pos_after_m"] / results["lockstep100"]["rms_pos_after_m"]
        )
    for rt, floor in (("rt100", "floor100"), ("rt500", "floor500"), ("rt1000", "floor1000")):
        if rt in results and floor in results:
            a, b = results[rt]["latency_ms"], results[floor]["latency_ms"]
            out[f"latency_ratio_{rt}_over_{floor}"] = {q: a[q] / b[q] for q in ("p50", "p99")}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rounds", type=int, default=3, help="rounds of all the cases, one after the other")
    ap.add_argument("--cases", default=",".join([*CASES, *FLOOR, *ALONE]))
    ap.add_argument("--tracking-every", type=int, default=1, help="the alone cases' ~/tracking decimation")
    ap.add_argument(
        "--diagnostics-every",
        type=int,
        default=1,
        help="the sim's /joint_states (and in real time /clock) decimation (ros2 run --diagnostics-every)",
    )
    ap.add_argument(
        "--max-load",
        type=float,
        default=None,
        help="before each case wait (up to 5 min) for the 1-minute load average to fall to this",
    )
    ap.add_argument("--json", default=None, help="every round's figures as JSON")
    ap.add_argument("--figure", default=None)
    add_results_argument(ap, "bench_ros2")
    args = ap.parse_args(argv)
    rec = Results("bench_ros2", argv=None if argv is None else [__file__, *argv])
    names = args.cases.split(",")
    unknown = [n for n in names if n not in CASES and n not in FLOOR and n not in ALONE]
    if unknown:
        ap.error(f"unknown cases {unknown}; known: {', '.join([*CASES, *FLOOR, *ALONE])}")
    rounds: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-ros2-") as tmp:
        for i in range(args.rounds):
            print(f"round {i + 1} of {args.rounds}", flush=True)
            results = {}
            folder = Path(tmp) / f"round{i + 1}"
            folder.mkdir()
            for name in names:
                _settle(args.max_load)
                results[name] = _run(name, folder, args)
                _report(name, results[name], args.seconds, args.tracking_every)
            results.update(_ratios(results))
            rounds.append(results)
        if args.figure:
            figure(args.figure, rounds[-1])
        for results in rounds:
            for r in results.values():
                if isinstance(r, dict):
                    r.pop("_out", None), r.pop("_scenario", None)
    print(
        f"medians of {args.rounds} rounds of {args.seconds:g} s (load before each case: in the lines above)"
    )
    for name in names:
        runs = [r[name] for r in rounds]
        missed = [100 * r["missed_share"] for r in runs]
        p50 = [r["latency_ms"]["p50"] for r in runs]
        p99 = [r["latency_ms"]["p99"] for r in runs]
        loads = [r["load_before"] for r in runs]
        print(
            f"  {name:12s} missed {statistics.median(missed):6.3f} % ({min(missed):.3f}-{max(missed):.3f}), "
            f"p50 {statistics.median(p50):.3f} ms, p99 {statistics.median(p99):.3f} ms, "
            f"load before {min(loads):.2f}-{max(loads):.2f}"
        )
        rec.figure(f"{name}_missed_pct", statistics.median(missed), "%", values=missed)
        rec.figure(f"{name}_p50_ms", statistics.median(p50), "ms", values=p50)
        rec.figure(f"{name}_p99_ms", statistics.median(p99), "ms", values=p99)
        rec.figure(f"{name}_load_before", statistics.median(loads), "", values=loads)
    for key in rounds[0]:
        if key.startswith("latency_ratio_"):
            case = key[len("latency_ratio_") :]
            q = [r[key]["p99"] for r in rounds]
            print(f"  {case}: p99 {statistics.median(q):.2f}x ({min(q):.2f}-{max(q):.2f})")
            rec.figure(f"{case}_p99", statistics.median(q), "x", values=q)
        elif key == "rms_ratio_rt100_over_lockstep":
            q = [r[key] for r in rounds]
            print(f"  real-time RMS / lockstep RMS at 100 Hz: {statistics.median(q):.3f}")
            rec.figure("rms_ratio_rt100_over_lockstep", statistics.median(q), "x", values=q)
    if args.json:
        Path(args.json).write_text(json.dumps(rounds, indent=2) + "\n")
    if args.results:
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
