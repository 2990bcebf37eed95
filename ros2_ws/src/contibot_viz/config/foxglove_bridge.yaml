# Defaults of every parameter of the foxglove_bridge node (contibot_viz), with what each means and
# allows. Written from the parameter specs in contibot_viz.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_viz foxglove_bridge --ros-args --params-file foxglove_bridge.yaml
/**/foxglove_bridge:
  ros__parameters:
    # address the WebSocket and the panel listen on (not loopback: needs allow_remote) (start-up
    #   only)
    host: 127.0.0.1
    # Foxglove WebSocket port (0: any free port, in the log) (>= 0 and <= 65535; start-up only)
    port: 8765
    # allow a host other than loopback (no authentication!) (start-up only)
    allow_remote: false
    # serve the browser panel over HTTP (start-up only)
    panel: true
    # panel HTTP port (0: any free port, in the log) (>= 0 and <= 65535; start-up only)
    panel_port: 8080
    # arm scenes and frame transforms per second [Hz] (> 0.0 and <= 500.0; start-up only)
    scene_rate: 30.0
    # most messages per second forwarded per high-rate topic (joint states, forces, reference,
    #   controller states); 0: every one [Hz] (>= 0.0 and <= 10000.0; start-up only)
    topic_rate: 100.0
    # l of the drawn arm: the plant's l [m] (> 0.0 and <= 1.0; runtime)
    actuator_spacing: 0.1
    # longest wait for the ROS service a client's request calls [s] (>= 0.01 and <= 60.0;
    #   runtime)
    call_timeout: 2.0
