# One posterior sample of a stability query (return_samples): the true scene it drew.
geometry_msgs/Point[] positions # block centres in the request's order and frame
float64 weight                  # its normalised importance weight
bool stable                     # IsStable of its simulated end state
