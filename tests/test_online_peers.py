"""The online loop against controllers that are not the project's own.

Each peer is written here from the published message formats alone: a KUKA controller that sends
``<Rob TYPE="KUKA">…<IPOC>`` with the elements of its Ethernet configuration and applies the
``AK`` axis corrections of the ``<Sen>`` answers, and an ABB robot that sends ``EgmRobot``
(built with abb-robot-client's egm.proto classes) and moves to the ``EgmSensor``'s planned
joints. Their kinematics are Pinocchio's directly, their rotations written out by hand. With
live sensors over TCP on a tilted panel, ``online_align`` must converge within three rounds with
the tip kept, every answer carrying the right IPOC / a rising sequence number, and a robot that
falls silent must stop the correction without a jump.
"""

from __future__ import annotations

import math
import socket
import threading
import time
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from drillnormal.drivers import CorrectionLimits, DriverMover, online_align
from drillnormal.drivers.egm import EgmDriver
from drillnormal.drivers.rsi import RsiDriver
from drillnormal.drivers.rsi_config import read_rsi_config
from drillnormal.robots import load_cell
from drillnormal.sensors import Scene, SensorBus, SensorSimulator

pytestmark = pytest.mark.slow

CYCLE = 0.012  # both interfaces run at 12 ms too; a loaded test machine keeps up with it
LIMITS = CorrectionLimits(max_missed=40)
TOL = np.deg2rad(0.02)

RSI_CONFIG = """<ROOT>
  <CONFIG><IP_NUMBER>127.0.0.1</IP_NUMBER><PORT>49152</PORT><SENTYPE>PeerTest</SENTYPE>
    <ONLYSEND>FALSE</ONLYSEND></CONFIG>
  <SEND><ELEMENTS>
    <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" HOLDON="1" />
    <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" HOLDON="1" />
    <ELEMENT TAG="DEF_AIPos" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" HOLDON="1" />
    <ELEMENT TAG="DEF_ASPos" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" HOLDON="1" />
    <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" UNIT="0" HOLDON="1" />
  </ELEMENTS></SEND>
  <RECEIVE><ELEMENTS>
    <ELEMENT TAG="AK.A1" TYPE="DOUBLE" INDX="1" HOLDON="1" />
    <ELEMENT TAG="AK.A2" TYPE="DOUBLE" INDX="2" HOLDON="1" />
    <ELEMENT TAG="AK.A3" TYPE="DOUBLE" INDX="3" HOLDON="1" />
    <ELEMENT TAG="AK.A4" TYPE="DOUBLE" INDX="4" HOLDON="1" />
    <ELEMENT TAG="AK.A5" TYPE="DOUBLE" INDX="5" HOLDON="1" />
    <ELEMENT TAG="AK.A6" TYPE="DOUBLE" INDX="6" HOLDON="1" />
  </ELEMENTS></RECEIVE>
</ROOT>
"""


def _tool_pose(robot, q: np.ndarray) -> pin.SE3:
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    return pin.SE3(pin.updateFramePlacement(robot.model, data, robot.tool_frame_id))


def _kuka_abc_deg(R: np.ndarray) -> tuple[float, float, float]:
    """A, B, C of R = Rz(A) Ry(B) Rx(C), written out."""
    b = math.asin(-max(-1.0, min(1.0, R[2, 0])))
    a = math.atan2(R[1, 0], R[0, 0])
    c = math.atan2(R[2, 1], R[2, 2])
    return math.degrees(a), math.degrees(b), math.degrees(c)


def _quaternion_wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion of R (w >= 0), by the trace formula (R is near no half turn here)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-3:
        return (
            w,
            (R[2, 1] - R[1, 2]) / (4 * w),
            (R[0, 2] - R[2, 0]) / (4 * w),
            (R[1, 0] - R[0, 1]) / (4 * w),
        )
    q = pin.Quaternion(R)  # a half turn: let Pinocchio do the branch
    return q.w, q.x, q.y, q.z


