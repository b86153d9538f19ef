# One posterior sample of a stability query (return_samples): the true tower it drew.
geometry_msgs/Point[] positions # block centres, bottom first, in the request's frame
float64 weight                  # its normalised importance weight
bool stable                     # IsStable of its simulated end state
