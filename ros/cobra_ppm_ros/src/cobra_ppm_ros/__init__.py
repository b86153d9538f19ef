"""ROS 1 bridge to the COBRA-PPM service (messages are generated into the same package).

The modules here split the bridge into parts that import no ROS (``frames``: rigid
transforms; ``wire``: ROS-shaped values to REST bodies and answers back to the request's
frame; ``markers``: the RViz picture of a decision; ``calls``: cancellable client calls
on an asyncio loop) and the one that does (``node``: rospy, actionlib, tf2).
"""

# catkin's devel space (or ros/build_messages.py) provides cobra_ppm_ros.msg and .srv
# from another folder: let both folders make up the package.
__path__ = __import__("pkgutil").extend_path(__path__, __name__)
