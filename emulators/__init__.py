"""Device emulators: the BL20 gateway and its modules, the CAN hub, the CiA 402 drives."""
