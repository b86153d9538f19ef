# A candidate placement of the next block and its success probability Phi.
# position is the centre of the placed block resting on the target (z: on its top face),
# in the frame of the enclosing message's header (the request's frame).
geometry_msgs/Point position
float64 p_stable
uint32 samples                  # samples this candidate got (adaptive answers; else 0)
