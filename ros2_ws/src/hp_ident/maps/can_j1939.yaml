# A J1939 stack: the strokes from ASC3 (PGN 65113, relative level per corner: height above the nominal
# level, so compression = -level: scale -1), the pressures, gas temperatures and IMU from the strut ECU's
# proprietary messages (a strut at 10-15 MPa does not fit ASC4's 0-6425.5 kPa bellow pressure).
# Read with: hp-identify LOG.blf --dbc hp_strut_ecu.dbc --dbc j1939_suspension.dbc --map can_j1939.yaml
dbc: [hp_strut_ecu.dbc, j1939_suspension.dbc]
signals:
  - {signal: pressure, corner: fl, can: {message: HPS_StrutFL, signal: StrutPressFL}}
  - {signal: pressure, corner: fr, can: {message: HPS_StrutFR, signal: StrutPressFR}}
  - {signal: pressure, corner: rl, can: {message: HPS_StrutRL, signal: StrutPressRL}}
  - {signal: pressure, corner: rr, can: {message: HPS_StrutRR, signal: StrutPressRR}}
  - {signal: temperature, corner: fl, can: {message: HPS_StrutFL, signal: GasTempFL}}
  - {signal: temperature, corner: fr, can: {message: HPS_StrutFR, signal: GasTempFR}}
  - {signal: temperature, corner: rl, can: {message: HPS_StrutRL, signal: GasTempRL}}
  - {signal: temperature, corner: rr, can: {message: HPS_StrutRR, signal: GasTempRR}}
  - {signal: stroke, corner: fl, can: {message: ASC3, signal: RelLevelFrontAxleLeft}, scale: -1}
  - {signal: stroke, corner: fr, can: {message: ASC3, signal: RelLevelFrontAxleRight}, scale: -1}
  - {signal: stroke, corner: rl, can: {message: ASC3, signal: RelLevelRearAxleLeft}, scale: -1}
  - {signal: stroke, corner: rr, can: {message: ASC3, signal: RelLevelRearAxleRight}, scale: -1}
  - {signal: accel_z, can: {message: HPS_Imu, signal: AccelZ}}
  - {signal: roll_rate, can: {message: HPS_Imu, signal: RollRate}}
  - {signal: pitch_rate, can: {message: HPS_Imu, signal: PitchRate}}
