# Forces of the six actuators, two per module.
# header.stamp is the stamp of the joint state these forces were computed from, so that
# the plant can measure state-to-force latency and match them in lockstep mode.
std_msgs/Header header
float64[3] f1   # F11, F12, F13: actuator 1 of modules 1..3 [N]
float64[3] f2   # F21, F22, F23: actuator 2 of modules 1..3 [N]
