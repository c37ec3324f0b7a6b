<?xml version="1.0"?>
<!-- Thrust straight from the engine output (no propeller state); see sar_uav_motor.xml. -->
<direct name="sar_uav_direct">
</direct>
