# Constant grasping force, the open-loop reference row (section 3.2.1: 15 N from 27 deg slides to
# -84 deg; 20 N holds). Loaded strictly onto baselines.constant.ConstantForceParams.
kind: constant
controller:
  force: 15.0          # N
  force_limit: 50.0    # N
