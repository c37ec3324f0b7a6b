<?xml version="1.0"?>
<!--
  sar_uav propulsion "engine": a JSBSim electric_engine used only as a thrust carrier for a direct thruster.

  With a <direct> thruster, JSBSim 1.3 hands the engine output straight to the thruster as thrust:
  thrust [lbf] = rated power [ft*lbf/s] * fcs/throttle-pos-norm (checked with the jsbsim 1.3.3 wheel:
  1000 W at full throttle gives 737.56 lbf). The rating below is therefore NOT a motor power: it is chosen
  so that fcs/throttle-pos-norm = 1 gives the sea-level static thrust of the propeller model,
  T_ref = 1/2 rho0 S_prop C_prop k_motor^2 = 36.8 N = 8.276 lbf  ->  8.276 / 0.737562 = 11.22 W.
  The systems file (systems/sar_uav_propulsion.xml) writes the airspeed-dependent thrust fraction into
  fcs/throttle-pos-norm and computes the shaft and electrical power; read those, not power-hp.
  A direct thruster has no rotor state, so JSBSim's trim cannot diverge on propeller speed
  (JSBSim issue 191, "Trim a Rascal 110").
-->
<electric_engine name="sar_uav_motor">
  <power unit="WATTS"> 11.22 </power>
</electric_engine>
