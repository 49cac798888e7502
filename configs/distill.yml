# pivot-gym distill: a history policy distilled by DAgger from the privileged teacher (the privileged law on the
# true state, object and contact, through the episode's own gripper inverted: 100 % of 200 PivotEnvHard-v0
# episodes). Keys: pivot_gym.agents.distill.DistillSettings (read strictly: an unknown key exits 2).
#   pivot-gym distill --seed 0 --out runs/student/seed0
PivotEnvHard-v0:
  n_envs: 256              # episodes per iteration, one per env, 64 in each env of the mix
  iterations: 14           # the teacher's share halves every iteration (beta_decay), from 1 (the teacher alone)
  beta_decay: 0.5
  # The student's input: the last 30 control periods (300 ms: nine frames of the 30 fps camera), each the
  # observation with the action applied before it. Without the action history a 30-frame student reached at
  # most 34 % of the evaluation episodes (it cannot tell what force it has asked the slow gripper for).
  frame_stack: 30
  net_arch: [256, 256]     # SB3's PPO MlpPolicy (tanh), so the safe form loads it; only the actor is trained
  grad_steps: 4000         # Adam steps per iteration on all the data so far (minibatch MSE to the teacher)
  batch_size: 1024
  learning_rate: 3.0e-4    # one Adam through every iteration; of 1e-3, 3e-4 and 1e-4 the best kept student
  lr_decay: true           # each iteration's fit ends at a rate of 0 (at a constant one the evaluations jump by tens of points)
  # The teacher stops 0.8 deg short of each goal (the success tolerance is 1 deg): the student, which sees the angle
  # late, stopped a median 0.7 deg past the goal when it imitated a teacher that aims at the goal itself.
  teacher_margin_deg: 0.8
  eval_episodes: 256       # the student alone, the same seeded episodes every iteration; the best one is kept
  # Four envs side by side, each PivotEnvHard-v0 with these keys replaced: the hard tier's regimes, so that one
  # policy meets the gripper it has (or none), 1 s and 2 s moves, the unknown and the nominal object, and the
  # camera at its severe end. Trained on PivotEnvHard-v0 alone, a student drives every gripper as the slow one. The
  # numbers restate the preset's and the hard-camera condition's (pivot_gym.sim2real.presets.HARD_KWARGS,
  # pivot_gym.bench.hard; tests/test_shipped_configs.py checks them).
  env_mix:
    - {}                   # PivotEnvHard-v0 (the hard and hard-known-object conditions)
    - {actuator: {}}       # an ideal gripper (hard-ideal-gripper)
    - move_time: 2.0       # PivotEnv-v0's moves: 2 s over its angle ranges (hard-slow-move)
      randomize: {mass: [0.02425, 0.07275], l_center: [0.10387, 0.14053], inertia: [0.00144704, 0.002128],
                  mu: [0.35, 0.6], gamma: [0.25, 0.3333333333333333], mu_tors: [0.5e-3, 1.0e-3]}
    - move_time: 2.0       # PivotEnv-v0's task (its object, moves and gripper) through the camera (hard-camera)
      actuator: {}
      randomize: {mu_tors: [0.5e-3, 1.0e-3]}
      # The camera as hard-camera has it (the preset's severe ends: 0.5 deg, +-0.5 deg bias, 50 ms late; rate
      # 6 deg/s, 66 ms late; 30 fps), no slip sensor. With the preset's camera ranges here instead, two students
      # succeeded on 87.5 % of the hard-camera condition's episodes (92.9 % with this), the tier about level.
      sensors:
        angle: {sigma: 0.008726646259971648, bias: [-0.008726646259971648, 0.008726646259971648], latency: 0.05,
                sample_period: 0.033}
        rate: {sigma: 0.10471975511965978, latency: 0.066, sample_period: 0.033}
        slip: {absent: true}
        slip_rate: {absent: true}
