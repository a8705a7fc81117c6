"""The perception core: the beam catalogue, tactile data and datasets, the classifiers and
the model file, the belief, next-AoA policies and the recogniser; and the protocols the
rest of the project meets at (``Gripper``, ``Climber``, jobs) with the climbing safety rule.

Pure computation: nothing here opens a socket, starts a thread or imports PyBullet.
"""
