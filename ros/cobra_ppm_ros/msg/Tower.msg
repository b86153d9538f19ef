# A perceived single-column stack, bottom block first.
# header.frame_id is the frame of every block pose (empty: the bridge's table frame);
# header.stamp picks the transform (zero: the latest one).
std_msgs/Header header
Block[] blocks
