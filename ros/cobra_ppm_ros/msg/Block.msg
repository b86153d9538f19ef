# One box of a scene (SI units: m, kg). A field left at zero takes the server's default.
string id                       # optional name, sent to the server as the block id
geometry_msgs/Pose pose         # centre and orientation, in the frame of the Tower's header
                                # (an all-zero quaternion means the identity)
geometry_msgs/Vector3 size      # full edge lengths; all zero: the default 0.075 m cube
float64 mass                    # kg; 0: default (0.1 kg)
float64 friction                # 0: default (0.6); ask for a tiny positive value to get ~0
