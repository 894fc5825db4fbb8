"""MuJoCo simulation of two torque-controlled Panda arms carrying a load: the robot.

It exposes what a robot driver would (joint states, wrench setpoints in, reflex events) and imports
neither the application's nodes nor the experiment tooling.
"""
