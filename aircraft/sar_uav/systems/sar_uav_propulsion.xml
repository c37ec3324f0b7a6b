<?xml version="1.0"?>
<!--
  sar_uav propulsion: throttle -> thrust (direct thruster) -> shaft and electrical power.

  Thrust law (Beard & McLain, Small Unmanned Aircraft, 2012, eq. 4.18 and App. E, Aerosonde propeller):
      T = 1/2 rho S_prop C_prop ((k_motor delta_t)^2 - V^2),   clamped at T >= 0 (folding propeller)
  with the Aerosonde constants scaled to this airframe: S_prop = 0.159 m^2 (0.45 m = 18 in disc),
  k_motor 80 -> 30 m/s, C_prop 1.0 -> 0.42, chosen for a sea-level static thrust of 36.8 N (T/W 0.37 at
  10 kg) and about 2.5 m/s best climb at 18 m/s (TECS reference: 2-3 m/s for this class).
  V is the axial airspeed u (body x). Normalised by T_ref = 1/2 rho0 S_prop C_prop k_motor^2 = 8.276 lbf:
      thrust-norm = (rho / rho0) * max(0, delta_t^2 - (u / k_motor)^2)
  which is written into fcs/throttle-pos-norm, the input of the direct thruster (engine/sar_uav_motor.xml).

  Shaft power from actuator-disc (momentum) theory with a profile-loss factor (McCormick, Aerodynamics,
  Aeronautics and Flight Mechanics, ch. 6):
      v_i = -V/2 + sqrt(V^2/4 + T / (2 rho A)),    P_shaft = T (V + v_i) / eta_profile,   eta_profile = 0.80
  giving a propeller efficiency T V / P_shaft of about 0.75 at cruise and finite power in static thrust.
  Electrical power (what the battery delivers):
      P_elec = P_shaft / eta_drive + P_avionics,   eta_drive = 0.70 (motor + ESC + wiring at part load;
      the propeller's losses are already in P_shaft), P_avionics = 25 W (autopilot, camera and gimbal,
      datalink, servos). Both are properties and may be changed before run_ic.

  Python reads systems/propulsion/shaft-power-w and systems/propulsion/electrical-power-w (watts) and
  integrates battery energy itself: JSBSim models no battery.
  Everything is computed from this step's throttle and airspeed, before the propulsion model runs, so the
  thrust used here matches propulsion/engine[0]/thrust-lbs of the same step (to 1e-4).
-->
<system name="sar_uav_propulsion">
  <property value="0.70">systems/propulsion/drive-efficiency</property>
  <property value="25.0">systems/propulsion/avionics-w</property>

  <channel name="Throttle">
    <pure_gain name="systems/propulsion/throttle-norm">
      <input>fcs/throttle-cmd-norm</input>
      <gain>1.0</gain>
      <clipto>
        <min>0.0</min>
        <max>1.0</max>
      </clipto>
    </pure_gain>

    <fcs_function name="systems/propulsion/thrust-norm">
      <function>
        <product>
          <quotient>
            <property>atmosphere/rho-slugs_ft3</property>
            <value>0.0023769</value>
          </quotient>
          <max>
            <value>0.0</value>
            <difference>
              <pow>
                <property>systems/propulsion/throttle-norm</property>
                <value>2.0</value>
              </pow>
              <pow>
                <quotient>
                  <property>velocities/u-aero-fps</property>
                  <value>98.425</value> <!-- k_motor = 30 m/s -->
                </quotient>
                <value>2.0</value>
              </pow>
            </difference>
          </max>
        </product>
      </function>
      <output>fcs/throttle-pos-norm</output>
    </fcs_function>
  </channel>

  <channel name="Power">
    <fcs_function name="systems/propulsion/thrust-lbs">
      <function>
        <product>
          <property>systems/propulsion/thrust-norm</property>
          <value>8.276</value> <!-- T_ref, lbf; must match engine/sar_uav_motor.xml -->
        </product>
      </function>
    </fcs_function>

    <fcs_function name="systems/propulsion/inflow-fps">
      <function>
        <max>
          <value>0.0</value>
          <property>velocities/u-aero-fps</property>
        </max>
      </function>
    </fcs_function>

    <!-- induced velocity at the disc, ft/s; disc area A = 0.159 m^2 = 1.7115 ft^2 -->
    <fcs_function name="systems/propulsion/induced-velocity-fps">
      <function>
        <difference>
          <sqrt>
            <sum>
              <product>
                <value>0.25</value>
                <property>systems/propulsion/inflow-fps</property>
                <property>systems/propulsion/inflow-fps</property>
              </product>
              <quotient>
                <property>systems/propulsion/thrust-lbs</property>
                <product>
                  <value>3.4230</value> <!-- 2 A -->
                  <max>
                    <value>1.0e-5</value>
                    <property>atmosphere/rho-slugs_ft3</property>
                  </max>
                </product>
              </quotient>
            </sum>
          </sqrt>
          <product>
            <value>0.5</value>
            <property>systems/propulsion/inflow-fps</property>
          </product>
        </difference>
      </function>
    </fcs_function>

    <!-- 1 ft*lbf/s = 1.355818 W; eta_profile = 0.80 -->
    <fcs_function name="systems/propulsion/shaft-power-w">
      <function>
        <product>
          <value>1.694773</value> <!-- 1.355818 / 0.80 -->
          <property>systems/propulsion/thrust-lbs</property>
          <sum>
            <property>systems/propulsion/inflow-fps</property>
            <property>systems/propulsion/induced-velocity-fps</property>
          </sum>
        </product>
      </function>
    </fcs_function>

    <fcs_function name="systems/propulsion/electrical-power-w">
      <function>
        <sum>
          <quotient>
            <property>systems/propulsion/shaft-power-w</property>
            <property>systems/propulsion/drive-efficiency</property>
          </quotient>
          <property>systems/propulsion/avionics-w</property>
        </sum>
      </function>
    </fcs_function>
  </channel>
</system>
