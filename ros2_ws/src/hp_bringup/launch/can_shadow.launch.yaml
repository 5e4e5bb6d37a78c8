# The shadow twin on a truck's CAN bus: can_bridge reads the bus (python-can; socketcan can0 by
# default, interface:= and channel:= choose another) and decodes it with the project's strut-ECU
# DBC and map into the telemetry convention's topics; the strut monitor estimates the struts from
# them (strut_health, /diagnostics); the strut-health page shows them.
launch:
  - arg: {name: interface, default: socketcan, description: "python-can interface (socketcan, virtual, ...)"}
  - arg: {name: channel, default: can0, description: "python-can channel (can0, vcan0, ...)"}
  - arg: {name: page_port, default: "8080", description: "TCP port of the strut-health page (0: any free port)"}
  - arg: {name: page_data_port, default: "8081", description: "TCP port of the page's data (0: any free port)"}
  - arg: {name: address, default: 127.0.0.1, description: "address the page binds to (0.0.0.0: the network)"}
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
      param:
        - {name: http_port, value: $(var page_port)}
        - {name: ws_port, value: $(var page_data_port)}
        - {name: address, value: $(var address)}
