#!/usr/bin/env python3
"""Generate the Python modules of cobra_ppm_ros's messages without a catkin workspace.

``catkin_make`` in a workspace is the usual way (docs/ros.md), but it configures CMake
and generates C++ and Lisp too, which takes the better part of a minute. This runs the
same generators catkin runs for Python (actionlib's ``genaction.py``, then genpy) in a
second or two, so tests and scripts can build the messages into a temporary folder::

    /usr/bin/python3 ros/build_messages.py /tmp/cobra_msgs
    PYTHONPATH=/tmp/cobra_msgs:ros/cobra_ppm_ros/src /usr/bin/python3 -c \
        "from cobra_ppm_ros.msg import Tower; from cobra_ppm_ros.srv import Stability"

It needs the ROS Python packages (genmsg, genpy, rospkg) and the message definitions of
std_msgs, geometry_msgs and actionlib_msgs, found with rospkg.
"""

import argparse
import os
import subprocess
import sys
import tempfile

PACKAGE = "cobra_ppm_ros"
PACKAGE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), PACKAGE)
DEPENDENCIES = ("std_msgs", "geometry_msgs", "actionlib_msgs")
# Both this folder and the package's src/ provide the Python package cobra_ppm_ros
# (messages here, the bridge there), as catkin's devel space does.
INIT_PY = "__path__ = __import__('pkgutil').extend_path(__path__, __name__)\n"


def _files(folder, suffix):
    if not os.path.isdir(folder):
        return []
    return sorted(os.path.join(folder, n) for n in os.listdir(folder) if n.endswith(suffix))


def _genaction_script():
    """actionlib_msgs's generator: <prefix>/lib/actionlib_msgs/genaction.py (/usr, /opt/ros/...)."""
    import rospkg

    share = rospkg.RosPack().get_path("actionlib_msgs")  # <prefix>/share/actionlib_msgs
    script = os.path.join(
        os.path.dirname(os.path.dirname(share)), "lib", "actionlib_msgs", "genaction.py"
    )
    if not os.path.exists(script):
        raise FileNotFoundError("actionlib_msgs's genaction.py is not at " + script)
    return script


def build(outdir, package_dir=PACKAGE_DIR):
    """Write ``outdir/cobra_ppm_ros/{msg,srv}``; return the list of message types generated."""
    import genpy.generate_initpy
    import genpy.generator
    import rospkg

    action_dir = tempfile.mkdtemp(prefix="cobra_action_msgs_")
    for action in _files(os.path.join(package_dir, "action"), ".action"):
        subprocess.run(
            [sys.executable, _genaction_script(), action, "-o", action_dir],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    msg_dir = os.path.join(package_dir, "msg")
    ros_packages = rospkg.RosPack()
    search_path = {PACKAGE: [msg_dir, action_dir]}
    for dependency in DEPENDENCIES:
        search_path[dependency] = [os.path.join(ros_packages.get_path(dependency), "msg")]

    root = os.path.join(outdir, PACKAGE)
    messages = _files(msg_dir, ".msg") + _files(action_dir, ".msg")
    services = _files(os.path.join(package_dir, "srv"), ".srv")
    for generator, files, sub in (
        (genpy.generator.MsgGenerator(), messages, "msg"),
        (genpy.generator.SrvGenerator(), services, "srv"),
    ):
        target = os.path.join(root, sub)
        os.makedirs(target, exist_ok=True)
        if generator.generate_messages(PACKAGE, files, target, search_path):
            raise RuntimeError(f"genpy failed on {sub} files of {package_dir}")
        genpy.generate_initpy.write_modules(target)
    with open(os.path.join(root, "__init__.py"), "w") as init:
        init.write(INIT_PY)
    return [os.path.basename(f).rsplit(".", 1)[0] for f in messages + services]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("outdir", help="folder to put on PYTHONPATH afterwards")
    args = parser.parse_args()
    names = build(args.outdir)
    print(f"generated {len(names)} types into {os.path.join(args.outdir, PACKAGE)}")


if __name__ == "__main__":
    main()
