# Defaults of every parameter of the player node (contibot_bag), with what each means and
# allows. Written from the parameter specs in contibot_bag.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_bag player --ros-args --params-file player.yaml
/**/player:
  ros__parameters:
    # bag folder (or .mcap file) to play (start-up only)
    bag: ''
    # playback speed factor (> 0.01 and <= 100.0; start-up only)
    rate: 1.0
    # start again at the end (start-up only)
    loop: false
    # topics to play; 'all' plays every topic (start-up only)
    topics: [all]
    # skip this much bag time at the start [s] (>= 0.0 and <= 1000000000.0; start-up only)
    start_offset: 0.0
    # topic renames 'from:=to', comma separated (e.g. '/joint_states:=/replay/joint_states')
    #   (start-up only)
    remap: ''
    # publish /clock from the bag time at this rate (0: off) [Hz] (>= 0.0 and <= 1000.0; start-
    #   up only)
    clock_rate: 0.0
    # wait for ~/resume before the first message (start-up only)
    start_paused: false
    # after each publish, wait until every reliable subscriber acknowledged it, at most this
    #   long; on expiry warn and go on (0: off) [s] (>= 0.0 and <= 3600.0; start-up only)
    wait_for_all_acked: 0.0
    # hold the first message until every played topic has this many subscribers (0: off) (>= 0
    #   and <= 1000; start-up only)
    wait_for_subscribers: 0
