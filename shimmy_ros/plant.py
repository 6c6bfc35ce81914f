"""Plant node: integrates the shimmy model in real time and publishes its state.

Thin adapter around :class:`shimmy_ros.model.Simulator` (the physics) and
:class:`shimmy_ros.pacing.WallClockPacer` (how many steps are due on the wall clock).

Topics (relative names, so namespaces and remapping work):
  publishes  ``joint_states`` (sensor_msgs/JointState), ``king_pin_displacement`` [m],
             ``fork_angle`` [rad], ``fork_rate`` [rad/s], ``tyre_force`` [N] (std_msgs/Float64),
             ``/diagnostics`` (pacing error, overruns, step time) at 1 Hz
  subscribes ``steer_torque`` (std_msgs/Float64, N m)
Service ``~/reset`` (std_srvs/Trigger): back to (y0, delta0) at rest, the run goes on.
"""
from __future__ import annotations

import collections
import math
import sys
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from . import params as table
from .model import DELTA, DELTA_DOT, Simulator, Y_DOT, Y_FORCE, Y_POS
from .pacing import WallClockPacer
from .qos import CONTROL_QOS, MONITOR_QOS
from .ros_params import declare_from_table

JOINT_NAMES = ['king_pin_lateral', 'fork_steer']
_MODEL_KEYS = ('m', 'Izz', 'e', 'f', 'C', 'k', 'v', 'sigma', 'tyre_model')


