"""Benchmark: cost of one physics step, offline simulation speed, and the real-time rig.

    .venv/bin/python bench/bench_plant.py [--rig-seconds 5]

Prints the numbers quoted in the README (no pass/fail: targets are read, not asserted).
"""
import argparse
import os
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402

from shimmy_ros.model import ShimmyParams, Simulator, eigenvalues, simulate  # noqa: E402


def bench_step():
    for tyre in ('relaxed', 'nonholonomic'):
        sim = Simulator(ShimmyParams(tyre_model=tyre), dt=1e-3)
        n = 5000
        t0 = time.perf_counter()
        for _ in range(n):
            sim.step(0.0)
        us = (time.perf_counter() - t0) / n * 1e6
        print(f'physics step ({tyre:12s}): {us:6.1f} us/step  '
              f'(budget at 1 kHz: 1000 us)')


def bench_offline():
    t0 = time.perf_counter()
    simulate(ShimmyParams(), 4.0, dt=1e-3)
    el = time.perf_counter() - t0
    print(f'offline simulation, 4 s at 1 kHz: {el:.3f} s wall = {4.0 / el:.1f}x real time')


def bench_sweep():
    ks = np.linspace(5000, 100000, 10000)
    eigenvalues(ShimmyParams(k=ks[:10]))
    t0 = time.perf_counter()
    eigenvalues(ShimmyParams(k=ks))
    print(f'eigenvalue sweep, 10,000 values of k: {time.perf_counter() - t0:.3f} s')


def bench_rig(seconds: float):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from shimmy_ros.controller import ControllerNode
    from shimmy_ros.plant import PlantNode
    rclpy.init()
    ex = SingleThreadedExecutor()
    plant, controller = PlantNode(), ControllerNode()
    ex.add_node(plant)
    ex.add_node(controller)
    c0, t0 = time.process_time(), time.monotonic()
    while plant.sim.time < seconds:
        ex.spin_once(timeout_sec=0.1)
    cpu = (time.process_time() - c0) / (time.monotonic() - t0)
    d = plant.diagnostics()
    print(f'rig (plant + controller, one process, 1 kHz, {seconds:g} s): steps late by '
          f'{d["mean_lateness_ms"]:.3f} ms mean, {d["max_lateness_ms"]:.1f} ms max; '
          f'{d["overruns"]} overruns, {d["slips"]} slips; step+publish {d["mean_step_us"]:.0f} us; '
          f'CPU {cpu:.2f} cores; controller answered {controller.handled}/{d["published"]}')
    ex.shutdown()
    plant.destroy_node()
    controller.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--rig-seconds', type=float, default=5.0)
    a = ap.parse_args()
    bench_step()
    bench_offline()
    bench_sweep()
    bench_rig(a.rig_seconds)
