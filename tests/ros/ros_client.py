"""A real rospy client of the bridge, run under the system Python that has ROS.

The tests (under the venv's Python, which has no rospy) run this as a subprocess: it
reads a list of steps as JSON on stdin, runs them in order against the bridge named
by ``--bridge`` and prints one JSON list of outcomes on stdout. Steps:

- ``{"op": "static_tf", "parent", "child", "translation", "rotation"}``: latch a tf2
  static transform (kept for the life of this process);
- ``{"op": "stability", "request": {...}}``: call ``<bridge>/stability``;
- ``{"op": "counterfactual", "request": {...}}``: call ``<bridge>/counterfactual``
  (``action`` given as [x, y, z]);
- ``{"op": "action", "goal": {...}, "timeout": s}``: send a goal, wait for the result;
- ``{"op": "cancel", "goal": {...}, "after": s}``: send a goal, cancel it ``after`` s
  into its "querying" stage, wait for the end;
- ``{"op": "markers", "timeout": s, "topic"?}``: the latched ``<bridge>/markers``
  message (or ``<bridge>/<topic>``, e.g. ``support_markers``).

Towers are ``{"frame_id", "stamp"?, "blocks": [{"position", "orientation"?, "size"?,
"mass"?, "friction"?, "id"?}]}`` (``observations`` a list of them); ``prior`` entries
are the wire's ``{"block", "mean": [x, y], "sigma": [sx, sy]}``; a request or goal
carries the message's other fields by name. Messages come back as plain JSON (times
as float seconds).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import actionlib
import genpy
import rospy
import tf2_ros
from actionlib_msgs.msg import GoalStatus
from cobra_ppm_ros.msg import (
    Block,
    NextBestActionAction,
    NextBestActionGoal,
    Noise,
    PositionPrior,
    Tower,
)
from cobra_ppm_ros.srv import (
    Counterfactual,
    CounterfactualRequest,
    Stability,
    StabilityRequest,
)
from geometry_msgs.msg import Point, Pose, Quaternion, TransformStamped, Vector3
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

STATES = {
    getattr(GoalStatus, name): name
    for name in ("PENDING", "ACTIVE", "PREEMPTED", "SUCCEEDED", "ABORTED", "REJECTED", "LOST")
}


def plain(message: Any) -> Any:
    """A genpy message (or a value inside one) as JSON-ready data."""
    if isinstance(message, genpy.TVal):
        return message.to_sec()
    if hasattr(message, "__slots__") and hasattr(message, "_slot_types"):
        return {name: plain(getattr(message, name)) for name in message.__slots__}
    if isinstance(message, list | tuple):
        return [plain(v) for v in message]
    if isinstance(message, bytes):
        return list(message)
    return message


def block(spec: dict[str, Any]) -> Block:
    orientation = spec.get("orientation", [0.0, 0.0, 0.0, 0.0])
    return Block(
        id=spec.get("id", ""),
        pose=Pose(position=Point(*spec["position"]), orientation=Quaternion(*orientation)),
        size=Vector3(*spec.get("size", [0.0, 0.0, 0.0])),
        mass=spec.get("mass", 0.0),
        friction=spec.get("friction", 0.0),
    )


def tower(spec: dict[str, Any]) -> Tower:
    stamp = rospy.Time.from_sec(spec["stamp"]) if "stamp" in spec else rospy.Time(0)
    return Tower(
        header=Header(frame_id=spec.get("frame_id", ""), stamp=stamp),
        blocks=[block(b) for b in spec["blocks"]],
    )


def position_prior(spec: dict[str, Any]) -> PositionPrior:
    (mx, my), (sx, sy) = spec["mean"], spec["sigma"]
    return PositionPrior(block=spec["block"], mean=Point(mx, my, 0.0), sigma=Vector3(sx, sy, 0.0))


def fields(spec: dict[str, Any]) -> dict[str, Any]:
    out = dict(spec)
    out["tower"] = tower(spec["tower"]) if "tower" in spec else Tower()
    if "observations" in spec:
        out["observations"] = [tower(look) for look in spec["observations"]]
    if "prior" in spec:
        out["prior"] = [position_prior(p) for p in spec["prior"]]
    if "noise" in spec:
        out["noise"] = Noise(**spec["noise"])
    if "block" in spec:
        out["block"] = block({"position": [0.0, 0.0, 0.0], **spec["block"]})
    return out


class Session:
    def __init__(self, bridge: str) -> None:
        self.bridge = bridge.rstrip("/")
        self.static = tf2_ros.StaticTransformBroadcaster()
        self.transforms: list[TransformStamped] = []
        self._action: actionlib.SimpleActionClient | None = None

    @property
    def action(self) -> actionlib.SimpleActionClient:
        if self._action is None:
            self._action = actionlib.SimpleActionClient(
                self.bridge + "/next_best_action", NextBestActionAction
            )
            if not self._action.wait_for_server(rospy.Duration(20.0)):
                raise RuntimeError("the bridge's action server did not come up")
        return self._action

    def static_tf(self, step: dict[str, Any]) -> dict[str, Any]:
        transform = TransformStamped()
        transform.header = Header(frame_id=step["parent"], stamp=rospy.Time.now())
        transform.child_frame_id = step["child"]
        transform.transform.translation = Vector3(*step["translation"])
        transform.transform.rotation = Quaternion(*step["rotation"])
        self.transforms.append(transform)
        self.static.sendTransform(self.transforms)
        return {"ok": True}

    def stability(self, step: dict[str, Any]) -> dict[str, Any]:
        name = self.bridge + "/stability"
        rospy.wait_for_service(name, timeout=20.0)
        proxy = rospy.ServiceProxy(name, Stability)
        started = time.monotonic()
        try:
            response = proxy(StabilityRequest(**fields(step["request"])))
        except rospy.ServiceException as exc:
            return {"error": str(exc), "seconds": time.monotonic() - started}
        return {"response": plain(response), "seconds": time.monotonic() - started}

    def counterfactual(self, step: dict[str, Any]) -> dict[str, Any]:
        name = self.bridge + "/counterfactual"
        rospy.wait_for_service(name, timeout=20.0)
        proxy = rospy.ServiceProxy(name, Counterfactual)
        request = fields(step["request"])
        request["action"] = Point(*request["action"])
        started = time.monotonic()
        try:
            response = proxy(CounterfactualRequest(**request))
        except rospy.ServiceException as exc:
            return {"error": str(exc), "seconds": time.monotonic() - started}
        return {"response": plain(response), "seconds": time.monotonic() - started}

    def _send(self, step: dict[str, Any], feedback: list[dict[str, Any]]) -> float:
        self.action.send_goal(
            NextBestActionGoal(**fields(step["goal"])),
            feedback_cb=lambda f: feedback.append({"t": time.monotonic(), **plain(f)}),
        )
        return time.monotonic()

    def _outcome(self, started: float, feedback: list[dict[str, Any]]) -> dict[str, Any]:
        state = self.action.get_state()
        result = self.action.get_result()
        return {
            "state": STATES.get(state, str(state)),
            "text": self.action.get_goal_status_text(),
            "result": None if result is None else plain(result),
            "feedback": [{**f, "t": f["t"] - started} for f in feedback],
            "seconds": time.monotonic() - started,
        }

    def action_step(self, step: dict[str, Any]) -> dict[str, Any]:
        feedback: list[dict[str, Any]] = []
        self.action  # noqa: B018 (connect before the clock starts)
        started = self._send(step, feedback)
        if not self.action.wait_for_result(rospy.Duration(step.get("timeout", 60.0))):
            return {"state": "TIMEOUT", "seconds": time.monotonic() - started}
        return self._outcome(started, feedback)

    def cancel(self, step: dict[str, Any]) -> dict[str, Any]:
        feedback: list[dict[str, Any]] = []
        self.action  # noqa: B018
        started = self._send(step, feedback)
        deadline = started + 20.0
        while not any(f["stage"] == "querying" for f in feedback):
            if time.monotonic() > deadline:
                return {"state": "NO_FEEDBACK", "seconds": time.monotonic() - started}
            time.sleep(0.02)
        time.sleep(step.get("after", 0.5))
        cancelled = time.monotonic()
        self.action.cancel_goal()
        if not self.action.wait_for_result(rospy.Duration(step.get("timeout", 20.0))):
            return {"state": "TIMEOUT", "seconds": time.monotonic() - started}
        outcome = self._outcome(started, feedback)
        outcome["cancel_to_end"] = time.monotonic() - cancelled
        outcome["cancelled_at"] = cancelled - started
        return outcome

    def markers(self, step: dict[str, Any]) -> dict[str, Any]:
        topic = f"{self.bridge}/{step.get('topic', 'markers')}"
        message = rospy.wait_for_message(topic, MarkerArray, timeout=step.get("timeout", 10.0))
        return {"markers": plain(message)["markers"]}

    def run(self, step: dict[str, Any]) -> dict[str, Any]:
        handler = {
            "static_tf": self.static_tf,
            "stability": self.stability,
            "counterfactual": self.counterfactual,
            "action": self.action_step,
            "cancel": self.cancel,
            "markers": self.markers,
        }[step["op"]]
        return handler(step)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--bridge", default="/bridge")
    args = parser.parse_args(rospy.myargv()[1:])
    steps = json.load(sys.stdin)
    rospy.init_node("cobra_test_client", anonymous=True, disable_signals=True)
    session = Session(args.bridge)
    outcomes = [session.run(step) for step in steps]
    json.dump(outcomes, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
