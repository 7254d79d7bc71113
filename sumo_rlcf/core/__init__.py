"""The ground floor: the paper's kinematics, leaders, rewards, observations, the emergency brake, rollouts of
an acceleration function, and the measured data, all as pure functions of numpy arrays.

Imports nothing else of the package (tests/test_layers.py)."""
