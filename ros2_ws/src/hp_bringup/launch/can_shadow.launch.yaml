# The shadow twin on a truck's CAN bus: can_bridge reads the bus (python-can; socketcan can0 by
# default, interface:= and channel:= choose another) and decodes it with the project's strut-ECU
# DBC and map into the telemetry convention's topics; the strut monitor estimates the struts from
# them (strut_health, /diagnostics); the strut-health page shows them.
launch:
  - arg: {name: interface, default: socketcan, description: "python-can interface (socketcan, virtual, ...)"}
  - arg: {name: channel, default: can0, description: "python-can channel (can0, vcan0, ...)"}
  - node:
      pkg: hp_ros
      exec: can_bridge
      name: can_bridge
      param:
        - {name: interface, value: $(var interface)}
        - {name: channel, value: $(var channel)}
  - node:
      pkg: hp_ros
      exec: strut_monitor
      name: strut_monitor
      launch-prefix: nice -n 5
  - node:
      pkg: hp_live
      exec: strut_health_page
      name: strut_health_page
      launch-prefix: nice -n 5
