# What one block of a scene rests on, read by the service from the perceived poses
# (SPEC §9). One per block, in the request's order (the tower's, or the first look's).
uint32 block                    # the block's index in the request
string id                       # its id, when the request gave one
uint32[] rests_on               # the blocks beneath it; empty: it stands on the table
