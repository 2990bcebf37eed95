# Health of the plant node, published at a low rate.
std_msgs/Header header
string mode                     # "realtime" or "lockstep"
bool running                    # false while stopped by a fault, until reset
string fault                    # why the integration stopped ("" when running)
float64 sim_time                # simulated time [s]
uint64 steps                    # publish periods simulated
float64 publish_rate_target     # [Hz]
float64 publish_rate_achieved   # over the last status period [Hz]
uint64 late_cycles              # realtime: periods whose work ended after their deadline, plus periods skipped when the loop fell over 10 periods behind
uint64 refused_commands         # NaN/Inf or malformed forces refused
uint64 clamped_commands         # forces beyond max_force clamped
uint64 command_timeouts         # times the command timeout zeroed the forces
uint64 lockstep_timeouts        # lockstep: periods advanced without matching forces
uint64 lockstep_resends         # lockstep: states sent again because no answer came in lockstep_resend
bool paused                     # held by ~/pause (or start_paused) until ~/resume
float64 latency_p50             # state-to-force latency, wall clock [s]
float64 latency_p99             # [s]
uint32 actuation_delay          # periods from a state to the period its answer acts in (lockstep: exactly; realtime: at least)
float64 command_age_p50         # age of the applied commands, from the state each answered to the period it acts in [periods] (NaN before any)
float64 command_age_p99         # [periods]
float64 command_age_max         # [periods]
