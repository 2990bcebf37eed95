# Published by the controller manager at every change of the active controller.
std_msgs/Header header   # stamp: when the switch took effect
string previous          # controller in charge before ("" at start)
string active            # controller in charge from now on
string reason            # "parameter", "fallback" or "startup"
float64 force_jump       # largest change of one actuator force at the switch [N] (NaN until known)
