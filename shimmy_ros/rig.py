"""The rig: plant + controller (+ a run monitor) composed in one process, one executor.

``shimmy rig --ros-args -p duration:=10 -p k:=60000 -p lambda:=573.9`` (or
``ros2 run shimmy_ros rig ...``): every ``-p`` goes to the node that declares it. The run
ends by itself after ``duration`` seconds of simulated time (0: at Ctrl-C) and prints a
summary: parameters, final amplitudes, and the measured growth rate and frequency of the
shimmy mode beside the model's eigenvalue for the parameters in force at the end.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import params as table
from .analysis import envelope_amplitude, measure_shimmy
from .controller import ControllerNode
from .model import shimmy_eigenvalue
from .plant import PlantNode
from .qos import RECORD_QOS_RELIABLE
from .ros_params import declare_from_table


class RunMonitor(Node):
    """Keeps the run's joint states and the times of parameter changes, for the summary."""

    def __init__(self, node_name: str = 'rig', **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, 'rig', lambda c: self.values.update(c))
        self.t, self.y, self.delta = [], [], []
        self.changes = []   # (ROS time [s], node, {name: value})
        self.create_subscription(JointState, 'joint_states', self._on_joint, RECORD_QOS_RELIABLE)
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_event, 100)

    def _on_joint(self, msg: JointState) -> None:
        self.t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        self.y.append(msg.position[0])
        self.delta.append(msg.position[1])

    def _on_event(self, msg: ParameterEvent) -> None:
        changed = {p.name: p for p in msg.changed_parameters}
        if changed and msg.node.rsplit('/', 1)[-1] in ('plant', 'controller'):
            self.changes.append((msg.stamp.sec + 1e-9 * msg.stamp.nanosec, msg.node,
                                 sorted(changed)))


def summary_text(plant: PlantNode, controller: ControllerNode, monitor: RunMonitor) -> str:
    p = table.model_params(plant.values)
    lam = controller.values['lambda']
    t = np.asarray(monitor.t)
    lines = [f'shimmy rig: {plant.sim.time:.3f} s simulated in {plant.sim.steps} steps of '
             f'{plant.sim.dt * 1e3:g} ms, {len(t)} joint states received']
    lines.append(f'parameters: k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m, '
                 f'tyre_model={p.tyre_model}, lambda={lam:g} N m s/rad, '
                 f'torque_limit={controller.values["torque_limit"]:g} N m, '
                 f'm={p.m:g} kg, Izz={p.Izz:g} kg m^2, e={p.e:g} m, f={p.f:g} m, C={p.C:g} N/rad')
    if len(t) < 2:
        lines.append('no data received')
        return '\n'.join(lines)
    t = t - t[0]
    y = np.asarray(monitor.y)
    delta = np.asarray(monitor.delta)
    lines.append(f'final amplitudes (last 0.5 s): y {envelope_amplitude(t, y, 0.5):.4g} m, '
                 f'delta {envelope_amplitude(t, delta, 0.5):.4g} rad')
    t_from = 0.0
    if monitor.changes and plant.start_ns is not None:
        t_from = max(0.0, monitor.changes[-1][0] - plant.start_ns * 1e-9)
    sel = t >= t_from
    mode = measure_shimmy(t[sel], delta[sel])
    pred = complex(shimmy_eigenvalue(p, lam))
    where = f' since the last parameter change at t={t_from:.2f} s' if t_from > 0 else ''
    if mode is None:
        lines.append(f'shimmy mode{where}: too little data to measure')
    else:
        lines.append(f'shimmy mode of delta{where}: measured growth {mode.growth:+.4f} 1/s, '
                     f'omega {mode.omega:.4f} rad/s (period {mode.period:.3f} s)')
    lines.append(f'model eigenvalue: {pred.real:+.4f} {pred.imag:+.4f}i 1/s '
                 f'(period {2 * np.pi / pred.imag:.3f} s) -> '
                 f'{"unstable" if pred.real > 0 else "stable"}')
    d = plant.diagnostics()
    lines.append(f'pacing: steps late by {d["mean_lateness_ms"]:.2f} ms on average, '
                 f'{d["max_lateness_ms"]:.1f} ms at most; {d["overruns"]} overruns, '
                 f'{d["slips"]} slips; mean step {d["mean_step_us"]:.0f} us')
    return '\n'.join(lines)


def main(args=None) -> int:
    from .spin import run_nodes
    nodes = {}

    def make():
        nodes['plant'] = PlantNode()
        nodes['controller'] = ControllerNode()
        nodes['monitor'] = RunMonitor()
        return list(nodes.values())

    drain_until = []

    def until(_executor) -> bool:
        # at the end of the run, let the last messages arrive (0.1 s), then stop
        plant, duration = nodes['plant'], nodes['monitor'].values['duration']
        if duration <= 0:
            return False
        if plant.end_step is None or plant.end_step != int(round(duration / plant.sim.dt)):
            plant.stop_at(duration)  # (again if duration was changed live)
        if plant.finished and not drain_until:
            drain_until.append(time.monotonic() + 0.1)
        return bool(drain_until) and time.monotonic() > drain_until[0]

    def on_exit(_nodes) -> int:
        print(summary_text(nodes['plant'], nodes['controller'], nodes['monitor']), flush=True)
        return 0

    return run_nodes(make, args, until=until, on_exit=on_exit)


if __name__ == '__main__':
    sys.exit(main())