class _Peer(threading.Thread):
    """A controller streaming to ``pc`` each cycle, applying the answer that comes in the cycle.

    Attributes:
        sent, answered, wrong: messages sent, answers in their cycle, answers with a wrong
            counter (an IPOC never sent / a sequence number not rising).
        stale: answers to an earlier message that came after its cycle (not applied).
        excess: the largest step of the applied axes over ``max_step_angle`` times the cycles
            since the answer applied before it (a late answer is skipped, so the next one may
            carry two steps; more than one step per cycle would be a jump): at most 1.
        silent: set to make the controller stop sending (a lost robot) until cleared.
    """

    def __init__(self, robot, pc, on_pose) -> None:
        super().__init__(daemon=True)
        self.robot, self.pc, self.on_pose = robot, pc, on_pose
        self.q0 = robot.q_home.copy()
        self.q = self.q0.copy()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sent = self.answered = self.wrong = self.stale = 0
        self.excess = 0.0
        self.cycles_since = 1
        self.silent = threading.Event()
        self.stop = threading.Event()
        self.moving = threading.Event()

    def run(self) -> None:
        k = 0
        while not self.stop.is_set():
            t_end = time.monotonic() + CYCLE
            if self.silent.is_set():
                time.sleep(CYCLE)
                continue
            k += 1
            self.sock.sendto(self.message(k), self.pc)
            self.sent += 1
            while (left := t_end - time.monotonic()) > 0:
                self.sock.settimeout(left)
                try:
                    data, _ = self.sock.recvfrom(65535)
                except OSError:
                    break
                q_new = self.answer(data, k)
                if q_new is not None:
                    self.answered += 1
                    step = float(np.max(np.abs(q_new - self.q)))
                    bound = self.cycles_since * LIMITS.max_step_angle
                    self.excess = max(self.excess, step / bound)
                    self.cycles_since = 0
                    if step > 0:
                        self.moving.set()
                    self.q = q_new
                    break
            self.cycles_since += 1
            self.on_pose(_tool_pose(self.robot, self.q))
            pause = t_end - time.monotonic()
            if pause > 0:
                time.sleep(pause)

    def close(self) -> None:
        self.stop.set()
        self.join(2.0)
        self.sock.close()


class _KukaPeer(_Peer):
    def message(self, k: int) -> bytes:
        T = _tool_pose(self.robot, self.q)
        x, y, z = T.translation * 1e3
        a, b, c = _kuka_abc_deg(T.rotation)
        axes = " ".join(f'A{i + 1}="{math.degrees(v):.4f}"' for i, v in enumerate(self.q))
        self.ipoc = 4_000_000 + 12 * k
        return (
            '<Rob TYPE="KUKA">\r\n'
            f'<RIst X="{x:.4f}" Y="{y:.4f}" Z="{z:.4f}" A="{a:.4f}" B="{b:.4f}" C="{c:.4f}" />'
            f'<RSol X="{x:.4f}" Y="{y:.4f}" Z="{z:.4f}" A="{a:.4f}" B="{b:.4f}" C="{c:.4f}" />'
            f"<AIPos {axes} /><ASPos {axes} />"
            f'<Delay D="{self.sent - self.answered}" />'
            f"<IPOC>{self.ipoc}</IPOC>\r\n</Rob>"
        ).encode("ascii")

    def answer(self, data: bytes, k: int) -> np.ndarray | None:
        root = ET.fromstring(data)
        if root.tag != "Sen" or root.get("Type") != "PeerTest":
            self.wrong += 1
            return None
        ipoc = int(root.findtext("IPOC"))
        if ipoc != self.ipoc:
            late = 4_000_000 < ipoc < self.ipoc and (ipoc - 4_000_000) % 12 == 0
            self.stale += int(late)
            self.wrong += int(not late)
            return None
        ak = root.find("AK")
        corr = np.deg2rad([float(ak.get(f"A{i}")) for i in range(1, 7)])
        return self.q0 + corr


