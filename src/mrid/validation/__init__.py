"""Closed-loop validator: the seed robotic arm with the MR gearbox under PID, VD and IVD control."""
