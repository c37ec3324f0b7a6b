<?xml version="1.0"?>
<!--
  sar_uav inner loops (cosim autopilot "control" stage, run by JSBSim at the physics rate in C++).

  Python guidance (cosim/autopilot, 10-25 Hz) writes the attitude setpoints ap/roll-cmd-rad and
  ap/pitch-cmd-rad and sets ap/enabled = 1; these loops then drive the surfaces every physics step, as
  PX4 runs its attitude and rate controllers faster than its position controller.

    phi_s    = phi_c slewed at 1 rad/s (actuator rate limit)
    aileron  = Kphi (phi_s - phi) + Ki_phi int(phi_s - phi) - Kp p - Kr_ff r
               (Kphi 3.0, Ki_phi 1.0 integrating only while |phi_s - phi| < 0.12 rad, Kp 0.15, Kr_ff 0.35)
    elevator = -(Ktheta (theta_c - theta) + Ki_theta int(theta_c - theta) - Kq q)     (+ = nose down)
    rudder   = Kny Ny + Ki_ny int(Ny)      turn coordination on the lateral load factor, which flies the
                                            turn radius V^2/(g tan phi) (sideslip-zero coordination flies
                                            3-4 % wider: the rudder's own side force; reference-jsbsim.md)
                                            plus a yaw damper Kr (r - g sin(phi) cos(theta) / V)

  Each output goes through a switch: while ap/enabled = 0 the switch writes the command property back to
  itself, so trim and hand-written commands (tests/test_aircraft.py) are untouched. The integrators are
  held while ap/enabled = 0 (the pid "trigger").  Trim's fcs/pitch-trim-cmd-norm stays as elevator
  feed-forward; the aileron and rudder trim values are rarely non-zero and are dropped.
  Gains: roll rate at full aileron is about 1.9 rad/s at 18 m/s (aircraft/README.md). The airframe
  over-banks in a steady turn (Clr 0.14: at 40 deg it needs about -0.14 aileron to hold the bank); with
  the former Kphi 1.2 and a slow, unconditioned integrator that left a 7 deg steady error, and the
  integrator wound the wrong way through a reversal, so jagged cell-path legs reached 49-54 deg at a
  40 deg command. The yaw-rate feed-forward carries that moment, the slew and the conditioned integrator
  stop the wind-up: a +-40 deg reversal now peaks at 40.6 deg, the demo's jagged path at 42.7
  (tests/test_flight.py, jagged zig-zag).
-->
<system name="sar_uav_autopilot">
  <property value="0">ap/enabled</property>
  <property value="0">ap/roll-cmd-rad</property>
  <property value="0">ap/pitch-cmd-rad</property>
  <property value="1">ap/hold</property>

  <channel name="AP roll">
    <!-- the bank command is slewed at ROLL_SLEW so a reversal does not leave a large error for the
         integrator to wind up on -->
    <actuator name="ap/roll-cmd-slewed">
      <input>ap/roll-cmd-rad</input>
      <rate_limit> 1.0 </rate_limit>
    </actuator>
    <summer name="ap/roll-error-rad">
      <input>ap/roll-cmd-slewed</input>
      <input>-attitude/phi-rad</input>
    </summer>
    <!-- integrate only near the setpoint (and never while held): it is there for the steady
         over-banking moment of a turn, not for the roll-in -->
    <fcs_function name="ap/roll-integ-hold">
      <function>
        <max>
          <property>ap/hold</property>
          <gt>
            <abs><property>ap/roll-error-rad</property></abs>
            <value>0.12</value>
          </gt>
        </max>
      </function>
    </fcs_function>
    <pid name="ap/roll-pid">
      <input>ap/roll-error-rad</input>
      <kp> 3.0 </kp>
      <ki> 1.0 </ki>
      <kd> 0.0 </kd>
      <trigger>ap/roll-integ-hold</trigger>
      <clipto><min>-1</min><max>1</max></clipto>
    </pid>
    <pure_gain name="ap/roll-damp">
      <input>velocities/p-rad_sec</input>
      <gain> -0.15 </gain>
    </pure_gain>
    <!-- a steady turn's yaw rate rolls the aircraft further in (Cl_r: the outer wing is faster), about
         0.14 aileron at 40 deg of bank; fed forward so the proportional loop needs no steady error -->
    <pure_gain name="ap/roll-yaw-ff">
      <input>velocities/r-rad_sec</input>
      <gain> -0.35 </gain>
    </pure_gain>
    <summer name="ap/aileron-cmd">
      <input>ap/roll-pid</input>
      <input>ap/roll-damp</input>
      <input>ap/roll-yaw-ff</input>
      <clipto><min>-1</min><max>1</max></clipto>
    </summer>
    <switch name="ap/aileron-out">
      <default value="fcs/aileron-cmd-norm"/>
      <test value="ap/aileron-cmd">
        ap/enabled GT 0.5
      </test>
      <output>fcs/aileron-cmd-norm</output>
    </switch>
  </channel>

  <channel name="AP pitch">
    <summer name="ap/pitch-error-rad">
      <input>ap/pitch-cmd-rad</input>
      <input>-attitude/theta-rad</input>
    </summer>
    <pid name="ap/pitch-pid">
      <input>ap/pitch-error-rad</input>
      <kp> 1.6 </kp>
      <ki> 0.6 </ki>
      <kd> 0.0 </kd>
      <trigger>ap/hold</trigger>
      <clipto><min>-1</min><max>1</max></clipto>
    </pid>
    <pure_gain name="ap/pitch-damp">
      <input>velocities/q-rad_sec</input>
      <gain> -0.25 </gain>
    </pure_gain>
    <summer name="ap/elevator-sum">
      <input>ap/pitch-pid</input>
      <input>ap/pitch-damp</input>
    </summer>
    <pure_gain name="ap/elevator-cmd">
      <input>ap/elevator-sum</input>
      <gain> -1.0 </gain>
      <clipto><min>-1</min><max>1</max></clipto>
    </pure_gain>
    <switch name="ap/elevator-out">
      <default value="fcs/elevator-cmd-norm"/>
      <test value="ap/elevator-cmd">
        ap/enabled GT 0.5
      </test>
      <output>fcs/elevator-cmd-norm</output>
    </switch>
  </channel>

  <channel name="AP yaw">
    <pid name="ap/ny-pid">
      <input>accelerations/Ny</input>
      <kp> 1.0 </kp>
      <ki> 4.0 </ki>
      <kd> 0.0 </kd>
      <trigger>ap/hold</trigger>
      <clipto><min>-1</min><max>1</max></clipto>
    </pid>
    <fcs_function name="ap/yaw-rate-error">
      <function>
        <difference>
          <property>velocities/r-rad_sec</property>
          <quotient>
            <product>
              <value>32.174</value>
              <sin><property>attitude/phi-rad</property></sin>
              <cos><property>attitude/theta-rad</property></cos>
            </product>
            <max>
              <value>20.0</value>
              <property>velocities/vt-fps</property>
            </max>
          </quotient>
        </difference>
      </function>
    </fcs_function>
    <pure_gain name="ap/yaw-damp">
      <input>ap/yaw-rate-error</input>
      <gain> 0.3 </gain>
    </pure_gain>
    <summer name="ap/rudder-cmd">
      <input>ap/ny-pid</input>
      <input>ap/yaw-damp</input>
      <clipto><min>-1</min><max>1</max></clipto>
    </summer>
    <switch name="ap/rudder-out">
      <default value="fcs/rudder-cmd-norm"/>
      <test value="ap/rudder-cmd">
        ap/enabled GT 0.5
      </test>
      <output>fcs/rudder-cmd-norm</output>
    </switch>
  </channel>
</system>
