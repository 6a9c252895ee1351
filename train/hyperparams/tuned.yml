# Chosen by python -m train tune (train/tuning/): per env id, the best trial's config of each method.
dualarm/Modular-v1:
  ppo:
    algo: ppo
    hyperparams:
      learning_rate: 0.0007944610030640503
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: null
    shield: none
    tuned_score: 237.46
