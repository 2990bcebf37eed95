# Desired trajectory sample for the six generalized coordinates,
# in the order s1 s2 s3 theta1 theta2 theta3.
# header.stamp is the time this sample is for.
std_msgs/Header header
float64[6] position       # [m, m, m, rad, rad, rad]
float64[6] velocity       # [m/s, m/s, m/s, rad/s, rad/s, rad/s]
float64[6] acceleration   # [m/s^2, m/s^2, m/s^2, rad/s^2, rad/s^2, rad/s^2]
