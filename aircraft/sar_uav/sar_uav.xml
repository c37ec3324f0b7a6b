<?xml version="1.0"?>
<!--
  sar_uav: small electric fixed-wing search-and-rescue UAV (3 m span, 10 kg in the 2 h variant) for cosim.

  Written for cosim from published small-UAV data (no file copied); every number and its source is listed
  in aircraft/README.md. Short version:
    geometry   span 3.0 m, area 0.90 m^2 (AR 10), chord 0.30 m: the reference SAR airframe class
               (ElevonX SkyEye-like), between Rascal 110 (2.8 m, 0.98 m^2) and Aerosonde (2.9 m, 0.55 m^2).
    lift       CL0 0.25 (Aerosonde 0.28), CLalpha 5.0 /rad (Rascal 110; Helmbold for AR 10 gives 5.15),
               CLmax 1.25 at 14 deg, falling past 14-15 deg.
    drag       CD = CD0 + k CL^2, CD0 0.036 (Rascal 0.028 + camera turret, antennas, skid), e 0.78, k 0.0408.
    pitch      Cm0 0.02, Cmalpha -0.5 /rad (Rascal; 10 % static margin), Cmq -10.5 and CLq 3.1, Cmde -0.85,
               CLde 0.27: tail-volume estimates (V_H 0.49), checked against Rascal Cmq -12.
    lateral    CYbeta -0.36, CYdr 0.15, Clbeta -0.13 (Aerosonde), Clp -0.45 (Rascal -0.40 scaled to AR 10), Clr 0.14,
               Clda 0.20, Cldr 0.01, Cnbeta 0.10 (Rascal 0.12, smaller fin volume), Cnr -0.12, Cnp -0.06,
               Cnda -0.012, Cndr -0.055.
  Sign conventions (JSBSim's): positive elevator is trailing edge down (nose down); positive aileron rolls
  right; positive rudder is trailing edge left (nose left, as the c172p). fcs/pitch-trim-cmd-norm,
  roll-trim and yaw-trim are added to the commands, so simulation/do_simple_trim can trim.

  Structural frame: x aft from the nose, y right, z up, metres. CG and aero reference point at x = 0.55 m,
  so the moment coefficients are about the CG. The battery is pointmass 0 at the CG: set
  inertia/pointmass-weight-lbs[0] from Python (cosim.flight.aircraft) to pick the 1 h / 2 h / 5 h variant;
  the default here is the 2 h battery.

  Loading: FGFDMExec(root) with root the folder that holds aircraft/ (a checkout, or cosim/_data in a
  wheel), then set_engine_path("aircraft/sar_uav/engine") before load_model("sar_uav"). The systems file
  is found relative to this folder. cosim.flight.aircraft.new_fdm() does all of it.
-->
<fdm_config name="sar_uav" version="2.0" release="ALPHA">

  <fileheader>
    <author>cosim</author>
    <filecreationdate>2025-01-01</filecreationdate>
    <version>1.0</version>
    <description>Small electric fixed-wing SAR UAV, 3 m span, 1/2/5 h battery variants</description>
    <note>Aerodynamic data derived from published small-UAV models: ArduPilot SITL Rascal 110,
      Skywalker X8 (Gryte et al., ICUAS 2018), Aerosonde (Beard and McLain, Small Unmanned Aircraft,
      2012, App. E); see aircraft/README.md. Not validated against flight test.</note>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.90 </wingarea>
    <wingspan unit="M"> 3.00 </wingspan>
    <chord unit="M"> 0.30 </chord>
    <htailarea unit="M2"> 0.14 </htailarea>
    <htailarm unit="M"> 0.95 </htailarm>
    <vtailarea unit="M2"> 0.11 </vtailarea>
    <vtailarm unit="M"> 1.00 </vtailarm>
    <location name="AERORP" unit="M">
      <x> 0.55 </x>
      <y> 0.00 </y>
      <z> 0.00 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.10 </x>
      <y> 0.00 </y>
      <z> -0.08 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.55 </x>
      <y> 0.00 </y>
      <z> 0.00 </z>
    </location>
  </metrics>

  <mass_balance>
    <!-- Aerosonde (Beard and McLain App. E: 13.5 kg, Jx 0.8244, Jy 1.135, Jz 1.759 kg m^2, span 2.9 m)
         scaled to the 5.8 kg empty airframe and 3.0 m span: J * (5.8/13.5) * (3.0/2.9)^2 = J * 0.4598.
         Jxz (7 % of Jz for the Aerosonde) is neglected. The battery sits at the CG, so it adds mass
         but no inertia about the CG. -->
    <ixx unit="KG*M2"> 0.379 </ixx>
    <iyy unit="KG*M2"> 0.522 </iyy>
    <izz unit="KG*M2"> 0.809 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 5.8 </emptywt>
    <location name="CG" unit="M">
      <x> 0.55 </x>
      <y> 0.00 </y>
      <z> 0.00 </z>
    </location>
    <pointmass name="battery">
      <!-- default: the 2 h variant (cosim.flight.aircraft.BATTERIES) -->
      <weight unit="KG"> 4.56 </weight>
      <location unit="M">
        <x> 0.55 </x>
        <y> 0.00 </y>
        <z> 0.00 </z>
      </location>
    </pointmass>
  </mass_balance>

  <ground_reactions>
    <!-- Structure contacts only: there is no landing gear, they detect impact (contact/unit[i]/WOW).
         The sea is JSBSim's hard plane at 0 ft; the run goes on after impact, Python must stop it.
         Order = index i: 0 nose, 1 belly, 2 tail, 3 left tip, 4 right tip, 5 fin top. -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M">
        <x> 0.00 </x>
        <y> 0.00 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="BELLY">
      <location unit="M">
        <x> 0.55 </x>
        <y> 0.00 </y>
        <z> -0.12 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M">
        <x> 1.55 </x>
        <y> 0.00 </y>
        <z> -0.10 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M">
        <x> 0.60 </x>
        <y> -1.50 </y>
        <z> 0.05 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M">
        <x> 0.60 </x>
        <y> 1.50 </y>
        <z> 0.05 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="FIN_TOP">
      <location unit="M">
        <x> 1.55 </x>
        <y> 0.00 </y>
        <z> 0.30 </z>
      </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- Pusher on the centreline behind the wing, thrust line through the CG (no thrust pitching moment).
         Thrust law and power: systems/sar_uav_propulsion.xml. -->
    <engine file="sar_uav_motor">
      <thruster file="sar_uav_direct">
        <location unit="M">
          <x> 1.00 </x>
          <y> 0.00 </y>
          <z> 0.00 </z>
        </location>
        <orient unit="DEG">
          <roll> 0.0 </roll>
          <pitch> 0.0 </pitch>
          <yaw> 0.0 </yaw>
        </orient>
      </thruster>
    </engine>
  </propulsion>

  <system file="systems/sar_uav_propulsion"/>
  <system file="systems/sar_uav_autopilot"/>

  <flight_control name="sar_uav FCS">
    <!-- elevator +-25 deg -->
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input>fcs/elevator-cmd-norm</input>
        <input>fcs/pitch-trim-cmd-norm</input>
        <clipto>
          <min>-1</min>
          <max>1</max>
        </clipto>
      </summer>
      <aerosurface_scale name="fcs/pitch-trim-sum-rad">
        <input>fcs/pitch-trim-sum</input>
        <range>
          <min>-0.4363</min>
          <max>0.4363</max>
        </range>
      </aerosurface_scale>
      <!-- digital servo: about 300 deg/s, first-order lag 0.03 s -->
      <actuator name="fcs/elevator-actuator">
        <input>fcs/pitch-trim-sum-rad</input>
        <lag> 33.0 </lag>
        <rate_limit> 5.2 </rate_limit>
        <clipto>
          <min>-0.4363</min>
          <max>0.4363</max>
        </clipto>
        <output>fcs/elevator-pos-rad</output>
      </actuator>
      <pure_gain name="fcs/elevator-pos-norm-calc">
        <input>fcs/elevator-pos-rad</input>
        <gain>2.2918</gain>
        <output>fcs/elevator-pos-norm</output>
      </pure_gain>
    </channel>
    <!-- ailerons +-20 deg; fcs/left-aileron-pos-rad is the roll control (right = -left) -->
    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input>fcs/aileron-cmd-norm</input>
        <input>fcs/roll-trim-cmd-norm</input>
        <clipto>
          <min>-1</min>
          <max>1</max>
        </clipto>
      </summer>
      <aerosurface_scale name="fcs/roll-trim-sum-rad">
        <input>fcs/roll-trim-sum</input>
        <range>
          <min>-0.3491</min>
          <max>0.3491</max>
        </range>
      </aerosurface_scale>
      <!-- digital servo: about 300 deg/s, first-order lag 0.03 s -->
      <actuator name="fcs/left-aileron-actuator">
        <input>fcs/roll-trim-sum-rad</input>
        <lag> 33.0 </lag>
        <rate_limit> 5.2 </rate_limit>
        <clipto>
          <min>-0.3491</min>
          <max>0.3491</max>
        </clipto>
        <output>fcs/left-aileron-pos-rad</output>
      </actuator>
      <pure_gain name="fcs/left-aileron-pos-norm-calc">
        <input>fcs/left-aileron-pos-rad</input>
        <gain>2.8648</gain>
        <output>fcs/left-aileron-pos-norm</output>
      </pure_gain>
      <pure_gain name="fcs/right-aileron-calc">
        <input>fcs/left-aileron-pos-rad</input>
        <gain>-1.0</gain>
        <output>fcs/right-aileron-pos-rad</output>
      </pure_gain>
    </channel>
    <!-- rudder +-25 deg -->
    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input>fcs/rudder-cmd-norm</input>
        <input>fcs/yaw-trim-cmd-norm</input>
        <clipto>
          <min>-1</min>
          <max>1</max>
        </clipto>
      </summer>
      <aerosurface_scale name="fcs/yaw-trim-sum-rad">
        <input>fcs/yaw-trim-sum</input>
        <range>
          <min>-0.4363</min>
          <max>0.4363</max>
        </range>
      </aerosurface_scale>
      <!-- digital servo: about 300 deg/s, first-order lag 0.03 s -->
      <actuator name="fcs/rudder-actuator">
        <input>fcs/yaw-trim-sum-rad</input>
        <lag> 33.0 </lag>
        <rate_limit> 5.2 </rate_limit>
        <clipto>
          <min>-0.4363</min>
          <max>0.4363</max>
        </clipto>
        <output>fcs/rudder-pos-rad</output>
      </actuator>
      <pure_gain name="fcs/rudder-pos-norm-calc">
        <input>fcs/rudder-pos-rad</input>
        <gain>2.2918</gain>
        <output>fcs/rudder-pos-norm</output>
      </pure_gain>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- Forces in wind axes (DRAG, SIDE, LIFT), moments in body axes about the AERORP (= CG).
         Rate terms use JSBSim's aero/ci2vel = c/(2V) and aero/bi2vel = b/(2V). -->
    <!-- alpha range searched by simulation/do_simple_trim: attached flow, up to CLmax at 14 deg -->
    <alphalimits unit="DEG">
      <min> -8.0 </min>
      <max> 14.0 </max>
    </alphalimits>
    <axis name="LIFT">
      <function name="aero/coefficient/CLalpha">
        <description>Lift vs alpha: CL0 0.25 + 5.0/rad alpha to 9 deg, rounded to CLmax 1.25 at 14 deg, stall past 14 deg, flat plate beyond 25 deg</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-deg</independentVar>
            <tableData>
             -90.0   0.0000
             -60.0  -0.8700
             -45.0  -1.0000
             -30.0  -0.8700
             -20.0  -0.6200
             -16.0  -0.4800
             -14.0  -0.5000
             -12.0  -0.5600
             -10.0  -0.5500
              -8.0  -0.4481
              -6.0  -0.2736
              -4.0  -0.0991
              -2.0   0.0755
               0.0   0.2500
               2.0   0.4245
               4.0   0.5991
               6.0   0.7736
               8.0   0.9481
               9.0   1.0354
              10.0   1.1139
              11.0   1.1750
              12.0   1.2187
              13.0   1.2448
              14.0   1.2536
              15.0   1.2000
              16.0   1.1000
              17.0   1.0100
              18.0   0.9500
              20.0   0.8800
              25.0   0.8400
              30.0   0.8700
              45.0   1.0000
              60.0   0.8700
              90.0   0.0000
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/CLde">
        <description>Lift due to elevator, 0.27 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>0.27</value>
        </product>
      </function>
      <function name="aero/coefficient/CLq">
        <description>Lift due to pitch rate, 3.1 per q c/2V</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>3.1</value>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/coefficient/CDalpha">
        <description>Drag: CD0 0.036 + 0.0408 CL(alpha)^2 attached; separated flow past stall (flat plate 1.8 sin^2 alpha)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-deg</independentVar>
            <tableData>
             -90.0   1.8360
             -60.0   1.3860
             -45.0   0.9360
             -30.0   0.4860
             -20.0   0.2466
             -16.0   0.1500
             -14.0   0.1100
             -12.0   0.0650
             -10.0   0.0483
              -8.0   0.0442
              -6.0   0.0391
              -4.0   0.0364
              -2.0   0.0362
               0.0   0.0386
               2.0   0.0434
               4.0   0.0506
               6.0   0.0604
               8.0   0.0727
               9.0   0.0797
              10.0   0.0866
              11.0   0.0923
              12.0   0.0966
              13.0   0.0992
              14.0   0.1001
              15.0   0.1250
              16.0   0.1550
              17.0   0.1800
              18.0   0.2079
              20.0   0.2466
              25.0   0.3575
              30.0   0.4860
              45.0   0.9360
              60.0   1.3860
              90.0   1.8360
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/CDde">
        <description>Drag due to elevator deflection, 0.03 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/mag-elevator-pos-rad</property>
          <value>0.03</value>
        </product>
      </function>
      <function name="aero/coefficient/CDbeta">
        <description>Drag due to sideslip, 0.15 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/mag-beta-rad</property>
          <value>0.15</value>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/coefficient/CYbeta">
        <description>Side force due to sideslip, -0.36 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/beta-rad</property>
          <value>-0.36</value>
        </product>
      </function>
      <function name="aero/coefficient/CYdr">
        <description>Side force due to rudder, 0.15 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.15</value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/coefficient/Clbeta">
        <description>Roll due to sideslip (dihedral effect), -0.13 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>-0.13</value>
        </product>
      </function>
      <function name="aero/coefficient/Clp">
        <description>Roll damping, -0.45 per p b/2V</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.45</value>
        </product>
      </function>
      <function name="aero/coefficient/Clr">
        <description>Roll due to yaw rate, 0.14 per r b/2V (about CL/4 at cruise)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>0.14</value>
        </product>
      </function>
      <function name="aero/coefficient/Clda">
        <description>Roll due to aileron, 0.20 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>0.2</value>
        </product>
      </function>
      <function name="aero/coefficient/Cldr">
        <description>Roll due to rudder, 0.01 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.01</value>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/coefficient/Cm0">
        <description>Pitching moment at zero alpha, 0.02</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <value>0.02</value>
        </product>
      </function>
      <function name="aero/coefficient/Cmalpha">
        <description>Pitch stiffness, -0.5 /rad (10 % static margin)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/alpha-rad</property>
          <value>-0.5</value>
        </product>
      </function>
      <function name="aero/coefficient/Cmq">
        <description>Pitch damping, -10.5 per q c/2V</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>-10.5</value>
        </product>
      </function>
      <function name="aero/coefficient/Cmde">
        <description>Pitch due to elevator, -0.85 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>-0.85</value>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/coefficient/Cnbeta">
        <description>Yaw due to sideslip (weathercock), 0.10 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>0.1</value>
        </product>
      </function>
      <function name="aero/coefficient/Cnr">
        <description>Yaw damping, -0.12 per r b/2V</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>-0.12</value>
        </product>
      </function>
      <function name="aero/coefficient/Cnp">
        <description>Yaw due to roll rate, -0.06 per p b/2V</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.06</value>
        </product>
      </function>
      <function name="aero/coefficient/Cnda">
        <description>Adverse yaw due to aileron, -0.012 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>-0.012</value>
        </product>
      </function>
      <function name="aero/coefficient/Cndr">
        <description>Yaw due to rudder, -0.055 /rad (positive rudder: nose left)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>-0.055</value>
        </product>
      </function>
    </axis>
  </aerodynamics>

</fdm_config>