class _AbbPeer(_Peer):
    def __init__(self, robot, pc, on_pose) -> None:
        from abb_robot_client._egm_protobuf import egm_pb2

        super().__init__(robot, pc, on_pose)
        self.pb = egm_pb2
        self.last_seqno = -1

    def message(self, k: int) -> bytes:
        pb = self.pb
        T = _tool_pose(self.robot, self.q)
        m = pb.EgmRobot()
        m.header.seqno, m.header.tm = k, int(k * CYCLE * 1e3)
        m.header.mtype = pb.EgmHeader.MSGTYPE_DATA
        m.feedBack.joints.joints.extend(np.degrees(self.q).tolist())
        x, y, z = T.translation * 1e3
        m.feedBack.cartesian.pos.x, m.feedBack.cartesian.pos.y, m.feedBack.cartesian.pos.z = x, y, z
        w, qx, qy, qz = _quaternion_wxyz(T.rotation)
        o = m.feedBack.cartesian.orient
        o.u0, o.u1, o.u2, o.u3 = w, qx, qy, qz
        m.planned.joints.CopyFrom(m.feedBack.joints)
        m.planned.cartesian.CopyFrom(m.feedBack.cartesian)
        m.motorState.state = pb.EgmMotorState.MOTORS_ON
        m.mciState.state = pb.EgmMCIState.MCI_RUNNING
        m.rapidExecState.state = pb.EgmRapidCtrlExecState.RAPID_RUNNING
        return m.SerializeToString()

    def answer(self, data: bytes, k: int) -> np.ndarray | None:
        s = self.pb.EgmSensor()
        s.ParseFromString(data)
        if s.header.seqno <= self.last_seqno or len(s.planned.joints.joints) != 6:
            self.wrong += 1
            return None
        self.last_seqno = s.header.seqno
        return np.deg2rad(np.array(s.planned.joints.joints))


def _driver(kind: str, tmp_path):
    if kind == "rsi":
        path = tmp_path / "peer.xml"
        path.write_text(RSI_CONFIG)
        return RsiDriver("127.0.0.1", 0, read_rsi_config(path), cycle=CYCLE, limits=LIMITS)
    return EgmDriver("127.0.0.1", 0, mode="joint", cycle=CYCLE, limits=LIMITS)


def _run(kind: str, tmp_path, surface: str, during=None):
    robot = load_cell("ur10")  # no axis map: the peers' axes are the URDF joints
    T0 = robot.fk_tool(robot.q_home)
    scene = Scene.from_tool_spec(robot.head, surface, T0)
    tip = [0.0]

    def on_pose(T: pin.SE3) -> None:
        scene.set_pose(T)
        tip[0] = max(tip[0], float(np.linalg.norm(T.translation - T0.translation)))

    with _driver(kind, tmp_path) as driver:
        peer = (_KukaPeer if kind == "rsi" else _AbbPeer)(robot, driver.address, on_pose)
        peer.start()
        try:
            with (
                SensorSimulator.tcp(scene, baudrate=None, seed=4) as sensors,
                SensorBus(sensors.urls, timeout=0.2) as bus,
            ):
                if during is not None:
                    threading.Thread(target=during, args=(peer,), daemon=True).start()
                result = online_align(
                    robot.head,
                    lambda: bus.read(16),
                    DriverMover(driver, robot, settle_timeout=30.0),
                    sigma_h=robot.head.sensor.accuracy / 4.0,
                )
        finally:
            peer.close()
        return result, scene, tip[0], peer, driver


@pytest.mark.parametrize("kind", ["rsi", "egm"])
def test_align_converges_against_a_peer_controller(kind, tmp_path):
    result, scene, tip, peer, driver = _run(kind, tmp_path, "plane:tilt_deg=1.8,azimuth_deg=120")
    assert result.converged, result.reason
    assert result.rounds <= 3
    assert scene.theta() < TOL
    assert tip < 0.1e-3
    assert peer.wrong == 0  # every answer had the right IPOC / a rising sequence number
    assert peer.answered > 0 and driver.answered >= peer.answered
    assert peer.excess <= 1.0 + 1e-9  # never more than one step per cycle


@pytest.mark.parametrize("kind", ["rsi", "egm"])
def test_a_peer_that_falls_silent_stops_the_correction_without_a_jump(kind, tmp_path):
    def fall_silent(peer) -> None:
        peer.moving.wait(10.0)
        peer.silent.set()
        time.sleep(1.0)  # 83 cycles: more than max_missed
        peer.silent.clear()

    result, scene, tip, peer, driver = _run(kind, tmp_path, "plane:tilt_deg=2", fall_silent)
    assert not result.converged
    assert "robot lost" in result.reason
    assert driver.stopped is not None
    assert peer.excess <= 1.0 + 1e-9
    assert scene.theta() > np.deg2rad(0.1)  # it stopped part way, where it was
