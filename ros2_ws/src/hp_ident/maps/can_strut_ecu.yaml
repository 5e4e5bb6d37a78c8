# The project's strut ECU over CAN (hp_strut_ecu.dbc): what hp-virtual-truck --can writes and the
# default map of a CAN log. Units and scaling come from the DBC (kPa, degC, mm, m/s^2, rad/s).
# Read with: hp-identify LOG.blf --dbc hp_strut_ecu.dbc [--map can_strut_ecu.yaml]
dbc: [hp_strut_ecu.dbc]
signals:
  - {signal: pressure, corner: fl, can: {message: HPS_StrutFL, signal: StrutPressFL}}
  - {signal: pressure, corner: fr, can: {message: HPS_StrutFR, signal: StrutPressFR}}
  - {signal: pressure, corner: rl, can: {message: HPS_StrutRL, signal: StrutPressRL}}
  - {signal: pressure, corner: rr, can: {message: HPS_StrutRR, signal: StrutPressRR}}
  - {signal: temperature, corner: fl, can: {message: HPS_StrutFL, signal: GasTempFL}}
  - {signal: temperature, corner: fr, can: {message: HPS_StrutFR, signal: GasTempFR}}
  - {signal: temperature, corner: rl, can: {message: HPS_StrutRL, signal: GasTempRL}}
  - {signal: temperature, corner: rr, can: {message: HPS_StrutRR, signal: GasTempRR}}
  - {signal: stroke, corner: fl, can: {message: HPS_Strokes, signal: StrokeFL}}
  - {signal: stroke, corner: fr, can: {message: HPS_Strokes, signal: StrokeFR}}
  - {signal: stroke, corner: rl, can: {message: HPS_Strokes, signal: StrokeRL}}
  - {signal: stroke, corner: rr, can: {message: HPS_Strokes, signal: StrokeRR}}
  - {signal: accel_z, can: {message: HPS_Imu, signal: AccelZ}}
  - {signal: roll_rate, can: {message: HPS_Imu, signal: RollRate}}
  - {signal: pitch_rate, can: {message: HPS_Imu, signal: PitchRate}}
