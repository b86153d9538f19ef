# A perceived scene: its blocks in any order (a column, several towers, a block across
# two, loose blocks); the poses say what rests on what (SPEC §9).
# header.frame_id is the frame of every block pose (empty: the bridge's table frame);
# header.stamp picks the transform (zero: the latest one).
std_msgs/Header header
Block[] blocks
