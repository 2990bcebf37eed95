# What a controller computed for one joint state, and its parts.
# Generalized forces are in the order s1 s2 s3 theta1 theta2 theta3 [N, N, N, N m, N m, N m].
# header.stamp is the stamp of the joint state the output answers.
std_msgs/Header header
string controller                  # law name: pd, smc, pd_fsmc or ctc
float64[6] error                   # e = q_ref - q [m, m, m, rad, rad, rad] (docs/model.md)
float64[6] error_rate              # e' = q_ref' - q' [m/s, ..., rad/s]
float64[6] sliding_surface         # S = e' + lambda e (zero for laws without one)
float64[6] tau                     # total generalized force
float64[6] tau_pd                  # PD part
float64[6] tau_model               # model-based part (equivalent / computed torque)
float64[6] tau_fuzzy               # fuzzy compensator part
float64[6] tau_sliding             # switching / super-twisting part
float64 compute_time               # time spent in the law [s]
uint64 refused_inputs              # inputs refused so far: malformed, non-finite or out-of-order joint states, non-finite references, states whose law output was not finite
