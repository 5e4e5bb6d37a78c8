description: >-
  The shadow twin on a truck's CAN bus: can_bridge reads the bus (python-can, socketcan can0;
  a copy of this file with other interface and channel values reads another) and decodes it with
  the project's strut-ECU DBC and map into the telemetry convention's topics; the strut monitor
  estimates the struts from them (strut_health, /diagnostics); the strut-health page shows them.
nodes:
  - name: can_bridge
    package: hp_ros
    executable: can_bridge
    parameters:
      - {interface: socketcan, channel: can0}
  - name: strut_monitor
    package: hp_ros
    executable: strut_monitor
    nice: 5
  - name: strut_health_page
    package: hp_live
    executable: strut_health_page
    nice: 5
