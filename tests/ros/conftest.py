"""The ROS bridge's tests: pure parts in the venv, the node against a real ROS master.

The bridge's modules that import no ROS (frames, wire, markers, calls) are tested here
directly, from ``ros/cobra_ppm_ros/src``; the node is tested through a real roscore,
roslaunch and a rospy client (``harness.py``).
"""

from __future__ import annotations

import sys

from tests.ros.harness import PACKAGE_DIR

sys.path.insert(0, str(PACKAGE_DIR / "src"))
