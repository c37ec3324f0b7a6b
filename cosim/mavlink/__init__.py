"""MAVLink: the vehicle-side endpoint (`vehicle`), the MAVSDK ground-station client (`gcs`), `.tlog`
recording (`tlog`) and the mission layer the loop flies through (`layer`).

Importing this package imports nothing heavy; MAVSDK loads only when a ground station is created.
"""