def stamp_from_ns(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class PlantNode(Node):
    def __init__(self, node_name: str = 'plant', autostart: bool = True, history: int = 0,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        #: (stamp ns, y, delta) of the last `history` published states, for an in-process
        #: summary without a subscription (the rig); 0 = keep none
        self.history = collections.deque(maxlen=history) if history else None
        self.values = declare_from_table(self, 'plant', self._on_params_changed)
        v = self.values
        self.sim = Simulator(table.model_params(v), dt=1.0 / v['rate_hz'],
                             delta0=v['delta0'], y0=v['y0'])
        ratio = v['rate_hz'] / v['publish_rate_hz']
        self.publish_every = max(1, int(round(ratio)))
        if abs(ratio - self.publish_every) > 1e-9:
            self.get_logger().warning(
                f'publish_rate_hz {v["publish_rate_hz"]} does not divide rate_hz '
                f'{v["rate_hz"]}: publishing every {self.publish_every} steps')
        self.pacer = WallClockPacer(self.sim.dt, v['max_catchup_steps'])

        self.pub_joint = self.create_publisher(JointState, 'joint_states', MONITOR_QOS)
        self.pub_y = self.create_publisher(Float64, 'king_pin_displacement', MONITOR_QOS)
        self.pub_delta = self.create_publisher(Float64, 'fork_angle', MONITOR_QOS)
        self.pub_rate = self.create_publisher(Float64, 'fork_rate', CONTROL_QOS)
        self.pub_Y = self.create_publisher(Float64, 'tyre_force', MONITOR_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.torque_sub = self.create_subscription(Float64, 'steer_torque', self._on_torque,
                                                   CONTROL_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self.torque = 0.0            #: last commanded torque [N m]
        self.torque_stamp = None     #: wall time it arrived [s]
        self.torque_timed_out = False
        self.bad_torque_msgs = 0
        self.state_resets = 0        #: non-finite states recovered by a reset
        self.published = 0           #: joint_states messages published
        self.step_time_total = 0.0
        self.start_ns = None         #: ROS time [ns] of simulated time 0
        self.end_step = None         #: stop stepping at this step count (None: never)

        self.timer = self.create_timer(self.sim.dt, self._on_timer)
        self.started = autostart
        if not autostart:
            self.timer.cancel()  # start() begins stepping (the rig waits for its recorder)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f'plant running: {self.sim.p.tyre_model} tyre, k={self.sim.p.k:g} N/m, '
            f'v={self.sim.p.v:g} m/s, sigma={self.sim.p.sigma:g} m, step {self.sim.dt*1e3:g} ms')

    # ---------------------------------------------------------------- parameters
    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)
        if any(k in _MODEL_KEYS for k in changed):
            self.sim.set_params(table.model_params(self.values))  # state carries over
        if 'delta0' in changed or 'y0' in changed:
            self.sim.delta0, self.sim.y0 = self.values['delta0'], self.values['y0']
        if 'max_catchup_steps' in changed:
            self.pacer.max_catchup = int(changed['max_catchup_steps'])

    # ---------------------------------------------------------------- inputs
    def _on_torque(self, msg: Float64) -> None:
        T = msg.data
        if not math.isfinite(T):
            self.bad_torque_msgs += 1
            self.get_logger().warning(
                f'ignoring non-finite steer_torque {T!r} ({self.bad_torque_msgs} so far)',
                throttle_duration_sec=1.0)
            return
        self.torque = T
        self.torque_stamp = time.monotonic()
        self.torque_timed_out = False

    def _on_reset(self, request, response):
        self.sim.reset()
        response.success = True
        response.message = (f'reset to y0={self.sim.y0} m, delta0={self.sim.delta0} rad at '
                            f't={self.sim.time:.3f} s')
        self.get_logger().info(response.message)
        return response

    def applied_torque(self, now_mono: float) -> float:
        timeout = self.values['torque_timeout']
        if self.torque_stamp is not None and timeout > 0 and \
                now_mono - self.torque_stamp > timeout:
            if not self.torque_timed_out:
                self.get_logger().warning(
                    f'no steer_torque for {timeout} s: applying 0 N m until one arrives')
                self.torque_timed_out = True
            return 0.0
        return self.torque

    # ---------------------------------------------------------------- stepping
    def _on_timer(self) -> None:
        if self.start_ns is None:
            self.start_ns = self.get_clock().now().nanoseconds
        n = self.pacer.due(time.monotonic())
        if self.end_step is not None:
            remaining = self.end_step - self.sim.steps
            if remaining <= 0:
                self.timer.cancel()
                return
            n = min(n, remaining)
        if n:
            self.advance(n)

    def start(self) -> None:
        if not self.started:
            self.started = True
            self.timer.reset()

    def stop_at(self, sim_time: float) -> None:
        """Stop stepping once simulated time reaches sim_time [s] (the rig's duration)."""
        self.end_step = int(round(sim_time / self.sim.dt))

    @property
    def finished(self) -> bool:
        return self.end_step is not None and self.sim.steps >= self.end_step

    def poll_torque(self) -> None:
        """Take a steer_torque that has arrived but not been dispatched yet.

        In a single-threaded executor a due timer is served before a ready subscription, so
        the controller's answer to the last state would otherwise wait one more step. The
        executor's own take then finds nothing and skips (rclpy handles that).
        """
        try:
            with self.torque_sub.handle:
                taken = self.torque_sub.handle.take_message(Float64, False)
        except Exception:  # noqa: BLE001 - never let this optimisation stop the plant
            return
        if taken is not None:
            self._on_torque(taken[0])

    def advance(self, n: int) -> None:
        """Run n physics steps, publishing every publish_every-th (wall-clock free)."""
        self.poll_torque()
        T = self.applied_torque(time.monotonic())
        t_cpu = time.perf_counter()
        for _ in range(n):
            state = self.sim.step(T)
            if not all(map(math.isfinite, state)):
                self.state_resets += 1
                self.get_logger().error(
                    f'state became non-finite at t={self.sim.time:.3f} s; reset to initial '
                    f'state ({self.state_resets} so far)')
                self.sim.reset()
            if self.sim.steps % self.publish_every == 0:
                self.publish_state()
        self.step_time_total += time.perf_counter() - t_cpu

    def publish_state(self) -> None:
        x = self.sim.state
        T = self.sim.torque
        if self.start_ns is None:
            self.start_ns = self.get_clock().now().nanoseconds
        stamp_ns = self.start_ns + int(round(self.sim.time * 1e9))  # simulated time
        y, delta = float(x[Y_POS]), float(x[DELTA])
        js = JointState()
        js.header.stamp = stamp_from_ns(stamp_ns)
        js.name = JOINT_NAMES
        js.position = [y, delta]
        js.velocity = [float(x[Y_DOT]), float(x[DELTA_DOT])]
        js.effort = [float(-self.sim.p.k * x[Y_POS]), float(T)]
        self.pub_joint.publish(js)
        if self.history is not None:
            self.history.append((stamp_ns, y, delta))
        self.pub_y.publish(Float64(data=y))
        self.pub_delta.publish(Float64(data=delta))
        self.pub_rate.publish(Float64(data=float(x[DELTA_DOT])))
        self.pub_Y.publish(Float64(data=float(x[Y_FORCE])))
        self.published += 1

    # ---------------------------------------------------------------- diagnostics
    def diagnostics(self) -> dict:
        now = time.monotonic()
        steps = max(1, self.sim.steps)
        return {
            'sim_time_s': self.sim.time,
            'steps': self.sim.steps,
            'published': self.published,
            'pacing_error_ms': 1e3 * self.pacer.pacing_error(now),
            'mean_lateness_ms': 1e3 * self.pacer.mean_lateness,
            'max_lateness_ms': 1e3 * self.pacer.lateness_max,
            'overruns': self.pacer.overruns,
            'slips': self.pacer.slips,
            'max_steps_due': self.pacer.max_due,
            'mean_step_us': 1e6 * self.step_time_total / steps,
            'torque_Nm': self.sim.torque,
            'bad_torque_msgs': self.bad_torque_msgs,
            'state_resets': self.state_resets,
        }

    def _publish_diagnostics(self) -> None:
        d = self.diagnostics()
        late = d['overruns'] > 0 or d['slips'] > 0
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if late else DiagnosticStatus.OK,
            name=f'{self.get_name()}: real-time pacing',
            message='late steps caught up' if late else 'on time',
            hardware_id='shimmy_ros')
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                         for k, v in d.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args=None) -> int:
    from .spin import run_nodes
    return run_nodes(lambda: [PlantNode()], args)


if __name__ == '__main__':
    sys.exit(main())
