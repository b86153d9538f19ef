# How many importance samples each route of the service's fast path decided:
# a screen that settled the sample at once, a simulation stopped early, or a full one.
uint32 screen
uint32 early_stop
uint32 full
