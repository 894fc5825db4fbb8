"""MuJoCo simulation of two torque-controlled Panda arms carrying a load, and the dual-arm experiment."""
