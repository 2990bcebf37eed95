# Published by the controller manager at every change of the active controller.
std_msgs/Header header   # stamp: the state stamp at which the new controller took over [s]
string previous          # controller in charge before ("" at start)
string active            # controller in charge from now on
string reason            # "parameter", "scheduled" (scheduled_controller/scheduled_time), "fallback" or "startup"
float64 blend_time       # the forces moved from the old output to the new one over this time [s]
float64 force_gap        # largest difference of one actuator force between the two outputs at the switch: what a hard switch would apply [N] (NaN at startup)
float64 force_jump       # largest change of one relayed actuator force between consecutive commands during the switch [N] (NaN at startup)
# A fallback only (NaN for any other reason): what the manager saw when it fell back.
float64 waited_wall      # wall time the oldest unanswered state had waited [s]
float64 waited_plant     # plant time from that state to the newest one the manager had [s]
float64 crossing         # the plant's clock passed fallback_timeout first: plant time between the states either side of the deadline, > 1 period when the manager missed states (ran late) [s]; NaN when the wall clock's timeout came first
