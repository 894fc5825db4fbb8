"""Force polytopes and residual force capacity of serial arms (Skuric, Padois, Daney, ICRA 2021): pure Python, no ROS."""
