# Defaults of every parameter of the recorder node (contibot_bag), with what each means and
# allows. Written from the parameter specs in contibot_bag.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_bag recorder --ros-args --params-file recorder.yaml
/**/recorder:
  ros__parameters:
    # bag folder to create (must not exist or be empty) (start-up only)
    output: bag
    # topics to record; 'all' records every topic (start-up only)
    topics: [all]
    # with 'all': only topics under this namespace (and /clock) (start-up only)
    namespace: /
    # chunk compression (one of ['zstd', 'lz4', 'none']; start-up only)
    compression: zstd
    # chunk size [bytes] (>= 1024 and <= 67108864; start-up only)
    chunk_size: 262144
    # start a new file of the bag beyond this size (0: never) [bytes] (>= 0 and <=
    #   4611686018427387904; start-up only)
    max_bag_size: 0
    # start a new file after this much log time (0: never) [s] (>= 0.0 and <= 1000000000.0;
    #   start-up only)
    max_bag_duration: 0.0
    # bound on received bytes waiting to be written [bytes] (>= 1024 and <= 1099511627776;
    #   start-up only)
    max_queue_bytes: 268435456
    # subscription history depth: messages DDS holds for the recorder while it is not scheduled
    #   (the publishers' own depth bounds reliable re-delivery too) (>= 1 and <= 1000000; start-
    #   up only)
    depth: 10000
    # most messages taken from one subscription per callback (>= 1 and <= 100000; start-up only)
    take_batch: 1000
    # the receiving thread wakes at most this often and then takes what every subscription holds
    #   (one wake-up for many messages; a log time is up to this late); 0: each callback takes
    #   its own subscription's messages at once [s] (>= 0.0 and <= 0.1; start-up only)
    take_interval: 0.005
    # write on a thread of its own (false: on the receiving thread, the old recorder, kept as
    #   the bench's baseline) (start-up only)
    writer_thread: true
    # how often new topics are looked for [s] (>= 0.01 and <= 10.0; start-up only)
    discovery_period: 0.2
    # JSON or YAML mapping of strings written into metadata.yaml's custom_data (what the run was
    #   started with, as ros2 bag record --custom-data does) (start-up only)
    custom_data: ''
