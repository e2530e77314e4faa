"""The paper's online loop on a KUKA KR 210 over RSI, without hardware.

Run:  python examples/kr210_online_rsi.py

1. A protocol-true RSI controller of the ``kr210`` cell streams ``<Rob TYPE="KUKA">`` every
   4 ms to the project's driver, which answers each with its IPOC and the next step of the
   axis corrections ``AK.A1..A6`` (the bundled Ethernet configuration ``axis``).
2. Four live sensors read a panel tilted 2 deg; the panel stays put while the arm moves the head.
3. Per round: read, estimate the normal, IK of the rotation about the tip (waypoints 0.05 deg
   apart), ramp the axes 0.01 deg per cycle, wait until settled, read again.
"""

from __future__ import annotations

import numpy as np

from drillnormal.drivers import DriverMover, online_align, open_driver, start_simulator
from drillnormal.robots import load_cell
from drillnormal.sensors import Scene, SensorBus, SensorSimulator


def main() -> None:
    robot = load_cell("kr210")
    T0 = robot.fk_tool(robot.q_home)
    scene = Scene.from_tool_spec(robot.head, "plane:tilt_deg=2,azimuth_deg=30", T0)
    with open_driver("rsi://127.0.0.1:0", rsi_config="axis") as driver:
        sim = start_simulator(
            "rsi", robot, robot.q_home, driver.address, rsi_config="axis", on_pose=scene.set_pose
        )
        try:
            with (
                SensorSimulator.tcp(scene, baudrate=None) as sensors,
                SensorBus(sensors.urls) as bus,
            ):
                mover = DriverMover(driver, robot)
                result = online_align(robot.head, lambda: bus.read(16), mover)
        finally:
            sim.close()
    for k, step in enumerate(result.steps):
        print(f"round {k}: theta {np.rad2deg(step.theta):.5f} deg ({step.normal_status})")
    tip = np.linalg.norm(scene.T_base_tool.translation - T0.translation)
    print(f"{result.reason} after {result.rounds} correction(s); the tip moved {tip * 1e6:.2f} um")
    in_cycle = f"{sim.answered_in_cycle}/{sim.sent}"
    print(f"answers sent: {driver.answered}; received in the controller's cycle: {in_cycle}")


if __name__ == "__main__":
    main()
